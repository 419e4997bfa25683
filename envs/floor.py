"""The arena floor painted into the camera frames instead of rendered (``EnvConfig.paint_floor``).

TinyRenderer shades every pixel it draws, and the floor covers about half of each frame:
it costs about as much as everything else in the frame together (hard scene, 128x96:
4.4 ms per frame with the floor, 2.4 ms without it). The floor is a flat plane of one
colour, lit by the frame's directional light without shadows, and TinyRenderer gives
all its pixels one colour, which depends on the light alone (not on the camera's pose).
So with ``paint_floor`` the floor body is hidden from the renderer (its visual made fully
transparent, which TinyRenderer skips) and painted afterwards: every background pixel
(segmentation -1) of the rows whose pixel rays go down gets the floor's colour under the
frame's light and the floor's body id in the mask. The colour comes from TinyRenderer
itself, once per light: a 2 x 2 render of the world's own floor, shown for it, looking
straight down at the floor's margin outside the walls, where nothing else is.

What the camera would see of the floor is then the same as rendered, as long as no edge
of the floor is in view. :func:`arena_hides_floor_edges` checks this of the config: the
walls are taller than the camera, so a ray that goes down meets the floor inside the
walls or a wall before it; the far plane lies beyond the arena; the near plane lies before
the nearest floor point in view. :meth:`FloorPainter.paints` checks it of each view: the
eye is inside the walls by more than the near plane's reach (a wall nearer than that is
clipped away, and the floor beyond it shows its edge). A view that fails the check is
rendered with the floor shown, as without ``paint_floor``.

The painted frames differ from rendered ones only where TinyRenderer's depth test lets
the floor cover the lowest pixel of a distant object (its depth precision near the
horizon): about 0.2 pixels per frame, which the painted frame shows as the object.
``tests/envs/test_floor.py`` compares painted and rendered frames.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator

import cv2
import numpy as np
import pybullet as p

from envs.camera import Camera, render_tiny
from envs.config import EnvConfig
from envs.layout import Light
from fusion import CameraPose

_PROBE_SIZE = 2
_PROBE_HEIGHT_M = 0.05  # the probe camera above the floor's margin, looking down
_PROBE_PROJECTION = p.computeProjectionMatrixFOV(10.0, 1.0, 0.01, 1.0)


def arena_hides_floor_edges(cfg: EnvConfig) -> bool:
    """Whether no camera inside the walls can see an edge of the floor (module docstring):
    walls taller than the camera, the farthest floor point inside the walls nearer than
    the far plane, the nearest floor point in view farther than the near plane."""
    if cfg.wall_height_m <= cfg.camera_mount_height_m:
        return False
    if math.hypot(cfg.arena_x_m, cfg.arena_y_m, cfg.camera_mount_height_m) >= cfg.far_m:
        return False
    # The steepest ray of the view, through the image's bottom edge, falls at
    # d_z = -tan(fov / 2) cos(pitch) - sin(pitch) per unit of depth.
    pitch = math.radians(cfg.camera_pitch_deg)
    d_z = -math.tan(math.radians(cfg.fov_deg) / 2.0) * math.cos(pitch) - math.sin(pitch)
    return d_z >= 0.0 or cfg.camera_mount_height_m / -d_z > cfg.near_m


class FloorPainter:
    """Renders one world's frames with the floor painted (module docstring) or, where that
    would not be exact or ``paint_floor`` is off, rendered.

    Args:
        cfg: the world's config.
        camera: the world's camera (it renders the views).
    """

    def __init__(self, cfg: EnvConfig, camera: Camera) -> None:
        self.enabled = bool(cfg.paint_floor) and arena_hides_floor_edges(cfg)
        self._camera = camera
        model = camera.model
        f = model.focal_px
        # Rows whose pixel centres' rays go down: d_z = y_c cos(pitch) - sin(pitch) with
        # y_c = (height / 2 - v - 0.5) / f falls with the row v (no roll), so they are the
        # rows from the first one on. (Near the horizon the rays meet a wall first.)
        pitch = math.radians(cfg.camera_pitch_deg)
        rows = [
            v
            for v in range(camera.height)
            if (camera.height / 2.0 - v - 0.5) / f * math.cos(pitch) - math.sin(pitch) < 0.0
        ]
        self._first_row = rows[0] if rows else camera.height
        # A point in view at distance r has depth >= r / sqrt(1 + x_max^2 + y_max^2): walls
        # farther than this from the eye are never cut by the near plane.
        corner = math.hypot(1.0, camera.width / (2.0 * f), camera.height / (2.0 * f))
        reach = cfg.near_m * corner
        self._inner_x = cfg.arena_x_m / 2.0 - reach
        self._inner_y = cfg.arena_y_m / 2.0 - reach
        # the mounting the checks above assume (a pose from elsewhere is rendered)
        self._height, self._pitch = cfg.camera_mount_height_m, cfg.camera_pitch_deg
        self._shape = (camera.height - self._first_row, camera.width)
        self._client: int | None = None
        self._body = -1
        self._rgb = (0.0, 0.0, 0.0)
        self._ids = np.zeros(self._shape, dtype=np.int32)  # the floor's id, painted rows
        self._fills: dict[Light, np.ndarray] = {}  # the floor's colour, painted rows

    def attach(
        self,
        client: int,
        body: int,
        rgb: tuple[float, float, float],
        margin_xy: tuple[float, float],
    ) -> None:
        """Take the floor body ``body`` of colour ``rgb`` in ``client`` (just built, shown),
        with ``margin_xy`` a point of its top outside the walls, more than 0.01 m from
        anything else (where the colour probe looks); hide the floor from the renderer when
        painting is enabled."""
        self._client, self._body, self._rgb = client, body, tuple(rgb)
        x, y = margin_xy
        self._probe_view = p.computeViewMatrix(
            (x, y, _PROBE_HEIGHT_M), (x, y, 0.0), (0.0, 1.0, 0.0), physicsClientId=client
        )
        self._ids = np.full(self._shape, body, dtype=np.int32)
        self._fills.clear()
        if self.enabled:
            self._show(False)

    def paints(self, pose: CameraPose) -> bool:
        """Whether the view from ``pose`` gets the floor painted: painting is enabled, and
        the pose is a robot camera's (the config's height and pitch) with its eye inside
        the walls by more than the near plane's reach."""
        x, y, z = pose.eye_xyz
        return (
            self.enabled
            and z == self._height
            and pose.pitch_deg == self._pitch
            and abs(x) < self._inner_x
            and abs(y) < self._inner_y
        )

    def render(self, pose: CameraPose, light: Light) -> tuple[np.ndarray, np.ndarray]:
        """``Camera.render`` of the attached world's view, the floor painted or rendered."""
        camera, client = self._camera, self._client
        if client is None:
            raise RuntimeError("FloorPainter.render called before attach (World.build)")
        if self.paints(pose):
            rgb, seg = camera.render(client, pose, light)
            rows = self._first_row
            if rows < camera.height:  # (no painted rows: a camera that looks up)
                # (cv2.copyTo into the rows' views: a tenth of numpy's masked assignment)
                background = (seg[rows:] == -1).view(np.uint8)
                cv2.copyTo(self._fill(light), background, rgb[rows:])
                cv2.copyTo(self._ids, background, seg[rows:])
            return rgb, seg
        if not self.enabled:  # (the default, on every frame: no context manager)
            return camera.render(client, pose, light)
        with self._floor_shown():
            return camera.render(client, pose, light)

    def _fill(self, light: Light) -> np.ndarray:
        """The painted rows all in the floor's colour under ``light`` (kept per light)."""
        fill = self._fills.get(light)
        if fill is None:
            if len(self._fills) >= 16:  # lights that change every frame (the evaluator's)
                self._fills.clear()
            channels = self.colour(light)
            fill = cv2.merge([np.full(self._shape, c, dtype=np.uint8) for c in channels])
            self._fills[light] = fill
        return fill

    def colour(self, light: Light) -> tuple[int, int, int]:
        """The colour TinyRenderer gives the floor under ``light``: a 2 x 2 render of it,
        shown for the render, from ``_PROBE_HEIGHT_M`` above its margin outside the walls
        (a 10 degree view: a patch of about 1 cm)."""
        with self._floor_shown():
            rgba, seg = render_tiny(
                self._client, _PROBE_SIZE, _PROBE_SIZE, self._probe_view, _PROBE_PROJECTION, light
            )
        pixels = rgba.reshape(-1, 4)[:, :3]
        if not (seg == self._body).all() or not (pixels == pixels[0]).all():
            raise RuntimeError(
                "the floor probe did not render one floor colour: "
                f"pixels {pixels.tolist()}, mask {seg.ravel().tolist()}"
            )
        return tuple(pixels[0].tolist())

    @contextlib.contextmanager
    def _floor_shown(self) -> Iterator[None]:
        """The floor shown to the renderer inside the block (it is hidden while painting is
        enabled; otherwise it is always shown and nothing changes)."""
        if not self.enabled:
            yield
            return
        self._show(True)
        try:
            yield
        finally:
            self._show(False)

    def _show(self, shown: bool) -> None:
        r, g, b = self._rgb
        p.changeVisualShape(
            self._body, -1, rgbaColor=[r, g, b, 1.0 if shown else 0.0], physicsClientId=self._client
        )
