"""The worker side of ``agents.sb3_vec.MultiRobotVecEnv``: one env copy and its command loop.

Kept free of Stable-Baselines3 and torch, so that worker processes (which import this
module to run :func:`worker`) start fast and stay small.
"""

from __future__ import annotations

import pickle
import traceback
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np

import envs
from agents.central import robot_info_summary
from agents.residual import (
    DEFAULT_RESIDUAL_SCALE,
    PriorParallelEnv,
    check_prior,
)


@dataclass(frozen=True)
class EnvFactory:
    """A picklable recipe for one parallel env: ``envs.parallel_env(scenario, **overrides)``.

    Args:
        scenario: A preset of ``envs.SCENARIOS``.
        overrides: ``envs.EnvConfig`` overrides as ``(name, value)`` pairs (plain values).
        render_mode: Passed to the env.
        prior: ``"none"``, or ``"heuristic"`` to wrap the env in
            ``agents.residual.PriorParallelEnv`` (actions are residuals on the heuristic).
        residual_scale: The residual's scale under a prior.
        prior_options: The heuristic prior's keyword arguments as ``(name, value)`` pairs.
    """

    scenario: str = "hard"
    overrides: tuple[tuple[str, Any], ...] = ()
    render_mode: str | None = None
    prior: str = "none"
    residual_scale: float = DEFAULT_RESIDUAL_SCALE
    prior_options: tuple[tuple[str, Any], ...] = ()

    @classmethod
    def create(
        cls,
        scenario: str = "hard",
        render_mode: str | None = None,
        prior: str = "none",
        residual_scale: float = DEFAULT_RESIDUAL_SCALE,
        prior_options: Mapping[str, Any] | None = None,
        **overrides: Any,
    ) -> EnvFactory:
        """A factory from keyword overrides, validated now (a bad value raises here, not in
        a worker)."""
        envs.make_config(scenario, **overrides)
        check_prior(prior, residual_scale, options=prior_options)
        return cls(
            scenario,
            tuple(sorted(overrides.items())),
            render_mode,
            prior,
            float(residual_scale),
            tuple(sorted(dict(prior_options or {}).items())),  # (check_prior validated)
        )

    def __call__(self) -> Any:
        env = envs.parallel_env(self.scenario, render_mode=self.render_mode, **dict(self.overrides))
        if self.prior == "heuristic":
            return PriorParallelEnv(env, self.residual_scale, dict(self.prior_options))
        return env


class _CopyRunner:
    """One env copy seen as ``num_robots`` sample streams; used in-process and in workers."""

    def __init__(self, factory: EnvFactory) -> None:
        self.env = factory()
        self.agents = list(self.env.possible_agents)

    def _stack(self, observations: dict[str, np.ndarray]) -> np.ndarray:
        return np.stack([observations[a] for a in self.agents]).astype(np.float32, copy=False)

    def _infos(self, infos: dict[str, dict]) -> list[dict[str, Any]]:
        return [robot_info_summary(infos, a) for a in self.agents]

    def reset(self, seed: int | None, options: dict | None) -> tuple[np.ndarray, list[dict]]:
        observations, infos = self.env.reset(seed=seed, options=options or None)
        return self._stack(observations), self._infos(infos)

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict], list[dict] | None]:
        """Step with a ``(num_robots, 2)`` array; reset automatically at the episode's end.

        Returns observations, rewards, dones, infos and, after an automatic reset, the reset
        infos (else None).
        """
        action_dict = {a: actions[j] for j, a in enumerate(self.agents)}
        observations, rewards, terminations, truncations, infos = self.env.step(action_dict)
        obs = self._stack(observations)
        rews = np.array([rewards[a] for a in self.agents], dtype=np.float32)
        terminated = np.array([terminations[a] for a in self.agents], dtype=bool)
        truncated = np.array([truncations[a] for a in self.agents], dtype=bool)
        dones = terminated | truncated
        step_infos = self._infos(infos)
        reset_infos = None
        if not self.env.agents:  # the parallel env ends all robots together
            for j, info in enumerate(step_infos):
                info["terminal_observation"] = obs[j]
                info["TimeLimit.truncated"] = bool(truncated[j] and not terminated[j])
            obs, reset_infos = self.reset(None, None)
        return obs, rews, dones, step_infos, reset_infos

    def has_attr(self, name: str) -> bool:
        return hasattr(self.env, name)

    def get_attr(self, name: str) -> Any:
        return getattr(self.env, name)

    def set_attr(self, name: str, value: Any) -> None:
        setattr(self.env, name, value)

    def env_method(self, name: str, args: tuple, kwargs: dict) -> Any:
        return getattr(self.env, name)(*args, **kwargs)

    def is_wrapped(self, wrapper_class: type) -> bool:
        env: Any = self.env
        while env is not None:
            if isinstance(env, wrapper_class):
                return True
            env = getattr(env, "env", None)
        return False

    def spaces(self) -> tuple[gymnasium.spaces.Box, gymnasium.spaces.Box]:
        first = self.agents[0]
        return self.env.observation_space(first), self.env.action_space(first)

    def render(self) -> np.ndarray | None:
        return self.env.render()

    def close(self) -> None:
        self.env.close()


