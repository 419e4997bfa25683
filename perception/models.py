"""The shipped default models and their loading (``.npz``, never pickle)."""

from __future__ import annotations

import functools
from pathlib import Path

from perception.classifier import LinearScoreModel
from perception.features import HOG_DIM, HS_DIM

DEFAULT_MODEL_DIR = Path(__file__).resolve().parent / "models"


@functools.lru_cache(maxsize=8)
def load_models(model_dir: str | Path | None = None) -> tuple[LinearScoreModel, LinearScoreModel]:
    """Load ``hog.npz`` and ``hs.npz`` from ``model_dir`` (default: the shipped models).

    Each file is validated on load (``LinearScoreModel.load``): a missing, truncated or
    mismatched file raises an error that names the file and the problem. Models are
    immutable, so loaded ones are cached and shared between envs.
    """
    directory = Path(model_dir) if model_dir is not None else DEFAULT_MODEL_DIR
    hog = LinearScoreModel.load(directory / "hog.npz", feature="hog", dim=HOG_DIM)
    hs = LinearScoreModel.load(directory / "hs.npz", feature="hs", dim=HS_DIM)
    return hog, hs
