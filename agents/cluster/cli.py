"""The command line of ``python -m agents.train --engine rllib`` (``agents.cluster.train``
has what each flag means)."""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Sequence
from dataclasses import fields
from pathlib import Path

import envs
from agents.cluster.train import RllibTrainConfig, train
from envs.config import REWARD_MODES, add_settings_flag, parse_settings


# ------------------------------------------------------------------------------ CLI
def build_parser() -> argparse.ArgumentParser:
    d = {f.name: f.default for f in fields(RllibTrainConfig)}
    p = argparse.ArgumentParser(
        prog="python -m agents.train --engine rllib",
        description="Train RLlib's PPO (one module shared by the three robots) on Ray: local, "
        "or on a cluster with --address (see agents.cluster.train).",
    )
    p.add_argument("--timesteps", type=int, required=True, help="robot steps to train to")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--scenario", default=d["scenario"], help=f"one of {', '.join(envs.SCENARIOS)}")
    p.add_argument(
        "--seed", type=int, default=d["seed"], help="RLlib's seed (default: %(default)s)"
    )
    p.add_argument(
        "--reward-mode",
        default=d["reward_mode"],
        help=f"one of {', '.join(REWARD_MODES)} (default: %(default)s)",
    )
    p.add_argument("--max-cycles", type=int, default=None, help="episode length in env steps")
    p.add_argument(
        "--paint-floor",
        action=argparse.BooleanOptionalAction,
        default=d["paint_floor"],
        help="EnvConfig.paint_floor (default: %(default)s)",
    )
    p.add_argument(
        "--eval-every",
        type=int,
        default=d["eval_every"],
        help="robot steps between evaluations, 0: start and end only",
    )
    p.add_argument(
        "--eval-episodes",
        type=int,
        default=d["eval_episodes"],
        help="episodes per evaluation, 0: none",
    )
    p.add_argument(
        "--checkpoint-every",
        type=int,
        default=d["checkpoint_every"],
        help="robot steps between checkpoints, 0: only the final one",
    )
    p.add_argument(
        "--resume",
        default=None,
        metavar="CHECKPOINT",
        help="a checkpoint directory or a finished run's --out",
    )
    p.add_argument(
        "--num-env-runners",
        type=int,
        default=d["num_env_runners"],
        help="env runner actors sampling on the cluster (0: sample in the driver) "
        "(default: %(default)s)",
    )
    p.add_argument(
        "--envs-per-runner",
        type=int,
        default=d["envs_per_runner"],
        help="env copies per runner (default: %(default)s)",
    )
    p.add_argument(
        "--address",
        default=None,
        help="HOST:PORT of a running Ray head, or auto (default: start a local instance "
        "on 127.0.0.1)",
    )
    p.add_argument(
        "--num-cpus", type=int, default=None, help="CPUs of the local instance (default: all)"
    )
    p.add_argument(
        "--learning-rate", type=float, default=d["learning_rate"], help="(default: %(default)s)"
    )
    p.add_argument(
        "--train-batch-size",
        type=int,
        default=d["train_batch_size"],
        help="robot steps per update (default: %(default)s)",
    )
    p.add_argument(
        "--minibatch-size",
        type=int,
        default=d["minibatch_size"],
        help="robot steps per minibatch (default: %(default)s)",
    )
    p.add_argument(
        "--num-epochs",
        type=int,
        default=d["num_epochs"],
        help="passes over each batch (default: %(default)s)",
    )
    p.add_argument(
        "--model-dir",
        default=None,
        help="perception models directory (as the SB3 path's; on a cluster, on every node)",
    )
    add_settings_flag(p, "an envs.EnvConfig field (as the SB3 path's --set); repeatable")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    ns = parser.parse_args(argv)
    from agents.cluster import require_ray

    try:
        require_ray()
    except ModuleNotFoundError as exc:
        parser.error(str(exc))
    options = {k: v for k, v in vars(ns).items() if k != "set"}
    try:
        config = RllibTrainConfig(**options, env_settings=parse_settings(ns.set, "--set"))
        Path(config.out).mkdir(parents=True, exist_ok=True)
    except (ValueError, OSError) as exc:
        parser.error(str(exc))
    try:
        from agents.cluster.connect import check_address

        if config.address not in (None, "auto"):
            check_address(config.address)
    except (ValueError, ConnectionError) as exc:
        parser.error(str(exc))
    command = shlex.join([sys.executable, "-m", "agents.train", "--engine", "rllib", *argv])
    result = train(config, verbose=True, command=command)
    print(
        f"trained {result.trained_timesteps} robot steps (RLlib PPO, {result.iterations} "
        f"iterations) in {result.train_time_s:.1f} s: {result.agent_steps_per_s:.0f} robot "
        f"steps/s; evaluation {result.eval_time_s:.1f} s; wall {result.wall_time_s:.1f} s\n"
        f"checkpoint: {result.checkpoint}"
    )
    return 0


__all__ = ["build_parser", "main"]
