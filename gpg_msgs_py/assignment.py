"""The assignment protocol's message (gpg_core.assignment.robot.AssignmentMessage), on std_msgs/Float64MultiArray.

One message per robot per round on `/robot_<j>/gpg/assignment`, its own topic,
apart from the filter's feature vectors. Layout of `data` (float64; integers
are exact below 2^53):

    data[0]  format version (1)
    data[1]  sender robot id j
    data[2]  epoch: the id of the goal list j is in (gpg_core.assignment.protocol.goal_list_id, < 2^52)
    data[3]  generation id of j's entries (count * 2^20 + the robot that started it)
    data[4]  j's round
    data[5]  digest of j's table (< 2^52)
    data[6]  entries j's table holds
    data[7]  L: links listed
    data[8]  E: entries carried
    data[9]  flags: bit 0 = a silent round (lockstep only: j sends nothing this round; the receivers stop
             waiting for it)
    data[10:10+L]          j's links (robot ids)
    data[10+L:10+L+7E]     entries: (robot id, stamp s, gone 0/1, x m, y m, generation id, claimed goal or -1)

`layout.data_offset` = 10 + L and `layout.dim[0]` = ("entries", 7 E, 7) describe
the entries as a 7-column table for generic tools. The message size is bounded
by the policy's protocol (links + 2 listed, `slots` entries), whatever the
number of robots. Decoding checks every field and rejects with one line
(`AssignmentRejected`): another format, a sender or entry id outside the
swarm, more links or entries than the protocol sends, values that are not
finite or not integers where integers belong.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gpg_core.assignment.links import GOAL_LINKS
from gpg_core.assignment.protocol import DIGEST_MASK, ENTRY_VALUES, GENERATION_BASE, ProtocolSpec
from gpg_core.assignment.robot import AssignmentMessage
from gpg_msgs_py import cdr
from gpg_msgs_py.fleet_key import FleetKey, Refused

FORMAT_VERSION = 1
HEADER_SIZE = 10
ENTRIES_LABEL = "entries"
SILENT = 1  # flags bit 0
MAX_ROBOTS = GENERATION_BASE  # robot ids below this (a generation id holds its starter's)


class AssignmentRejected(ValueError):
    """A received assignment message that must not be used; str() is the reason, one line."""


class AssignmentRefused(AssignmentRejected):
    """An assignment message a keyed fleet refuses (gpg_msgs_py.fleet_key); `cause` says why."""

    def __init__(self, refused: Refused):
        super().__init__(str(refused))
        self.cause = refused.cause


KIND = b"assignment"  # what the fleet key's authenticator names


@dataclass(frozen=True)
class Received:
    """A decoded message: the protocol's message, or None for a silent round (lockstep), with its sender
    and round."""

    sender: int
    round: int
    message: AssignmentMessage | None


def encode_cdr(message: AssignmentMessage, key: FleetKey | None = None) -> bytes:
    """The message as a serialized Float64MultiArray (publish it raw); with the fleet `key`, its label carries the
    authenticator."""
    return _signed(_values(message, 0), HEADER_SIZE + len(message.listed), key)


def encode_silent_cdr(sender: int, round_: int, epoch: int = 0, key: FleetKey | None = None) -> bytes:
    """A lockstep robot's silent round: no message of the protocol, only that it sends none this round."""
    values = np.array([FORMAT_VERSION, sender, epoch, 0, round_, 0, 0, 0, 0, SILENT], dtype=np.float64)
    return _signed(values, HEADER_SIZE, key)


def _signed(values: np.ndarray, data_offset: int, key: FleetKey | None) -> bytes:
    label = ENTRIES_LABEL if key is None else key.label(KIND, ENTRIES_LABEL, values)
    return cdr.float64_multi_array_to_cdr(values, label, data_offset)


def _values(message: AssignmentMessage, flags: int) -> np.ndarray:
    header = [FORMAT_VERSION, message.sender, message.epoch, message.generation, message.round, message.digest,
              message.known, len(message.listed), len(message.entries), flags]
    entries = np.asarray(message.entries, dtype=np.float64).reshape(-1, ENTRY_VALUES)  # (id, stamp, gone, x, y,
    # generation, claim) rows
    return np.concatenate([np.asarray(header, dtype=np.float64), np.asarray(message.listed, dtype=np.float64),
                           entries.ravel()])


def decode_cdr(data: bytes, spec: ProtocolSpec, num_robots: int, key: FleetKey | None = None) -> Received:
    """A received message (raw CDR bytes) checked against the protocol `spec` and a swarm of `num_robots`;
    AssignmentRejected with the reason otherwise. With the fleet `key`, a message without its valid
    authenticator is refused (AssignmentRefused) before anything else is read."""
    try:
        label, values = cdr.float64_multi_array_parts(data)
    except cdr.CdrError as error:
        raise AssignmentRejected(f"assignment message is not a Float64MultiArray: {error}") from None
    if key is not None:
        try:
            key.check(KIND, label, values)
        except Refused as refused:
            raise AssignmentRefused(refused) from None
    return decode_values(values, spec, num_robots)


