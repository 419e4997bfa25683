"""agents.learned: the metadata picks the SB3 class (old metadata means PPO), and the
normalisation statistics are checked where they are loaded and applied."""

import json
import shutil
from types import SimpleNamespace

import numpy as np
import pytest
from stable_baselines3 import PPO

import envs
from agents import learned
from tests.agents.helpers import FORMAT1_PPO


@pytest.fixture()
def old_pretrained(tmp_path):
    """A format-1 PPO archive with its metadata as written before SAC and normalisation."""
    for name in ("model.zip", "policy_meta.json"):
        shutil.copy(FORMAT1_PPO.with_name(name), tmp_path / name)
    meta_path = tmp_path / "policy_meta.json"
    meta = json.loads(meta_path.read_text())
    assert "normalize" not in meta  # (written before normalisation existed)
    del meta["algorithm"]
    meta_path.write_text(json.dumps(meta))
    return tmp_path / "model.zip"


def test_metadata_without_an_algorithm_loads_as_ppo_with_the_same_actions(old_pretrained):
    meta = learned.read_policy_meta(old_pretrained)
    assert (meta["algorithm"], meta["normalize"]) == ("PPO", "none")
    old = learned.load_learned_policy(old_pretrained)
    recorded = learned.load_learned_policy(FORMAT1_PPO)
    assert isinstance(old.model, PPO) and old.normalizer is None
    rng = np.random.default_rng(0)
    obs = {a: rng.uniform(-1, 1, envs.observations.SIZE).astype(np.float32) for a in envs.AGENTS}
    env = envs.parallel_env("clear", max_cycles=3)
    try:
        env.reset(seed=1)
        old.reset(env, seed=1)
        recorded.reset(env, seed=1)
        a, b = old.act(obs), recorded.act(obs)
    finally:
        env.close()
    for agent in envs.AGENTS:
        np.testing.assert_array_equal(a[agent], b[agent])


def test_the_metadata_algorithm_picks_the_class_and_is_checked(old_pretrained):
    meta_path = old_pretrained.with_name("policy_meta.json")
    meta = json.loads(meta_path.read_text())
    meta_path.write_text(json.dumps({**meta, "algorithm": "SAC"}))
    with pytest.raises(ValueError, match="could not load the SAC model .*model.zip"):
        learned.load_learned_policy(old_pretrained)  # a PPO archive is no SAC
    meta_path.write_text(json.dumps({**meta, "algorithm": "A2C", "normalize": "all"}))
    with pytest.raises(ValueError) as err:
        learned.read_policy_meta(old_pretrained)
    assert "algorithm must be one of ['PPO', 'SAC'], got 'A2C'" in str(err.value)
    assert "normalize must be one of ['none', 'obs', 'obs+reward'], got 'all'" in str(err.value)
    with pytest.raises(ValueError, match="algorithm must be one of \\['PPO', 'SAC'\\]"):
        learned.load_model(old_pretrained, "ppo")


