"""The assignment protocol: one table of where the robots stand and what they hold, flooded; one plan from it.

Every robot keeps a table with an entry per robot it has heard of, directly or
relayed: e_j = (stamp t_j, gone g_j, x_j, y_j, generation G_j, claim c_j):
where robot j stood (m) when it made the entry at time t_j (s) of its own clock,
in which generation, and the goal it then held (-1: none). Two entries of one
robot merge by one rule, the one of the greater (t_j, g_j, x_j, y_j, G_j, c_j)
wins (lexicographic), so tables only grow towards one fixed point
(max-consensus). Only robot j makes an entry with a new stamp: when it joins the
goal list in force (the *epoch*), when it hears itself marked gone, when it
starts or takes up a new generation (where it stands then), and when the goal
it holds changes (where its last entry put it). Any robot marks an entry gone
(same stamp, g = 1) when the robot is one of its `links` nearest within the
communication radius for `silent_after_s` in all since it last sent anything,
and when the robot claims a goal this robot sees empty long after the claimant
should have reached it (`_overdue_claims`): a claim never holds a goal for good.

Generations. A robot that has planned and then learns of a robot its table did
not hold (a group it meets, a robot switched on) or of one gone starts a new
generation, (count + 1, its id) over the greatest it knows (`generation_id`);
every message carries the sender's, and a robot that hears a greater one takes
it up. At each generation a robot makes its entry anew where it stands: the
robots that hear of it (a connected group) plan from where they are, and the
goals held by robots of other generations (known, out of reach) stay theirs
(gpg_core.assignment.plan).

Each round a robot sends one message: its links (the receiver uses a message
when either names the other: links are symmetric), its generation and table
digest, and `slots` entries: those that changed at it since it last sent them,
oldest change first, then, while a robot it heard in the last
`keepalive_every` rounds reports another digest or generation, the rest of its
table in turn. So every entry reaches every robot of a connected group (a
flood, about D + N / slots rounds for N robots over D hops), and the rotation
repairs what was lost. A robot with nothing to tell sends a message of no
entries every `keepalive_every` rounds.

A robot's table stands *quiet* when it has not changed and every robot it heard
reports its digest and generation for `quiet_rounds` rounds in a row; it then
plans. Robots with one table solve one plan, so once the messages of a
connected group settle, each goal has one holder and every goal a holder while
robots suffice. The message size is bounded whatever N is (`message_values`).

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
GENERATION_BASE = 1 << 20  # generation id = count * GENERATION_BASE + the id of the robot that started it
ROTATION_KEY = 1 << 50  # slot keys: fresh entries below, the rotation above, nothing at NOTHING
NOTHING = np.iinfo(np.int64).max
ENTRY_VALUES = 7  # values per entry on the wire: id, stamp, gone, x, y, generation, claim
OCCUPIED_M = 0.2  # m: a robot this near a goal stands on it (a claim made elsewhere yields to it)
CLAIM_SLACK_S = 2.0  # s past the time a claimant should have reached its goal before an unkept claim is overdue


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
                    if not (isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0
                            and np.isfinite(value))]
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
    """The most float64 values of one message on the wire (gpg_msgs_py.assignment): a header of 10, the links,
    `slots` entries of ENTRY_VALUES. Independent of N."""
    return 10 + spec.links + GOAL_LINKS + ENTRY_VALUES * spec.slots


def generation_id(count, starter) -> np.ndarray:
    """The id of the generation `count` started by robot `starter`: ordered by count, then starter."""
    return np.asarray(count, dtype=np.int64) * GENERATION_BASE + np.asarray(starter, dtype=np.int64)


@dataclass
class Entries:
    """Table entries, elementwise over any shape S: stamp [S] (s, -inf: unknown), gone [S], xy [S, 2] (m),
    generation [S], claim [S] (goal, -1: none)."""

    stamp: np.ndarray
    gone: np.ndarray
    xy: np.ndarray
    generation: np.ndarray
    claim: np.ndarray

    @classmethod
    def unknown(cls, shape: tuple) -> "Entries":
        return cls(np.full(shape, -np.inf), np.zeros(shape, dtype=bool), np.zeros(shape + (2,)),
                   np.zeros(shape, dtype=np.int64), np.full(shape, -1, dtype=np.int64))

    def __getitem__(self, index) -> "Entries":
        return Entries(self.stamp[index], self.gone[index], self.xy[index], self.generation[index], self.claim[index])

    def __setitem__(self, index, value: "Entries") -> None:
        self.stamp[index], self.gone[index], self.xy[index] = value.stamp, value.gone, value.xy
        self.generation[index], self.claim[index] = value.generation, value.claim

    def where(self, mask: np.ndarray, other: "Entries") -> "Entries":
        """These entries where `mask`, else `other`'s."""
        return Entries(np.where(mask, self.stamp, other.stamp), np.where(mask, self.gone, other.gone),
                       np.where(mask[..., None], self.xy, other.xy), np.where(mask, self.generation, other.generation),
                       np.where(mask, self.claim, other.claim))

    @property
    def known(self) -> np.ndarray:
        return np.isfinite(self.stamp)

    @property
    def alive(self) -> np.ndarray:
        return np.isfinite(self.stamp) & ~self.gone

    def beats(self, other: "Entries") -> np.ndarray:
        """Elementwise: these entries win over `other`'s by the merge rule."""
        keys = [(self.stamp, other.stamp), (self.gone.astype(np.int64), other.gone.astype(np.int64)),
                (self.xy[..., 0], other.xy[..., 0]), (self.xy[..., 1], other.xy[..., 1]),
                (self.generation, other.generation), (self.claim, other.claim)]
        wins = np.zeros(self.stamp.shape, dtype=bool)
        tied = np.ones(self.stamp.shape, dtype=bool)
        for mine, theirs in keys:
            wins |= tied & (mine > theirs)
            tied &= mine == theirs
        return wins

    def hashes(self, ids) -> np.ndarray:
        """int64 hash (DIGEST_BITS bits) of each entry with its robot id; a table's digest is the XOR over its
        known entries, so it names the table whatever the order it was learnt in."""
        return entry_hash(ids, self.stamp, self.gone, self.xy, self.generation, self.claim)


