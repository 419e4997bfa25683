"""The parts of agents.cluster that need no running Ray: flags, addresses, checkpoint
files, step counting."""

import json
import math
import socket
import time

import numpy as np
import pytest

import envs
from agents import learned
from agents.cluster import policy as rllib_policy
from agents.cluster.connect import check_address
from agents.cluster.train import (
    RllibTrainConfig,
    ppo_settings,
    sampled_agent_steps,
    save_checkpoint,
)
from agents.training.cli import split_engine
from agents.training.config import PPO_HYPERPARAMETERS


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# ------------------------------------------------------------------ addresses
@pytest.mark.parametrize(
    "bad", ["", "nohost", "127.0.0.1:", ":6379", "127.0.0.1:0", "h:99999", "h:x"]
)
def test_malformed_address_is_refused(bad):
    with pytest.raises(ValueError, match="HOST:PORT"):
        check_address(bad)


def test_unreachable_address_is_named_quickly():
    port = free_port()  # nothing listens there any more
    t0 = time.monotonic()
    with pytest.raises(ConnectionError) as info:
        check_address(f"127.0.0.1:{port}", timeout_s=2.0)
    assert time.monotonic() - t0 < 5.0
    message = str(info.value)
    assert f"127.0.0.1:{port}" in message and "no Ray head answers" in message
    assert "ray start --head" in message


def test_reachable_address_passes():
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(1)
        port = server.getsockname()[1]
        assert check_address(f"127.0.0.1:{port}") == ("127.0.0.1", port)


# ---------------------------------------------------------------------- config
def test_engine_split_from_any_position():
    assert split_engine(["--timesteps", "5", "--engine", "rllib", "--out", "x"]) == (
        "rllib",
        ["--timesteps", "5", "--out", "x"],
    )
    assert split_engine(["--engine=rllib"]) == ("rllib", [])
    assert split_engine(["--out", "x"]) == ("sb3", ["--out", "x"])
    # a bad value stays for the SB3 parser to refuse with its choices
    assert split_engine(["--engine", "tf"]) == ("sb3", ["--engine", "tf"])


@pytest.mark.parametrize(
    ("field", "value", "flag"),
    [
        ("timesteps", 0, "--timesteps"),
        ("num_env_runners", -1, "--num-env-runners"),
        ("envs_per_runner", 0, "--envs-per-runner"),
        ("learning_rate", 0.0, "--learning-rate"),
        ("minibatch_size", 0, "--minibatch-size"),
        ("train_batch_size", 64, "--train-batch-size"),  # below the minibatch (128)
        ("scenario", "mars", "--scenario"),
        ("reward_mode", "money", "--reward-mode"),
        ("seed", 900_000, "--seed"),  # evaluation seeds
    ],
)
def test_bad_options_name_their_flag(tmp_path, field, value, flag):
    with pytest.raises(ValueError, match=flag):
        RllibTrainConfig(**{"timesteps": 100, "out": tmp_path, field: value})


def test_env_settings_are_checked_and_flagged_fields_refused(tmp_path):
    with pytest.raises(ValueError, match="--set reward_mode: use --reward-mode"):
        RllibTrainConfig(timesteps=10, out=tmp_path, env_settings={"reward_mode": "visibility"})
    with pytest.raises(ValueError, match="collision_penalty"):
        RllibTrainConfig(timesteps=10, out=tmp_path, env_settings={"collision_penalty": -1.0})
    c = RllibTrainConfig(timesteps=10, out=tmp_path, env_settings={"collision_penalty": 0.3})
    assert c.env_overrides() == {
        "reward_mode": "confidence",
        "paint_floor": True,
        "collision_penalty": 0.3,
    }
    with pytest.raises(TypeError):
        c.env_settings["num_boxes"] = 3  # read-only


def test_the_model_dir_reaches_the_env_overrides_and_is_checked(tmp_path):
    from tests.envs.helpers import relabelled_models

    blue = {"target_colour_rgb": (0.1, 0.3, 0.85)}
    with pytest.raises(ValueError, match="--set model_dir: use --model-dir"):
        RllibTrainConfig(timesteps=10, out=tmp_path, env_settings={"model_dir": "x"})
    with pytest.raises(ValueError, match="--model-dir / --set: the shipped perception models"):
        RllibTrainConfig(timesteps=10, out=tmp_path, env_settings=blue)
    models = relabelled_models(tmp_path / "blue", blue["target_colour_rgb"])
    c = RllibTrainConfig(timesteps=10, out=tmp_path, env_settings=blue, model_dir=models)
    assert c.env_overrides()["model_dir"] == models and c.record()["model_dir"] == models


