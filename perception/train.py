"""Train the per-feature SVMs on crops rendered from the simulator.

Usage::

    python -m perception.train [--seed 0] [--scenes 300] [--views 20] [--out perception/models]
                               [--scenario hard] [--set NAME=VALUE ...]

Renders the training set (scene seeds ``TRAIN_SCENE_BASE + i``) in the scene of
``--scenario`` with the ``--set`` overrides (``envs.EnvConfig`` fields, as the env takes
them; e.g. ``--set target_colour_rgb=0.1,0.3,0.85`` for a blue target car), trains one
linear SVM on HOG and one on the H-S histogram, calibrates them, reports accuracy on
held-out scenes (seeds ``VALIDATION_SCENE_BASE + i``, never used for training), and writes
``hog.npz`` and ``hs.npz``. The same seed, sizes and settings give the same files.

The models record their target (``perception.target.TargetSpec``: the target's colour,
the image size, and these arguments as JSON in ``trained_with``), and the H-S histograms
and the proposals are centred on the target's hue (``perception.features``). Models for a
target or image size other than the default's are refused in the shipped models'
directory: ``--out`` names a directory of your own, which the env then takes as
``model_dir`` (``agents.evaluate --model-dir``). The scene must have look-alikes of every
kind (the calibration needs them): ``hard`` or ``lookalikes``, or another random-layout
preset with ``--set`` counts.

Each SVM learns what its feature can see: HOG separates the target's shape (the target, its
same-shape twins and near twins) from other shapes; H-S separates the target's colour (the
target and its same-colour twins) from other colours. Each is then calibrated (Platt, on the
target and look-alike crops of the last quarter of the training scenes) as evidence *for
the target*, at equal priors:
a car-shaped look-alike gets a mildly positive HOG score and a strongly negative H-S score,
so the equal-weight sum of the two (eq. 1) vetoes every look-alike that one feature can
recognise. Training the HOG SVM directly on "target vs all" would ask it to separate shape
twins it cannot see apart, and its direction would be a poor shape detector.

This command (like ``perception.evaluate``) is the one place where perception meets the
simulator: it imports ``envs`` to render data. The library modules of ``perception`` never do.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from perception.classifier import calibrate, fit_kernel_svm, fit_linear_svm
from perception.models import DEFAULT_MODEL_DIR
from perception.target import TargetSpec
from perception.threads import set_blas_threads

TRAIN_SCENE_BASE = 10_000
# Training scenes split: the first FIT_FRACTION fit the SVMs, the rest calibrate them.
FIT_FRACTION = 0.75
# What each feature's SVM learns to recognise (its direction); its score is then calibrated
# as evidence for the target (see ``perception.classifier.calibrate``).
SAME_SHAPE_KINDS = ("target", "shape_twin", "near_twin")  # HOG: "has the target's shape"
SAME_COLOUR_KINDS = ("target", "colour_twin")  # H-S: "has the target's colour"
CALIBRATION_KINDS = ("target", "shape_twin", "colour_twin", "near_twin")
# Both scores are calibrated on margins capped at the SVM's unit margin (the edge of its
# margin band): beyond it a crop is surely of the target's shape (HOG) or colour (H-S), but
# the look-alikes share that, so it is no further evidence for the target
# (``LinearScoreModel.margin_cap``). Measured on held-out crops: fused accuracy 0.953 ->
# 0.962 (evaluator), 0.953 -> 0.967 (validation), with the target's own accuracy up too.
MARGIN_CAP = 1.0
VALIDATION_SCENE_BASE = 50_000
# The arguments recorded in the models' ``trained_with`` (with the scenario and settings).
TRAINED_WITH = ("seed", "scenes", "views", "validation_scenes", "C", "landmarks")
# Evaluation scenes (perception.evaluate, agents.evaluate defaults) start at 900_000.


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    from envs.config import add_settings_flag, parse_settings
    from envs.scenarios import SCENARIOS, make_config

    parser = argparse.ArgumentParser(
        prog="python -m perception.train",
        description="Train the HOG and H-S SVMs on rendered crops of a scene.",
    )
    parser.add_argument(
        "--scenario",
        default="hard",
        choices=SCENARIOS,
        help="the preset whose scenes are rendered (default: %(default)s)",
    )
    add_settings_flag(
        parser,
        "an envs.EnvConfig field of the scenes, e.g. target_colour_rgb=0.1,0.3,0.85 "
        "(VALUE read as JSON; comma-separated numbers: a tuple); repeatable",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of views, lights and folds")
    parser.add_argument("--scenes", type=int, default=300, help="training scenes (>= 2)")
    parser.add_argument("--views", type=int, default=20, help="camera views per scene (>= 1)")
    parser.add_argument("--validation-scenes", type=int, default=60, help="held-out scenes")
    parser.add_argument("--C", type=float, default=0.05, help="SVM regularisation (> 0)")
    parser.add_argument(
        "--landmarks", type=int, default=300, help="landmarks of the HOG SVM's RBF map (>= 10)"
    )
    parser.add_argument("--out", type=Path, default=DEFAULT_MODEL_DIR, help="output directory")
    args = parser.parse_args(argv)
    if args.scenes < 2:
        parser.error(f"--scenes must be >= 2, got {args.scenes}")
    if args.views < 1:
        parser.error(f"--views must be >= 1, got {args.views}")
    if args.validation_scenes < 1:
        parser.error(f"--validation-scenes must be >= 1, got {args.validation_scenes}")
    if args.landmarks < 10:
        parser.error(f"--landmarks must be >= 10, got {args.landmarks}")
    if not 0 < args.C < float("inf"):
        parser.error(f"--C must be a finite number > 0, got {args.C}")
    if args.seed < 0:
        parser.error(f"--seed must be >= 0, got {args.seed}")
    if args.out.exists() and not args.out.is_dir():
        parser.error(f"--out must be a directory, got the file {str(args.out)!r}")
    try:
        args.settings = parse_settings(args.set, "--set")
        cfg = make_config(args.scenario, **args.settings)
    except ValueError as exc:
        parser.error(str(exc))
    twins = {k: getattr(cfg, k) for k in ("num_shape_twins", "num_colour_twins", "num_near_twins")}
    if cfg.layout != "random" or min(twins.values()) < 1:
        parser.error(
            f"--scenario {args.scenario} has no random scenes with look-alikes of every kind "
            f"(layout {cfg.layout!r}, {twins}); perception is trained against them: use "
            "--scenario hard (or lookalikes), with --set for the target"
        )
    if cfg.target_choices:
        parser.error(
            "--set target_choices: models are trained for one target; train each colour "
            "with --set target_colour_rgb=R,G,B and its own --out"
        )
    args.target = TargetSpec(
        cfg.target_colour_rgb,
        (cfg.image_width, cfg.image_height),
        json.dumps(
            {
                "scenario": args.scenario,
                "settings": args.settings,
                **{k: getattr(args, k) for k in TRAINED_WITH},
            },
            sort_keys=True,
        ),
    )
    default = TargetSpec()
    if args.target.differences(default.rgb, default.image_size) and (
        args.out.resolve() == DEFAULT_MODEL_DIR.resolve()
    ):
        parser.error(
            f"--out {str(args.out)!r} is the shipped models' directory, which holds the "
            f"default target's models (target_colour_rgb={default.rgb}, "
            f"{default.image_size[0]} x {default.image_size[1]} images); write the models of "
            f"target_colour_rgb={args.target.rgb} on {args.target.image_size[0]} x "
            f"{args.target.image_size[1]} images to a directory of your own: --out DIR"
        )
    return args


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    from envs.crops import KINDS, render_crops  # simulator side; see the module docstring

    # One BLAS thread: a threaded BLAS sums the SVMs' products in another order, so the
    # model files would depend on the machine's core count (1e-6 apart), not on the seed.
    set_blas_threads(1)
    t0 = time.perf_counter()
    scene = {"scenario": args.scenario, "settings": args.settings}
    n_fit = min(args.scenes - 1, max(1, int(round(args.scenes * FIT_FRACTION))))
    fit = render_crops(
        [TRAIN_SCENE_BASE + i for i in range(n_fit)], args.views, seed=args.seed, **scene
    )
    cal = render_crops(
        [TRAIN_SCENE_BASE + i for i in range(n_fit, args.scenes)],
        args.views,
        seed=args.seed + 1,
        **scene,
    )
    val = render_crops(
        [VALIDATION_SCENE_BASE + i for i in range(args.validation_scenes)],
        args.views,
        seed=args.seed + 2,
        **scene,
    )
    t_render = time.perf_counter() - t0
    print(
        f"rendered {len(fit)} fitting, {len(cal)} calibration crops (of {args.scenes} "
        f"training scenes) and {len(val)} held-out crops in {t_render:.1f} s",
        file=sys.stderr,
    )
    t1 = time.perf_counter()
    car_shaped = [KINDS.index(k) for k in SAME_SHAPE_KINDS]
    target_coloured = [KINDS.index(k) for k in SAME_COLOUR_KINDS]
    # HOG: a linear SVM on an RBF (Nystroem) map; a plain linear HOG SVM separates the
    # target's shape from same-colour twins clearly worse (held-out ROC AUC 0.94 vs 0.98).
    hog = fit_kernel_svm(
        fit.hog,
        np.isin(fit.kind, car_shaped),
        seed=args.seed,
        C=args.C,
        feature="hog",
        n_landmarks=args.landmarks,
        target=args.target,
    )
    hs = fit_linear_svm(
        fit.hs,
        np.isin(fit.kind, target_coloured),
        seed=args.seed,
        C=args.C * 20,
        feature="hs",
        target=args.target,
    )
    # Calibrate on the population the fused vote must tell apart: the target and its
    # look-alikes. Easy negatives (occluders, robots, background) would make the target's
    # colour or shape look rarer among negatives than it is among the look-alikes, inflate
    # the positive evidence of each feature and let one feature's "yes" outvote the other
    # feature's "no" (measured: fused held-out accuracy 0.92 with every crop, 0.95 with
    # look-alikes only).
    hard = np.isin(cal.kind, [KINDS.index(k) for k in CALIBRATION_KINDS])
    hog = calibrate(hog, cal.hog[hard], cal.label[hard], margin_cap=MARGIN_CAP)
    hs = calibrate(hs, cal.hs[hard], cal.label[hard], margin_cap=MARGIN_CAP)
    t_train = time.perf_counter() - t1
    args.out.mkdir(parents=True, exist_ok=True)
    hog.save(args.out / "hog.npz")
    hs.save(args.out / "hs.npz")

    d_hog, d_hs = hog.score(val.hog), hs.score(val.hs)
    truth = val.label == 1
    report = {
        "target_colour_rgb": list(args.target.rgb),
        "image_size": list(args.target.image_size),
        "out": str(args.out),
        "fit_crops": len(fit),
        "calibration_crops": len(cal),
        "validation_crops": len(val),
        "hog_accuracy": float(np.mean((d_hog >= 0) == truth)),
        "hs_accuracy": float(np.mean((d_hs >= 0) == truth)),
        "fused_accuracy": float(np.mean((d_hog + d_hs >= 0) == truth)),
        "render_s": t_render,
        "train_s": t_train,
        "wall_s": time.perf_counter() - t0,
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
                "fused": float(np.mean((d_hog[sel] + d_hs[sel] >= 0) == truth[sel])),
            }
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
