"""Tests of meaning for the world: kinematics, walls, projection, occlusion, actions."""

import numpy as np
import pytest

import envs
from envs.geometry import circle_rect_distance
from envs.layout import FIXED_LIGHT, Layout, ObjectSpec, object_shape
from envs.world import World
from fusion import project_points
from tests.envs.helpers import rollout, same, zero_actions

CAR = object_shape("target", 0, np.random.default_rng(0))


def _world(objects, robots, **overrides):
    cfg = envs.make_config("clear", **overrides)
    world = World(cfg)
    world.build(Layout(tuple(objects), tuple(robots), (FIXED_LIGHT,) * 3))
    return world


def _target(x, y, yaw=0.0):
    return ObjectSpec("target", "target", "car", (0.85, 0.12, 0.1), CAR[1], x, y, yaw, CAR[2])


ROBOTS = ((-3.0, -2.0, 0.0), (-3.0, 0.0, 0.0), (-3.0, 2.0, 0.0))


def test_forward_moves_along_heading_by_expected_distance():
    env = envs.parallel_env("clear", max_cycles=50)
    env.reset(seed=4)
    world = env.world
    start = world.robot_poses.copy()
    # Only robot_0 moves, at half speed, straight ahead for 5 steps (unless blocked).
    actions = {a: np.zeros(2, np.float32) for a in env.agents}
    actions["robot_0"] = np.array([0.5, 0.0], np.float32)
    for _ in range(5):
        env.step(actions)
    cfg = env.config
    expected = 5 * 0.5 * cfg.max_speed_mps * cfg.dt_s
    dx, dy = world.robot_poses[0, :2] - start[0, :2]
    yaw = start[0, 2]
    assert np.hypot(dx, dy) == pytest.approx(expected, abs=1e-9)
    assert dx * np.cos(yaw) + dy * np.sin(yaw) == pytest.approx(expected, abs=1e-9)
    assert np.array_equal(world.robot_poses[1:], start[1:])


def test_robot_cannot_enter_a_wall():
    world = _world([_target(0.0, 0.0)], ((3.3, -2.0, 0.0), (-3.0, 0.0, 0.0), (-3.0, 2.0, 0.0)))
    hx = world.cfg.arena_x_m / 2
    collided_any = False
    for _ in range(40):
        collided = world.move_robots(np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 0.0]]))
        collided_any |= bool(collided[0])
        assert world.robot_poses[0, 0] + world.cfg.robot_radius_m <= hx + 1e-9
    assert collided_any
    assert world.robot_poses[0, 0] > hx - world.cfg.robot_radius_m - world.cfg.max_speed_mps * 0.1
    world.close()


def test_robots_cannot_overlap_each_other():
    world = _world([_target(2.0, 2.0)], ((0.0, 0.0, 0.0), (0.5, 0.0, np.pi), (-3.0, 2.0, 0.0)))
    for _ in range(20):
        world.move_robots(np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 0.0]]))
        d = np.hypot(*(world.robot_poses[0, :2] - world.robot_poses[1, :2]))
        assert d >= 2 * world.cfg.robot_radius_m
    world.close()


def test_target_projected_pixel_lies_inside_its_mask_box():
    env = envs.parallel_env("clear", max_cycles=200)
    env.reset(seed=3)
    checked = 0
    for _ in range(200):
        for j in range(3):
            gt = env.ground_truth(j)
            if gt["visible_fraction"] < 0.9 or gt["target_pixels"] < 30:
                continue
            x, y, _ = env.world.object_poses[0]
            centre = np.array([[x, y, 0.12]])
            uv, _ = project_points(centre, env.world.camera.model, env.world.camera_pose(j))
            bx, by, bw, bh = gt["target_box"]
            assert bx <= uv[0, 0] <= bx + bw and by <= uv[0, 1] <= by + bh
            checked += 1
        if not env.agents:
            break
        env.step(zero_actions(env))
    assert checked >= 5


