"""Policy folders: `policy.json` + `weights.npz` + `MODEL_CARD.md` (contract in ARCHITECTURE.md).

`policy.json` holds everything needed to rebuild the controller: dynamics and
limits, observation sizes and radii, graph k and communication radius, filter
taps and layers, how the filter exchanges its hop values (`filter.exchange`:
"exact", every hop within the step, or "delayed", one message per step,
gpg_core.delayed_filter; "exact" when absent), and how it was trained. The weights are a plain npz (no
pickle). Nothing here imports torch.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gpg_core.docking import approach_share, disks_within, dock
from gpg_core.dynamics import Dynamics, command_from_action
from gpg_core.graph import GraphShift, graph_shift
from gpg_core.assignment.batched import NoAssignment, make_assignment
from gpg_core.assignment.protocol import ProtocolSpec
from gpg_core.delayed_filter import EXCHANGES, DelayedFilter
from gpg_core.graph_filter import FilterWeights, policy_mean
from gpg_core.observation import ObservationSpec, observe
from gpg_core.safety import SafetySpec, shield

WEIGHTS_FILE = "weights.npz"
CONFIG_FILE = "policy.json"
POLICY_KEYS = ("dynamics", "dt", "v_max", "a_max", "observation", "graph_k", "comm_radius", "robot_radius",
               "dock_radius", "assignment", "filter", "weights", "training")
FILTER_KEYS = ("layers", "taps", "widths", "activation", "exchange_rounds", "exchange")


class PolicyError(ValueError):
    """A policy folder that is missing or malformed."""


@dataclass(frozen=True)
class ControllerConfig:
    """What a robot needs besides the weights (lengths m, times s).

    Attributes:
        dynamics: model and limits.
        observation: observation sizes and radii.
        graph_k: neighbours per robot in the communication graph.
        comm_radius: robots farther apart are never linked, m.
        robot_radius: robot radius the policy and its safety filter assume, m.
        dock_radius: within this distance of its target a robot takes the final
            approach of gpg_core.docking instead of the policy's action, m (0: off).
        assignment: the assignment protocol's constants (gpg_core.assignment.protocol.ProtocolSpec: its round
            time, links, message slots, timeouts).
    """

    dynamics: Dynamics = field(default_factory=Dynamics)
    observation: ObservationSpec = field(default_factory=ObservationSpec)
    graph_k: int = 3
    comm_radius: float = 3.0
    robot_radius: float = 0.1
    dock_radius: float = 0.0
    assignment: ProtocolSpec = field(default_factory=ProtocolSpec)

    def to_dict(self) -> dict:
        return {
            "dynamics": self.dynamics.kind,
            "dt": self.dynamics.dt,
            "v_max": self.dynamics.v_max,
            "a_max": self.dynamics.a_max,
            "observation": self.observation.to_dict(),
            "graph_k": self.graph_k,
            "comm_radius": self.comm_radius,
            "robot_radius": self.robot_radius,
            "dock_radius": self.dock_radius,
            "assignment": self.assignment.to_dict(),
        }

    @classmethod
    def from_dict(cls, data: dict) -> "ControllerConfig":
        return cls(
            dynamics=Dynamics(kind=data["dynamics"], dt=float(data["dt"]), v_max=float(data["v_max"]), a_max=float(data.get("a_max", 2.0))),
            observation=ObservationSpec.from_dict(data["observation"]),
            graph_k=int(data["graph_k"]),
            comm_radius=float(data["comm_radius"]),
            robot_radius=float(data.get("robot_radius", 0.1)),
            dock_radius=float(data.get("dock_radius", 0.0)),
            assignment=ProtocolSpec.from_dict(data.get("assignment", {})),
        )

    def control_step(self, act, positions, velocities, goals, obstacles, assignment=None, safe: bool = True,
                     robot_radius: float | None = None) -> "ControlStep":
        """One control step of every robot at once, the pipeline training and gpg-eval share: the goal each
        robot holds in `assignment` (the strategy of `make_assignment`), observe, filter (`act(observation,
        shift) -> [B, N, 2]` actions in units of the control limit: the graph filter, its noisy sample in
        training, or a hand-written controller), final approach, safety filter; then the assignment's rounds
        until the next step (gpg_core.assignment.batched). Arrays [B, N, ...]; RobotController runs the same
        stages for one robot, the filter spread over its exchange rounds."""
        assignment = assignment if assignment is not None else NoAssignment()
        held = assignment.held(positions, goals)
        observation, shift = self.observe(positions, velocities, goals, obstacles, held=held)
        action = act(observation, shift)
        approached = self.final_approach(observation, action)
        command = self.command(approached, positions, velocities, obstacles, safe=safe, robot_radius=robot_radius,
                               approaching=self.approaching(observation))
        assignment.rounds(positions, goals)
        return ControlStep(observation, shift, action, approached, command)

    def make_assignment(self, batch: int, num_robots: int):
        """The batched assignment of this goal selection (gpg_core.assignment.batched)."""
        return make_assignment(self, batch, num_robots)

    def observe(self, positions, velocities, goals, obstacles, rows=None, held=None) -> tuple[np.ndarray, GraphShift]:
        """Observation [B, Q, F] and graph rows of robots `rows` (default all); `held` [B, Q]: the goal each
        holds in the assignment (goal selection `assigned`)."""
        return self.observation_of(positions, velocities, goals, obstacles, rows, held), self.graph(positions, rows)

    def observation_of(self, positions, velocities, goals, obstacles, rows=None, held=None) -> np.ndarray:
        """The observation [B, Q, F] of `observe` alone."""
        return observe(self.observation, positions, goals, obstacles, velocities, rows, held)

    def graph(self, positions, rows=None) -> GraphShift:
        """The filter's graph rows of robots `rows` (default all): graph_k nearest within comm_radius."""
        return graph_shift(positions, self.graph_k, self.comm_radius, rows)

    def final_approach(self, observation, action, gain: float = 1.0, in_flight=None) -> np.ndarray:
        """The policy's action [B, Q, 2] with gpg_core.docking's final approach where it applies."""
        return dock(self.dynamics, self.observation, self.dock_radius, observation, action, gain, in_flight)

    def approaching(self, observation, in_flight=None) -> np.ndarray:
        """[B, Q] bool: the robots on their final approach (gpg_core.docking.approach_share > 0)."""
        return approach_share(self.observation, self.dock_radius, observation, in_flight) > 0

    def command(self, action, positions, velocities, obstacles, rows=None, safe: bool = True,
                robot_radius: float | None = None, approaching=None, hold_s: float = 0.0) -> np.ndarray:
        """Policy action (units of the control limit) -> command, through the safety filter if `safe`.

        The filter protects `robot_radius` (m; default the radius the policy was trained for):
        pass the real robots' radius when it differs. `hold_s`: s the command stays in force
        (SafetySpec.hold_s; 0: a step).
        """
        command = command_from_action(self.dynamics, action)
        if not safe:
            return command
        spec = SafetySpec(robot_radius=self.robot_radius if robot_radius is None else robot_radius, hold_s=hold_s)
        may_detour = None
        if approaching is not None:  # on the final approach, no detour, unless beside a disk (module of docking)
            near = self.dock_radius + self.observation.detour_clearance
            may_detour = ~np.asarray(approaching, dtype=bool) | disks_within(positions, obstacles, near, rows)
        return shield(spec, self.dynamics, positions, command, obstacles, velocities, rows, may_detour)


