"""Learning curves of training runs: their ``eval_log.csv`` files as one figure.

Usage::

    python -m agents.curves RUN [RUN ...] --out FIG.png [--label NAME ...] \\
        [--group LABEL=RUN,RUN,...] [--hline NAME=VALUE | NAME=V:VALUE,acc:VALUE] [--title T]

A ``RUN`` is a run directory of ``python -m agents.train`` (holding ``eval_log.csv``) or a
CSV path. Four panels: mean V (top) and team accuracy (bottom) against robot steps (left)
and wall-clock hours (right), one colour (:func:`series_style`) per run or group.

- **Robot steps**: ``timesteps`` are SB3's, one per sample stream: a robot step in ``shared``
  mode, an env step (3 robot steps) in ``central`` mode. The mode is read from
  ``config.json`` (``args.mode``) beside the CSV, else ``policy_meta.json``; with neither, a
  warning says the timesteps are taken as robot steps (``shared``, the training default).
- **Hours**: the column :data:`WALL_TIME_COLUMN` (seconds) / 3600. Runs without it are left
  out of the hours panels (a warning); if none has it, only the robot-step panels are drawn.
- **Groups** (``--group LABEL=RUN,...``, a ``RUN`` may be a quoted glob): the runs' mean and
  min-max band, interpolated onto the union of their robot-step grids within the range all
  cover (no extrapolation); hours: the mean of the runs' interpolated hours; NaN stays NaN.
- **Reference lines** (``--hline``): ``NAME=VALUE`` on every panel, ``NAME=V:VALUE,acc:VALUE``
  per metric (keys :data:`HLINE_KEYS`; one key alone draws it on that metric only).

Usage errors (a missing run or file, a CSV lacking a column or with a bad value, a bad
``--label``, ``--group``, ``--hline`` or ``--out``) exit with status 2, naming the argument
and the value. Drawn with matplotlib's Agg canvas (no display).

    >>> plot_curves(["runs/a"], "fig.png", groups={"prior": ["runs/p0", "runs/p1"]},
    ...             hlines={"heuristic": {"V": 0.619, "acc": 0.934}})
"""

from __future__ import annotations

import argparse
import csv
import glob
import json
import math
import sys
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import EngFormatter

import envs
from agents.training.config import MODES, streams_per_copy

EVAL_LOG_NAME = "eval_log.csv"
STEP_COLUMN = "timesteps"
METRICS = {"mean_V": "mean V", "team_accuracy": "team accuracy"}
"""The plotted ``eval_log.csv`` columns and their axis labels (one row of panels each)."""
WALL_TIME_COLUMN = "wall_time_s"
"""The optional ``eval_log.csv`` column of wall-clock seconds since the run started."""
HLINE_KEYS = dict(V="mean_V", mean_V="mean_V", acc="team_accuracy", team_accuracy="team_accuracy")
"""``--hline`` metric keys and the :data:`METRICS` column each stands for."""
HLINE_FORMS = "NAME=VALUE or NAME=V:VALUE,acc:VALUE"
HLINE_STYLES = ("--", ":", "-.", (0, (5, 1, 1, 1, 1, 1)))
SERIES_STYLES = ("-", "--", ":", "-.")
PathLike = str | Path


@dataclass(frozen=True)
class Curve:
    """One run's learning curve, sorted by robot steps: ``metrics`` maps each
    :data:`METRICS` column to its values, ``hours`` is ``None`` without a
    :data:`WALL_TIME_COLUMN`, ``mode`` ``None`` when unknown (timesteps taken as robot steps)."""

    label: str
    source: str
    robot_steps: np.ndarray
    metrics: Mapping[str, np.ndarray]
    hours: np.ndarray | None
    mode: str | None


@dataclass(frozen=True)
class GroupCurve:
    """The runs of a group on a shared robot-step grid: mean, min and max per metric, and
    the mean of their hours (``None`` if one run has none)."""

    label: str
    members: tuple[Curve, ...]
    robot_steps: np.ndarray
    mean: Mapping[str, np.ndarray]
    low: Mapping[str, np.ndarray]
    high: Mapping[str, np.ndarray]
    hours: np.ndarray | None


# --------------------------------------------------------------------- reading
def robot_steps_per_timestep(mode: str) -> int:
    """Robot steps in one SB3 timestep: 1 in ``shared`` mode, 3 in ``central`` (the team)."""
    return len(envs.AGENTS) // streams_per_copy(mode)


