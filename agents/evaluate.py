"""Evaluate a policy on a scenario: recognition, tracking and motion metrics over episodes.

Usage::

    python -m agents.evaluate --policy heuristic --scenario hard --episodes 5 --seed 0 \\
        --json runs/eval.json [--fusion adaptive] [--max-cycles N] [--trace trace.json] \\
        [--plots DIR] [--video episode.mp4] [--model-dir DIR] [--set NAME=VALUE ...] \\
        [--no-paint-floor] [--workers N [--address HOST:PORT]] [--no-progress]

Episode ``k`` (from 0) resets the env with seed ``seed + k`` and the policy with the same
seed. The metrics (``agents.metrics``) use the infos of every ``env.step`` (the state
after each action; the observation of ``reset`` is an input, not a scored frame).

The JSON holds the metrics pooled over all episodes (see ``agents.metrics.summarise``),
``policy``, ``scenario``, ``fusion``, ``episodes``, ``seed``, ``max_cycles``,
``paint_floor``, the ``per_episode`` rows and ``versions``, the installed versions of the
libraries that move the figures (``common.versions``; with ``--workers`` Ray's too);
undefined figures are ``null``.

The floor is painted into the camera frames (``EnvConfig.paint_floor``, the default);
``--no-paint-floor`` renders it, giving TinyRenderer's exact frames (the env of every figure
and policy from before painting became the default). A learned policy is evaluated in the
env asked for here, as its training ``reward_mode`` and ``max_cycles`` are not applied
either: a policy trained on the rendered floor (or one whose ``policy_meta.json`` has no
``paint_floor``, written before painting became the default) runs on the painted floor
unless ``--no-paint-floor`` is given.

``--set NAME=VALUE`` (repeatable) sets an ``envs.EnvConfig`` field of the env, e.g.
``--set target_colour_rgb=0.1,0.3,0.85`` for a blue target car, with ``--model-dir`` the
perception models trained for it (``python -m perception.train``; the env refuses models
of another target, naming the command). Fields with a flag of their own (``--fusion``,
``--max-cycles``, ``--model-dir``, ``--paint-floor``) are not ``--set``.

``--workers N`` runs the episodes as Ray tasks (``agents.cluster.evaluate``; the ``ray``
extra): on a local instance of N CPUs, or on the cluster of ``--address``. The rows and
pooled figures are the serial run's.

``--trace`` writes the first episode step by step: ``V``, ``flag``, ``omega``,
``decision``, ``decision_on_target``, and keyed by robot ``voting_weights``,
``feature_weights`` (keyed by feature, ``hog`` and ``hs``) and ``visible_fraction``. The
voting weight there (and in the plots) is the *effective* one: ``w_j`` while robot ``j`` is
in Omega, 0 otherwise, because a robot outside Omega does not vote (eq. 2 sums over Omega;
the paper's Fig. 4 shows 0 for a robot that lost the target). Feature weights are the
fusion's ``lambda_{j,k}`` as they are.

``--plots DIR`` draws the trace (``voting_weights.png``, ``feature_weights.png``,
``confidence.png``); ``--video FILE`` writes the first episode's rendered mosaic as MP4.

Usage errors (unknown policy, scenario or fusion mode, episodes < 1, paths that cannot be
written) exit with status 2 and a message.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

import envs
from agents.metrics import METRIC_KEYS
from agents.registry import parse_options, policy_names
from agents.runner import EvaluationRun, check_arguments, evaluate, write_json
from agents.trace import FEATURE_NAMES, TraceRecorder
from common.versions import with_versions
from envs.config import FUSION_MODES, add_settings_flag, parse_settings

FLAGGED_FIELDS = {
    "fusion_mode": "--fusion",
    "max_cycles": "--max-cycles",
    "model_dir": "--model-dir",
    "paint_floor": "--paint-floor",
}
"""``EnvConfig`` fields with a flag of their own (``--set`` refuses them)."""


# ---------------------------------------------------------------------------- output
def _format(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.3f}"
    return str(value)


def summary_table(result: Mapping[str, Any], max_episode_columns: int = 6) -> Table:
    """A rich table of the pooled metrics (and per-episode columns for a few episodes)."""
    title = (
        f"{result['policy']} on {result['scenario']} (fusion {result['fusion']}, "
        f"{result['episodes']} episode(s), seed {result['seed']})"
    )
    table = Table(title=title, min_width=len(title))
    table.add_column("metric")
    table.add_column("all", justify="right")
    rows = result.get("per_episode", [])
    shown = rows if 1 < len(rows) <= max_episode_columns else []
    for row in shown:
        table.add_column(f"ep {row['episode']}", justify="right")
    for key in METRIC_KEYS:
        table.add_row(key, _format(result.get(key)), *(_format(r.get(key)) for r in shown))
    return table


def print_summary(result: Mapping[str, Any], console: Console | None = None) -> None:
    """Print :func:`summary_table` (to stdout by default)."""
    (console or Console()).print(summary_table(result))


# ------------------------------------------------------------------------------- CLI
def _check_output_file(parser: argparse.ArgumentParser, option: str, path: Path) -> None:
    if path.is_dir():
        parser.error(f"{option} {str(path)!r} is a directory; give a file path")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        parser.error(f"{option} {str(path)!r}: cannot create its directory ({exc.strerror})")
    if not os.access(path.parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        parser.error(f"{option} {str(path)!r} is not writable")


def _check_output_dir(parser: argparse.ArgumentParser, option: str, path: Path) -> None:
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        parser.error(f"{option} {str(path)!r}: cannot create the directory ({exc.strerror})")
    if not os.access(path, os.W_OK):
        parser.error(f"{option} {str(path)!r} is not writable")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m agents.evaluate",
        description="Evaluate a policy on a scenario (recognition, tracking, motion metrics).",
    )
    parser.add_argument(
        "--policy",
        required=True,
        help=f"one of {', '.join(policy_names())}, a .zip path, or an RLlib run's --out "
        "or checkpoint directory (agents.train --engine rllib)",
    )
    parser.add_argument("--scenario", required=True, choices=envs.SCENARIOS)
    parser.add_argument("--episodes", type=int, default=1, help="number of episodes (>= 1)")
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of episode 0; episode k uses seed + k (env and policy)",
    )
    parser.add_argument(
        "--fusion",
        default="adaptive",
        choices=FUSION_MODES,
        help="fusion mode of the env (default: adaptive)",
    )
    parser.add_argument(
        "--max-cycles", type=int, default=None, help="episode length (default: the scenario's)"
    )
    parser.add_argument("--json", type=Path, default=None, help="write the metrics JSON here")
    parser.add_argument(
        "--trace",
        type=Path,
        default=None,
        help="write the first episode's per-step fusion trace (JSON) here",
    )
    parser.add_argument(
        "--plots",
        type=Path,
        default=None,
        help="write the first episode's weight and confidence plots here",
    )
    parser.add_argument(
        "--video",
        type=Path,
        default=None,
        help="write the first episode's rendered mosaic as MP4 here",
    )
    parser.add_argument(
        "--model-dir",
        default=None,
        help="perception models directory (default: the shipped models, for the default red "
        "target); they must be trained for the env's target colour (perception.train)",
    )
    add_settings_flag(
        parser,
        "an envs.EnvConfig field of the env, e.g. target_colour_rgb=0.1,0.3,0.85 (VALUE "
        "read as JSON; comma-separated numbers: a tuple); repeatable",
    )
    parser.add_argument(
        "--policy-option",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="keyword argument of the policy's constructor, e.g. standoff_m=0.7 for the "
        "heuristic (VALUE is read as JSON: a number, true/false, null or a quoted string; "
        "anything else is taken as a string); repeatable",
    )
    parser.add_argument(
        "--paint-floor",
        action=argparse.BooleanOptionalAction,
        default=envs.EnvConfig.paint_floor,
        help="paint the floor into the camera frames (EnvConfig.paint_floor); "
        "--no-paint-floor renders it: TinyRenderer's exact frames, the env of figures and "
        "policies from before painting was the default (a learned policy is evaluated in "
        "the env asked for here, whichever floor it was trained with) (default: %(default)s)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="run the episodes as Ray tasks on a local instance of this many CPUs, or on "
        "the cluster of --address (the same rows and figures as a serial run; needs the ray "
        "extra) (default: serial, in this process)",
    )
    parser.add_argument(
        "--address",
        default=None,
        help="with --workers: HOST:PORT of a running Ray head, or auto",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def parse_policy_options(options: Sequence[str]) -> dict[str, Any]:
    """``--policy-option`` values as keyword arguments (:func:`agents.policies.parse_options`)."""
    return parse_options(options, "--policy-option")


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    if args.max_cycles is not None and args.max_cycles < 1:
        parser.error(f"--max-cycles must be >= 1, got {args.max_cycles}")
    if args.seed < 0:
        parser.error(f"--seed must be >= 0, got {args.seed}")
    if args.workers is not None and args.workers < 1:
        parser.error(f"--workers must be >= 1, got {args.workers}")
    if args.address is not None and args.workers is None:
        parser.error(f"--address {args.address} needs --workers (the evaluation runs on Ray)")
    if args.workers is not None:
        try:
            from agents.cluster import require_ray
            from agents.cluster.connect import check_address

            require_ray()
            if args.address not in (None, "auto"):
                check_address(args.address)
        except (ModuleNotFoundError, ValueError, ConnectionError) as exc:
            parser.error(str(exc))
    for option, path in (("--json", args.json), ("--trace", args.trace), ("--video", args.video)):
        if path is not None:
            _check_output_file(parser, option, path)
    if args.plots is not None:
        _check_output_dir(parser, "--plots", args.plots)
    if args.model_dir is not None and not Path(args.model_dir).is_dir():
        parser.error(f"--model-dir {args.model_dir!r} is not a directory")
    try:
        settings = parse_settings(args.set, "--set")
    except ValueError as exc:
        parser.error(str(exc))
    for name, flag in FLAGGED_FIELDS.items():
        if name in settings:
            parser.error(f"--set {name}: use {flag} (a flag of its own)")
    overrides: dict[str, Any] = {**settings, "paint_floor": args.paint_floor}
    if args.model_dir is not None:
        overrides["model_dir"] = args.model_dir
    try:
        policy_kwargs = parse_policy_options(args.policy_option)
    except ValueError as exc:
        parser.error(str(exc))
    try:
        run = EvaluationRun.prepare(
            args.policy,
            args.scenario,
            args.episodes,
            args.seed,
            fusion=args.fusion,
            max_cycles=args.max_cycles,
            trace_path=args.trace,
            plots_dir=args.plots,
            video_path=args.video,
            progress=not args.no_progress,
            policy_kwargs=policy_kwargs,
            env_overrides=overrides,
        )
    except (ValueError, FileNotFoundError, ModuleNotFoundError) as exc:
        # FileNotFoundError: a perception model file is missing (named in the message);
        # ModuleNotFoundError: an RLlib policy without the ray extra.
        message = str(exc)
        if message.startswith("policy options"):
            message = f"--policy-option: {message}"
        elif message.startswith(("unknown policy", "policy ")):
            message = f"--policy: {message}"
        parser.error(message)
    if args.workers is None:
        result = run.execute()
    else:
        from agents.cluster.evaluate import execute_on_ray

        try:
            result = execute_on_ray(run, args.workers, args.address, not args.no_progress)
        except ValueError as exc:  # (a first-episode output asked for beside --workers)
            parser.error(str(exc))
    if args.json is not None:
        write_json(args.json, with_versions(result, *(() if args.workers is None else ("ray",))))
    print_summary(result)
    return result


__all__ = [
    "FEATURE_NAMES",
    "EvaluationRun",
    "TraceRecorder",
    "build_parser",
    "check_arguments",
    "evaluate",
    "main",
    "parse_policy_options",
    "print_summary",
    "summary_table",
]


if __name__ == "__main__":
    main()
