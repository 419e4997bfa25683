"""Labelled crops rendered from the simulator, for training and evaluating perception.

This is where ground truth (segmentation masks) meets perception, and it is kept here, on
the simulator side: perception's library code never sees a mask. Each sample is a box in a
rendered camera frame with its features (HOG, H-S) and a label from the mask:

- candidate boxes come from the image-only proposal stage (what perception will see at run
  time) and, for variety, from the mask boxes of every visible object, jittered;
- label 1 (target) when the box overlaps the target's mask box with IoU >= 0.5, label 0 when
  it overlaps it with IoU < 0.2 (ambiguous boxes in between are dropped);
- ``kind`` of a negative: the kind of the object its box overlaps most (shape_twin,
  colour_twin, near_twin, occluder, robot) or ``background``.

Views are drawn at random around the target and around look-alikes (distance, bearing,
heading offset), each under a freshly drawn light, in scenes of the ``hard`` preset (or of
any preset and ``EnvConfig`` settings, e.g. another target colour). The proposals and the
H-S histograms are centred on the scene's target hue, as the env's perception centres them
on its models' target.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from envs.config import EnvConfig
from envs.geometry import circle_collides
from envs.layout import OCCLUDER_KINDS, random_layout, sample_light
from envs.scenarios import make_config
from envs.world import NUM_ROBOTS, World
from perception.features import extract_features, hs_hue_offset
from perception.metrics import box_iou
from perception.proposals import ProposalConfig, ProposalExtractor
from perception.target import hue_anchor

KINDS = ("target", "shape_twin", "colour_twin", "near_twin", "occluder", "robot", "background")
MIN_TARGET_BOX_PX = (8, 6)  # (w, h): smaller targets are not classified


@dataclass(frozen=True)
class CropSet:
    """Features and labels of rendered crops (one row per crop)."""

    hog: np.ndarray
    hs: np.ndarray
    label: np.ndarray  # 1 target, 0 not
    kind: np.ndarray  # index into KINDS
    scene: np.ndarray  # scene seed
    height_px: np.ndarray  # box height in pixels

    def __len__(self) -> int:
        return len(self.label)


def mask_boxes(seg: np.ndarray, ids: list[int]) -> dict[int, tuple[int, int, int, int]]:
    """Bounding boxes (x, y, w, h) of the mask pixels of each body id present."""
    out = {}
    for bid in ids:
        ys, xs = np.nonzero(seg == bid)
        if len(xs):
            out[bid] = (
                int(xs.min()),
                int(ys.min()),
                int(xs.max() - xs.min() + 1),
                int(ys.max() - ys.min() + 1),
            )
    return out


def place_view(
    world: World,
    rng: np.random.Generator,
    aim_index: int,
    distance_range_m: tuple[float, float] = (0.6, 4.5),
) -> bool:
    """Move robot_0 to a random free pose looking roughly at object ``aim_index``."""
    cfg = world.cfg
    ox, oy, _ = world.object_poses[aim_index]
    hx, hy = cfg.arena_x_m / 2 - 0.3, cfg.arena_y_m / 2 - 0.3
    others = np.vstack([world.object_circles(), world.robot_circles(skip=0)])
    for _ in range(50):
        d = rng.uniform(*distance_range_m)
        phi = rng.uniform(-np.pi, np.pi)
        x, y = ox + d * np.cos(phi), oy + d * np.sin(phi)
        if not (-hx < x < hx and -hy < y < hy):
            continue
        if circle_collides(x, y, cfg.robot_radius_m, world.static, others):
            continue
        yaw = float(np.arctan2(oy - y, ox - x) + rng.uniform(-0.45, 0.45))
        world.set_robot_pose(0, x, y, yaw)
        return True
    return False


def render_crops(
    scene_seeds: list[int],
    views_per_scene: int,
    seed: int,
    scenario: str = "hard",
    proposals: ProposalExtractor | None = None,
    jitter_copies: int = 1,
    paint_floor: bool = False,
    settings: Mapping[str, Any] | None = None,
) -> CropSet:
    """Render views of the given scenes and return their labelled crops (``paint_floor``:
    ``EnvConfig.paint_floor`` of the scenario's config; ``settings``: further ``EnvConfig``
    overrides of the scenario, a ``paint_floor`` among them taking precedence).

    Every random choice comes from ``seed`` and the scene seeds, so the set is reproducible.
    """
    rng = np.random.default_rng(seed)
    cfg: EnvConfig = make_config(scenario, **{"paint_floor": paint_floor, **(settings or {})})
    anchor = hue_anchor(cfg.target_colour_rgb)
    proposals = proposals or ProposalExtractor(ProposalConfig(hue_centre=anchor))
    hue_offset = hs_hue_offset(anchor)
    world = World(cfg)
    hogs, hss, labels, kinds, scenes, heights = [], [], [], [], [], []
    try:
        for scene in scene_seeds:
            layout = random_layout(cfg, np.random.default_rng(int(scene)), NUM_ROBOTS)
            world.build(layout)
            objects = layout.objects
            kind_of = {
                bid: ("occluder" if o.kind in OCCLUDER_KINDS else o.kind)
                for bid, o in zip(world.body_ids, objects, strict=True)
            }
            kind_of.update({rid: "robot" for rid in world.robot_ids})
            lookalikes = [i for i, o in enumerate(objects) if o.kind in KINDS[1:4]]
            for _ in range(views_per_scene):
                # Let the moving objects move so poses vary within a scene.
                for _ in range(int(rng.integers(0, 15))):
                    world.advance_objects()
                aim = 0 if (not lookalikes or rng.random() < 0.6) else int(rng.choice(lookalikes))
                if not place_view(world, rng, aim):
                    continue
                light = sample_light(cfg, rng)
                rgb, seg = world.render_view(world.camera_pose(0), light)
                gt = mask_boxes(seg, list(kind_of))
                cand = [proposals(rgb)]
                for box in gt.values():
                    for _ in range(jitter_copies):
                        bw, bh = box[2], box[3]
                        j = rng.uniform(-0.12, 0.12, 4) * (bw, bh, bw, bh)
                        cand.append(
                            np.array([[box[0] + j[0], box[1] + j[1], bw + j[2], bh + j[3]]])
                        )
                boxes = np.vstack(cand)
                boxes[:, 2:] = np.maximum(boxes[:, 2:], 2.0)
                inside = (
                    (boxes[:, 0] + boxes[:, 2] > 0)
                    & (boxes[:, 1] + boxes[:, 3] > 0)
                    & (boxes[:, 0] < cfg.image_width)
                    & (boxes[:, 1] < cfg.image_height)
                )
                boxes = boxes[inside]
                if not len(boxes):
                    continue
                target_box = gt.get(world.body_ids[0])
                big_enough = (
                    target_box is not None
                    and target_box[2] >= MIN_TARGET_BOX_PX[0]
                    and target_box[3] >= MIN_TARGET_BOX_PX[1]
                )
                t_iou = box_iou(boxes, target_box) if target_box else np.zeros(len(boxes))
                lab = np.full(len(boxes), -1)
                lab[t_iou < 0.2] = 0
                if big_enough:
                    lab[t_iou >= 0.5] = 1
                keep = lab >= 0
                if not keep.any():
                    continue
                boxes, lab = boxes[keep], lab[keep]
                kind = np.full(len(boxes), KINDS.index("background"))
                kind[lab == 1] = 0
                others = [(bid, b) for bid, b in gt.items() if bid != world.body_ids[0]]
                for i in np.nonzero(lab == 0)[0]:
                    best, best_iou = None, 0.2
                    for bid, b in others:
                        v = box_iou(boxes[i : i + 1], b)[0]
                        if v > best_iou:
                            best, best_iou = bid, v
                    if best is not None:
                        kind[i] = KINDS.index(kind_of[best])
                hog, hs = extract_features(rgb, boxes, hue_offset=hue_offset)
                hogs.append(hog)
                hss.append(hs)
                labels.append(lab)
                kinds.append(kind)
                scenes.append(np.full(len(boxes), scene))
                heights.append(boxes[:, 3].copy())
    finally:
        world.close()
    return CropSet(
        np.vstack(hogs),
        np.vstack(hss),
        np.concatenate(labels),
        np.concatenate(kinds),
        np.concatenate(scenes),
        np.concatenate(heights),
    )
