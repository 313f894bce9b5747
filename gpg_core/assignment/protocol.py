"""The assignment protocol: one table of where the robots stood, flooded, and one plan solved from it.

Every robot keeps a table with an entry per robot it has heard of, directly or
relayed: e_j = (stamp t_j, gone g_j, x_j, y_j), where robot j stood (m) when it
joined the goal list in force (the *epoch*), made at time t_j (s) of j's own
clock. Two entries of one robot merge by one rule, the lexicographically
greater (t_j, g_j, x_j, y_j) wins, so tables only grow towards one fixed point
(max-consensus). Only robot j makes an entry with a new stamp: when it joins
the epoch, and again, where it stands then, when it hears itself marked gone.
Any robot marks an entry gone (same stamp, g = 1) when the robot is one of its
`links` nearest within the communication radius and has sent nothing for
`silent_after_s`.

Each round a robot sends one message: its `links` nearest (the receiver uses a
message when either names the other: links are symmetric), its table's digest,
and `slots` entries: those that changed at it since it last sent them, oldest
change first, then, while a robot it heard in the last `keepalive_every` rounds
reports another digest, the rest of its table in turn. So every entry reaches
every robot of a connected group (a flood, about D + N / slots rounds for N
robots over D hops), and the rotation repairs what was lost. A robot with
nothing to tell sends a message of no entries every `keepalive_every` rounds.

A robot's table stands *quiet* when it has not changed and every robot it heard
reports its digest for `quiet_rounds` rounds in a row; it then plans
(gpg_core.assignment.plan). Robots with one digest hold one table and solve
one plan, so once the messages of a connected group settle, each goal has one
holder and every goal a holder while robots suffice. The message size is
bounded whatever N is (`message_values`).

Everything works on rows [B, Q] of robots and their tables [B, Q, N] over the N
robot ids of a scene: every robot of B scenes at once (gpg-eval, training), or
one robot (B = Q = 1, robot_agent), the same function either way. Time is
passed in (`now`, s); rounds come every `round_time_s` of it.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np

from gpg_core.assignment.links import GOAL_LINKS, links_of

DIGEST_BITS = 52  # digests and epoch ids travel as float64 integers: exact below 2^53
DIGEST_MASK = (1 << DIGEST_BITS) - 1
NO_DIGEST = -1
ROTATION_KEY = 1 << 50  # slot keys: fresh entries below, the rotation above, nothing at NOTHING
NOTHING = np.iinfo(np.int64).max


@dataclass(frozen=True)
class ProtocolSpec:
    """The protocol's constants (policy.json `assignment`; times in s).

    Attributes:
        round_time_s: time between a robot's rounds; gpg-eval charges each round this much simulated time.
        links: k: a robot listens to its k nearest robots within the communication radius (and to those that
            name it among theirs).
        slots: table entries one message carries.
        quiet_rounds: rounds a table must stand quiet before its robot plans.
        keepalive_every: a robot with nothing to tell sends every this many rounds.
        silent_after_s: a linked robot unheard this long is marked gone.
    """

    round_time_s: float = 0.02
    links: int = 8
    slots: int = 32
    quiet_rounds: int = 3
    keepalive_every: int = 3
    silent_after_s: float = 0.6

    def __post_init__(self) -> None:
        problems = [f"{name} {value!r}, expected a number > 0" for name, value in
                    (("round_time_s", self.round_time_s), ("silent_after_s", self.silent_after_s))
                    if not (isinstance(value, (int, float)) and value > 0 and np.isfinite(value))]
        problems += [f"{name} {value!r}, expected an integer >= 1" for name, value in
                     (("links", self.links), ("slots", self.slots), ("quiet_rounds", self.quiet_rounds),
                      ("keepalive_every", self.keepalive_every))
                     if not (isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value >= 1)]
        if problems:
            raise ValueError("assignment: " + "; ".join(problems))

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "ProtocolSpec":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"assignment: unknown key {unknown[0]!r} (known: {', '.join(sorted(known))})")
        values = {key: (float(value) if key.endswith("_s") and isinstance(value, int) and not isinstance(value, bool)
                        else value) for key, value in data.items()}
        return cls(**values)

    def rounds_per_step(self, dt: float) -> int:
        """Rounds in a control step of dt (s): dt / round_time_s, which must be a whole number."""
        ratio = dt / self.round_time_s
        rounds = int(round(ratio))
        if rounds < 1 or abs(ratio - rounds) > 1e-6 * ratio:
            raise ValueError(f"assignment round_time_s {self.round_time_s:g} s does not divide the control "
                             f"step dt {dt:g} s into whole rounds")
        return rounds


def message_values(spec: ProtocolSpec) -> int:
    """The most float64 values of one message on the wire (gpg_msgs_py.assignment): a header, the links,
    `slots` entries of 5 values. Independent of N."""
    return 9 + spec.links + GOAL_LINKS + 5 * spec.slots


@dataclass
class ProtocolState:
    """Rows [B, Q] of robots and their tables [B, Q, N] (N robot ids). See the module docstring.

    ids: each row's robot id; epoch: its goal list's id (-1: none yet); generation: of its entries within the
    epoch; round: its rounds so far.
    stamp (s, -inf: unknown), gone, xy (m): the table. fresh: changed, not yet sent; changed_at: the round it
    last changed. digest: of the known entries. heard_at (s, -inf: never): the last message of each robot, any
    epoch; heard_digest, heard_round: the sync_token of the last one used and this row's round then.
    listed_since (s, nan: not linked now): since when each robot has been one of its links. cursor: the next
    entry of the rotation. quiet: rounds in a row it stood quiet. plan_digest (NO_DIGEST: none), plan_goal
    (-1: none, a spare), planned: the last plan of this epoch."""

    ids: np.ndarray
    epoch: np.ndarray
    generation: np.ndarray
    round: np.ndarray
    stamp: np.ndarray
    gone: np.ndarray
    xy: np.ndarray
    fresh: np.ndarray
    changed_at: np.ndarray
    digest: np.ndarray
    heard_at: np.ndarray
    heard_digest: np.ndarray
    heard_round: np.ndarray
    listed_since: np.ndarray
    cursor: np.ndarray
    quiet: np.ndarray
    plan_digest: np.ndarray
    plan_goal: np.ndarray
    planned: np.ndarray

    @classmethod
    def empty(cls, ids: np.ndarray, num_ids: int) -> "ProtocolState":
        """Rows of robots `ids` [B, Q] that have heard nothing, in no epoch, over tables of `num_ids` robots."""
        ids = np.asarray(ids, dtype=np.int64)
        batch, rows = ids.shape
        table = (batch, rows, num_ids)
        return cls(ids=ids.copy(), epoch=np.full((batch, rows), -1, dtype=np.int64),
                   generation=np.zeros((batch, rows), dtype=np.int64), round=np.zeros((batch, rows), dtype=np.int64),
                   stamp=np.full(table, -np.inf), gone=np.zeros(table, dtype=bool), xy=np.zeros(table + (2,)),
                   fresh=np.zeros(table, dtype=bool), changed_at=np.zeros(table, dtype=np.int64),
                   digest=np.zeros((batch, rows), dtype=np.int64), heard_at=np.full(table, -np.inf),
                   heard_digest=np.full(table, NO_DIGEST, dtype=np.int64),
                   heard_round=np.full(table, -(1 << 40), dtype=np.int64), listed_since=np.full(table, np.nan),
                   cursor=np.zeros((batch, rows), dtype=np.int64), quiet=np.zeros((batch, rows), dtype=np.int64),
                   plan_digest=np.full((batch, rows), NO_DIGEST, dtype=np.int64),
                   plan_goal=np.full((batch, rows), -1, dtype=np.int64), planned=np.zeros((batch, rows), dtype=bool))

    def begin_epoch(self, epoch, rows: np.ndarray | None = None) -> None:
        """Rows `rows` [B, Q] bool (default all) join goal list `epoch` (an id for all, or [B] / [B, Q]): their
        tables and plans start empty (each makes its own entry at its next round). What was heard of the robots
        stays."""
        rows = np.ones(self.ids.shape, dtype=bool) if rows is None else np.asarray(rows, dtype=bool)
        epoch = np.asarray(epoch, dtype=np.int64)
        epoch = np.broadcast_to(epoch[:, None] if epoch.ndim == 1 else epoch, self.ids.shape)
        self.epoch = np.where(rows, epoch, self.epoch)
        self.generation = np.where(rows, 0, self.generation)
        wide = rows[..., None]
        self.stamp = np.where(wide, -np.inf, self.stamp)
        self.gone &= ~wide
        self.fresh &= ~wide
        self.digest = np.where(rows, 0, self.digest)
        self.heard_digest = np.where(wide, NO_DIGEST, self.heard_digest)
        self.quiet = np.where(rows, 0, self.quiet)
        self.plan_digest = np.where(rows, NO_DIGEST, self.plan_digest)
        self.plan_goal = np.where(rows, -1, self.plan_goal)
        self.planned &= ~rows


@dataclass
class Messages:
    """One message per row [B, Q] (absent where `sent` is False): sender id, epoch, generation, the sender's round, digest
    and count of known entries, its links [B, Q, links] (-1: none), and its entries [B, Q, slots]
    (slot_id -1: empty; slot_stamp s, slot_gone, slot_xy m)."""

    sender: np.ndarray
    sent: np.ndarray
    epoch: np.ndarray
    generation: np.ndarray
    round: np.ndarray
    digest: np.ndarray
    known: np.ndarray
    listed: np.ndarray
    slot_id: np.ndarray
    slot_stamp: np.ndarray
    slot_gone: np.ndarray
    slot_xy: np.ndarray

    @classmethod
    def none(cls, batch: int, senders: int, spec: ProtocolSpec) -> "Messages":
        """[B, senders] rows that sent nothing."""
        shape = (batch, senders)
        return cls(sender=np.zeros(shape, dtype=np.int64), sent=np.zeros(shape, dtype=bool),
                   epoch=np.full(shape, -1, dtype=np.int64), generation=np.zeros(shape, dtype=np.int64),
                   round=np.zeros(shape, dtype=np.int64),
                   digest=np.zeros(shape, dtype=np.int64), known=np.zeros(shape, dtype=np.int64),
                   listed=np.full(shape + (spec.links + GOAL_LINKS,), -1, dtype=np.int64),
                   slot_id=np.full(shape + (spec.slots,), -1, dtype=np.int64),
                   slot_stamp=np.zeros(shape + (spec.slots,)), slot_gone=np.zeros(shape + (spec.slots,), dtype=bool),
                   slot_xy=np.zeros(shape + (spec.slots, 2)))


def _mix(z: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser on uint64 arrays (wrapping arithmetic)."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def entry_hash(ids: np.ndarray, stamp: np.ndarray, gone: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """int64 hash (DIGEST_BITS bits) of entries: robot id, stamp (s), gone, xy (m), elementwise; a table's digest
    is the XOR of its known entries' hashes, so it names the table whatever the order it was learnt in."""
    with np.errstate(over="ignore"):
        bits = [np.ascontiguousarray(a, dtype=np.float64).view(np.uint64) for a in (stamp, xy[..., 0], xy[..., 1])]
        z = _mix(np.asarray(ids, dtype=np.uint64) * np.uint64(0x9E3779B97F4A7C15) + np.asarray(gone, dtype=np.uint64))
        for part in bits:
            z = _mix(z ^ part)
    return (z & np.uint64(DIGEST_MASK)).astype(np.int64)


