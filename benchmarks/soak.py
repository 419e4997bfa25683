"""Soak run: many env steps in one process, watching memory and speed.

Usage::

    python benchmarks/soak.py --steps 20000 [--scenario hard] [--seed 0] [--every 1000]
        [--json FILE] [--no-paint-floor]

Runs ``--steps`` env steps of seeded random actions; an episode ends by truncation at the
scenario's ``max_cycles`` and the env is reset (the first reset is seeded with ``--seed``,
later ones continue the env's generator, so every episode has a new layout). Every
``--every`` steps it prints the step count, the resident set size (RSS, from
``/proc/self/statm``), the steps per second over the last interval and the episodes so far.
At the end it prints the RSS growth from the first report (step ``--every``, after the
warm-up of imports, caches and first allocations) to the end, and the slope of a linear fit
of RSS against steps over those reports, in MB per 1000 steps. A leak shows as a slope that
stays positive however long the run; allocator noise as a few steps that level off.

``--json FILE`` writes the settings, the series, the summary figures and the installed
library versions (``common.versions``). The floor is painted into the frames
(``EnvConfig.paint_floor``, the env's default); ``--no-paint-floor`` renders it, and the
JSON's ``paint_floor`` says which.
This is a script that prints figures, not a test.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import resource  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import envs  # noqa: E402
from common.versions import with_versions  # noqa: E402


def rss_mb() -> float:
    """Current resident set size in MB (Linux ``/proc``; peak RSS elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return peak / 2**20 if sys.platform == "darwin" else peak / 2**10


def slope_mb_per_1000(steps: list[int], rss: list[float]) -> float | None:
    """Least-squares slope of RSS against steps, in MB per 1000 steps (None below 2 points)."""
    if len(steps) < 2:
        return None
    return float(np.polyfit(np.asarray(steps, float) / 1000.0, np.asarray(rss, float), 1)[0])


def soak(
    steps: int, scenario: str, seed: int, every: int, paint_floor: bool = envs.EnvConfig.paint_floor
) -> dict:
    env = envs.parallel_env(scenario, paint_floor=paint_floor)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    episodes = 1
    series: list[dict] = []
    print(
        f"soak: {steps} steps of {scenario!r} (max_cycles {env.max_cycles}), seed {seed}; "
        f"RSS at start {rss_mb():.1f} MB",
        flush=True,
    )
    print(f"{'steps':>8} {'RSS MB':>9} {'steps/s':>8} {'episodes':>9}", flush=True)
    start = last = time.perf_counter()
    try:
        for t in range(1, steps + 1):
            if not env.agents:
                env.reset()
                episodes += 1
            env.step({a: rng.uniform(-1.0, 1.0, 2).astype(np.float32) for a in env.agents})
            if t % every == 0 or t == steps:
                now = time.perf_counter()
                done = t - (series[-1]["steps"] if series else 0)
                row = {
                    "steps": t,
                    "rss_mb": rss_mb(),
                    "steps_per_s": done / (now - last),
                    "episodes": episodes,
                    "elapsed_s": now - start,
                }
                series.append(row)
                last = now
                print(
                    f"{t:>8} {row['rss_mb']:>9.1f} {row['steps_per_s']:>8.1f} {episodes:>9}",
                    flush=True,
                )
    finally:
        env.close()
    total = time.perf_counter() - start
    # From the first report on (the warm-up is before it).
    steady = [r for r in series if r["steps"] >= every]
    growth = steady[-1]["rss_mb"] - steady[0]["rss_mb"] if len(steady) >= 2 else None
    slope = slope_mb_per_1000([r["steps"] for r in steady], [r["rss_mb"] for r in steady])
    return {
        "scenario": scenario,
        "steps": steps,
        "seed": seed,
        "every": every,
        "paint_floor": paint_floor,
        "max_cycles": env.max_cycles,
        "episodes": episodes,
        "total_s": total,
        "mean_steps_per_s": steps / total,
        "rss_growth_mb": growth,
        "rss_growth_from_step": steady[0]["steps"] if steady else None,
        "slope_mb_per_1000_steps": slope,
        "series": series,
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(
        prog="python benchmarks/soak.py",
        description="Many env steps in one process: RSS and speed.",
    )
    parser.add_argument("--steps", type=int, default=20000, help="env steps (default 20000)")
    parser.add_argument(
        "--scenario", default="hard", help=f"one of {', '.join(envs.SCENARIOS)} (default hard)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the first reset and actions")
    parser.add_argument("--every", type=int, default=1000, help="steps between reports")
    parser.add_argument("--json", type=Path, default=None, help="write the figures here")
    parser.add_argument(
        "--paint-floor",
        action=argparse.BooleanOptionalAction,
        default=envs.EnvConfig.paint_floor,
        help="the floor painted into the frames (EnvConfig.paint_floor); --no-paint-floor "
        "renders it: TinyRenderer's exact frames, as the soak figures from before painting "
        "was the default (default: %(default)s)",
    )
    args = parser.parse_args(argv)
    if args.every < 1:
        parser.error(f"--every must be >= 1, got {args.every}")
    if args.steps < args.every:
        parser.error(f"--steps must be >= --every ({args.every}), got {args.steps}")
    if args.seed < 0:
        parser.error(f"--seed must be >= 0, got {args.seed}")
    if args.scenario not in envs.SCENARIOS:
        parser.error(f"--scenario must be one of {list(envs.SCENARIOS)}, got {args.scenario!r}")
    if args.json is not None and (args.json.is_dir() or not args.json.parent.is_dir()):
        parser.error(f"--json {str(args.json)!r}: give a file in an existing directory")

    result = soak(args.steps, args.scenario, args.seed, args.every, args.paint_floor)
    growth, slope = result["rss_growth_mb"], result["slope_mb_per_1000_steps"]
    print(
        f"{result['steps']} steps, {result['episodes']} episodes in {result['total_s']:.1f} s "
        f"({result['mean_steps_per_s']:.1f} steps/s)"
    )
    if growth is None:
        print("RSS growth: needs two reports (use --steps >= 2 * --every)")
    else:
        print(
            f"RSS growth from step {result['rss_growth_from_step']} to {result['steps']}: "
            f"{growth:+.1f} MB; linear fit slope {slope:+.3f} MB per 1000 steps"
        )
    if args.json is not None:
        args.json.write_text(json.dumps(with_versions(result), indent=2) + "\n")
        print(f"wrote {args.json}")
    return result


if __name__ == "__main__":
    main()