def _mix(z: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser on uint64 arrays (wrapping arithmetic)."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def entry_hash(ids, stamp, gone, xy, generation=0, claim=-1) -> np.ndarray:
    """int64 hash (DIGEST_BITS bits) of entries: robot id, stamp (s), gone, xy (m), generation, claim,
    elementwise (broadcast)."""
    ids, stamp, gone, generation, claim = np.broadcast_arrays(ids, stamp, gone, generation, claim)
    with np.errstate(over="ignore"):
        z = _mix(np.asarray(ids, dtype=np.int64).astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15)
                 + np.asarray(gone, dtype=np.uint64))
        for part in (stamp, xy[..., 0], xy[..., 1]):
            z = _mix(z ^ np.array(part, dtype=np.float64).view(np.uint64))
        for part in (generation, claim):
            z = _mix(z ^ np.asarray(part, dtype=np.int64).astype(np.uint64))
    return (z & np.uint64(DIGEST_MASK)).astype(np.int64)


def goal_list_id(goals: np.ndarray) -> int:
    """The epoch id of a goal list [M, 2] (m): a DIGEST_BITS-bit hash of its float64 values and order, so
    every robot names the list it has alike without a count of the lists before it."""
    goals = np.ascontiguousarray(goals, dtype=np.float64).reshape(-1, 2)
    index = np.arange(len(goals))
    hashes = entry_hash(index, goals[:, 0], False, np.stack([goals[:, 1], np.zeros(len(goals))], -1))
    folded = int(np.bitwise_xor.reduce(hashes)) if len(goals) else 0
    return int(entry_hash(len(goals), float(folded), False, np.zeros(2)))


def sync_token(digest, generation) -> np.ndarray:
    """What two robots compare to know they hold one table: its digest with its generation."""
    generation = np.asarray(generation, dtype=np.int64)
    salt = entry_hash(-1, generation.astype(np.float64), False, np.zeros(generation.shape + (2,)))
    return np.asarray(digest, dtype=np.int64) ^ np.where(generation > 0, salt, 0)


