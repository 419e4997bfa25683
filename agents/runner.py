"""Run a policy on the parallel env for seeded episodes and score them (``agents.metrics``).

:func:`run_episode` is the one episode loop: ``agents.evaluate`` (through
:class:`EvaluationRun` and :func:`evaluate`) and the evaluations during training
(``agents.training.callbacks``) both use it, so their figures agree. Episode ``k`` of
:func:`evaluate` resets the env and the policy with seed ``seed + k``. The metrics use the
infos of every ``env.step`` (the state after each action; the observation of ``reset`` is an
input, not a scored frame).

The result of :func:`evaluate` holds the metrics pooled over all episodes (see
``agents.metrics.summarise``), ``policy``, ``scenario``, ``fusion``, ``episodes``, ``seed``,
``max_cycles``, ``paint_floor`` (``EnvConfig.paint_floor``: which floor the frames had) and
the ``per_episode`` rows; undefined figures are ``None`` (``null`` in JSON).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from tqdm import tqdm

import envs
from agents.metrics import EpisodeAccumulator, EpisodeTotals, summarise
from agents.plots import write_plots
from agents.protocol import Policy
from agents.registry import make_policy
from agents.trace import TraceRecorder
from common.checks import check_choice
from common.versions import with_versions
from envs.config import FUSION_MODES
from envs.observations import sensor_overrides


# ---------------------------------------------------------------------------- episode
def run_episode(
    env: Any,
    policy: Policy,
    seed: int,
    *,
    on_reset: Callable[[], None] | None = None,
    on_step: Callable[[Mapping[str, Mapping[str, Any]]], None] | None = None,
) -> EpisodeAccumulator:
    """One episode of ``policy`` on the parallel ``env``, scored by ``agents.metrics``.

    Resets the env and then the policy with ``seed``, and steps until no robot is left,
    adding every step's infos to an :class:`agents.metrics.EpisodeAccumulator`. Its reward
    is the team's (the infos' ``reward_components["total"]``) in every reward mode: under
    ``contribution`` that is the sum of the robots' own rewards, not one robot's share.

    Args:
        env: A parallel env (``envs.parallel_env``).
        policy: Any :class:`agents.protocol.Policy`.
        seed: Seed of ``env.reset`` and ``policy.reset``.
        on_reset: Called once after the resets (e.g. to grab the first video frame).
        on_step: Called with the infos after every step (traces, video, progress).
    """
    observations, _ = env.reset(seed=seed)
    policy.reset(env, seed=seed)
    accumulator = EpisodeAccumulator(env.config.dt_s)
    if on_reset is not None:
        on_reset()
    while env.agents:
        observations, _, _, _, infos = env.step(policy.act(observations))
        accumulator.add(infos)
        if on_step is not None:
            on_step(infos)
    return accumulator


# ------------------------------------------------------------------------------ runs
def check_arguments(
    policy: str,
    scenario: str,
    episodes: int,
    seed: int,
    fusion: str,
    max_cycles: int | None,
    env_overrides: Mapping[str, Any] | None = None,
) -> envs.EnvConfig:
    """Validate the arguments of :func:`evaluate`; return the env config they give.

    Raises:
        ValueError: Naming the bad argument, its value and what is allowed.
        FileNotFoundError: For a learned policy whose file does not exist.
    """
    if not (isinstance(episodes, int) and not isinstance(episodes, bool) and episodes >= 1):
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    check_choice("fusion", fusion, FUSION_MODES)
    check_choice("scenario", scenario, envs.SCENARIOS)
    overrides = dict(env_overrides or {})
    overrides["fusion_mode"] = fusion
    if max_cycles is not None:
        overrides["max_cycles"] = max_cycles
    config = envs.make_config(scenario, **overrides)
    make_policy(policy)  # unknown names raise here, before any env is built
    if policy == "scripted" and config.layout != "paper":
        raise ValueError(
            f"scripted needs the paper scenario's motion script; scenario "
            f"{scenario!r} has none (use --scenario paper, or another policy)"
        )
    return config


@dataclass
class EvaluationRun:
    """A prepared evaluation: env and policy built, arguments checked (see :func:`evaluate`)."""

    policy_name: str
    scenario: str
    episodes: int
    seed: int
    fusion: str
    config: envs.EnvConfig
    env: Any
    policy: Policy
    trace_path: Path | None = None
    plots_dir: Path | None = None
    video_path: Path | None = None
    progress: bool = True
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    result: dict[str, Any] | None = field(default=None, init=False)

    @classmethod
    def prepare(
        cls,
        policy_name: str,
        scenario: str,
        episodes: int = 1,
        seed: int = 0,
        *,
        fusion: str = "adaptive",
        max_cycles: int | None = None,
        trace_path: str | Path | None = None,
        plots_dir: str | Path | None = None,
        video_path: str | Path | None = None,
        progress: bool = True,
        policy_kwargs: Mapping[str, Any] | None = None,
        env_overrides: Mapping[str, Any] | None = None,
    ) -> EvaluationRun:
        config = check_arguments(
            policy_name, scenario, episodes, seed, fusion, max_cycles, env_overrides
        )
        kwargs = dict(policy_kwargs or {})
        try:
            policy = make_policy(policy_name, **kwargs)
        except TypeError as exc:  # an option the policy's constructor does not take
            if not kwargs:
                raise
            raise ValueError(
                f"policy options {sorted(kwargs)} do not fit {policy_name!r}: {exc}"
            ) from None
        # a learned policy's sensors (its observation's layout) unless the caller set them
        meta = getattr(policy, "meta", None)
        sensors = sensor_overrides(meta.get("env_overrides") if isinstance(meta, dict) else None)
        sensors = {k: v for k, v in sensors.items() if k not in (env_overrides or {})}
        if sensors:
            config = config.replace(**sensors)
        render_mode = "rgb_array" if video_path is not None else None
        env = envs.parallel_env(config=config, render_mode=render_mode)
        return cls(
            policy_name,
            scenario,
            episodes,
            seed,
            fusion,
            config,
            env,
            policy,
            None if trace_path is None else Path(trace_path),
            None if plots_dir is None else Path(plots_dir),
            None if video_path is None else Path(video_path),
            progress,
            kwargs,
        )

    def execute(self) -> dict[str, Any]:
        """Run all episodes, write the requested files, return the result dict."""
        env, cfg = self.env, self.config
        totals: list[EpisodeTotals] = []
        rows: list[dict[str, Any]] = []
        trace: dict[str, Any] | None = None
        bar = tqdm(
            total=self.episodes * cfg.max_cycles,
            unit="step",
            file=sys.stderr,
            disable=not self.progress,
            desc=f"{self.policy_name} on {self.scenario}",
            dynamic_ncols=True,
        )
        try:
            for k in range(self.episodes):
                episode_seed = self.seed + k
                first = k == 0
                accumulator, recorder = self._run_episode(
                    episode_seed,
                    record=first and (self.trace_path is not None or self.plots_dir is not None),
                    video=self.video_path if first else None,
                    bar=bar,
                )
                totals.append(accumulator.totals())
                rows.append(self.episode_row(k, accumulator.metrics()))
                if recorder is not None:
                    trace = recorder.to_dict(
                        policy=self.policy_name,
                        scenario=self.scenario,
                        fusion=self.fusion,
                        seed=episode_seed,
                        sigma=cfg.sigma,
                        dt_s=cfg.dt_s,
                    )
                bar.set_postfix(episode=k + 1)
        finally:
            bar.close()
            env.close()
        result = self.assemble(totals, rows)
        if trace is not None and self.trace_path is not None:
            write_json(self.trace_path, trace)
        if trace is not None and self.plots_dir is not None:
            write_plots(trace, self.plots_dir)
        return result

    def episode_row(self, k: int, metrics: Mapping[str, Any]) -> dict[str, Any]:
        """The ``per_episode`` row of episode ``k`` (seed ``seed + k``) with its metrics."""
        return {"episode": k, "env_seed": self.seed + k, "policy_seed": self.seed + k, **metrics}

    def assemble(self, totals: list[EpisodeTotals], rows: list[dict[str, Any]]) -> dict[str, Any]:
        """The result dict of the episodes' totals and rows (in episode order); sets
        :attr:`result`. Serial and Ray-parallel runs (``agents.cluster.evaluate``) share it."""
        self.result = {
            "policy": self.policy_name,
            **({"policy_options": dict(self.policy_kwargs)} if self.policy_kwargs else {}),
            "scenario": self.scenario,
            "fusion": self.fusion,
            "episodes": self.episodes,
            "seed": self.seed,
            "max_cycles": self.config.max_cycles,
            "paint_floor": self.config.paint_floor,
            **self._target_fields(),
            **summarise(totals),
            "per_episode": rows,
        }
        return self.result

    def _target_fields(self) -> dict[str, Any]:
        """The env's target and perception models, where they are not the defaults."""
        c, default = self.config, envs.EnvConfig()
        fields = {
            "target_colour_rgb": list(c.target_colour_rgb),
            "model_dir": c.model_dir,
            "target_choices": [[list(rgb), d] for rgb, d in c.target_choices],
        }
        return {k: v for k, v in fields.items() if getattr(c, k) != getattr(default, k)}

    def _run_episode(
        self, seed: int, *, record: bool, video: Path | None, bar: tqdm
    ) -> tuple[EpisodeAccumulator, TraceRecorder | None]:
        env = self.env
        recorder = TraceRecorder(env.possible_agents) if record else None
        writers: list[cv2.VideoWriter] = []

        def on_reset() -> None:
            if video is not None:
                writers.append(open_video(video, env.render(), env.metadata["render_fps"]))

        def on_step(infos: Mapping[str, Mapping[str, Any]]) -> None:
            if recorder is not None:
                recorder.add(infos)
            for writer in writers:
                writer.write(np.ascontiguousarray(env.render()[..., ::-1]))  # RGB -> BGR
            bar.update(1)

        try:
            accumulator = run_episode(env, self.policy, seed, on_reset=on_reset, on_step=on_step)
        finally:
            for writer in writers:
                writer.release()
        return accumulator, recorder


