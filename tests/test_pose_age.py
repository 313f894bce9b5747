"""The age of the swarm poses an agent acts on, from their stamps and arrival times."""
from gpg_ros.pose_age import PoseAge


def test_pose_age_counts_from_the_least_delayed_arrival():
    age = PoseAge(window=10)
    assert age.age(5.0, 100.0) == 0.0  # nothing arrived yet: no estimate, no extra margin
    # Stamps in sim time, arrivals on another clock 1000 s ahead, delays of 4 to 30 ms.
    for k, delay in enumerate([0.010, 0.004, 0.030, 0.012]):
        age.arrived(0.1 * k, 1000.0 + 0.1 * k + delay)
    # Poses of step 3, acted on 0.25 s after they were taken: 0.25 - 0.004 (the offset includes the least delay).
    assert abs(age.age(0.3, 1000.3 + 0.25) - 0.246) < 1e-9
    assert age.age(0.3, 1000.0) == 0.0  # never negative


def test_pose_age_forgets_arrivals_outside_its_window():
    age = PoseAge(window=2)
    age.arrived(0.0, 10.0)  # offset 10 s, then the clocks move 5 s apart (a restarted simulator)
    age.arrived(0.1, 15.1)
    age.arrived(0.2, 15.2)
    assert abs(age.age(0.2, 15.3) - 0.1) < 1e-9
