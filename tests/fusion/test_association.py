"""Camera geometry (hand-computed, round trips, PyBullet's matrices) and region association."""

import math

import numpy as np
import pytest

from fusion import (
    CameraModel,
    CameraPose,
    associate,
    boxes_to_ground,
    boxes_to_ground_many,
    pixels_to_ground,
    project_points,
    project_points_many,
)

# Non-square on purpose, so a swapped width/height shows.
MODEL = CameraModel(width=160, height=120, fov_deg=60.0, near_m=0.05, far_m=30.0)


# ---------------------------------------------------------------- camera model


def test_camera_model_intrinsics():
    assert MODEL.focal_px == pytest.approx(60.0 / math.tan(math.radians(30.0)), abs=1e-12)
    assert MODEL.principal_point == (80.0, 60.0)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("width", 0),
        ("width", 64.0),
        ("height", -3),
        ("fov_deg", 0.0),
        ("fov_deg", 180.0),
        ("near_m", 0.0),
        ("far_m", 0.01),
        ("far_m", math.inf),
    ],
)
def test_camera_model_rejects_bad_fields(field, value):
    kwargs = {"width": 160, "height": 120, "fov_deg": 60.0, "near_m": 0.05, "far_m": 30.0}
    kwargs[field] = value
    with pytest.raises(ValueError, match=field) as info:
        CameraModel(**kwargs)
    assert repr(value) in str(info.value)


def test_camera_pose_rejects_bad_fields():
    with pytest.raises(ValueError, match="eye_xyz"):
        CameraPose((0.0, 1.0), 0.0, 10.0)
    with pytest.raises(ValueError, match="yaw_rad"):
        CameraPose((0.0, 0.0, 1.0), math.nan, 10.0)
    with pytest.raises(ValueError, match="pitch_deg"):
        CameraPose((0.0, 0.0, 1.0), 0.0, 91.0)