def run_mode(directory: PathLike) -> str | None:
    """The mode in ``directory``'s ``config.json`` (``args.mode``), else ``policy_meta.json``,
    else ``None``; a ``ValueError`` for a file that is not JSON or an unknown mode."""
    for name, keys in (("config.json", ("args", "mode")), ("policy_meta.json", ("mode",))):
        path = Path(directory) / name
        if not path.is_file():
            continue
        try:
            value = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"{str(path)!r} is not valid JSON ({exc})") from None
        for key in keys:
            value = value.get(key) if isinstance(value, dict) else None
        if value is not None:
            if value not in MODES:
                raise ValueError(f"{str(path)!r}: mode must be one of {list(MODES)}, got {value!r}")
            return str(value)
    return None


def _csv_path(path: PathLike, what: str) -> Path:
    p = Path(path)
    if p.is_dir():
        if not (p / EVAL_LOG_NAME).is_file():
            raise ValueError(f"{what} {str(path)!r}: the directory has no {EVAL_LOG_NAME}")
        return p / EVAL_LOG_NAME
    if not p.is_file():
        raise ValueError(f"{what} {str(path)!r}: no such run directory or CSV file")
    return p


def _number(where: str, line: int, column: str, text: str) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        message = f"{where}: line {line}, column {column!r} must be a number, got {text!r}"
        raise ValueError(message) from None


def read_curve(path: PathLike, label: str | None = None, what: str = "RUN") -> Curve:
    """Read the ``eval_log.csv`` of ``path`` (a run directory or a CSV); ``label`` defaults
    to the directory's name (or the CSV's stem), ``what`` names ``path``'s argument.

    Raises:
        ValueError: A missing file or column, no rows, a value not a number, a negative,
            fractional or repeated timestep, a bad mode in config.json.
    """
    csv_path = _csv_path(path, what)
    where = f"{what} {str(csv_path)!r}"
    with csv_path.open(newline="") as f:
        reader = csv.DictReader(f)
        columns = list(reader.fieldnames or [])
        missing = [c for c in (STEP_COLUMN, *METRICS) if c not in columns]
        if missing:
            raise ValueError(
                f"{where}: missing column(s) {missing}; needs {[STEP_COLUMN, *METRICS]} "
                f"(and optionally {WALL_TIME_COLUMN!r}), found {columns}"
            )
        wanted = [STEP_COLUMN, *METRICS] + [WALL_TIME_COLUMN] * (WALL_TIME_COLUMN in columns)
        rows = [[_number(where, k + 2, c, row[c]) for c in wanted] for k, row in enumerate(reader)]
    if not rows:
        raise ValueError(f"{where}: no rows after the header")
    table = np.array(rows, dtype=float)
    steps = table[:, 0]
    bad = np.flatnonzero(~np.isfinite(steps) | (steps < 0) | (steps != np.round(steps)))
    if bad.size:
        raise ValueError(
            f"{where}: line {bad[0] + 2}, {STEP_COLUMN!r} must be a whole number >= 0, "
            f"got {float(steps[bad[0]])!r}"
        )
    order = np.argsort(steps, kind="stable")  # a run resumed from an early checkpoint
    table, steps = table[order], steps[order]
    twice = np.flatnonzero(np.diff(steps) == 0)
    if twice.size:
        raise ValueError(f"{where}: {STEP_COLUMN} {int(steps[twice[0]])} is logged twice")
    mode = run_mode(csv_path.parent)
    if mode is None:
        warnings.warn(
            f"{where}: no config.json or policy_meta.json records the training mode, so "
            f"its timesteps are taken as robot steps (shared mode, agents.train's default)",
            stacklevel=2,
        )
    if label is None:
        p = Path(path).resolve()
        label = p.name if p.is_dir() else (p.parent.name if p.name == EVAL_LOG_NAME else p.stem)
    metrics = {c: table[:, 1 + k] for k, c in enumerate(METRICS)}
    hours = table[:, -1] / 3600.0 if WALL_TIME_COLUMN in wanted else None
    steps_factor = robot_steps_per_timestep(mode or "shared")
    return Curve(label, str(csv_path), steps * steps_factor, metrics, hours, mode)