def decode_values(values: np.ndarray, spec: ProtocolSpec, num_robots: int) -> Received:
    """`decode_cdr` of the message's float64 values."""
    values = np.asarray(values, dtype=np.float64)
    if HEADER_SIZE <= values.size <= HEADER_SIZE + spec.links + GOAL_LINKS:  # no entries (a keep-alive, a silent
        # round): a header and links, checked on plain floats; anything amiss is left to the checks below
        plain = values.tolist()
        head, links = plain[:HEADER_SIZE], plain[HEADER_SIZE:]
        if (head[0] == FORMAT_VERSION and all(math.isfinite(v) and v == int(v) and v >= 0 for v in head[1:])
                and head[7] == len(links) and head[8] == 0 and head[1] < num_robots and head[2] <= DIGEST_MASK
                and head[5] <= DIGEST_MASK
                and all(math.isfinite(v) and v == int(v) and 0 <= v < num_robots for v in links)):
            _, sender, epoch, generation, round_, digest, known, _, _, flags = (int(v) for v in head)
            if flags & SILENT:
                return Received(sender, round_, None)
            return Received(sender, round_, AssignmentMessage(sender, epoch, generation, round_, digest, known,
                                                              tuple(int(v) for v in links), np.zeros((0, ENTRY_VALUES))))
    if values.size < HEADER_SIZE:
        raise AssignmentRejected(f"assignment message of {values.size} values, shorter than its {HEADER_SIZE}-value header")
    if not np.isfinite(values).all():
        raise AssignmentRejected("assignment message holds a value that is not finite")
    head = values[:HEADER_SIZE]
    if head[0] != FORMAT_VERSION:
        raise AssignmentRejected(f"assignment message format {head[0]:g}, this node reads format {FORMAT_VERSION}")
    if not (head == np.rint(head)).all() or (head[1:] < 0).any():
        raise AssignmentRejected("assignment message header holds a value that is no integer >= 0")
    _, sender, epoch, generation, round_, digest, known, listed, entries, flags = (int(v) for v in head)
    if sender >= num_robots:
        raise AssignmentRejected(f"assignment message from robot_{sender}, the swarm has robots 0..{num_robots - 1}")
    if flags & SILENT:
        return Received(sender, round_, None)
    if epoch > DIGEST_MASK or digest > DIGEST_MASK:
        raise AssignmentRejected(f"assignment message from robot_{sender} has an epoch or digest of more than 52 bits")
    if listed > spec.links + GOAL_LINKS or entries > spec.slots:
        raise AssignmentRejected(f"assignment message from robot_{sender} lists {listed} links and {entries} entries, "
                                 f"the protocol sends at most {spec.links + GOAL_LINKS} and {spec.slots}")
    if values.size != HEADER_SIZE + listed + ENTRY_VALUES * entries:
        raise AssignmentRejected(f"assignment message from robot_{sender} has {values.size} values, its header "
                                 f"announces {HEADER_SIZE + listed + ENTRY_VALUES * entries}")
    links = values[HEADER_SIZE:HEADER_SIZE + listed]
    table = values[HEADER_SIZE + listed:].reshape(entries, ENTRY_VALUES)
    integral = np.concatenate([links, table[:, [0, 2, 5, 6]].ravel()])
    if not (integral == np.rint(integral)).all():
        raise AssignmentRejected(f"assignment message from robot_{sender} holds a robot id, flag or goal that is no integer")
    if ((links < 0) | (links >= num_robots)).any() or ((table[:, 0] < 0) | (table[:, 0] >= num_robots)).any():
        raise AssignmentRejected(f"assignment message from robot_{sender} names a robot outside 0..{num_robots - 1}")
    if not np.isin(table[:, 2], (0.0, 1.0)).all() or (table[:, 5] < 0).any() or (table[:, 6] < -1).any():
        raise AssignmentRejected(f"assignment message from robot_{sender} has a gone flag other than 0 / 1, or a "
                                 f"negative generation or claim")
    message = AssignmentMessage(sender, epoch, generation, round_, digest, known, tuple(int(j) for j in links),
                                np.ascontiguousarray(table))
    return Received(sender, round_, message)


def check_receiver(received: Received, num_robots: int) -> Received:
    """`received`, or AssignmentRejected when it names a robot outside a swarm of `num_robots` (a message the
    process's shared bus decoded against any swarm size, gpg_ros.topic_bus)."""
    message = received.message
    outside = received.sender >= num_robots or (message is not None and (
        (len(message.entries) > 0 and message.entries[:, 0].max() >= num_robots)
        or (len(message.listed) > 0 and max(message.listed) >= num_robots)))
    if outside:
        raise AssignmentRejected(f"assignment message from robot_{received.sender} names a robot outside the "
                                 f"swarm's {num_robots}")
    return received