def test_statistics_round_trip_through_a_plain_npz_and_normalise_by_hand(tmp_path):
    from stable_baselines3.common.vec_env import VecNormalize

    settings = (1.0, 1.0, 5.0, 10.0, 0.9, 1e-8)  # norm_obs, norm_reward, clips, gamma, epsilon
    arrays = dict(zip(learned.NORMALIZER_ARRAYS[6:], map(np.float64, settings), strict=True))
    arrays |= {
        "obs_mean": np.array([1.0, -2.0]),
        "obs_var": np.array([4.0, 0.25]),
        "obs_count": np.float64(12.0),
        "ret_mean": np.zeros(()),
        "ret_var": np.full((), 9.0),
        "ret_count": np.float64(7.0),
    }
    path = tmp_path / "model_vecnormalize.npz"
    np.savez(path, **arrays)
    frozen = learned.load_normalizer(path)
    assert isinstance(frozen, VecNormalize) and not frozen.training and not frozen.norm_reward
    # (x - mean) / sqrt(var + eps), clipped to +-5: (3 - 1) / 2 = 1, (-2 - -2) / 0.5 = 0
    out = frozen.normalize_obs(np.array([[3.0, -2.0], [100.0, -2.5]], np.float32))
    np.testing.assert_allclose(out, [[1.0, 0.0], [5.0, -1.0]], rtol=1e-6)
    assert frozen.obs_rms.count == 12.0  # applying them changed nothing
    again = learned.save_normalizer(frozen, tmp_path / "again_vecnormalize.npz")
    with np.load(again, allow_pickle=False) as data:
        for key in ("obs_mean", "obs_var", "obs_count", "ret_var", "ret_count", "gamma"):
            np.testing.assert_array_equal(data[key], arrays[key])
        assert data["norm_reward"] == 0.0  # frozen for evaluation: saved as it is now
    live = learned.load_normalizer(path, training=True)
    assert live.training and live.norm_reward and live.clip_reward == 10.0


def test_companion_files_are_named_after_the_archive(tmp_path):
    ckpt = tmp_path / "checkpoints" / "model_96_steps.zip"
    assert learned.normalizer_path(ckpt).name == "model_96_steps_vecnormalize.npz"
    assert learned.replay_buffer_path(tmp_path / "model.zip").name == "model_replay_buffer.pkl"


