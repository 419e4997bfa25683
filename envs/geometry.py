"""Geometry of the env, pure numpy (no simulator).

Planar kinematics and collisions: the world is checked in 2-D; every static obstacle is an
oriented rectangle or a circle in the ground plane, every moving body (robot, target,
look-alike) a circle of its bounding radius. Collision checks are exact for these shapes.

Candidate geometry (:func:`candidate_points`, :func:`team_candidate_points`): perception's
candidate boxes -> world points on the ground, from the camera model and pose only (no
ground truth), as fusion's multi-view association needs them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fusion import CameraModel, CameraPose, boxes_to_ground_many

# Geometry of candidate boxes -> world points (no ground truth): the bottom edge of a
# coloured object's box is about this high (car bodies start above the wheels' centres),
# and the object's centre lies about this far behind its visible front along the ray.
CONTACT_HEIGHT_M = 0.05
OBJECT_HALF_DEPTH_M = 0.15


@dataclass(frozen=True)
class Obstacles:
    """Static obstacles: ``rects`` rows (cx, cy, half_x, half_y, yaw_rad); ``circles`` rows
    (cx, cy, radius)."""

    rects: np.ndarray
    circles: np.ndarray

    @staticmethod
    def empty() -> Obstacles:
        return Obstacles(np.zeros((0, 5)), np.zeros((0, 3)))


def circle_rect_distance(px: float, py: float, rects: np.ndarray) -> np.ndarray:
    """Distance from point (px, py) to each oriented rectangle (0 inside)."""
    if len(rects) == 0:
        return np.zeros(0)
    dx = px - rects[:, 0]
    dy = py - rects[:, 1]
    c = np.cos(rects[:, 4])
    s = np.sin(rects[:, 4])
    # Point in each rectangle's own frame.
    lx = np.abs(c * dx + s * dy) - rects[:, 2]
    ly = np.abs(-s * dx + c * dy) - rects[:, 3]
    return np.hypot(np.maximum(lx, 0.0), np.maximum(ly, 0.0))


def circle_collides(
    px: float, py: float, radius: float, obstacles: Obstacles, others: np.ndarray | None = None
) -> bool:
    """Whether a circle at (px, py) overlaps any obstacle or any circle in ``others``
    (rows (x, y, radius))."""
    if len(obstacles.rects) and np.any(circle_rect_distance(px, py, obstacles.rects) < radius):
        return True
    if len(obstacles.circles):
        d = np.hypot(px - obstacles.circles[:, 0], py - obstacles.circles[:, 1])
        if np.any(d < radius + obstacles.circles[:, 2]):
            return True
    if others is not None and len(others):
        d = np.hypot(px - others[:, 0], py - others[:, 1])
        if np.any(d < radius + others[:, 2]):
            return True
    return False


def circle_gap(
    px: float, py: float, radius: float, obstacles: Obstacles, others: np.ndarray
) -> float:
    """Distance from the edge of a circle at (px, py) to the nearest obstacle or circle of
    ``others`` (rows (x, y, radius)); negative where they overlap (only the sign is exact
    then: a rectangle's inside counts as distance 0), ``inf`` with nothing around."""
    gaps = [np.full(1, np.inf)]
    if len(obstacles.rects):
        gaps.append(circle_rect_distance(px, py, obstacles.rects) - radius)
    for c in (obstacles.circles, others):
        if len(c):
            gaps.append(np.hypot(px - c[:, 0], py - c[:, 1]) - radius - c[:, 2])
    return float(np.concatenate(gaps).min())


def ray_distances(
    px: float, py: float, angles: np.ndarray, obstacles: Obstacles, others: np.ndarray
) -> np.ndarray:
    """Distance from (px, py) along each ray of world ``angles`` (radians) to the first
    obstacle or circle of ``others`` (rows (x, y, radius)) it meets: 0 from inside a shape,
    ``inf`` where a ray meets nothing. (len(angles),) float64."""
    dx, dy = np.cos(angles)[:, None], np.sin(angles)[:, None]
    hits = [np.full((len(angles), 1), np.inf)]
    rects = obstacles.rects
    if len(rects):
        c, s = np.cos(rects[:, 4]), np.sin(rects[:, 4])
        # the ray in each rectangle's own frame: origin (ox, oy), direction (ux, uy)
        ox = c * (px - rects[:, 0]) + s * (py - rects[:, 1])
        oy = -s * (px - rects[:, 0]) + c * (py - rects[:, 1])
        near, far = [], []
        for o, u, half in ((ox, c * dx + s * dy, rects[:, 2]), (oy, -s * dx + c * dy, rects[:, 3])):
            u = np.where(np.abs(u) < 1e-12, 1e-12, u)  # (a ray along a face: no NaN)
            t1, t2 = (-half - o) / u, (half - o) / u
            near.append(np.minimum(t1, t2))
            far.append(np.maximum(t1, t2))
        t_in, t_out = np.maximum(*near), np.minimum(*far)
        hits.append(np.where((t_out >= np.maximum(t_in, 0.0)), np.maximum(t_in, 0.0), np.inf))
    for circles in (obstacles.circles, others):
        if len(circles):
            ex, ey = px - circles[:, 0], py - circles[:, 1]
            b = dx * ex + dy * ey
            disc = b * b - (ex * ex + ey * ey - circles[:, 2] ** 2)
            root = np.sqrt(np.maximum(disc, 0.0))
            t_out = -b + root
            hit = (disc >= 0.0) & (t_out >= 0.0)
            hits.append(np.where(hit, np.maximum(-b - root, 0.0), np.inf))
    return np.concatenate(hits, axis=1).min(axis=1)


def unicycle_step(
    x: float, y: float, yaw: float, speed_mps: float, turn_radps: float, dt_s: float
) -> tuple[float, float, float]:
    """One step of unicycle kinematics, integrated exactly (arc of constant curvature).

    Straight motion moves ``speed * dt`` along the heading; with turning, the robot follows
    the arc of radius ``speed / turn``. The returned yaw is wrapped to [-pi, pi).
    """
    dyaw = turn_radps * dt_s
    if abs(dyaw) < 1e-9:
        nx = x + speed_mps * dt_s * np.cos(yaw)
        ny = y + speed_mps * dt_s * np.sin(yaw)
    else:
        r = speed_mps / turn_radps
        nx = x + r * (np.sin(yaw + dyaw) - np.sin(yaw))
        ny = y - r * (np.cos(yaw + dyaw) - np.cos(yaw))
    nyaw = (yaw + dyaw + np.pi) % (2.0 * np.pi) - np.pi
    return float(nx), float(ny), float(nyaw)


class Path:
    """A polyline path followed at constant speed by arc length; closed or open.

    Open paths stop at their end; closed paths wrap around.
    """

    def __init__(self, points: np.ndarray, closed: bool) -> None:
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise ValueError(f"points must have shape (N>=2, 2), got {pts.shape}")
        if closed:
            pts = np.vstack([pts, pts[:1]])
        seg = np.diff(pts, axis=0)
        seg_len = np.hypot(seg[:, 0], seg[:, 1])
        self.points = pts
        self.closed = closed
        self.cumulative = np.concatenate([[0.0], np.cumsum(seg_len)])
        self.length = float(self.cumulative[-1])

    def _wrap(self, s: float) -> float:
        if self.closed:
            return s % self.length
        return min(max(s, 0.0), self.length)

    def pose(self, s: float) -> tuple[float, float, float]:
        """(x, y, heading_rad) at arc length ``s``."""
        s = self._wrap(s)
        i = int(np.searchsorted(self.cumulative, s, side="right") - 1)
        i = min(max(i, 0), len(self.points) - 2)
        seg_len = self.cumulative[i + 1] - self.cumulative[i]
        t = 0.0 if seg_len <= 0 else (s - self.cumulative[i]) / seg_len
        p0, p1 = self.points[i], self.points[i + 1]
        xy = p0 + t * (p1 - p0)
        heading = float(np.arctan2(p1[1] - p0[1], p1[0] - p0[0]))
        return float(xy[0]), float(xy[1]), heading

    def distance_to(self, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        """Distance from each point to the polyline."""
        px = np.atleast_1d(np.asarray(px, dtype=np.float64))[:, None]
        py = np.atleast_1d(np.asarray(py, dtype=np.float64))[:, None]
        a = self.points[:-1]
        b = self.points[1:]
        ab = b - a
        denom = np.maximum((ab**2).sum(axis=1), 1e-12)
        t = np.clip(((px - a[:, 0]) * ab[:, 0] + (py - a[:, 1]) * ab[:, 1]) / denom, 0.0, 1.0)
        cx = a[:, 0] + t * ab[:, 0]
        cy = a[:, 1] + t * ab[:, 1]
        return np.min(np.hypot(px - cx, py - cy), axis=1)


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def candidate_points(boxes: np.ndarray, camera_model: CameraModel, pose: CameraPose) -> np.ndarray:
    """World (x, y) of candidate boxes (N, 4) seen from ``pose``, shape (N, 2): the
    bottom-centre pixel's ray meets the plane ``z = CONTACT_HEIGHT_M``; the point is then
    pushed ``OBJECT_HALF_DEPTH_M`` further along the ray's ground direction, from the
    object's near face to its centre. A box whose ray misses the plane gives a NaN row."""
    return team_candidate_points([boxes], camera_model, [pose])[0]


def team_candidate_points(
    boxes: list[np.ndarray], camera_model: CameraModel, poses: list[CameraPose]
) -> list[np.ndarray]:
    """:func:`candidate_points` of several robots' boxes (robot j's ``boxes[j]`` seen from
    ``poses[j]``) in one batch; each robot's rows equal its own call's."""
    near, eyes = boxes_to_ground_many(boxes, camera_model, poses, ground_z=CONTACT_HEIGHT_M)
    # Plain floats on the step's few rows: numpy's per-call cost would be most of the time.
    # The operations and their order are those of ``near + d * (near - eye) / |near - eye|``
    # on arrays (IEEE double either way; NaN rows stay NaN).
    points = []
    for (nx, ny), (ex, ey, _) in zip(near.tolist(), eyes.tolist(), strict=True):
        dx, dy = nx - ex, ny - ey
        dist = math.sqrt(dx * dx + dy * dy)
        points.append(
            (
                nx + divide_as_numpy(OBJECT_HALF_DEPTH_M * dx, dist),
                ny + divide_as_numpy(OBJECT_HALF_DEPTH_M * dy, dist),
            )
        )
    out, start = [], 0
    for b in boxes:
        out.append(np.array(points[start : start + len(b)], dtype=np.float64).reshape(-1, 2))
        start += len(b)
    return out


def divide_as_numpy(a: float, b: float) -> float:
    """``a / b`` of Python floats as numpy divides float64s, without its warnings:
    ``x / 0`` is ``+-inf`` (sign of x times sign of the zero), ``0 / 0`` and NaN give NaN."""
    if b == 0.0:
        return (
            math.nan if a == 0.0 or a != a else math.copysign(math.inf, a) * math.copysign(1.0, b)
        )
    return a / b
