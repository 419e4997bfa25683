"""Training (both modes), checkpoints and resume, the CLI's usage errors, and loading the
trained policy with ``agents.learned``."""

import csv
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecCheckNan

import envs
from agents import learned, train
from agents.learned import load_learned_policy
from agents.sb3_vec import MultiRobotVecEnv
from agents.train import TrainConfig
from common.versions import library_versions

ROOT = Path(__file__).resolve().parents[2]
TINY = dict(scenario="clear", seed=0, n_envs=1, max_cycles=8, eval_every=96, eval_episodes=1)


def _train(timesteps, n_steps=None, **options):
    """A tiny run without a progress bar."""
    config = TrainConfig(timesteps, **{**TINY, **options})
    return train.train(config, n_steps=n_steps, progress_bar=False)


@pytest.fixture(scope="module")
def shared_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("shared")
    # Two rollouts of 32 steps x 3 streams: a boundary at 96 for the evaluation and checkpoint.
    return _train(192, out=out, mode="shared", checkpoint_every=96, n_steps=32)


@pytest.fixture(scope="module")
def central_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("central")
    # on the rendered floor (the shared run has the default, painted one)
    return _train(96, out=out, mode="central", checkpoint_every=0, paint_floor=False)


def _eval_rows(out):
    with (Path(out) / "eval_log.csv").open(newline="") as f:
        return list(csv.DictReader(f))


# ---------------------------------------------------------------------- training
def test_ppo_learns_on_the_vec_env_under_vec_check_nan():
    venv = VecCheckNan(
        MultiRobotVecEnv("clear", n_envs=1, seed=1, max_cycles=8), raise_exception=True
    )
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=24, n_epochs=2, seed=0, device="cpu")
    model.learn(48)
    assert model.num_timesteps == 48
    venv.close()


def test_shared_run_writes_its_outputs(shared_run):
    out = Path(shared_run.out)
    assert shared_run.num_timesteps == 192 and shared_run.num_envs == 3
    assert (shared_run.n_steps, shared_run.batch_size) == (32, 24)
    config = json.loads((out / "config.json").read_text())
    assert config["args"]["timesteps"] == 192 and config["args"]["mode"] == "shared"
    # the floor is always recorded: painted, the default
    assert config["env_overrides"] == {
        "reward_mode": "confidence",
        "max_cycles": 8,
        "paint_floor": True,
    }
    assert config["args"]["paint_floor"] is True
    assert config["ppo"]["learning_rate"] == train.PPO_HYPERPARAMETERS["learning_rate"]
    # the installed versions, the simulation and perception stack's too (common.versions)
    assert config["versions"] == library_versions()
    assert "opencv-python-headless" in config["versions"]
    meta = json.loads((out / "policy_meta.json").read_text())
    assert meta["mode"] == "shared" and meta["scenario"] == "clear"
    assert meta["obs_size"] == envs.observations.SIZE
    assert meta["env_overrides"] == config["env_overrides"]
    rows = _eval_rows(out)
    assert [int(r["timesteps"]) for r in rows] == [0, 96, 192]
    assert list(rows[0]) == list(train.EVAL_COLUMNS)
    for row in rows:
        for key in ("mean_V", "team_accuracy", "mean_reward"):
            float(row[key])  # a number (or nan)
    ckpts = sorted(p.name for p in (out / "checkpoints").glob("*.zip"))
    assert ckpts == ["model_192_steps.zip", "model_96_steps.zip"]
    assert (out / "checkpoints" / "policy_meta.json").is_file()
    assert (out / "logs" / "progress.csv").is_file()
    summary = json.loads((out / "train_summary.json").read_text())
    assert summary["trained_timesteps"] == 192 and summary["agent_steps_per_s"] > 0


@pytest.mark.parametrize("run_name", ["shared_run", "central_run"])
def test_the_last_evaluation_is_of_the_saved_final_policy(run_name, request):
    run = request.getfixturevalue(run_name)
    policy = load_learned_policy(run.model_path)
    figures = train.evaluate_learned(policy, "clear", policy.meta["env_overrides"], episodes=1)
    last = _eval_rows(run.out)[-1]
    assert int(last["timesteps"]) == run.num_timesteps
    for key in ("mean_V", "team_accuracy", "mean_reward", "mean_return"):
        assert float(last[key]) == pytest.approx(figures[key], nan_ok=True), key


