"""The proximity ring (``EnvConfig.range_beams``): ray distances by hand and against a
point test, the world's readings, the observation columns, and a policy trained with a
ring that is evaluated with it."""

import numpy as np
import pytest

import envs
from envs import observations as obs_table
from envs.geometry import Obstacles, circle_collides, ray_distances
from envs.layout import FIXED_LIGHT, Layout
from envs.world import World
from tests.envs.helpers import random_scene
from tests.envs.test_world import _target

RECT = np.array([[0.0, 0.0, 1.0, 0.5, 0.0]])  # 2 m x 1 m round the origin


def test_ray_distances_by_hand():
    obs = Obstacles(RECT, np.array([[5.0, 0.0, 0.5]]))
    none = np.zeros((0, 3))
    # from (3, 0): back to the rectangle's face x = 1 is 2 m, ahead to the disc 1.5 m
    d = ray_distances(3.0, 0.0, np.array([np.pi, 0.0, np.pi / 2]), obs, none)
    assert d[0] == pytest.approx(2.0)
    assert d[1] == pytest.approx(1.5)
    assert d[2] == np.inf
    # diagonally from (2, 1.5) to the corner (1, 0.5): sqrt(2)
    assert ray_distances(2.0, 1.5, np.array([-3 * np.pi / 4]), obs, none)[0] == pytest.approx(
        np.sqrt(2.0)
    )
    # the rectangle turned by 90 degrees reaches y = 1; a ray from inside reads 0
    turned = Obstacles(np.array([[0.0, 0.0, 1.0, 0.5, np.pi / 2]]), np.zeros((0, 3)))
    assert ray_distances(0.0, 3.0, np.array([-np.pi / 2]), turned, none)[0] == pytest.approx(2.0)
    assert ray_distances(0.1, 0.1, np.array([0.3]), obs, none)[0] == 0.0
    # circles of ``others`` count like obstacles; a ray that passes beside one does not
    others = np.array([[0.0, 3.0, 0.25]])
    d = ray_distances(0.0, 1.0, np.array([np.pi / 2, np.pi / 4]), Obstacles.empty(), others)
    assert d[0] == pytest.approx(1.75)
    assert d[1] == np.inf  # (its closest approach is 2 / sqrt(2) = 1.41 m off the centre)


def test_ray_distances_agree_with_a_point_test_on_random_scenes():
    """Differential check: just short of the distance along a ray is free, just past it
    is inside a shape (by ``circle_collides`` with a vanishing radius)."""
    rng = np.random.default_rng(11)
    eps = 1e-6
    checked = 0
    for _ in range(200):
        obs, others = random_scene(rng)
        x, y = rng.uniform(-2.5, 2.5, 2)
        if circle_collides(x, y, eps, obs, others):
            continue
        angles = rng.uniform(-np.pi, np.pi, 6)
        for a, d in zip(angles, ray_distances(x, y, angles, obs, others), strict=True):
            if not np.isfinite(d):  # nothing ahead: every point of the ray to 6 m is free
                for t in np.linspace(0.0, 6.0, 601):
                    px, py = x + t * np.cos(a), y + t * np.sin(a)
                    assert not circle_collides(px, py, eps, obs, others)
                continue
            before, after = d - 1e-4, d + 1e-4
            assert not circle_collides(
                x + before * np.cos(a), y + before * np.sin(a), eps, obs, others
            )
            assert circle_collides(x + after * np.cos(a), y + after * np.sin(a), eps, obs, others)
            checked += 1
    assert checked > 300


def test_the_world_reads_walls_teammates_and_caps_at_the_range():
    cfg = envs.make_config("clear", range_beams=8, range_max_m=1.0)
    world = World(cfg)
    robots = ((3.0, -2.0, 0.0), (3.0, -1.2, 0.0), (-3.0, 2.0, 0.0))
    world.build(Layout((_target(0.0, 0.0),), robots, (FIXED_LIGHT,) * 3))
    try:
        scan = world.range_scan()
        r = cfg.robot_radius_m
        assert scan.shape == (3, 8)
        # robot 0 faces +x: the east wall 1 m ahead; robot 1 0.8 m to its left (beam 2)
        assert scan[0, 0] == pytest.approx(cfg.arena_x_m / 2 - 3.0 - r)
        assert scan[0, 2] == pytest.approx(0.8 - 2 * r)
        assert scan[1, 6] == pytest.approx(0.8 - 2 * r)  # and robot 0 on robot 1's right
        assert scan[0, 4] == cfg.range_max_m  # nothing within 1 m behind it
        assert np.all((scan >= 0) & (scan <= cfg.range_max_m))
    finally:
        world.close()


def test_the_env_appends_the_ring_to_the_observation():
    env = envs.parallel_env("hard", range_beams=6, range_max_m=0.8)
    plain = envs.parallel_env("hard")
    try:
        space = env.observation_space("robot_0")
        assert space.shape == (obs_table.SIZE + 6,)
        assert plain.observation_space("robot_0").shape == (obs_table.SIZE,)
        np.testing.assert_array_equal(space.low[obs_table.SIZE :], 0.0)
        np.testing.assert_array_equal(space.high[obs_table.SIZE :], 1.0)
        obs, _ = env.reset(seed=2)
        base, _ = plain.reset(seed=2)
        for _ in range(3):
            step = {a: np.array([0.8, 0.3], np.float32) for a in env.agents}
            obs = env.step(step)[0]
            base = plain.step(step)[0]
        ring = env.world.range_scan() / 0.8
        for j, agent in enumerate(env.agents):
            # the ring is added, nothing else changes (the same seed, the same scene)
            np.testing.assert_array_equal(obs[agent][: obs_table.SIZE], base[agent])
            np.testing.assert_allclose(obs[agent][obs_table.SIZE :], ring[j], rtol=1e-6)
            assert space.contains(obs[agent])
    finally:
        env.close()
        plain.close()
    names = [f.name for f in obs_table.observation_fields(3)]
    assert names[obs_table.SIZE :] == ["range_0", "range_1", "range_2"]


@pytest.mark.parametrize(
    ("field", "value"), [("range_beams", -1), ("range_beams", 2.5), ("range_max_m", 0.0)]
)
def test_bad_ring_settings_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        envs.make_config("hard", **{field: value})


def test_sensor_overrides_pick_the_ring_only():
    assert obs_table.sensor_overrides({"collision_penalty": 0.3}) == {}
    assert obs_table.sensor_overrides(
        {"range_beams": 8, "range_max_m": 1.5, "paint_floor": True}
    ) == {"range_beams": 8, "range_max_m": 1.5}
    assert obs_table.sensor_overrides({"range_beams": 0, "range_max_m": 1.5}) == {}
    assert obs_table.sensor_overrides(None) == {}
