"""Robots presumed gone, and the goals they leave: one robot's view, from the messages it hears.

A robot j this robot listens to (a graph neighbour, a robot that may list it, a
swap partner) and has heard nothing from for GONE_AFTER_STEPS steps is presumed
gone (dead, battery, partitioned). If it went silent while listened to, its
goal g_j after the last step heard from it becomes an *orphan*: the goal of a
robot last heard at step s. A robot listened to from this robot's first step
and never heard at all (one not yet switched on, `gpg-eval --join`) leaves the
goal every robot knows it starts with, its own index's, as an orphan of step
-1: dropped by anyone who heard that goal held. Orphans are carried on in
every feature message (NEWS_SLOTS of them: the newest and the others in turn),
so they spread hop by hop to robots that never heard j; a spare (a robot holding no goal) that knows one takes
the nearest within its reach (`adopt`). Any robot heard holding g after step s shows that g has a holder
again (an adopter, or j back from a partition), and the orphan is dropped. That news spreads too: a robot
that drops an orphan, or is told of one it knows to be held since, carries (g, step it was heard held) in
its messages for TAKEN_NEWS_STEPS steps, and a robot told of it drops the orphan if it is older. Without it,
robots far from an adopter kept the orphan, and spares crossed the field for goals long taken (110 robots /
100 goals, uniform, 10 stopped: 3.35 and 3.62 x CAPT; with every such orphan dropped at once, 1.97 and 2.52;
with the news, 2.08 and 2.78). A spare's reach grows ADOPT_GROWTH_M per step: at 0.5 m the last orphan of
such a run waited 3 s for the one spare left, 14 m away; at 1.0 m (as at 1.5 m) the two runs took 2.04 and
2.52 x, gaussian seed 2 1.31 x (1.54 x at 0.5 m), the F2 grid 1.026 x (1.013 x). Once goals held twice
were settled at once where no message was lost (gpg_core.assignment.robot), 2 m per step left the
worst of uniform seeds 1-6 at 2.03 x against 2.45 x with 1 m: an orphan at the field's edge no longer
waited for the reach of the one spare left.

Claims. Spares out of earshot of each other often take the same orphan in the same step: the news reaches
them together. A spare that takes one tells it as taken news with its claim (the step the orphan's holder was
last heard, its own distance to the goal then in cm, its id); the taken news carries the best claim heard
(`claim_order`: of the newest orphan of that goal, the nearest spare, then the lowest id), so each of two spares
that took one goal learns of the other's claim as fast as news spreads, and the farther one yields the goal
and takes another orphan or stands by (gpg_core.assignment.robot, `outclaimed`). A spare keeps the orphan it
took out of every swap for CLAIM_STEPS steps meanwhile, so that the claims meet before the goal is traded on.
Before, two spares that took one orphan kept it until they met as two holders of one goal, and the last orphan
waited for the one that yielded then (110 robots / 100 goals, uniform seeds 1-10, ten robots stopped at a third
of CAPT's makespan, `benchmarks/robot_loss.py --seeds 10`: median 1.96 x CAPT, 5 of 10 above 2 x; with four
news slots a message, 1.91 x, 3 above; with the claims as well, 1.75 x, 2 above). Two holders of one goal that
meet still settle it like any goal held twice (gpg_core.assignment.robot).

Timeout: chosen per robot from the silences it has seen (`timeout_steps`). At
each step a robot counts, of the robots it has listened to since the step
before, those it heard nothing from since then. Its estimate q of that
per-step silence is Laplace's, (silent + 1) / (counted + 2), over the last
SILENCE_WINDOW counts. A live robot stays silent k steps in a row only if at
least the first message of each of those steps is lost, so with independent
losses it does so with probability at most q^k. The timeout is the least k of
at least MIN_GONE_AFTER_STEPS with q^k <= FALSE_GONE_PROBABILITY (1e-6 per
robot listened to per step: a 100-robot run of 1,000 steps, each robot
listening to about 5, then takes a live robot for gone 0.5 times in a thousand
runs), and at most GONE_AFTER_STEPS:
- links that have lost nothing: 4 steps after 8 steps with 5 robots listened to
  (q = 1/42), 3 steps from 100 counts on (q = 1/102);
- `gpg-eval --loss 0.3` (q = 0.3 per step, 2 rounds of one copy: a live robot
  silent 7 steps with probability 0.3^13 = 2e-7) and the laboratory at 50 % loss
  (4 messages per step: 0.5^25 = 3e-8): GONE_AFTER_STEPS, 7 steps (0.7 s);
- an asynchronous robot whose neighbours' steps come late: q near 1, 7 steps;
- and never shorter than one step more than the longest silence of a robot later heard again
  (`longest_silence`): a stalled agent's silence says nothing of the next one's, and on an idle
  machine at rate 0.5 agents stalled for 0.3-0.5 s early in a run, when few counts kept the
  timeout at 3-4 steps, and were taken for gone (33 robots / 30 goals over ROS: robot 18 presumed
  robots 25 and 31 gone at 2.3 s, before any robot stopped, and spares took their goals).
A dead robot's goal is thus free again after 0.3-0.7 s, against CAPT makespans
of 2.5-25 s. On the uniform scenes of benchmarks/robot_loss.py (CAPT 2.7 s, ten
robots stopped at 0.9 s) a fixed 10 steps (1 s) covered at 2.04 and 2.01 x CAPT,
7 steps at 1.93 and 1.90, before the other changes there. A live robot taken for
gone costs time, not coverage: its goal spreads as an orphan until it is heard
holding it again, and a spare that took it meanwhile yields it (the nearer
holder keeps a goal held twice).
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np

GONE_AFTER_STEPS = 7  # the longest timeout (steps): links that lose messages (module docstring)
MIN_GONE_AFTER_STEPS = 3  # the shortest: links that have lost nothing
FALSE_GONE_PROBABILITY = 1e-6  # per robot listened to and step: a live robot taken for gone
SILENCE_WINDOW = 200  # the newest per-step silence counts the estimate is made from
NEWS_SLOTS = 4  # orphans (and as many taken orphans) one message carries: with one, the ten orphans of ten robots
# stopped at once spread a hop every other message for the newest, every 20 for the others; 4 and 10 slots did
# alike on the uniform kill scenes (module docstring)
TAKEN_NEWS_STEPS = 50  # steps a robot tells that an orphan was taken (news floods a hop a step: 50 hops)
ADOPT_RADIUS_M = 3.0  # a spare this near an orphan takes it at once (the sensing radius)
ADOPT_GROWTH_M = 2.0  # m per step since the orphan's holder was last heard by which that reach grows (0.5, 1.0 and 1.5 tried: module docstring)


class LossWatch:
    """Silence of the robots listened to, robots presumed gone, orphan goals known (goal -> step its holder
    was last heard)."""

    def __init__(self):
        self.last_heard: dict[int, int] = {}  # robot -> newest step of a message heard from it
        self.listened_since: dict[int, int] = {}  # robot -> first step of the present run of listening to it
        self.gone: set[int] = set()
        self.orphans: dict[int, int] = {}
        self.held_at: dict[int, int] = {}  # goal -> newest step a robot was heard holding it
        self.learned: dict[int, int] = {}  # orphan -> step this robot first knew of it
        self.taken: dict[int, int] = {}  # former orphan -> step it was heard held: news this robot tells
        self.taken_learned: dict[int, int] = {}  # former orphan -> step this robot learned that news
        self.claims: dict[int, tuple[int, int, int]] = {}  # former orphan -> the best claim heard (`claim_order`),
        # told with the taken news
        self.own_claim: tuple[int, tuple[int, int, int]] | None = None  # (goal, claim) of the orphan it took last
        self.first_step: int | None = None  # of the first listen(): robots silent since then never started
        self.silences: deque[bool] = deque(maxlen=SILENCE_WINDOW)  # per robot listened to and step: heard nothing
        self.silent_count = 0  # True entries of `silences`
        self._last_listen: int | None = None  # the step of the last listen()
        self._silent_steps: dict[int, int] = {}  # robot -> steps it has been silent, not yet counted
        self.longest_silence = 0  # steps: the longest a robot was silent before it was heard again

    def heard(self, sender: int, step: int, goal: int, orphans=(), taken=()) -> None:
        """A message of `step` from `sender`, holding `goal`, telling of `orphans` ((goal, step its holder was
        last heard), ...) and of `taken` ((former orphan, step it was heard held[, claim: orphan step, distance
        cm, spare id]), ...); -1 entries are none."""
        self.last_heard[sender] = max(step, self.last_heard.get(sender, step))
        self.gone.discard(sender)
        if goal >= 0:
            self._held(goal, step, step)
        for goal_taken, taken_at, *claim in taken:
            if goal_taken >= 0:
                self._held(goal_taken, taken_at, step)
                if len(claim) == 3 and claim[1] >= 0 and claim[2] >= 0:
                    self._claim(goal_taken, (int(claim[0]), int(claim[1]), int(claim[2])), step)
        for orphan, orphan_since in orphans:
            if orphan < 0:
                continue
            if self.held_at.get(orphan, -1) <= orphan_since:
                self._know(orphan, orphan_since, step)
            else:  # told of an orphan this robot knows to be held since: tell that in turn
                self._tell_taken(orphan, self.held_at[orphan], step)

    def _held(self, goal: int, at: int, step: int) -> None:
        """`goal` was held at step `at` (heard at `step`): an older orphan of it is dropped, and the news told."""
        self.held_at[goal] = max(at, self.held_at.get(goal, at))
        if goal in self.orphans and at > self.orphans[goal]:
            del self.orphans[goal]
            self._tell_taken(goal, at, step)
        elif goal in self.taken and at > self.taken[goal]:
            self.taken[goal] = at

    def _tell_taken(self, goal: int, at: int, step: int) -> None:
        if at > self.taken.get(goal, -1):
            self.taken[goal], self.taken_learned[goal] = at, step

    def _claim(self, goal: int, claim: tuple[int, int, int], step: int) -> None:
        """A spare's claim on former orphan `goal`: kept, and told as news, if it is the best heard."""
        if goal in self.claims and claim_order(self.claims[goal]) <= claim_order(claim):
            return
        self.claims[goal] = claim
        self.taken.setdefault(goal, self.held_at.get(goal, step))
        self.taken_learned[goal] = step

    def outclaimed(self, goal: int) -> bool:
        """True when this robot took orphan `goal` as a spare and has heard a better claim on the same orphan
        (one of a robot gone at the same step): a nearer spare took it too. A claim on an earlier orphan of
        that goal never counts."""
        if self.own_claim is None or self.own_claim[0] != goal or goal not in self.claims:
            return False
        best, own = self.claims[goal], self.own_claim[1]
        return best[0] == own[0] and claim_order(best) < claim_order(own)

    def listen(self, step: int, robots, goal_left_by) -> None:
        """This step listens to `robots`; those silent for GONE_AFTER_STEPS steps of listening are presumed
        gone, and the goal each held after its last heard step, goal_left_by(robot) -> (goal, step) or
        None where this robot cannot tell (its last swap's outcome unheard: the partner can), becomes an
        orphan."""
        robots = set(robots)
        self.first_step = step if self.first_step is None else self.first_step
        if self._last_listen is not None and step > self._last_listen:
            self._count_silences(sorted(robots & set(self.listened_since) & set(self.last_heard)))
        self._last_listen = step
        self.listened_since = {j: self.listened_since.get(j, step) for j in robots}
        timeout = self.timeout_steps()
        for j in robots - self.gone:
            quiet_since = max(self.last_heard.get(j, -1), self.listened_since[j])
            if step - quiet_since < timeout:
                continue
            self.gone.add(j)
            if j in self.last_heard and self.last_heard[j] < self.listened_since[j] - 1:
                continue  # not heard since this robot began listening again: what it held last is not known here
            if j not in self.last_heard and self.listened_since[j] > self.first_step:
                continue  # first listened to after the start and never heard: it may have gone long ago, after
                # swapping its start goal away (a spare took that goal, held elsewhere, for an orphan)
            goal, heard_step = goal_left_by(j) or (-1, -1)
            if goal >= 0 and self.held_at.get(goal, -1) <= heard_step:
                self._know(goal, heard_step, step)

    def _count_silences(self, robots: list[int]) -> None:
        """Count a step of each of `robots`, listened to since the last listen(): heard since then, or not.
        The steps a robot was silent count once it is heard again, so a dead robot's silence does not
        lengthen the timeout it is judged by."""
        for j in robots:
            if self.last_heard[j] > self._last_listen:
                silent_run = self._silent_steps.pop(j, 0)
                self.longest_silence = max(self.longest_silence, silent_run)
                for silent in [True] * silent_run + [False]:
                    self._count(silent)
            else:
                self._silent_steps[j] = self._silent_steps.get(j, 0) + 1

    def _count(self, silent: bool) -> None:
        """One count into the window `silences`, `silent_count` kept alongside (no sum over it per step)."""
        if len(self.silences) == SILENCE_WINDOW:
            self.silent_count -= self.silences[0]
        self.silences.append(silent)
        self.silent_count += silent

    @property
    def links_clean(self) -> bool:
        """No robot listened to has yet been silent for a step and then heard again: no message was lost or
        late, so no swap can have been left one-sided."""
        return self.silent_count == 0

    def timeout_steps(self) -> int:
        """Steps of silence after which a robot listened to is presumed gone: the least k in
        [MIN_GONE_AFTER_STEPS, GONE_AFTER_STEPS] with q^k <= FALSE_GONE_PROBABILITY, q the Laplace estimate
        of a robot's per-step silence from the counts in `silences`, and k > `longest_silence` (module
        docstring)."""
        q = (self.silent_count + 1) / (len(self.silences) + 2)
        steps = math.ceil(math.log(FALSE_GONE_PROBABILITY) / math.log(q) - 1e-9)
        return min(GONE_AFTER_STEPS, max(MIN_GONE_AFTER_STEPS, steps, self.longest_silence + 1))

    def _know(self, goal: int, since: int, step: int) -> None:
        if goal not in self.orphans:
            self.learned[goal] = step
        self.orphans[goal] = max(since, self.orphans.get(goal, since))

    def told(self, message: int, step: int | None = None) -> tuple[tuple, tuple]:
        """(orphans, taken) to carry in this robot's message number `message` (step x rounds + round) of
        `step`: up to NEWS_SLOTS orphans as (goal, step its holder was last heard) and as many taken orphans
        as (goal, step it was heard held, the best claim heard on it: orphan step, distance cm, spare id; -1s
        without one). Of each kind the one this robot learned of last (news floods a hop
        a message), and the others in turn (none starves). Taken news is told for TAKEN_NEWS_STEPS."""
        if step is not None:
            for goal in [g for g, learned in self.taken_learned.items() if step - learned > TAKEN_NEWS_STEPS]:
                del self.taken[goal], self.taken_learned[goal]
                self.claims.pop(goal, None)
        return (tuple((g, self.orphans[g]) for g in _in_turn(self.orphans, self.learned, message)),
                tuple((g, self.taken[g], *self.claims.get(g, (-1, -1, -1)))
                      for g in _in_turn(self.taken, self.taken_learned, message)))

    def adopt(self, own_xy: np.ndarray, goals: np.ndarray, step: int, rivals_xy: np.ndarray | None = None,
              robot: int = -1) -> int:
        """The orphan nearest to own_xy (m) that a spare takes, dropped from the orphans (-1: none it may take).
        A spare takes only an orphan within its reach, ADOPT_RADIUS_M + ADOPT_GROWTH_M per step since the
        orphan's holder was last heard: nearer spares have the first chance, and an orphan that was taken
        long ago far away (word of that has not come yet) does not draw a spare across the field. Nor does
        it take one that a spare it hears (`rivals_xy` [R, 2], m) is nearer to: that one takes it, and two
        spares do not both travel to one goal and settle it there while another orphan waits (110 robots /
        100 goals, 10 stopped, uniform seed 1: the last orphan waited 7 s for the loser of such a settle)."""
        own_xy = np.asarray(own_xy)
        rivals_xy = np.zeros((0, 2)) if rivals_xy is None else np.asarray(rivals_xy).reshape(-1, 2)

        def mine(g: int) -> bool:
            own = float(np.linalg.norm(goals[g] - own_xy))
            return not len(rivals_xy) or own <= float(np.linalg.norm(rivals_xy - goals[g], axis=1).min())

        known = [g for g, since in self.orphans.items() if 0 <= g < len(goals) and mine(g)
                 and np.linalg.norm(goals[g] - own_xy) <= ADOPT_RADIUS_M + ADOPT_GROWTH_M * (step - since)]
        if not known:
            return -1
        goal = min(known, key=lambda g: (float(np.linalg.norm(goals[g] - own_xy)), g))
        since = self.orphans.pop(goal)
        claim = (since, int(round(float(np.linalg.norm(goals[goal] - own_xy)) * 100)), int(robot))
        self.own_claim = (goal, claim)
        self._held(goal, step, step)
        self._tell_taken(goal, step, step)
        self._claim(goal, claim, step)
        return goal


def claim_order(claim: tuple[int, int, int]) -> tuple[int, int, int]:
    """The sort key of a claim (since, distance cm, robot): the spare that took an orphan of goal g left by a
    robot last heard at step `since`, `distance` from g when it took it. Lower is better: the newest orphan
    first (a claim on an earlier orphan of g is stale), then the nearest spare, then the lowest id."""
    since, distance, robot = claim
    return -since, distance, robot


def _in_turn(news: dict[int, int], learned: dict[int, int], message: int) -> list[int]:
    """The items of `news` told in message number `message`: all of them when they fit in NEWS_SLOTS; else
    the one learned last, then NEWS_SLOTS - 1 of the others in turn, from a place that moves on by as many
    every message."""
    if len(news) <= NEWS_SLOTS:
        return sorted(news)
    newest = max(news, key=lambda g: (learned.get(g, -1), g))
    others = sorted(g for g in news if g != newest)
    start = message * (NEWS_SLOTS - 1)
    return [newest] + [others[(start + i) % len(others)] for i in range(NEWS_SLOTS - 1)]
