"""The PyBullet world and the PettingZoo environments.

>>> import envs
>>> env = envs.parallel_env(scenario="hard", render_mode="rgb_array")
>>> obs, infos = env.reset(seed=0)
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils import wrappers
from pettingzoo.utils.conversions import parallel_to_aec

from envs.config import EnvConfig
from envs.parallel_env import AGENTS, MultiRobotTrackingEnv
from envs.scenarios import PRESETS, SCENARIOS, make_config, paper_script

raw_env = MultiRobotTrackingEnv


def parallel_env(
    scenario: str = "hard", render_mode: str | None = None, **overrides: Any
) -> MultiRobotTrackingEnv:
    """The PettingZoo ``ParallelEnv`` (see ``MultiRobotTrackingEnv`` for the arguments)."""
    return MultiRobotTrackingEnv(scenario=scenario, render_mode=render_mode, **overrides)


def env(scenario: str = "hard", render_mode: str | None = None, **overrides: Any):
    """The AEC version (through PettingZoo's ``parallel_to_aec`` and ``OrderEnforcingWrapper``)."""
    aec = parallel_to_aec(parallel_env(scenario, render_mode, **overrides))
    return wrappers.OrderEnforcingWrapper(aec)


__all__ = [
    "AGENTS",
    "EnvConfig",
    "MultiRobotTrackingEnv",
    "PRESETS",
    "SCENARIOS",
    "env",
    "make_config",
    "paper_script",
    "parallel_env",
    "raw_env",
]