def test_normalizer_errors_name_the_file_and_the_policy_checks_the_statistics(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothing.npz not found"):
        learned.load_normalizer(tmp_path / "nothing.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not an npz")
    with pytest.raises(ValueError, match="could not read the normalisation statistics .*bad.npz"):
        learned.load_normalizer(bad)
    partial = tmp_path / "partial.npz"
    np.savez(partial, obs_mean=np.zeros(3))
    with pytest.raises(ValueError, match="could not read .* KeyError"):
        learned.load_normalizer(partial)
    arrays = {k: np.float64(1.0) for k in learned.NORMALIZER_ARRAYS}
    np.savez(tmp_path / "matrix.npz", **{**arrays, "obs_mean": np.zeros((2, 2))})
    with pytest.raises(ValueError, match=r"one observation vector, got mean shape \(2, 2\)"):
        learned.load_normalizer(tmp_path / "matrix.npz")

    model = learned.load_ppo(FORMAT1_PPO)
    meta = json.loads(FORMAT1_PPO.with_name("policy_meta.json").read_text())
    with pytest.raises(ValueError, match="normalize 'obs': pass its observation statistics"):
        learned.LearnedPolicy(model, "shared", {**meta, "normalize": "obs"})
    with pytest.raises(ValueError, match="normalize 'none': pass its observation statistics"):
        learned.LearnedPolicy(model, "shared", meta, normalizer=object())
    # The archive is a residual one: its input has the prior's 2 values appended.
    stand_in = SimpleNamespace(obs_rms=SimpleNamespace(mean=np.zeros(envs.observations.SIZE)))
    with pytest.raises(ValueError, match=r"statistics have shape \(48,\), .* input \(50,\)"):
        learned.LearnedPolicy(model, "shared", {**meta, "normalize": "obs"}, stand_in)


def test_metadata_without_a_floor_reads_as_the_rendered_one(old_pretrained):
    meta_path = old_pretrained.with_name("policy_meta.json")
    meta = json.loads(meta_path.read_text())
    assert "paint_floor" not in meta["env_overrides"]  # (written before it was recorded)
    read = learned.read_policy_meta(old_pretrained)
    assert read["env_overrides"] == {**meta["env_overrides"], "paint_floor": False}
    for paint in (True, False):  # a recorded floor is kept as it is
        meta_path.write_text(json.dumps({**meta, "env_overrides": {"paint_floor": paint}}))
        assert learned.read_policy_meta(old_pretrained)["env_overrides"] == {"paint_floor": paint}


def first_actions_by_hand(policy, inputs):
    """The deterministic network actions of a 4-frame policy's first step: each input after
    three zero frames, normalised by hand with the policy's statistics, predicted as one
    batch of the three robots, as the policy predicts them (a batch of one may round
    differently in the last float32 digits)."""
    stacked = np.stack([np.concatenate([np.zeros(3 * x.size, np.float32), x]) for x in inputs])
    rms, clip = policy.normalizer.obs_rms, policy.normalizer.clip_obs
    by_hand = np.clip((stacked - rms.mean) / np.sqrt(rms.var + 1e-8), -clip, clip)
    return policy.model.predict(by_hand.astype(np.float32), deterministic=True)[0]


def test_the_shipped_scratch_policy_is_sac_with_its_statistics():
    """pretrained-scratch: SAC, no prior, 4 stacked observations with an 8-beam proximity
    ring, statistics applied before the network (the first action of an episode equals the
    deterministic SAC action on the hand-normalised input: three zero frames, then the
    observation)."""
    policy = learned.load_learned_policy("pretrained-scratch")
    meta = policy.meta
    assert (meta["algorithm"], meta["normalize"], meta["prior"]) == ("SAC", "obs", "none")
    assert meta["frame_stack"] == 4 and meta["env_overrides"]["collision_penalty"] == 0.6
    assert meta["env_overrides"]["range_beams"] == 8
    assert policy.normalizer is not None and policy.prior is None
    rng = np.random.default_rng(3)
    size = envs.observations.SIZE + 8
    assert policy.obs_size == size
    obs = {a: rng.uniform(-1, 1, size).astype(np.float32) for a in envs.AGENTS}
    policy.reset(None)
    actions = policy.act(obs)
    want = first_actions_by_hand(policy, [obs[a] for a in envs.AGENTS])
    for i, agent in enumerate(envs.AGENTS):
        np.testing.assert_allclose(actions[agent], np.clip(want[i], -1, 1), atol=1e-6)
        assert actions[agent].dtype == np.float32 and np.all(np.abs(actions[agent]) <= 1)


def test_the_shipped_pretrained_is_a_sac_residual_on_the_default_heuristic():
    """pretrained: SAC on the default heuristic (no options), 4 stacked inputs of the
    observation with the ring and the heuristic's command appended; its first command is
    clip(heuristic + 0.5 * the SAC action on the hand-normalised input), and the network
    moves it away from the heuristic's."""
    from agents.registry import make_policy

    policy = learned.load_learned_policy("pretrained")
    meta = policy.meta
    assert (meta["algorithm"], meta["normalize"], meta["prior"]) == ("SAC", "obs", "heuristic")
    assert meta["prior_options"] == {} and meta["residual_scale"] == 0.5
    assert meta["frame_stack"] == 4 and meta["env_overrides"]["range_beams"] == 8
    env = envs.parallel_env("hard", max_cycles=3, range_beams=8)
    try:
        obs, _ = env.reset(seed=5)
        policy.reset(env, seed=5)
        heuristic = make_policy("heuristic")
        heuristic.reset(env, seed=5)
        prior = heuristic.act(obs)
        actions = policy.act(obs)
    finally:
        env.close()
    inputs = [np.concatenate([obs[a], prior[a]]) for a in envs.AGENTS]
    assert inputs[0].size == envs.observations.SIZE + 8 + 2  # the ring, the prior's command
    want = first_actions_by_hand(policy, inputs)
    moved = 0.0
    for i, agent in enumerate(envs.AGENTS):
        expect = np.clip(prior[agent] + 0.5 * np.clip(want[i], -1, 1), -1, 1)
        np.testing.assert_allclose(actions[agent], expect, atol=1e-6)
        moved = max(moved, float(np.max(np.abs(actions[agent] - prior[agent]))))
    assert moved > 0.01
