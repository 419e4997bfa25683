"""Environment configuration: one frozen, validated dataclass.

Every field carries its unit in its name. Invalid values raise ``ValueError`` naming the
field, the bad value and what is allowed; unknown override keys are rejected, never ignored.
Scenario presets (``envs.scenarios``) are built from this class with keyword overrides.
"""

from __future__ import annotations

import colorsys
import dataclasses
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from common.checks import check_choice, check_number
from common.pairs import parse_pairs
from perception.target import DEFAULT_TARGET_RGB

REWARD_MODES = ("visibility", "confidence", "contribution")
LIGHT_MODES = ("fixed", "per_episode", "per_camera")
LAYOUTS = ("random", "paper")
FUSION_MODES = ("adaptive", "fixed", "single", "hog", "hs")
TARGET_MIN_SATURATION = 0.7
"""Least HSV saturation of a target colour (see ``_check_target_rgb``)."""
TARGET_MIN_VALUE = 0.5
"""Least HSV value (brightness) of a target colour."""
MAX_TARGET_CHOICES = 16


def _check_range(
    name: str, value: Any, low: float, high: float, *, integer: bool = False, low_open: bool = False
) -> None:
    """:func:`common.checks.check_number` without numpy scalars (configs go to JSON)."""
    check_number(name, value, low, high, integer=integer, low_open=low_open, numpy_scalars=False)


def _check_interval(name: str, value: Any, low: float, high: float) -> None:
    """A (min, max) pair with low <= min <= max <= high."""
    if (
        not isinstance(value, tuple)
        or len(value) != 2
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    ):
        raise ValueError(f"{name} must be a (min, max) tuple of numbers, got {value!r}")
    lo, hi = value
    if not (math.isfinite(lo) and math.isfinite(hi) and low <= lo <= hi <= high):
        raise ValueError(f"{name} must satisfy {low} <= min <= max <= {high}, got {value!r}")


def _check_rgb(name: str, value: Any) -> None:
    if (
        not isinstance(value, tuple)
        or len(value) != 3
        or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and 0.0 <= v <= 1.0
            for v in value
        )
    ):
        raise ValueError(f"{name} must be an (r, g, b) tuple with values in [0, 1], got {value!r}")


def _check_target_rgb(name: str, value: Any) -> None:
    """A target colour the proposal stage can find: ``perception.proposals`` keeps pixels
    of saturation >= 140/255 and value >= 40/255, and the lights lower both (specular
    highlights the saturation, shading the value), so the colour itself needs a margin."""
    _check_rgb(name, value)
    _, saturation, brightness = colorsys.rgb_to_hsv(*value)
    if saturation < TARGET_MIN_SATURATION or brightness < TARGET_MIN_VALUE:
        raise ValueError(
            f"{name} must be a saturated, bright colour (HSV saturation >= "
            f"{TARGET_MIN_SATURATION}, value >= {TARGET_MIN_VALUE}: the proposal stage finds "
            f"strongly coloured objects only), got {value!r} (saturation {saturation:.2f}, "
            f"value {brightness:.2f})"
        )


def _target_choices(value: Any) -> tuple[tuple[tuple[float, float, float], str | None], ...]:
    """``target_choices`` checked, with every list made a tuple (JSON gives lists)."""
    form = (
        "target_choices must be a sequence of (target_colour_rgb, model_dir) pairs, "
        "model_dir a directory path string or None (the shipped models)"
    )
    if isinstance(value, (str, bytes)) or not isinstance(value, (tuple, list)):
        raise ValueError(f"{form}, got {value!r}")
    if len(value) > MAX_TARGET_CHOICES:
        raise ValueError(
            f"target_choices holds at most {MAX_TARGET_CHOICES} pairs, got {len(value)}"
        )
    out = []
    for i, entry in enumerate(value):
        if not isinstance(entry, (tuple, list)) or len(entry) != 2:
            raise ValueError(f"{form}; entry {i} is {entry!r}")
        rgb, model_dir = entry
        rgb = tuple(rgb) if isinstance(rgb, (tuple, list)) else rgb
        _check_target_rgb(f"target_choices[{i}] colour", rgb)
        if model_dir is not None and (not isinstance(model_dir, str) or not model_dir):
            raise ValueError(f"{form}; entry {i} has model_dir {model_dir!r}")
        if any(rgb == seen for seen, _ in out):
            raise ValueError(f"target_choices has the colour {rgb!r} twice (entry {i})")
        out.append((rgb, model_dir))
    return tuple(out)