@pytest.mark.parametrize("run_name", ["shared_run", "central_run"])
def test_trained_policy_loads_and_acts(run_name, request):
    run = request.getfixturevalue(run_name)
    policy = load_learned_policy(run.model_path)
    assert policy.mode == run_name.split("_")[0]
    env = envs.parallel_env("clear", **policy.meta["env_overrides"])
    try:
        obs, _ = env.reset(seed=0)
        policy.reset(env, seed=0)
        steps = 0
        while env.agents:
            actions = policy.act(obs)
            assert set(actions) == set(envs.AGENTS)
            for a in actions.values():
                assert a.dtype == np.float32 and a.shape == (2,)
                assert np.all(np.abs(a) <= 1.0)
            assert all(
                np.array_equal(actions[a], b) for a, b in policy.act(obs).items()
            )  # deterministic
            # The batched/concatenated prediction equals the model applied by hand.
            if policy.mode == "shared":
                for a in envs.AGENTS:
                    single, _ = policy.model.predict(obs[a], deterministic=True)
                    np.testing.assert_allclose(actions[a], np.clip(single, -1, 1), atol=1e-6)
            else:
                joint, _ = policy.model.predict(
                    np.concatenate([obs[a] for a in envs.AGENTS]), deterministic=True
                )
                np.testing.assert_allclose(
                    np.concatenate([actions[a] for a in envs.AGENTS]),
                    np.clip(joint, -1, 1),
                    atol=1e-6,
                )
            obs, *_ = env.step(actions)
            steps += 1
        assert steps == 8
    finally:
        env.close()
    # A run directory works too.
    assert load_learned_policy(run.out).mode == policy.mode


def test_central_run_counts_env_steps(central_run):
    assert central_run.num_envs == 1 and central_run.num_timesteps == 96
    assert central_run.agent_steps_per_s == pytest.approx(3 * central_run.env_steps_per_s)
    assert [int(r["timesteps"]) for r in _eval_rows(central_run.out)] == [0, 96]


def test_a_run_on_the_rendered_floor_records_it(central_run):
    out = Path(central_run.out)
    config = json.loads((out / "config.json").read_text())
    assert config["args"]["paint_floor"] is False
    assert config["env_overrides"]["paint_floor"] is False
    for meta_dir in (out, out / "checkpoints"):
        meta = json.loads((meta_dir / "policy_meta.json").read_text())
        assert meta["env_overrides"]["paint_floor"] is False


def test_resume_continues_the_timestep_count(shared_run, tmp_path):
    ckpt = Path(shared_run.out) / "checkpoints" / "model_96_steps.zip"
    # The checkpoint keeps its rollout (32 steps x 3 streams): 96 more is one rollout.
    result = _train(96, out=tmp_path, mode="shared", resume=ckpt, checkpoint_every=0)
    assert (result.n_steps, result.batch_size) == (32, 24)
    assert result.num_timesteps == 96 + 96 and result.trained_timesteps == 96
    assert [int(r["timesteps"]) for r in _eval_rows(tmp_path)] == [96, 192]
    config = json.loads((tmp_path / "config.json").read_text())
    assert config["start_timesteps"] == 96 and config["args"]["resume"] == str(ckpt)
    with pytest.raises(ValueError, match="trained with --mode shared, but --mode is central"):
        TrainConfig(96, out=tmp_path / "x", mode="central", resume=ckpt)
    with pytest.raises(ValueError, match="trained with --prior none; pass the same, got --prior h"):
        TrainConfig(96, out=tmp_path / "x", mode="shared", resume=ckpt, prior="heuristic")
    assert not (tmp_path / "x").exists()  # refused before any work


