"""Evaluate perception on held-out scenes (seeds never used in training).

Usage::

    python -m perception.evaluate --json FILE [--scenes 40] [--views 10] [--sequences 12]
                                  [--frames 60] [--model-dir DIR] [--no-paint-floor]
                                  [--scenario hard] [--set NAME=VALUE ...]

``--model-dir`` (or ``--models``) evaluates the models of a directory (default: the shipped
ones) in scenes with ``--set`` (``envs.EnvConfig`` fields, e.g.
``target_colour_rgb=0.1,0.3,0.85``; applied to every scene below), in the classifier's and
the tracker's ``--scenario`` (default ``hard``). The models must be trained for the scenes'
target colour and image size, as the env requires (``envs.targets.check_models``; ``--set
allow_model_mismatch=true`` evaluates them anyway).

Writes (and prints) at least:

- ``hog_accuracy``, ``hs_accuracy``, ``fused_accuracy`` (sign of the equal-weight sum of the
  two signed scores) on labelled crops of held-out ``hard`` scenes, with a per-kind breakdown
  (``per_kind``): HOG cannot reject same-shape twins, H-S cannot reject same-colour twins;
- ``proposal_recall``: of the ground-truth target boxes where the target is at least half
  visible and at least ``MIN_TARGET_BOX_PX`` big, the fraction covered by a proposal with
  IoU >= 0.5 (random views of held-out scenes of every random preset; per preset too);
- ``kcf_success_auc`` and ``kcf_precision_20px`` (OTB protocol) on rendered sequences in
  ``hard`` scenes: a robot follows the moving target (driven from ground truth; this is the
  evaluator, not an agent), the light changes along the sequence, occluders pass; the tracker
  starts on the first ground-truth box; frames without a ground-truth box are skipped; this
  is the KCF tracker alone (``RobotPerception(reanchor_iou=None)``);
- ``tracked_success_auc`` and ``tracked_precision_20px``: the same sequences with the
  tracked box of the pipeline as the env runs it (re-anchored on proposals);
- ``perception_ms_per_frame`` (proposals + features + scores + KCF update, and
  re-anchoring, of one robot frame, as in the env) and ``render_ms_per_frame`` (one camera
  frame of the same scene), measured in the same loop, and their ratio.

The scenes have the floor painted into the frames (``EnvConfig.paint_floor``, the env's
default; the report's ``paint_floor``); ``--no-paint-floor`` renders it (TinyRenderer's exact
frames). The report functions take ``paint_floor``, None for the env's default.

Like ``perception.train`` this command imports the simulator to make data; the perception
library itself never does.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from common.versions import with_versions
from perception.metrics import box_iou, centre_error, precision_at, success_auc

EVAL_SCENE_BASE = 900_000


def _paint_floor(paint_floor: bool | None) -> bool:
    """``paint_floor``, or for None the env's default (``EnvConfig.paint_floor``)."""
    from envs.config import EnvConfig

    return EnvConfig.paint_floor if paint_floor is None else paint_floor


def _lerp_light(a, b, t: float):
    from envs.layout import Light

    mix = lambda u, v: tuple(float((1 - t) * x + t * y) for x, y in zip(u, v, strict=True))  # noqa: E731
    return Light(
        mix(a.direction, b.direction),
        mix(a.colour, b.colour),
        (1 - t) * a.ambient + t * b.ambient,
        (1 - t) * a.diffuse + t * b.diffuse,
        (1 - t) * a.specular + t * b.specular,
    )


def classifier_report(
    models,
    scenes: int,
    views: int,
    seed: int,
    paint_floor: bool | None = None,
    scenario: str = "hard",
    settings: dict | None = None,
) -> dict:
    from envs.crops import KINDS, render_crops

    crops = render_crops(
        [EVAL_SCENE_BASE + i for i in range(scenes)],
        views,
        seed=seed,
        scenario=scenario,
        paint_floor=_paint_floor(paint_floor),
        settings=settings,
    )
    hog, hs = models
    d_hog, d_hs = hog.score(crops.hog), hs.score(crops.hs)
    truth = crops.label == 1
    acc = lambda d, sel: float(np.mean((d[sel] >= 0) == truth[sel]))  # noqa: E731
    every = np.ones(len(truth), dtype=bool)
    report = {
        "crops": len(crops),
        "hog_accuracy": acc(d_hog, every),
        "hs_accuracy": acc(d_hs, every),
        "fused_accuracy": acc(d_hog + d_hs, every),
        "per_kind": {},
    }
    for k, name in enumerate(KINDS):
        sel = crops.kind == k
        if sel.any():
            report["per_kind"][name] = {
                "n": int(sel.sum()),
                "hog": acc(d_hog, sel),
                "hs": acc(d_hs, sel),
                "fused": acc(d_hog + d_hs, sel),
            }
    return report


