"""``python -m agents.evaluate --workers N [--address ADDR]``: evaluation episodes as Ray tasks.

Episode ``k`` is a task of its own: it builds the env of the run's config and the policy by
its name, runs :func:`agents.runner.run_episode` with seed ``seed + k`` and returns the
episode's totals and metrics; the driver pools them in episode order with the serial run's
code (:meth:`agents.runner.EvaluationRun.assemble`). An episode depends on its seed only, so
the per-episode rows and the pooled figures are those of the serial run, bit for bit.

Without ``address`` a local Ray instance with ``workers`` CPUs runs the tasks (one CPU
each); on a cluster they spread over its nodes, each of which must have the project (and a
learned policy's files, at the same path) installed.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from tqdm import tqdm

import envs
from agents.cluster.connect import connect
from agents.metrics import EpisodeTotals
from agents.registry import make_policy
from agents.runner import EvaluationRun, run_episode


def run_one_episode(
    policy_name: str, policy_kwargs: Mapping[str, Any], config: envs.EnvConfig, seed: int
) -> tuple[EpisodeTotals, dict[str, Any]]:
    """One episode in a fresh env and policy: ``(totals, metrics)`` (the body of a task)."""
    env = envs.parallel_env(config=config)
    try:
        policy = make_policy(policy_name, **dict(policy_kwargs))
        accumulator = run_episode(env, policy, seed)
    finally:
        env.close()
    return accumulator.totals(), accumulator.metrics()


def _portable_name(name: str) -> str:
    """A policy given as an existing path, made absolute (tasks may run in other
    directories); names are kept."""
    path = Path(name)
    return str(path.resolve()) if path.exists() else name


def execute_on_ray(
    run: EvaluationRun, workers: int, address: str | None = None, progress: bool = True
) -> dict[str, Any]:
    """Run the episodes of a prepared ``run`` as Ray tasks; the result of ``run.execute()``.

    Raises:
        ValueError: ``workers`` < 1, or the run asks for a trace, plots or a video (they
            record the first episode in this process: run those without ``--workers``).
        ConnectionError: ``address`` does not answer (``agents.cluster.connect``).
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"--workers must be an integer >= 1, got {workers!r}")
    asked = [
        flag
        for flag, value in (
            ("--trace", run.trace_path),
            ("--plots", run.plots_dir),
            ("--video", run.video_path),
        )
        if value is not None
    ]
    if asked:
        raise ValueError(
            f"{', '.join(asked)} record(s) the first episode in this process; run them "
            f"without --workers"
        )
    run.env.close()  # (prepared to check the arguments; the tasks build their own)
    connect(address, num_cpus=workers if address is None else None)
    import ray

    task = ray.remote(num_cpus=1)(run_one_episode)
    name = _portable_name(run.policy_name)
    pending = {
        task.remote(name, run.policy_kwargs, run.config, run.seed + k): k
        for k in range(run.episodes)
    }
    done: dict[int, tuple[EpisodeTotals, dict[str, Any]]] = {}
    bar = tqdm(
        total=run.episodes,
        unit="episode",
        file=sys.stderr,
        disable=not progress,
        desc=f"{run.policy_name} on {run.scenario} (Ray)",
    )
    try:
        refs = list(pending)
        while refs:
            ready, refs = ray.wait(refs, num_returns=1)
            for ref in ready:
                done[pending[ref]] = ray.get(ref)
                bar.update(1)
    finally:
        bar.close()
    totals = [done[k][0] for k in range(run.episodes)]
    rows = [run.episode_row(k, done[k][1]) for k in range(run.episodes)]
    return run.assemble(totals, rows)


__all__ = ["execute_on_ray", "run_one_episode"]
