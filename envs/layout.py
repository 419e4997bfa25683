"""Scene layout: what is where, in which colour, moving along which path, under which light.

A layout is drawn from an ``EnvConfig`` and one ``numpy.random.Generator`` (pure numpy, no
simulator), so the same seed always gives the same world. ``paper_layout`` stages the
experiment of the paper's Section IV with a fixed scene and a fixed robot motion script.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass

import numpy as np

from envs.config import EnvConfig
from envs.geometry import Obstacles, Path, circle_collides

# Toy car geometry (metres): body box, cabin box, wheel cylinders.
CAR_HALF_LENGTH_M = 0.25
CAR_HALF_WIDTH_M = 0.13
CAR_WHEEL_RADIUS_M = 0.06
CAR_BODY_TOP_M = 0.18
CAR_CABIN_TOP_M = 0.28
CAR_RADIUS_M = float(np.hypot(CAR_HALF_LENGTH_M, CAR_HALF_WIDTH_M))

# The colours of shape twins, in the order they are used: those far from the target's hue
# (``shape_twin_colours``); the last, red, is for targets of other hues. Muted colours for
# occluders.
SHAPE_TWIN_PALETTE = (
    (0.12, 0.25, 0.85),
    (0.1, 0.65, 0.2),
    (0.9, 0.85, 0.15),
    (0.55, 0.2, 0.75),
    (0.15, 0.7, 0.75),
    (0.95, 0.95, 0.95),
    (0.85, 0.12, 0.10),
)
ACHROMATIC_SATURATION = 0.25
"""A palette colour of HSV saturation below this has no hue to speak of (white): it is far
from every target's colour."""
OCCLUDER_COLOURS = ((0.45, 0.38, 0.3), (0.35, 0.4, 0.48), (0.55, 0.55, 0.5), (0.3, 0.33, 0.3))
COLOUR_TWIN_SHAPES = ("box", "cylinder", "sphere")

FIXED_LIGHT_DIRECTION = (0.6, 0.4, 0.9)

LOOKALIKE_KINDS = ("shape_twin", "colour_twin", "near_twin")
OCCLUDER_KINDS = ("box", "pillar", "wall_segment")


@dataclass(frozen=True)
class Light:
    """TinyRenderer light of one camera."""

    direction: tuple[float, float, float]
    colour: tuple[float, float, float]
    ambient: float
    diffuse: float
    specular: float


@dataclass(frozen=True)
class ObjectSpec:
    """One object of the scene.

    ``shape`` is one of car, box, cylinder, sphere; ``size`` is (half_x, half_y, half_z) for
    cars and boxes, (radius, height, 0) for cylinders, (radius, 0, 0) for spheres.
    Moving objects follow ``path`` from arc length ``path_start_m`` at ``speed_mps``.
    """

    name: str
    kind: str
    shape: str
    rgb: tuple[float, float, float]
    size: tuple[float, float, float]
    x: float
    y: float
    yaw: float
    radius_m: float
    path: Path | None = None
    path_start_m: float = 0.0
    speed_mps: float = 0.0

    @property
    def is_occluder(self) -> bool:
        return self.kind in OCCLUDER_KINDS


@dataclass(frozen=True)
class Layout:
    """A complete scene: objects (index 0 is the target), robot start poses, lights, and
    for the paper preset the robots' motion script (shape (T, 3, 2), actions in [-1, 1])."""

    objects: tuple[ObjectSpec, ...]
    robot_starts: tuple[tuple[float, float, float], ...]
    lights: tuple[Light, ...]
    robot_script: np.ndarray | None = None

    @property
    def target(self) -> ObjectSpec:
        return self.objects[0]

    def static_obstacles(self) -> Obstacles:
        """Occluders and arena-bounded objects that never move, as 2-D shapes."""
        rects, circles = [], []
        for o in self.objects:
            if o.path is not None or not o.is_occluder:
                continue
            if o.shape == "box":
                rects.append((o.x, o.y, o.size[0], o.size[1], o.yaw))
            else:
                circles.append((o.x, o.y, o.radius_m))
        return Obstacles(
            np.asarray(rects, dtype=np.float64).reshape(-1, 5),
            np.asarray(circles, dtype=np.float64).reshape(-1, 3),
        )


