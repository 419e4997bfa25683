"""The shared-parameter VecEnv against the parallel env stepped by hand."""

import pickle

import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecCheckNan

import envs
from agents.central import INFO_KEYS
from agents.sb3_vec import EnvFactory, MultiRobotVecEnv
from envs import observations as obs_table

SCENARIO = "clear"
MAX_CYCLES = 6
NUM_ROBOTS = len(envs.AGENTS)


def _actions(rng, num_envs):
    return rng.uniform(-1.0, 1.0, (num_envs, 2)).astype(np.float32)


def _run(venv, steps, seed=0):
    rng = np.random.default_rng(seed)
    first = venv.reset()
    out = []
    for _ in range(steps):
        out.append(venv.step(_actions(rng, venv.num_envs)))
    return first, out


def test_matches_the_parallel_env_stepped_by_hand_across_an_automatic_reset():
    steps = MAX_CYCLES + 3  # crosses one episode end
    venv = MultiRobotVecEnv(SCENARIO, n_envs=1, seed=11, max_cycles=MAX_CYCLES)
    ref = envs.parallel_env(SCENARIO, max_cycles=MAX_CYCLES)
    try:
        assert venv.num_envs == NUM_ROBOTS and not venv.subprocess
        assert venv.observation_space.shape == (obs_table.SIZE,)
        assert venv.action_space.shape == (2,)
        rng = np.random.default_rng(1)
        obs = venv.reset()
        ref_obs, _ = ref.reset(seed=11)
        assert obs.dtype == np.float32 and obs.shape == (NUM_ROBOTS, obs_table.SIZE)
        assert np.array_equal(obs, np.stack([ref_obs[a] for a in envs.AGENTS]))
        for t in range(1, steps + 1):
            actions = _actions(rng, NUM_ROBOTS)
            obs, rewards, dones, infos = venv.step(actions)
            ref_obs, ref_rew, _, ref_trunc, ref_infos = ref.step(
                {a: actions[j] for j, a in enumerate(envs.AGENTS)}
            )
            ref_stack = np.stack([ref_obs[a] for a in envs.AGENTS])
            assert np.array_equal(rewards, np.array([ref_rew[a] for a in envs.AGENTS], np.float32))
            assert rewards.dtype == np.float32
            assert all(r == rewards[0] for r in rewards)  # the team reward
            for j, a in enumerate(envs.AGENTS):
                assert infos[j]["V"] == ref_infos[a]["fusion"]["V"]
                assert (
                    infos[j]["visible_fraction"] == ref_infos[a]["ground_truth"]["visible_fraction"]
                )
                assert infos[j]["cycle"] == (t - 1) % MAX_CYCLES + 1
            if t % MAX_CYCLES == 0:
                assert dones.all() and all(ref_trunc.values())
                for j in range(NUM_ROBOTS):
                    assert np.array_equal(infos[j]["terminal_observation"], ref_stack[j])
                    assert infos[j]["TimeLimit.truncated"] is True
                # Auto-reset continues the generator: the reference resets with seed=None.
                ref_obs, _ = ref.reset()
                ref_stack = np.stack([ref_obs[a] for a in envs.AGENTS])
                assert not np.array_equal(obs[0], infos[0]["terminal_observation"])
            else:
                assert not dones.any()
                assert all("terminal_observation" not in i for i in infos)
            assert np.array_equal(obs, ref_stack)
    finally:
        venv.close()
        ref.close()


def test_subprocess_copies_equal_in_process_copies_and_attribute_calls_map_to_copies():
    kwargs = dict(scenario=SCENARIO, n_envs=2, seed=5, max_cycles=MAX_CYCLES)
    local = MultiRobotVecEnv(subprocess=False, **kwargs)
    remote = MultiRobotVecEnv(**kwargs)
    try:
        assert remote.subprocess and remote.num_envs == 2 * NUM_ROBOTS
        first_l, run_l = _run(local, MAX_CYCLES + 2)
        first_r, run_r = _run(remote, MAX_CYCLES + 2)
        assert np.array_equal(first_l, first_r)
        for (ol, rl, dl, il), (or_, rr, dr, ir) in zip(run_l, run_r, strict=True):
            assert np.array_equal(ol, or_) and np.array_equal(rl, rr) and np.array_equal(dl, dr)
            for a, b in zip(il, ir, strict=True):
                assert a.keys() == b.keys()
                for key in a:
                    assert np.array_equal(a[key], b[key]), key
        # The two copies differ (seeds 5 and 6), and copy 1 is the env reset with seed 6.
        assert not np.array_equal(first_r[:NUM_ROBOTS], first_r[NUM_ROBOTS:])
        ref = envs.parallel_env(SCENARIO, max_cycles=MAX_CYCLES)
        ref_obs, _ = ref.reset(seed=6)
        ref.close()
        assert np.array_equal(first_r[NUM_ROBOTS:], np.stack([ref_obs[a] for a in envs.AGENTS]))

        for venv in (local, remote):
            assert venv.get_attr("max_cycles") == [MAX_CYCLES] * venv.num_envs
            venv.set_attr("max_cycles", 99, indices=[4])  # stream 4 is copy 1
            assert venv.get_attr("max_cycles") == [MAX_CYCLES] * 3 + [99] * 3
            assert venv.has_attr("state") and not venv.has_attr("no_such_attribute")
            spaces = venv.env_method("action_space", "robot_1", indices=[0, 5])
            assert [s.shape for s in spaces] == [(2,), (2,)]
            assert venv.env_is_wrapped(envs.MultiRobotTrackingEnv) == [True] * venv.num_envs
            with pytest.raises(AttributeError, match="no_such_method"):
                venv.env_method("no_such_method")
            with pytest.raises(IndexError):
                venv.get_attr("max_cycles", indices=[6])
    finally:
        local.close()
        remote.close()
    remote.close()  # closing twice is harmless