def test_camera_basis_is_orthonormal_and_right_handed():
    pose = CameraPose((0.3, -1.0, 0.4), 2.1, 17.0)
    right, up, forward = pose.basis
    np.testing.assert_allclose(pose.basis @ pose.basis.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(np.cross(right, forward), up, atol=1e-12)
    assert up[2] > 0.0


# ---------------------------------------------------------------- hand-computed cases


@pytest.mark.parametrize(
    ("eye", "yaw", "expected"),
    [
        ((0.0, 0.0, 1.0), 0.0, (1.0, 0.0)),
        ((0.0, 0.0, 1.0), math.pi / 2, (0.0, 1.0)),
        ((2.0, 3.0, 1.0), math.pi, (1.0, 3.0)),
    ],
)
def test_image_centre_hits_ground_one_metre_ahead_at_45_deg(eye, yaw, expected):
    pose = CameraPose(eye, yaw, 45.0)
    ground = pixels_to_ground([MODEL.principal_point], MODEL, pose)
    np.testing.assert_allclose(ground[0], expected, atol=1e-12)


def test_project_hand_computed_pixel_centre():
    # fov 90 on a 4 x 2 image: f = 1 px, principal point (2, 1). Camera at 1 m looking
    # along +x: right = -y, up = +z. The point (2, -1, 0) is 1 m right, 1 m below, 2 m
    # deep: u = 2 + 1/2, v = 1 + 1/2, the centre of pixel (row 1, column 2).
    model = CameraModel(width=4, height=2, fov_deg=90.0, near_m=0.1, far_m=10.0)
    pose = CameraPose((0.0, 0.0, 1.0), 0.0, 0.0)
    uv, depth = project_points([[2.0, -1.0, 0.0]], model, pose)
    np.testing.assert_allclose(uv, [[2.5, 1.5]], atol=1e-12)
    np.testing.assert_allclose(depth, [2.0], atol=1e-12)


def test_pixels_to_ground_hand_computed_and_horizon():
    model = CameraModel(width=4, height=2, fov_deg=90.0, near_m=0.1, far_m=10.0)
    pose = CameraPose((0.0, 0.0, 1.0), 0.0, 0.0)
    # Bottom image edge (v = 2) looks 45 deg down: ground at 1 m. The horizon row (v = 1)
    # and rows above it never meet the ground; a NaN pixel gives a NaN row.
    ground = pixels_to_ground(
        [[2.0, 2.0], [4.0, 2.0], [2.0, 1.0], [2.0, 0.5], [np.nan, 1.5]], model, pose
    )
    np.testing.assert_allclose(ground[0], [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(ground[1], [1.0, -2.0], atol=1e-12)  # u = 4: 2 f to the right
    assert np.isnan(ground[2:]).all()


def test_ground_plane_height_and_camera_below_it():
    pose = CameraPose((0.0, 0.0, 1.5), 0.0, 45.0)
    ground = pixels_to_ground([MODEL.principal_point], MODEL, pose, ground_z=0.5)
    np.testing.assert_allclose(ground[0], [1.0, 0.0], atol=1e-12)
    high = pixels_to_ground([MODEL.principal_point], MODEL, pose, ground_z=2.0)
    assert np.isnan(high).all()  # the plane is above the eye and the ray goes down


def test_points_behind_camera_have_nan_pixels():
    pose = CameraPose((0.0, 0.0, 1.0), 0.0, 0.0)
    uv, depth = project_points([[-1.0, 0.0, 1.0], [1.0, 0.0, 1.0]], MODEL, pose)
    assert np.isnan(uv[0]).all() and depth[0] == pytest.approx(-1.0)
    np.testing.assert_allclose(uv[1], MODEL.principal_point, atol=1e-12)


def test_boxes_to_ground_uses_bottom_centre():
    model = CameraModel(width=4, height=2, fov_deg=90.0, near_m=0.1, far_m=10.0)
    pose = CameraPose((0.0, 0.0, 1.0), 0.0, 0.0)
    boxes = np.array([[1.5, 0.0, 1.0, 2.0], [3.0, 1.0, 2.0, 1.0]])
    expected = pixels_to_ground([[2.0, 2.0], [4.0, 2.0]], model, pose)
    np.testing.assert_allclose(boxes_to_ground(boxes, model, pose), expected, atol=1e-12)
    np.testing.assert_allclose(expected, [[1.0, 0.0], [1.0, -2.0]], atol=1e-12)


def test_project_points_many_equals_each_camera():
    rng = np.random.default_rng(5)
    points = rng.uniform(-3, 3, size=(7, 3))
    poses = [
        CameraPose((rng.uniform(-1, 1), rng.uniform(-1, 1), 0.4), rng.uniform(-3, 3), 10.0)
        for _ in range(3)
    ]
    uv, depth = project_points_many(points, MODEL, poses)
    assert uv.shape == (3, 7, 2) and depth.shape == (3, 7)
    for k, pose in enumerate(poses):
        one_uv, one_depth = project_points(points, MODEL, pose)
        np.testing.assert_array_equal(uv[k], one_uv)  # NaN (behind the camera) alike
        np.testing.assert_array_equal(depth[k], one_depth)
    assert (depth <= 0).any() and np.isnan(uv[depth <= 0]).all()
    none_uv, none_depth = project_points_many(points, MODEL, [])
    assert none_uv.shape == (0, 7, 2) and none_depth.shape == (0, 7)


def test_boxes_to_ground_many_equals_each_camera_bit_for_bit():
    rng = np.random.default_rng(8)
    poses = [
        CameraPose((rng.uniform(-2, 2), rng.uniform(-2, 2), 0.3), rng.uniform(-3, 3), 15.0)
        for _ in range(3)
    ]
    boxes = [
        np.column_stack(
            [
                rng.uniform(0, 150, n),
                rng.uniform(0, 110, n),
                rng.uniform(2, 30, n),
                rng.uniform(2, 30, n),
            ]
        )
        for n in (4, 0, 2)
    ]
    boxes[0][0, 1] = -40.0  # bottom edge above the horizon: a NaN row
    points, eyes = boxes_to_ground_many(boxes, MODEL, poses, ground_z=0.05)
    assert points.shape == (6, 2) and eyes.shape == (6, 3)
    expected = np.vstack(
        [boxes_to_ground(b, MODEL, p, ground_z=0.05) for b, p in zip(boxes, poses, strict=True)]
    )
    np.testing.assert_array_equal(points, expected)  # NaN rows in the same places
    assert np.isnan(points[0]).all()
    np.testing.assert_array_equal(eyes, np.repeat([p.eye for p in poses], [4, 0, 2], axis=0))
    # the plain-float path (small batches, above) and the array path (large ones) agree
    many = [
        np.column_stack(
            [
                rng.uniform(-20, 170, n),
                rng.uniform(-60, 130, n),
                rng.uniform(1, 40, n),
                rng.uniform(1, 40, n),
            ]
        )
        for n in (15, 20, 5)
    ]
    big, _ = boxes_to_ground_many(many, MODEL, poses, ground_z=0.05)
    small = np.vstack(
        [
            boxes_to_ground_many([b[i : i + 1]], MODEL, [p], ground_z=0.05)[0]
            for b, p in zip(many, poses, strict=True)
            for i in range(len(b))
        ]
    )
    assert np.isnan(big).any() and not np.isnan(big).all()
    np.testing.assert_array_equal(big, small)
    empty, no_eyes = boxes_to_ground_many([np.zeros((0, 4))], MODEL, poses[:1])
    assert empty.shape == (0, 2) and no_eyes.shape == (0, 3)
    with pytest.raises(ValueError, match="same length"):
        boxes_to_ground_many(boxes, MODEL, poses[:2])
    with pytest.raises(ValueError, match=r"boxes\[1\]"):
        boxes_to_ground_many([boxes[0], np.zeros((2, 3))], MODEL, poses[:2])


# ---------------------------------------------------------------- differential tests


def test_ground_round_trip_project_then_back_project():
    rng = np.random.default_rng(1)
    for _ in range(20):
        pose = CameraPose(
            (rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(0.2, 2.0)),
            rng.uniform(-math.pi, math.pi),
            rng.uniform(5.0, 60.0),
        )
        right, up, forward = pose.basis
        heading = np.array([forward[0], forward[1]]) / np.hypot(forward[0], forward[1])
        side = np.array([-heading[1], heading[0]])
        ahead = rng.uniform(0.5, 5.0, size=30)
        lateral = rng.uniform(-0.3, 0.3, size=30) * ahead
        xy = np.asarray(pose.eye_xyz[:2]) + ahead[:, None] * heading + lateral[:, None] * side
        world = np.column_stack([xy, np.zeros(30)])
        uv, depth = project_points(world, MODEL, pose)
        assert (depth > 0).all()
        np.testing.assert_allclose(pixels_to_ground(uv, MODEL, pose), xy, atol=1e-9)


def test_pixel_round_trip_back_project_then_project():
    rng = np.random.default_rng(2)
    pose = CameraPose((0.5, -0.2, 0.32), 0.7, 20.0)
    uv = np.column_stack([rng.uniform(0, MODEL.width, 50), rng.uniform(70, MODEL.height, 50)])
    ground = pixels_to_ground(uv, MODEL, pose)
    assert np.isfinite(ground).all()
    back, _ = project_points(np.column_stack([ground, np.zeros(50)]), MODEL, pose)
    np.testing.assert_allclose(back, uv, atol=1e-9)


def test_projection_matches_pybullet_matrices():
    # The simulator renders with computeViewMatrix / computeProjectionMatrixFOV (world z up):
    # our pinhole must put every point on the same pixel (row 0 at the top of the image).
    pybullet = pytest.importorskip("pybullet")
    rng = np.random.default_rng(3)
    for _ in range(10):
        eye = np.array([rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(0.2, 1.5)])
        pose = CameraPose(tuple(eye), rng.uniform(-math.pi, math.pi), rng.uniform(-30, 60))
        forward = pose.basis[2]
        view = (
            np.array(pybullet.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), [0, 0, 1]))
            .reshape(4, 4)
            .T
        )
        proj = (
            np.array(
                pybullet.computeProjectionMatrixFOV(
                    MODEL.fov_deg, MODEL.width / MODEL.height, MODEL.near_m, MODEL.far_m
                )
            )
            .reshape(4, 4)
            .T
        )
        pixels = np.column_stack([rng.uniform(0, 160, 20), rng.uniform(0, 120, 20)])
        depth = rng.uniform(0.5, 8.0, 20)
        right, up, _ = pose.basis
        a = (pixels[:, 0] - 80.0) / MODEL.focal_px
        b = (pixels[:, 1] - 60.0) / MODEL.focal_px
        world = eye + depth[:, None] * (forward + a[:, None] * right - b[:, None] * up)
        clip = (proj @ view @ np.column_stack([world, np.ones(20)]).T).T
        ndc = clip[:, :3] / clip[:, 3:4]
        expected = np.column_stack(
            [(ndc[:, 0] + 1) / 2 * MODEL.width, (1 - ndc[:, 1]) / 2 * MODEL.height]
        )
        uv, got_depth = project_points(world, MODEL, pose)
        np.testing.assert_allclose(uv, expected, atol=2e-3)  # pybullet works in float32
        np.testing.assert_allclose(uv, pixels, atol=1e-9)
        np.testing.assert_allclose(
            got_depth, -(view @ np.column_stack([world, np.ones(20)]).T)[2], rtol=1e-5
        )


# ---------------------------------------------------------------- association


def test_associate_merges_nearby_points_of_different_robots():
    result = associate([[[0.0, 0.0], [3.0, 3.0]], [[0.2, 0.0]]], radius_m=0.5)
    np.testing.assert_array_equal(result.members, [[0, 0], [1, -1]])
    np.testing.assert_allclose(result.centres, [[0.1, 0.0], [3.0, 3.0]], atol=1e-12)
    assert result.num_regions == 2


def test_associate_one_candidate_per_robot_higher_priority_kept():
    # Robot 0 sees two candidates 0.1 m apart. Order: r0c1 (0.9) seeds region 0, r1c0 (0.5)
    # joins it, r0c0 (0.2) cannot (robot 0 is there already) and starts region 1.
    points = [[[0.0, 0.0], [0.1, 0.0]], [[0.05, 0.0]]]
    result = associate(points, radius_m=0.5, priorities=[[0.2, 0.9], [0.5]])
    np.testing.assert_array_equal(result.members, [[1, 0], [0, -1]])
    np.testing.assert_allclose(result.centres, [[0.075, 0.0], [0.0, 0.0]], atol=1e-12)


def test_associate_ignores_nan_rows():
    points = [[[np.nan, np.nan], [1.0, 1.0]], [[np.nan, 0.0]], [[1.1, 1.0], [np.inf, 0.0]]]
    result = associate(points, radius_m=0.5)
    np.testing.assert_array_equal(result.members, [[1, -1, 0]])
    np.testing.assert_allclose(result.centres, [[1.05, 1.0]], atol=1e-12)


def test_associate_order_without_priorities_is_robot_then_candidate():
    result = associate([[[5.0, 0.0]], [[0.0, 0.0], [9.0, 0.0]]], radius_m=0.5)
    np.testing.assert_allclose(result.centres, [[5.0, 0.0], [0.0, 0.0], [9.0, 0.0]])
    np.testing.assert_array_equal(result.members, [[0, -1], [-1, 0], [-1, 1]])


def test_associate_distance_tie_goes_to_lowest_region():
    result = associate(
        [[[0.0, 0.0]], [[1.0, 0.0]], [[0.5, 0.0]]], radius_m=0.6, priorities=[[2.0], [1.0], [0.0]]
    )
    # Robots 0 and 1 are 1 m apart (two regions); robot 2 is 0.5 m from both.
    np.testing.assert_array_equal(result.members, [[0, -1, 0], [-1, 0, -1]])


def test_associate_invariants_on_random_scenes():
    rng = np.random.default_rng(4)
    for _ in range(50):
        points = []
        for _ in range(3):
            p = rng.uniform(0, 3, size=(rng.integers(0, 6), 2))
            p[rng.random(len(p)) < 0.2] = np.nan
            points.append(p)
        priorities = [rng.normal(size=len(p)) for p in points]
        result = associate(points, radius_m=0.7, priorities=priorities)
        again = associate(points, radius_m=0.7, priorities=priorities)
        np.testing.assert_array_equal(result.members, again.members)
        assert result.members.shape == (result.num_regions, 3)
        assert ((result.members >= 0).sum(axis=1) >= 1).all()
        for j, p in enumerate(points):
            column = result.members[:, j]
            used = np.sort(column[column >= 0])
            finite = np.flatnonzero(np.isfinite(p).all(axis=1))
            np.testing.assert_array_equal(used, finite)  # each finite once, NaN never
        for m in range(result.num_regions):
            rows = [points[j][i] for j, i in enumerate(result.members[m]) if i >= 0]
            np.testing.assert_allclose(result.centres[m], np.mean(rows, axis=0), atol=1e-12)


def _reference_associate(points, radius_m, priorities):
    # The greedy clustering of ``associate`` written plainly with arrays (a differential
    # reference for its float-list implementation).
    order = sorted(
        (-float(priorities[j][i]), j, i)
        for j, p in enumerate(points)
        for i in range(len(p))
        if np.isfinite(p[i]).all()
    )
    sums, counts, rows = [], [], []
    for _, j, i in order:
        point = np.asarray(points[j][i], dtype=np.float64)
        best, best_d = -1, math.inf
        for m, row in enumerate(rows):
            d = float(np.hypot(*(sums[m] / counts[m] - point)))
            if row[j] == -1 and d <= radius_m and d < best_d:
                best, best_d = m, d
        if best == -1:
            sums.append(point.copy())
            counts.append(1)
            rows.append([-1] * len(points))
            best = len(rows) - 1
        else:
            sums[best] = sums[best] + point
            counts[best] += 1
        rows[best][j] = i
    return np.array([s / c for s, c in zip(sums, counts, strict=True)]), np.array(rows)


def test_associate_equals_plain_array_reference():
    rng = np.random.default_rng(11)
    for _ in range(200):
        points = [rng.uniform(0, 2, size=(rng.integers(0, 5), 2)) for _ in range(3)]
        for p in points:
            p[rng.random(len(p)) < 0.15] = np.nan
        priorities = [
            np.where(rng.random(len(p)) < 0.2, np.inf, rng.normal(size=len(p))) for p in points
        ]
        result = associate(points, radius_m=0.6, priorities=priorities)
        centres, members = _reference_associate(points, 0.6, priorities)
        if result.num_regions == 0:
            assert len(members) == 0
            continue
        np.testing.assert_array_equal(result.members, members)
        np.testing.assert_array_equal(result.centres, centres)  # bit for bit


def test_associate_empty_and_validation():
    empty = associate([np.zeros((0, 2)), np.zeros((0, 2))], radius_m=0.5)
    assert empty.centres.shape == (0, 2) and empty.members.shape == (0, 2)
    with pytest.raises(ValueError, match="radius_m"):
        associate([[[0.0, 0.0]]], radius_m=-1.0)
    with pytest.raises(ValueError, match="priorities"):
        associate([[[0.0, 0.0]]], radius_m=1.0, priorities=[[np.nan]])
    with pytest.raises(ValueError, match=r"robot_points\[0\]"):
        associate([[0.0, 0.0, 0.0]], radius_m=1.0)


def test_associate_distances_beyond_the_largest_float_are_infinite():
    # 1.5e308 m apart on each axis: the distance overflows to np.hypot's inf, so the points
    # are never joined, however large the (finite) radius
    points = [np.array([[7.5e307, 7.5e307]]), np.array([[-7.5e307, -7.5e307]])]
    with np.errstate(over="ignore"):
        assert np.hypot(1.5e308, 1.5e308) == np.inf
    result = associate(points, radius_m=1.7e308)
    np.testing.assert_array_equal(result.members, [[0, -1], [-1, 0]])
    near = [np.array([[5e307, 5e307]]), np.array([[-5e307, -5e307]])]  # 1.41e308 apart
    np.testing.assert_array_equal(associate(near, radius_m=1.7e308).members, [[0, 0]])
