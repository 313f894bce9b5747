"""Groups of robots out of each other's earshot at the start of a goal list.

The settle and the auction (gpg_core.assignment.settle, .auction) trade goals
over messages alone, between swap candidates: each robot's `swap_k` nearest
within the communication radius, and the robots that list it. Robots in
separate components of that graph at the start cannot trade until they come
within range of each other while driving. Each group settles the goals its own
robots hold (robot n: goal n of the list, a random share of it when the list is
in random order), and drives towards them until its robots meet another
group's and swap. Measured with the shipped single-integrator policy
(`gpg-eval`):

- clusters-1000-s0, 4 groups of 250: 1.59 x CAPT. Seven of the eight robots
  that arrived last first changed goals 17-19 s into the run, against a CAPT
  makespan of 31.6 s;
- 100 robots / 120 goals, clusters seeds 50-52, 4 groups of 25: 1.55-1.91 x;
- 100 robots / 120 goals, gaussian seed 50, groups of 95, 3, 1 and 1: 1.68 x
  (seeds 51 and 52, groups of 97, 2 and 1 and of 99 and 1: 0.99 and 0.98 x). One robot of
  the group of 3 held a goal 10 m away and traded it for one 3 m away only
  when it met a robot of the large group 2.3 s into the run.

Bidding for goals no robot of the group is known to hold (the group's nearest,
whoever holds them elsewhere) was tried: 1.10 / 1.93 / 1.01 x on those
clusters scenes but 4.6 x on gaussian seed 50, where a goal held twice
wandered from holder to holder for 14 s, and with as many goals as robots
(clusters-100 seeds 0 and 1) 0.93 and 0.91 covered after 60 s: two groups that
both took a goal leave another goal that no robot knows to be free.

`gpg-eval` and `gpg-swarm` say when a scene starts in such groups (`separated_groups_note`, through
gpg_core.assignment.notes).
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components


def start_groups(config, starts: np.ndarray) -> list[int]:
    """The sizes of the groups (largest first) of robots at `starts` [N, 2] (m) that can reach each other over
    messages: the components of the swap graph of ControllerConfig `config` (an edge wherever one robot has
    the other among its swap_k nearest within the communication radius)."""
    starts = np.asarray(starts, dtype=np.float64).reshape(-1, 2)
    count = len(starts)
    if count == 0:
        return []
    graph = config.swap_graph(starts[None])
    index, listed = graph.index[0], graph.weight[0] > 0
    rows = np.broadcast_to(np.arange(count)[:, None], index.shape)[listed]
    adjacency = coo_matrix((np.ones(len(rows)), (rows, index[listed])), shape=(count, count))
    _, labels = connected_components(adjacency, directed=True, connection="weak")
    return sorted(np.bincount(labels).tolist(), reverse=True)


def separated_groups_note(config, starts: np.ndarray) -> str | None:
    """One line for the user when a policy with the swap assignment (ControllerConfig `config`) starts robots at
    `starts` [N, 2] (m) in more than one group out of communication range of each other (`start_groups`),
    else None."""
    if config.observation.goal_selection != "assigned":
        return None
    sizes = start_groups(config, starts)
    if len(sizes) < 2:
        return None
    shown = ", ".join(str(size) for size in sizes[:8]) + (", ..." if len(sizes) > 8 else "")
    return (f"the robots start in {len(sizes)} groups out of communication range of each other ({shown} robots): "
            f"each group trades only the goals its own robots hold until its robots meet another group's, so "
            f"expect times well above CAPT's")