@dataclass(frozen=True)
class EnvConfig:
    """All parameters of the world, the robots, the cameras, perception wiring and the reward.

    Distances in metres, angles in degrees unless the name says ``rad``, time in seconds.
    """

    scenario: str = "custom"
    layout: str = "random"
    max_cycles: int = 200
    dt_s: float = 0.1

    # Arena (centred on the origin; walls on its border).
    arena_x_m: float = 8.0
    arena_y_m: float = 6.0
    wall_height_m: float = 0.6

    # Robots (unicycle kinematics).
    robot_radius_m: float = 0.15
    max_speed_mps: float = 0.6
    max_turn_rate_radps: float = 1.5
    # Proximity ring (off by default): range_beams rays round each robot, the first along
    # its heading, counter-clockwise; each reads the free distance from the robot's edge to
    # the first thing it can bump, up to range_max_m (a sonar or bumper ring; appended to
    # the observation, envs.observations).
    range_beams: int = 0
    range_max_m: float = 1.0
    # The team's track (off by default): the shared estimate followed no faster than the
    # target can move (envs.track), its range, bearing and gap to the estimate appended to
    # the observation after the ring (envs.observations.TRACK_FIELDS).
    track_fields: bool = False

    # Forward camera on each robot. fov_deg is the vertical field of view.
    image_width: int = 128
    image_height: int = 96
    fov_deg: float = 60.0
    near_m: float = 0.05
    far_m: float = 12.0
    camera_mount_height_m: float = 0.32
    camera_mount_forward_m: float = 0.2
    camera_pitch_deg: float = 8.0

    # Target car. Its colour is a scene setting: the look-alikes' colours derive from it
    # (envs.layout), and the perception models must be trained for it (model_dir).
    target_speed_mps: float = 0.25
    target_colour_rgb: tuple[float, float, float] = DEFAULT_TARGET_RGB

    # Look-alikes: same shape other colour, same colour other shape, same shape nearby hue.
    num_shape_twins: int = 0
    num_colour_twins: int = 0
    num_near_twins: int = 0
    num_moving_lookalikes: int = 0
    near_twin_hue_offset_deg: float = 22.0
    lookalike_speed_mps: float = 0.2

    # Occluders.
    num_boxes: int = 0
    num_pillars: int = 0
    num_wall_segments: int = 0

    # Light (TinyRenderer): fixed, drawn once per episode, or drawn per episode and camera.
    light_mode: str = "fixed"
    light_ambient_range: tuple[float, float] = (0.35, 0.85)
    light_diffuse_range: tuple[float, float] = (0.2, 0.9)
    light_specular_range: tuple[float, float] = (0.0, 0.6)
    light_tint_max: float = 0.6
    light_elevation_range_deg: tuple[float, float] = (20.0, 85.0)

    # Reward.
    reward_mode: str = "confidence"
    collision_penalty: float = 0.1
    false_lock_penalty: float = 0.5
    # Shaping (off by default): minus clearance_penalty * max(0, 1 - gap / margin) per
    # robot, gap its ground-truth distance to the nearest thing it can bump (envs.rewards).
    clearance_penalty: float = 0.0
    clearance_margin_m: float = 0.25

    # Perception models (None: the shipped default models, trained for the default red
    # target). The env refuses models trained for another target colour or image size
    # (envs.targets), unless allow_model_mismatch.
    model_dir: str | None = None
    allow_model_mismatch: bool = False
    # Appearance randomisation: (target_colour_rgb, model_dir) pairs; when given, every
    # reset draws one from the env's seeded generator, and the episode has that target
    # colour and perceives with that directory's models (target_colour_rgb and model_dir
    # must then stay at their defaults). Empty: the one target of the two fields above.
    target_choices: tuple[tuple[tuple[float, float, float], str | None], ...] = ()
    # BLAS threads of the process, set when the env is created (0: leave them as they are);
    # see perception/threads.py.
    blas_threads: int = 1
    # OpenCV threads of the process, likewise (0: leave them as they are).
    opencv_threads: int = 1

    # Fusion (Algorithm 1).
    fusion_mode: str = "adaptive"
    sigma: float = 0.2
    # Candidates of different robots within this distance are one world region; the
    # projection of a box 3 m away is uncertain by about 0.3 m per pixel.
    association_radius_m: float = 1.0
    gate_radius_m: float = 1.5
    # A failed tracking step searches the same frame at once (FusionConfig.research_on_loss;
    # False is the paper's Algorithm 1, which searches from the next frame).
    research_on_loss: bool = True
    # While tracking, a proposal on the tracked object (IoU >= 0.5 with the KCF box) that
    # scores at least 0.2 higher replaces the KCF box and restarts the tracker on it
    # (perception.pipeline.RobotPerception's reanchor_iou and reanchor_margin).
    reanchor_tracker: bool = True

    # Rendering: paint the floor into the frames instead of rendering it where that is
    # exact (envs.floor; about 45 % of TinyRenderer's time per frame in the hard scene).
    # The painted frames differ from rendered ones in about 0.2 pixels per frame; False
    # gives TinyRenderer's frames exactly (the floor before this became the default).
    paint_floor: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.scenario, str):
            raise ValueError(f"scenario must be a string, got {self.scenario!r}")
        check_choice("layout", self.layout, LAYOUTS)
        _check_range("max_cycles", self.max_cycles, 1, 1_000_000, integer=True)
        _check_range("dt_s", self.dt_s, 0.0, 1.0, low_open=True)
        _check_range("arena_x_m", self.arena_x_m, 3.0, 50.0)
        _check_range("arena_y_m", self.arena_y_m, 3.0, 50.0)
        _check_range("wall_height_m", self.wall_height_m, 0.1, 5.0)
        _check_range("robot_radius_m", self.robot_radius_m, 0.05, 0.5)
        _check_range("max_speed_mps", self.max_speed_mps, 0.0, 5.0, low_open=True)
        _check_range("range_beams", self.range_beams, 0, 64, integer=True)
        _check_range("range_max_m", self.range_max_m, 0.0, 10.0, low_open=True)
        _check_range("max_turn_rate_radps", self.max_turn_rate_radps, 0.0, 10.0, low_open=True)
        _check_range("image_width", self.image_width, 16, 1024, integer=True)
        _check_range("image_height", self.image_height, 16, 1024, integer=True)
        _check_range("fov_deg", self.fov_deg, 0.0, 150.0, low_open=True)
        _check_range("near_m", self.near_m, 0.0, 1.0, low_open=True)
        _check_range("far_m", self.far_m, self.near_m, 500.0, low_open=True)
        _check_range("camera_mount_height_m", self.camera_mount_height_m, 0.05, 2.0)
        # The eye must sit outside the robot's own body (TinyRenderer can hang otherwise).
        _check_range(
            "camera_mount_forward_m",
            self.camera_mount_forward_m,
            self.robot_radius_m,
            2.0,
            low_open=True,
        )
        _check_range("camera_pitch_deg", self.camera_pitch_deg, -45.0, 80.0)
        _check_range("target_speed_mps", self.target_speed_mps, 0.0, 3.0)
        _check_target_rgb("target_colour_rgb", self.target_colour_rgb)
        for name in (
            "num_shape_twins",
            "num_colour_twins",
            "num_near_twins",
            "num_boxes",
            "num_pillars",
            "num_wall_segments",
        ):
            _check_range(name, getattr(self, name), 0, 12, integer=True)
        n_lookalikes = self.num_shape_twins + self.num_colour_twins + self.num_near_twins
        _check_range(
            "num_moving_lookalikes", self.num_moving_lookalikes, 0, n_lookalikes, integer=True
        )
        _check_range("near_twin_hue_offset_deg", self.near_twin_hue_offset_deg, 3.0, 90.0)
        _check_range("lookalike_speed_mps", self.lookalike_speed_mps, 0.0, 3.0)
        check_choice("light_mode", self.light_mode, LIGHT_MODES)
        _check_interval("light_ambient_range", self.light_ambient_range, 0.0, 1.0)
        _check_interval("light_diffuse_range", self.light_diffuse_range, 0.0, 1.0)
        _check_interval("light_specular_range", self.light_specular_range, 0.0, 1.0)
        _check_range("light_tint_max", self.light_tint_max, 0.0, 0.9)
        _check_interval("light_elevation_range_deg", self.light_elevation_range_deg, 0.0, 90.0)
        check_choice("reward_mode", self.reward_mode, REWARD_MODES)
        _check_range("collision_penalty", self.collision_penalty, 0.0, 100.0)
        _check_range("false_lock_penalty", self.false_lock_penalty, 0.0, 100.0)
        _check_range("clearance_penalty", self.clearance_penalty, 0.0, 100.0)
        _check_range("clearance_margin_m", self.clearance_margin_m, 0.0, 2.0, low_open=True)
        if self.model_dir is not None and not isinstance(self.model_dir, str):
            raise ValueError(
                f"model_dir must be None (the shipped models) or a directory path "
                f"string, got {self.model_dir!r}"
            )
        object.__setattr__(self, "target_choices", _target_choices(self.target_choices))
        if self.target_choices and (
            self.model_dir is not None or self.target_colour_rgb != DEFAULT_TARGET_RGB
        ):
            raise ValueError(
                "target_choices gives every episode's target colour and model directory: "
                "leave target_colour_rgb and model_dir at their defaults with it, got "
                f"target_colour_rgb={self.target_colour_rgb!r}, model_dir={self.model_dir!r}"
            )
        _check_range("blas_threads", self.blas_threads, 0, 256, integer=True)
        _check_range("opencv_threads", self.opencv_threads, 0, 256, integer=True)
        check_choice("fusion_mode", self.fusion_mode, FUSION_MODES)
        _check_range("sigma", self.sigma, 0.0, 100.0)
        _check_range("association_radius_m", self.association_radius_m, 0.0, 10.0, low_open=True)
        _check_range("gate_radius_m", self.gate_radius_m, 0.0, 10.0, low_open=True)
        for name in (
            "research_on_loss",
            "reanchor_tracker",
            "paint_floor",
            "allow_model_mismatch",
            "track_fields",
        ):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(
                    f"{name} must be a bool (True or False), got {getattr(self, name)!r}"
                )

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    def replace(self, **overrides: Any) -> EnvConfig:
        """A copy with ``overrides`` applied; unknown keys raise ``ValueError``."""
        allowed = self.field_names()
        unknown = sorted(k for k in overrides if k not in allowed)
        if unknown:
            raise ValueError(
                f"unknown option(s) {unknown}; allowed options are: {', '.join(allowed)}"
            )
        return dataclasses.replace(self, **overrides)

    @property
    def num_lookalikes(self) -> int:
        return self.num_shape_twins + self.num_colour_twins + self.num_near_twins