def test_projection_matches_pybullet_render():
    """A lone target in front of a camera: the mask's centroid is where the model projects
    the target's centre (the two camera descriptions agree, axes included)."""
    world = _world(
        [_target(0.0, 0.6, 0.3)],
        ((-2.0, 0.0, 0.25), (-3.0, -2.0, 0.0), (-3.0, 2.0, 0.0)),
        image_width=160,
        image_height=90,
    )
    frame = world.render(0)
    ys, xs = np.nonzero(frame.seg == world.body_ids[0])
    assert len(xs) > 50
    uv, _ = project_points(np.array([[0.0, 0.6, 0.14]]), world.camera.model, frame.pose)
    assert abs(xs.mean() + 0.5 - uv[0, 0]) < 3.0
    assert abs(ys.mean() + 0.5 - uv[0, 1]) < 3.0
    world.close()


def test_occluder_between_robot_and_target_drops_visible_fraction():
    robots = ((-2.0, 0.0, 0.0), (-3.0, -2.0, 0.0), (-3.0, 2.0, 0.0))
    clear = _world([_target(0.5, 0.0)], robots)
    assert clear.visible_fraction(0) == 1.0
    wall = ObjectSpec("box_0", "box", "box", (0.4, 0.4, 0.4), (0.05, 0.5, 0.4), -0.8, 0.0, 0.0, 0.5)
    blocked = _world([_target(0.5, 0.0), wall], robots)
    assert blocked.visible_fraction(0) == 0.0
    half = ObjectSpec("box_0", "box", "box", (0.4, 0.4, 0.4), (0.05, 0.5, 0.4), -0.8, 0.5, 0.0, 0.5)
    partly = _world([_target(0.5, 0.0), half], robots)
    assert 0.0 < partly.visible_fraction(0) < 1.0
    # The mask agrees: fewer target pixels when partly hidden.
    n_clear = int((clear.render(0).seg == clear.body_ids[0]).sum())
    n_partly = int((partly.render(0).seg == partly.body_ids[0]).sum())
    assert 0 < n_partly < n_clear
    # All robots in one batch: the same fractions as one robot at a time.
    frames = [partly.render(j) for j in range(3)]
    np.testing.assert_array_equal(
        partly.visible_fractions(frames), [partly.visible_fraction(j) for j in range(3)]
    )
    assert partly.visible_fractions([]).shape == (0,)
    # An independent reference: a ray from the eye to each sample point in view meets the
    # target first (PyBullet ray casts against the collision shapes, which for these boxes
    # are the rendered shapes).
    for w in (clear, blocked, partly):
        for j in range(3):
            assert w.visible_fraction(j) == _ray_cast_fraction(w, j)
        w.close()


def _ray_cast_fraction(world, j):
    import pybullet as p

    pose = world.camera_pose(j)
    pts = world.target_sample_points()
    uv, depth = project_points(pts, world.camera.model, pose)
    cam, cfg = world.camera, world.cfg
    inside = (
        (depth > cfg.near_m)
        & (depth < cfg.far_m)
        & (uv[:, 0] >= 0)
        & (uv[:, 0] < cam.width)
        & (uv[:, 1] >= 0)
        & (uv[:, 1] < cam.height)
    )
    if not inside.any():
        return 0.0
    hits = p.rayTestBatch(
        [pose.eye.tolist()] * int(inside.sum()), pts[inside].tolist(), physicsClientId=world.client
    )
    return sum(h[0] == world.body_ids[0] for h in hits) / len(pts)


def test_ids_present_matches_numpy_unique_on_every_path():
    from envs.ground_truth import ids_present

    rng = np.random.default_rng(3)
    # 32-bit mask (top < 31), 64-bit mask (top < 63), uint8 histogram (top < 255), bincount
    for top in (0, 7, 29, 30, 31, 32, 61, 62, 63, 64, 254, 255, 300, 1000):
        for sparse in (False, True):
            seg = rng.integers(-1, top + 1, (24, 32)).astype(np.int32)
            if sparse:  # a few ids only, one of them the top one
                seg[rng.random(seg.shape) < 0.9] = -1
                seg[3, 5] = top
            seg[0, 0] = -1
            expected = [int(i) for i in np.unique(seg) if i >= 0]
            assert ids_present(seg) == expected, (top, sparse)
    assert ids_present(np.full((4, 4), -1, np.int32)) == []


def test_target_moves_along_its_path_and_not_through_obstacles():
    env = envs.parallel_env("hard", max_cycles=100)
    env.reset(seed=5)
    world = env.world
    speed = env.config.target_speed_mps * env.config.dt_s
    prev = world.object_poses[0, :2].copy()
    for _ in range(60):
        env.step(zero_actions(env))
        now = world.object_poses[0, :2]
        step = np.hypot(*(now - prev))
        assert step <= speed + 1e-9
        from envs.geometry import circle_collides

        assert not circle_collides(now[0], now[1], 0.2, world.static)
        prev = now.copy()


