"""Figures of one episode's trace, after the paper's Figs. 4 and 5.

Uses matplotlib's object-oriented API with the Agg canvas (no pyplot, no display, no global
backend switch), so it works headless and does not disturb a caller's matplotlib state.
The input is the trace dict written by ``python -m agents.evaluate --trace``.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

# The paper's colours: robots No. 1-3 red, blue, green (Fig. 4); HOG red, H-S blue (Fig. 5).
ROBOT_COLOURS = ("tab:red", "tab:blue", "tab:green")
FEATURE_COLOURS = {"hog": "tab:red", "hs": "tab:blue"}
FEATURE_LABELS = {"hog": "HOG", "hs": "H-S"}


def _frames(trace: Mapping[str, Any]) -> list[int]:
    return list(range(1, len(trace["V"]) + 1))


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110)
    return path


def _robot_label(j: int, agent: str) -> str:
    return f"{agent} (No. {j + 1})"


def plot_voting_weights(trace: Mapping[str, Any], path: str | Path) -> Path:
    """Fig. 4: every robot's effective voting weight (0 outside Omega) against the frame."""
    fig = Figure(figsize=(7.0, 3.6), layout="constrained")
    ax = fig.add_subplot()
    frames = _frames(trace)
    for j, agent in enumerate(trace["agents"]):
        ax.plot(
            frames,
            trace["voting_weights"][agent],
            color=ROBOT_COLOURS[j % 3],
            label=_robot_label(j, agent),
        )
    ax.set_xlabel("frame")
    ax.set_ylabel("voting weight $w_j$ (0 outside $\\Omega$)")
    ax.set_title("Voting weights of the robots")
    ax.set_xlim(1, max(frames[-1], 2))
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return _save(fig, Path(path))


def plot_feature_weights(trace: Mapping[str, Any], path: str | Path) -> Path:
    """Fig. 5: one panel per robot, its HOG (red) and H-S (blue) measuring weights."""
    agents = list(trace["agents"])
    fig = Figure(figsize=(7.0, 2.4 * len(agents)), layout="constrained")
    axes = fig.subplots(len(agents), 1, sharex=True, squeeze=False)[:, 0]
    frames = _frames(trace)
    for j, (ax, agent) in enumerate(zip(axes, agents, strict=True)):
        for feature, values in trace["feature_weights"][agent].items():
            ax.plot(
                frames,
                values,
                color=FEATURE_COLOURS.get(feature),
                label=FEATURE_LABELS.get(feature, feature),
            )
        ax.set_ylabel("$\\lambda_{j,k}$")
        ax.set_title(
            f"({'abc'[j] if j < 3 else j}) {_robot_label(j, agent)}", loc="left", fontsize="medium"
        )
        ax.set_ylim(bottom=0.0)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("frame")
    axes[-1].set_xlim(1, max(frames[-1], 2))
    return _save(fig, Path(path))


def plot_confidence(trace: Mapping[str, Any], path: str | Path) -> Path:
    """The team's voting confidence V against the frame, with the threshold sigma."""
    fig = Figure(figsize=(7.0, 3.2), layout="constrained")
    ax = fig.add_subplot()
    frames = _frames(trace)
    ax.plot(frames, trace["V"], color="black", label="V (eq. 2)")
    sigma = trace.get("sigma")
    if sigma is not None:
        ax.axhline(sigma, color="tab:orange", linestyle="--", label=f"$\\sigma$ = {sigma:g}")
    flags = trace.get("flag")
    if flags:
        # Shade the tracking frames over the whole height (x in data, y in axes units).
        ax.fill_between(
            frames,
            0,
            1,
            where=[f == 1 for f in flags],
            step="mid",
            transform=ax.get_xaxis_transform(),
            color="tab:green",
            alpha=0.12,
            label="flag = 1 (tracking)",
        )
    ax.set_xlabel("frame")
    ax.set_ylabel("V")
    ax.set_title("Team voting confidence")
    ax.set_xlim(1, max(frames[-1], 2))
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return _save(fig, Path(path))


def write_plots(trace: Mapping[str, Any], out_dir: str | Path) -> dict[str, Path]:
    """Write ``voting_weights.png``, ``feature_weights.png`` and ``confidence.png``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return {
        "voting_weights": plot_voting_weights(trace, out / "voting_weights.png"),
        "feature_weights": plot_feature_weights(trace, out / "feature_weights.png"),
        "confidence": plot_confidence(trace, out / "confidence.png"),
    }


__all__ = ["plot_confidence", "plot_feature_weights", "plot_voting_weights", "write_plots"]
