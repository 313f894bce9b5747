"""Fast paths for the messages every robot handles every step, on their CDR bytes.

At 100 robots, turning each 100-pose PoseArray into Python objects in every
agent, and building 100 Odometry objects in the simulator, cost more than the
policy. These helpers work on the serialized bytes instead (raw
subscriptions, raw publishing), and are checked against rclpy's own
serializer in the tests.

CDR (little endian, XCDR1 as Fast DDS writes it): a 4-byte encapsulation
header, then the fields in order, each aligned to its own size counted from
the end of that header; strings are a uint32 length (with the NUL) and the
bytes; sequences a uint32 count and the elements.
"""
from __future__ import annotations

import struct

import numpy as np
from rclpy.serialization import serialize_message

ENCAPSULATION = 4
POSE_DOUBLES = 7  # position x y z, orientation x y z w


class CdrError(ValueError):
    """Bytes that are not the message they should be."""


def _align(offset: int, size: int) -> int:
    body = offset - ENCAPSULATION
    return offset + (-body % size)


def pose_array_from_cdr(data: bytes) -> tuple[int, int, np.ndarray]:
    """Serialized geometry_msgs/PoseArray -> (stamp sec, stamp nanosec, [N, 2] x y in m)."""
    try:
        if data[1] != 1:
            raise CdrError("not little-endian CDR")
        sec, nanosec, frame_length = struct.unpack_from("<iII", data, ENCAPSULATION)
        offset = _align(ENCAPSULATION + 12 + frame_length, 4)
        (count,) = struct.unpack_from("<I", data, offset)
        if count == 0:
            return sec, nanosec, np.zeros((0, 2))
        offset = _align(offset + 4, 8)
        values = np.frombuffer(data, dtype="<f8", count=count * POSE_DOUBLES, offset=offset)
    except (IndexError, struct.error, ValueError) as error:
        raise CdrError(f"malformed PoseArray ({error})") from None
    return sec, nanosec, values.reshape(count, POSE_DOUBLES)[:, :2].astype(np.float64)


class CdrTemplate:
    """A message serialized once, whose float64 / int32 / uint32 fields are patched in place.

    Args:
        msg: an instance with a distinct sentinel value in every field to patch.
        fields: {name: (sentinel, struct format '<d' | '<i' | '<I')}; each sentinel's
            bytes must occur exactly once in the serialized message.
    """

    def __init__(self, msg, fields: dict[str, tuple[float | int, str]]):
        self.data = bytearray(serialize_message(msg))
        self.offsets: dict[str, tuple[int, str]] = {}
        for name, (sentinel, fmt) in fields.items():
            pattern = struct.pack(fmt, sentinel)
            first = self.data.find(pattern)
            if first < 0 or self.data.find(pattern, first + 1) >= 0:
                raise CdrError(f"sentinel of {name!r} not found exactly once")
            self.offsets[name] = (first, fmt)

    def render(self, **values) -> bytes:
        """The message with these field values, as bytes ready for Publisher.publish."""
        for name, value in values.items():
            offset, fmt = self.offsets[name]
            struct.pack_into(fmt, self.data, offset, value)
        return bytes(self.data)