def goal_list_id(goals: np.ndarray) -> int:
    """The epoch id of a goal list [M, 2] (m): a DIGEST_BITS-bit hash of its float64 values and order, so
    every robot names the list it has alike without a count of the lists before it."""
    goals = np.ascontiguousarray(goals, dtype=np.float64).reshape(-1, 2)
    index = np.arange(len(goals))
    hashes = entry_hash(index, goals[:, 0], np.zeros(len(goals), dtype=bool),
                        np.stack([goals[:, 1], np.zeros(len(goals))], -1))
    folded = int(np.bitwise_xor.reduce(hashes)) if len(goals) else 0
    return int(entry_hash(np.array([len(goals)]), np.array([float(folded)]), np.array([False]), np.zeros((1, 2)))[0])


def sync_token(digest: np.ndarray, generation: np.ndarray) -> np.ndarray:
    """What two robots compare to know they hold one table: the digest of its entries with its generation."""
    generation = np.asarray(generation, dtype=np.int64)
    salt = entry_hash(np.full(generation.shape, -1), generation.astype(np.float64), np.zeros(generation.shape, bool),
                      np.zeros(generation.shape + (2,)))
    return np.asarray(digest, dtype=np.int64) ^ np.where(generation > 0, salt, 0)


def _newer(stamp_a, gone_a, xy_a, stamp_b, gone_b, xy_b) -> np.ndarray:
    """Entry a wins over entry b: (stamp, gone, x, y) lexicographically greater, elementwise."""
    return ((stamp_a > stamp_b) | ((stamp_a == stamp_b) & ((gone_a & ~gone_b) | ((gone_a == gone_b) & (
        (xy_a[..., 0] > xy_b[..., 0]) | ((xy_a[..., 0] == xy_b[..., 0]) & (xy_a[..., 1] > xy_b[..., 1])))))))


