"""Named scenario presets and the staged layout of the paper's experiment (Section IV).

Presets are ``EnvConfig`` instances; ``make_config(name, **overrides)`` applies keyword
overrides on top (unknown keys are rejected).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from common.checks import check_choice
from envs.config import EnvConfig
from envs.geometry import Path, unicycle_step, wrap_angle
from envs.layout import (
    CAR_RADIUS_M,
    FIXED_LIGHT,
    Layout,
    Light,
    ObjectSpec,
    hue_shift,
    object_shape,
    shape_twin_colours,
)

_LOOKALIKES = dict(num_shape_twins=3, num_colour_twins=3, num_near_twins=2, num_moving_lookalikes=3)
_OCCLUDERS = dict(num_boxes=3, num_pillars=3, num_wall_segments=2)

PRESETS: dict[str, EnvConfig] = {
    "clear": EnvConfig(scenario="clear"),
    "lookalikes": EnvConfig(scenario="lookalikes", **_LOOKALIKES),
    "occlusion": EnvConfig(scenario="occlusion", **_OCCLUDERS),
    "illumination": EnvConfig(scenario="illumination", light_mode="per_camera"),
    "hard": EnvConfig(scenario="hard", light_mode="per_camera", **_LOOKALIKES, **_OCCLUDERS),
    "paper": EnvConfig(scenario="paper", layout="paper", max_cycles=100, target_speed_mps=0.3),
}
SCENARIOS = tuple(PRESETS)


def make_config(scenario: str = "hard", **overrides: Any) -> EnvConfig:
    """The preset ``scenario`` with ``overrides`` applied."""
    check_choice("scenario", scenario, SCENARIOS)
    return PRESETS[scenario].replace(**overrides)


# ------------------------------------------------------------------------- paper preset
# The story of the paper's Figs. 3-5, staged: robot_0 and robot_1 see the target from the
# first frame; robot_2 starts facing away and turns, first seeing the target around frame
# 21; a wall segment hides the target from robot_1 roughly from frame 40 to 60; from about
# frame 61 robot_1 sees it again. Robot numbering: the paper's robot k is robot_{k-1}.
PAPER_TARGET_START = (-2.2, 0.3)
PAPER_ROBOT_STARTS = ((-2.6, -2.2, 1.2), (-1.0, 1.7, -1.9), (1.6, -1.2, -0.97))
PAPER_WALL = (-0.81, 0.95, 0.28, 0.04, 0.0)  # (cx, cy, half_x, half_y, yaw)
PAPER_LIGHTS = (
    Light((0.5, -0.3, 0.8), (1.0, 1.0, 1.0), 0.6, 0.45, 0.1),
    Light((-0.4, 0.5, 0.75), (1.0, 0.93, 0.85), 0.55, 0.5, 0.15),
    Light((0.2, 0.6, 0.7), (0.9, 0.95, 1.0), 0.65, 0.4, 0.05),
)
PAPER_ROBOT2_TURN_FRAMES = 21


def _paper_target_path(cfg: EnvConfig) -> Path:
    x0, y0 = PAPER_TARGET_START
    xs = np.linspace(x0, x0 + 4.5, 60)
    ys = y0 + 0.15 * np.sin((xs - x0) / 4.5 * np.pi)
    return Path(np.stack([xs, ys], axis=1), closed=False)


def paper_layout(cfg: EnvConfig) -> Layout:
    """The fixed scene of the ``paper`` preset, with its robot motion script."""
    path = _paper_target_path(cfg)
    tx, ty, tyaw = path.pose(0.0)
    car = object_shape("target", 0, np.random.default_rng(0))
    objects = [
        ObjectSpec(
            "target",
            "target",
            "car",
            cfg.target_colour_rgb,
            car[1],
            tx,
            ty,
            tyaw,
            CAR_RADIUS_M,
            path,
            0.0,
            cfg.target_speed_mps,
        )
    ]
    objects.append(
        ObjectSpec(
            "shape_twin_0",
            "shape_twin",
            "car",
            shape_twin_colours(cfg)[0],
            car[1],
            -1.2,
            -0.9,
            0.4,
            CAR_RADIUS_M,
        )
    )
    objects.append(
        ObjectSpec(
            "near_twin_0",
            "near_twin",
            "car",
            hue_shift(cfg.target_colour_rgb, cfg.near_twin_hue_offset_deg),
            car[1],
            0.9,
            1.3,
            2.5,
            CAR_RADIUS_M,
        )
    )
    shape, size, radius = object_shape("colour_twin", 0, np.random.default_rng(0))
    objects.append(
        ObjectSpec(
            "colour_twin_0",
            "colour_twin",
            shape,
            cfg.target_colour_rgb,
            size,
            2.6,
            0.9,
            0.0,
            radius,
        )
    )
    cx, cy, hx, hy, yaw = PAPER_WALL
    objects.append(
        ObjectSpec(
            "wall_segment_0",
            "wall_segment",
            "box",
            (0.45, 0.38, 0.3),
            (hx, hy, 0.3),
            cx,
            cy,
            yaw,
            hx,
        )
    )
    script = paper_script(cfg, path)
    return Layout(tuple(objects), PAPER_ROBOT_STARTS, PAPER_LIGHTS, script)


def paper_script(cfg: EnvConfig, path: Path | None = None) -> np.ndarray:
    """The robots' fixed motion for the paper preset: (max_cycles, 3, 2) actions in [-1, 1].

    Computed once from the known target path (the script is a recording, not a policy):
    robot_0 drives slowly while turning to keep the target centred; robot_1 turns to follow
    it; robot_2 first turns at full rate toward it, then follows.
    """
    path = path or _paper_target_path(cfg)
    poses = np.array(PAPER_ROBOT_STARTS, dtype=np.float64)
    actions = np.zeros((cfg.max_cycles, 3, 2))
    speeds = (0.25, 0.0, 0.0)
    max_turn = cfg.max_turn_rate_radps * cfg.dt_s
    for t in range(cfg.max_cycles):
        tx, ty, _ = path.pose((t + 1) * cfg.target_speed_mps * cfg.dt_s)
        for j in range(3):
            x, y, yaw = poses[j]
            err = float(wrap_angle(np.arctan2(ty - y, tx - x) - yaw))
            if j == 2 and t < PAPER_ROBOT2_TURN_FRAMES:
                turn = 1.0
            else:
                turn = float(np.clip(0.8 * err / max_turn, -1.0, 1.0))
            actions[t, j] = (speeds[j], turn)
            poses[j] = unicycle_step(
                x, y, yaw, speeds[j] * cfg.max_speed_mps, turn * cfg.max_turn_rate_radps, cfg.dt_s
            )
    return actions


__all__ = ["PRESETS", "SCENARIOS", "make_config", "paper_layout", "paper_script", "FIXED_LIGHT"]
