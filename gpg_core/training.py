"""Graph policy gradient training (the paper's Sec. IV), batched over many episodes.

One iteration:
  1. roll out `episodes` episodes of `episode_steps` steps at once with the
     current stochastic policy (no gradient), keeping observations, graphs,
     actions and the shared reward r_t;
  2. G_t = sum_{s >= t} gamma^(s-t) r_s (reward-to-go);
  3. loss = -mean over episodes of sum_t sum_n log pi(a_nt | x_t, S_t) * A_t, with
       A_t = G_t                       (algo "paper": plain REINFORCE, paper reward)
       A_t = (G_t - b_t) / std         (algo "baseline", the default: b_t is the mean
                                        G_t of the other rollouts of the same random
                                        scenario, each scenario being played `repeats`
                                        times; reward with mean-distance and coverage terms)
     computed in one batched forward pass over all T x B graphs (a delayed filter,
     whose hop terms are the messages of the step before, goes step by step:
     gpg_core.delayed_filter; it is rolled out and trained with the same delays);
  4. one Adam step;
  or, algo "ppo", `ppo_epochs` passes of minibatches over the episodes with the
     clipped surrogate -min(rho A, clip(rho, 1 - eps, 1 + eps) A), rho the
     per-robot likelihood ratio to the rollout policy (Schulman et al. 2017).

The policy is stationary within an iteration, so recomputing the log-probs
after the rollout gives the same gradient as keeping the graph of every step,
at a fraction of the memory. Every robot of an episode shares its reward, so the
product over robots of the paper's eq. (policy gradient) becomes a sum of
log-probs over n.
"""
from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from gpg_core.delayed_filter import EXCHANGES
from gpg_core.dynamics import Dynamics
from gpg_core.metrics import coverage
from gpg_core.observation import ObservationSpec
from gpg_core.policy import GraphFilterPolicy, dense_shift
from gpg_core.policy_folder import ControllerConfig, Policy
from gpg_core.progress import Progress
from gpg_core.rewards import RewardWeights, any_robot_collision, discounted_returns, shared_reward
from gpg_core.world import RandomScenarioSpec, World

ALGOS = ("ppo", "baseline", "paper")


class TrainingError(ValueError):
    """A training run that cannot start as asked (a user's mistake, reported in one line)."""
CHECKPOINT_FILE = "checkpoint.pt"
VALIDATION_SEED = 987_654_321  # validation episodes never coincide with training ones
LOG_FILE = "training_log.csv"
LOG_FIELDS = [
    "iteration", "episodes", "wall_time_s", "robots", "mean_return", "mean_reward",
    "final_coverage", "collision_rate", "eval_coverage", "eval_collision_rate", "log_std", "robot_steps_per_s",
]