# --------------------------------------------------------------------------- CLI
@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--timesteps", "0"], "--timesteps must be an integer in [1, inf], got 0"),
        (["--timesteps", "ten"], "--timesteps"),
        (["--scenario", "moon"], "--scenario must be one of"),
        (["--mode", "solo"], "--mode must be one of ['shared', 'central'], got 'solo'"),
        (["--n-envs", "0"], "--n-envs must be an integer in [1, 64], got 0"),
        (["--seed", "-1"], "--seed must be an integer in [0, inf], got -1"),
        (["--seed", "899999", "--n-envs", "2"], "kept for evaluation"),
        (["--reward-mode", "money"], "--reward-mode must be one of"),
        (["--eval-every", "-5"], "--eval-every must be an integer in [0, inf], got -5"),
        (["--eval-episodes", "-1"], "--eval-episodes"),
        (["--checkpoint-every", "-1"], "--checkpoint-every"),
        (["--max-cycles", "0"], "--max-cycles must be an integer in [1, inf], got 0"),
        (["--resume", "missing.zip"], "--resume 'missing.zip': no such file"),
        (["--n-envs", "2", "--n-workers", "3"], "--n-workers must be an integer in [1, 2], got 3"),
        (["--mode", "central", "--n-workers", "1"], "--n-workers needs --mode shared"),
        (["--prior", "oracle"], "--prior: invalid choice"),
        (["--learning-rate", "1.5"], "--learning-rate must be a number in (0, 1), got 1.5"),
        (["--prior", "heuristic", "--mode", "central"], "--prior heuristic needs --mode shared"),
        (["--residual-scale", "0"], "residual_scale must be a number in (0, 2]"),
    ],
)
def test_cli_usage_errors_exit_2_naming_the_flag(argv, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    base = {"--timesteps": "10", "--out": str(tmp_path / "run")}
    for flag, value in zip(argv[::2], argv[1::2], strict=True):
        base[flag] = value
    args = [x for kv in base.items() for x in kv]
    with pytest.raises(SystemExit) as exc:
        train.main(args)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_cli_rejects_a_resume_file_that_is_not_a_model(tmp_path, capsys):
    bad = tmp_path / "bad.zip"
    bad.write_bytes(b"not a zip")
    with pytest.raises(SystemExit) as exc:
        train.main(["--timesteps", "10", "--out", str(tmp_path / "o"), "--resume", str(bad)])
    assert exc.value.code == 2
    assert "not a readable zip archive" in capsys.readouterr().err


def test_cli_module_entry_point_reports_usage_errors():
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "agents.train",
            "--timesteps",
            "5",
            "--out",
            "/tmp/unused",
            "--scenario",
            "moon",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "--scenario must be one of" in proc.stderr


# ------------------------------------------------------------------ loader errors
def _copy_run(run, directory):
    directory.mkdir()
    for name in ("model.zip", "policy_meta.json"):
        (directory / name).write_bytes((Path(run.out) / name).read_bytes())
    return directory / "model.zip"


def test_loader_errors_name_the_file(shared_run, tmp_path, monkeypatch):
    with pytest.raises(FileNotFoundError, match="nothing.zip"):
        load_learned_policy(tmp_path / "nothing.zip")

    garbage = tmp_path / "garbage" / "model.zip"
    garbage.parent.mkdir()
    garbage.write_bytes(b"\x00" * 100)
    with pytest.raises(ValueError, match="garbage/model.zip is not a readable zip"):
        load_learned_policy(garbage)

    other = tmp_path / "other" / "model.zip"
    other.parent.mkdir()
    with zipfile.ZipFile(other, "w") as z:
        z.writestr("hello.txt", "hi")
    with pytest.raises(ValueError, match="not a Stable-Baselines3 model archive"):
        load_learned_policy(other)

    # A corrupt SB3 archive: the right entries, broken content.
    broken = tmp_path / "broken" / "model.zip"
    _copy_run(shared_run, broken.parent)
    with zipfile.ZipFile(broken, "w") as z:
        z.writestr("data", "{not json")
        z.writestr("policy.pth", b"junk")
    with pytest.raises(ValueError, match="could not load the PPO model .*broken/model.zip"):
        load_learned_policy(broken)

    no_meta = _copy_run(shared_run, tmp_path / "no_meta")
    (no_meta.parent / "policy_meta.json").unlink()
    with pytest.raises(FileNotFoundError, match="no_meta/policy_meta.json not found"):
        load_learned_policy(no_meta)

    wrong_mode = _copy_run(shared_run, tmp_path / "wrong_mode")
    meta_path = wrong_mode.parent / "policy_meta.json"
    meta = json.loads(meta_path.read_text())
    meta_path.write_text(json.dumps({**meta, "mode": "central"}))
    with pytest.raises(ValueError, match="does not match its policy_meta.json"):
        load_learned_policy(wrong_mode)
    meta_path.write_text(json.dumps({**meta, "obs_size": 7}))
    with pytest.raises(ValueError, match="obs_size is 7"):
        load_learned_policy(wrong_mode)
    meta_path.write_text("{")
    with pytest.raises(ValueError, match="not a valid JSON"):
        load_learned_policy(wrong_mode)

    for name in learned.SHIPPED:
        monkeypatch.setitem(learned.SHIPPED, name, tmp_path / "pretrained" / "model.zip")
        with pytest.raises(FileNotFoundError, match=f"{name}.*python -m agents.train"):
            load_learned_policy(name)
        monkeypatch.setitem(learned.SHIPPED, name, Path(shared_run.model_path))
        assert load_learned_policy(name).mode == "shared"


def test_central_policy_needs_every_robot(central_run):
    policy = load_learned_policy(central_run.model_path)
    obs = {a: np.zeros(envs.observations.SIZE, np.float32) for a in envs.AGENTS[:2]}
    with pytest.raises(ValueError, match="robot_2"):
        policy.act(obs)
