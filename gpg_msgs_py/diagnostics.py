"""diagnostic_msgs/DiagnosticStatus for `/diagnostics`, the convention rqt_robot_monitor and Foxglove read.

Levels: OK, WARN, ERROR (DiagnosticStatus constants); values are key-value
strings. The simulator publishes one array with its own status and one status
per robot base; each agent publishes one with its own status.
"""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from gpg_msgs_py import state

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


def diagnostic_status(name: str, hardware_id: str, level: bytes, message: str, **values) -> DiagnosticStatus:
    """A DiagnosticStatus with `values` as key-value strings (None as '')."""
    return DiagnosticStatus(level=level, name=name, hardware_id=hardware_id, message=message,
                            values=[KeyValue(key=k, value="" if v is None else str(v)) for k, v in values.items()])


def diagnostic_array(stamp_s: float, statuses: list[DiagnosticStatus]) -> DiagnosticArray:
    """The array of `statuses` stamped `stamp_s` (s, the node clock: simulated time under use_sim_time)."""
    array = DiagnosticArray(status=statuses)
    array.header.stamp = state.seconds_to_stamp(stamp_s)
    return array