def add_settings_flag(parser: Any, help: str) -> None:
    """Add the repeatable ``--set NAME=VALUE`` flag (read with :func:`parse_settings`) to an
    ``argparse`` parser; ``help`` says what the fields set."""
    parser.add_argument(
        "--set", dest="set", action="append", default=[], metavar="NAME=VALUE", help=help
    )


def parse_settings(pairs: Sequence[str], flag: str = "--set") -> dict[str, Any]:
    """Command-line ``NAME=VALUE`` pairs -> ``EnvConfig`` overrides.

    ``"collision_penalty=0.3"`` -> ``{"collision_penalty": 0.3}``; a VALUE is read as JSON
    (numbers, ``true``/``false``, quoted strings), a comma-separated list of numbers as a
    tuple (``target_colour_rgb=0.1,0.3,0.85``), anything else as a string. Names and values
    are checked where they are used (``EnvConfig``); here only the form.

    Raises:
        ValueError: A pair without ``=`` or with an unknown name (the message names
            ``flag``, the pair and the allowed names), or a name given twice.
    """
    return parse_pairs(
        pairs,
        flag,
        lambda text: _setting_value(text.strip()),
        EnvConfig.field_names(),
        kind="an EnvConfig field",
    )


def _setting_value(text: str) -> Any:
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        parts = text.split(",")
        try:
            return tuple(float(v) for v in parts) if len(parts) > 1 else text
        except ValueError:
            return text
    return tuple(value) if isinstance(value, list) else value