@dataclass
class ControlStep:
    """What `ControllerConfig.control_step` saw and did: observation [B, N, F], graph, the filter's action
    and that action after the final approach ([B, N, 2], units of the control limit), command [B, N, 2]."""

    observation: np.ndarray
    shift: GraphShift
    action: np.ndarray
    approached: np.ndarray
    command: np.ndarray


@dataclass
class Policy:
    """A trained controller: config + weights + training record."""

    config: ControllerConfig
    weights: FilterWeights
    training: dict = field(default_factory=dict)
    exchange: str = "exact"  # how the filter's hop values pass between robots (delayed_filter.EXCHANGES)

    def act(self, observation: np.ndarray, shift: GraphShift) -> np.ndarray:
        """The filter's mean action [B, N, 2] (units of the control limit) for observation [B, N, F], the
        centralised numpy forward pass (`ControllerConfig.control_step` runs it with the other stages).

        Every row depends only on what that robot senses and on its K-hop
        neighbourhood, so computing all rows at once equals computing each robot's
        row on its own (see graph_filter.LocalFilterPass).
        """
        if self.exchange != "exact":
            raise ValueError(f"a policy with exchange {self.exchange!r} keeps state between steps: use actor()")
        return policy_mean(self.weights, shift, observation)

    def actor(self):
        """The filter stage for one run, called once per control step like `act`: `act` itself for the exact
        exchange; for the delayed one a DelayedFilter that keeps the messages of the step before."""
        return self.act if self.exchange == "exact" else DelayedFilter(self.weights)

    @property
    def messages_per_step(self) -> int:
        """Feature messages a robot sends per control step: one per hop beyond the first of every layer (exact),
        or one (delayed)."""
        return self.weights.exchange_rounds if self.exchange == "exact" else 1

    def save(self, folder: str | Path) -> Path:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        weights = self.weights
        description = self.config.to_dict()
        description.update(
            {
                "filter": {
                    "layers": weights.num_layers,
                    "taps": [int(h.shape[0]) for h in weights.taps],
                    "widths": [int(h.shape[1]) for h in weights.taps] + [2],
                    "activation": weights.activation,
                    "exchange_rounds": self.messages_per_step,
                    **({} if self.exchange == "exact" else {"exchange": self.exchange}),  # absent: exact
                },
                "weights": WEIGHTS_FILE,
                "training": self.training,
            }
        )
        (folder / CONFIG_FILE).write_text(json.dumps(description, indent=1))
        weights.save(folder / WEIGHTS_FILE)
        return folder


