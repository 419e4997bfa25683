"""The installed versions of the libraries that move a seeded run's figures.

Seeded runs repeat bit for bit on one install, not across installs: the renderer, OpenCV's
HOG and KCF, scikit-learn's SVMs and the learning stack each can move them. Every output
that carries figures records these beside them (``agents.train``'s ``config.json``,
``agents.evaluate --json``, ``perception.evaluate --json``, the benchmarks' ``--json``), so
two figures can be told apart by install.
"""

from __future__ import annotations

import platform
from collections.abc import Mapping, Sequence
from typing import Any

VERSIONED = (
    "numpy",
    "torch",
    "stable-baselines3",
    "gymnasium",
    "pettingzoo",
    "pybullet",
    "opencv-python-headless",
    "scikit-learn",
    "scipy",
)
"""The distributions recorded: the learning stack and the simulation and perception stack
(renderer, HOG/KCF, SVMs)."""


def library_versions(names: Sequence[str] = VERSIONED) -> dict[str, str]:
    """``{"python": ..., name: version}`` of the installed distributions ``names`` (their
    package metadata: ``opencv-python-headless`` 4.14.0.94 where ``cv2.__version__`` says
    4.14.0; ``"not installed"`` for one that is not, as an ``opencv-python`` wheel in place
    of the headless one)."""
    from importlib.metadata import PackageNotFoundError, version

    def installed(name: str) -> str:
        try:
            return version(name)
        except PackageNotFoundError:
            return "not installed"

    return {"python": platform.python_version(), **{name: installed(name) for name in names}}


def with_versions(data: Mapping[str, Any], *more_versioned: str) -> dict[str, Any]:
    """``data`` with ``versions``: those of :data:`VERSIONED` and ``more_versioned`` (as
    ``"ray"`` for an output of a Ray run), the form every ``--json`` output is written in."""
    return {**data, "versions": library_versions((*VERSIONED, *more_versioned))}


__all__ = ["VERSIONED", "library_versions", "with_versions"]
