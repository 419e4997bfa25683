"""The command line of ``python -m agents.train``: the parser and :func:`main`.

The flags are the fields of :class:`agents.training.config.TrainConfig` (with its
defaults); :func:`main` builds the config once from the parsed flags, so a bad value is a
usage error (exit status 2, the message naming the flag) before any work starts.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Sequence
from dataclasses import MISSING, fields
from pathlib import Path
from typing import Any

import envs
from agents.actions import SPEED_RANGES
from agents.registry import parse_options
from agents.residual import PRIORS
from agents.training.config import (
    ALGOS,
    MAX_BUFFER_SIZE,
    NORMALIZATIONS,
    PPO_HYPERPARAMETERS,
    SAC_HYPERPARAMETERS,
    TENSORBOARD_EXTRA,
    TrainConfig,
)
from agents.training.env_settings import parse_variant
from agents.training.loop import train
from envs.config import REWARD_MODES, add_settings_flag, parse_settings

_DEFAULTS = {f.name: f.default for f in fields(TrainConfig) if f.default is not MISSING}


ENGINES = ("sb3", "rllib")
"""``--engine``: Stable-Baselines3 on this machine's worker processes, or Ray RLlib
(``agents.cluster.train``: local or on a cluster; needs the ``ray`` extra)."""


def _default(name: str) -> Any:
    """The :class:`TrainConfig` default of field ``name``, for the parser."""
    return _DEFAULTS[name]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m agents.train",
        description="Train a PPO or SAC policy for the three camera robots (see the module docs).",
    )
    parser.add_argument(
        "--engine",
        default="sb3",
        choices=ENGINES,
        help="sb3: Stable-Baselines3 on this machine (these flags); rllib: Ray RLlib's PPO, "
        "local or on a cluster (its flags: python -m agents.train --engine rllib --help; "
        "needs the ray extra) (default: %(default)s)",
    )
    parser.add_argument(
        "--timesteps",
        type=int,
        required=True,
        help="timesteps to train (shared: robot steps; central: env steps)",
    )
    parser.add_argument(
        "--scenario",
        default=_default("scenario"),
        help=f"one of {', '.join(envs.SCENARIOS)} (default: %(default)s)",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=_default("seed"),
        help="env copy k is first reset with seed + k (default: %(default)s)",
    )
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument(
        "--algo",
        default=_default("algo"),
        help=f"one of {', '.join(ALGOS)}: Stable-Baselines3's PPO or SAC (default: %(default)s)",
    )
    parser.add_argument(
        "--mode",
        default=_default("mode"),
        help="shared (one policy per robot, parameters shared) or central "
        "(one joint policy) (default: %(default)s)",
    )
    parser.add_argument(
        "--n-envs",
        type=int,
        default=_default("n_envs"),
        help="env copies (worker processes when > 1) (default: %(default)s)",
    )
    parser.add_argument(
        "--reward-mode",
        default=_default("reward_mode"),
        help=f"one of {', '.join(REWARD_MODES)} (default: %(default)s)",
    )
    parser.add_argument(
        "--eval-every",
        type=int,
        default=_default("eval_every"),
        help="timesteps between evaluations, 0: only at start and end (default: %(default)s)",
    )
    parser.add_argument(
        "--eval-episodes",
        type=int,
        default=_default("eval_episodes"),
        help="episodes per evaluation, 0: no evaluation (default: %(default)s)",
    )
    parser.add_argument(
        "--checkpoint-every",
        type=int,
        default=_default("checkpoint_every"),
        help="timesteps between checkpoints, 0: none (default: %(default)s)",
    )
    parser.add_argument(
        "--tensorboard",
        nargs="?",
        const=True,
        default=_default("tensorboard"),
        metavar="DIR",
        help="also write TensorBoard events: to DIR/<ALGO>_<k> as SB3's tensorboard_log, or "
        f"without DIR to OUT/logs (needs the extra: {TENSORBOARD_EXTRA})",
    )
    parser.add_argument(
        "--resume", default=None, metavar="PATH.zip", help="continue training from this checkpoint"
    )
    parser.add_argument(
        "--max-cycles",
        type=int,
        default=None,
        help="episode length in env steps (default: the scenario's)",
    )
    parser.add_argument(
        "--paint-floor",
        action=argparse.BooleanOptionalAction,
        default=_default("paint_floor"),
        help="paint the floor into the camera frames instead of rendering it "
        "(EnvConfig.paint_floor: about 1.5x the env's steps/s); --no-paint-floor trains on "
        "TinyRenderer's exact frames, as every run before it was the default (recorded in "
        "policy_meta.json; a resumed run needs its checkpoint's) (default: %(default)s)",
    )
    parser.add_argument(
        "--init",
        default=_default("init"),
        help="random (the algorithm's initialisation) or heuristic (behaviour-clone the "
        "heuristic first; PPO in shared mode only)",
    )
    parser.add_argument(
        "--bc-episodes",
        type=int,
        default=_default("bc_episodes"),
        help="demonstration episodes for --init heuristic",
    )
    parser.add_argument(
        "--learning-rate",
        type=float,
        default=None,
        help=f"learning rate in (0, 1) (default: PPO {PPO_HYPERPARAMETERS['learning_rate']}, "
        f"SAC {SAC_HYPERPARAMETERS['learning_rate']})",
    )
    parser.add_argument(
        "--normalize",
        default=_default("normalize"),
        help=f"one of {', '.join(NORMALIZATIONS)}: SB3's VecNormalize of the observations "
        "(and rewards), its statistics saved beside the model (default: %(default)s)",
    )
    parser.add_argument(
        "--frame-stack",
        type=int,
        default=_default("frame_stack"),
        help="inputs the policy sees at once: its stream's last K observations, oldest "
        "first (SB3's VecFrameStack; a short memory, e.g. of an obstacle that left the "
        "camera's view), recorded in policy_meta.json (default: %(default)s)",
    )
    parser.add_argument(
        "--speed-range",
        default=_default("speed_range"),
        help=f"one of {', '.join(SPEED_RANGES)}: the speed action a commands a, "
        "(a + 1) / 2 or max(0, a); the last two never drive backwards where the camera "
        "sees nothing (agents.actions; no --prior), recorded in policy_meta.json; a --resume "
        "may change it, SAC then starting with an empty replay buffer (default: %(default)s)",
    )
    parser.add_argument(
        "--variant",
        action="append",
        default=[],
        metavar="'NAME=VALUE ...'|none",
        help="a scene variant (domain randomisation across the copies): space-separated "
        "EnvConfig settings on top of --set, or none for the run's own scene; copy k trains "
        "on variant k mod their number (repeatable, at most --n-envs; evaluations stay on "
        "the run's own scene)",
    )
    sac = parser.add_argument_group("SAC settings (with --algo sac only)")
    sac.add_argument(
        "--buffer-size",
        type=int,
        default=None,
        help=f"replay buffer size in transitions, in [{SAC_HYPERPARAMETERS['batch_size']}, "
        f"{MAX_BUFFER_SIZE}] (~400 bytes each; default {SAC_HYPERPARAMETERS['buffer_size']})",
    )
    sac.add_argument(
        "--learning-starts",
        type=int,
        default=None,
        help="timesteps of uniform random actions before the first update (default "
        f"{SAC_HYPERPARAMETERS['learning_starts']})",
    )
    sac.add_argument(
        "--gradient-steps",
        type=int,
        default=None,
        help="gradient steps after each env step (one transition per stream; default "
        f"{SAC_HYPERPARAMETERS['gradient_steps']})",
    )
    parser.add_argument(
        "--n-workers",
        type=int,
        default=None,
        help="worker processes for the --n-envs copies, each running a block of copies "
        "(shared mode; default: one per copy)",
    )
    parser.add_argument(
        "--prior",
        default=_default("prior"),
        choices=PRIORS,
        help="heuristic: learn a residual on the heuristic's action (shared mode only; "
        "see agents.residual) (default: %(default)s)",
    )
    parser.add_argument(
        "--residual-scale",
        type=float,
        default=_default("residual_scale"),
        help="largest change the residual makes to the heuristic's command, in (0, 2] "
        "(default: %(default)s)",
    )
    parser.add_argument(
        "--prior-option",
        dest="prior_option",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="keyword argument of the heuristic prior (agents.policies.HeuristicPolicy), e.g. "
        "standoff_m=0.7 or heading_gain=0.3 (VALUE read as JSON, else a string; with "
        "--prior heuristic); repeatable",
    )
    parser.add_argument(
        "--model-dir",
        default=None,
        help="perception models directory for the training env and its evaluations "
        "(default: the shipped models, for the default red target); recorded in "
        "policy_meta.json",
    )
    add_settings_flag(
        parser,
        "an envs.EnvConfig field for the training env and its evaluations, e.g. "
        "collision_penalty=0.3 (reward shaping) or num_boxes=5 (VALUE read as JSON; "
        "comma-separated numbers: a tuple); recorded in policy_meta.json; repeatable",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def config_from_namespace(ns: argparse.Namespace) -> TrainConfig:
    """The :class:`TrainConfig` of the parsed flags (``--prior-option`` pairs parsed).

    Raises:
        ValueError: For a bad value, naming its flag.
    """
    options = {
        k: v
        for k, v in vars(ns).items()
        if k not in ("engine", "no_progress", "prior_option", "set", "variant")
    }
    return TrainConfig(
        **options,
        prior_options=parse_options(ns.prior_option, "--prior-option"),
        env_settings=parse_settings(ns.set, "--set"),
        variants=tuple(parse_variant(text) for text in ns.variant),
    )


def split_engine(argv: Sequence[str]) -> tuple[str, list[str]]:
    """``(engine, the other arguments)`` of a command line (``--engine`` may come anywhere;
    a bad value is left in for the parser to refuse)."""
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--engine", default="sb3")
    known, rest = pre.parse_known_args(list(argv))
    if known.engine not in ENGINES:
        return "sb3", list(argv)
    return known.engine, rest


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    engine, rest = split_engine(argv)
    if engine == "rllib":
        from agents.cluster.cli import main as rllib_main

        return rllib_main(rest)
    argv = rest
    parser = build_parser()
    ns = parser.parse_args(argv)
    try:
        config = config_from_namespace(ns)
        Path(config.out).mkdir(parents=True, exist_ok=True)
    except (ValueError, OSError) as exc:
        parser.error(str(exc))
    command = shlex.join([sys.executable, "-m", "agents.train", *argv])
    result = train(config, progress_bar=not ns.no_progress, verbose=True, command=command)
    sizes = f"n_steps {result.n_steps}" if config.algo == "ppo" else f"batch {result.batch_size}"
    print(
        f"trained {result.trained_timesteps} timesteps ({config.algorithm}, {result.num_envs} "
        f"streams, {sizes}) in {result.train_time_s:.1f} s: {result.agent_steps_per_s:.0f} "
        f"robot steps/s; evaluation {result.eval_time_s:.1f} s; wall {result.wall_time_s:.1f} "
        f"s\nmodel: {result.model_path}"
    )
    return 0


__all__ = ["build_parser", "config_from_namespace", "main"]
