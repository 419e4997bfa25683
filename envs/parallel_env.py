"""PettingZoo ``ParallelEnv`` adapter: validation, spaces, reset, step, render, close.

It only translates between the API and the modules that do the work: the simulation
(``envs.world``), the team's sensing loop (``envs.sensing``), the ground truth
(``envs.ground_truth``), the rewards (``envs.rewards``), the observation rows
(``envs.observations``) and the rendering (``envs.render``, ``envs.window``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from time import perf_counter
from typing import Any

import gymnasium
import numpy as np
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from envs import observations as obs_table
from envs.config import EnvConfig
from envs.ground_truth import StepTruth, robot_ground_truth, step_truth
from envs.layout import Layout, random_layout
from envs.render import mosaic
from envs.rewards import RewardInputs, rewards
from envs.scenarios import make_config, paper_layout
from envs.sensing import SensedStep, TeamSensing
from envs.window import MosaicWindow
from envs.world import NUM_ROBOTS, CameraFrame, World

AGENTS = tuple(f"robot_{j}" for j in range(NUM_ROBOTS))


class MultiRobotTrackingEnv(ParallelEnv):
    """Three camera robots recognising and following a target car among look-alikes.

    Args:
        scenario: preset name (``clear``, ``lookalikes``, ``occlusion``, ``illumination``,
            ``hard``, ``paper``).
        render_mode: ``None``, ``"rgb_array"`` (``render()`` returns a mosaic of the three
            cameras and a map) or ``"human"`` (``render()`` shows the mosaic in a window
            and returns None; without a display it warns once and draws off-screen).
        config: a full ``EnvConfig`` instead of a preset (overrides still apply).
        **overrides: any ``EnvConfig`` field, e.g. ``max_cycles=100``, ``num_boxes=4``.
    """

    metadata = {
        "name": "multirobot_tracking_v0",
        "render_modes": ["rgb_array", "human"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: str = "hard",
        render_mode: str | None = None,
        config: EnvConfig | None = None,
        **overrides: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of "
                f"{self.metadata['render_modes']}, got {render_mode!r}"
            )
        self.config = (
            config.replace(**overrides)
            if config is not None
            else make_config(scenario, **overrides)
        )
        self.render_mode = render_mode
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        self.max_cycles = self.config.max_cycles
        self._action_space = {
            a: gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32) for a in self.possible_agents
        }
        low, high = obs_table.observation_bounds(self.config.range_beams, self.config.track_fields)
        self._observation_space = {
            a: gymnasium.spaces.Box(low, high, dtype=np.float32) for a in self.possible_agents
        }
        self._sensing = TeamSensing(self.config)  # before the world: no leak on error
        self._world = World(self.config)
        self._window = MosaicWindow(self.metadata["name"]) if render_mode == "human" else None
        self._seconds = {"world": 0.0, "ground_truth": 0.0}  # (the sensing times the rest)
        self._sensed: SensedStep | None = None
        self._truth: StepTruth | None = None
        self._np_random: np.random.Generator | None = None
        self._layout: Layout | None = None
        self._last_commands = np.zeros((NUM_ROBOTS, 2))
        self._collided = np.zeros(NUM_ROBOTS, dtype=bool)
        self._cycle = 0
        self._needs_reset = True
        n_objects = self._state_object_count()
        self._state_space = gymnasium.spaces.Box(
            -np.inf, np.inf, (4 * (NUM_ROBOTS + n_objects),), np.float32
        )

    # ------------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._observation_space[self._check_agent(agent)]

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._action_space[self._check_agent(agent)]

    @property
    def state_space(self) -> gymnasium.spaces.Box:
        return self._state_space

    def _check_agent(self, agent: str) -> str:
        if agent not in self._action_space:
            raise KeyError(f"unknown agent {agent!r}; agents are {self.possible_agents}")
        return agent

    def _state_object_count(self) -> int:
        c = self.config
        if c.layout == "paper":
            return len(paper_layout(c).objects)
        return 1 + c.num_lookalikes + c.num_boxes + c.num_pillars + c.num_wall_segments

    # ------------------------------------------------------------------------- reset
    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        if seed is not None or self._np_random is None:
            self._np_random, _ = seeding.np_random(seed)
        cfg = self._sensing.draw_target(self._np_random)  # (EnvConfig.target_choices)
        if cfg.layout == "paper":
            self._layout = paper_layout(cfg)
        else:
            self._layout = random_layout(cfg, self._np_random, NUM_ROBOTS)
        self._world.build(self._layout)
        self.agents = list(self.possible_agents)
        self._cycle = 0
        self._last_commands = np.zeros((NUM_ROBOTS, 2))
        self._collided = np.zeros(NUM_ROBOTS, dtype=bool)
        self._needs_reset = False
        self._sensing.reset()
        self._sense()
        infos = self._infos(*self._rewards())
        return self._observations(), infos

    # -------------------------------------------------------------------------- step
    def validate_actions(self, actions: Any) -> np.ndarray:
        """Check an action dict and return it as a (3, 2) float64 array, clipped to [-1, 1].

        Raises ``RuntimeError`` before ``reset`` or after the episode ended, ``ValueError`` /
        ``TypeError`` naming the agent and the problem otherwise. Nothing is changed.
        """
        if self._needs_reset:
            raise RuntimeError("step() called before reset(); call reset() first")
        if not self.agents:
            raise RuntimeError("step() called after the episode ended; call reset() first")
        if not isinstance(actions, Mapping):
            raise TypeError(
                f"actions must be a dict {{agent: action}}, got {type(actions).__name__}"
            )
        missing = [a for a in self.agents if a not in actions]
        extra = [a for a in actions if a not in self.agents]
        if missing or extra:
            raise ValueError(
                f"actions must have exactly the keys {self.agents}; "
                f"missing {missing}, unexpected {extra}"
            )
        # Plain floats on the six numbers: numpy's per-call cost would be most of the time
        # (float() rounds any real dtype to float64 as numpy's cast does).
        rows = []
        for agent in self.possible_agents:
            a = actions[agent]
            if isinstance(a, (str, bytes)) or a is None:
                raise TypeError(
                    f"action of {agent} must be a numeric array of shape (2,), "
                    f"got {type(a).__name__}"
                )
            arr = np.asarray(a)
            if arr.dtype.kind not in "fiu":
                raise TypeError(
                    f"action of {agent} must be numeric (float or int), got dtype {arr.dtype}"
                )
            if arr.shape != (2,):
                raise ValueError(
                    f"action of {agent} must have shape (2,) (forward speed, turn "
                    f"rate), got shape {arr.shape}"
                )
            rows.append([float(v) for v in arr.tolist()])
        for agent, (speed, turn) in zip(self.possible_agents, rows, strict=True):
            if not (math.isfinite(speed) and math.isfinite(turn)):
                raise ValueError(f"action of {agent} must be finite, got {[speed, turn]}")
        return np.array([[min(max(v, -1.0), 1.0) for v in row] for row in rows])

    def step(self, actions: dict[str, np.ndarray]):
        commands = self.validate_actions(actions)
        t0 = perf_counter()
        self._collided = self._world.move_robots(commands)
        self._last_commands = commands
        self._world.advance_objects()
        self._seconds["world"] += perf_counter() - t0
        self._cycle += 1
        self._sense()
        components, own = self._rewards()
        obs = self._observations()
        infos = self._infos(components, own)
        truncated = self._cycle >= self.max_cycles
        rewards = {a: float(own[j]) for j, a in enumerate(self.agents)}
        terminations = {a: False for a in self.agents}
        truncations = {a: truncated for a in self.agents}
        if truncated:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def _sense(self) -> None:
        """The team senses (images only); then the ground truth, for reward and info."""
        self._sensed = self._sensing.step(self._world)
        t0 = perf_counter()
        self._truth = step_truth(self._world, self._sensed.frames, self._sensed.fused)
        self._seconds["ground_truth"] += perf_counter() - t0

    def _rewards(self) -> tuple[dict[str, float], np.ndarray]:
        out, cfg = self._sensed.fused, self.config
        inputs = RewardInputs(
            self._truth.visible,
            self._collided,
            out.decision,
            self._truth.on_target,
            out.V,
            out.vote_terms,
            cfg.collision_penalty,
            cfg.false_lock_penalty,
            cfg.clearance_penalty,
            cfg.clearance_margin_m,
            # (ground truth, for the shaping term only; not computed while it is off)
            self._world.robot_gaps() if cfg.clearance_penalty > 0 else None,
        )
        return rewards(cfg.reward_mode, inputs)

    def _observations(self) -> dict[str, np.ndarray]:
        sensed = self._sensed
        rows = obs_table.observation_rows(
            self.config,
            self._world.robot_poses,
            self._last_commands,
            self._collided,
            sensed.free_ranges,
            sensed.fused,
            sensed.measurements,
            [sensed.decided_box(j) for j in range(NUM_ROBOTS)],
            self._world.range_scan() if self.config.range_beams else None,
            self.config.track_fields,
            sensed.track_xy,
        )
        return {agent: rows[j] for j, agent in enumerate(self.possible_agents)}

    def _infos(self, components: dict[str, float], own: np.ndarray) -> dict[str, dict]:
        fusion = self.fusion_state()
        own_rewards, collided = own.tolist(), self._collided.tolist()
        return {
            agent: {
                "ground_truth": self.ground_truth(j),
                "fusion": fusion,
                "reward_components": {**components, "own": own_rewards[j]},
                "collided": collided[j],
                "cycle": self._cycle,
            }
            for j, agent in enumerate(self.possible_agents)
        }

    # ------------------------------------------------------------- step's products
    def decided_box(self, j: int) -> tuple[float, float, float, float] | None:
        """Robot ``j``'s box on the team's decided region (its tracked box while tracking)."""
        return self._sensed.decided_box(j)

    def fusion_state(self) -> dict[str, Any]:
        """The whole fusion state of the current step (what ``info["fusion"]`` holds)."""
        return self._sensed.fusion_state()

    def ground_truth(self, j: int) -> dict[str, Any]:
        """Ground truth for robot ``j`` (evaluation and reward only, never an agent input)."""
        return robot_ground_truth(self._world, self._sensed.frames[j], self._truth, j)

    @property
    def sensed(self) -> SensedStep | None:
        """What the team sensed in the current step (frames, perception, free space,
        fusion output); None before the first ``reset``."""
        return self._sensed

    # ------------------------------------------------------------------ render/state
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() called with render_mode=None; pass "
                "render_mode='rgb_array' to the constructor"
            )
            return None
        if self._needs_reset:
            raise RuntimeError("render() called before reset()")
        frame = mosaic(self.config, self._layout, self._world, self._sensed, self._cycle)
        if self._window is None:
            return frame
        self._window.show(frame)
        return None

    def state(self) -> np.ndarray:
        """Global state (ground truth, for centralised critics): robot poses, then every
        object's pose, each as (x, y, cos yaw, sin yaw)."""
        if self._needs_reset:
            raise RuntimeError("state() called before reset()")
        poses = np.vstack([self._world.robot_poses, self._world.object_poses])
        return (
            np.column_stack([poses[:, 0], poses[:, 1], np.cos(poses[:, 2]), np.sin(poses[:, 2])])
            .astype(np.float32)
            .ravel()
        )

    def stage_seconds(self) -> dict[str, float]:
        """Seconds spent per stage of the step since the env was created: ``world``
        (moving the robots and the objects), ``render``, ``perception`` (all robots; split
        further in ``perception_stages``), ``free_space``, ``fusion`` (geometry,
        association, Algorithm 1), ``tracker_control`` (starting/stopping trackers),
        ``ground_truth`` (visible fractions for reward and info). ``world`` and
        ``render`` are the step's floor (what ``benchmarks/throughput.py`` times alone);
        what the step spends beyond the sum of all stages is glue (actions, observations,
        rewards, infos)."""
        return {
            "world": self._seconds["world"],
            **self._sensing.stage_seconds,
            "ground_truth": self._seconds["ground_truth"],
        }

    def perception_stages(self) -> dict[str, float]:
        """Seconds per perception stage, summed over the robots."""
        return self._sensing.perception_stages()

    def camera_frames(self) -> list[CameraFrame]:
        """The current camera frames (``rgb`` is what perception sees; ``seg`` is ground truth)."""
        return [] if self._sensed is None else list(self._sensed.frames)

    @property
    def world(self) -> World:
        return self._world

    @property
    def layout(self) -> Layout | None:
        return self._layout

    def close(self) -> None:
        if self._window is not None:
            self._window.close()
        self._world.close()