@pytest.mark.parametrize(
    "bad, exc, needle",
    [
        ({"robot_0": [0, 0], "robot_1": [0, 0]}, ValueError, "missing ['robot_2']"),
        (
            {"robot_0": [0, 0], "robot_1": [0, 0], "robot_2": [0, 0], "robot_9": [0, 0]},
            ValueError,
            "unexpected ['robot_9']",
        ),
        (
            {"robot_0": [np.nan, 0], "robot_1": [0, 0], "robot_2": [0, 0]},
            ValueError,
            "robot_0 must be finite",
        ),
        (
            {"robot_0": [0, 0], "robot_1": [np.inf, 0], "robot_2": [0, 0]},
            ValueError,
            "robot_1 must be finite",
        ),
        ({"robot_0": [0, 0, 0], "robot_1": [0, 0], "robot_2": [0, 0]}, ValueError, "shape (2,)"),
        ({"robot_0": "go", "robot_1": [0, 0], "robot_2": [0, 0]}, TypeError, "robot_0"),
        ({"robot_0": [0, 0], "robot_1": [0, 0], "robot_2": ["a", "b"]}, TypeError, "robot_2"),
        ([0, 0], TypeError, "dict"),
    ],
)
def test_bad_actions_are_rejected_and_change_nothing(bad, exc, needle):
    env = envs.parallel_env("hard", max_cycles=20)
    ref = envs.parallel_env("hard", max_cycles=20)
    env.reset(seed=9)
    ref.reset(seed=9)
    with pytest.raises(exc) as err:
        env.step(bad)
    assert needle in str(err.value)
    good = {a: np.array([0.7, -0.3], np.float32) for a in env.agents}
    assert same(env.step(good), ref.step(good))


def test_step_before_reset_and_after_end():
    env = envs.parallel_env("clear", max_cycles=2)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step({})
    env.reset(seed=0)
    env.step(zero_actions(env))
    _, _, _, trunc, _ = env.step(zero_actions(env))
    assert all(trunc.values()) and env.agents == []
    with pytest.raises(RuntimeError, match="episode ended"):
        env.step({a: np.zeros(2) for a in env.possible_agents})


def test_out_of_range_actions_are_clipped():
    a = envs.parallel_env("clear")
    b = envs.parallel_env("clear")
    a.reset(seed=2)
    b.reset(seed=2)
    big = {k: np.array([5.0, -7.0]) for k in a.agents}
    unit = {k: np.array([1.0, -1.0]) for k in a.agents}
    assert same(a.step(big), b.step(unit))


def test_info_separates_ground_truth():
    env = envs.parallel_env("lookalikes")
    _, infos = env.reset(seed=1)
    for _a, info in infos.items():
        gt = info["ground_truth"]
        assert set(gt) >= {"target_xy", "visible_fraction", "target_box", "objects_in_view"}
        assert 0.0 <= gt["visible_fraction"] <= 1.0
        assert "reward_components" in info


def test_contribution_reward_gives_each_robot_its_own_term_of_the_vote():
    """reward_mode="contribution": robot j gets w_j d_j(z*) / 3 of the decision on the
    target (its term of V), a third of the false-lock penalty, its own collision penalty;
    the team total is their sum. The trajectory is the confidence mode's."""
    kw = {"max_cycles": 60, "false_lock_penalty": 0.6, "collision_penalty": 0.2}
    own_env = envs.parallel_env("hard", reward_mode="contribution", **kw)
    team_env = envs.parallel_env("hard", reward_mode="confidence", **kw)
    own_out, team_out = rollout(own_env, 60, seed=3), rollout(team_env, 60, seed=3)
    kinds = set()
    for (obs, rew, infos), (t_obs, t_rew, t_infos) in zip(own_out[1:], team_out[1:], strict=True):
        assert same(obs, t_obs)
        fusion, first = infos["robot_0"]["fusion"], infos["robot_0"]["reward_components"]
        assert fusion == t_infos["robot_0"]["fusion"]
        assert sum(fusion["vote_terms"]) == pytest.approx(fusion["V"], abs=1e-12)
        on_target = infos["robot_0"]["ground_truth"]["decision_on_target"]
        lock = 0.6 / 3 if fusion["decision"] and not on_target else 0.0
        for j, a in enumerate(envs.AGENTS):
            term = fusion["vote_terms"][j] / 3 if on_target else 0.0
            expected = term - lock - 0.2 * infos[a]["collided"]
            assert rew[a] == pytest.approx(expected, abs=1e-12)
            assert infos[a]["reward_components"]["own"] == rew[a]
            assert t_rew[a] == t_infos[a]["reward_components"]["total"]  # team modes: all equal
        assert first["total"] == pytest.approx(sum(rew.values()), abs=1e-12)
        kinds.add("on target" if on_target else "lock" if lock else "none")
        kinds.update("collided" for a in envs.AGENTS if infos[a]["collided"])
    assert {"on target", "none"} <= kinds  # (the rollout exercises both)
    own_env.close()
    team_env.close()


