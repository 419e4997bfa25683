"""Resuming with the track fields switched on (``agents.training.widen``): the column map by
hand, widened SAC and PPO networks that compute what the checkpoint's did, the statistics
extended, the settings a resume may change, and a run resumed so."""

import json
from pathlib import Path

import gymnasium
import numpy as np
import pytest
import torch

import envs
from agents import learned
from agents.runner import evaluate
from agents.training.config import TrainConfig
from agents.training.loop import train
from agents.training.widen import (
    old_columns,
    resumable_settings,
    widen_model,
    widen_normalizer,
)
from envs import observations as obs_table
from tests.agents.helpers import TINY_SAC_RUN


class _Box(gymnasium.Env):
    def __init__(self, size: int) -> None:
        self.observation_space = gymnasium.spaces.Box(-1.0, 1.0, (size,), np.float32)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)

    def reset(self, *, seed=None, options=None):
        return np.zeros(self.observation_space.shape, np.float32), {}

    def step(self, action):
        return np.zeros(self.observation_space.shape, np.float32), 0.0, False, False, {}


def _model(algo: str, size: int, seed: int, arch=(8, 8)):
    from stable_baselines3 import PPO, SAC

    cls = {"sac": SAC, "ppo": PPO}[algo]
    kwargs = {"learning_starts": 0} if algo == "sac" else {"n_steps": 8, "batch_size": 8}
    return cls(
        "MlpPolicy",
        _Box(size),
        policy_kwargs={"net_arch": list(arch)},
        seed=seed,
        device="cpu",
        **kwargs,
    )


def test_old_columns_by_hand():
    # 2 stacked rows of 2 old fields, now 3 fields each: (f0 a, f0 b, f1 a, f1 b) at 0, 1, 3, 4
    assert old_columns(2, 3, 2).tolist() == [0, 1, 3, 4]
    assert old_columns(3, 5, 1).tolist() == [0, 1, 2]
    with pytest.raises(ValueError, match="n_old <= n_new, got 4 and 3"):
        old_columns(4, 3, 1)


@pytest.mark.parametrize("algo", ["sac", "ppo"])
def test_a_widened_network_computes_what_the_checkpoints_did(algo):
    n_old, n_new, frames = 4, 6, 3
    old = _model(algo, n_old * frames, seed=1)
    new = _model(algo, n_new * frames, seed=2)
    columns = old_columns(n_old, n_new, frames)
    widened = widen_model(old, new, columns)
    assert widened  # (the first layers)
    rng = np.random.default_rng(0)
    x_old = rng.uniform(-1, 1, (16, n_old * frames)).astype(np.float32)
    x_new = rng.uniform(-1, 1, (16, n_new * frames)).astype(np.float32)  # new columns: noise
    x_new[:, columns] = x_old
    act_old, _ = old.predict(x_old, deterministic=True)
    act_new, _ = new.predict(x_new, deterministic=True)
    np.testing.assert_allclose(act_new, act_old, rtol=0, atol=1e-6)
    with torch.no_grad():
        if algo == "sac":
            a = torch.as_tensor(rng.uniform(-1, 1, (16, 2)).astype(np.float32))
            q_old = old.critic(torch.as_tensor(x_old), a)
            q_new = new.critic(torch.as_tensor(x_new), a)
            qt_new = new.critic_target(torch.as_tensor(x_new), a)
            for qo, qn, qt in zip(q_old, q_new, qt_new, strict=True):
                np.testing.assert_allclose(qn.numpy(), qo.numpy(), atol=1e-6)
                np.testing.assert_allclose(qt.numpy(), qo.numpy(), atol=1e-6)  # (a copy)
            assert float(new.log_ent_coef) == float(old.log_ent_coef)
        else:
            v_old = old.policy.predict_values(torch.as_tensor(x_old))
            v_new = new.policy.predict_values(torch.as_tensor(x_new))
            np.testing.assert_allclose(v_new.numpy(), v_old.numpy(), atol=1e-6)
    # the new columns' weights are zero, the old ones the checkpoint's
    first = new.policy.state_dict()[widened[0]]
    keep = np.setdiff1d(np.arange(n_new * frames), columns)
    assert not first[:, keep].any()
    assert torch.equal(first[:, columns], old.policy.state_dict()[widened[0]][:, : len(columns)])


def test_another_architecture_is_not_widened():
    old = _model("sac", 4, seed=1, arch=(8, 8))
    new = _model("sac", 6, seed=2, arch=(16, 8))
    with pytest.raises(ValueError, match=r"latent_pi.0.weight has shape \(8, 4\).*\(16, 6\)"):
        widen_model(old, new, old_columns(4, 6, 1))


