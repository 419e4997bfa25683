"""The team's track (``envs.track``, ``EnvConfig.track_fields``): its speed limit by hand,
its columns against the env's own poses and estimate, and an env without it unchanged."""

import math

import numpy as np
import pytest

import envs
from envs import observations as obs_table
from envs.track import TRACK_MIN_SPEED_MPS, TRACK_SLACK, TeamTrack


def test_the_track_follows_the_estimate_no_faster_than_the_target_can_move():
    track = TeamTrack(target_speed_mps=0.25, dt_s=0.1)
    assert track.max_step_m == pytest.approx(2 * 0.25 * 0.1)  # (TRACK_SLACK 2)
    assert track.update(None) is None  # no decision yet: no track
    assert track.update(np.array([1.0, 2.0])).tolist() == [1.0, 2.0]  # the first estimate
    # within reach (0.05 m): followed exactly
    assert track.update(np.array([1.03, 2.04])).tolist() == pytest.approx([1.03, 2.04])
    # a jump of 3 m along x: 0.05 m per step towards it
    assert track.update(np.array([4.03, 2.04])).tolist() == pytest.approx([1.08, 2.04])
    assert track.update(np.array([4.03, 2.04])).tolist() == pytest.approx([1.13, 2.04])
    # three steps without a decision: it stays, then may move three steps' worth (0.15 m)
    for _ in range(2):
        assert track.update(None).tolist() == pytest.approx([1.13, 2.04])
    assert track.update(np.array([1.13, 0.04])).tolist() == pytest.approx([1.13, 1.89])
    track.reset()
    assert track.xy is None
    assert track.update(np.array([-1.0, 0.5])).tolist() == [-1.0, 0.5]


def test_a_still_target_still_gets_a_track_that_moves():
    track = TeamTrack(target_speed_mps=0.0, dt_s=0.2)
    assert track.max_step_m == pytest.approx(TRACK_SLACK * TRACK_MIN_SPEED_MPS * 0.2)
    track.update(np.zeros(2))
    assert track.update(np.array([0.0, 1.0])).tolist() == pytest.approx([0.0, 0.04])


def test_the_track_columns_are_range_bearing_and_gap_of_the_envs_own_track():
    env = envs.parallel_env("hard", max_cycles=40, track_fields=True, range_beams=4)
    plain = envs.parallel_env("hard", max_cycles=40, range_beams=4)
    size = obs_table.observation_size(4, True)
    assert env.observation_space("robot_0").shape == (size,)
    names = [f.name for f in obs_table.observation_fields(4, True)]
    assert names[-5:] == [f.name for f in obs_table.TRACK_FIELDS]
    diag = math.hypot(env.config.arena_x_m, env.config.arena_y_m)
    rng = np.random.default_rng(5)
    try:
        obs, _ = env.reset(seed=21)
        same, _ = plain.reset(seed=21)
        seen_track = 0
        while env.agents:
            for j, agent in enumerate(env.possible_agents):
                # the env without the track gives the same rows but the track's columns
                assert np.array_equal(obs[agent][: size - 5], same[agent])
                has, rng_, cos_b, sin_b, gap = obs[agent][-5:].tolist()
                xy = env.sensed.track_xy
                if xy is None:
                    assert [has, rng_, cos_b, sin_b, gap] == [0.0] * 5
                    continue
                seen_track += 1
                x, y, yaw = env._world.robot_poses[j]
                dx, dy = xy[0] - x, xy[1] - y
                assert has == 1.0
                assert rng_ == pytest.approx(math.hypot(dx, dy) / diag, abs=1e-6)
                assert cos_b == pytest.approx(math.cos(math.atan2(dy, dx) - yaw), abs=1e-6)
                assert sin_b == pytest.approx(math.sin(math.atan2(dy, dx) - yaw), abs=1e-6)
                estimate = env.fusion_state()["estimate_xy"]
                want = 0.0
                if env.fusion_state()["decision"] and estimate is not None:
                    want = math.hypot(estimate[0] - xy[0], estimate[1] - xy[1]) / diag
                assert gap == pytest.approx(want, abs=1e-6)
            actions = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
            obs, *_ = env.step(actions)
            same, *_ = plain.step(actions)
        assert seen_track > 0  # (the team decided within the episode)
    finally:
        env.close()
        plain.close()


def test_track_fields_must_be_a_bool():
    with pytest.raises(ValueError, match=r"track_fields must be a bool.*got 1"):
        envs.make_config("hard", track_fields=1)