def test_clearance_shaping_subtracts_each_robots_closeness():
    """clearance_penalty > 0 changes nothing but the rewards: each robot loses
    penalty * max(0, 1 - gap / margin), gap from the world's ground-truth poses, checked
    here against a gap computed by hand from the robot and body positions."""
    kw = {"max_cycles": 40, "reward_mode": "contribution", "collision_penalty": 0.2}
    plain = envs.parallel_env("hard", **kw)
    shaped = envs.parallel_env("hard", clearance_penalty=0.5, clearance_margin_m=0.3, **kw)
    plain.reset(seed=4)
    shaped.reset(seed=4)
    rng = np.random.default_rng(4)
    close = 0
    for _ in range(40):
        act = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in envs.AGENTS}
        obs, rew, *_ = plain.step(act)
        s_obs, s_rew, _, _, s_infos = shaped.step(act)
        assert same(obs, s_obs)
        world = shaped.unwrapped._world
        r = shaped.config.robot_radius_m
        for j, a in enumerate(envs.AGENTS):
            x, y, _ = world.robot_poses[j]
            mates = [world.robot_poses[k, :2].tolist() + [r] for k in range(3) if k != j]
            round_ = np.vstack([world.static.circles, world.object_circles(), mates])
            d = np.hypot(round_[:, 0] - x, round_[:, 1] - y) - round_[:, 2] - r
            gap = min(d.min(), (circle_rect_distance(x, y, world.static.rects) - r).min())
            closeness = max(0.0, 1.0 - gap / 0.3)
            close += closeness > 0
            assert s_rew[a] == pytest.approx(rew[a] - 0.5 * closeness, abs=1e-12)
        drop = sum(rew.values()) - sum(s_rew.values())
        assert -s_infos["robot_0"]["reward_components"]["clearance_penalty"] == pytest.approx(drop)
    assert close > 0  # (the rollout comes within the margin)
    plain.close()
    shaped.close()


def test_visibility_reward_matches_visible_fractions():
    env = envs.parallel_env("clear", reward_mode="visibility", max_cycles=30)
    out = rollout(env, 20, seed=6)
    for _obs, rew, infos in out[1:]:
        fractions = [infos[a]["ground_truth"]["visible_fraction"] for a in envs.AGENTS]
        collisions = sum(infos[a]["collided"] for a in envs.AGENTS)
        expected = np.mean(fractions) - env.config.collision_penalty * collisions
        assert all(r == pytest.approx(expected) for r in rew.values())


def test_env_visible_fractions_equal_the_worlds_for_every_frame():
    """The env projects the target's points only into frames whose mask holds a target
    pixel; every robot's fraction is still, bit for bit, World.visible_fractions of all
    three frames (the rollout has steps with the target in none, some and all frames)."""
    env = envs.parallel_env("hard", max_cycles=200)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    target, counts = env.world.body_ids[0], set()
    for _ in range(140):
        a = rng.uniform(-1, 1, (3, 2))
        _, _, _, _, infos = env.step({ag: a[j] for j, ag in enumerate(env.possible_agents)})
        full = env.world.visible_fractions(env.camera_frames())
        got = np.array([infos[ag]["ground_truth"]["visible_fraction"] for ag in envs.AGENTS])
        assert got.tobytes() == full.tobytes()
        counts.add(sum(bool((f.seg == target).any()) for f in env.camera_frames()))
    assert counts == {0, 1, 2, 3}
    env.close()