@dataclass
class TrainConfig:
    """Arguments of `gpg-train`."""

    out: str = "runs/policy"
    """Output folder; becomes a policy folder (policy.json, weights.npz, MODEL_CARD.md)."""
    robots: tuple[int, ...] = (5,)
    """Robot counts N trained on; several values are cycled one per iteration."""
    dynamics: str = "single_integrator"
    """single_integrator (velocity control) or double_integrator (point mass)."""
    obstacles: int = 0
    """Disk obstacles per training episode (M)."""
    time_budget: float = 900.0
    """Wall-clock seconds of training (checkpoints are written along the way)."""
    max_iterations: int = 0
    """Stop after this many iterations as well (0: no limit)."""
    seed: int = 0
    """Seeds the policy initialisation, the world's generator and the action noise."""
    episodes: int = 64
    """Episodes rolled out in parallel per iteration (B)."""
    repeats: int = 8
    """Rollouts of each random scenario per iteration (their mean is the baseline); 1: batch baseline."""
    episode_steps: int = 100
    """Steps per episode (paper: up to 200)."""
    gamma: float = 0.95
    """Discount factor (paper: 0.95)."""
    algo: str = "baseline"
    """paper: plain REINFORCE on the paper's reward (no baseline, no extra reward terms);
    baseline: + leave-one-out baseline over repeats, advantage normalisation, the extra reward terms;
    ppo: baseline advantages with the clipped surrogate over several epochs."""
    ppo_epochs: int = 4
    """Passes over each batch (ppo)."""
    ppo_minibatches: int = 4
    """Minibatches per pass, split over episodes (ppo)."""
    ppo_clip: float = 0.2
    """Likelihood-ratio clip eps (ppo)."""
    policy: str = "gcn"
    """gcn: graph filters (GPG); fc: fully connected per robot, no neighbour terms (VPG)."""
    hidden: int = 32
    """Width of hidden layers."""
    layers: int = 2
    """Graph filter layers L."""
    taps: int = 3
    """Filter taps K per layer (K - 1 neighbour exchanges per layer); fc forces 1."""
    exchange: str = "exact"
    """exact: the K - 1 hops of every layer exchanged within the step; delayed: one message per robot per step,
    the k-hop term k steps late (gpg_core.delayed_filter), trained with the delays the robots will see."""
    graph_k: int = 3
    """Neighbours per robot in the communication graph."""
    comm_radius: float = 3.0
    """Communication radius, m."""
    learning_rate: float = 3e-3
    """Adam step size."""
    init_log_std: float = -1.0
    """Initial log std of the Gaussian policy (action units)."""
    goal_weight: float = 1.0
    """w1, per m of the worst goal distance."""
    collision_weight: float = 2.0
    """w2, per step with a robot-robot collision."""
    obstacle_weight: float = 2.0
    """w3, per step with a robot-obstacle collision."""
    mean_goal_weight: float = 1.0
    """Weight of the mean goal distance (0 in the paper's plain reward)."""
    coverage_weight: float = 2.0
    """Weight of the share of goals covered (0 in the paper's plain reward)."""
    shield: bool = False
    """Apply the safety filter inside the training rollouts, as at evaluation (the policy then
    learns goal seeking and coordination, the filter keeps robots apart)."""
    goal_selection: str = "assigned"
    """assigned (default: the assignment protocol every shipped policy runs, gpg_core.assignment) or nearest
    (paper) candidate goals."""
    dock_radius: float = 0.25
    """Final approach radius, m (gpg_core.docking; 0: none); trained with as it is deployed with. 0.15 m let
    the single-integrator weights park a robot 0.155 m off its goal for good (uniform-100-s41)."""
    detour_clearance: float = 0.15
    """Obstacle detour inflation, m (gpg_core.detour), used when training with obstacles (0: none)."""
    goal_offset_max: float = 6.0
    """Farthest start-to-goal offset of random training scenarios, m."""
    eval_every: int = 10
    """Iterations between deterministic evaluations on fixed validation episodes."""
    eval_episodes: int = 64
    """Validation episodes (seeded apart from training) per evaluation."""
    checkpoint_every: float = 30.0
    """Seconds between checkpoints."""
    resume: bool = False
    """Continue from OUT/checkpoint.pt."""
    command_line: str = ""
    """The command that started this run, recorded in the policy card."""

    def controller(self) -> ControllerConfig:
        point_mass = self.dynamics == "double_integrator"
        return ControllerConfig(
            dynamics=Dynamics(kind=self.dynamics),
            observation=ObservationSpec(
                n_obstacles=2 if self.obstacles else 0,
                include_velocity=point_mass,
                goal_selection=self.goal_selection,
                detour_clearance=self.detour_clearance if self.obstacles else 0.0,
            ),
            graph_k=self.graph_k,
            comm_radius=self.comm_radius,
            dock_radius=self.dock_radius,
        )

    def reward_weights(self) -> RewardWeights:
        """The paper's plain variant (algo "paper") keeps only w1 r_G + w2 r_R + w3 r_O."""
        plain = self.algo == "paper"
        return RewardWeights(self.goal_weight, self.collision_weight, self.obstacle_weight,
                             0.0 if plain else self.mean_goal_weight, 0.0 if plain else self.coverage_weight)


@dataclass
class Rollout:
    """One batch of episodes: tensors [T, B, ...]."""

    observations: torch.Tensor
    shift_index: torch.Tensor
    shift_weight: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    final_coverage: float
    collision_rate: float


