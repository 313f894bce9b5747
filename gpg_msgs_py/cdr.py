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


def _header(data: bytes) -> tuple[int, int, int]:
    """A serialized message that begins with a std_msgs/Header -> (stamp sec, stamp nanosec, offset of the
    next field, aligned to 4); CdrError unless little-endian (a short buffer raises IndexError / struct.error)."""
    if data[1] != 1:
        raise CdrError("not little-endian CDR")
    sec, nanosec, frame_length = struct.unpack_from("<iII", data, ENCAPSULATION)
    return sec, nanosec, _align(ENCAPSULATION + 12 + frame_length, 4)


def pose_array_from_cdr(data: bytes) -> tuple[int, int, np.ndarray]:
    """Serialized geometry_msgs/PoseArray -> (stamp sec, stamp nanosec, [N, 2] x y in m)."""
    try:
        sec, nanosec, offset = _header(data)
        (count,) = struct.unpack_from("<I", data, offset)
        if count == 0:
            return sec, nanosec, np.zeros((0, 2))
        offset = _align(offset + 4, 8)
        values = np.frombuffer(data, dtype="<f8", count=count * POSE_DOUBLES, offset=offset)
    except (IndexError, struct.error, ValueError) as error:
        raise CdrError(f"malformed PoseArray ({error})") from None
    return sec, nanosec, values.reshape(count, POSE_DOUBLES)[:, :2].astype(np.float64)


ODOMETRY_POSE_DOUBLES = 7 + 36  # pose.pose (position x y z, orientation x y z w), pose.covariance


def odometry_from_cdr(data: bytes) -> tuple[int, int, tuple[float, ...]]:
    """Serialized nav_msgs/Odometry -> (stamp sec, stamp nanosec, (position x, y in m, orientation quaternion
    x, y, z, w, twist linear x, y in m/s, angular z in rad/s)), as the message has them. An agent reads its
    odometry every step; building the Python message took 70 us of it."""
    try:
        sec, nanosec, offset = _header(data)
        (child_length,) = struct.unpack_from("<I", data, offset)
        offset = _align(offset + 4 + child_length, 8)
        x, y, _, qx, qy, qz, qw = struct.unpack_from("<7d", data, offset)
        vx, vy, _, _, _, wz = struct.unpack_from("<6d", data, offset + 8 * ODOMETRY_POSE_DOUBLES)
    except (IndexError, struct.error) as error:
        raise CdrError(f"malformed Odometry ({error})") from None
    return sec, nanosec, (x, y, qx, qy, qz, qw, vx, vy, wz)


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


def _pad(out: bytearray, size: int) -> None:
    """Zero padding so that the next field (of `size` bytes) is aligned."""
    out += b"\x00" * (_align(len(out), size) - len(out))


def _put_string(out: bytearray, text: str) -> None:
    _pad(out, 4)
    raw = text.encode() + b"\x00"
    out += struct.pack("<I", len(raw)) + raw


def float64_multi_array_to_cdr(values: np.ndarray, label: str, data_offset: int) -> bytes:
    """std_msgs/Float64MultiArray with one dimension (label, size = stride = len - data_offset) -> CDR bytes."""
    values = np.ascontiguousarray(values, dtype="<f8").ravel()
    size = values.size - data_offset
    out = bytearray(b"\x00\x01\x00\x00")
    out += struct.pack("<I", 1)  # one dimension
    _put_string(out, label)
    _pad(out, 4)
    out += struct.pack("<IIII", size, size, data_offset, values.size)
    if values.size:
        _pad(out, 8)
    out += values.tobytes()
    return bytes(out)


def float64_multi_array_from_cdr(data: bytes) -> np.ndarray:
    """Serialized std_msgs/Float64MultiArray -> its `data` field as float64 (the layout is skipped)."""
    return float64_multi_array_parts(data)[1]


def float64_multi_array_parts(data: bytes) -> tuple[str, np.ndarray]:
    """Serialized std_msgs/Float64MultiArray -> (the label of its first dimension, '' when it has none; its `data`
    as float64). CdrError for bytes that are not one."""
    try:
        if data[1] != 1:
            raise CdrError("not little-endian CDR")
        (dims,) = struct.unpack_from("<I", data, ENCAPSULATION)
        offset = ENCAPSULATION + 4
        label = ""
        for dim in range(dims):
            offset = _align(offset, 4)
            (length,) = struct.unpack_from("<I", data, offset)
            if dim == 0 and length:
                raw = data[offset + 4:offset + 3 + length]  # without its NUL
                if len(raw) != length - 1:
                    raise CdrError("label runs past the message")
                label = raw.decode("utf-8", errors="replace")
            offset = _align(offset + 4 + length, 4) + 8  # label, size, stride
        offset = _align(offset, 4) + 4  # data_offset
        (count,) = struct.unpack_from("<I", data, offset)
        offset = _align(offset + 4, 8) if count else offset + 4
        values = np.frombuffer(data, dtype="<f8", count=count, offset=offset)
    except (IndexError, struct.error, ValueError) as error:
        raise CdrError(f"malformed Float64MultiArray ({error})") from None
    return label, values.astype(np.float64)


def string_to_cdr(text: str) -> bytes:
    """std_msgs/String -> CDR bytes."""
    out = bytearray(b"\x00\x01\x00\x00")
    _put_string(out, text)
    return bytes(out)