def protocol_round(spec: ProtocolSpec, state: ProtocolState, inbox: Messages, delivered: np.ndarray,
                   positions: np.ndarray, now: float, comm_radius: float, active: np.ndarray | None = None,
                   targets: np.ndarray | None = None) -> Messages:
    """One round of rows `state` [B, Q] at time `now` (s): hear, merge, mark the silent gone, send. Updates
    `state` in place and returns the rows' messages.

    Args:
        inbox: the messages the rows may hear, one per sender id [B, N] (a sender's row n is robot n).
        delivered: [B, Q, N] whether sender n's message reached row q (a lost or unsent one: False).
        positions: [B, N, 2] robot positions as the rows sense them, m (their links, their own entry).
        active: [B, Q] rows that take part in this round (default all); the others change nothing and send
            nothing (a stopped robot, one not yet switched on).
        targets: [B, Q, 2] the goal each row holds, m (nan: none; gpg_core.assignment.links).
    """
    batch, rows = state.ids.shape
    num_ids = state.stamp.shape[2]
    active = np.ones((batch, rows), dtype=bool) if active is None else np.asarray(active, dtype=bool)
    round_now = state.round.copy()
    links = links_of(positions, state.ids, spec.links, comm_radius, targets)  # B x Q x (k + GOAL_LINKS)
    linked = np.zeros((batch, rows, num_ids), dtype=bool)
    b_l, q_l, slot_l = np.nonzero(links >= 0)
    linked[b_l, q_l, links[b_l, q_l, slot_l]] = True
    linked &= active[..., None]

    # hear: any message proves its sender alive; those of this epoch over a link are used
    b, q, n = np.nonzero(delivered & inbox.sent[:, None, :] & active[..., None])
    state.heard_at[b, q, n] = now
    names_me = (inbox.listed[b, n] == state.ids[b, q][:, None]).any(-1)
    use = (inbox.epoch[b, n] == state.epoch[b, q]) & (linked[b, q, n] | names_me) & (state.epoch[b, q] >= 0)
    b, q, n = b[use], q[use], n[use]
    state.heard_digest[b, q, n] = sync_token(inbox.digest[b, n], inbox.generation[b, n])
    state.heard_round[b, q, n] = round_now[b, q]
    heard_generation = np.full((batch, rows), -1, dtype=np.int64)
    np.maximum.at(heard_generation, (b, q), inbox.generation[b, n])
    changed = np.zeros((batch, rows), dtype=bool)
    known_before, live_before = np.isfinite(state.stamp), np.isfinite(state.stamp) & ~state.gone
    _merge(state, inbox, b, q, n, round_now, changed)
    in_epoch = active & (state.epoch >= 0)

    # the silent: linked robots with a live entry unheard for silent_after_s since they were linked or heard
    since = state.listed_since
    state.listed_since = np.where(linked, np.where(np.isnan(since), now, since), np.nan)
    silent = (linked & in_epoch[..., None] & np.isfinite(state.stamp) & ~state.gone
              & (now - np.fmax(state.listed_since, state.heard_at) >= spec.silent_after_s - 1e-9))
    if silent.any():
        b, q, e = np.nonzero(silent)
        _set_entries(state, b, q, e, state.stamp[b, q, e], np.ones(len(b), dtype=bool), state.xy[b, q, e],
                     round_now, changed)

    # a new generation: a robot that has planned and learns of robots it did not know (groups that meet, a
    # robot switched on) or of one gone starts it; the others take it up from its messages
    own = state.ids
    members_changed = ((np.isfinite(state.stamp) & ~known_before) | (live_before & state.gone)).any(-1)
    generation = np.maximum(state.generation, heard_generation)
    generation = np.where(in_epoch & state.planned & members_changed, generation + 1, generation)
    advanced = in_epoch & (generation > state.generation)
    state.generation = np.where(in_epoch, generation, state.generation)

    # own entry: made at the first round of an epoch and anew, where it stands, at each new generation and
    # when it hears itself marked gone
    own_stamp = np.take_along_axis(state.stamp, own[..., None], 2)[..., 0]
    own_gone = np.take_along_axis(state.gone, own[..., None], 2)[..., 0]
    renew = in_epoch & (~np.isfinite(own_stamp) | own_gone | advanced)
    if renew.any():
        b, q = np.nonzero(renew)
        e = own[b, q]
        new_stamp = np.where(np.isfinite(own_stamp[b, q]), np.maximum(now, np.nextafter(own_stamp[b, q], np.inf)), now)
        _set_entries(state, b, q, e, new_stamp, np.zeros(len(b), dtype=bool), positions[b, e], round_now, changed)

    recent = state.heard_round >= (round_now - spec.keepalive_every)[..., None]
    token = sync_token(state.digest, state.generation)
    out_of_sync = (recent & (state.heard_digest != token[..., None])).any(-1) & in_epoch
    state.quiet = np.where(active, np.where(changed | out_of_sync, 0, state.quiet + 1), state.quiet)
    outbox = _send(spec, state, links, out_of_sync, in_epoch, round_now)
    state.round = np.where(active, round_now + 1, state.round)
    return outbox