# ---------------------------------------------------------------------- groups
def group_curves(label: str, curves: Sequence[Curve]) -> GroupCurve:
    """The mean and min-max band of ``curves`` on the union of their robot-step grids within
    the range all cover (no extrapolation); a ``ValueError`` for none or no common range."""
    if not curves:
        raise ValueError(f"--group {label!r}: needs at least one run")
    start = max(c.robot_steps[0] for c in curves)
    stop = min(c.robot_steps[-1] for c in curves)
    if start > stop:
        raise ValueError(
            f"--group {label!r}: the runs share no range of robot steps to average (one starts "
            f"at {start:g}, one ends at {stop:g}): {[c.source for c in curves]}"
        )
    grid = np.unique(np.concatenate([c.robot_steps for c in curves]))
    grid = grid[(grid >= start) & (grid <= stop)]

    def on_grid(values: Sequence[np.ndarray]) -> np.ndarray:
        pairs = zip(curves, values, strict=True)
        return np.array([np.interp(grid, c.robot_steps, v) for c, v in pairs])

    stacked = {m: on_grid([c.metrics[m] for c in curves]) for m in METRICS}
    timed = all(c.hours is not None for c in curves)
    mean_hours = on_grid([c.hours for c in curves]).mean(axis=0) if timed else None
    stats = [{m: f(s, axis=0) for m, s in stacked.items()} for f in (np.mean, np.min, np.max)]
    return GroupCurve(label, tuple(curves), grid, *stats, hours=mean_hours)


# ---------------------------------------------------------------- reference lines
def hline_values(name: str, value: object) -> dict[str, float]:
    """The reference line ``name``'s value per :data:`METRICS` column: ``value`` is a number
    (every metric), a mapping or a sequence of pairs of :data:`HLINE_KEYS` and numbers.

    Raises:
        ValueError: An empty name, an unknown key, a metric twice, a value not finite.
    """
    where = f"--hline {name!r}"
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"--hline names must be non-empty text, got {name!r}")
    value = list(value.items()) if isinstance(value, Mapping) else value
    pairs = value if isinstance(value, (list, tuple)) else [(m, value) for m in METRICS]
    out: dict[str, float] = {}
    for key, number in pairs:
        if key not in HLINE_KEYS:
            raise ValueError(f"{where}: metric must be one of {list(HLINE_KEYS)}, got {key!r}")
        if HLINE_KEYS[key] in out:
            raise ValueError(f"{where}: the metric {HLINE_KEYS[key]!r} is given twice")
        real = isinstance(number, (int, float)) and not isinstance(number, bool)
        if not real or not math.isfinite(number):
            raise ValueError(f"{where}: {key} must be a finite number, got {number!r}")
        out[HLINE_KEYS[key]] = float(number)
    if not out:
        raise ValueError(f"{where}: give at least one value ({HLINE_FORMS})")
    return out


def parse_hline(text: str) -> tuple[str, dict[str, float]]:
    """``--hline`` text (:data:`HLINE_FORMS`) as ``(name, value per metric)``."""
    name, sep, rest = (part.strip() for part in text.partition("="))
    if not sep or not name or not rest:
        raise ValueError(f"--hline {text!r}: expected {HLINE_FORMS}")

    def number(part: str) -> float:
        try:
            return float(part)
        except ValueError:
            raise ValueError(f"--hline {text!r}: {part.strip()!r} is not a number") from None

    if ":" not in rest:
        return name, hline_values(name, number(rest))
    pairs = []
    for part in rest.split(","):
        key, colon, value = part.partition(":")
        if not colon:
            raise ValueError(f"--hline {text!r}: {part!r} is not KEY:VALUE ({HLINE_FORMS})")
        pairs.append((key.strip(), number(value)))
    return name, hline_values(name, pairs)