def arena_walls(cfg: EnvConfig, thickness_m: float = 0.1) -> np.ndarray:
    """The four walls as oriented rectangles (cx, cy, half_x, half_y, yaw)."""
    hx, hy, t = cfg.arena_x_m / 2, cfg.arena_y_m / 2, thickness_m / 2
    return np.array(
        [
            (0.0, hy + t, hx + 2 * t, t, 0.0),
            (0.0, -hy - t, hx + 2 * t, t, 0.0),
            (hx + t, 0.0, t, hy + 2 * t, 0.0),
            (-hx - t, 0.0, t, hy + 2 * t, 0.0),
        ]
    )


def hue_shift(rgb: tuple[float, float, float], degrees: float) -> tuple[float, float, float]:
    """``rgb`` (components in [0, 1]) with its hue turned by ``degrees``, saturation and
    value kept: the colour of a near twin of the target."""
    h, s, v = colorsys.rgb_to_hsv(*rgb)
    return tuple(float(c) for c in colorsys.hsv_to_rgb((h + degrees / 360.0) % 1.0, s, v))


def hue_distance_deg(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    """The angle between the hues of two RGB colours, in degrees (0 to 180)."""
    d = abs(colorsys.rgb_to_hsv(*a)[0] - colorsys.rgb_to_hsv(*b)[0]) * 360.0
    return min(d, 360.0 - d)


def shape_twin_colours(cfg: EnvConfig) -> tuple[tuple[float, float, float], ...]:
    """The colours of the target's shape twins, derived from its colour: the colours of
    ``SHAPE_TWIN_PALETTE``, in order, whose hue is at least twice the near twins' offset
    (``near_twin_hue_offset_deg``) away from the target's, so that a shape twin is never
    nearer the target's hue than its near twins are, and achromatic ones (white); shape twin
    ``i`` takes entry ``i`` modulo their number. For the default red target that is the
    palette without its red."""
    target, min_deg = cfg.target_colour_rgb, 2.0 * cfg.near_twin_hue_offset_deg
    return tuple(
        rgb
        for rgb in SHAPE_TWIN_PALETTE
        if colorsys.rgb_to_hsv(*rgb)[1] < ACHROMATIC_SATURATION
        or hue_distance_deg(rgb, target) >= min_deg
    )


def _loop_path(cfg: EnvConfig, rng: np.random.Generator, scale: float) -> Path:
    """A smooth closed loop around the arena centre: a perturbed ellipse."""
    theta = np.linspace(0.0, 2.0 * np.pi, 180, endpoint=False)
    rx = scale * (cfg.arena_x_m / 2 - 1.4)
    ry = scale * (cfg.arena_y_m / 2 - 1.4)
    r = np.ones_like(theta)
    for k in (2, 3):
        r += rng.uniform(0.0, 0.08) * np.cos(k * theta + rng.uniform(0, 2 * np.pi))
    cx, cy = rng.uniform(-0.2, 0.2, size=2)
    pts = np.stack([cx + rx * r * np.cos(theta), cy + ry * r * np.sin(theta)], axis=1)
    if rng.random() < 0.5:
        pts = pts[::-1]
    return Path(pts, closed=True)


def sample_light(cfg: EnvConfig, rng: np.random.Generator) -> Light:
    """A random light from the config's ranges (direction above the horizon, tinted colour)."""
    elev = np.deg2rad(rng.uniform(*cfg.light_elevation_range_deg))
    azim = rng.uniform(0.0, 2.0 * np.pi)
    direction = (
        float(np.cos(elev) * np.cos(azim)),
        float(np.cos(elev) * np.sin(azim)),
        float(np.sin(elev)),
    )
    colour = tuple(float(c) for c in 1.0 - rng.uniform(0.0, cfg.light_tint_max, size=3))
    return Light(
        direction,
        colour,
        float(rng.uniform(*cfg.light_ambient_range)),
        float(rng.uniform(*cfg.light_diffuse_range)),
        float(rng.uniform(*cfg.light_specular_range)),
    )


FIXED_LIGHT = Light(FIXED_LIGHT_DIRECTION, (1.0, 1.0, 1.0), 0.6, 0.45, 0.1)


def _lights(cfg: EnvConfig, rng: np.random.Generator, n: int) -> tuple[Light, ...]:
    if cfg.light_mode == "fixed":
        return (FIXED_LIGHT,) * n
    if cfg.light_mode == "per_episode":
        return (sample_light(cfg, rng),) * n
    return tuple(sample_light(cfg, rng) for _ in range(n))


def object_shape(
    kind: str, index: int, rng: np.random.Generator
) -> tuple[str, tuple[float, float, float], float]:
    """(shape, size, bounding radius in metres) of an object of ``kind``.

    Args:
        kind: ``target``, ``shape_twin``, ``near_twin``, ``colour_twin``, ``box``, ``pillar``
            or ``wall_segment``.
        index: the object's index among its kind (colour twins cycle through
            ``COLOUR_TWIN_SHAPES``).
        rng: draws the sizes of occluders (boxes, pillars, wall segments); cars and colour
            twins draw nothing.

    Raises:
        ValueError: unknown ``kind``.
    """
    car = ("car", (CAR_HALF_LENGTH_M, CAR_HALF_WIDTH_M, CAR_CABIN_TOP_M / 2), CAR_RADIUS_M)
    if kind in ("target", "shape_twin", "near_twin"):
        return car
    if kind == "colour_twin":
        shape = COLOUR_TWIN_SHAPES[index % len(COLOUR_TWIN_SHAPES)]
        if shape == "box":
            return "box", (0.2, 0.15, 0.13), float(np.hypot(0.2, 0.15))
        if shape == "cylinder":
            return "cylinder", (0.14, 0.3, 0.0), 0.14
        return "sphere", (0.15, 0.0, 0.0), 0.15
    if kind == "box":
        hx, hy = rng.uniform(0.15, 0.35, size=2)
        return "box", (float(hx), float(hy), float(rng.uniform(0.3, 0.45))), float(np.hypot(hx, hy))
    if kind == "pillar":
        r = float(rng.uniform(0.08, 0.16))
        return "cylinder", (r, 0.9, 0.0), r
    if kind == "wall_segment":
        hx = float(rng.uniform(0.4, 0.7))
        return "box", (hx, 0.04, 0.3), hx
    raise ValueError(f"unknown object kind {kind!r}")


def footprint_points(
    shape: str, size: tuple[float, float, float], x: float, y: float, yaw: float
) -> tuple[np.ndarray, np.ndarray, float]:
    """Points covering an object's ground footprint, and the padding radius around them.

    Boxes are covered by a grid of points at most 0.1 m apart (padding = half the spacing's
    diagonal), round shapes by their centre (padding = radius). Used to keep static objects
    clear of the paths of moving ones.
    """
    if shape in ("box", "car"):
        hx, hy = size[0], size[1]
        nx, ny = max(2, int(np.ceil(2 * hx / 0.1)) + 1), max(2, int(np.ceil(2 * hy / 0.1)) + 1)
        gx, gy = np.meshgrid(np.linspace(-hx, hx, nx), np.linspace(-hy, hy, ny))
        c, s = np.cos(yaw), np.sin(yaw)
        px = x + c * gx.ravel() - s * gy.ravel()
        py = y + s * gx.ravel() + c * gy.ravel()
        pad = 0.5 * float(np.hypot(2 * hx / (nx - 1), 2 * hy / (ny - 1)))
        return px, py, pad
    return np.array([x]), np.array([y]), float(size[0])


def random_layout(cfg: EnvConfig, rng: np.random.Generator, num_robots: int = 3) -> Layout:
    """Draw a random scene from ``cfg`` with ``rng`` (every random choice comes from it)."""
    target_path = _loop_path(cfg, rng, 1.0)
    # Moving look-alikes share one inner loop, so the rest of the arena stays free for
    # static objects.
    mover_paths = [_loop_path(cfg, rng, 0.4)] if cfg.num_moving_lookalikes else []
    hx, hy = cfg.arena_x_m / 2, cfg.arena_y_m / 2
    walls = Obstacles(arena_walls(cfg), np.zeros((0, 3)))

    objects: list[ObjectSpec] = []
    s0 = float(rng.uniform(0.0, target_path.length))
    tx, ty, tyaw = target_path.pose(s0)
    objects.append(
        ObjectSpec(
            "target",
            "target",
            "car",
            cfg.target_colour_rgb,
            object_shape("target", 0, rng)[1],
            tx,
            ty,
            tyaw,
            CAR_RADIUS_M,
            target_path,
            s0,
            cfg.target_speed_mps,
        )
    )

    # Occluders first, largest first: they are the hardest to fit.
    kinds: list[tuple[str, int]] = [("wall_segment", i) for i in range(cfg.num_wall_segments)]
    kinds += [("box", i) for i in range(cfg.num_boxes)]
    kinds += [("pillar", i) for i in range(cfg.num_pillars)]
    first_lookalike = len(kinds)
    for kind, count in (
        ("shape_twin", cfg.num_shape_twins),
        ("colour_twin", cfg.num_colour_twins),
        ("near_twin", cfg.num_near_twins),
    ):
        kinds += [(kind, i) for i in range(count)]
    # The first num_moving_lookalikes look-alikes (round-robin over kinds) move.
    order = sorted(
        range(first_lookalike, len(kinds)),
        key=lambda i: (kinds[i][1], LOOKALIKE_KINDS.index(kinds[i][0])),
    )
    moving = set(order[: cfg.num_moving_lookalikes])

    placed = np.zeros((0, 3))  # (x, y, radius) of static things, for spacing
    mover_count = 0
    twin_colours = shape_twin_colours(cfg)
    for idx, (kind, i) in enumerate(kinds):
        shape, size, radius = object_shape(kind, i, rng)
        if kind == "shape_twin":
            rgb = twin_colours[i % len(twin_colours)]
        elif kind == "colour_twin":
            rgb = cfg.target_colour_rgb
        elif kind == "near_twin":
            sign = 1.0 if i % 2 == 0 else -1.0
            rgb = hue_shift(cfg.target_colour_rgb, sign * cfg.near_twin_hue_offset_deg)
        else:
            rgb = OCCLUDER_COLOURS[i % len(OCCLUDER_COLOURS)]
        name = f"{kind}_{i}"
        if idx in moving:
            path = mover_paths[mover_count % len(mover_paths)]
            start = float(rng.uniform(0.0, path.length))
            mx, my, myaw = path.pose(start)
            objects.append(
                ObjectSpec(
                    name,
                    kind,
                    shape,
                    rgb,
                    size,
                    mx,
                    my,
                    myaw,
                    radius,
                    path,
                    start,
                    cfg.lookalike_speed_mps,
                )
            )
            mover_count += 1
            continue
        # Static: keep clear of every path band and of other static things.
        for _ in range(500):
            x = float(rng.uniform(-hx + radius + 0.2, hx - radius - 0.2))
            y = float(rng.uniform(-hy + radius + 0.2, hy - radius - 0.2))
            yaw = float(rng.uniform(-np.pi, np.pi))
            fx, fy, pad = footprint_points(shape, size, x, y, yaw)
            clearance = pad + CAR_RADIUS_M + 0.12
            if any(
                np.min(path.distance_to(fx, fy)) < clearance for path in (target_path, *mover_paths)
            ):
                continue
            if len(placed) and np.any(
                np.hypot(placed[:, 0] - x, placed[:, 1] - y) < placed[:, 2] + radius + 0.15
            ):
                continue
            break
        else:
            raise ValueError(
                f"could not place {name} without overlap after 500 tries; lower the object "
                f"counts or enlarge the arena (arena_x_m={cfg.arena_x_m}, "
                f"arena_y_m={cfg.arena_y_m})"
            )
        placed = np.vstack([placed, (x, y, radius)])
        objects.append(ObjectSpec(name, kind, shape, rgb, size, x, y, yaw, radius))

    layout = Layout(tuple(objects), (), ())
    statics = layout.static_obstacles()
    static_all = Obstacles(np.vstack([statics.rects, walls.rects]), statics.circles)
    bodies = np.array([(o.x, o.y, o.radius_m) for o in objects])
    starts: list[tuple[float, float, float]] = []
    for _ in range(num_robots):
        for _ in range(1000):
            x = float(rng.uniform(-hx + 0.4, hx - 0.4))
            y = float(rng.uniform(-hy + 0.4, hy - 0.4))
            r = cfg.robot_radius_m
            if target_path.distance_to(x, y)[0] < r + CAR_RADIUS_M + 0.3:
                continue
            others = (
                np.vstack([bodies, [(sx, sy, r + 0.3) for sx, sy, _ in starts]])
                if starts
                else bodies
            )
            if circle_collides(x, y, r + 0.35, static_all, others):
                continue
            # Face roughly toward the arena centre: the target is often, not always, in view.
            yaw = float(np.arctan2(-y, -x) + rng.uniform(-1.0, 1.0))
            starts.append((x, y, yaw))
            break
        else:
            raise ValueError("could not place the robots in free space; lower the object counts")
    return Layout(tuple(objects), tuple(starts), _lights(cfg, rng, num_robots))
