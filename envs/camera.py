"""A robot's forward camera: intrinsics computed once, the view derived from the body pose.

The pinhole model (``fusion.CameraModel``) and the PyBullet matrices describe the same
camera: vertical field of view ``fov_deg``, square pixels, principal point at the image
centre, pixel rows growing downward. ``tests/envs/test_camera.py`` checks that a world point
projected with the model lands on the pixel where PyBullet draws it.
"""

from __future__ import annotations

import cv2
import numpy as np
import pybullet as p

from envs.config import EnvConfig
from envs.layout import Light
from fusion import CameraModel, CameraPose


class Camera:
    """Forward camera mounted on a robot (same mounting for every robot)."""

    def __init__(self, cfg: EnvConfig) -> None:
        self.model = CameraModel(
            cfg.image_width, cfg.image_height, cfg.fov_deg, cfg.near_m, cfg.far_m
        )
        self.width = cfg.image_width
        self.height = cfg.image_height
        self.mount_forward_m = cfg.camera_mount_forward_m
        self.mount_height_m = cfg.camera_mount_height_m
        self.pitch_deg = cfg.camera_pitch_deg
        self.projection_matrix = p.computeProjectionMatrixFOV(
            cfg.fov_deg, cfg.image_width / cfg.image_height, cfg.near_m, cfg.far_m
        )

    def pose(self, x: float, y: float, yaw: float) -> CameraPose:
        """Camera pose for a robot at (x, y) with heading ``yaw`` (rad)."""
        eye = (
            x + self.mount_forward_m * np.cos(yaw),
            y + self.mount_forward_m * np.sin(yaw),
            self.mount_height_m,
        )
        return CameraPose(eye, float(yaw), self.pitch_deg)

    def view_matrix(self, pose: CameraPose) -> tuple[float, ...]:
        _, up, forward = pose.basis
        eye = pose.eye
        return p.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), up.tolist())

    def render(self, client: int, pose: CameraPose, light: Light) -> tuple[np.ndarray, np.ndarray]:
        """RGB image (H, W, 3) uint8 and segmentation mask (H, W) int32 (body id, -1 = none)."""
        rgba, seg = render_tiny(
            client, self.width, self.height, self.view_matrix(pose), self.projection_matrix, light
        )
        # (cvtColor drops the alpha channel ~30x faster than a strided numpy copy)
        return cv2.cvtColor(rgba, cv2.COLOR_RGBA2RGB), seg


def render_tiny(
    client: int,
    width: int,
    height: int,
    view_matrix: tuple[float, ...],
    projection_matrix: tuple[float, ...],
    light: Light,
) -> tuple[np.ndarray, np.ndarray]:
    """TinyRenderer's RGBA image (H, W, 4) uint8 and segmentation mask (H, W) int32 of one
    view under ``light``, no shadows: how the env calls ``getCameraImage``."""
    _, _, rgba, _, seg = p.getCameraImage(
        width,
        height,
        view_matrix,
        projection_matrix,
        renderer=p.ER_TINY_RENDERER,
        shadow=0,
        lightDirection=light.direction,
        lightColor=light.colour,
        lightAmbientCoeff=light.ambient,
        lightDiffuseCoeff=light.diffuse,
        lightSpecularCoeff=light.specular,
        physicsClientId=client,
    )
    rgba = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)
    return rgba, np.asarray(seg, dtype=np.int32).reshape(height, width)
