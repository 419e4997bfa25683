import numpy as np
import pytest

from envs.geometry import (
    Obstacles,
    Path,
    circle_collides,
    circle_gap,
    circle_rect_distance,
    unicycle_step,
)
from tests.envs.helpers import random_scene


def test_unicycle_straight_and_arc():
    x, y, yaw = unicycle_step(1.0, 2.0, np.pi / 2, 0.5, 0.0, 0.2)
    assert (x, y, yaw) == pytest.approx((1.0, 2.1, np.pi / 2))
    # Quarter circle of radius v / w = 1: speed pi/2, turn rate pi/2, for 1 s, from the
    # origin facing +x, ends at (1, 1) facing +y.
    x, y, yaw = unicycle_step(0.0, 0.0, 0.0, np.pi / 2, np.pi / 2, 1.0)
    assert (x, y, yaw) == pytest.approx((1.0, 1.0, np.pi / 2))
    # Turning in place does not translate.
    assert unicycle_step(0.3, 0.4, 0.0, 0.0, 1.0, 0.5)[:2] == pytest.approx((0.3, 0.4))


def test_circle_rect_distance_hand_computed():
    rects = np.array([[0.0, 0.0, 1.0, 0.5, 0.0], [0.0, 0.0, 1.0, 0.5, np.pi / 2]])
    d = circle_rect_distance(2.0, 1.5, rects)
    assert d[0] == pytest.approx(np.hypot(1.0, 1.0))  # corner (1, 0.5)
    assert d[1] == pytest.approx(np.hypot(1.5, 0.5))  # rotated: corner (0.5, 1)
    assert circle_rect_distance(0.2, 0.1, rects[:1])[0] == 0.0


def test_circle_collides():
    obs = Obstacles(np.array([[0.0, 0.0, 1.0, 0.5, 0.0]]), np.array([[5.0, 0.0, 0.5]]))
    assert circle_collides(1.1, 0.0, 0.2, obs)
    assert not circle_collides(1.3, 0.0, 0.2, obs)
    assert circle_collides(4.4, 0.0, 0.2, obs)
    assert circle_collides(9.0, 0.0, 0.2, obs, others=np.array([[9.3, 0.0, 0.2]]))


def test_circle_gap_hand_computed():
    obs = Obstacles(np.array([[0.0, 0.0, 1.0, 0.5, 0.0]]), np.array([[5.0, 0.0, 0.5]]))
    # circle r 0.2 at (1.5, 0): the rectangle's edge x = 1 is 0.5 away, its gap 0.3; the
    # round obstacle 3.5 - 0.7 = 2.8; a circle of others at (1.5, 0.4) r 0.1: 0.4 - 0.3 = 0.1
    assert circle_gap(1.5, 0.0, 0.2, obs, np.zeros((0, 3))) == pytest.approx(0.3)
    assert circle_gap(1.5, 0.0, 0.2, obs, np.array([[1.5, 0.4, 0.1]])) == pytest.approx(0.1)
    assert circle_gap(4.0, 0.0, 0.2, obs, np.zeros((0, 3))) == pytest.approx(0.3)  # 1 - 0.7
    assert circle_gap(0.0, 0.0, 0.2, Obstacles.empty(), np.zeros((0, 3))) == np.inf


def test_circle_gap_is_negative_exactly_where_circle_collides():
    """Differential check on random scenes: the gap's sign is the collision test's."""
    rng = np.random.default_rng(5)
    for _ in range(300):
        obs, others = random_scene(rng)
        x, y = rng.uniform(-2.5, 2.5, 2)
        gap = circle_gap(x, y, 0.15, obs, others)
        assert (gap < 0) == circle_collides(x, y, 0.15, obs, others)


def test_path_pose_and_distance():
    path = Path(np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]]), closed=False)
    assert path.length == pytest.approx(4.0)
    assert path.pose(1.0) == pytest.approx((1.0, 0.0, 0.0))
    assert path.pose(3.0) == pytest.approx((2.0, 1.0, np.pi / 2))
    assert path.pose(10.0)[:2] == pytest.approx((2.0, 2.0))  # open paths stop at the end
    loop = Path(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]), closed=True)
    assert loop.length == pytest.approx(4.0)
    assert loop.pose(4.5)[:2] == pytest.approx((0.5, 0.0))
    assert path.distance_to(np.array([1.0, 3.0]), np.array([1.0, 1.0])) == pytest.approx([1, 1])