def rollout(policy: GraphFilterPolicy, controller: ControllerConfig, world: World, steps: int, weights: RewardWeights,
            noise: torch.Generator | None, shield: bool = False) -> Rollout:
    """Run the policy for `steps` steps of the world's current episodes, through the safety filter if `shield`.

    With `noise` None the mean action is taken (deterministic evaluation).
    """
    observations, indices, shift_weights, actions, rewards, collided = [], [], [], [], [], []
    obstacles = world.obstacles.numpy()
    goals = world.goals.numpy()
    assignment = controller.make_assignment(world.batch, world.num_robots)
    messages = None  # the delayed filter's messages of the step before (None: the first step)
    with torch.no_grad():
        std = policy.log_std.exp()

        def sample(observation, shift):  # the filter stage of the control step: the Gaussian policy's draw
            nonlocal messages
            observation = torch.from_numpy(observation)
            apply_shift = dense_shift(torch.from_numpy(shift.index), torch.from_numpy(shift.weight))
            if policy.exchange == "delayed":
                mean, messages = policy.delayed_step(observation, apply_shift, messages)
            else:
                mean = policy.mean(observation, apply_shift)
            drawn = mean if noise is None else mean + std * torch.randn(mean.shape, generator=noise, dtype=mean.dtype)
            return drawn.numpy()

        for _ in range(steps):
            step = controller.control_step(sample, world.positions.numpy(), world.velocities.numpy(), goals, obstacles,
                                           assignment, safe=shield)
            world.step(torch.from_numpy(step.command))
            obs_t, action = torch.from_numpy(step.observation), torch.from_numpy(step.action)
            index_t, weight_t = torch.from_numpy(step.shift.index), torch.from_numpy(step.shift.weight)
            reward = shared_reward(weights, world.positions, world.goals, world.obstacles, world.robot_radius, world.goal_radius)
            observations.append(obs_t)
            indices.append(index_t)
            shift_weights.append(weight_t)
            actions.append(action)
            rewards.append(reward)
            collided.append(any_robot_collision(world.positions, world.robot_radius))
    final = world.positions.numpy()
    final_coverage = float(np.mean([coverage(final[b], goals[b], world.goal_radius) for b in range(world.batch)]))
    collision_rate = float(torch.stack(collided).mean())
    return Rollout(
        torch.stack(observations), torch.stack(indices), torch.stack(shift_weights), torch.stack(actions),
        torch.stack(rewards), final_coverage, collision_rate,
    )


def advantages(returns: torch.Tensor, algo: str, repeats: int = 1) -> torch.Tensor:
    """[T, B] returns -> [T, B] advantages.

    paper: A = G. Otherwise the baseline of episode b at step t is the mean G_t of
    the other rollouts of the same scenario (leave-one-out over `repeats`
    consecutive episodes; over the whole batch when repeats = 1), and A is
    normalised to unit standard deviation.
    """
    if algo == "paper":
        return returns
    steps, episodes = returns.shape
    if repeats > 1:
        grouped = returns.reshape(steps, episodes // repeats, repeats)
        others = (grouped.sum(dim=-1, keepdim=True) - grouped) / (repeats - 1)
        centred = (grouped - others).reshape(steps, episodes)
    else:
        centred = returns - returns.mean(dim=1, keepdim=True)
    return centred / (centred.std() + 1e-8)


def log_probs(policy: GraphFilterPolicy, batch: Rollout, episodes: slice = slice(None)) -> torch.Tensor:
    """[T, b, N] log pi(a_nt | x_t, S_t) of the chosen episodes: one forward pass over all T*b graphs, or for a
    delayed filter T steps in order, each from the messages of the step before (the gradient flows through
    them to the earlier steps' inputs, as the action's mean depends on them)."""
    pick = lambda x: x[:, episodes]  # noqa: E731
    observations = pick(batch.observations)
    steps, count = observations.shape[:2]
    if policy.exchange == "delayed":
        means, messages = [], None
        for t in range(steps):
            apply_shift = dense_shift(pick(batch.shift_index)[t], pick(batch.shift_weight)[t])
            mean, messages = policy.delayed_step(observations[t], apply_shift, messages)
            means.append(mean)
        return policy.normal(torch.stack(means)).log_prob(pick(batch.actions)).sum(dim=-1)
    flat = lambda x: pick(x).reshape(steps * count, *x.shape[2:])  # noqa: E731
    distribution = policy.distribution(flat(batch.observations), dense_shift(flat(batch.shift_index), flat(batch.shift_weight)))
    return distribution.log_prob(flat(batch.actions)).sum(dim=-1).reshape(steps, count, -1)


def policy_gradient_loss(policy: GraphFilterPolicy, batch: Rollout, advantage: torch.Tensor) -> torch.Tensor:
    """-mean_b sum_t sum_n log pi(a_nt | x_t, S_t) A_t (REINFORCE)."""
    return -(log_probs(policy, batch).sum(dim=-1) * advantage).sum(dim=0).mean()


def clipped_surrogate_loss(new_log_prob, old_log_prob, advantage, clip: float) -> torch.Tensor:
    """-mean min(rho A, clip(rho, 1-eps, 1+eps) A), rho = exp(new - old): [T, b, N], A [T, b]."""
    ratio = (new_log_prob - old_log_prob).exp()
    advantage = advantage[..., None]
    return -torch.minimum(ratio * advantage, ratio.clamp(1 - clip, 1 + clip) * advantage).mean()


def update_policy(policy, optimizer, config: "TrainConfig", batch: Rollout, advantage: torch.Tensor,
                  generator: torch.Generator) -> None:
    """One REINFORCE step, or PPO epochs over minibatches of episodes."""
    parameters = list(policy.parameters())
    if config.algo != "ppo":
        optimizer.zero_grad()
        policy_gradient_loss(policy, batch, advantage).backward()
        torch.nn.utils.clip_grad_norm_(parameters, 1.0)
        optimizer.step()
        return
    with torch.no_grad():
        old = log_probs(policy, batch)
    episodes = batch.observations.shape[1]
    size = max(1, episodes // config.ppo_minibatches)
    for _ in range(config.ppo_epochs):
        order = torch.randperm(episodes, generator=generator)
        for start in range(0, episodes, size):
            chosen = order[start : start + size]
            loss = clipped_surrogate_loss(log_probs(policy, batch, chosen), old[:, chosen], advantage[:, chosen], config.ppo_clip)
            optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(parameters, 1.0)
            optimizer.step()


def code_version() -> str:
    """The git commit of this code (with '+dirty' for uncommitted changes), 'unknown' outside a checkout."""
    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5)
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "."], cwd=here, capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"
    if commit.returncode != 0:
        return "unknown"
    return commit.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def make_policy(config: TrainConfig, input_size: int) -> GraphFilterPolicy:
    taps = 1 if config.policy == "fc" else config.taps
    return GraphFilterPolicy(input_size, config.hidden, config.layers, taps, config.init_log_std, config.exchange)


