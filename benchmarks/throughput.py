"""Throughput of the env step against its floor (advance the world + render three cameras).

Usage: ``python benchmarks/throughput.py [--json FILE] [--steps N]``

Both figures are measured in one run on the same seeded ``hard`` scene at the default
resolution, so their ratio is meaningful on a noisy shared machine.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import envs
from envs.world import NUM_ROBOTS


def _actions(rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(-1, 1, (NUM_ROBOTS, 2))


def floor_steps_per_s(scenario: str, steps: int, seed: int) -> tuple[float, float]:
    """Advance the world and render the three cameras, nothing else."""
    env = envs.parallel_env(scenario)
    env.reset(seed=seed)
    world = env.world
    rng = np.random.default_rng(0)
    render_s = 0.0
    start = time.perf_counter()
    for _ in range(steps):
        world.move_robots(_actions(rng))
        world.advance_objects()
        t0 = time.perf_counter()
        for j in range(NUM_ROBOTS):
            world.render(j)
        render_s += time.perf_counter() - t0
    total = time.perf_counter() - start
    env.close()
    return steps / total, 1000.0 * render_s / (steps * NUM_ROBOTS)


def env_steps_per_s(scenario: str, steps: int, seed: int) -> float:
    env = envs.parallel_env(scenario, max_cycles=steps + 1)
    env.reset(seed=seed)
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    for _ in range(steps):
        a = _actions(rng)
        env.step({agent: a[j] for j, agent in enumerate(env.possible_agents)})
    total = time.perf_counter() - start
    env.close()
    return steps / total


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="hard", choices=envs.SCENARIOS)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    floor, render_ms = floor_steps_per_s(args.scenario, args.steps, args.seed)
    full = env_steps_per_s(args.scenario, args.steps, args.seed)
    result = {"scenario": args.scenario, "steps": args.steps,
              "floor_steps_per_s": floor, "env_steps_per_s": full, "ratio": full / floor,
              "render_ms_per_frame": render_ms}
    for k, v in result.items():
        print(f"{k:>22}: {v:.3f}" if isinstance(v, float) else f"{k:>22}: {v}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
    return result


if __name__ == "__main__":
    main()
