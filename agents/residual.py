"""Residual policies: a learned correction on top of the heuristic (``--prior heuristic``).

With a prior, the robot's command is ``clip(prior + scale * clip(residual, -1, 1), -1, 1)``
where ``prior`` is the action of :class:`agents.heuristic.HeuristicPolicy` (one instance per
episode, fed the same observations) and ``residual`` is what the learned network outputs.
The network sees the robot's observation with the prior's two action values appended
(:data:`PRIOR_FIELDS`), so it knows what it corrects. A residual of zero is the heuristic
exactly; SB3's ``MlpPolicy`` starts with a near-zero mean action (its action layer is
initialised with gain 0.01), so training starts from the heuristic's behaviour instead of
from random motion, and PPO only has to learn where to depart from it.

The heuristic uses observations only, so a residual policy does too.

    >>> import envs
    >>> from agents.residual import PriorParallelEnv
    >>> env = PriorParallelEnv(envs.parallel_env("hard", max_cycles=5))
    >>> obs, _ = env.reset(seed=0)
    >>> obs["robot_0"].shape            # the observation fields + 2 prior action values
    (50,)
    >>> obs, *_ = env.step({a: [0.0, 0.0] for a in env.agents})   # zero residual: heuristic

This module imports neither SB3 nor torch (VecEnv workers import it).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np

from agents.heuristic import HeuristicPolicy
from common.checks import check_choice, check_number
from envs import observations as obs_table

PRIORS = ("none", "heuristic")
"""Allowed values of ``--prior``: no prior (the network's action is the command) or the
heuristic."""

DEFAULT_RESIDUAL_SCALE = 0.5
"""Largest change (in normalised command units) the residual can make to the prior."""

PRIOR_FIELDS = ("prior_speed", "prior_turn")
"""Names of the two values appended to the observation under a prior."""


def check_prior_options(options: Any) -> dict[str, Any]:
    """``options`` (keyword arguments of :class:`agents.heuristic.HeuristicPolicy` for the
    prior, e.g. ``{"standoff_m": 0.7}``; None: none) as a plain dict.

    Raises:
        ValueError: ``options`` is not a mapping, or the heuristic rejects a name or value
            (the message names it).
    """
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(
            f"prior_options must be a mapping of HeuristicPolicy keyword arguments, got {options!r}"
        )
    out = dict(options)
    try:
        HeuristicPolicy(**out)
    except TypeError as exc:
        raise ValueError(f"prior options {sorted(out)} do not fit HeuristicPolicy: {exc}") from None
    except ValueError as exc:
        raise ValueError(f"prior option: {exc}") from None
    return out


def check_prior(prior: Any, residual_scale: Any, mode: Any = "shared", options: Any = None) -> None:
    """Raise ``ValueError`` naming the bad value of ``prior``, ``residual_scale`` or the
    prior's ``options`` (:func:`check_prior_options`), a prior used with a ``mode`` other
    than ``"shared"`` (a residual acts on one robot's command), or options without a
    prior."""
    check_choice("prior", prior, PRIORS)
    if prior != "none" and mode != "shared":
        raise ValueError(f"prior {prior!r} needs mode 'shared', got {mode!r}")
    check_number("residual_scale", residual_scale, 0, 2, low_open=True, numpy_scalars=False)
    if check_prior_options(options) and prior == "none":
        raise ValueError(f"prior options need prior 'heuristic', got {prior!r}")


def policy_obs_size(prior: str, env_obs_size: int = obs_table.SIZE) -> int:
    """Size of the network's input for ``prior`` on observations of ``env_obs_size``."""
    return env_obs_size + (len(PRIOR_FIELDS) if prior == "heuristic" else 0)


def combine(prior: np.ndarray, residual: np.ndarray, scale: float) -> np.ndarray:
    """The command ``clip(prior + scale * clip(residual, -1, 1), -1, 1)`` as float32."""
    residual = np.clip(np.asarray(residual, dtype=np.float32), -1.0, 1.0)
    return np.clip(
        np.asarray(prior, dtype=np.float32) + np.float32(scale) * residual, -1.0, 1.0
    ).astype(np.float32)


class HeuristicPrior:
    """The heuristic's actions for the current observations, and the residual's combination.

    Call :meth:`reset` at each episode start and :meth:`observe` with every new set of
    observations (exactly once per step, as the heuristic keeps memory between steps).
    """

    def __init__(
        self,
        residual_scale: float = DEFAULT_RESIDUAL_SCALE,
        options: Mapping[str, Any] | None = None,
    ) -> None:
        check_prior("heuristic", residual_scale)
        self.residual_scale = float(residual_scale)
        self.options = check_prior_options(options)  # validated here, once
        self.heuristic = HeuristicPolicy(**self.options)
        self._prior: dict[str, np.ndarray] = {}

    def reset(self, env: Any, seed: int | None = None) -> None:
        self.heuristic.reset(env, seed=seed)
        self._prior = {}

    def observe(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Run the heuristic on ``observations``; return them with its actions appended."""
        self._prior = self.heuristic.act(observations) if observations else {}
        return {
            a: np.concatenate([np.asarray(o, dtype=np.float32), self._prior[a]])
            for a, o in observations.items()
        }

    def commands(self, residuals: Mapping[str, Any]) -> dict[str, np.ndarray]:
        """The robots' commands for ``residuals`` (agents as in the last :meth:`observe`)."""
        missing = [a for a in self._prior if a not in residuals]
        if missing:
            raise ValueError(f"actions are missing for agents {missing}")
        return {a: combine(p, residuals[a], self.residual_scale) for a, p in self._prior.items()}


class PriorParallelEnv:
    """The parallel env seen by a residual learner: observations with the heuristic's action
    appended, actions that are residuals on top of it (PettingZoo parallel API).

    Args:
        env: A ``envs.MultiRobotTrackingEnv``.
        residual_scale: See :data:`DEFAULT_RESIDUAL_SCALE`.
        options: Keyword arguments of the heuristic prior (``HeuristicPolicy``).
    """

    def __init__(
        self,
        env: Any,
        residual_scale: float = DEFAULT_RESIDUAL_SCALE,
        options: Mapping[str, Any] | None = None,
    ) -> None:
        self.env = env
        self.prior = HeuristicPrior(residual_scale, options)
        base = env.observation_space(env.possible_agents[0])
        size = policy_obs_size("heuristic", base.shape[0])
        low = np.concatenate([base.low, -np.ones(len(PRIOR_FIELDS), np.float32)])
        high = np.concatenate([base.high, np.ones(len(PRIOR_FIELDS), np.float32)])
        self._observation_space = gymnasium.spaces.Box(low, high, (size,), np.float32)
        self.metadata = getattr(env, "metadata", {})

    def __getattr__(self, name: str) -> Any:  # config, possible_agents, render_mode, ...
        if name == "env":
            raise AttributeError(name)
        return getattr(self.env, name)

    @property
    def agents(self) -> list[str]:
        return self.env.agents

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._observation_space

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        return self.env.action_space(agent)

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        observations, infos = self.env.reset(seed=seed, options=options)
        self.prior.reset(self.env, seed=seed)
        return self.prior.observe(observations), infos

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        observations, rewards, terminations, truncations, infos = self.env.step(
            self.prior.commands(actions)
        )
        return self.prior.observe(observations), rewards, terminations, truncations, infos

    def render(self) -> Any:
        return self.env.render()

    def close(self) -> None:
        self.env.close()


__all__ = [
    "DEFAULT_RESIDUAL_SCALE",
    "HeuristicPrior",
    "PRIORS",
    "PRIOR_FIELDS",
    "PriorParallelEnv",
    "check_prior",
    "check_prior_options",
    "combine",
    "policy_obs_size",
]
