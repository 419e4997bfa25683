import numpy as np

import envs
from tests.envs.helpers import rollout, same


def test_same_seed_is_bit_identical_for_100_steps():
    a = envs.parallel_env("hard", max_cycles=150)
    b = envs.parallel_env("hard", max_cycles=150)
    ra, rb = rollout(a, 100, seed=7), rollout(b, 100, seed=7)
    assert len(ra) == 101
    assert same(ra, rb)
    assert np.array_equal(a.state(), b.state())
    a.close()
    b.close()


def test_other_seed_gives_other_world():
    a = envs.parallel_env("hard")
    b = envs.parallel_env("hard")
    obs_a, _ = a.reset(seed=1)
    obs_b, _ = b.reset(seed=2)
    assert not np.array_equal(a.state(), b.state())
    assert a.layout.lights != b.layout.lights
    assert not same(obs_a, obs_b)


def test_seed_zero_is_a_seed():
    a = envs.parallel_env("clear")
    b = envs.parallel_env("clear")
    a.reset(seed=0)
    b.reset(seed=0)
    assert np.array_equal(a.state(), b.state())
    b.reset(seed=1)
    assert not np.array_equal(a.state(), b.state())


def test_reset_without_seed_continues_the_generator():
    a = envs.parallel_env("clear")
    a.reset(seed=5)
    first = a.state()
    a.reset()
    assert not np.array_equal(first, a.state())
    b = envs.parallel_env("clear")
    b.reset(seed=5)
    b.reset()
    assert np.array_equal(a.state(), b.state())


def test_two_envs_in_one_process_do_not_interfere():
    alone = envs.parallel_env("hard", max_cycles=40)
    ref_a = rollout(alone, 30, seed=11)
    ref_b = rollout(alone, 30, seed=12)
    a = envs.parallel_env("hard", max_cycles=40)
    b = envs.parallel_env("hard", max_cycles=40)
    ga, gb = rollout(a, 0, seed=11), rollout(b, 0, seed=12)
    rng_a, rng_b = np.random.default_rng(123), np.random.default_rng(123)
    for _ in range(30):
        ga.append(_step(a, rng_a))
        gb.append(_step(b, rng_b))
    assert same(ga, ref_a)
    assert same(gb, ref_b)


def _step(env, rng):
    obs, rew, _, _, infos = env.step(
        {k: rng.uniform(-1, 1, 2).astype(np.float32) for k in env.agents}
    )
    return obs, rew, infos
