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
and when the robot, of another generation, claims a goal this robot sees empty
long after the claimant should have reached it (kernel._overdue): a claim
made out of reach never holds a goal for good.

Generations. A robot that has planned and then learns of a robot its table did
not hold (a group it meets, a robot switched on) or of one gone, when it has
moved more than MOVED_M from its entry, starts a new generation, (count + 1, its id) over the greatest it knows (`generation_id`);
every message carries the sender's, and a robot that hears a greater one takes
it up. A robot that learns of a robot by an entry of its own generation (that
generation's flood reaching it late, after it planned) starts one only once it
has moved more than LATE_MOVED_M: nearer, it plans again within the
generation, whose entries are still close to where their robots are, and
spares the group a new flood while the last one is still crossing it. At each
generation a robot makes its entry anew where it stands: the robots that hear
of it (a connected group) plan from where they are, and the goals held by
robots of other generations (known, out of reach) stay theirs
(gpg_core.assignment.plan). Until a robot has planned in its generation it
heads for its provisional goal (`heading_provisional`), not for the goal of a
plan made where the robots stood a generation before, when that plan left out
robots its table now holds alive.

Each round a robot sends one message: its links (the receiver uses a message
when either names the other: links are symmetric), its generation and table
digest, and `slots` entries: those that changed at it since it last sent them,
oldest change first, then, while a robot it heard in the last
`keepalive_every` rounds reports another digest or generation, the rest of its
table in turn in its keep-alive rounds. So every entry reaches every robot of a connected group (a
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

from gpg_core.assignment import kernel
from gpg_core.assignment.links import GOAL_LINKS, links_of

DIGEST_BITS = 52  # digests and epoch ids travel as float64 integers: exact below 2^53
DIGEST_MASK = (1 << DIGEST_BITS) - 1
NO_DIGEST = -1
GENERATION_BASE = 1 << 20  # generation id = count * GENERATION_BASE + the id of the robot that started it
ENTRY_VALUES = 7  # values per entry on the wire: id, stamp, gone, x, y, generation, claim
MOVED_M = 0.25  # m from its entry beyond which a robot that learns of new or gone robots starts a generation
LATE_MOVED_M = 1.0  # m from its entry beyond which a robot that learns late of a robot of its own generation starts
# a generation (nearer, it plans again within the one it is in)
SILENCE_FACTOR = 2.0  # a link is taken for gone after this many times the longest silence seen to end
STALL_COUNTED = 2.0  # checks' periods of a stall of its own that a robot counts as its links' silence
OCCUPIED_M = 0.2  # m: a robot this near a goal stands on it (a claim made elsewhere yields to it)
CLAIM_TRAVEL_FACTOR = 2.0  # a claimant of another generation may take this many times its straight run at v_max
CLAIM_SLACK_S = 3.0  # s more than that before its claim, seen unkept, is overdue


@dataclass(frozen=True)
class ProtocolSpec:
    """The protocol's constants (policy.json `assignment`; times in s).

    Attributes:
        round_time_s: time between a robot's rounds; gpg-eval charges each round this much simulated time.
        links: k: a robot listens to its k nearest robots within the communication radius (and to those that
            name it among theirs).
        slots: table entries one message carries.
        quiet_rounds: rounds a table must stand quiet before its robot plans.
        first_plan_quiet_rounds: rounds a table that lacks an entry of some robot must stand quiet before its
            robot's first plan of a goal list (gpg_core.assignment.plan.plan_quiet_rows says why).
        generation_plan_quiet_rounds: rounds a table that lacks an entry of the robot's new generation of some
            live robot must stand quiet before its robot's first plan in that generation (plan_quiet_rows).
        keepalive_every: a robot with nothing to tell sends every this many rounds.
        silent_after_s: a linked robot unheard this long is marked gone, or (kernel.round_rows) for SILENCE_FACTOR x the
            longest silence the robot has seen end, when that is longer.
    """

    round_time_s: float = 0.02
    links: int = 8
    slots: int = 32
    quiet_rounds: int = 3
    first_plan_quiet_rounds: int = 25
    generation_plan_quiet_rounds: int = 8
    keepalive_every: int = 5
    silent_after_s: float = 0.6

    def __post_init__(self) -> None:
        problems = [f"{name} {value!r}, expected a number > 0" for name, value in
                    (("round_time_s", self.round_time_s), ("silent_after_s", self.silent_after_s))
                    if not (isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0
                            and np.isfinite(value))]
        problems += [f"{name} {value!r}, expected an integer >= 1" for name, value in
                     (("links", self.links), ("slots", self.slots), ("quiet_rounds", self.quiet_rounds),
                      ("first_plan_quiet_rounds", self.first_plan_quiet_rounds),
                      ("generation_plan_quiet_rounds", self.generation_plan_quiet_rounds),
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


def entry_hash(ids, stamp, gone, xy, generation=0, claim=-1) -> np.ndarray:
    """int64 hash (DIGEST_BITS bits) of entries: robot id, stamp (s), gone, xy [..., 2] (m), generation, claim,
    elementwise (broadcast); the compiled kernel's hash (kernel.entry_hash_one), so a table's digest, the XOR
    of its known entries' hashes, names the table whatever the order it was learnt in."""
    xy = np.asarray(xy, dtype=np.float64)
    ids, stamp, gone, x, y, generation, claim = np.broadcast_arrays(ids, stamp, gone, xy[..., 0], xy[..., 1],
                                                                    generation, claim)
    shape = ids.shape
    flat = [np.ascontiguousarray(a).ravel() for a in (ids, stamp, gone, x, y, generation, claim)]
    hashes = kernel.entry_hashes(flat[0].astype(np.int64), flat[1].astype(np.float64), flat[2].astype(bool),
                                 flat[3].astype(np.float64), flat[4].astype(np.float64), flat[5].astype(np.int64),
                                 flat[6].astype(np.int64))
    return hashes.reshape(shape)


def goal_list_id(goals: np.ndarray) -> int:
    """The epoch id of a goal list [M, 2] (m): a DIGEST_BITS-bit hash of its float64 values and order, so
    every robot names the list it has alike without a count of the lists before it."""
    goals = np.ascontiguousarray(goals, dtype=np.float64).reshape(-1, 2)
    index = np.arange(len(goals))
    hashes = entry_hash(index, goals[:, 0], False, np.stack([goals[:, 1], np.zeros(len(goals))], -1))
    folded = int(np.bitwise_xor.reduce(hashes)) if len(goals) else 0
    return int(entry_hash(len(goals), float(folded), False, np.zeros(2)))


def sync_token(digest, generation):
    """What two robots compare to know they hold one table: its digest with a hash of its generation XORed in
    (kernel.sync_token), elementwise."""
    digest, generation = np.broadcast_arrays(np.asarray(digest, dtype=np.int64), np.asarray(generation, dtype=np.int64))
    if digest.ndim == 0:
        return int(kernel.sync_token(int(digest), int(generation)))
    return np.array([kernel.sync_token(d, g) for d, g in zip(digest.ravel(), generation.ravel())],
                    dtype=np.int64).reshape(digest.shape)


@dataclass
class ProtocolState:
    """Rows [B, Q] of robots and their tables [B, Q, N] (N robot ids). See the module docstring.

    ids: each row's robot id; epoch: its goal list's id (-1: none yet); generation: its generation id; round:
    the number of its last round (round_of). table: Entries [B, Q, N]; fresh: changed, not yet sent; changed_at: the round it last
    changed; digest: of the known entries. heard_at (s, -inf: never): the last message of each robot, any
    epoch; heard_token, heard_round: the sync_token of the last one used and this row's round then.
    unheard (s): how long each robot has been one of its links since it last heard it, as of last_check (s, nan:
    none), the time of the row's last check of the silent; longest_silence (s): the longest unheard that ended. cursor: the next
    entry of the rotation. quiet: rounds in a row it stood quiet. plan_key (NO_DIGEST: none), plan_goal (-1:
    none, a spare), planned: the last plan of this epoch (gpg_core.assignment.plan), plan_generation: the
    generation it was made in, plan_members: the robots it was made on."""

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
    last_check: np.ndarray
    longest_silence: np.ndarray
    cursor: np.ndarray
    quiet: np.ndarray
    plan_key: np.ndarray
    plan_goal: np.ndarray
    planned: np.ndarray
    plan_generation: np.ndarray
    plan_members: np.ndarray

    @classmethod
    def empty(cls, ids: np.ndarray, num_ids: int) -> "ProtocolState":
        """Rows of robots `ids` [B, Q] that have heard nothing, in no epoch, over tables of `num_ids` robots."""
        ids = np.asarray(ids, dtype=np.int64)
        rows, table = ids.shape, ids.shape + (num_ids,)
        return cls(ids=ids.copy(), epoch=np.full(rows, -1, dtype=np.int64), generation=np.zeros(rows, dtype=np.int64),
                   round=np.full(rows, -1, dtype=np.int64), table=Entries.unknown(table),
                   fresh=np.zeros(table, dtype=bool), changed_at=np.zeros(table, dtype=np.int64),
                   digest=np.zeros(rows, dtype=np.int64), heard_at=np.full(table, -np.inf),
                   heard_token=np.full(table, NO_DIGEST, dtype=np.int64),
                   heard_round=np.full(table, -(1 << 40), dtype=np.int64), unheard=np.zeros(table), last_check=np.full(rows, np.nan),
                   longest_silence=np.zeros(rows),
                   cursor=np.zeros(rows, dtype=np.int64), quiet=np.zeros(rows, dtype=np.int64),
                   plan_key=np.full(rows, NO_DIGEST, dtype=np.int64), plan_goal=np.full(rows, -1, dtype=np.int64),
                   planned=np.zeros(rows, dtype=bool), plan_generation=np.zeros(rows, dtype=np.int64),
                   plan_members=np.zeros(rows, dtype=np.int64))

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
        self.plan_generation = np.where(rows, 0, self.plan_generation)
        self.plan_members = np.where(rows, 0, self.plan_members)

    @property
    def plan_outdated(self) -> np.ndarray:
        """[B, Q] rows whose plan is of an older generation than theirs (they took one up since they planned)."""
        return self.planned & (self.plan_generation != self.generation)

    @property
    def heading_provisional(self) -> np.ndarray:
        """[B, Q] rows that head for their provisional goal (gpg_core.assignment.plan.provisional_goals): no
        plan yet, or a plan of an older generation than theirs made on fewer robots than their table now holds
        alive (a group met: the plan left the newcomers out). A robot whose table only lost robots (one
        stopped) keeps driving to its plan's goal until it plans anew: that plan stays right but for the lost
        robots' goals (110 robots, 10 stopped: heading for the provisional goal took uniform s9 from 1.876 to
        2.023 x CAPT)."""
        grown = self.table.alive.sum(-1) > self.plan_members
        return ~self.planned | (self.plan_outdated & grown)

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
                   targets: np.ndarray | None = None, goals: np.ndarray | None = None, v_max: float = 1.0,
                   links: np.ndarray | None = None, hearable: np.ndarray | None = None,
                   outbox: Messages | None = None) -> Messages:
    """One round of rows `state` [B, Q] at time `now` (s): hear, merge, (every keepalive_every rounds) mark the
    silent and the overdue gone, take up or start a generation, renew, send (the compiled rows of
    gpg_core.assignment.kernel). Updates `state` in place and returns the rows' messages.

    Args:
        inbox: the messages the rows may hear, one per sender id [B, N] (a sender's row n is robot n).
        delivered: [B, Q, N] whether sender n's message reached row q (a lost or unsent one: False).
        positions: [B, N, 2] robot positions as the rows sense them, m (their links, their own entry).
        active: [B, Q] rows that take part in this round (default all); the others change nothing and send
            nothing (a stopped robot, one not yet switched on).
        targets: [B, Q, 2] the goal each row holds, m (nan: none; gpg_core.assignment.links).
        goals: [B, M, 2] the goal list, m, and v_max (m/s): to see claims that should have been kept by now
            (kernel._overdue; None: not looked at).
        links: [B, Q, k + GOAL_LINKS] the rows' links_of(positions, ..., targets), when the caller has them.
        hearable: [B, Q, N] the senders whose messages can reach each row now (default all): a runtime that has
            just subscribed to a robot (DDS takes up to a second or two to match a new reader) does not count
            that robot's silence until the subscription can deliver, or it marks live robots gone.
        outbox: the Messages a round of these rows returned before, to fill anew in place (a robot that reads
            its message at once; default: new arrays).
    """
    batch, rows = state.ids.shape
    active = np.ones((batch, rows), dtype=bool) if active is None else np.ascontiguousarray(active, dtype=bool)
    if links is None:
        links = links_of(positions, state.ids, spec.links, comm_radius, targets)  # B x Q x (k + GOAL_LINKS)
    round_now = round_of(spec, now)
    if outbox is None:
        outbox = Messages.none(batch, rows, spec)
    else:
        outbox.sent[:], outbox.slot_id[:] = False, -1
    table = state.table
    check_claims = goals is not None and goals.shape[1] > 0
    goal_xy = np.ascontiguousarray(goals if check_claims else np.zeros((batch, 1, 2)), dtype=np.float64)
    kernel.round_rows(
        float(now), np.int64(round_now), np.int64(spec.keepalive_every), float(spec.silent_after_s),
        float(spec.keepalive_every * spec.round_time_s), STALL_COUNTED, SILENCE_FACTOR, MOVED_M, LATE_MOVED_M,
        np.int64(GENERATION_BASE), OCCUPIED_M, CLAIM_TRAVEL_FACTOR, CLAIM_SLACK_S, float(v_max), float(comm_radius),
        check_claims,
        state.ids, state.epoch, state.generation, table.stamp, table.gone, table.xy, table.generation, table.claim,
        state.fresh, state.changed_at, state.digest, state.heard_at, state.heard_token, state.heard_round,
        state.unheard, state.last_check, state.longest_silence, state.cursor, state.quiet, state.round,
        state.planned, state.plan_goal, active, np.ascontiguousarray(links, dtype=np.int64),
        np.ascontiguousarray(positions, dtype=np.float64), goal_xy,
        inbox.sent, inbox.epoch, inbox.generation, inbox.digest, inbox.listed, inbox.slot_id, inbox.slots.stamp,
        inbox.slots.gone, inbox.slots.xy, inbox.slots.generation, inbox.slots.claim,
        np.ascontiguousarray(delivered, dtype=bool),
        np.ones(delivered.shape, dtype=bool) if hearable is None else np.ascontiguousarray(hearable, dtype=bool),
        outbox.sent, outbox.slot_id, outbox.slots.stamp, outbox.slots.gone, outbox.slots.xy,
        outbox.slots.generation, outbox.slots.claim)
    outbox.sender[:], outbox.epoch[:], outbox.generation[:] = state.ids, state.epoch, state.generation
    outbox.round[:] = round_now
    outbox.digest[:] = state.digest
    outbox.known[:] = table.known.sum(-1)
    outbox.listed[:] = links
    return outbox


def round_of(spec: ProtocolSpec, now: float) -> int:
    """The number of the round at time `now` (s): rounds are at whole multiples of round_time_s of the clock, so
    the keep-alive rounds (multiples of keepalive_every) come at the same times wherever a robot's rounds run,
    and a robot that runs only some of them (idle, gpg_core.assignment.schedule) counts them alike."""
    return int(np.floor(now / spec.round_time_s + 1e-6))