def load_policy(folder: str | Path) -> Policy:
    """Read a policy folder, raising PolicyError with one clear sentence on any problem."""
    folder = Path(folder)
    config_path = folder / CONFIG_FILE
    if not folder.is_dir():
        raise PolicyError(f"{folder}: no such policy folder")
    if not config_path.is_file():
        raise PolicyError(f"{folder}: not a policy folder (no {CONFIG_FILE})")
    try:
        description = json.loads(config_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise PolicyError(f"{config_path}: not valid JSON ({error})") from None
    if not isinstance(description, dict):
        raise PolicyError(f"{config_path}: expected a JSON object, got {type(description).__name__}")
    problem = _description_problem(description)
    if problem:
        raise PolicyError(f"{config_path}: {problem}")
    try:
        config = ControllerConfig.from_dict(description)
        config.assignment.rounds_per_step(config.dynamics.dt)
    except (KeyError, TypeError, ValueError) as error:
        raise PolicyError(f"{config_path}: malformed ({error})") from None
    weights_path = folder / description.get("weights", WEIGHTS_FILE)
    try:
        weights = FilterWeights.load(weights_path)
    except Exception as error:  # noqa: BLE001 -- whatever a damaged file raises (BadZipFile, EOFError, zlib.error)
        raise PolicyError(f"{weights_path}: cannot read the weights ({type(error).__name__}: {error})") from None
    problem = _weights_problem(weights, description, config)
    if problem:
        raise PolicyError(f"{weights_path}: {problem}")
    exchange = description.get("filter", {}).get("exchange", "exact")
    if exchange not in EXCHANGES:
        raise PolicyError(f"{config_path}: filter.exchange is {exchange!r}, expected one of {', '.join(EXCHANGES)}")
    return Policy(config, weights, description.get("training", {}), exchange)


def _description_problem(description: dict) -> str | None:
    """One line on what policy.json's `description` gets wrong (unknown keys, limits that are not positive
    finite numbers, weights trained for other dynamics), or None."""
    from gpg_core.scenario import unknown_key_error

    problem = unknown_key_error("top level", description, POLICY_KEYS)
    if problem is None and isinstance(description.get("filter"), dict):
        problem = unknown_key_error("filter", description["filter"], FILTER_KEYS)
    if problem:
        return problem
    for key in ("observation", "assignment", "filter", "training"):
        if key in description and not isinstance(description[key], dict):
            return f"{key} is {description[key]!r}, expected a mapping"
    for key in ("dynamics", "weights"):
        if key in description and not (isinstance(description[key], str) and description[key]):
            return f"{key} is {description[key]!r}, expected a name"
    if "observation" in description:
        from dataclasses import fields as dataclass_fields

        from gpg_core.observation import RETIRED_FIELDS

        known = tuple(f.name for f in dataclass_fields(ObservationSpec)) + tuple(RETIRED_FIELDS)
        problem = unknown_key_error("observation", description["observation"], known)
        if problem:
            return problem
    positive = ("dt", "v_max", "a_max", "comm_radius", "robot_radius")
    for key in positive + ("dock_radius",):
        if key not in description:
            continue
        value = description[key]
        number = isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value)
        if not number or value < 0 or (key in positive and value == 0):
            bound = "> 0" if key in positive else ">= 0"
            return f"{key} is {value!r}, expected a number {bound}"
    graph_k = description.get("graph_k")
    if graph_k is not None and not (isinstance(graph_k, int) and not isinstance(graph_k, bool) and graph_k >= 1):
        return f"graph_k is {graph_k!r}, expected a whole number >= 1"
    trained = description.get("training", {}).get("dynamics")
    if trained and description.get("dynamics") != trained:
        return (f"dynamics is {description.get('dynamics')!r}, but these weights were trained for {trained!r} "
                f"(training.dynamics): a policy runs only on the dynamics it learnt")
    return None