def proposal_report(
    scenes: int,
    views: int,
    seed: int,
    paint_floor: bool | None = None,
    settings: dict | None = None,
    hue_centre: int = 0,
) -> dict:
    """Proposal recall in every random preset (with ``settings``), the proposal sectors
    centred on ``hue_centre`` (the models' target's hue anchor, as the env centres them)."""
    from envs.crops import MIN_TARGET_BOX_PX, mask_boxes, place_view
    from envs.layout import random_layout, sample_light
    from envs.scenarios import make_config
    from envs.world import NUM_ROBOTS, CameraFrame, World
    from perception.proposals import ProposalConfig, ProposalExtractor

    rng = np.random.default_rng(seed)
    proposals = ProposalExtractor(ProposalConfig(hue_centre=hue_centre))
    per_preset = {}
    for preset in ("clear", "lookalikes", "occlusion", "illumination", "hard"):
        cfg = make_config(preset, **{"paint_floor": _paint_floor(paint_floor), **(settings or {})})
        world = World(cfg)
        hits = total = 0
        for i in range(scenes):
            world.build(random_layout(cfg, np.random.default_rng(EVAL_SCENE_BASE + i), NUM_ROBOTS))
            for _ in range(views):
                if not place_view(world, rng, 0):
                    continue
                light = (
                    sample_light(cfg, rng) if cfg.light_mode != "fixed" else world.layout.lights[0]
                )
                pose = world.camera_pose(0)
                rgb, seg = world.render_view(pose, light)
                box = mask_boxes(seg, [world.body_ids[0]]).get(world.body_ids[0])
                if box is None or box[2] < MIN_TARGET_BOX_PX[0] or box[3] < MIN_TARGET_BOX_PX[1]:
                    continue
                if world.visible_fraction(0, CameraFrame(rgb, seg, pose)) < 0.5:
                    continue
                total += 1
                boxes = proposals(rgb)
                hits += bool(len(boxes) and box_iou(boxes, box).max() >= 0.5)
        world.close()
        per_preset[preset] = {"targets": total, "recall": hits / max(total, 1)}
    n = sum(v["targets"] for v in per_preset.values())
    recall = sum(v["recall"] * v["targets"] for v in per_preset.values()) / max(n, 1)
    return {
        "proposal_recall": recall,
        "proposal_targets": n,
        "proposal_recall_per_preset": per_preset,
    }


def _follow_command(world, standoff_m: float = 1.4) -> np.ndarray:
    """Ground-truth pursuit for robot 0 (evaluation only), others stay."""
    x, y, yaw = world.robot_poses[0]
    tx, ty, _ = world.object_poses[0]
    err = float(
        np.arctan2(
            np.sin(np.arctan2(ty - y, tx - x) - yaw), np.cos(np.arctan2(ty - y, tx - x) - yaw)
        )
    )
    dist = float(np.hypot(tx - x, ty - y))
    commands = np.zeros((3, 2))
    commands[0] = (np.clip(1.2 * (dist - standoff_m), -0.6, 0.8), np.clip(2.0 * err, -1, 1))
    return commands