# -------------------------------------------------------------------- plotting
def series_style(k: int, n: int) -> tuple[Any, str]:
    """Series ``k`` of ``n``'s colour and line style, alike on every panel: ``C0``-``C9`` up
    to ten series, else ``tab20``'s twenty colours, solid, then dashed, dotted, dash-dotted."""
    colour = matplotlib.colormaps["tab20"](k % 20) if n > 10 else f"C{k}"
    return colour, SERIES_STYLES[(k // 20) % len(SERIES_STYLES)]


def _draw(
    ax: Axes,
    series: Sequence[Curve | GroupCurve],
    references: Mapping[str, Mapping[str, float]],
    metric: str,
    x_name: str,
) -> None:
    for k, s in enumerate(series):
        x = s.robot_steps if x_name == "robot_steps" else s.hours
        if x is None:
            continue
        colour, dashes = series_style(k, len(series))
        y = s.mean[metric] if isinstance(s, GroupCurve) else s.metrics[metric]
        ax.plot(x, y, color=colour, linestyle=dashes, marker=".", label=s.label)
        if isinstance(s, GroupCurve):
            n = len(s.members)
            band = f"{s.label}: min-max of {n} run{'s' * (n > 1)}"
            ax.fill_between(x, s.low[metric], s.high[metric], color=colour, alpha=0.2, label=band)
    for j, (name, values) in enumerate(references.items()):
        if metric in values:
            style = HLINE_STYLES[j % len(HLINE_STYLES)]
            ax.axhline(values[metric], color="0.25", linewidth=1.0, linestyle=style, label=name)


def curves_figure(
    curves: Sequence[Curve],
    groups: Sequence[GroupCurve] = (),
    hlines: Mapping[str, object] | None = None,
    title: str | None = None,
) -> Figure:
    """The figure of :func:`plot_curves` (axes labelled e.g. ``"mean_V/hours"``)."""
    references = {name: hline_values(name, v) for name, v in (hlines or {}).items()}
    series = [*curves, *groups]
    no_hours = [s.label for s in series if s.hours is None]
    with_hours = len(no_hours) < len(series)
    if no_hours:
        then = "left out of the hours panels" if with_hours else "plotted against robot steps only"
        message = f"no {WALL_TIME_COLUMN!r} column (wall-clock seconds) for {no_hours}: "
        warnings.warn(message + then, stacklevel=2)
    columns = ["robot_steps"] + ["hours"] * with_hours
    fig = Figure(figsize=(5.5 * len(columns), 7.5), layout="constrained")
    axes = fig.subplots(len(METRICS), len(columns), squeeze=False, sharex="col")
    for row, (metric, metric_label) in enumerate(METRICS.items()):
        for col, x_name in enumerate(columns):
            ax = axes[row, col]
            ax.set_label(f"{metric}/{x_name}")
            _draw(ax, series, references, metric, x_name)
            ax.set_ylabel(metric_label)
            ax.grid(alpha=0.3)
            if row == len(METRICS) - 1:
                ax.set_xlabel("robot steps" if x_name == "robot_steps" else "wall-clock hours")
            if x_name == "robot_steps":
                ax.xaxis.set_major_formatter(EngFormatter(sep=""))
    handles: dict[str, object] = {}
    for ax in axes.flat:
        for handle, text in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(text, handle)
    if handles:
        where = {"loc": "outside lower center", "ncols": min(len(handles), 3)}
        fig.legend(list(handles.values()), list(handles), fontsize="small", **where)
    fig.suptitle(title if title is not None else "Learning curves")
    return fig


def _expand(items: Sequence[PathLike], what: str) -> list[PathLike]:
    """``items`` with each glob pattern replaced by its sorted matches."""
    out: list[PathLike] = []
    for item in [items] if isinstance(items, (str, Path)) else items:
        if not glob.has_magic(str(item)):
            out.append(item)
        elif matches := sorted(glob.glob(str(item))):
            out.extend(matches)
        else:
            raise ValueError(f"{what}: the pattern {str(item)!r} matches nothing")
    return out


def plot_curves(
    runs: Sequence[PathLike],
    out: PathLike,
    *,
    labels: Sequence[str] | None = None,
    groups: Mapping[str, Sequence[PathLike]] | None = None,
    hlines: Mapping[str, object] | None = None,
    title: str | None = None,
) -> Path:
    """Draw the learning curves of ``runs`` and ``groups`` into the image ``out``; return
    ``out`` as a ``Path``.

    Args:
        runs: Run directories or CSV paths (glob patterns are expanded), one line each.
        out: The image (its suffix picks the format: png, svg, pdf, ...; its directory is made).
        labels: One legend label per entry of ``runs`` (default: the directory names).
        groups: Label -> runs (or patterns), drawn as a mean line and a min-max band.
        hlines: Name -> a number (every metric) or ``{"V": ..., "acc": ...}``.
        title: The figure's title (default "Learning curves").

    Raises:
        ValueError: Naming the argument and the value, for any bad input.
    """
    paths = _expand(runs, "RUN")
    if labels is not None and len(labels) != len(paths):
        raise ValueError(
            f"--label: give one label per RUN ({len(paths)} runs: {[str(p) for p in paths]}), "
            f"got {len(labels)}: {list(labels)}"
        )
    if not paths and not groups:
        raise ValueError("give at least one RUN or --group")
    out_path = Path(out)
    formats = FigureCanvasAgg(Figure()).get_supported_filetypes()
    if out_path.suffix.lower().lstrip(".") not in formats:
        raise ValueError(f"--out {str(out)!r}: the suffix must be one of {sorted(formats)}")
    if out_path.is_dir():
        raise ValueError(f"--out {str(out)!r} is a directory; give a file path")
    curves = [read_curve(p, None if labels is None else labels[k]) for k, p in enumerate(paths)]
    grouped = []
    for label, members in (groups or {}).items():
        what = f"--group {label!r}"
        grouped.append(
            group_curves(label, [read_curve(p, what=what) for p in _expand(members, what)])
        )
    fig = curves_figure(curves, grouped, hlines, title)
    try:
        out_path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"--out {str(out)!r}: cannot create its directory ({exc})") from None
    FigureCanvasAgg(fig)
    fig.savefig(out_path, dpi=110)
    return out_path


# ------------------------------------------------------------------------- CLI
def _parse_group(text: str) -> tuple[str, list[str]]:
    """``--group LABEL=RUN,RUN,...`` as ``(label, runs)``."""
    label, sep, rest = text.partition("=")
    members = [m.strip() for m in rest.split(",") if m.strip()]
    if not sep or not label.strip() or not members:
        raise ValueError(f"--group {text!r}: expected LABEL=RUN,RUN,... (globs allowed)")
    return label.strip(), members


_EPILOG = (
    "Panels: mean V and team accuracy against robot steps and wall-clock hours (column "
    f"{WALL_TIME_COLUMN}). Robot steps: timesteps in shared mode, 3 x timesteps in central "
    "mode (read from config.json or policy_meta.json beside the CSV). Groups: mean and min-max "
    "band, interpolated on the union of the runs' step grids within the range all cover."
)
_GROUP_HELP = (
    "runs of one recipe (e.g. seeds) as a mean line and min-max band; a RUN may be a quoted "
    "glob ('runs/prior_s*'); repeatable"
)
_HLINE_HELP = (
    "a reference line: NAME=VALUE on every panel, or per metric NAME=V:VALUE,acc:VALUE (keys "
    "V/mean_V, acc/team_accuracy; one alone is allowed); repeatable. E.g. --hline "
    "heuristic=V:0.619,acc:0.934"
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m agents.curves", description=__doc__.splitlines()[0], epilog=_EPILOG
    )
    add = parser.add_argument
    add("runs", nargs="*", metavar="RUN", help="a run directory holding eval_log.csv, or a CSV")
    add("--out", required=True, metavar="FIG.png", help="the image to write")
    add("--label", action="extend", nargs="+", metavar="NAME", help="one legend label per RUN")
    add("--group", action="append", default=[], metavar="LABEL=RUN,RUN,...", help=_GROUP_HELP)
    add("--hline", action="append", default=[], metavar="NAME=VALUE", help=_HLINE_HELP)
    add("--title", help="the figure title (default: Learning curves)")
    return parser


def main(argv: Sequence[str] | None = None) -> Path:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        groups: dict[str, list[str]] = {}
        hlines: dict[str, object] = {}
        for flag, texts, parse, table in (
            ("--group", args.group, _parse_group, groups),
            ("--hline", args.hline, parse_hline, hlines),
        ):
            for text in texts:
                name, value = parse(text)
                if name in table:
                    raise ValueError(f"{flag} {text!r}: the name {name!r} is used twice")
                table[name] = value
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            options = {"labels": args.label, "groups": groups, "hlines": hlines}
            path = plot_curves(args.runs, args.out, title=args.title, **options)
    except ValueError as exc:
        parser.error(str(exc))
    for warning in caught:
        print(f"warning: {warning.message}", file=sys.stderr)
    print(f"wrote {path}")
    return path


__all__ = [
    "HLINE_KEYS",
    "METRICS",
    "WALL_TIME_COLUMN",
    "Curve",
    "GroupCurve",
    "build_parser",
    "curves_figure",
    "group_curves",
    "hline_values",
    "main",
    "parse_hline",
    "plot_curves",
    "read_curve",
    "robot_steps_per_timestep",
    "run_mode",
    "series_style",
]

if __name__ == "__main__":
    main()