def test_the_statistics_are_extended_in_their_columns():
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    normalizer = VecNormalize(DummyVecEnv([lambda: _Box(6)]))
    normalizer.obs_rms.mean = np.array([1.0, 2.0, 3.0, 4.0])
    normalizer.obs_rms.var = np.array([5.0, 6.0, 7.0, 8.0])
    widen_normalizer(normalizer, old_columns(2, 3, 2))
    assert normalizer.obs_rms.mean.tolist() == [1.0, 2.0, 0.0, 3.0, 4.0, 0.0]
    assert normalizer.obs_rms.var.tolist() == [5.0, 6.0, 1.0, 7.0, 8.0, 1.0]
    with pytest.raises(ValueError, match=r"shape \(6,\), the checkpoint's input \(2,\)"):
        widen_normalizer(normalizer, old_columns(1, 3, 2))


def test_a_resume_may_switch_the_track_on_in_the_shared_mode_only():
    recorded = {"range_beams": 8, "collision_penalty": 0.3, "paint_floor": True}
    asked = {"range_beams": 8, "collision_penalty": 0.6, "track_fields": True}
    assert resumable_settings("c.zip", "shared", recorded, asked) == (
        {"range_beams": 8},
        {"range_beams": 8},
    )
    with pytest.raises(ValueError, match="needs --mode shared, got --mode central"):
        resumable_settings("c.zip", "central", recorded, asked)
    with pytest.raises(ValueError, match=r"'c.zip' was trained with track_fields true"):
        resumable_settings("c.zip", "shared", {**recorded, "track_fields": True}, recorded)


def test_a_run_resumed_with_the_track_starts_from_the_checkpoints_weights(tmp_path):
    run = dict(TINY_SAC_RUN, normalize="obs", frame_stack=2)
    first = Path(train(TrainConfig(24, out=tmp_path / "a", **run), progress_bar=False).out)
    # 12 more timesteps: fewer than learning_starts (24), so SAC only collects
    second = train(
        TrainConfig(
            12,
            out=tmp_path / "b",
            resume=str(first / "model.zip"),
            env_settings={"track_fields": True},
            **run,
        ),
        progress_bar=False,
    )
    out = Path(second.out)
    assert second.num_timesteps - second.trained_timesteps == 24  # (its count goes on)
    meta = json.loads((out / "policy_meta.json").read_text())
    n_old, n_new = obs_table.SIZE, obs_table.observation_size(0, True)
    assert meta["obs_size"] == n_new
    assert meta["env_overrides"]["track_fields"] is True
    record = json.loads((out / "config.json").read_text())
    assert record["replay_buffer"] == "empty (the observation was widened)"
    assert record["widened"] == [
        "actor.latent_pi.0.weight",
        "critic.qf0.0.weight",
        "critic.qf1.0.weight",
        "critic_target.qf0.0.weight",
        "critic_target.qf1.0.weight",
    ]
    old = learned.load_model(first / "model.zip", "SAC")
    new = learned.load_model(out / "model.zip", "SAC")
    columns = old_columns(n_old, n_new, 2)
    for name, weight in new.policy.state_dict().items():
        value = old.policy.state_dict()[name]
        if weight.shape == value.shape:
            assert torch.equal(weight, value), name
        else:
            assert torch.equal(weight[:, columns], value[:, : len(columns)]), name
    stats = learned.load_normalizer(learned.normalizer_path(out / "model.zip"))
    assert stats.obs_rms.mean.shape == (2 * n_new,)
    # agents.evaluate gives it the track fields it was trained with; an env without them
    # is refused, naming them
    assert evaluate(str(out / "model.zip"), "clear", 1, 3, max_cycles=4, progress=False)["steps"]
    policy = learned.load_learned_policy(out)
    assert policy.obs_size == n_new
    plain = envs.parallel_env("clear", max_cycles=2)
    try:
        with pytest.raises(ValueError, match=rf"\({n_new},\) \(the track fields\), the env gives"):
            policy.reset(plain)
    finally:
        plain.close()


def test_the_layout_note_names_the_ring_and_the_track():
    note = obs_table.layout_note
    assert note({"env_overrides": {"range_beams": 8, "track_fields": True}}) == (
        " (a proximity ring of range_beams=8) (the track fields)"
    )
    assert note({"env_overrides": {"track_fields": False}}) == ""
    assert note({}) == ""