def test_seed_sets_one_seed_per_copy_for_the_next_reset():
    venv = MultiRobotVecEnv(SCENARIO, n_envs=1, seed=None, max_cycles=MAX_CYCLES)
    ref = envs.parallel_env(SCENARIO, max_cycles=MAX_CYCLES)
    try:
        assert venv.seed(40) == [40, 40, 40]
        obs = venv.reset()
        ref_obs, _ = ref.reset(seed=40)
        assert np.array_equal(obs, np.stack([ref_obs[a] for a in envs.AGENTS]))
        # A plain reset afterwards continues the generator rather than repeating seed 40.
        again = venv.reset()
        ref_again, _ = ref.reset()
        assert np.array_equal(again, np.stack([ref_again[a] for a in envs.AGENTS]))
        assert not np.array_equal(again, obs)
    finally:
        venv.close()
        ref.close()


def test_infos_are_small_plain_and_documented():
    venv = MultiRobotVecEnv(SCENARIO, n_envs=1, seed=0, max_cycles=2)
    try:
        venv.reset()
        assert [set(i) for i in venv.reset_infos] == [set(INFO_KEYS)] * NUM_ROBOTS
        _, _, _, infos = venv.step(np.zeros((NUM_ROBOTS, 2), np.float32))
        for info in infos:
            assert set(info) == set(INFO_KEYS)
            assert isinstance(info["V"], float) and isinstance(info["decision"], bool)
            assert isinstance(info["decision_on_target"], bool)
            assert isinstance(info["reward_components"]["total"], float)
            assert len(pickle.dumps(info)) < 1000
        # Each stream owns its dicts (SB3 wrappers add keys to them).
        assert infos[0]["reward_components"] is not infos[1]["reward_components"]
        _, _, dones, infos = venv.step(np.zeros((NUM_ROBOTS, 2), np.float32))
        assert dones.all()
        assert set(infos[0]) == set(INFO_KEYS) | {"terminal_observation", "TimeLimit.truncated"}
    finally:
        venv.close()


def test_bad_arguments_and_misuse_raise_clear_errors():
    with pytest.raises(ValueError, match="n_envs"):
        MultiRobotVecEnv(SCENARIO, n_envs=0)
    with pytest.raises(ValueError, match="seed"):
        MultiRobotVecEnv(SCENARIO, seed=-1)
    with pytest.raises(ValueError, match="max_cycles"):  # checked before any worker starts
        MultiRobotVecEnv(SCENARIO, n_envs=2, max_cycles=0)
    with pytest.raises(ValueError, match="scenario"):
        EnvFactory.create("nowhere")
    venv = MultiRobotVecEnv(SCENARIO, n_envs=1, max_cycles=MAX_CYCLES)
    try:
        venv.reset()
        with pytest.raises(ValueError, match=r"shape \(3, 2\)"):
            venv.step_async(np.zeros((2, 2), np.float32))
        with pytest.raises(RuntimeError, match="step_async"):
            venv.step_wait()
    finally:
        venv.close()


def test_vec_check_nan_passes_on_random_actions():
    venv = VecCheckNan(
        MultiRobotVecEnv(SCENARIO, n_envs=1, seed=2, max_cycles=4), raise_exception=True
    )
    try:
        venv.reset()
        rng = np.random.default_rng(0)
        for _ in range(6):
            obs, rewards, _, _ = venv.step(_actions(rng, venv.num_envs))
            assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rewards))
    finally:
        venv.close()


def test_copies_grouped_on_fewer_workers_equal_one_copy_per_worker():
    kwargs = dict(scenario=SCENARIO, n_envs=3, seed=11, max_cycles=MAX_CYCLES)
    grouped = MultiRobotVecEnv(n_workers=2, **kwargs)  # copies {0, 1} and {2}
    local = MultiRobotVecEnv(subprocess=False, **kwargs)
    try:
        assert grouped.n_workers == 2 and grouped.num_envs == 3 * NUM_ROBOTS
        first_g, run_g = _run(grouped, MAX_CYCLES + 2)
        first_l, run_l = _run(local, MAX_CYCLES + 2)
        assert np.array_equal(first_g, first_l)
        for (og, rg, dg, _), (ol, rl, dl, _) in zip(run_g, run_l, strict=True):
            assert np.array_equal(og, ol) and np.array_equal(rg, rl) and np.array_equal(dg, dl)
        grouped.set_attr("max_cycles", 77, indices=[7])  # stream 7 is copy 2 (worker 1)
        assert grouped.get_attr("max_cycles") == [MAX_CYCLES] * 6 + [77] * 3
        assert len(grouped.get_images()) == 3
    finally:
        grouped.close()
        local.close()
    for bad in (0, 4, True):
        with pytest.raises(ValueError, match="n_workers must be an integer in"):
            MultiRobotVecEnv(SCENARIO, n_envs=3, n_workers=bad)
    with pytest.raises(ValueError, match="n_workers must be 1 without subprocesses"):
        MultiRobotVecEnv(SCENARIO, n_envs=2, subprocess=False, n_workers=2)