@dataclass
class ProtocolState:
    """Rows [B, Q] of robots and their tables [B, Q, N] (N robot ids). See the module docstring.

    ids: each row's robot id; epoch: its goal list's id (-1: none yet); generation: its generation id; round:
    its rounds so far. table: Entries [B, Q, N]; fresh: changed, not yet sent; changed_at: the round it last
    changed; digest: of the known entries. heard_at (s, -inf: never): the last message of each robot, any
    epoch; heard_token, heard_round: the sync_token of the last one used and this row's round then.
    unheard (s): how long each robot has been one of its links since it last heard it; last_now (s, nan: none):
    the time of its last round. cursor: the next
    entry of the rotation. quiet: rounds in a row it stood quiet. plan_key (NO_DIGEST: none), plan_goal (-1:
    none, a spare), planned: the last plan of this epoch (gpg_core.assignment.plan)."""

    ids: np.ndarray
    epoch: np.ndarray
    generation: np.ndarray
    round: np.ndarray
    table: Entries
    fresh: np.ndarray
    changed_at: np.ndarray
    digest: np.ndarray
    heard_at: np.ndarray
    heard_token: np.ndarray
    heard_round: np.ndarray
    unheard: np.ndarray
    last_now: np.ndarray
    cursor: np.ndarray
    quiet: np.ndarray
    plan_key: np.ndarray
    plan_goal: np.ndarray
    planned: np.ndarray

    @classmethod
    def empty(cls, ids: np.ndarray, num_ids: int) -> "ProtocolState":
        """Rows of robots `ids` [B, Q] that have heard nothing, in no epoch, over tables of `num_ids` robots."""
        ids = np.asarray(ids, dtype=np.int64)
        rows, table = ids.shape, ids.shape + (num_ids,)
        return cls(ids=ids.copy(), epoch=np.full(rows, -1, dtype=np.int64), generation=np.zeros(rows, dtype=np.int64),
                   round=np.zeros(rows, dtype=np.int64), table=Entries.unknown(table),
                   fresh=np.zeros(table, dtype=bool), changed_at=np.zeros(table, dtype=np.int64),
                   digest=np.zeros(rows, dtype=np.int64), heard_at=np.full(table, -np.inf),
                   heard_token=np.full(table, NO_DIGEST, dtype=np.int64),
                   heard_round=np.full(table, -(1 << 40), dtype=np.int64), unheard=np.zeros(table), last_now=np.full(rows, np.nan),
                   cursor=np.zeros(rows, dtype=np.int64), quiet=np.zeros(rows, dtype=np.int64),
                   plan_key=np.full(rows, NO_DIGEST, dtype=np.int64), plan_goal=np.full(rows, -1, dtype=np.int64),
                   planned=np.zeros(rows, dtype=bool))

    def begin_epoch(self, epoch, rows: np.ndarray | None = None) -> None:
        """Rows `rows` [B, Q] bool (default all) join goal list `epoch` (an id for all, or [B] / [B, Q]): their
        tables and plans start empty (each makes its own entry at its next round). What was heard of the robots
        stays."""
        rows = np.ones(self.ids.shape, dtype=bool) if rows is None else np.asarray(rows, dtype=bool)
        epoch = np.asarray(epoch, dtype=np.int64)
        epoch = np.broadcast_to(epoch[:, None] if epoch.ndim == 1 else epoch, self.ids.shape)
        wide = rows[..., None]
        self.epoch = np.where(rows, epoch, self.epoch)
        self.generation = np.where(rows, 0, self.generation)
        self.table = Entries.unknown(self.table.stamp.shape).where(wide, self.table)
        self.fresh &= ~wide
        self.digest = np.where(rows, 0, self.digest)
        self.heard_token = np.where(wide, NO_DIGEST, self.heard_token)
        self.quiet = np.where(rows, 0, self.quiet)
        self.plan_key = np.where(rows, NO_DIGEST, self.plan_key)
        self.plan_goal = np.where(rows, -1, self.plan_goal)
        self.planned &= ~rows

    @property
    def claim(self) -> np.ndarray:
        """[B, Q] the goal each row holds by its plan (-1: none, or no plan yet)."""
        return np.where(self.planned, self.plan_goal, -1)


