"""RLlib sampling and training throughput beside the SB3 VecEnv, on the same cores, in one run.

Usage::

    python benchmarks/rllib_throughput.py [--steps N] [--seed S] [--json FILE]

Needs the ``ray`` extra. Everything runs on a local Ray instance bound to 127.0.0.1 with as
many CPUs as the machine has (``--num-cpus``), on the seeded ``hard`` scene with the painted
floor (the env's default), in this order:

- ``sb3_vec_agent_steps_per_s``: the project's SB3 VecEnv, 2 copies on 2 worker processes,
  random actions (``benchmarks/throughput.py``'s measurement);
- ``sb3_ppo_agent_steps_per_s``: SB3's PPO learning on that VecEnv (the same function);
- ``rllib_sample_agent_steps_per_s_{1,2}``: RLlib env runners (1 or 2 actors, one env copy
  each) sampling ``--steps`` env steps each with the PPO module, all runners at once;
- ``rllib_train_agent_steps_per_s_{1,2}``: ``Algorithm.train()`` iterations of RLlib's PPO
  (sampling and learning in the driver) with 1 or 2 runners, robot steps per second of the
  iterations after a first warm-up one;
- ``rllib_sample_speedup_2_runners`` and ``rllib_train_speedup_2_runners``: 2 runners / 1.

Robot steps count each robot's step (three per env step), as training's timesteps do. The
learner is one process on the CPU: more runners make sampling faster, not the update.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run as a script: the project

from benchmarks.throughput import ppo_agent_steps_per_s, vec_agent_steps_per_s  # noqa: E402
from common.versions import with_versions  # noqa: E402


def rllib_rates(runners: int, steps: int, seed: int, iterations: int) -> dict[str, float]:
    """Sampling and training robot steps/s of RLlib's PPO with ``runners`` env runners."""
    from agents.cluster.train import RllibTrainConfig, algorithm_config, sampled_agent_steps

    batch = 3 * steps * runners  # one iteration: ``steps`` env steps per runner
    config = RllibTrainConfig(
        timesteps=batch,
        out="unused",
        scenario="hard",
        seed=seed,
        num_env_runners=runners,
        train_batch_size=batch,
        minibatch_size=min(128, batch),
        num_epochs=4,
    )
    algo = algorithm_config(config).build_algo()
    try:
        group = algo.env_runner_group

        def sample(runner):
            episodes = runner.sample(num_timesteps=steps, random_actions=False)
            return sum(e.agent_steps() for e in episodes)

        group.foreach_env_runner(sample, local_env_runner=False)  # warm-up
        t0 = time.perf_counter()
        sampled = sum(group.foreach_env_runner(sample, local_env_runner=False))
        sample_rate = sampled / (time.perf_counter() - t0)
        algo.train()  # warm-up iteration
        trained, t0 = 0, time.perf_counter()
        for _ in range(iterations):
            trained += sampled_agent_steps(algo.train())
        train_rate = trained / (time.perf_counter() - t0)
    finally:
        algo.stop()
    return {
        f"rllib_sample_agent_steps_per_s_{runners}": sample_rate,
        f"rllib_train_agent_steps_per_s_{runners}": train_rate,
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200, help="env steps per runner per round")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--iterations", type=int, default=2, help="timed training iterations")
    parser.add_argument("--num-cpus", type=int, default=os.cpu_count() or 2)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    from agents.cluster.connect import connect, shutdown

    out: dict[str, float | int | str] = {"steps": args.steps, "num_cpus": args.num_cpus}
    out["sb3_vec_agent_steps_per_s"] = vec_agent_steps_per_s(
        2, args.steps, args.seed, n_workers=2, paint_floor=True
    )
    out["sb3_ppo_agent_steps_per_s"] = ppo_agent_steps_per_s(
        2, 6 * args.steps, args.seed, n_workers=2, paint_floor=True
    )
    connect(num_cpus=args.num_cpus)
    try:
        for runners in (1, 2):
            out.update(rllib_rates(runners, args.steps, args.seed, args.iterations))
    finally:
        shutdown()
    for kind in ("sample", "train"):
        one = out[f"rllib_{kind}_agent_steps_per_s_1"]
        out[f"rllib_{kind}_speedup_2_runners"] = out[f"rllib_{kind}_agent_steps_per_s_2"] / one
    for key, value in out.items():
        print(f"{key}: {value:.3f}" if isinstance(value, float) else f"{key}: {value}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(with_versions(out, "ray"), indent=2) + "\n")
    return out


if __name__ == "__main__":
    main()
