"""gpg_core.cpu_meter: the CPU time of the metered blocks, nested blocks once."""
import time

from gpg_core.cpu_meter import CpuMeter


def burn(seconds: float) -> None:
    """Spin this thread's CPU for about `seconds` of its CPU time."""
    until = time.thread_time() + seconds
    while time.thread_time() < until:
        pass


def test_a_meter_counts_the_cpu_inside_its_blocks_and_not_outside():
    meter = CpuMeter()
    with meter:
        burn(0.05)
    burn(0.05)  # not metered
    with meter:
        burn(0.05)
    assert 0.09 <= meter.seconds < 0.15


def test_nested_blocks_of_one_meter_count_once():
    meter = CpuMeter()
    with meter:
        with meter:
            burn(0.05)
        burn(0.05)
    assert 0.09 <= meter.seconds < 0.15


def test_time_asleep_is_not_cpu():
    meter = CpuMeter()
    with meter:
        time.sleep(0.1)
    assert meter.seconds < 0.05