class _StopRequest:
    """Turns SIGINT/SIGTERM into a flag so the loop can checkpoint and exit cleanly."""

    def __init__(self) -> None:
        self.requested = False
        self._previous = {}

    def __enter__(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        self.requested = True

    def __exit__(self, *exc) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def _save_checkpoint(path: Path, policy, optimizer, iteration: int, episodes: int, elapsed: float, noise: torch.Generator,
                     exchange: str) -> None:
    temporary = path.with_suffix(".tmp")
    torch.save(
        {
            "exchange": exchange,  # the parameters' shapes are the same in either exchange: resume checks this
            "policy": policy.state_dict(),
            "optimizer": optimizer.state_dict(),
            "iteration": iteration,
            "episodes": episodes,
            "elapsed": elapsed,
            "noise": noise.get_state(),
        },
        temporary,
    )
    os.replace(temporary, path)  # atomic: a kill never leaves a half-written checkpoint


def train(config: TrainConfig, progress: Progress | None = None) -> Policy:
    """Train a policy per `config`, writing OUT/{training_log.csv, checkpoint.pt} and the policy folder."""
    if config.algo not in ALGOS:
        raise ValueError(f"algo {config.algo!r}, expected one of {ALGOS}")
    if config.policy not in ("gcn", "fc"):
        raise ValueError(f"policy {config.policy!r}, expected gcn or fc")
    if config.exchange not in EXCHANGES:
        raise ValueError(f"exchange {config.exchange!r}, expected one of {EXCHANGES}")
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    version = code_version()  # of the code that starts training (edits made while it runs do not count)
    torch.manual_seed(config.seed)
    controller = config.controller()
    policy = make_policy(config, controller.observation.size)
    optimizer = torch.optim.Adam(policy.parameters(), lr=config.learning_rate)
    noise = torch.Generator().manual_seed(config.seed + 1)
    world = World(controller.dynamics, robot_radius=controller.robot_radius)
    scenario_spec = RandomScenarioSpec(num_obstacles=config.obstacles, goal_offset=(0.0, config.goal_offset_max))
    weights = config.reward_weights()
    iteration, episodes_done, elapsed_before = 0, 0, 0.0
    checkpoint_path, log_path = out / CHECKPOINT_FILE, out / LOG_FILE
    if config.resume and checkpoint_path.is_file():
        state = torch.load(checkpoint_path, weights_only=False)
        trained_with = state.get("exchange", "exact")  # checkpoints from before the option were exact
        if trained_with != config.exchange:
            raise TrainingError(f"{checkpoint_path}: trained with --exchange {trained_with}, this run has --exchange "
                                f"{config.exchange}; resume with the options it was started with")
        try:
            policy.load_state_dict(state["policy"])
            optimizer.load_state_dict(state["optimizer"])
        except (RuntimeError, ValueError, KeyError) as error:
            raise TrainingError(f"{checkpoint_path}: does not match this run's policy settings, "
                                f"resume with the options it was started with ({str(error).splitlines()[0]})") from None
        noise.set_state(state["noise"])
        iteration, episodes_done, elapsed_before = state["iteration"], state["episodes"], state["elapsed"]
    elif log_path.exists():
        log_path.unlink()
    (out / "train_config.json").write_text(json.dumps(asdict(config), indent=1))
    new_log = not log_path.exists()
    progress = progress or Progress(total=config.time_budget, label="train")
    started = time.monotonic()
    last_checkpoint = started
    with open(log_path, "a", newline="") as log_file, _StopRequest() as stop:
        log = csv.DictWriter(log_file, fieldnames=LOG_FIELDS)
        if new_log:
            log.writeheader()
        while True:
            elapsed = elapsed_before + time.monotonic() - started
            if elapsed >= config.time_budget or stop.requested:
                break
            if config.max_iterations and iteration >= config.max_iterations:
                break
            robots = config.robots[iteration % len(config.robots)]
            tick = time.monotonic()
            world.reset(seed=config.seed * 1_000_003 + iteration, batch=config.episodes, num_robots=robots,
                        random_spec=scenario_spec, repeats=config.repeats)
            batch = rollout(policy, controller, world, config.episode_steps, weights, noise, config.shield)
            returns = discounted_returns(batch.rewards, config.gamma)
            update_policy(policy, optimizer, config, batch, advantages(returns, config.algo, config.repeats), noise)
            iteration += 1
            episodes_done += config.episodes
            seconds = time.monotonic() - tick
            row = {
                "iteration": iteration,
                "episodes": episodes_done,
                "wall_time_s": round(elapsed_before + time.monotonic() - started, 2),
                "robots": robots,
                "mean_return": round(float(returns[0].mean()), 4),
                "mean_reward": round(float(batch.rewards.mean()), 4),
                "final_coverage": round(batch.final_coverage, 4),
                "collision_rate": round(batch.collision_rate, 4),
                "eval_coverage": "",
                "eval_collision_rate": "",
                "log_std": round(float(policy.log_std.detach().mean()), 3),
                "robot_steps_per_s": round(config.episodes * robots * config.episode_steps / seconds, 1),
            }
            if iteration % config.eval_every == 0 or iteration == 1:
                world.reset(seed=VALIDATION_SEED + config.seed, batch=config.eval_episodes, num_robots=robots, random_spec=scenario_spec)
                check = rollout(policy, controller, world, config.episode_steps, weights, None, config.shield)
                row["eval_coverage"] = round(check.final_coverage, 4)
                row["eval_collision_rate"] = round(check.collision_rate, 4)
            log.writerow(row)
            log_file.flush()
            progress.update(row["wall_time_s"], f"it {iteration} reward {row['mean_reward']:.3f} eval cover {row['eval_coverage']}")
            if time.monotonic() - last_checkpoint >= config.checkpoint_every:
                _save_checkpoint(checkpoint_path, policy, optimizer, iteration, episodes_done, row["wall_time_s"], noise,
                                 config.exchange)
                last_checkpoint = time.monotonic()
        elapsed = elapsed_before + time.monotonic() - started
        _save_checkpoint(checkpoint_path, policy, optimizer, iteration, episodes_done, elapsed, noise, config.exchange)
    progress.close()
    record = asdict(config)
    if config.exchange == "exact":
        del record["exchange"]  # absent means exact, as in policy.json's filter (folders trained before it stay as made)
    record["assignment"] = controller.assignment.to_dict()  # the protocol the rollouts ran
    record.update({"iterations": iteration, "episodes_seen": episodes_done, "wall_time_s": round(elapsed, 1),
                   "interrupted": stop.requested, "code_version": version})
    trained = Policy(controller, policy.to_weights(), record, config.exchange)
    trained.save(out)
    return trained
