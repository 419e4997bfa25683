"""The simulated world: one PyBullet client (DIRECT), robots, target, look-alikes, occluders.

This module is the engine; ``envs.parallel_env`` only translates between it and the
PettingZoo API. PyBullet is used for rendering; motion is kinematic and
collisions are checked in 2-D (``envs.geometry``), which is exact for the primitive shapes
used and fully deterministic.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
import pybullet as p

from envs.bodies import base_height, make_box, make_object, make_robot
from envs.camera import Camera
from envs.config import EnvConfig
from envs.floor import FloorPainter
from envs.geometry import Obstacles, circle_collides, circle_gap, ray_distances, unicycle_step
from envs.layout import (
    CAR_BODY_TOP_M,
    CAR_CABIN_TOP_M,
    CAR_HALF_LENGTH_M,
    CAR_HALF_WIDTH_M,
    Layout,
    Light,
    arena_walls,
)
from fusion import CameraPose, project_points_many

FLOOR_RGB = (0.52, 0.52, 0.5)
WALL_RGB = (0.78, 0.76, 0.72)
NUM_ROBOTS = 3

# Sample points inside the target car (its own frame), for the visible fraction.
_xs, _ys, _zs = np.meshgrid([-0.8, -0.3, 0.3, 0.8], [-0.6, 0.6], [0.45, 0.85], indexing="ij")
TARGET_SAMPLE_POINTS = np.vstack(
    [
        np.stack(
            [
                _xs.ravel() * CAR_HALF_LENGTH_M,
                _ys.ravel() * CAR_HALF_WIDTH_M,
                _zs.ravel() * CAR_BODY_TOP_M,
            ],
            axis=1,
        ),
        [[-0.04, 0.0, 0.5 * (CAR_BODY_TOP_M + CAR_CABIN_TOP_M)]],
    ]
)


@dataclass(frozen=True)
class CameraFrame:
    """One rendered camera frame. ``seg`` is ground truth: never an input to perception."""

    rgb: np.ndarray
    seg: np.ndarray
    pose: CameraPose


class World:
    """Owns its PyBullet client; several worlds coexist in one process without interference."""

    def __init__(self, cfg: EnvConfig) -> None:
        self.cfg = cfg
        self.client = p.connect(p.DIRECT)
        if self.client < 0:
            raise RuntimeError("could not open a PyBullet DIRECT connection")
        # A world dropped without close() still releases its connection when collected.
        self._finalizer = weakref.finalize(self, _disconnect, self.client)
        self.camera = Camera(cfg)
        # Paints the floor into the frames where that is exact (``cfg.paint_floor``).
        self.floor = FloorPainter(cfg, self.camera)
        self.layout: Layout | None = None
        self.robot_poses = np.zeros((NUM_ROBOTS, 3))
        self.object_poses = np.zeros((0, 3))
        self.object_arc_m = np.zeros(0)
        self.body_ids: list[int] = []
        self.object_names: dict[int, str] = {}
        self.robot_ids: list[int] = []
        self.walls = Obstacles(arena_walls(cfg), np.zeros((0, 3)))
        self.static = self.walls

    # ----------------------------------------------------------------------------- build
    def build(self, layout: Layout) -> None:
        """Clear the simulation and create every body of ``layout``."""
        c = self.client
        p.resetSimulation(physicsClientId=c)
        cfg = self.cfg
        hx, hy = cfg.arena_x_m / 2, cfg.arena_y_m / 2
        floor = make_box(c, (hx + 0.2, hy + 0.2, 0.01), (0.0, 0.0, -0.01), FLOOR_RGB)
        walls = arena_walls(cfg)
        # the floor's margin beyond the east wall: halfway from its outer face to the edge
        outer_x = float(np.max(walls[:, 0] + walls[:, 2]))
        self.floor.attach(c, floor, FLOOR_RGB, (0.5 * (outer_x + hx + 0.2), 0.0))
        for cx, cy, half_x, half_y, yaw in walls:
            make_box(
                c,
                (half_x, half_y, cfg.wall_height_m / 2),
                (cx, cy, cfg.wall_height_m / 2),
                WALL_RGB,
                yaw,
            )
        self.layout = layout
        self.body_ids = [make_object(c, o) for o in layout.objects]
        self.object_names = {
            bid: o.name for bid, o in zip(self.body_ids, layout.objects, strict=True)
        }
        self.robot_ids = [make_robot(c, cfg.robot_radius_m, *s) for s in layout.robot_starts]
        self.robot_poses = np.array(layout.robot_starts, dtype=np.float64)
        self.object_poses = np.array([(o.x, o.y, o.yaw) for o in layout.objects])
        self.object_arc_m = np.array([o.path_start_m for o in layout.objects])
        statics = layout.static_obstacles()
        self.static = Obstacles(np.vstack([statics.rects, self.walls.rects]), statics.circles)
        self._object_radius = np.array([o.radius_m for o in layout.objects])
        self._moving = [i for i, o in enumerate(layout.objects) if o.path is not None]
        # objects that robots and moving objects collide with (occluders are walls/boxes in
        # ``static``), by index
        self._solid = [i for i, o in enumerate(layout.objects) if not o.is_occluder]

    # ---------------------------------------------------------------------------- motion
    def robot_circles(self, skip: int | None = None) -> np.ndarray:
        r = self.cfg.robot_radius_m
        rows = [(x, y, r) for j, (x, y, _) in enumerate(self.robot_poses) if j != skip]
        return np.asarray(rows, dtype=np.float64).reshape(-1, 3)

    def object_circles(self, skip: int | None = None) -> np.ndarray:
        keep = self._solid if skip is None else [i for i in self._solid if i != skip]
        return np.column_stack([self.object_poses[keep, :2], self._object_radius[keep]])

    def move_robots(self, commands: np.ndarray) -> np.ndarray:
        """Apply normalised commands (3, 2) in [-1, 1]: (forward speed, turn rate).

        Robots move in index order. A robot whose new position would overlap a wall,
        obstacle, object or another robot keeps its position (it still turns) and reports a
        collision. Returns the collision flags (3,) bool.
        """
        cfg = self.cfg
        collided = np.zeros(NUM_ROBOTS, dtype=bool)
        objects = self.object_circles()
        for j in range(NUM_ROBOTS):
            x, y, yaw = self.robot_poses[j]
            v = float(commands[j, 0]) * cfg.max_speed_mps
            w = float(commands[j, 1]) * cfg.max_turn_rate_radps
            nx, ny, nyaw = unicycle_step(x, y, yaw, v, w, cfg.dt_s)
            others = self._bumpable_circles(objects, j)
            if (nx, ny) != (x, y) and circle_collides(
                nx, ny, cfg.robot_radius_m, self.static, others
            ):
                nx, ny = x, y
                collided[j] = True
            self.set_robot_pose(j, nx, ny, nyaw)
        return collided

    def robot_gaps(self) -> np.ndarray:
        """Each robot's ground-truth gap (3,): distance from its edge to the nearest wall,
        obstacle, solid object or teammate (``circle_gap``; for rewards, not observations)."""
        objects, r = self.object_circles(), self.cfg.robot_radius_m
        return np.array(
            [
                circle_gap(x, y, r, self.static, self._bumpable_circles(objects, j))
                for j, (x, y, _) in enumerate(self.robot_poses)
            ]
        )

    def range_scan(self) -> np.ndarray:
        """Each robot's proximity ring (3, ``range_beams``): the free distance along each
        beam from the robot's edge to the first thing it can bump (walls, obstacles, solid
        objects, teammates), capped at ``range_max_m``; beam ``k`` points ``k * 360 /
        range_beams`` degrees counter-clockwise from the heading. A sensor of the robot
        (like its camera, simulated from the scene), not a reading of the scene's state."""
        cfg = self.cfg
        n = cfg.range_beams
        offsets = 2.0 * np.pi * np.arange(n) / n
        objects, r = self.object_circles(), cfg.robot_radius_m
        rows = []
        for j, (x, y, yaw) in enumerate(self.robot_poses):
            d = ray_distances(x, y, yaw + offsets, self.static, self._bumpable_circles(objects, j))
            rows.append(np.clip(d - r, 0.0, cfg.range_max_m))
        return np.array(rows).reshape(NUM_ROBOTS, n)

    def _bumpable_circles(self, objects: np.ndarray, j: int) -> np.ndarray:
        """The circles robot ``j`` can bump besides the static obstacles: ``objects``
        (``object_circles()``) and its teammates, rows (x, y, radius)."""
        return np.vstack([objects, self.robot_circles(skip=j)])

    def set_robot_pose(self, j: int, x: float, y: float, yaw: float) -> None:
        """Place robot ``j`` directly (no collision check; for data generation and tests)."""
        self.robot_poses[j] = (x, y, yaw)
        p.resetBasePositionAndOrientation(
            self.robot_ids[j],
            (x, y, 0.0),
            p.getQuaternionFromEuler((0, 0, yaw)),
            physicsClientId=self.client,
        )

    def advance_objects(self) -> None:
        """Move the target and the moving look-alikes along their paths.

        An object whose next position would overlap a robot or another moving object waits.
        """
        robots = self.robot_circles()
        for i in self._moving:
            o = self.layout.objects[i]
            s = self.object_arc_m[i] + o.speed_mps * self.cfg.dt_s
            x, y, yaw = o.path.pose(s)
            others = np.vstack([robots, self.object_circles(skip=i)])
            if circle_collides(x, y, o.radius_m, Obstacles.empty(), others):
                continue
            self.object_arc_m[i] = s
            self.object_poses[i] = (x, y, yaw)
            p.resetBasePositionAndOrientation(
                self.body_ids[i],
                (x, y, base_height(o)),
                p.getQuaternionFromEuler((0, 0, yaw)),
                physicsClientId=self.client,
            )

    # ------------------------------------------------------------------------- sensing
    def camera_pose(self, j: int) -> CameraPose:
        x, y, yaw = self.robot_poses[j]
        return self.camera.pose(x, y, yaw)

    def render(self, j: int) -> CameraFrame:
        """Render robot ``j``'s camera under its own light."""
        pose = self.camera_pose(j)
        rgb, seg = self.render_view(pose, self.layout.lights[j])
        return CameraFrame(rgb, seg, pose)

    def render_view(self, pose: CameraPose, light: Light) -> tuple[np.ndarray, np.ndarray]:
        """RGB image (H, W, 3) uint8 and segmentation mask (H, W) int32 of a view from any
        camera pose under any light (``Camera.render``, the floor painted where
        ``cfg.paint_floor`` asks for it: ``envs.floor``)."""
        return self.floor.render(pose, light)

    def target_sample_points(self) -> np.ndarray:
        """World coordinates of the target's sample points (N, 3)."""
        x, y, yaw = self.object_poses[0]
        c, s = np.cos(yaw), np.sin(yaw)
        pts = TARGET_SAMPLE_POINTS
        out = np.empty_like(pts)
        out[:, 0] = x + c * pts[:, 0] - s * pts[:, 1]
        out[:, 1] = y + s * pts[:, 0] + c * pts[:, 1]
        out[:, 2] = pts[:, 2]
        return out

    def visible_fraction(self, j: int, frame: CameraFrame | None = None) -> float:
        """Ground truth: fraction of the target's sample points that robot ``j``'s camera
        image shows (see :meth:`visible_fractions`). 1 = fully visible, 0 = not seen.
        ``frame`` is robot ``j``'s rendered frame when the caller already has it."""
        frame = self.render(j) if frame is None else frame
        return float(self.visible_fractions([frame])[0])

    def visible_fractions(self, frames: list[CameraFrame]) -> np.ndarray:
        """``visible_fraction`` of several rendered frames at once.

        A sample point (inside the car) counts as visible when it projects inside the
        image, within the near/far range, onto a pixel whose segmentation id is the
        target: the first surface on that pixel's ray is the target's, so nothing in the
        rendered image hides the point. This is what the camera shows (visual shapes), and
        it needs no ray casts: the mask is rendered with the frame anyway."""
        pts = self.target_sample_points()
        cfg, camera = self.cfg, self.camera
        uv, depth = project_points_many(pts, camera.model, [f.pose for f in frames])
        # (NaN pixels of points behind a camera compare False)
        in_view = (
            (depth > cfg.near_m)
            & (depth < cfg.far_m)
            & (uv >= 0.0).all(axis=2)
            & (uv < (camera.width, camera.height)).all(axis=2)
        )
        visible = np.zeros(len(frames))
        target_id = self.body_ids[0]
        # pixel (row i, column j) covers [j, j + 1) x [i, i + 1); points out of view read
        # pixel (0, 0) and are masked out
        pixels = np.where(in_view[..., None], uv, 0.0).astype(np.intp)
        for k in np.flatnonzero(in_view.any(axis=1)).tolist():
            on_target = frames[k].seg[pixels[k, :, 1], pixels[k, :, 0]] == target_id
            visible[k] = np.count_nonzero(on_target & in_view[k])
        return visible / len(pts)

    def close(self) -> None:
        """Release the PyBullet connection (idempotent)."""
        self._finalizer()
        self.client = -1


def _disconnect(client: int) -> None:
    try:
        p.disconnect(physicsClientId=client)
    except p.error:
        pass
