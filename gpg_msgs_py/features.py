"""The inter-robot feature message, encoded on std_msgs/Float64MultiArray.

One message carries robot j's intermediate vector y^{hop-1}_j of one exchange
round (layer l, hop h) of control step k, sent to the robots that have j as a
graph neighbour. No compiled interface package is needed: `ros2 topic echo`
and `ros2 bag` handle the standard type as it is.

Layout of `data` (all float64; integers are exact below 2^53):

    data[0]  format version (8)
    data[1]  sender robot id j
    data[2]  control step k
    data[3]  layer l (from 0); l = L, one past the filter's L layers: a settle round of the assignment
             (gpg_core.assignment.settle), a one-value vector (1: the sender heard of a robot starting among
             the goals, auction.taking_part), hop h = 2 x its settle steps left (less 1 in the
             settle step's second round); l = L + 1: an auction round (gpg_core.assignment.auction), hop h
             its number from 1, the vector the sender's table of any length (RobotAuction.outgoing)
    data[4]  hop h (from 1)
    data[5]  d = |N_s(j)|, the size of the sender's swap neighbourhood (at most the policy's swap_k)
    data[6]  goal j holds in the swap assignment (-1: none; gpg_core.assignment.swaps)
    data[7]  j's swap proposal: the robot it would trade goals with (-1: none); in a step's first round,
             its proposal of the step before (replayed for a receiver that lost that second round)
    data[8]  a free goal j keeps in custody (-1: none; more goals than robots, gpg_core.assignment.custody)
    data[9:9+2S]    S = NEWS_SLOTS orphan goals j knows of, whose holders are presumed gone, as pairs (goal,
                    step its holder was last heard); (-1, -1): an empty slot (gpg_core.assignment.loss)
    data[9+2S:9+7S] S former orphans j knows to be taken again, as (goal, step it was heard held, and the
                    best claim j heard on it: the step the orphan's holder was last heard, the distance in cm
                    of the spare that took it, that spare's id); all -1: an empty slot, the last two -1: no
                    claim known
    data[H:H+d]     H = 9 + 7S = HEADER_SIZE: N_s(j), j's swap neighbours (a robot it lists may swap goals
                    with it; gpg_core.assignment.swaps)
    data[H+d:]      the vector, F values

`layout.data_offset` = H + d marks the header as padding in front of the array,
and `layout.dim[0]` = ("features", F, F) describes the vector, so generic
tools see a plain F-vector. The receiver i weighs the vector with its own row
of the shift operator, S_ij = 1 / |neighbours heard|: nothing else from the
sender is needed for the row-normalised S. The sender's swap neighbours tell
each robot it names that the two are swap candidates.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from gpg_core.assignment.loss import NEWS_SLOTS  # orphans, and taken orphans, per message
from gpg_msgs_py import cdr

FORMAT_VERSION = 8
ORPHAN_WIDTH, TAKEN_WIDTH = 2, 5  # values per orphan slot, per taken slot
FIXED_SIZE = 9  # values before the news slots
HEADER_SIZE = FIXED_SIZE + (ORPHAN_WIDTH + TAKEN_WIDTH) * NEWS_SLOTS  # values before the neighbour list
VECTOR_LABEL = "features"
MAX_STEPS_AHEAD = 2  # a message more than this many steps ahead of the receiver is rejected


class FeatureRejected(ValueError):
    """A received feature message that must not be used; str() is the reason, one line."""


@dataclass(frozen=True)
class FeatureMessage:
    """Decoded feature message (see module docstring for the meaning of each field)."""

    sender: int
    step: int
    layer: int
    hop: int
    listed: tuple[int, ...]  # N_s(sender), the sender's swap neighbours
    vector: np.ndarray
    goal: int = -1
    proposal: int = -1
    orphans: tuple = ()  # ((goal, step its holder was last heard), ...), at most NEWS_SLOTS
    taken: tuple = ()  # ((goal, step heard held, claim: orphan step, distance cm, claimant id), ...), at most NEWS_SLOTS
    kept: int = -1

    @property
    def swap_fields(self) -> tuple:
        """The assignment's fields, in the order of gpg_core.assignment.robot.SwapFields."""
        return (self.goal, self.proposal, self.listed, self.orphans, self.taken, self.kept)

    @property
    def sender_degree(self) -> int:
        return len(self.listed)