def test_num_cpus_is_for_a_local_instance_only(tmp_path):
    with pytest.raises(ValueError, match="--num-cpus sizes a local instance"):
        RllibTrainConfig(timesteps=10, out=tmp_path, address="127.0.0.1:6379", num_cpus=2)


def test_ppo_settings_are_the_sb3_paths(tmp_path):
    s = ppo_settings(RllibTrainConfig(timesteps=10**6, out=tmp_path, learning_rate=1e-4))
    h = PPO_HYPERPARAMETERS
    assert s["lr"] == 1e-4
    assert (s["gamma"], s["lambda_"], s["clip_param"]) == (
        h["gamma"],
        h["gae_lambda"],
        h["clip_range"],
    )
    assert (s["entropy_coeff"], s["vf_loss_coeff"], s["grad_clip"]) == (
        h["ent_coef"],
        h["vf_coef"],
        h["max_grad_norm"],
    )
    assert s["use_kl_loss"] is False and s["num_epochs"] == h["n_epochs"]
    assert (s["train_batch_size_per_learner"], s["minibatch_size"]) == (4000, 128)
    small = ppo_settings(RllibTrainConfig(timesteps=100, out=tmp_path))  # one batch of 100
    assert (small["train_batch_size_per_learner"], small["minibatch_size"]) == (100, 100)


def test_sampled_steps_sum_robots_and_drop_nan():
    result = {"env_runners": {"num_agent_steps_sampled": {"a": np.int64(40), "b": 40, "c": 41}}}
    assert sampled_agent_steps(result) == 121
    dead = {"env_runners": {"num_agent_steps_sampled": {"a": math.nan, "b": math.nan}}}
    assert sampled_agent_steps(dead) == 0
    assert sampled_agent_steps({}) == 0


# ----------------------------------------------------------------- checkpoints
class FakeAlgo:
    """save_to_path writes a marker and a file, or fails halfway."""

    def __init__(self, fail: bool = False) -> None:
        self.fail = fail

    def save_to_path(self, path: str) -> None:
        from pathlib import Path

        Path(path).mkdir(parents=True)
        (Path(path) / "rllib_checkpoint.json").write_text("{}")
        if self.fail:
            raise OSError("disk full")
        (Path(path) / "state.pkl").write_text("whole")


def meta(t: int = 10) -> dict:
    return rllib_policy.rllib_meta("clear", {"reward_mode": "confidence", "paint_floor": True}, t)


def test_checkpoint_is_whole_or_absent(tmp_path):
    target = tmp_path / "step_10"
    with pytest.raises(OSError, match="disk full"):
        save_checkpoint(FakeAlgo(fail=True), target, meta())
    assert not target.exists()  # only the .partial directory, never the final name
    save_checkpoint(FakeAlgo(), target, meta(10))
    assert (target / "state.pkl").read_text() == "whole"
    assert json.loads((target / learned.META_NAME).read_text())["timesteps"] == 10
    save_checkpoint(FakeAlgo(), target, meta(20))  # replaces it
    assert json.loads((target / learned.META_NAME).read_text())["timesteps"] == 20
    assert [p.name for p in tmp_path.iterdir()] == ["step_10"]  # no .partial, no .old


def test_resolve_checkpoint_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        rllib_policy.resolve_checkpoint(tmp_path / "nothing")
    foreign = tmp_path / "foreign"  # an RLlib checkpoint of someone else's run
    foreign.mkdir()
    (foreign / "rllib_checkpoint.json").write_text("{}")
    with pytest.raises(ValueError, match="not one of `agents.train --engine rllib`"):
        rllib_policy.resolve_checkpoint(foreign)
    run = tmp_path / "run"  # a run whose final checkpoint never came
    run.mkdir()
    learned.write_policy_meta(run, {**meta(), "checkpoint": "final"})
    with pytest.raises(FileNotFoundError, match="may not have finished"):
        rllib_policy.resolve_checkpoint(run)
    assert rllib_policy.is_rllib_policy(run) and rllib_policy.is_rllib_policy(foreign)
    assert not rllib_policy.is_rllib_policy(tmp_path / "nothing")


