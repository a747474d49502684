"""The PettingZoo parallel environment: a thin adapter over the Simulation."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from riskenv.envs.actions import to_commands
from riskenv.envs.observation import ObservationLayout
from riskenv.envs.rewards import RewardWeights, reward_term_rows
from riskenv.envs.state import encode_state, state_space
from riskenv.scenarios import presets as scenarios
from riskenv.scenarios.placement import Layout, check_layout, sample_layout
from riskenv.scenarios.scenario import Scenario, unknown_fields
from riskenv.sim.metrics import EpisodeMetrics, EpisodeRecorder
from riskenv.sim.overlays import Shape
from riskenv.sim.render import Renderer
from riskenv.sim.simulation import Simulation, StepResult
from riskenv.sim.world import CollisionEvent

RESET_OPTIONS = ("layout",)


class RiskNavEnv(ParallelEnv):
    """Robots drive to goals among moving obstacles that they only see through noise.

    **Agents** ``robot_0 … robot_{N-1}``, all acting at once every Δt (0.2 s).

    **Action** ``Box(-v_max, v_max, (2,), float32)``: the velocity command (m/s) held
    for Δt. Values outside the box are clipped (``infos[agent]["action_clipped"]``);
    NaN/inf, a wrong shape, an unknown agent or a missing live agent raise
    ``ValueError``; actions for agents that already finished are ignored.

    **Observation** one float32 vector per robot, see :mod:`riskenv.envs.observation`:
    own position and velocity, goal, a noisy measurement of every obstacle
    (σ_meas = 0.25 m, independent per robot), the other robots' exact positions and
    velocities. Decode with ``env.observation_layout.decode(obs)``. With a sensor
    that can miss (``scenario.sensor``, :mod:`riskenv.scenarios.sensor`), M measured
    flags follow and ``metadata["name"]`` is ``riskenv_v1``.

    **Reward** progress toward the goal, a goal bonus, a collision penalty and a time
    penalty, see :mod:`riskenv.envs.rewards`; ``infos[agent]["cost"]`` is 1.0 on a step with
    a collision (Safety-Gymnasium). ``infos[agent]`` also holds ``reward_terms``,
    ``distance_to_goal`` (m), ``collisions`` (contacts begun this step) and
    ``action_clipped``.

    **Episode end** a robot within ``goal_tolerance`` of its goal is terminated, leaves
    ``agents`` and stays parked as a still disc; all remaining robots are truncated
    after ``max_steps``. Collisions do not end the episode. When no agent is left,
    ``step({})`` returns empty dicts.

    **State** ``state()`` (in ``state_space``) is the global ground truth for a
    centralised critic, as PettingZoo's MPE provides: every robot's position,
    velocity, goal and parked flag and every obstacle's true position and velocity
    (:mod:`riskenv.envs.state`). A policy acts on observations only.

    **Ground truth** obstacle states never appear in observations or infos; they go to
    ``env.recorder`` (an :class:`~riskenv.sim.metrics.EpisodeRecorder`), read with
    :meth:`episode_metrics`, for evaluation only.

    **Seeding** ``reset(seed=s)`` fixes placement, obstacle motion and every
    measurement (three independent streams drawn from ``s``); ``reset()`` without a
    seed continues with the next episode of the same stream.

    Args:
        scenario: the world; see :class:`~riskenv.scenarios.scenario.Scenario`.
        render_mode: ``None``, ``"rgb_array"`` or ``"human"`` (needs pygame).
        reward_weights: weights of the reward terms.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": "riskenv_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 5,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: Scenario,
        render_mode: str | None = None,
        reward_weights: RewardWeights | None = None,
    ) -> None:
        if not isinstance(scenario, Scenario):
            raise ValueError(f"scenario must be a Scenario, got {scenario!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            modes = self.metadata["render_modes"]
            raise ValueError(f"render_mode must be one of {modes} or None, got {render_mode!r}")
        self.scenario = scenario
        self.render_mode = render_mode
        self.reward_weights = reward_weights or RewardWeights()
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / scenario.dt))}
        if scenario.sensor.can_miss:  # the observation carries measured flags
            self.metadata["name"] = "riskenv_v1"
        self.possible_agents = [f"robot_{i}" for i in range(scenario.n_robots)]
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self.agents: list[str] = []
        self.observation_layout = ObservationLayout.for_scenario(scenario)
        v = np.float32(scenario.v_max)
        self._observation_spaces = {
            a: self.observation_layout.space() for a in self.possible_agents
        }
        self._action_spaces = {
            a: gymnasium.spaces.Box(-v, v, (2,), np.float32) for a in self.possible_agents
        }
        self.state_space = state_space(scenario)
        self.simulation = Simulation(scenario)
        self._seed_root: np.random.SeedSequence | None = None
        self._overlays: tuple[Shape, ...] = ()
        self._renderer: Renderer | None = None

    # ------------------------------------------------------------------------ spaces

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        """The observation space of ``agent`` (the same object every call)."""
        return self._observation_spaces[self._known(agent)]

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        """The action space of ``agent`` (the same object every call)."""
        return self._action_spaces[self._known(agent)]

    def _known(self, agent: str) -> str:
        if agent not in self._action_spaces:
            raise ValueError(
                f"unknown agent {agent!r}; the agents are {', '.join(self.possible_agents)}"
            )
        return agent

    # ----------------------------------------------------------------------- episode

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        """Start an episode; ``options={"layout": Layout}`` overrides the placement once."""
        options = dict(options or {})
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            gymnasium.logger.warn(
                f"reset() ignores unknown options {unknown}; known: {list(RESET_OPTIONS)}"
            )
        if seed is not None:
            self._seed_root = np.random.SeedSequence(seed)
        elif self._seed_root is None:
            self._seed_root = np.random.SeedSequence()
        place, motion, sensing = (
            np.random.default_rng(s) for s in self._seed_root.spawn(1)[0].spawn(3)
        )
        self.simulation.reset(self._layout(options.get("layout"), place), motion, sensing)
        self.agents = self.possible_agents[:]
        self._overlays = ()
        distance = self.simulation.distance
        infos = {a: {"distance_to_goal": float(distance[i])} for i, a in enumerate(self.agents)}
        if self.render_mode == "human":
            self.render()
        return self._observations(self.agents), infos

    def _layout(self, layout: Layout | None, rng: np.random.Generator) -> Layout:
        sc = self.scenario
        if layout is None:
            return sample_layout(sc, rng)[0]
        if not isinstance(layout, Layout):
            raise ValueError(f"options['layout'] must be a riskenv.Layout, got {layout!r}")
        check_layout(layout, *sc.geometry, obstacle_max_speed=sc.obstacle_max_speed)
        return layout

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Apply one velocity command per live robot for Δt; see the class docstring."""
        if self.simulation.world is None:
            raise RuntimeError("call reset() before step()")
        sc = self.scenario
        commands, clipped = to_commands(actions, self.agents, self.possible_agents, sc.v_max)
        if not self.agents:
            return {}, {}, {}, {}, {}
        result = self.simulation.step(commands)
        truncate = self.simulation.steps >= sc.max_steps
        return self._transition(result, clipped, truncate)

    def _transition(
        self,
        result: StepResult,
        clipped: np.ndarray,
        truncate: bool,
    ) -> tuple[dict, dict, dict, dict, dict]:
        """Per-agent dicts for the agents live at the start of the step."""
        live = self.agents
        index = self._index
        contacts = [0] * len(self.possible_agents)
        for e in result.events:
            contacts[e.robot] += 1
            if e.other_kind == "robot":
                contacts[e.other] += 1
        obs = self._observations(live)
        arrived, touched = result.arrived.tolist(), result.touched.tolist()
        distance, clipped_list = result.distance.tolist(), clipped.tolist()
        terms = reward_term_rows(  # reward_terms per robot, in plain floats
            result.distance_before.tolist(), distance, arrived, touched, self.reward_weights
        )
        rewards, terminations, truncations, infos = {}, {}, {}, {}
        for a in live:
            i = index[a]
            progress, goal, collision, time = terms[i]  # the TERMS, in order
            rewards[a] = 0.0 + progress + goal + collision + time  # as sum(terms.values())
            terminations[a] = arrived[i]
            truncations[a] = truncate and not arrived[i]
            infos[a] = {
                "cost": 1.0 if touched[i] else 0.0,
                "reward_terms": {
                    "progress": progress,
                    "goal": goal,
                    "collision": collision,
                    "time": time,
                },  # the TERMS
                "distance_to_goal": distance[i],
                "collisions": contacts[i],
                "action_clipped": clipped_list[i],
            }
        self.agents = [a for a in live if not (terminations[a] or truncations[a])]
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """The global state (ground truth, for centralised critics; see
        :mod:`riskenv.envs.state`): a float32 vector in :attr:`state_space`."""
        sim = self.simulation
        if sim.world is None:
            raise RuntimeError("call reset() before state()")
        return encode_state(
            self.scenario, sim.positions, sim.velocities, sim.goals, ~sim.active,
            sim.world.obstacle_positions(), sim.obstacle_velocities,
        )  # fmt: skip

    def _observations(self, agents: Sequence[str]) -> dict[str, np.ndarray]:
        sim = self.simulation
        vectors = self.observation_layout.encode(
            sim.positions, sim.velocities, sim.goals, sim.measurements, sim.measured
        )
        if len(agents) == len(vectors):  # every robot, in order: its row
            return dict(zip(agents, vectors, strict=True))
        return {a: vectors[self._index[a]] for a in agents}

    # ---------------------------------------------------------------- evaluation API

    @property
    def recorder(self) -> EpisodeRecorder:
        """The ground-truth recorder of the current episode (for evaluation only)."""
        return self.simulation.recorder

    def episode_metrics(self) -> EpisodeMetrics:
        """The paper's columns for the current episode (ground truth; for evaluation only)."""
        if self.simulation.world is None:
            raise RuntimeError("call reset() before episode_metrics()")
        return self.recorder.metrics()

    @property
    def collision_events(self) -> list[CollisionEvent]:
        """Every collision of a robot this episode: pair, time and true distance."""
        return list(self.recorder.events)

    # --------------------------------------------------------------------- rendering

    def set_overlays(self, shapes: Sequence[Shape]) -> None:
        """Shapes to draw on the next frames (e.g. inflated safety discs); cleared on reset."""
        self._overlays = tuple(shapes)

    def render(self) -> np.ndarray | None:
        """An (H, W, 3) uint8 image in ``rgb_array`` mode; draws the window in ``human`` mode."""
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() called without a render_mode; pass render_mode='rgb_array' or 'human'"
            )
            return None
        if self.simulation.world is None:
            raise RuntimeError("call reset() before render()")
        if self._renderer is None:
            fps = self.metadata["render_fps"]
            self._renderer = Renderer(self.render_mode, self.scenario.workspace, fps)
        return self._renderer.draw(self.simulation.frame(self._overlays))

    def close(self) -> None:
        """Close the render window, if any, and release the physics world (a closed env
        needs ``reset()`` before it steps again)."""
        self.simulation.close()
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def parallel_env(
    scenario: str | Scenario = "paper-3r2o",
    *,
    render_mode: str | None = None,
    reward_weights: RewardWeights | None = None,
    **overrides: Any,
) -> RiskNavEnv:
    """The parallel environment for a named (or given) scenario, with fields overridden.

    ``overrides`` are :class:`~riskenv.scenarios.scenario.Scenario` fields, e.g.
    ``parallel_env("paper-5r4o", max_steps=200, sigma_meas=0.1)``, whose scenario is
    named by them, ``paper-5r4o[max_steps=200,sigma_meas=0.1]``; ``max_cycles`` is
    accepted as PettingZoo's name for ``max_steps``.
    """
    if "max_cycles" in overrides:
        if "max_steps" in overrides:
            raise ValueError("pass max_steps or its alias max_cycles, not both")
        overrides["max_steps"] = overrides.pop("max_cycles")
    if isinstance(scenario, str):
        scenario = scenarios.get(scenario)
    elif not isinstance(scenario, Scenario):
        raise ValueError(f"scenario must be a name or a Scenario, got {scenario!r}")
    unknown = unknown_fields(overrides, "parallel_env() option", "render_mode, reward_weights")
    if unknown:
        raise ValueError(unknown)
    scenario = scenarios.overridden(scenario, overrides)  # named by them: paper-5r4o[max_steps=200]
    return RiskNavEnv(scenario, render_mode=render_mode, reward_weights=reward_weights)


def env(scenario: str | Scenario = "paper-3r2o", **kwargs: Any):
    """The same environment in PettingZoo's AEC form (for ``api_test`` and friends)."""
    return parallel_to_aec(parallel_env(scenario, **kwargs))