def encode(message: FeatureMessage) -> Float64MultiArray:
    """FeatureMessage -> Float64MultiArray."""
    values = _values(message)
    offset = HEADER_SIZE + message.sender_degree
    size = values.size - offset
    layout = MultiArrayLayout(dim=[MultiArrayDimension(label=VECTOR_LABEL, size=size, stride=size)],
                              data_offset=offset)
    return Float64MultiArray(layout=layout, data=values.tolist())


def _values(message: FeatureMessage) -> np.ndarray:
    """Header, neighbour list, vector, as the float64 `data` of the message."""
    header = [FORMAT_VERSION, message.sender, message.step, message.layer, message.hop, message.sender_degree,
              message.goal, message.proposal, message.kept,
              *_slots(message.orphans, ORPHAN_WIDTH), *_slots(message.taken, TAKEN_WIDTH), *message.listed]
    return np.concatenate([np.asarray(header, dtype=np.float64), np.asarray(message.vector, dtype=np.float64).ravel()])


def _slots(news, width: int) -> list[int]:
    """News items (tuples of at most `width` integers, at most NEWS_SLOTS of them) as NEWS_SLOTS x `width`
    values, padded with -1."""
    if len(news) > NEWS_SLOTS:
        raise ValueError(f"{len(news)} news items for {NEWS_SLOTS} slots")
    values = [-1] * (NEWS_SLOTS * width)
    for slot, item in enumerate(news):
        values[slot * width:slot * width + len(item)] = [int(v) for v in item]
    return values


def _news(values: np.ndarray, width: int) -> tuple:
    """The filled slots of NEWS_SLOTS x `width` header values: those whose goal (first value) is not -1."""
    rows = values.reshape(NEWS_SLOTS, width).astype(np.int64)
    return tuple(tuple(int(v) for v in row) for row in rows if row[0] >= 0)


def encode_cdr(message: FeatureMessage) -> bytes:
    """FeatureMessage -> the serialized Float64MultiArray `encode` gives, built directly (publish it raw)."""
    return cdr.float64_multi_array_to_cdr(_values(message), VECTOR_LABEL, HEADER_SIZE + message.sender_degree)


def decode_cdr(data: bytes, vector_sizes, known_senders=None, current_step=None,
               max_steps_ahead: int = MAX_STEPS_AHEAD) -> FeatureMessage:
    """`decode` of a message received raw (a serialized Float64MultiArray)."""
    return check_receiver(decode_cdr_once(data, vector_sizes), known_senders, current_step, max_steps_ahead)


def decode_cdr_once(data: bytes, vector_sizes) -> FeatureMessage:
    """`decode_cdr` without the receiver's own checks (`check_receiver`): what the agents of one process share
    when one subscription hands a message to all of them (gpg_ros.feature_bus)."""
    try:
        values = cdr.float64_multi_array_from_cdr(data)
    except cdr.CdrError as error:
        raise FeatureRejected(f"feature message is not a Float64MultiArray: {error}") from None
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


def decode(
    msg: Float64MultiArray,
    vector_sizes: "list[int] | tuple[int, ...]",
    known_senders: "set[int] | range | None" = None,
    current_step: int | None = None,
    max_steps_ahead: int = MAX_STEPS_AHEAD,
) -> FeatureMessage:
    """Validate and decode; raises FeatureRejected with the reason.

    Args:
        vector_sizes: F the receiver's policy expects, per layer.
        known_senders: robot ids that exist (None: any id >= 0).
        current_step: the receiver's control step; messages from more than
            `max_steps_ahead` steps ahead are rejected (None: no check).
    """
    return check_receiver(_validated(np.asarray(msg.data, dtype=np.float64), vector_sizes), known_senders,
                          current_step, max_steps_ahead)


# least value of each header entry: the version and sender .. degree >= 0, goal, proposal, kept and news >= -1
_HEADER_LEAST = np.array([0.0] * 6 + [-1.0] * (HEADER_SIZE - 6))


