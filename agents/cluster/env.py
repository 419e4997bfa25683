"""The parallel env as an RLlib ``MultiAgentEnv``: :class:`RllibEnv`.

RLlib builds the env from a class and a config dict in every env runner, and a checkpoint
rebuilds it in a fresh process from the same class: an importable class restores where a
``register_env`` name would not. The observation, action and reward are the env's own
(float32 observations within their bounds, ``(speed, turn)`` in [-1, 1]).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

import envs


def env_config(scenario: str, overrides: Mapping[str, Any]) -> dict[str, Any]:
    """The ``env_config`` dict of :class:`RllibEnv` (plain JSON values)."""
    return {"scenario": scenario, "overrides": dict(overrides)}


class RllibEnv(ParallelPettingZooEnv):
    """``envs.parallel_env(config["scenario"], **config["overrides"])`` for RLlib.

    Args:
        config: :func:`env_config`'s dict (RLlib passes it as an ``EnvContext``, a dict with
            the runner's index besides).
    """

    def __init__(self, config: Mapping[str, Any] | None = None) -> None:
        config = dict(config or {})
        scenario = config.get("scenario", "hard")
        overrides = dict(config.get("overrides") or {})
        super().__init__(envs.parallel_env(scenario, **overrides))


__all__ = ["RllibEnv", "env_config"]
