"""PyBullet bodies built from primitive shapes only (boxes, cylinders, spheres).

Mesh URDFs and textured planes make TinyRenderer several times slower, so everything here
is a primitive. Bodies are static (mass 0) and moved kinematically by the world.
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from envs.layout import (
    CAR_BODY_TOP_M,
    CAR_CABIN_TOP_M,
    CAR_HALF_LENGTH_M,
    CAR_HALF_WIDTH_M,
    CAR_WHEEL_RADIUS_M,
    ObjectSpec,
)

_IDENTITY = (0.0, 0.0, 0.0, 1.0)
WHEEL_RGB = (0.08, 0.08, 0.08)
ROBOT_RGB = (0.22, 0.24, 0.3)
ROBOT_HEIGHT_M = 0.22


def _rgba(rgb: tuple[float, float, float]) -> list[float]:
    return [float(rgb[0]), float(rgb[1]), float(rgb[2]), 1.0]


def make_box(
    client: int,
    half: tuple[float, float, float],
    pos: tuple[float, float, float],
    rgb: tuple[float, float, float],
    yaw: float = 0.0,
) -> int:
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
    vis = p.createVisualShape(
        p.GEOM_BOX, halfExtents=half, rgbaColor=_rgba(rgb), physicsClientId=client
    )
    return p.createMultiBody(
        0, col, vis, pos, p.getQuaternionFromEuler((0, 0, yaw)), physicsClientId=client
    )


def make_cylinder(
    client: int,
    radius: float,
    height: float,
    pos: tuple[float, float, float],
    rgb: tuple[float, float, float],
) -> int:
    col = p.createCollisionShape(
        p.GEOM_CYLINDER, radius=radius, height=height, physicsClientId=client
    )
    vis = p.createVisualShape(
        p.GEOM_CYLINDER, radius=radius, length=height, rgbaColor=_rgba(rgb), physicsClientId=client
    )
    return p.createMultiBody(0, col, vis, pos, _IDENTITY, physicsClientId=client)


def make_sphere(
    client: int, radius: float, pos: tuple[float, float, float], rgb: tuple[float, float, float]
) -> int:
    col = p.createCollisionShape(p.GEOM_SPHERE, radius=radius, physicsClientId=client)
    vis = p.createVisualShape(
        p.GEOM_SPHERE, radius=radius, rgbaColor=_rgba(rgb), physicsClientId=client
    )
    return p.createMultiBody(0, col, vis, pos, _IDENTITY, physicsClientId=client)


def make_car(client: int, rgb: tuple[float, float, float], x: float, y: float, yaw: float) -> int:
    """A toy car: body box (base), cabin box and four black wheels as fixed links.

    The base frame sits on the ground at the car's centre, x forward.
    """
    body_half_z = (CAR_BODY_TOP_M - CAR_WHEEL_RADIUS_M) / 2 + 0.02
    body_z = CAR_BODY_TOP_M - body_half_z
    body_half = (CAR_HALF_LENGTH_M, CAR_HALF_WIDTH_M, body_half_z)
    base_col = p.createCollisionShape(
        p.GEOM_BOX,
        halfExtents=body_half,
        collisionFramePosition=(0, 0, body_z),
        physicsClientId=client,
    )
    base_vis = p.createVisualShape(
        p.GEOM_BOX,
        halfExtents=body_half,
        rgbaColor=_rgba(rgb),
        visualFramePosition=(0, 0, body_z),
        physicsClientId=client,
    )
    cabin_half = (0.12, CAR_HALF_WIDTH_M - 0.02, (CAR_CABIN_TOP_M - CAR_BODY_TOP_M) / 2)
    cabin_pos = (-0.04, 0.0, CAR_BODY_TOP_M + cabin_half[2])
    cabin_col = p.createCollisionShape(p.GEOM_BOX, halfExtents=cabin_half, physicsClientId=client)
    # Slightly darker cabin, as windows would be.
    cabin_vis = p.createVisualShape(
        p.GEOM_BOX,
        halfExtents=cabin_half,
        rgbaColor=_rgba(tuple(0.75 * c for c in rgb)),
        physicsClientId=client,
    )
    wheel_quat = p.getQuaternionFromEuler((np.pi / 2, 0, 0))
    wheel_vis = p.createVisualShape(
        p.GEOM_CYLINDER,
        radius=CAR_WHEEL_RADIUS_M,
        length=0.05,
        rgbaColor=_rgba(WHEEL_RGB),
        visualFrameOrientation=wheel_quat,
        physicsClientId=client,
    )
    wx, wy = CAR_HALF_LENGTH_M - 0.08, CAR_HALF_WIDTH_M + 0.005
    wheel_pos = [
        (wx, wy, CAR_WHEEL_RADIUS_M),
        (wx, -wy, CAR_WHEEL_RADIUS_M),
        (-wx, wy, CAR_WHEEL_RADIUS_M),
        (-wx, -wy, CAR_WHEEL_RADIUS_M),
    ]
    n_links = 5
    return p.createMultiBody(
        baseMass=0,
        baseCollisionShapeIndex=base_col,
        baseVisualShapeIndex=base_vis,
        basePosition=(x, y, 0.0),
        baseOrientation=p.getQuaternionFromEuler((0, 0, yaw)),
        linkMasses=[0] * n_links,
        linkCollisionShapeIndices=[cabin_col] + [-1] * 4,
        linkVisualShapeIndices=[cabin_vis] + [wheel_vis] * 4,
        linkPositions=[cabin_pos] + wheel_pos,
        linkOrientations=[_IDENTITY] * n_links,
        linkInertialFramePositions=[(0, 0, 0)] * n_links,
        linkInertialFrameOrientations=[_IDENTITY] * n_links,
        linkParentIndices=[0] * n_links,
        linkJointTypes=[p.JOINT_FIXED] * n_links,
        linkJointAxis=[(0, 0, 1)] * n_links,
        physicsClientId=client,
    )


def base_height(spec: ObjectSpec) -> float:
    """Height of the body's base frame above the ground (cars sit on their base frame)."""
    if spec.shape == "box":
        return spec.size[2]
    if spec.shape == "cylinder":
        return spec.size[1] / 2
    if spec.shape == "sphere":
        return spec.size[0]
    return 0.0