def _validated(data: np.ndarray, vector_sizes) -> FeatureMessage:
    """The decoded message, or FeatureRejected with the reason. A message that passes a few whole-array checks
    (every value finite, the header and neighbour list integers within their bounds) is read at once; any other
    goes through the checks one by one (`_checked`), which name what is wrong. The receivers of a 100-robot run
    decode thousands of these a step: the one-by-one checks were the agents' largest Python cost."""
    if data.size >= HEADER_SIZE and data[0] == FORMAT_VERSION and np.isfinite(data).all():
        head = data[:HEADER_SIZE]
        degree = data[5]
        if (head == np.rint(head)).all() and (head >= _HEADER_LEAST).all() and data.size >= HEADER_SIZE + degree:
            values = data[:HEADER_SIZE + int(degree)].tolist()
            _, sender, step, layer, hop, degree, goal, proposal, kept = (int(v) for v in values[:FIXED_SIZE])
            listed = values[HEADER_SIZE:]
            vector = data[HEADER_SIZE + degree:]
            if (all(v == int(v) and v >= 0 for v in listed) and hop >= 1 and layer < len(vector_sizes)
                    and (vector_sizes[layer] is None or vector.size == vector_sizes[layer])):
                orphans = values[FIXED_SIZE:FIXED_SIZE + ORPHAN_WIDTH * NEWS_SLOTS]
                taken = values[FIXED_SIZE + ORPHAN_WIDTH * NEWS_SLOTS:HEADER_SIZE]
                return FeatureMessage(sender, step, layer, hop, tuple(int(j) for j in listed), vector, goal, proposal,
                                      _filled_slots(orphans, ORPHAN_WIDTH), _filled_slots(taken, TAKEN_WIDTH), kept)
    return _checked(data, vector_sizes)


def _filled_slots(values: list, width: int) -> tuple:
    """`_news` of header values already read into a list."""
    return tuple(tuple(int(v) for v in values[i:i + width]) for i in range(0, len(values), width) if values[i] >= 0)


def _checked(data: np.ndarray, vector_sizes) -> FeatureMessage:
    """`_validated` check by check: the first that fails raises FeatureRejected naming the field."""
    if data.size < HEADER_SIZE:
        raise FeatureRejected(f"feature message of {data.size} values, shorter than its {HEADER_SIZE}-value header")
    version, sender, step, layer, hop, degree, goal, proposal, kept = data[:FIXED_SIZE]
    if version != FORMAT_VERSION:
        raise FeatureRejected(f"feature message format {version:g}, this node reads format {FORMAT_VERSION}")
    for name, value in (("sender", sender), ("step", step), ("layer", layer), ("hop", hop), ("degree", degree)):
        if not math.isfinite(value) or value != int(value) or value < 0:
            raise FeatureRejected(f"feature message {name} {value!r} is not a non-negative integer")
    news = data[FIXED_SIZE:HEADER_SIZE]
    for name, value in (("goal", goal), ("proposal", proposal), ("kept goal", kept)):
        if not math.isfinite(value) or value != int(value) or value < -1:
            raise FeatureRejected(f"feature message {name} {value!r} is not an integer >= -1")
    if not (np.isfinite(news).all() and (news == np.round(news)).all() and (news >= -1).all()):
        raise FeatureRejected("feature message news of orphans holds a value that is no integer >= -1")
    sender, step, layer, hop, degree = int(sender), int(step), int(layer), int(hop), int(degree)
    if layer >= len(vector_sizes):
        raise FeatureRejected(f"feature message from robot_{sender} is for layer {layer}, the policy has {len(vector_sizes)}")
    if data.size < HEADER_SIZE + degree:
        raise FeatureRejected(f"feature message from robot_{sender} lists fewer than its {degree} neighbours")
    listed = data[HEADER_SIZE:HEADER_SIZE + degree]
    if not (np.isfinite(listed).all() and (listed == np.round(listed)).all() and (listed >= 0).all()):
        raise FeatureRejected(f"feature message from robot_{sender} lists a neighbour that is no robot id")
    vector = data[HEADER_SIZE + degree:]
    if vector_sizes[layer] is not None and vector.size != vector_sizes[layer]:
        raise FeatureRejected(f"feature message from robot_{sender} has {vector.size} values, expected {vector_sizes[layer]}")
    if not np.isfinite(vector).all():
        raise FeatureRejected(f"feature message from robot_{sender} has non-finite values")
    if hop < 1:
        raise FeatureRejected(f"feature message from robot_{sender} has hop {hop}, hops count from 1")
    split = ORPHAN_WIDTH * NEWS_SLOTS
    return FeatureMessage(sender, step, layer, hop, tuple(int(j) for j in listed), vector, int(goal), int(proposal),
                          _news(news[:split], ORPHAN_WIDTH), _news(news[split:], TAKEN_WIDTH), int(kept))