def test_checkpoint_meta_of_another_env_is_refused(tmp_path):
    ckpt = tmp_path / "ckpt"
    ckpt.mkdir()
    (ckpt / "rllib_checkpoint.json").write_text("{}")
    learned.write_policy_meta(ckpt, {**meta(), "obs_size": 12})
    with pytest.raises(ValueError, match="obs_size is 12"):
        rllib_policy.read_checkpoint_meta(ckpt)
    learned.write_policy_meta(ckpt, {**meta(), "engine": "sb3"})
    with pytest.raises(ValueError, match="not an RLlib shared policy"):
        rllib_policy.read_checkpoint_meta(ckpt)


def test_damaged_module_is_named(tmp_path):
    pytest.importorskip("ray.rllib")
    ckpt = tmp_path / "ckpt"
    module = ckpt / rllib_policy.MODULE_PATH
    module.mkdir(parents=True)
    (ckpt / "rllib_checkpoint.json").write_text("{}")
    learned.write_policy_meta(ckpt, meta())
    (module / "class_and_ctor_args.pkl").write_bytes(b"\x80\x05garbage")
    with pytest.raises(ValueError, match="is damaged: its module cannot be loaded"):
        rllib_policy.load_rllib_policy(ckpt)
    import shutil

    shutil.rmtree(ckpt / "learner_group")
    with pytest.raises(ValueError, match="module directory .* is missing"):
        rllib_policy.load_rllib_policy(ckpt)


def test_commands_refuse_an_unreachable_address(capsys):
    pytest.importorskip("ray.rllib")
    from agents import evaluate
    from agents.training import cli

    address = f"127.0.0.1:{free_port()}"
    with pytest.raises(SystemExit) as info:
        cli.main(["--engine", "rllib", "--timesteps", "10", "--out", "x", "--address", address])
    assert info.value.code == 2
    assert f"--address {address}: no Ray head answers" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        evaluate.main(["--policy", "heuristic", "--scenario", "clear", "--workers", "2",
                       "--address", address])  # fmt: skip
    assert info.value.code == 2
    assert "no Ray head answers" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        evaluate.main(["--policy", "heuristic", "--scenario", "clear", "--address", address])
    assert "needs --workers" in capsys.readouterr().err


def test_module_of_another_env_is_refused(tmp_path):
    pytest.importorskip("ray.rllib")
    import gymnasium
    from ray.rllib.algorithms.ppo.torch.default_ppo_torch_rl_module import (
        DefaultPPOTorchRLModule,
    )

    ckpt = tmp_path / "ckpt"
    (ckpt / rllib_policy.MODULE_PATH).parent.mkdir(parents=True)
    (ckpt / "rllib_checkpoint.json").write_text("{}")
    learned.write_policy_meta(ckpt, meta())
    other = DefaultPPOTorchRLModule(  # a module for CartPole-sized observations
        observation_space=gymnasium.spaces.Box(-1, 1, (4,), np.float32),
        action_space=gymnasium.spaces.Box(-1, 1, (2,), np.float32),
        model_config={"fcnet_hiddens": [8]},
    )
    other.save_to_path(str(ckpt / rllib_policy.MODULE_PATH))
    with pytest.raises(ValueError, match=r"observations \(4,\).*a checkpoint of another env"):
        rllib_policy.load_rllib_policy(ckpt)


def test_the_training_evaluator_policy_takes_the_runs_ring():
    """An RLlib policy's observation size follows its metadata: the recorded obs_size, else
    the proximity ring of its env_overrides (the trainer's own evaluator passes only those);
    a ringed env is accepted with the ring and refused without it."""
    ringed = envs.parallel_env("clear", max_cycles=2, range_beams=4)
    policy = rllib_policy.RllibPolicy(object(), {"env_overrides": {"range_beams": 4}})
    assert policy.obs_size == envs.observations.SIZE + 4 == learned.meta_obs_size({"obs_size": 52})
    policy.reset(ringed)
    with pytest.raises(ValueError, match=r"shape \(48,\).*gives \(52,\)"):
        rllib_policy.RllibPolicy(object(), {}).reset(ringed)
    ringed.close()