@dataclass
class Messages:
    """One message per row [B, Q] (absent where `sent` is False): sender id, epoch, generation, the sender's
    round, digest and count of known entries, its links [B, Q, links + GOAL_LINKS] (-1: none), and its entries:
    slot_id [B, Q, slots] (-1: empty) and slots (Entries [B, Q, slots])."""

    sender: np.ndarray
    sent: np.ndarray
    epoch: np.ndarray
    generation: np.ndarray
    round: np.ndarray
    digest: np.ndarray
    known: np.ndarray
    listed: np.ndarray
    slot_id: np.ndarray
    slots: Entries

    @classmethod
    def none(cls, batch: int, senders: int, spec: ProtocolSpec) -> "Messages":
        """[B, senders] rows that sent nothing."""
        shape = (batch, senders)
        return cls(sender=np.zeros(shape, dtype=np.int64), sent=np.zeros(shape, dtype=bool),
                   epoch=np.full(shape, -1, dtype=np.int64), generation=np.zeros(shape, dtype=np.int64),
                   round=np.zeros(shape, dtype=np.int64), digest=np.zeros(shape, dtype=np.int64),
                   known=np.zeros(shape, dtype=np.int64),
                   listed=np.full(shape + (spec.links + GOAL_LINKS,), -1, dtype=np.int64),
                   slot_id=np.full(shape + (spec.slots,), -1, dtype=np.int64), slots=Entries.unknown(shape + (spec.slots,)))


