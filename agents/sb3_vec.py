"""Shared-parameter training: an SB3 ``VecEnv`` in which every robot is one sample stream.

``MultiRobotVecEnv(scenario, n_envs=K)`` runs ``K`` copies of the parallel env and exposes
``num_envs = 3 * K`` streams; stream ``i`` is robot ``i % 3`` of copy ``i // 3``. One PPO
policy then learns from all robots at once (parameter sharing). Every stream of a copy gets
the same team reward, and all of them end together.

    >>> from agents.sb3_vec import MultiRobotVecEnv
    >>> venv = MultiRobotVecEnv("clear", n_envs=2, seed=0, max_cycles=50)
    >>> obs = venv.reset()              # (6, envs.observations.SIZE) float32
    >>> obs, rewards, dones, infos = venv.step(actions)   # actions: (6, 2)

Copies run in worker processes (``multiprocessing`` with the ``forkserver`` start method,
``spawn`` where there is none: both are safe with PyBullet and torch in the parent) when
``n_envs > 1``, or in this process when ``n_envs == 1`` or ``subprocess=False``. By default
each worker runs one copy; ``n_workers`` fewer than ``n_envs`` gives each worker a contiguous
block of copies that it steps one after the other. All paths run the same code
(``agents.vec_worker``), so they give identical results. Each worker builds its copies
from a picklable :class:`EnvFactory`. With ``forkserver`` or ``spawn`` the script that
creates the VecEnv needs an ``if __name__ == "__main__":`` guard.

Seeds: copy ``k`` is reset with ``seed + k`` at the first reset (and after :meth:`seed`);
every later reset, including the automatic ones, passes ``seed=None`` so each copy's
generator continues. :meth:`MultiRobotVecEnv.seed` returns one seed per stream (the three
streams of copy ``k`` share ``seed + k``).

Automatic reset, as in SB3's own VecEnvs: when an episode ends, ``infos[i]`` holds
``"terminal_observation"`` (the last observation of the episode) and
``"TimeLimit.truncated"`` (the episode was cut by ``max_cycles``, so PPO bootstraps from
that observation), and the returned observation is the first one of the next episode.

Infos are small on purpose (the full info dict is not sent over the pipes): each stream's
``info`` is :func:`agents.central.robot_info_summary`: ``reward_components``, ``collided``
(this robot), the fusion's ``V`` and ``decision``, the ground-truth ``decision_on_target``
and ``visible_fraction`` (this robot), and ``cycle``. Ground truth there is for logging and
evaluation only, never a policy input.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import gymnasium
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
    VecEnvWrapper,
)

import envs
from agents.actions import check_speed_range, to_commands
from agents.residual import DEFAULT_RESIDUAL_SCALE
from agents.vec_worker import WORKER_COMMANDS, EnvFactory, GroupRunner, worker
from common.checks import check_choice

# How long close() waits for a worker to exit before terminating it.
CLOSE_TIMEOUT_S = 10.0


class _LocalGroup:
    """In-process copies with the same call interface as a worker."""

    def __init__(self, factories: list[EnvFactory]) -> None:
        self.runner = GroupRunner(factories)
        self.count = len(factories)
        self._pending: tuple[str, tuple] | None = None

    def send(self, command: str, *args: Any) -> None:
        self._pending = (command, args)

    def recv(self) -> Any:
        if self._pending is None:
            raise RuntimeError("recv() without a pending send()")
        command, args = self._pending
        self._pending = None
        return getattr(self.runner, command)(*args)

    def call(self, command: str, *args: Any) -> Any:
        return getattr(self.runner, command)(*args)

    def close(self) -> None:
        self.runner.close()


class _RemoteGroup:
    """The copies of one worker process, driven through a pipe."""

    def __init__(self, ctx: Any, factories: list[EnvFactory], index: int) -> None:
        self.index = index
        self.count = len(factories)
        self.conn, worker_conn = ctx.Pipe()
        self.process = ctx.Process(
            target=worker,
            args=(worker_conn, self.conn, factories),
            daemon=True,
            name=f"MultiRobotVecEnv-worker{index}",
        )
        self.process.start()
        worker_conn.close()
        self._waiting = False

    def send(self, command: str, *args: Any) -> None:
        if command not in WORKER_COMMANDS:
            raise ValueError(f"unknown worker command {command!r}")
        self.conn.send((command, args))
        self._waiting = True

    def recv(self) -> Any:
        try:
            ok, result = self.conn.recv()
        except (EOFError, ConnectionError):
            self.process.join(timeout=1.0)
            raise RuntimeError(
                f"VecEnv worker {self.index} (pid {self.process.pid}) exited unexpectedly "
                f"(exit code {self.process.exitcode})"
            ) from None
        finally:
            self._waiting = False
        if not ok:
            text = getattr(result, "worker_traceback", None)
            if text and hasattr(result, "add_note"):
                result.add_note(
                    f"raised in VecEnv worker {self.index} (pid {self.process.pid}):\n{text}"
                )
            raise result
        return result

    def call(self, command: str, *args: Any) -> Any:
        self.send(command, *args)
        return self.recv()

    def close(self) -> None:
        try:
            if self._waiting:
                self.conn.recv()
            self.conn.send(("close", ()))
            self.conn.recv()
        except (EOFError, ConnectionError, BrokenPipeError, OSError):
            pass
        self.process.join(timeout=CLOSE_TIMEOUT_S)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(timeout=1.0)
        self.conn.close()


class MultiRobotVecEnv(VecEnv):
    """SB3 VecEnv over ``n_envs`` copies of the parallel env, one stream per robot.

    Args:
        scenario: A preset of ``envs.SCENARIOS``.
        n_envs: Number of env copies (``num_envs = 3 * n_envs`` streams).
        seed: Copy ``k``'s first reset uses ``seed + k``; None leaves the copies unseeded
            (fresh OS entropy).
        subprocess: Run copies in worker processes; default: ``n_envs > 1``.
        n_workers: Worker processes (with ``subprocess``), each running a contiguous block
            of copies one after the other; default one per copy. Several copies per worker
            (e.g. ``n_envs=4, n_workers=2`` on 2 cores) make the workers' step times more
            even, so the lock-step VecEnv waits less for the slowest one.
        start_method: ``multiprocessing`` start method; default ``forkserver`` where it
            exists, else ``spawn``.
        render_mode: Passed to every copy.
        prior: ``"none"`` or ``"heuristic"`` (each copy wrapped in
            ``agents.residual.PriorParallelEnv``: residual actions on the heuristic).
        residual_scale: The residual's scale under a prior.
        prior_options: Keyword arguments of the heuristic prior (``HeuristicPolicy``).
        variants: Scene variants (domain randomisation across copies): copy ``k`` is
            built with ``overrides`` updated by ``variants[k % len(variants)]`` (an empty
            mapping: the scene as ``overrides`` give it); None or empty: every copy alike.
        **overrides: ``envs.EnvConfig`` fields, e.g. ``max_cycles=100``.

    Raises:
        ValueError: For a bad ``n_envs``, ``seed`` or ``start_method`` and (from the env
            config) a bad scenario, override or variant, before any process starts.
    """

    def __init__(
        self,
        scenario: str = "hard",
        n_envs: int = 1,
        seed: int | None = 0,
        *,
        subprocess: bool | None = None,
        start_method: str | None = None,
        n_workers: int | None = None,
        render_mode: str | None = None,
        prior: str = "none",
        residual_scale: float = DEFAULT_RESIDUAL_SCALE,
        prior_options: Mapping[str, Any] | None = None,
        variants: Sequence[Mapping[str, Any]] | None = None,
        **overrides: Any,
    ) -> None:
        if not (isinstance(n_envs, int) and not isinstance(n_envs, bool) and n_envs >= 1):
            raise ValueError(f"n_envs must be an integer >= 1, got {n_envs!r}")
        if seed is not None and not (
            isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0
        ):
            raise ValueError(f"seed must be None or an integer >= 0, got {seed!r}")
        variants = list(variants or [{}])
        made = [
            EnvFactory.create(
                scenario,
                render_mode=render_mode,
                prior=prior,
                residual_scale=residual_scale,
                prior_options=prior_options,
                **{**overrides, **variant},
            )
            for variant in variants
        ]
        self.factories = [made[k % len(made)] for k in range(n_envs)]
        """Copy ``k``'s recipe (``variants`` cycled over the copies)."""
        self.n_copies = n_envs
        self.subprocess = n_envs > 1 if subprocess is None else bool(subprocess)
        if n_workers is None:
            n_workers = n_envs if self.subprocess else 1
        if not (
            isinstance(n_workers, int)
            and not isinstance(n_workers, bool)
            and 1 <= n_workers <= n_envs
        ):
            raise ValueError(
                f"n_workers must be an integer in [1, n_envs = {n_envs}], got {n_workers!r}"
            )
        if not self.subprocess and n_workers != 1:
            raise ValueError(f"n_workers must be 1 without subprocesses, got {n_workers!r}")
        self.n_workers = n_workers
        # worker g runs copies [starts[g], starts[g] + counts[g]) (contiguous blocks)
        counts = [
            n_envs // n_workers + (1 if g < n_envs % n_workers else 0) for g in range(n_workers)
        ]
        self._slots = [(g, s) for g, c in enumerate(counts) for s in range(c)]
        self.agents = list(envs.AGENTS)
        self.num_robots = len(self.agents)
        self._groups: list[_LocalGroup | _RemoteGroup] = []
        self.closed = False
        self.waiting = False
        if self.subprocess:
            methods = mp.get_all_start_methods()
            if start_method is None:
                start_method = "forkserver" if "forkserver" in methods else "spawn"
            check_choice("start_method", start_method, methods)
            self.start_method: str | None = start_method
            ctx = mp.get_context(start_method)
            starts = [sum(counts[:g]) for g in range(n_workers)]
            self._groups = [
                _RemoteGroup(ctx, self.factories[a : a + c], g)
                for g, (a, c) in enumerate(zip(starts, counts, strict=True))
            ]
            try:
                for group in self._groups:  # wait for every worker's "ready"
                    group.recv()
            except BaseException:
                self.close()
                raise
        else:
            self.start_method = None
            self._groups = [_LocalGroup(self.factories)]
        observation_space, action_space = self._groups[0].call("call", 0, "spaces")
        super().__init__(self.num_robots * n_envs, observation_space, action_space)
        self._actions: np.ndarray | None = None
        self.reset_infos = [{} for _ in range(self.num_envs)]
        if seed is not None:
            self.seed(int(seed))

    # ----------------------------------------------------------------- index mapping
    def _indices(self, indices: VecEnvIndices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, (int, np.integer)):
            out = [int(indices)]
        elif isinstance(indices, Iterable):
            out = [int(i) for i in indices]
        else:
            raise TypeError(
                f"indices must be None, an int or an iterable of ints, got {type(indices).__name__}"
            )
        for i in out:
            if not 0 <= i < self.num_envs:
                raise IndexError(f"stream index {i} out of range [0, {self.num_envs})")
        return out

    def _per_copy(self, indices: VecEnvIndices, command: str, *args: Any) -> list[Any]:
        """Run ``command`` once per copy that the stream ``indices`` touch; one result per
        index (the streams of a copy share its result)."""
        streams = self._indices(indices)
        copies = list(dict.fromkeys(i // self.num_robots for i in streams))
        results = {}
        for k in copies:  # one round trip per copy: attribute calls are rare
            g, slot = self._slots[k]
            results[k] = self._groups[g].call("call", slot, command, *args)
        return [results[i // self.num_robots] for i in streams]

    # -------------------------------------------------------------------- VecEnv API
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed the next reset: copy ``k`` with ``seed + k`` (random base when None).

        Returns one seed per stream (streams of copy ``k`` share ``seed + k``).
        """
        if seed is None:
            seed = int(np.random.default_rng().integers(0, 2**31 - 1))
        self._seeds = [int(seed) + i // self.num_robots for i in range(self.num_envs)]
        return list(self._seeds)

    def reset(self) -> VecEnvObs:
        if self.waiting:
            raise RuntimeError("reset() called while a step is pending; call step_wait() first")
        requests: list[list[tuple[int | None, dict | None]]] = [[] for _ in self._groups]
        for k, (g, _) in enumerate(self._slots):
            first = k * self.num_robots
            requests[g].append((self._seeds[first], dict(self._options[first]) or None))
        for group, request in zip(self._groups, requests, strict=True):
            group.send("reset", request)
        results = [r for group in self._groups for r in group.recv()]
        self._reset_seeds()
        self._reset_options()
        obs = np.concatenate([o for o, _ in results])
        self.reset_infos = [info for _, infos in results for info in infos]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        if self.waiting:
            raise RuntimeError("step_async() called twice without step_wait()")
        arr = np.asarray(actions)
        shape = (self.num_envs, *self.action_space.shape)
        if arr.shape != shape:
            raise ValueError(
                f"actions must have shape {shape} (one action per robot stream), got {arr.shape}"
            )
        per_copy = arr.reshape(self.n_copies, self.num_robots, *self.action_space.shape)
        first = 0
        for group in self._groups:
            group.send("step", per_copy[first : first + group.count])
            first += group.count
        self.waiting = True

    def step_wait(self) -> VecEnvStepReturn:
        if not self.waiting:
            raise RuntimeError("step_wait() called without step_async()")
        try:
            results = [r for group in self._groups for r in group.recv()]
        finally:
            self.waiting = False
        obs = np.concatenate([r[0] for r in results])
        rewards = np.concatenate([r[1] for r in results])
        dones = np.concatenate([r[2] for r in results])
        infos = [info for r in results for info in r[3]]
        for k, r in enumerate(results):
            if r[4] is not None:
                first = k * self.num_robots
                self.reset_infos[first : first + self.num_robots] = r[4]
        return obs, rewards, dones, infos

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        for group in self._groups:
            group.close()
        self.waiting = False

    def has_attr(self, attr_name: str) -> bool:
        return all(self._per_copy(None, "has_attr", attr_name))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._per_copy(indices, "get_attr", attr_name)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self._per_copy(indices, "set_attr", attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """Call ``method_name`` once per copy touched by ``indices``; one result per index."""
        return self._per_copy(indices, "env_method", method_name, method_args, method_kwargs)

    def env_is_wrapped(
        self, wrapper_class: type[gymnasium.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return self._per_copy(indices, "is_wrapped", wrapper_class)

    def get_images(self) -> Sequence[np.ndarray | None]:
        """One rendered mosaic per copy (not per stream)."""
        for group in self._groups:
            group.send("render")
        return [image for group in self._groups for image in group.recv()]

    def __del__(self) -> None:  # best effort: workers are daemons anyway
        try:
            if not getattr(self, "closed", True):
                self.close()
        except Exception:
            pass


class SpeedRangeVecEnv(VecEnvWrapper):
    """A training VecEnv (shared streams or central) whose actions reach the robots through
    ``agents.actions.to_commands(actions, speed_range)``: the learner keeps its ``[-1, 1]``
    actions (SAC's replay buffer stores those), the env gets the commands."""

    def __init__(self, venv: VecEnv, speed_range: str) -> None:
        check_speed_range(speed_range)
        super().__init__(venv)
        self.speed_range = speed_range

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(to_commands(actions, self.speed_range))

    def step_wait(self) -> VecEnvStepReturn:
        return self.venv.step_wait()

    def reset(self) -> VecEnvObs:
        return self.venv.reset()


__all__ = ["EnvFactory", "MultiRobotVecEnv", "SpeedRangeVecEnv"]