def _weights_problem(weights: FilterWeights, description: dict, config: ControllerConfig) -> str | None:
    """One line on weights that cannot be the filter policy.json describes (layer shapes that do not chain,
    widths or taps other than its `filter`, an observation of another size, values that are not finite), or
    None."""
    from gpg_core.graph_filter import ACTIVATIONS

    if weights.num_layers == 0 or len(weights.biases) != weights.num_layers:
        return f"{weights.num_layers} layers of taps and {len(weights.biases)} of biases, expected as many (>= 1)"
    for layer, (taps, bias) in enumerate(zip(weights.taps, weights.biases)):
        if taps.ndim != 3 or bias.shape != (taps.shape[-1],):
            return f"layer {layer}: taps {list(taps.shape)} and bias {list(bias.shape)} do not fit ([K, F, G] and [G])"
        if layer and taps.shape[1] != weights.taps[layer - 1].shape[2]:
            return f"layer {layer} takes {taps.shape[1]} features, layer {layer - 1} gives {weights.taps[layer - 1].shape[2]}"
    if weights.taps[-1].shape[2] != 2:
        return f"the last layer gives {weights.taps[-1].shape[2]} values, expected 2 (the action)"
    if weights.input_size != config.observation.size:
        return (f"the weights take {weights.input_size} features, the observation in {CONFIG_FILE} has "
                f"{config.observation.size}")
    described = description.get("filter", {})
    widths = [int(h.shape[1]) for h in weights.taps] + [2]
    taps = [int(h.shape[0]) for h in weights.taps]
    for key, actual in (("widths", widths), ("taps", taps), ("layers", weights.num_layers)):
        if key in described and described[key] != actual:
            return f"the weights have {key} {actual}, {CONFIG_FILE}'s filter says {described[key]}"
    if weights.activation not in ACTIVATIONS:
        return f"activation {weights.activation!r}, expected one of {', '.join(ACTIVATIONS)}"
    arrays = [("log_std", weights.log_std)] + [(f"layer{l}_taps", h) for l, h in enumerate(weights.taps)] + \
        [(f"layer{l}_bias", b) for l, b in enumerate(weights.biases)]
    for name, array in arrays:
        if not np.all(np.isfinite(array)):
            return f"{name} holds values that are not finite (NaN or inf)"
    return None
