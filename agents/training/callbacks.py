"""What happens during training besides the algorithm's updates: periodic evaluations,
``eval_log.csv`` and checkpoints (with the normalisation statistics and SAC's replay buffer
beside them).

Evaluations run the policy with :func:`agents.runner.run_episode` and score it with
``agents.metrics``, the loop and the metrics of ``python -m agents.evaluate``, so a
learning curve and an evaluation of the saved policy agree (``mean_reward`` is the team
reward per step in every reward mode).
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import envs
from agents import learned
from agents.metrics import EpisodeTotals, summarise
from agents.protocol import Policy
from agents.runner import run_episode
from agents.training.config import EVAL_SEED_BASE

EVAL_COLUMNS = (
    "timesteps",
    "mean_V",
    "team_accuracy",
    "mean_reward",
    "mean_return",
    "episodes",
    "false_lock_rate",
    "collisions",
    "wall_time_s",
)
"""``eval_log.csv``'s columns. ``false_lock_rate`` and ``collisions`` (summed over the
episodes) are there to select checkpoints on, beside V and accuracy. ``wall_time_s``:
wall-clock seconds of training up to the row, evaluations left out, summed over a run and
its resumes (``agents.curves`` plots against it)."""
FIGURE_COLUMNS = EVAL_COLUMNS[1:-1]  # what one evaluation measures


# -------------------------------------------------------------------- evaluation
def eval_figures(episodes: Sequence[EpisodeTotals]) -> dict[str, float]:
    """The ``eval_log.csv`` figures of some evaluated episodes (NaN where undefined).

    ``mean_V``, ``team_accuracy`` and ``mean_reward`` are ``agents.metrics.summarise``'s
    ``mean_confidence``, ``team_accuracy`` and ``mean_reward`` (pooled over the steps of all
    episodes); ``mean_return`` is the mean over the episodes of the summed team reward;
    ``false_lock_rate`` and ``collisions`` are ``summarise``'s (collisions summed).
    """
    pooled = summarise(episodes)

    def number(key: str) -> float:
        value = pooled[key]
        return math.nan if value is None else float(value)

    return {
        "mean_V": number("mean_confidence"),
        "team_accuracy": number("team_accuracy"),
        "mean_reward": number("mean_reward"),
        "mean_return": float(np.mean([e.sum_reward for e in episodes])),
        "episodes": len(episodes),
        "false_lock_rate": number("false_lock_rate"),
        "collisions": int(pooled["collisions"]),
    }


def evaluate_policy(
    policy: Policy, env: Any, episodes: int, seed_base: int = EVAL_SEED_BASE
) -> dict[str, float]:
    """:func:`eval_figures` of ``episodes`` episodes of ``policy`` on the parallel ``env``
    (episode ``e`` seeded with ``seed_base + e``)."""
    if episodes < 1:
        raise ValueError(f"episodes must be at least 1, got {episodes!r}")
    totals = [run_episode(env, policy, seed_base + e).totals() for e in range(episodes)]
    return eval_figures(totals)


def evaluate_learned(
    policy: Policy,
    scenario: str,
    env_overrides: Mapping[str, Any],
    episodes: int,
    seed_base: int = EVAL_SEED_BASE,
) -> dict[str, float]:
    """:func:`evaluate_policy` on a new ``envs.parallel_env(scenario, **env_overrides)``."""
    env = envs.parallel_env(scenario, **env_overrides)
    try:
        return evaluate_policy(policy, env, episodes, seed_base)
    finally:
        env.close()


class EvalLog:
    """``eval_log.csv``: a header once, then one row per evaluation, flushed at once.

    Appending (a resumed run) keeps the file's own header, so a log written before the
    ``wall_time_s`` column goes on without it; :meth:`wall_time_before` is the training time
    the rows already logged reached by a timestep (a resume from a checkpoint goes on from it).
    """

    def __init__(self, path: Path, append: bool) -> None:
        self.path = path
        self.columns: tuple[str, ...] = EVAL_COLUMNS
        self.rows: dict[int, dict[str, str]] = {}
        if append and path.is_file():
            with path.open(newline="") as f:
                reader = csv.DictReader(f)
                self.columns = tuple(reader.fieldnames or EVAL_COLUMNS)
                self.rows = {int(row["timesteps"]): row for row in reader}
        else:
            with path.open("w", newline="") as f:
                csv.writer(f).writerow(EVAL_COLUMNS)

    @property
    def timesteps(self) -> set[int]:
        return set(self.rows)

    def wall_time_before(self, timesteps: int) -> float:
        """``wall_time_s`` of the latest logged row at or before ``timesteps`` (0 if none)."""
        logged = [t for t in self.rows if t <= timesteps and self.rows[t].get("wall_time_s")]
        return float(self.rows[max(logged)]["wall_time_s"]) if logged else 0.0

    def write(self, timesteps: int, figures: Mapping[str, float]) -> None:
        """Append the row of ``timesteps``; ``figures`` holds every column but the first."""
        row = [timesteps] + [figures[c] for c in self.columns[1:]]
        with self.path.open("a", newline="") as f:
            csv.writer(f).writerow(row)
        self.rows[timesteps] = {c: str(v) for c, v in zip(self.columns, row, strict=True)}


class Evaluator:
    """Evaluates the policy being trained at a timestep: a row of the :class:`EvalLog`, a
    line on stdout if ``verbose``, and whatever ``publish`` does with the figures (the SB3
    path: its logger's ``eval/...``). It knows no training engine: ``policy`` builds the
    policy as it is now (SB3's model or RLlib's module behind the :class:`Policy` protocol).

    Args:
        policy: Called at every evaluation for the policy to run.
        scenario, env_overrides: The evaluation env (the training env's settings).
        episodes: Episodes per evaluation (0: none).
        log: Where the rows go; a timestep already logged (a resumed run) is skipped.
        verbose: Print one line per evaluation.
        start_timesteps: The run's timesteps when training starts (a resume's checkpoint):
            the wall clock goes on from the log's row there.
        publish: Called with the timestep and the figures after each evaluation.
    """

    def __init__(
        self,
        policy: Callable[[], Policy],
        scenario: str,
        env_overrides: Mapping[str, Any],
        episodes: int,
        log: EvalLog,
        verbose: bool = False,
        start_timesteps: int = 0,
        publish: Callable[[int, Mapping[str, float]], None] | None = None,
    ) -> None:
        self.policy = policy
        self.scenario = scenario
        self.env_overrides = env_overrides
        self.episodes = episodes
        self.log = log
        self.verbose = verbose
        self.publish = publish
        self.time_s = 0.0  # spent in evaluations so far
        self.started = time.perf_counter()
        self.wall_offset_s = log.wall_time_before(start_timesteps)

    def __call__(self, t: int) -> None:
        if self.episodes == 0 or t in self.log.timesteps:
            return
        t0 = time.perf_counter()
        wall_time_s = self.wall_offset_s + (t0 - self.started - self.time_s)
        figures = evaluate_learned(self.policy(), self.scenario, self.env_overrides, self.episodes)
        self.log.write(t, {**figures, "wall_time_s": wall_time_s})
        if self.publish is not None:
            self.publish(t, figures)
        self.time_s += time.perf_counter() - t0
        if self.verbose:
            print(
                f"eval at {t} timesteps: "
                + ", ".join(f"{k} {figures[k]:.3f}" for k in FIGURE_COLUMNS[:3]),
                flush=True,
            )


def sb3_evaluator(
    model: Any,
    meta: Mapping[str, Any],
    scenario: str,
    env_overrides: Mapping[str, Any],
    episodes: int,
    log: EvalLog,
    verbose: bool = False,
    start_timesteps: int = 0,
) -> Evaluator:
    """The :class:`Evaluator` of an SB3 model: the model with its training statistics as they
    are (read only, ``learned.LearnedPolicy``), the figures also in SB3's logger at the
    evaluated timestep."""

    def policy() -> Policy:
        normalizer = model.get_vec_normalize_env()
        return learned.LearnedPolicy(model, meta["mode"], meta, normalizer)

    def publish(t: int, figures: Mapping[str, float]) -> None:
        for key in FIGURE_COLUMNS:
            model.logger.record(f"eval/{key}", figures[key])
        model.logger.dump(step=t)  # at the evaluated timestep, not the next rollout's

    return Evaluator(
        policy, scenario, env_overrides, episodes, log, verbose, start_timesteps, publish
    )


# --------------------------------------------------------------------- callbacks
def save_model(model: Any, path: Path) -> list[Path]:
    """Save ``model`` as ``path`` (a ``.zip``) with, beside it, its ``VecNormalize``
    statistics (``learned.normalizer_path``) when it trains under one and its replay buffer
    (``learned.replay_buffer_path``) when it is off-policy (SAC); return the files written."""
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    model.save(path)
    written = [path]
    normalizer = model.get_vec_normalize_env()
    if normalizer is not None:
        written.append(learned.save_normalizer(normalizer, learned.normalizer_path(path)))
    if isinstance(model, OffPolicyAlgorithm):
        written.append(learned.replay_buffer_path(path))
        model.save_replay_buffer(written[-1])
    return written


def next_multiple(t: int, every: int) -> float:
    """The first multiple of ``every`` after ``t`` (``math.inf`` for ``every`` 0: never)."""
    return (t // every + 1) * every if every else math.inf


def make_periodic_callback(
    eval_every: int, checkpoint_every: int, on_eval: Callable[[int], None], checkpoint_dir: Path
) -> Any:
    """An SB3 callback that saves ``checkpoint_dir/model_<t>_steps.zip`` (:func:`save_model`)
    and calls ``on_eval(t)`` at the first rollout boundary at or after each multiple of
    ``checkpoint_every`` / ``eval_every`` timesteps (0: never); call its ``at_boundary()``
    once more after ``learn`` for the last update.

    Only the latest checkpoint keeps its replay buffer (each holds the whole buffer: ~40 MB,
    ~180 MB with 4 stacked frames, for SAC's default 100,000 transitions); an older one is
    resumed with an empty buffer.
    """
    from stable_baselines3.common.callbacks import BaseCallback  # (SB3 imports torch: late)

    class PeriodicCallback(BaseCallback):
        """Saves checkpoints and evaluates at the first rollout boundary at or after each
        multiple of ``checkpoint_every`` / ``eval_every`` timesteps.

        Boundaries (the start of a rollout, and the end of training via :meth:`at_boundary`)
        are where PPO has just updated the policy with every timestep counted so far (SAC:
        where it has taken its gradient steps on the last env step's transitions), so a
        checkpoint or an evaluation at ``t`` is the policy trained on ``t`` timesteps.
        """

        def _on_training_start(self) -> None:
            self.last_buffer: Path | None = None
            t = self.model.num_timesteps
            self.next_eval = next_multiple(t, eval_every)
            self.next_checkpoint = next_multiple(t, checkpoint_every)

        def _on_rollout_start(self) -> None:
            self.at_boundary()

        def at_boundary(self) -> None:
            t = self.model.num_timesteps
            if t >= self.next_checkpoint:
                path = checkpoint_dir / f"model_{t}_steps.zip"
                buffer = learned.replay_buffer_path(path)
                if buffer in save_model(self.model, path):
                    if self.last_buffer is not None:
                        self.last_buffer.unlink(missing_ok=True)
                    self.last_buffer = buffer
                self.next_checkpoint = next_multiple(t, checkpoint_every)
            if t >= self.next_eval:
                on_eval(t)
                self.next_eval = next_multiple(t, eval_every)

        def _on_step(self) -> bool:
            return True

    return PeriodicCallback()


__all__ = [
    "EVAL_COLUMNS",
    "FIGURE_COLUMNS",
    "EvalLog",
    "Evaluator",
    "eval_figures",
    "evaluate_learned",
    "evaluate_policy",
    "make_periodic_callback",
    "next_multiple",
    "save_model",
    "sb3_evaluator",
]
