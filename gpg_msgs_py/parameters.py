"""Node parameters declared, checked and listed from one table: the rule a value obeys, at start and in
`ros2 param set` alike, and the `--help` text.

A NodeParameter has a type (that of its default), a unit, a meaning and a rule
(a range or a set of choices). A value is taken when it has the parameter's
type, an integer where a number of a unit is meant counting as that float (ROS
reads `-p max_speed:=1` as an integer), and obeys the rule; anything else is
refused in one line that names the parameter, the value and what is expected.

Parameters are declared with dynamic typing so that the node, not rclpy, sees a
value of the wrong type and answers it in one line (rclpy raised
InvalidParameterTypeException); the descriptor still states the rule
(`additional_constraints`) for `ros2 param describe`. robot_agent
(gpg_ros.agent_parameters) and the simulator (gpg_sim_node.sim_node) declare
their tables with it.
"""
from __future__ import annotations

import difflib
import math
import textwrap
from dataclasses import dataclass
from typing import Callable

from rcl_interfaces.msg import ParameterDescriptor

PASSED_THROUGH = ("use_sim_time",)  # parameters rclpy declares itself
PASSED_THROUGH_PREFIXES = ("qos_overrides.",)


@dataclass(frozen=True)
class NodeParameter:
    """One parameter: its default (whose type is the parameter's), unit ('' for none), meaning, the rule a value
    must obey (`allowed`, stated for people in `expected`), and whether `ros2 param set` may change it."""

    name: str
    default: object
    unit: str
    meaning: str
    expected: str = ""
    allowed: Callable[[object], bool] | None = None
    runtime: bool = False

    @property
    def kind(self) -> str:
        """bool, int, float, str or float[3], from the default."""
        if isinstance(self.default, list):
            return f"float[{len(self.default)}]"
        return type(self.default).__name__

    def check(self, value):
        """`value` as this parameter's type (an integer taken as a float where a float is meant); ValueError with
        one line when it has another type or breaks the rule."""
        taken = _as_kind(self.kind, value)
        if taken is None or (self.allowed is not None and not self.allowed(taken)):
            wanted = self.expected or f"a {self.kind}"
            raise ValueError(f"parameter {self.name}: {value!r}, expected {wanted}")
        return taken

    def descriptor(self) -> ParameterDescriptor:
        unit = f" [{self.unit}]" if self.unit else ""
        return ParameterDescriptor(description=f"{self.meaning}{unit}", additional_constraints=self.expected,
                                   read_only=not self.runtime, dynamic_typing=True)


def _as_kind(kind: str, value):
    """`value` as `kind`, or None when it is not one (bool is not a number here, NaN and inf are not floats)."""
    if kind == "bool":
        return value if isinstance(value, bool) else None
    if kind == "int":
        return value if isinstance(value, int) and not isinstance(value, bool) else None
    if kind == "float":
        number = isinstance(value, (int, float)) and not isinstance(value, bool)
        return float(value) if number and math.isfinite(value) else None
    if kind == "str":
        return value if isinstance(value, str) else None
    if kind.startswith("float["):
        length = int(kind[6:-1])
        if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != length:
            return None
        items = [_as_kind("float", item) for item in value]
        return None if any(item is None for item in items) else items
    return None


def topic_name(name: str) -> bool:
    """A valid ROS topic name (rclpy's rule)."""
    from rclpy.validate_topic_name import validate_topic_name

    try:
        return validate_topic_name(name) is True
    except Exception:  # noqa: BLE001 -- rclpy's InvalidTopicNameException and kin: not a topic name
        return False


def one_of(choices: tuple) -> tuple[str, Callable]:
    return f"one of {', '.join(choices)}", lambda v: v in choices


def table_of(rows: list[tuple]) -> list[NodeParameter]:
    """NodeParameters of rows (name, default, unit, meaning[, (expected, allowed) or None[, {runtime: ...}]])."""
    return [NodeParameter(*row[:4], *((row[4] if len(row) > 4 else None) or ()), **(row[5] if len(row) > 5 else {}))
            for row in rows]


def passed_through(name: str) -> bool:
    """A parameter a node leaves to rclpy (use_sim_time, QoS overrides)."""
    return name in PASSED_THROUGH or name.startswith(PASSED_THROUGH_PREFIXES)


def unknown_names(table: dict[str, NodeParameter], names) -> list[str]:
    """The names among `names` that are neither the table's nor rclpy's own."""
    return [name for name in names if name not in table and not passed_through(name)]


def unknown_name_error(program: str, table: dict[str, NodeParameter], name: str) -> str:
    """One line for a parameter name the node does not have, with the nearest it has."""
    near = difflib.get_close_matches(name, list(table), n=1)
    hint = f" (did you mean {near[0]}?)" if near else ""
    return f"unknown parameter {name!r}{hint}; {program} --help lists them"


def help_text(table: list[NodeParameter], usage: str, what: str) -> str:
    """`--help`: the usage, what the node is, then name, type, default, unit, meaning and rule of every parameter
    (* = settable with ros2 param set while it runs)."""
    lines = [f"usage: {usage}", "", f"{what} Parameters (* = settable with ros2 param set while it runs):", ""]
    width = max(len(p.name) for p in table) + 1
    for p in table:
        default = repr(p.default) if isinstance(p.default, str) else str(p.default).lower() \
            if isinstance(p.default, bool) else str(p.default)
        unit = f" [{p.unit}]" if p.unit else ""
        lines.append(f"  {(p.name + ('*' if p.runtime else '')).ljust(width)} {p.kind}, default {default}{unit}")
        lines += textwrap.wrap(p.meaning, 100, initial_indent="      ", subsequent_indent="      ")
        if p.expected:
            lines.append(f"      allowed: {p.expected}")
    return "\n".join(lines)