def _merge(state: ProtocolState, inbox: Messages, b, q, n, round_now, changed) -> None:
    """Merge the entries of sender n's message into row (b, q)'s table, for every used (b, q, n)."""
    if not len(b):
        return
    slots = inbox.slot_id.shape[2]
    b, q, n = (np.repeat(a, slots) for a in (b, q, n))
    s = np.tile(np.arange(slots), len(b) // slots)
    e = inbox.slot_id[b, n, s]
    valid = e >= 0
    b, q, n, s, e = b[valid], q[valid], n[valid], s[valid], e[valid]
    if not len(b):
        return
    stamp, gone, xy = inbox.slot_stamp[b, n, s], inbox.slot_gone[b, n, s], inbox.slot_xy[b, n, s]
    rows, num_ids = state.ids.shape[1], state.stamp.shape[2]
    key = (b * rows + q) * num_ids + e
    order = np.lexsort((xy[:, 1], xy[:, 0], gone, stamp, key))  # per (row, entry), the winner last
    key = key[order]
    last = np.r_[key[1:] != key[:-1], True]
    pick = order[last]
    b, q, e = b[pick], q[pick], e[pick]
    stamp, gone, xy = stamp[pick], gone[pick], xy[pick]
    wins = _newer(stamp, gone, xy, state.stamp[b, q, e], state.gone[b, q, e], state.xy[b, q, e])
    _set_entries(state, b[wins], q[wins], e[wins], stamp[wins], gone[wins], xy[wins], round_now, changed)


def _set_entries(state: ProtocolState, b, q, e, stamp, gone, xy, round_now, changed) -> None:
    """Write entries (b, q, e) and keep the digest: XOR out the old entry's hash (if known), XOR in the new."""
    if not len(b):
        return
    old_known = np.isfinite(state.stamp[b, q, e])
    old = entry_hash(e, state.stamp[b, q, e], state.gone[b, q, e], state.xy[b, q, e])
    new = entry_hash(e, stamp, gone, xy)
    np.bitwise_xor.at(state.digest, (b, q), np.where(old_known, old, 0) ^ new)
    state.stamp[b, q, e], state.gone[b, q, e], state.xy[b, q, e] = stamp, gone, xy
    state.fresh[b, q, e] = True
    state.changed_at[b, q, e] = round_now[b, q]
    changed[b, q] = True


def _send(spec: ProtocolSpec, state: ProtocolState, links, out_of_sync, in_epoch, round_now) -> Messages:
    """The rows' messages: fresh entries oldest change first, then (out of sync) the rotation from the cursor."""
    batch, rows, num_ids = state.stamp.shape
    entry = np.arange(num_ids)
    known = np.isfinite(state.stamp)
    fresh = state.fresh & known
    sends = in_epoch & (fresh.any(-1) | out_of_sync | (round_now % spec.keepalive_every == 0))
    rotating = known & ~fresh & (out_of_sync & sends)[..., None]
    key = np.where(fresh & sends[..., None], state.changed_at * num_ids + entry,
                   np.where(rotating, ROTATION_KEY + (entry - state.cursor[..., None]) % num_ids, NOTHING))
    count = min(spec.slots, num_ids)
    pick = (np.argpartition(key, count - 1, axis=-1)[..., :count] if count < num_ids
            else np.broadcast_to(entry, key.shape).copy())
    pick = np.take_along_axis(pick, np.argsort(np.take_along_axis(key, pick, -1), axis=-1, kind="stable"), -1)
    picked_key = np.take_along_axis(key, pick, -1)
    valid = picked_key < NOTHING
    outbox = Messages.none(batch, rows, spec)
    width = pick.shape[-1]
    outbox.sender, outbox.sent, outbox.epoch = state.ids.copy(), sends, state.epoch.copy()
    outbox.generation = state.generation.copy()
    outbox.round, outbox.digest = round_now.copy(), state.digest.copy()
    outbox.known = known.sum(-1)
    outbox.listed = links.copy()
    outbox.slot_id[..., :width] = np.where(valid, pick, -1)
    outbox.slot_stamp[..., :width] = np.where(valid, np.take_along_axis(state.stamp, pick, -1), 0.0)
    outbox.slot_gone[..., :width] = valid & np.take_along_axis(state.gone, pick, -1)
    outbox.slot_xy[..., :width, :] = np.where(valid[..., None], np.take_along_axis(state.xy, pick[..., None], 2), 0.0)
    b, q, s = np.nonzero(valid)
    state.fresh[b, q, pick[b, q, s]] = False
    rotated = valid & (picked_key >= ROTATION_KEY)
    if rotated.any():  # slots are in key order, so the rotation's last sent is its last slot
        last_slot = width - 1 - np.argmax(rotated[..., ::-1], axis=-1)
        last = np.take_along_axis(pick, last_slot[..., None], -1)[..., 0]
        state.cursor = np.where(rotated.any(-1), (last + 1) % num_ids, state.cursor)
    return outbox
