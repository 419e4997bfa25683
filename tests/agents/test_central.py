"""The centralised Gymnasium view: API checkers, registration and equality with the
parallel env stepped by hand."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import envs
from agents.central import ENV_ID, CentralTrackingEnv
from envs import observations as obs_table

NUM_ROBOTS = len(envs.AGENTS)


def test_spaces_are_the_joint_observation_and_action():
    env = CentralTrackingEnv("clear", max_cycles=4)
    try:
        assert env.observation_space.shape == (NUM_ROBOTS * obs_table.SIZE,)
        assert env.observation_space.dtype == np.float32
        assert np.array_equal(env.observation_space.low, np.tile(obs_table.LOW, NUM_ROBOTS))
        assert np.array_equal(env.observation_space.high, np.tile(obs_table.HIGH, NUM_ROBOTS))
        assert env.action_space == gymnasium.spaces.Box(-1.0, 1.0, (2 * NUM_ROBOTS,), np.float32)
    finally:
        env.close()


def test_gymnasium_env_checker_passes():
    env = CentralTrackingEnv("clear", max_cycles=5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning fails the test
        gym_check_env(env, skip_render_check=True)
    env.close()


def test_sb3_env_checker_passes():
    env = CentralTrackingEnv("clear", max_cycles=5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env, warn=True)
    env.close()


def test_make_by_id_equals_the_parallel_env_stepped_by_hand():
    env = gymnasium.make(ENV_ID, scenario="clear", max_cycles=10)
    ref = envs.parallel_env("clear", max_cycles=10)
    try:
        obs, info = env.reset(seed=3)
        ref_obs, _ = ref.reset(seed=3)
        assert np.array_equal(obs, np.concatenate([ref_obs[a] for a in envs.AGENTS]))
        assert set(info) >= {"V", "decision", "decision_on_target", "reward_components"}
        rng = np.random.default_rng(0)
        for t in range(1, 11):
            action = rng.uniform(-1, 1, 2 * NUM_ROBOTS).astype(np.float32)
            obs, reward, terminated, truncated, info = env.step(action)
            ref_obs, ref_rew, _, _, ref_infos = ref.step(
                {a: action[2 * j : 2 * j + 2] for j, a in enumerate(envs.AGENTS)}
            )
            assert np.array_equal(obs, np.concatenate([ref_obs[a] for a in envs.AGENTS]))
            assert reward == ref_rew["robot_0"]
            assert info["visible_fraction"] == tuple(
                ref_infos[a]["ground_truth"]["visible_fraction"] for a in envs.AGENTS
            )
            assert not terminated
            assert truncated == (t == 10)
    finally:
        env.close()
        ref.close()


def test_module_prefixed_id_and_rendering():
    # (64 x 48 images: the shipped models' are 128 x 96, so the env warns and goes on)
    with pytest.warns(UserWarning, match="allow_model_mismatch=True: these are used"):
        env = gymnasium.make(
            f"agents.central:{ENV_ID}",
            scenario="clear",
            max_cycles=3,
            render_mode="rgb_array",
            image_width=64,
            image_height=48,
            allow_model_mismatch=True,
        )
    try:
        env.reset(seed=0)
        frame = env.render()
        assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    finally:
        env.close()


def test_bad_action_shape_is_rejected_with_the_expected_shape():
    env = CentralTrackingEnv("clear", max_cycles=3)
    try:
        env.reset(seed=0)
        with pytest.raises(ValueError, match=r"shape \(6,\)"):
            env.step(np.zeros(2, np.float32))
        with pytest.raises(ValueError, match="dtype"):
            env.step(np.array(["a"] * 6))
    finally:
        env.close()
