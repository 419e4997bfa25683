"""PettingZoo ``ParallelEnv`` adapter over the world: validation, spaces, observations,
rewards and infos. The simulation itself lives in ``envs.world``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from envs import observations as obs_table
from envs.config import EnvConfig
from envs.layout import Layout, random_layout
from envs.render import render_mosaic
from envs.scenarios import make_config, paper_layout
from envs.world import NUM_ROBOTS, CameraFrame, World

AGENTS = tuple(f"robot_{j}" for j in range(NUM_ROBOTS))


class MultiRobotTrackingEnv(ParallelEnv):
    """Three camera robots recognising and following a target car among look-alikes.

    Args:
        scenario: preset name (``clear``, ``lookalikes``, ``occlusion``, ``illumination``,
            ``hard``, ``paper``).
        render_mode: ``None`` or ``"rgb_array"`` (a mosaic of the three cameras and a map).
        config: a full ``EnvConfig`` instead of a preset (overrides still apply).
        **overrides: any ``EnvConfig`` field, e.g. ``max_cycles=100``, ``num_boxes=4``.
    """

    metadata = {
        "name": "multirobot_tracking_v0",
        "render_modes": ["rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(self, scenario: str = "hard", render_mode: str | None = None,
                 config: EnvConfig | None = None, **overrides: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of "
                             f"{self.metadata['render_modes']}, got {render_mode!r}")
        self.config = config.replace(**overrides) if config is not None \
            else make_config(scenario, **overrides)
        self.render_mode = render_mode
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        self.max_cycles = self.config.max_cycles
        self._action_space = {
            a: gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32) for a in self.possible_agents}
        self._observation_space = {
            a: gymnasium.spaces.Box(obs_table.LOW, obs_table.HIGH, dtype=np.float32)
            for a in self.possible_agents}
        self._world = World(self.config)
        self._np_random: np.random.Generator | None = None
        self._layout: Layout | None = None
        self._frames: list[CameraFrame] = []
        self._last_commands = np.zeros((NUM_ROBOTS, 2))
        self._collided = np.zeros(NUM_ROBOTS, dtype=bool)
        self._cycle = 0
        self._needs_reset = True
        n_objects = self._state_object_count()
        self._state_space = gymnasium.spaces.Box(-np.inf, np.inf, (4 * (NUM_ROBOTS + n_objects),),
                                                 np.float32)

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
    def reset(self, seed: int | None = None, options: dict | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        if seed is not None or self._np_random is None:
            self._np_random, _ = seeding.np_random(seed)
        if self.config.layout == "paper":
            self._layout = paper_layout(self.config)
        else:
            self._layout = random_layout(self.config, self._np_random, NUM_ROBOTS)
        self._world.build(self._layout)
        self.agents = list(self.possible_agents)
        self._cycle = 0
        self._last_commands = np.zeros((NUM_ROBOTS, 2))
        self._collided = np.zeros(NUM_ROBOTS, dtype=bool)
        self._needs_reset = False
        self._sense()
        infos = self._infos(self._reward_components())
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
            raise TypeError(f"actions must be a dict {{agent: action}}, got "
                            f"{type(actions).__name__}")
        missing = [a for a in self.agents if a not in actions]
        extra = [a for a in actions if a not in self.agents]
        if missing or extra:
            raise ValueError(f"actions must have exactly the keys {self.agents}; "
                             f"missing {missing}, unexpected {extra}")
        out = np.zeros((NUM_ROBOTS, 2))
        for j, agent in enumerate(self.possible_agents):
            a = actions[agent]
            if isinstance(a, (str, bytes)) or a is None:
                raise TypeError(f"action of {agent} must be a numeric array of shape (2,), "
                                f"got {type(a).__name__}")
            arr = np.asarray(a)
            if arr.dtype.kind not in "fiu":
                raise TypeError(f"action of {agent} must be numeric (float or int), got dtype "
                                f"{arr.dtype}")
            if arr.shape != (2,):
                raise ValueError(f"action of {agent} must have shape (2,) (forward speed, turn "
                                 f"rate), got shape {arr.shape}")
            arr = arr.astype(np.float64)
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"action of {agent} must be finite, got {arr.tolist()}")
            out[j] = np.clip(arr, -1.0, 1.0)
        return out

    def step(self, actions: dict[str, np.ndarray]):
        commands = self.validate_actions(actions)
        self._collided = self._world.move_robots(commands)
        self._last_commands = commands
        self._world.advance_objects()
        self._cycle += 1
        self._sense()
        components = self._reward_components()
        reward = float(components["total"])
        obs = self._observations()
        infos = self._infos(components)
        truncated = self._cycle >= self.max_cycles
        rewards = {a: reward for a in self.agents}
        terminations = {a: False for a in self.agents}
        truncations = {a: truncated for a in self.agents}
        if truncated:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    # ----------------------------------------------------------------- sensing & GT
    def _sense(self) -> None:
        self._frames = [self._world.render(j) for j in range(NUM_ROBOTS)]
        self._visible = np.array([self._world.visible_fraction(j) for j in range(NUM_ROBOTS)])

    def _reward_components(self) -> dict[str, float]:
        visibility = float(self._visible.mean())
        collisions = int(self._collided.sum())
        penalty = self.config.collision_penalty * collisions
        return {"visibility": visibility, "collisions": float(collisions),
                "collision_penalty": -penalty, "total": visibility - penalty}

    def _observations(self) -> dict[str, np.ndarray]:
        cfg = self.config
        poses = self._world.robot_poses
        diag = float(np.hypot(cfg.arena_x_m, cfg.arena_y_m))
        out = {}
        ix = obs_table.INDEX
        for j, agent in enumerate(self.possible_agents):
            v = np.zeros(obs_table.SIZE, dtype=np.float32)
            x, y, yaw = poses[j]
            v[ix["self_x"]] = x / (cfg.arena_x_m / 2)
            v[ix["self_y"]] = y / (cfg.arena_y_m / 2)
            v[ix["self_cos_yaw"]] = np.cos(yaw)
            v[ix["self_sin_yaw"]] = np.sin(yaw)
            v[ix["last_speed"]], v[ix["last_turn"]] = self._last_commands[j]
            v[ix["collided"]] = float(self._collided[j])
            c, s = np.cos(yaw), np.sin(yaw)
            for k, m in enumerate(m for m in range(NUM_ROBOTS) if m != j):
                dx, dy = poses[m, 0] - x, poses[m, 1] - y
                v[ix[f"mate{k + 1}_dx"]] = (c * dx + s * dy) / diag
                v[ix[f"mate{k + 1}_dy"]] = (-s * dx + c * dy) / diag
                v[ix[f"mate{k + 1}_cos_rel_yaw"]] = np.cos(poses[m, 2] - yaw)
                v[ix[f"mate{k + 1}_sin_rel_yaw"]] = np.sin(poses[m, 2] - yaw)
            out[agent] = np.clip(v, obs_table.LOW, obs_table.HIGH)
        return out

    def ground_truth(self, j: int) -> dict[str, Any]:
        """Ground truth for robot ``j`` (evaluation and reward only, never an agent input)."""
        world = self._world
        seg = self._frames[j].seg
        target_id = world.body_ids[0]
        counts = np.bincount((seg.ravel() + 1), minlength=1)
        ys, xs = np.nonzero(seg == target_id)
        box = None if len(xs) == 0 else (int(xs.min()), int(ys.min()),
                                         int(xs.max() - xs.min() + 1), int(ys.max() - ys.min() + 1))
        names = {bid: o.name for bid, o in zip(world.body_ids, self._layout.objects, strict=False)}
        in_view = tuple(sorted(names[i - 1] for i in np.nonzero(counts)[0]
                               if (i - 1) in names))
        tx, ty, tyaw = world.object_poses[0]
        return {
            "target_xy": (float(tx), float(ty)),
            "target_yaw": float(tyaw),
            "visible_fraction": float(self._visible[j]),
            "target_box": box,
            "target_pixels": int(len(xs)),
            "objects_in_view": in_view,
            "robot_pose": tuple(float(v) for v in world.robot_poses[j]),
        }

    def _infos(self, components: dict[str, float]) -> dict[str, dict]:
        return {
            agent: {"ground_truth": self.ground_truth(j),
                    "reward_components": dict(components),
                    "collided": bool(self._collided[j]),
                    "cycle": self._cycle}
            for j, agent in enumerate(self.possible_agents)
        }

    # ------------------------------------------------------------------ render/state
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gymnasium.logger.warn("render() called with render_mode=None; pass "
                                  "render_mode='rgb_array' to the constructor")
            return None
        if self._needs_reset:
            raise RuntimeError("render() called before reset()")
        return render_mosaic(self.config, self._layout, self._world, self._frames)

    def state(self) -> np.ndarray:
        """Global state (ground truth, for centralised critics): robot poses, then every
        object's pose, each as (x, y, cos yaw, sin yaw)."""
        if self._needs_reset:
            raise RuntimeError("state() called before reset()")
        poses = np.vstack([self._world.robot_poses, self._world.object_poses])
        return np.column_stack([poses[:, 0], poses[:, 1], np.cos(poses[:, 2]),
                                np.sin(poses[:, 2])]).astype(np.float32).ravel()

    def camera_frames(self) -> list[CameraFrame]:
        """The current camera frames (``rgb`` is what perception sees; ``seg`` is ground truth)."""
        return list(self._frames)

    @property
    def world(self) -> World:
        return self._world

    @property
    def layout(self) -> Layout | None:
        return self._layout

    def close(self) -> None:
        self._world.close()