def evaluate(
    policy_name: str,
    scenario: str,
    episodes: int = 1,
    seed: int = 0,
    *,
    fusion: str = "adaptive",
    max_cycles: int | None = None,
    json_path: str | Path | None = None,
    trace_path: str | Path | None = None,
    plots_dir: str | Path | None = None,
    video_path: str | Path | None = None,
    progress: bool = False,
    policy_kwargs: Mapping[str, Any] | None = None,
    env_overrides: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Evaluate ``policy_name`` on ``scenario`` over ``episodes`` seeded episodes.

    Args:
        policy_name: A name of ``agents.policies.make_policy``.
        scenario: One of ``envs.SCENARIOS``.
        episodes: Number of episodes (>= 1); episode ``k`` uses seed ``seed + k``.
        seed: Seed of the first episode (env and policy).
        fusion: Fusion mode (``envs.config.FUSION_MODES``).
        max_cycles: Episode length override (default: the scenario's).
        json_path: Also write the result there.
        trace_path, plots_dir, video_path: First-episode outputs (see the module doc).
        progress: Show a tqdm progress bar on stderr.
        policy_kwargs: Keyword arguments of the policy's constructor.
        env_overrides: Further ``envs.EnvConfig`` overrides (e.g. ``model_dir``, or
            ``paint_floor=False`` for the rendered floor). A learned policy's own
            ``env_overrides`` (``policy_meta.json``) are not applied: it is evaluated in
            the env these arguments give.

    Returns:
        The pooled metrics, the run's settings and ``per_episode`` rows (JSON-ready).

    Raises:
        ValueError: For bad arguments (named in the message).
    """
    run = EvaluationRun.prepare(
        policy_name,
        scenario,
        episodes,
        seed,
        fusion=fusion,
        max_cycles=max_cycles,
        trace_path=trace_path,
        plots_dir=plots_dir,
        video_path=video_path,
        progress=progress,
        policy_kwargs=policy_kwargs,
        env_overrides=env_overrides,
    )
    result = run.execute()
    if json_path is not None:
        write_json(Path(json_path), with_versions(result))
    return result


# ---------------------------------------------------------------------------- output
def open_video(path: Path, first_frame: np.ndarray, fps: float) -> cv2.VideoWriter:
    height, width = first_frame.shape[:2]
    writer = cv2.VideoWriter(
        str(path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (width, height)
    )
    if not writer.isOpened():
        raise OSError(f"cannot open a video writer (mp4v) for {str(path)!r}")
    writer.write(np.ascontiguousarray(first_frame[..., ::-1]))
    return writer


def write_json(path: Path, data: Mapping[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")


__all__ = [
    "EvaluationRun",
    "check_arguments",
    "evaluate",
    "open_video",
    "run_episode",
    "write_json",
]