def tracking_report(
    models,
    sequences: int,
    frames: int,
    seed: int,
    reanchor_iou: float | None = None,
    paint_floor: bool | None = None,
    scenario: str = "hard",
    settings: dict | None = None,
) -> dict:
    """OTB scores of the tracked box of ``RobotPerception`` on rendered sequences (motion,
    occlusion, light change), and the per-frame perception and render times. With
    ``reanchor_iou=None`` the tracked box is the KCF tracker's alone."""
    from envs.crops import mask_boxes, place_view
    from envs.layout import random_layout, sample_light
    from envs.scenarios import make_config
    from envs.world import NUM_ROBOTS, CameraFrame, World
    from perception.pipeline import RobotPerception

    rng = np.random.default_rng(seed)
    cfg = make_config(scenario, **{"paint_floor": _paint_floor(paint_floor), **(settings or {})})
    world = World(cfg)
    perception = RobotPerception(models, reanchor_iou=reanchor_iou)
    ious, errors, perc_ms, render_ms = [], [], [], []
    for s in range(sequences):
        world.build(
            random_layout(cfg, np.random.default_rng(EVAL_SCENE_BASE + 500 + s), NUM_ROBOTS)
        )
        target = world.body_ids[0]
        started = False
        for _ in range(20):  # a start view where the target is well visible
            place_view(world, rng, 0, distance_range_m=(1.0, 2.5))
            pose = world.camera_pose(0)
            rgb, seg = world.render_view(pose, world.layout.lights[0])
            box = mask_boxes(seg, [target]).get(target)
            if (
                box is not None
                and box[2] >= 10
                and box[3] >= 8
                and world.visible_fraction(0, CameraFrame(rgb, seg, pose)) > 0.8
            ):
                started = True
                break
        if not started:
            continue
        light_a, light_b = sample_light(cfg, rng), sample_light(cfg, rng)
        perception.reset()
        perception.start_tracking(rgb, np.asarray(box, dtype=np.float64))
        for f in range(1, frames):
            world.move_robots(_follow_command(world))
            world.advance_objects()
            light = _lerp_light(light_a, light_b, f / (frames - 1))
            t0 = time.perf_counter()
            rgb, seg = world.render_view(world.camera_pose(0), light)
            t1 = time.perf_counter()
            m = perception.measure(rgb)
            t2 = time.perf_counter()
            render_ms.append(1000 * (t1 - t0))
            perc_ms.append(1000 * (t2 - t1))
            gt = mask_boxes(seg, [target]).get(target)
            if gt is None:
                continue
            if m.tracked_index is None:  # the tracker's box left the image
                ious.append(0.0)
                errors.append(float("inf"))
                continue
            pred = m.boxes[m.tracked_index]
            ious.append(float(box_iou(pred[None, :], gt)[0]))
            errors.append(centre_error(pred, gt))
    world.close()
    return {
        "kcf_success_auc": success_auc(ious),
        "kcf_precision_20px": precision_at(errors),
        "kcf_frames": len(ious),
        "perception_ms_per_frame": float(np.mean(perc_ms)),
        "render_ms_per_frame": float(np.mean(render_ms)),
        "perception_to_render_ratio": float(np.mean(perc_ms) / np.mean(render_ms)),
    }


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    from envs.config import EnvConfig, add_settings_flag, parse_settings
    from envs.scenarios import SCENARIOS, make_config

    parser = argparse.ArgumentParser(
        prog="python -m perception.evaluate", description="Evaluate perception on held-out scenes."
    )
    parser.add_argument("--json", type=Path, required=True, help="output JSON file")
    parser.add_argument("--scenes", type=int, default=40)
    parser.add_argument("--views", type=int, default=10)
    parser.add_argument("--sequences", type=int, default=12)
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--model-dir",
        "--models",
        dest="models",
        type=Path,
        default=None,
        help="perception models directory (default: the shipped models)",
    )
    parser.add_argument(
        "--scenario",
        default="hard",
        choices=[s for s in SCENARIOS if s != "paper"],
        help="the scenes of the classifier and tracking reports (default: %(default)s)",
    )
    add_settings_flag(
        parser,
        "an envs.EnvConfig field of every evaluated scene, e.g. "
        "target_colour_rgb=0.1,0.3,0.85 (as perception.train --set); repeatable",
    )
    parser.add_argument(
        "--paint-floor",
        action=argparse.BooleanOptionalAction,
        default=EnvConfig.paint_floor,
        help="paint the floor into the frames of the scenes (EnvConfig.paint_floor); "
        "--no-paint-floor renders it: TinyRenderer's exact frames, those of the figures "
        "from before painting was the default (default: %(default)s)",
    )
    args = parser.parse_args(argv)
    for name in ("scenes", "views", "sequences"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    if args.frames < 2:
        parser.error(f"--frames must be >= 2, got {args.frames}")
    if args.seed < 0:
        parser.error(f"--seed must be >= 0, got {args.seed}")
    if args.models is not None and not args.models.is_dir():
        parser.error(
            f"--model-dir (--models) must be an existing model directory, got {str(args.models)!r}"
        )
    try:
        args.settings = parse_settings(args.set, "--set")
        args.config = make_config(args.scenario, **args.settings)
    except ValueError as exc:
        parser.error(str(exc))
    if "paint_floor" in args.settings:
        parser.error("--set paint_floor: use --paint-floor or --no-paint-floor")
    if args.config.target_choices:
        parser.error("--set target_choices: evaluate each colour with its own --model-dir")
    from envs.targets import check_models
    from perception.models import load_models

    try:
        args.loaded = load_models(args.models)
        model_dir = None if args.models is None else str(args.models)
        check_models(args.loaded, args.config.target_colour_rgb, args.config, model_dir)
    except (ValueError, FileNotFoundError) as exc:
        parser.error(str(exc))
    if not args.json.parent.exists():
        parser.error(f"--json: directory {str(args.json.parent)!r} does not exist")
    return args


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    from perception.pipeline import REANCHOR_IOU
    from perception.threads import set_blas_threads, set_opencv_threads

    set_blas_threads(1)  # as in the env: the timings are of single-threaded perception
    set_opencv_threads(1)
    models = args.loaded
    scene = {"scenario": args.scenario, "settings": args.settings}
    t0 = time.perf_counter()
    paint = args.paint_floor
    report = classifier_report(models, args.scenes, args.views, args.seed, paint, **scene)
    report.update(
        proposal_report(
            max(1, args.scenes // 4),
            args.views,
            args.seed + 1,
            paint,
            args.settings,
            models[1].target.hue_anchor,
        )
    )
    # The KCF tracker alone (its OTB scores), then the pipeline as the env runs it, with
    # re-anchoring on proposals (its OTB scores as tracked_*, and the timings).
    kcf = tracking_report(
        models, args.sequences, args.frames, args.seed + 2, paint_floor=paint, **scene
    )
    report.update({k: kcf[k] for k in ("kcf_success_auc", "kcf_precision_20px", "kcf_frames")})
    env_like = tracking_report(
        models,
        args.sequences,
        args.frames,
        args.seed + 2,
        reanchor_iou=REANCHOR_IOU,
        paint_floor=paint,
        **scene,
    )
    report.update(
        {
            "tracked_success_auc": env_like["kcf_success_auc"],
            "tracked_precision_20px": env_like["kcf_precision_20px"],
        }
    )
    report.update(
        {
            k: env_like[k]
            for k in (
                "perception_ms_per_frame",
                "render_ms_per_frame",
                "perception_to_render_ratio",
            )
        }
    )
    report["eval_seconds"] = time.perf_counter() - t0
    report["eval_scene_base"] = EVAL_SCENE_BASE
    report["paint_floor"] = paint
    report["model_dir"] = None if args.models is None else str(args.models)
    report["scenario"] = args.scenario
    report["settings"] = args.settings
    report = with_versions(report)
    args.json.write_text(json.dumps(report, indent=2))
    for key in (
        "hog_accuracy",
        "hs_accuracy",
        "fused_accuracy",
        "proposal_recall",
        "kcf_success_auc",
        "kcf_precision_20px",
        "tracked_success_auc",
        "tracked_precision_20px",
        "perception_ms_per_frame",
        "render_ms_per_frame",
        "perception_to_render_ratio",
    ):
        print(f"{key:>28}: {report[key]:.3f}")
    print("per kind (accuracy hog / hs / fused):", file=sys.stderr)
    for name, row in report["per_kind"].items():
        print(f"{name:>28}: {row['hog']:.3f} / {row['hs']:.3f} / {row['fused']:.3f} (n={row['n']})")
    return report


if __name__ == "__main__":
    main()