class GroupRunner:
    """The env copies of one worker, one per factory, stepped one after the other.

    With several copies per worker, a worker's step time is a sum over its copies, which
    varies less from step to step than one copy's: the lock-step VecEnv then waits less for
    its slowest worker.
    """

    def __init__(self, factories: list[EnvFactory]) -> None:
        self.copies: list[_CopyRunner] = []
        try:
            for factory in factories:
                self.copies.append(_CopyRunner(factory))
        except BaseException:
            self.close()
            raise

    def reset(self, requests: list[tuple[int | None, dict | None]]) -> list[Any]:
        """``requests[s]`` = ``(seed, options)`` of copy ``s``; one reset result per copy."""
        return [
            c.reset(seed, options) for c, (seed, options) in zip(self.copies, requests, strict=True)
        ]

    def step(self, actions: np.ndarray) -> list[Any]:
        """``actions`` ``(count, num_robots, 2)``; one step result per copy."""
        return [c.step(a) for c, a in zip(self.copies, actions, strict=True)]

    def call(self, slot: int, command: str, *args: Any) -> Any:
        """``command`` (one of :data:`_COPY_COMMANDS`) on copy ``slot`` of the worker."""
        if command not in _COPY_COMMANDS:
            raise ValueError(f"unknown copy command {command!r}")
        return getattr(self.copies[slot], command)(*args)

    def render(self) -> list[np.ndarray | None]:
        return [c.render() for c in self.copies]

    def close(self) -> None:
        for c in self.copies:
            c.close()


_COPY_COMMANDS = ("has_attr", "get_attr", "set_attr", "env_method", "is_wrapped", "spaces")
WORKER_COMMANDS = ("reset", "step", "call", "render")
"""The :class:`GroupRunner` methods a parent may send to :func:`worker` (besides ``close``)."""


def _picklable_error(exc: BaseException) -> BaseException:
    """``exc`` with the worker's traceback in its message if it pickles, else a RuntimeError."""
    text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    try:
        pickle.loads(pickle.dumps(exc))
    except Exception:
        return RuntimeError(f"{type(exc).__name__}: {exc}\n(worker traceback)\n{text}")
    exc.worker_traceback = text  # type: ignore[attr-defined]
    return exc


def worker(conn: Any, parent_conn: Any, factories: list[EnvFactory]) -> None:
    """Worker loop: build a copy per factory, then answer ``(command, args)`` with
    ``(ok, result)``."""
    parent_conn.close()
    try:
        runner = GroupRunner(factories)
    except BaseException as exc:  # report construction failures instead of dying silently
        conn.send((False, _picklable_error(exc)))
        conn.close()
        return
    conn.send((True, None))
    try:
        while True:
            try:
                command, args = conn.recv()
            except EOFError:  # the parent went away
                break
            if command == "close":
                runner.close()
                conn.send((True, None))
                break
            try:
                result = getattr(runner, command)(*args)
            except Exception as exc:
                conn.send((False, _picklable_error(exc)))
                continue
            try:  # send() pickles the whole message before writing, so a failure sends nothing
                conn.send((True, result))
            except Exception as exc:
                error = TypeError(f"the result of {command} cannot be sent from the worker: {exc}")
                conn.send((False, _picklable_error(error)))
    except KeyboardInterrupt:
        pass
    finally:
        conn.close()


__all__ = ["WORKER_COMMANDS", "EnvFactory", "GroupRunner", "worker"]