def protocol_round(spec: ProtocolSpec, state: ProtocolState, inbox: Messages, delivered: np.ndarray,
                   positions: np.ndarray, now: float, comm_radius: float, active: np.ndarray | None = None,
                   targets: np.ndarray | None = None, goals: np.ndarray | None = None, v_max: float = 1.0) -> Messages:
    """One round of rows `state` [B, Q] at time `now` (s): hear, merge, mark the silent gone, renew, send.
    Updates `state` in place and returns the rows' messages.

    Args:
        inbox: the messages the rows may hear, one per sender id [B, N] (a sender's row n is robot n).
        delivered: [B, Q, N] whether sender n's message reached row q (a lost or unsent one: False).
        positions: [B, N, 2] robot positions as the rows sense them, m (their links, their own entry).
        active: [B, Q] rows that take part in this round (default all); the others change nothing and send
            nothing (a stopped robot, one not yet switched on).
        targets: [B, Q, 2] the goal each row holds, m (nan: none; gpg_core.assignment.links).
        goals: [B, M, 2] the goal list, m, and v_max (m/s): to see claims that should have been kept by now
            (`_overdue_claims`; None: not looked at).
    """
    batch, rows = state.ids.shape
    num_ids = state.table.stamp.shape[2]
    active = np.ones((batch, rows), dtype=bool) if active is None else np.asarray(active, dtype=bool)
    in_epoch = active & (state.epoch >= 0)
    round_now = state.round.copy()
    links = links_of(positions, state.ids, spec.links, comm_radius, targets)  # B x Q x (k + GOAL_LINKS)
    linked = np.zeros((batch, rows, num_ids), dtype=bool)
    b, q, slot = np.nonzero(links >= 0)
    linked[b, q, links[b, q, slot]] = True
    linked &= active[..., None]
    changed = np.zeros((batch, rows), dtype=bool)
    known_before, alive_before = state.table.known, state.table.alive

    # hear: any message proves its sender alive; those of this epoch over a link are used
    b, q, n = np.nonzero(delivered & inbox.sent[:, None, :] & active[..., None])
    state.heard_at[b, q, n] = now
    names_me = (inbox.listed[b, n] == state.ids[b, q][:, None]).any(-1)
    use = (inbox.epoch[b, n] == state.epoch[b, q]) & (linked[b, q, n] | names_me) & (state.epoch[b, q] >= 0)
    b, q, n = b[use], q[use], n[use]
    state.heard_token[b, q, n] = sync_token(inbox.digest[b, n], inbox.generation[b, n])
    state.heard_round[b, q, n] = round_now[b, q]
    heard_generation = np.full((batch, rows), -1, dtype=np.int64)
    np.maximum.at(heard_generation, (b, q), inbox.generation[b, n])
    _merge(state, inbox, b, q, n, round_now, changed)

    # the silent: robots with a live entry that have been links for silent_after_s in all since last heard
    elapsed = np.where(np.isnan(state.last_now), 0.0, now - state.last_now)[..., None]
    state.unheard = np.where(state.heard_at >= now, 0.0, state.unheard + np.where(linked, elapsed, 0.0))
    state.last_now = np.where(active, now, state.last_now)
    silent = linked & in_epoch[..., None] & state.table.alive & (state.unheard >= spec.silent_after_s - 1e-9)
    if silent.any():
        b, q, e = np.nonzero(silent)
        marked = state.table[b, q, e]
        marked.gone = np.ones(len(b), dtype=bool)
        _write(state, b, q, e, marked, round_now, changed)

    if goals is not None:
        overdue = _overdue_claims(state, positions, goals, now, comm_radius, v_max) & in_epoch[..., None]
        if overdue.any():
            b, q, e = np.nonzero(overdue)
            marked = state.table[b, q, e]
            marked.gone = np.ones(len(b), dtype=bool)
            _write(state, b, q, e, marked, round_now, changed)

    # a new generation where a robot that has planned learns of robots it did not know, of one gone, or of one back
    members_changed = ((state.table.known & ~known_before) | (alive_before != state.table.alive)).any(-1)
    generation = np.maximum(state.generation, heard_generation)
    starts = in_epoch & state.planned & members_changed
    generation = np.where(starts, generation_id(generation // GENERATION_BASE + 1, state.ids), generation)
    advanced = in_epoch & (generation > state.generation)
    state.generation = np.where(in_epoch, generation, state.generation)
    _renew_own(state, positions, now, in_epoch, advanced, round_now, changed)

    token = sync_token(state.digest, state.generation)
    recent = state.heard_round >= (round_now - spec.keepalive_every)[..., None]
    out_of_sync = (recent & (state.heard_token != token[..., None])).any(-1) & in_epoch
    state.quiet = np.where(active, np.where(changed | out_of_sync, 0, state.quiet + 1), state.quiet)
    outbox = _send(spec, state, links, out_of_sync, in_epoch, round_now)
    state.round = np.where(active, round_now + 1, state.round)
    return outbox


def _overdue_claims(state: ProtocolState, positions, goals, now: float, seeing: float, v_max: float) -> np.ndarray:
    """[B, Q, N] the live entries whose claim the row can see unkept when it should have been kept long ago: the
    claimed goal within `seeing` (m) of the row, no robot within OCCUPIED_M of it, and now past the entry's stamp
    + its distance to the goal / v_max + CLAIM_SLACK_S. Such a claimant is stuck, gone where no link could see it
    go, or holds another goal since; marked gone, its goal is planned again (and a live claimant, hearing itself
    gone, makes its entry anew)."""
    table = state.table
    batch, rows, _ = table.stamp.shape
    goal_count = goals.shape[1]
    suspect = table.alive & (table.claim >= 0) & (table.claim < goal_count)
    suspect[np.arange(batch)[:, None], np.arange(rows)[None], state.ids] = False  # (its own claim: it knows)
    b, q, e = np.nonzero(suspect)
    overdue = np.zeros(table.stamp.shape, dtype=bool)
    if not len(b):
        return overdue
    goal_xy = goals[b, table.claim[b, q, e]]
    own_xy = positions[b, state.ids[b, q]]
    due = table.stamp[b, q, e] + np.linalg.norm(table.xy[b, q, e] - goal_xy, axis=-1) / v_max + CLAIM_SLACK_S
    seen = (np.linalg.norm(own_xy - goal_xy, axis=-1) <= seeing) & (now >= due)
    if seen.any():
        b, q, e, goal_xy = b[seen], q[seen], e[seen], goal_xy[seen]
        nearest = np.linalg.norm(positions[b][:, :, :] - goal_xy[:, None], axis=-1).min(axis=1)
        empty = nearest > OCCUPIED_M
        overdue[b[empty], q[empty], e[empty]] = True
    return overdue


def _renew_own(state: ProtocolState, positions, now: float, in_epoch, advanced, round_now, changed) -> None:
    """Each row's own entry: made where it stands at its first round of an epoch, when it hears itself gone
    and at a new generation; re-stamped where it was when the goal it holds differs from the entry's claim."""
    own = state.ids
    b, q = np.nonzero(in_epoch)
    entry = state.table[b, q, own[b, q]]
    claim = state.claim[b, q]
    moved = ~np.isfinite(entry.stamp) | entry.gone | advanced[b, q]
    restamp = moved | (entry.claim != claim)
    b, q, entry, moved, claim = b[restamp], q[restamp], entry[restamp], moved[restamp], claim[restamp]
    if not len(b):
        return
    e = own[b, q]
    stamp = np.where(np.isfinite(entry.stamp), np.maximum(now, np.nextafter(entry.stamp, np.inf)), now)
    xy = np.where(moved[:, None], positions[b, e], entry.xy)
    _write(state, b, q, e, Entries(stamp, np.zeros(len(b), dtype=bool), xy, state.generation[b, q], claim),
           round_now, changed)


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
    stamp, held_stamp = inbox.slots.stamp[b, n, s], state.table.stamp[b, q, e]
    could_win = stamp > held_stamp  # the stamp is the first key: an older entry never wins, one the same only if
    same = np.flatnonzero(stamp == held_stamp)  # it differs (most relayed entries are copies of the held one)
    if len(same):
        could_win[same] = inbox.slots[b[same], n[same], s[same]].beats(state.table[b[same], q[same], e[same]])
    b, q, n, s, e = b[could_win], q[could_win], n[could_win], s[could_win], e[could_win]
    if not len(b):
        return
    heard = inbox.slots[b, n, s]
    rows, num_ids = state.ids.shape[1], state.table.stamp.shape[2]
    key = (b * rows + q) * num_ids + e
    order = np.lexsort((heard.claim, heard.generation, heard.xy[:, 1], heard.xy[:, 0], heard.gone, heard.stamp, key))
    key = key[order]
    pick = order[np.r_[key[1:] != key[:-1], True]]  # per (row, entry), the winner is the last
    b, q, e, heard = b[pick], q[pick], e[pick], heard[pick]
    wins = heard.beats(state.table[b, q, e])
    _write(state, b[wins], q[wins], e[wins], heard[wins], round_now, changed)


def _write(state: ProtocolState, b, q, e, entries: Entries, round_now, changed) -> None:
    """Write entries at (b, q, e) and keep the digests: XOR out each old entry's hash (if known), XOR in the new."""
    if not len(b):
        return
    old = state.table[b, q, e]
    delta = np.where(old.known, old.hashes(e), 0) ^ entries.hashes(e)
    np.bitwise_xor.at(state.digest, (b, q), delta)
    state.table[b, q, e] = entries
    state.fresh[b, q, e] = True
    state.changed_at[b, q, e] = round_now[b, q]
    changed[b, q] = True


def _send(spec: ProtocolSpec, state: ProtocolState, links, out_of_sync, in_epoch, round_now) -> Messages:
    """The rows' messages: fresh entries oldest change first, then (out of sync) the rotation from the cursor."""
    batch, rows, num_ids = state.table.stamp.shape
    entry = np.arange(num_ids)
    known = state.table.known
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
    outbox.generation, outbox.round, outbox.digest = state.generation.copy(), round_now.copy(), state.digest.copy()
    outbox.known = known.sum(-1)
    outbox.listed = links.copy()
    b, q = np.meshgrid(np.arange(batch), np.arange(rows), indexing="ij")
    chosen = state.table[b[..., None], q[..., None], pick]
    outbox.slot_id[..., :width] = np.where(valid, pick, -1)
    outbox.slots[:, :, :width] = chosen.where(valid, Entries.unknown(valid.shape))
    b, q, s = np.nonzero(valid)
    state.fresh[b, q, pick[b, q, s]] = False
    rotated = valid & (picked_key >= ROTATION_KEY)
    if rotated.any():  # slots are in key order, so the rotation's last sent is its last slot
        last_slot = width - 1 - np.argmax(rotated[..., ::-1], axis=-1)
        last = np.take_along_axis(pick, last_slot[..., None], -1)[..., 0]
        state.cursor = np.where(rotated.any(-1), (last + 1) % num_ids, state.cursor)
    return outbox
