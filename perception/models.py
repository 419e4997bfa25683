"""The shipped default models and their loading (``.npz``, never pickle)."""

from __future__ import annotations

import functools
from pathlib import Path

from perception.classifier import LinearScoreModel
from perception.features import HOG_DIM, HS_DIM

DEFAULT_MODEL_DIR = Path(__file__).resolve().parent / "models"
TARGET_MODEL_DIR = DEFAULT_MODEL_DIR / "targets"
"""Shipped models for other target colours, a directory each (``blue``, ``green``,
``magenta``: docs/TARGETS.md); pass one as ``model_dir`` with its ``target_colour_rgb``
(recorded in its files)."""


@functools.lru_cache(maxsize=8)
def load_models(model_dir: str | Path | None = None) -> tuple[LinearScoreModel, LinearScoreModel]:
    """Load ``hog.npz`` and ``hs.npz`` from ``model_dir`` (default: the shipped models).

    Each file is validated on load (``LinearScoreModel.load``): a missing, truncated or
    mismatched file raises an error that names the file and the problem, and the two must
    be trained for the same target (``LinearScoreModel.target``: colour and image size).
    Models are immutable, so loaded ones are cached and shared between envs.
    """
    directory = Path(model_dir) if model_dir is not None else DEFAULT_MODEL_DIR
    hog = LinearScoreModel.load(directory / "hog.npz", feature="hog", dim=HOG_DIM)
    hs = LinearScoreModel.load(directory / "hs.npz", feature="hs", dim=HS_DIM)
    if hog.target.differences(hs.target.rgb, hs.target.image_size):
        raise ValueError(
            f"the models in {str(directory)!r} were trained for different targets: hog.npz "
            f"for {hog.target.rgb} on {hog.target.image_size} images, hs.npz for "
            f"{hs.target.rgb} on {hs.target.image_size}; train both at once with "
            "python -m perception.train"
        )
    return hog, hs
