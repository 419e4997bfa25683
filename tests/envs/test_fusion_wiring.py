"""The fusion state inside the env: observations, reward, info (paper scene, scripted)."""

import numpy as np
import pytest

import envs
from envs.observations import INDEX


@pytest.fixture(scope="module")
def paper_run():
    env = envs.parallel_env("paper")
    obs, infos = env.reset(seed=0)
    script = env.layout.robot_script
    steps = [(obs, None, infos, env.world.robot_poses.copy())]
    t = 0
    while env.agents:
        obs, rew, _, _, infos = env.step({a: script[t, j] for j, a in enumerate(env.agents)})
        steps.append((obs, rew, infos, env.world.robot_poses.copy()))
        t += 1
    env.close()
    return env, steps


def test_observation_fields_follow_the_fusion_state(paper_run):
    env, steps = paper_run
    diag = np.hypot(env.config.arena_x_m, env.config.arena_y_m)
    decided = 0
    for obs, _, infos, poses in steps:
        fusion = infos["robot_0"]["fusion"]
        for j, agent in enumerate(envs.AGENTS):
            o = obs[agent]
            assert o[INDEX["has_estimate"]] == float(fusion["decision"])
            assert o[INDEX["in_omega"]] == float(fusion["omega"][j])
            assert o[INDEX["flag"]] == float(fusion["flag"])
            if fusion["decision"]:
                ex, ey = fusion["estimate_xy"]
                x, y, yaw = poses[j]
                assert o[INDEX["estimate_range"]] == pytest.approx(np.hypot(ex - x, ey - y) / diag,
                                                                   abs=1e-5)
                bearing = np.arctan2(ey - y, ex - x) - yaw
                assert o[INDEX["estimate_cos_bearing"]] == pytest.approx(np.cos(bearing), abs=1e-5)
                assert o[INDEX["estimate_sin_bearing"]] == pytest.approx(np.sin(bearing), abs=1e-5)
        decided += fusion["decision"]
    assert decided > len(steps) // 3


def test_confidence_reward_components(paper_run):
    env, steps = paper_run
    cfg = env.config
    for _, rew, infos, _ in steps[1:]:
        c = infos["robot_0"]["reward_components"]
        fusion = infos["robot_0"]["fusion"]
        on = infos["robot_0"]["ground_truth"]["decision_on_target"]
        assert c["confidence"] == pytest.approx(np.clip(fusion["V"] / 3, 0, 1) if on else 0.0)
        assert c["false_lock"] == float(fusion["decision"] and not on)
        expected = c["confidence"] - cfg.false_lock_penalty * c["false_lock"] \
            - cfg.collision_penalty * c["collisions"]
        assert all(r == pytest.approx(expected) for r in rew.values())


def test_trackers_run_for_robots_in_omega_while_tracking(paper_run):
    _, steps = paper_run
    checked = 0
    for (_, _, prev, _), (_, _, now, _) in zip(steps[:-1], steps[1:], strict=True):
        before = prev["robot_0"]["fusion"]
        conf = now["robot_0"]["fusion"]["tracking_confidences"]
        for j in range(3):
            tracking = before["flag"] == 1 and before["omega"][j]
            if not tracking:
                assert conf[j] == 0.0
            else:
                checked += 1
    assert checked > 0


def test_decision_on_target_means_within_half_a_metre(paper_run):
    _, steps = paper_run
    for _, _, infos, _ in steps:
        gt = infos["robot_0"]["ground_truth"]
        fusion = infos["robot_0"]["fusion"]
        if gt["decision_on_target"]:
            d = np.hypot(fusion["estimate_xy"][0] - gt["target_xy"][0],
                         fusion["estimate_xy"][1] - gt["target_xy"][1])
            assert d <= 0.5