def make_object(client: int, spec: ObjectSpec) -> int:
    """Create the PyBullet body of a layout object; returns its unique id."""
    if spec.shape == "car":
        return make_car(client, spec.rgb, spec.x, spec.y, spec.yaw)
    if spec.shape == "box":
        return make_box(client, spec.size, (spec.x, spec.y, base_height(spec)), spec.rgb, spec.yaw)
    if spec.shape == "cylinder":
        return make_cylinder(
            client, spec.size[0], spec.size[1], (spec.x, spec.y, base_height(spec)), spec.rgb
        )
    if spec.shape == "sphere":
        return make_sphere(client, spec.size[0], (spec.x, spec.y, base_height(spec)), spec.rgb)
    raise ValueError(f"unknown shape {spec.shape!r} for object {spec.name!r}")


def make_robot(client: int, radius: float, x: float, y: float, yaw: float) -> int:
    """A camera robot: a cylinder body with a small camera box on its front."""
    col = p.createCollisionShape(
        p.GEOM_CYLINDER,
        radius=radius,
        height=ROBOT_HEIGHT_M,
        collisionFramePosition=(0, 0, ROBOT_HEIGHT_M / 2),
        physicsClientId=client,
    )
    vis = p.createVisualShape(
        p.GEOM_CYLINDER,
        radius=radius,
        length=ROBOT_HEIGHT_M,
        rgbaColor=_rgba(ROBOT_RGB),
        visualFramePosition=(0, 0, ROBOT_HEIGHT_M / 2),
        physicsClientId=client,
    )
    head_half = (0.04, 0.05, 0.04)
    head_col = p.createCollisionShape(p.GEOM_BOX, halfExtents=head_half, physicsClientId=client)
    head_vis = p.createVisualShape(
        p.GEOM_BOX, halfExtents=head_half, rgbaColor=_rgba((0.1, 0.1, 0.12)), physicsClientId=client
    )
    return p.createMultiBody(
        baseMass=0,
        baseCollisionShapeIndex=col,
        baseVisualShapeIndex=vis,
        basePosition=(x, y, 0.0),
        baseOrientation=p.getQuaternionFromEuler((0, 0, yaw)),
        linkMasses=[0],
        linkCollisionShapeIndices=[head_col],
        linkVisualShapeIndices=[head_vis],
        linkPositions=[(radius - 0.02, 0.0, ROBOT_HEIGHT_M + 0.04)],
        linkOrientations=[_IDENTITY],
        linkInertialFramePositions=[(0, 0, 0)],
        linkInertialFrameOrientations=[_IDENTITY],
        linkParentIndices=[0],
        linkJointTypes=[p.JOINT_FIXED],
        linkJointAxis=[(0, 0, 1)],
        physicsClientId=client,
    )
