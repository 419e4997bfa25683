"""Train the per-feature SVMs on crops rendered from the simulator.

Usage::

    python -m perception.train [--seed 0] [--scenes 300] [--views 10] [--out perception/models]

Renders the training set (scene seeds ``TRAIN_SCENE_BASE + i``), trains one calibrated
linear SVM on HOG and one on the H-S histogram, reports accuracy on held-out scenes (seeds
``VALIDATION_SCENE_BASE + i``, never used for training), and writes ``hog.npz`` and
``hs.npz``. The same seed and sizes give the same files.

This command (like ``perception.evaluate``) is the one place where perception meets the
simulator: it imports ``envs`` to render data. The library modules of ``perception`` never do.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from perception.classifier import LinearScoreModel, train_linear_svm
from perception.models import DEFAULT_MODEL_DIR

TRAIN_SCENE_BASE = 10_000
VALIDATION_SCENE_BASE = 50_000
# Evaluation scenes (perception.evaluate, agents.evaluate defaults) start at 900_000.


def balanced(model: LinearScoreModel, labels: np.ndarray) -> LinearScoreModel:
    """Re-calibrate a model from the training prior to equal priors.

    Platt's sigmoid estimates P(target | feature) at the training set's class balance. A
    feature that cannot tell the target from one kind of look-alike (HOG and a same-shape
    twin) then scores the target as negative merely because such look-alikes outnumber it.
    Removing the prior's log-odds, ``b' = b - log(n_pos / n_neg)``, turns the score into
    ``2 p - 1`` with ``p = L / (1 + L)``, ``L`` the feature's likelihood ratio: its sign says
    whether the feature's evidence favours the target, and the sum over features (eq. 1)
    behaves like a sum of evidence (naive Bayes), so each feature vetoes the look-alikes it
    can recognise.
    """
    n_pos = float(np.sum(labels == 1))
    n_neg = float(np.sum(labels != 1))
    return dataclasses.replace(model, platt_b=model.platt_b - float(np.log(n_pos / n_neg)))


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m perception.train",
        description="Train the HOG and H-S SVMs on rendered crops.",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of views, lights and folds")
    parser.add_argument("--scenes", type=int, default=300, help="training scenes (>= 2)")
    parser.add_argument("--views", type=int, default=10, help="camera views per scene (>= 1)")
    parser.add_argument("--validation-scenes", type=int, default=60, help="held-out scenes")
    parser.add_argument("--C", type=float, default=0.05, help="SVM regularisation (> 0)")
    parser.add_argument("--out", type=Path, default=DEFAULT_MODEL_DIR, help="output directory")
    args = parser.parse_args(argv)
    if args.scenes < 2:
        parser.error(f"--scenes must be >= 2, got {args.scenes}")
    if args.views < 1:
        parser.error(f"--views must be >= 1, got {args.views}")
    if args.validation_scenes < 1:
        parser.error(f"--validation-scenes must be >= 1, got {args.validation_scenes}")
    if not args.C > 0:
        parser.error(f"--C must be > 0, got {args.C}")
    return args


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    from envs.crops import KINDS, render_crops  # simulator side; see the module docstring

    t0 = time.perf_counter()
    train = render_crops(
        [TRAIN_SCENE_BASE + i for i in range(args.scenes)], args.views, seed=args.seed
    )
    val = render_crops(
        [VALIDATION_SCENE_BASE + i for i in range(args.validation_scenes)],
        args.views,
        seed=args.seed + 1,
    )
    t_render = time.perf_counter() - t0
    print(
        f"rendered {len(train)} training crops ({int(train.label.sum())} target) and "
        f"{len(val)} held-out crops in {t_render:.1f} s",
        file=sys.stderr,
    )
    t1 = time.perf_counter()
    hog = balanced(train_linear_svm(train.hog, train.label, seed=args.seed, C=args.C,
                                    feature="hog"), train.label)
    hs = balanced(train_linear_svm(train.hs, train.label, seed=args.seed, C=args.C * 20,
                                   feature="hs"), train.label)
    t_train = time.perf_counter() - t1
    args.out.mkdir(parents=True, exist_ok=True)
    hog.save(args.out / "hog.npz")
    hs.save(args.out / "hs.npz")

    d_hog, d_hs = hog.score(val.hog), hs.score(val.hs)
    truth = val.label == 1
    report = {
        "train_crops": len(train),
        "validation_crops": len(val),
        "hog_accuracy": float(np.mean((d_hog >= 0) == truth)),
        "hs_accuracy": float(np.mean((d_hs >= 0) == truth)),
        "fused_accuracy": float(np.mean((d_hog + d_hs >= 0) == truth)),
        "render_s": t_render,
        "train_s": t_train,
        "per_kind": {},
    }
    for k, name in enumerate(KINDS):
        sel = val.kind == k
        if sel.any():
            report["per_kind"][name] = {
                "n": int(sel.sum()),
                "hog": float(np.mean((d_hog[sel] >= 0) == truth[sel])),
                "hs": float(np.mean((d_hs[sel] >= 0) == truth[sel])),
                "fused": float(np.mean((d_hog[sel] + d_hs[sel] >= 0) == truth[sel])),
            }
    for lo, hi in ((0, 10), (10, 20), (20, 1000)):
        sel = (val.height_px >= lo) & (val.height_px < hi)
        if sel.any():
            report["per_kind"][f"height_{lo}_{hi}px"] = {
                "n": int(sel.sum()),
                "hog": float(np.mean((d_hog[sel] >= 0) == truth[sel])),
                "hs": float(np.mean((d_hs[sel] >= 0) == truth[sel])),
                "fused": float(np.mean((d_hog[sel] + d_hs[sel] >= 0) == truth[sel]))}
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
