"""The inter-robot feature message, encoded on std_msgs/Float64MultiArray.

One message carries robot j's intermediate vector y^{hop-1}_j of one exchange
round (layer l, hop h) of control step k, sent to the robots that have j as a
graph neighbour (a delayed policy: its one message of the step, every layer's
hop values, as layer 0 hop 1). No compiled interface package is needed: `ros2
topic echo` and `ros2 bag` handle the standard type as it is. The assignment
travels on its own topic (gpg_msgs_py.assignment).

Layout of `data` (all float64; integers are exact below 2^53):

    data[0]  format version (9)
    data[1]  sender robot id j
    data[2]  control step k
    data[3]  layer l (from 0)
    data[4]  hop h (from 1)
    data[5:] the vector, F values

`layout.data_offset` = 5 marks the header as padding in front of the array,
and `layout.dim[0]` = ("features", F, F) describes the vector, so generic
tools see a plain F-vector. The receiver i weighs the vector with its own row
of the shift operator, S_ij = 1 / |neighbours heard|: nothing else from the
sender is needed for the row-normalised S.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from gpg_msgs_py import cdr
from gpg_msgs_py.fleet_key import FleetKey, Refused

FORMAT_VERSION = 9
HEADER_SIZE = 5  # values before the vector
VECTOR_LABEL = "features"
MAX_STEPS_AHEAD = 2  # a message more than this many steps ahead of the receiver is rejected


class FeatureRejected(ValueError):
    """A received feature message that must not be used; str() is the reason, one line."""


class FeatureRefused(FeatureRejected):
    """A feature message a keyed fleet refuses (gpg_msgs_py.fleet_key); `cause` says why."""

    def __init__(self, refused: Refused):
        super().__init__(str(refused))
        self.cause = refused.cause


KIND = b"features"  # what the fleet key's authenticator names


@dataclass(frozen=True)
class FeatureMessage:
    """Decoded feature message (see module docstring for the meaning of each field)."""

    sender: int
    step: int
    layer: int
    hop: int
    vector: np.ndarray


def encode(message: FeatureMessage) -> Float64MultiArray:
    """FeatureMessage -> Float64MultiArray."""
    values = _values(message)
    size = values.size - HEADER_SIZE
    layout = MultiArrayLayout(dim=[MultiArrayDimension(label=VECTOR_LABEL, size=size, stride=size)],
                              data_offset=HEADER_SIZE)
    return Float64MultiArray(layout=layout, data=values.tolist())


def _values(message: FeatureMessage) -> np.ndarray:
    header = [FORMAT_VERSION, message.sender, message.step, message.layer, message.hop]
    return np.concatenate([np.asarray(header, dtype=np.float64), np.asarray(message.vector, dtype=np.float64).ravel()])


def encode_cdr(message: FeatureMessage, key: FleetKey | None = None) -> bytes:
    """FeatureMessage -> the serialized Float64MultiArray `encode` gives, built directly (publish it raw); with the
    fleet `key`, its label carries the authenticator."""
    values = _values(message)
    label = VECTOR_LABEL if key is None else key.label(KIND, VECTOR_LABEL, values)
    return cdr.float64_multi_array_to_cdr(values, label, HEADER_SIZE)


def decode_cdr(data: bytes, vector_sizes, known_senders=None, current_step=None,
               max_steps_ahead: int = MAX_STEPS_AHEAD) -> FeatureMessage:
    """`decode` of a message received raw (a serialized Float64MultiArray)."""
    return check_receiver(decode_cdr_once(data, vector_sizes), known_senders, current_step, max_steps_ahead)


def decode_cdr_once(data: bytes, vector_sizes, key: FleetKey | None = None) -> FeatureMessage:
    """`decode_cdr` without the receiver's own checks (`check_receiver`): what the agents of one process share
    when one subscription hands a message to all of them (gpg_ros.topic_bus). With the fleet `key`, a message
    without its valid authenticator is refused (FeatureRefused) before anything else is read."""
    try:
        label, values = cdr.float64_multi_array_parts(data)
    except cdr.CdrError as error:
        raise FeatureRejected(f"feature message is not a Float64MultiArray: {error}") from None
    if key is not None:
        try:
            key.check(KIND, label, values)
        except Refused as refused:
            raise FeatureRefused(refused) from None
    return _validated(values, vector_sizes)


def check_receiver(message: FeatureMessage, known_senders=None, current_step=None,
                   max_steps_ahead: int = MAX_STEPS_AHEAD) -> FeatureMessage:
    """`message`, or FeatureRejected when its sender is not among `known_senders` or its step is more than
    `max_steps_ahead` ahead of the receiver's `current_step` (None: no check)."""
    if known_senders is not None and message.sender not in known_senders:
        raise FeatureRejected(f"feature message from unknown sender robot_{message.sender}")
    if current_step is not None and message.step > current_step + max_steps_ahead:
        raise FeatureRejected(f"feature message from robot_{message.sender} is for step {message.step}, "
                              f"{message.step - current_step} steps ahead of this robot's step {current_step}")
    return message


def decode(msg: Float64MultiArray, vector_sizes, known_senders=None, current_step: int | None = None,
           max_steps_ahead: int = MAX_STEPS_AHEAD) -> FeatureMessage:
    """Validate and decode; raises FeatureRejected with the reason.

    Args:
        vector_sizes: F the receiver's policy expects, per layer.
        known_senders: robot ids that exist (None: any id >= 0).
        current_step: the receiver's control step; messages from more than
            `max_steps_ahead` steps ahead are rejected (None: no check).
    """
    return check_receiver(_validated(np.asarray(msg.data, dtype=np.float64), vector_sizes), known_senders,
                          current_step, max_steps_ahead)


def _validated(data: np.ndarray, vector_sizes) -> FeatureMessage:
    """The decoded message, or FeatureRejected naming the first field that is wrong."""
    if data.size < HEADER_SIZE:
        raise FeatureRejected(f"feature message of {data.size} values, shorter than its {HEADER_SIZE}-value header")
    version, sender, step, layer, hop = (float(v) for v in data[:HEADER_SIZE])
    if version != FORMAT_VERSION:
        raise FeatureRejected(f"feature message format {version:g}, this node reads format {FORMAT_VERSION}")
    for name, value in (("sender", sender), ("step", step), ("layer", layer), ("hop", hop)):
        if not math.isfinite(value) or value != int(value) or value < 0:
            raise FeatureRejected(f"feature message {name} {value!r} is not a non-negative integer")
    sender, step, layer, hop = int(sender), int(step), int(layer), int(hop)
    if hop < 1:
        raise FeatureRejected(f"feature message from robot_{sender} has hop {hop}, hops count from 1")
    if layer >= len(vector_sizes):
        raise FeatureRejected(f"feature message from robot_{sender} is for layer {layer}, the policy has {len(vector_sizes)}")
    vector = data[HEADER_SIZE:]
    if vector.size != vector_sizes[layer]:
        raise FeatureRejected(f"feature message from robot_{sender} has {vector.size} values, expected {vector_sizes[layer]}")
    if not np.isfinite(vector).all():
        raise FeatureRejected(f"feature message from robot_{sender} has non-finite values")
    return FeatureMessage(sender, step, layer, hop, vector)
