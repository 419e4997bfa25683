"""agents.training.config: TrainConfig checks itself, the rollout sizes, the CLI's config."""

import dataclasses
import json
import zipfile

import numpy as np
import pytest

import envs
from agents import learned
from agents.training import config as config_module
from agents.training.cli import build_parser, config_from_namespace
from agents.training.config import (
    EVAL_SEED_BASE,
    PPO_HYPERPARAMETERS,
    PRIOR_LOG_STD_INIT,
    SAC_HYPERPARAMETERS,
    TrainConfig,
    rollout_size,
)
from tests.agents.helpers import FORMAT1_PPO
from tests.envs.helpers import relabelled_models


def test_rollout_size_matches_hand_computed_values():
    # 2048 over 6 streams: 342 per stream -> 2 rollouts of 171 -> 176 (multiple of 8).
    assert rollout_size(2048, 6) == (176, 264)
    assert rollout_size(192, 3) == (64, 48)
    assert rollout_size(10**6, 6) == (256, 384)  # long budgets: the longest rollout
    assert rollout_size(5, 3) == (8, 6)  # tiny budgets still get one whole rollout
    assert rollout_size(2048, 6, n_steps=32) == (32, 48)  # given: kept


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("timesteps", 0, r"--timesteps must be an integer in [1, inf], got 0"),
        ("timesteps", 10.0, r"--timesteps must be an integer in [1, inf], got 10.0"),
        ("timesteps", np.int64(10), r"--timesteps must be an integer in [1, inf], got"),
        ("scenario", "moon", "--scenario must be one of ['clear', "),
        ("mode", "solo", "--mode must be one of ['shared', 'central'], got 'solo'"),
        ("n_envs", 65, "--n-envs must be an integer in [1, 64], got 65"),
        ("n_envs", True, "--n-envs must be an integer in [1, 64], got True"),
        ("seed", -1, "--seed must be an integer in [0, inf], got -1"),
        ("seed", EVAL_SEED_BASE - 1, "(seeds from 900000 on are kept for evaluation)"),
        ("reward_mode", "money", "--reward-mode must be one of"),
        ("eval_every", -5, "--eval-every must be an integer in [0, inf], got -5"),
        ("eval_episodes", 1.5, "--eval-episodes must be an integer in [0, inf], got 1.5"),
        ("checkpoint_every", -1, "--checkpoint-every must be an integer in [0, inf], got -1"),
        ("max_cycles", 0, "--max-cycles must be an integer in [1, inf], got 0"),
        (
            "max_cycles",
            2_000_000,
            "bad env settings: max_cycles must be an integer in [1, 1000000]",
        ),
        ("tensorboard", 3, "--tensorboard must be a bool or a directory path, got 3"),
        ("algo", "a2c", "--algo must be one of ['ppo', 'sac'], got 'a2c'"),
        ("normalize", "reward", "--normalize must be one of ['none', 'obs', 'obs+reward'], got"),
        # SAC settings with the default --algo ppo: refused, not ignored
        ("buffer_size", 1000, "--buffer-size is a SAC setting: it needs --algo sac, got --algo"),
        ("learning_starts", 0, "--learning-starts is a SAC setting: it needs --algo sac"),
        ("gradient_steps", 2, "got --algo ppo and --gradient-steps 2"),
        ("paint_floor", "yes", "bad env settings: paint_floor must be a bool"),
        ("out", 3, "--out must be a directory path, got 3"),
        ("resume", "missing.zip", "--resume 'missing.zip': no such file"),
        ("init", "teacher", "--init must be one of ['random', 'heuristic'], got 'teacher'"),
        ("bc_episodes", 0, "--bc-episodes must be an integer in [1, inf], got 0"),
        ("learning_rate", 0.0, "--learning-rate must be a number in (0, 1), got 0.0"),
        ("learning_rate", 1.0, "--learning-rate must be a number in (0, 1), got 1.0"),
        ("learning_rate", np.float32(1e-3), "--learning-rate must be a number in (0, 1)"),
        ("prior", "oracle", "--prior must be one of ['none', 'heuristic'], got 'oracle'"),
        ("residual_scale", 3.0, "residual_scale must be a number in (0, 2], got 3.0"),
        ("prior_options", {"standoff_m": 0.7}, "--prior-option needs --prior heuristic"),
        ("n_workers", 3, "--n-workers must be an integer in [1, 2], got 3"),
    ],
)
def test_every_field_is_checked_naming_its_flag_the_value_and_what_is_allowed(
    field, value, message, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)  # (a relative --resume is looked up here)
    options = {"timesteps": 10, "out": tmp_path / "run", field: value}
    with pytest.raises(ValueError) as err:
        TrainConfig(**options)
    assert message in str(err.value)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (
            {"mode": "central", "n_workers": 1},
            "--n-workers needs --mode shared, got --mode central",
        ),
        ({"mode": "central", "prior": "heuristic"}, "--prior heuristic needs --mode shared"),
        ({"init": "heuristic", "prior": "heuristic"}, "needs --mode shared and --init random"),
        ({"mode": "central", "init": "heuristic"}, "--init heuristic needs --mode shared"),
        (
            {"prior": "heuristic", "prior_options": {"standoff_m": 0}},
            "--prior-option: prior option: standoff_m must be a number in (0, inf]",
        ),
        ({"prior": "heuristic", "prior_options": {"speed": 1}}, "do not fit HeuristicPolicy"),
        (
            {"algo": "sac", "buffer_size": 100},
            "--buffer-size must be an integer in [256, 5000000], got 100",
        ),
        (
            {"algo": "sac", "buffer_size": 2.5e5},
            "--buffer-size must be an integer in [256, 5000000], got 250000.0",
        ),
        (
            {"algo": "sac", "learning_starts": -1},
            "--learning-starts must be an integer in [0, inf], got -1",
        ),
        (
            {"algo": "sac", "gradient_steps": np.int64(2)},
            "--gradient-steps must be an integer in [1, inf], got",
        ),
        ({"algo": "sac", "gradient_steps": 0}, "--gradient-steps must be an integer in [1, inf]"),
        ({"algo": "sac", "init": "heuristic"}, "--init heuristic needs --algo ppo"),
    ],
)
def test_options_that_depend_on_each_other(options, message, tmp_path):
    with pytest.raises(ValueError) as err:
        TrainConfig(timesteps=10, out=tmp_path, **options)
    assert message in str(err.value)


def test_out_must_not_be_a_file(tmp_path):
    existing = tmp_path / "a_file"
    existing.write_text("")
    with pytest.raises(ValueError, match="--out must be a directory, got the file"):
        TrainConfig(timesteps=10, out=existing)


def test_sac_settings_override_the_defaults_and_ppo_keeps_its_own(tmp_path):
    sac = TrainConfig(
        timesteps=10, out=tmp_path, algo="sac", buffer_size=5000, gradient_steps=3
    ).hyperparameters()
    assert sac == {**SAC_HYPERPARAMETERS, "buffer_size": 5000, "gradient_steps": 3}
    assert TrainConfig(timesteps=10, out=tmp_path, algo="sac").algorithm == "SAC"
    assert TrainConfig(timesteps=10, out=tmp_path).hyperparameters() == PPO_HYPERPARAMETERS
    # (the prior's initial log std is PPO's: SAC's actor has no such parameter)
    prior = TrainConfig(timesteps=10, out=tmp_path, algo="sac", prior="heuristic")
    assert prior.hyperparameters() == SAC_HYPERPARAMETERS


def test_tensorboard_without_the_package_names_the_extra(tmp_path, monkeypatch):
    monkeypatch.setattr(config_module, "tensorboard_available", lambda: False)
    for value in (True, str(tmp_path / "tb")):
        with pytest.raises(ValueError) as err:
            TrainConfig(timesteps=10, out=tmp_path, tensorboard=value)
        assert 'pip install -e ".[tensorboard]"' in str(err.value)
    TrainConfig(timesteps=10, out=tmp_path)  # off: no package needed
    monkeypatch.setattr(config_module, "tensorboard_available", lambda: True)
    config = TrainConfig(timesteps=10, out=tmp_path, tensorboard=tmp_path / "tb")
    assert config.record()["tensorboard"] == str(tmp_path / "tb")
    (tmp_path / "file").write_text("")
    with pytest.raises(ValueError, match="--tensorboard must be a directory, got the file"):
        TrainConfig(timesteps=10, out=tmp_path, tensorboard=tmp_path / "file")


def test_the_tensorboard_flag_takes_an_optional_directory(tmp_path):
    base = ["--timesteps", "10", "--out", str(tmp_path)]
    parser = build_parser()
    assert parser.parse_args(base).tensorboard is False
    assert parser.parse_args([*base, "--tensorboard"]).tensorboard is True
    assert parser.parse_args(["--tensorboard", "tb", *base]).tensorboard == "tb"


def test_a_config_is_frozen_and_its_record_is_json(tmp_path):
    config = TrainConfig(
        timesteps=10,
        out=tmp_path,
        prior="heuristic",
        prior_options={"standoff_m": 0.7},
        max_cycles=8,
        learning_rate=1e-4,
        algo="sac",
        normalize="obs",
        buffer_size=4096,
    )
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.n_envs = 4
    with pytest.raises(TypeError):
        config.prior_options["standoff_m"] = 0.1  # read-only, as the rest
    record = json.loads(json.dumps(config.record()))
    assert record["out"] == str(tmp_path) and record["prior_options"] == {"standoff_m": 0.7}
    assert TrainConfig(**record).record() == config.record()  # it rebuilds the config
    overrides = {"reward_mode": "confidence", "max_cycles": 8, "paint_floor": True}
    assert config.env_overrides() == overrides
    assert config.num_envs == 2 * len(envs.AGENTS)
    assert record["algo"] == "sac" and record["buffer_size"] == 4096
    assert config.sac_hyperparameters()["learning_rate"] == 1e-4
    hyper = config.ppo_hyperparameters()
    assert hyper["learning_rate"] == 1e-4
    assert hyper["policy_kwargs"]["log_std_init"] == PRIOR_LOG_STD_INIT
    assert PPO_HYPERPARAMETERS["learning_rate"] == 3e-4  # (not changed by a run)
    assert "log_std_init" not in PPO_HYPERPARAMETERS["policy_kwargs"]


def test_the_floor_is_painted_by_default_and_always_an_env_override_of_training(tmp_path):
    assert TrainConfig(timesteps=10, out=tmp_path).paint_floor is True
    for paint in (True, False):  # recorded either way: a policy says which floor it had
        config = TrainConfig(timesteps=10, out=tmp_path, max_cycles=8, paint_floor=paint)
        overrides = config.env_overrides()
        assert overrides == {"reward_mode": "confidence", "max_cycles": 8, "paint_floor": paint}
        assert envs.make_config("clear", **overrides).paint_floor is paint
        assert config.record()["paint_floor"] is paint  # config.json's args


@pytest.mark.parametrize(
    ("flags", "painted"), [([], True), (["--paint-floor"], True), (["--no-paint-floor"], False)]
)
def test_the_floor_flags_reach_the_config_and_the_env_overrides(tmp_path, flags, painted):
    ns = build_parser().parse_args(["--timesteps", "10", "--out", str(tmp_path), *flags])
    config = config_from_namespace(ns)
    assert config.paint_floor is painted
    assert envs.make_config(config.scenario, **config.env_overrides()).paint_floor is painted


# ------------------------------------------------------------------ resume floor
def _checkpoint(directory, **overrides):
    """A checkpoint .zip (the entries agents.learned checks for) and the policy_meta.json
    beside it of a shared PPO run with the env overrides ``overrides``."""
    directory.mkdir(exist_ok=True)
    path = directory / "model.zip"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("data", "{}")
        archive.writestr("policy.pth", b"")
    learned.write_policy_meta(directory, learned.policy_meta("shared", "hard", overrides))
    return path


def test_resume_of_a_run_from_before_the_floor_was_recorded_needs_no_paint_floor(tmp_path):
    old = _checkpoint(tmp_path / "old", reward_mode="confidence")  # no paint_floor: rendered
    with pytest.raises(ValueError) as err:
        TrainConfig(10, out=tmp_path / "run", resume=old)
    assert str(err.value) == (
        f"--resume {str(old)!r} was trained on the rendered floor (paint_floor false, or none "
        "recorded), but paint_floor is true; pass --no-paint-floor to resume it"
    )
    assert TrainConfig(10, out=tmp_path / "run", resume=old, paint_floor=False).resume == old
    # through the CLI: a usage error, and accepted with --no-paint-floor
    argv = ["--timesteps", "10", "--out", str(tmp_path / "run"), "--resume", str(old)]
    with pytest.raises(ValueError, match="pass --no-paint-floor to resume it"):
        config_from_namespace(build_parser().parse_args(argv))
    ns = build_parser().parse_args([*argv, "--no-paint-floor"])
    assert config_from_namespace(ns).paint_floor is False


def test_resume_of_a_run_with_a_recorded_floor_needs_the_same(tmp_path):
    for paint in (True, False):
        ckpt = _checkpoint(tmp_path / str(paint), paint_floor=paint)
        assert TrainConfig(10, out=tmp_path / "run", resume=ckpt, paint_floor=paint).resume == ckpt
        with pytest.raises(ValueError) as err:
            TrainConfig(10, out=tmp_path / "run", resume=ckpt, paint_floor=not paint)
        trained, want = {
            True: ("the painted floor (paint_floor true)", "--paint-floor"),
            False: ("the rendered floor (paint_floor false, or none recorded)", "--no-paint-floor"),
        }[paint]
        assert str(err.value) == (
            f"--resume {str(ckpt)!r} was trained on {trained}, but paint_floor is "
            f"{str(not paint).lower()}; pass {want} to resume it"
        )
    bad = _checkpoint(tmp_path / "bad", paint_floor="yes")
    with pytest.raises(ValueError, match="env_overrides.paint_floor of its policy_meta.json "):
        TrainConfig(10, out=tmp_path / "run", resume=bad)


def test_an_archive_without_a_recorded_floor_resumes_only_on_the_rendered_one(tmp_path):
    # the format-1 archive was trained before the floor was recorded (on the rendered one)
    written = json.loads(FORMAT1_PPO.with_name(learned.META_NAME).read_text())
    assert "paint_floor" not in written["env_overrides"]
    meta = learned.read_policy_meta(FORMAT1_PPO)
    assert meta["env_overrides"]["paint_floor"] is False  # as read: the rendered floor
    same = dict(
        resume=FORMAT1_PPO,
        prior="heuristic",
        prior_options=meta["prior_options"],
        residual_scale=meta["residual_scale"],
    )
    with pytest.raises(ValueError, match="rendered floor .* pass --no-paint-floor"):
        TrainConfig(10, out=tmp_path, **same)
    assert TrainConfig(10, out=tmp_path, paint_floor=False, **same).paint_floor is False


def test_the_parser_defaults_are_the_config_defaults(tmp_path):
    ns = build_parser().parse_args(["--timesteps", "10", "--out", str(tmp_path)])
    assert config_from_namespace(ns) == TrainConfig(timesteps=10, out=str(tmp_path))
    ns = build_parser().parse_args(
        ["--timesteps", "10", "--out", str(tmp_path), "--prior", "heuristic"]
        + ["--prior-option", "standoff_m=0.7", "--prior-option", "recovery=face"]
    )
    config = config_from_namespace(ns)
    assert dict(config.prior_options) == {"standoff_m": 0.7, "recovery": "face"}


# ------------------------------------------------------------------ env settings
def test_set_pairs_reach_the_env_overrides_and_the_record(tmp_path):
    argv = ["--timesteps", "10", "--out", str(tmp_path), "--set", "collision_penalty=0.3"]
    blue = ["--set", "target_colour_rgb=0.1,0.3,0.85"]
    models = relabelled_models(tmp_path / "blue", (0.1, 0.3, 0.85))
    config = config_from_namespace(build_parser().parse_args([*argv, *blue, "--model-dir", models]))
    overrides = config.env_overrides()
    assert overrides["model_dir"] == models  # (recorded in policy_meta.json: env_overrides)
    assert overrides["collision_penalty"] == 0.3
    assert overrides["target_colour_rgb"] == (0.1, 0.3, 0.85)
    cfg = envs.make_config("hard", **overrides)
    assert cfg.collision_penalty == 0.3 and cfg.target_colour_rgb == (0.1, 0.3, 0.85)
    assert json.loads(json.dumps(config.record()))["env_settings"] == {
        "collision_penalty": 0.3,
        "target_colour_rgb": [0.1, 0.3, 0.85],
    }
    with pytest.raises(TypeError):
        config.env_settings["num_boxes"] = 3  # read-only


def test_the_models_are_checked_against_the_target_before_training(tmp_path):
    out = tmp_path / "run"
    blue = {"target_colour_rgb": (0.1, 0.3, 0.85)}
    with pytest.raises(ValueError, match=r"^--model-dir / --set: the shipped perception") as err:
        TrainConfig(10, out=out, env_settings=blue)  # the red models for a blue car
    assert "python -m perception.train --scenario hard --set target_colour_rgb=0.1,0.3,0.85" in (
        str(err.value)
    )
    with pytest.raises(ValueError, match="model file not found"):
        TrainConfig(10, out=out, model_dir=str(tmp_path / "none"))
    models = relabelled_models(tmp_path / "blue", (0.1, 0.3, 0.85))
    assert TrainConfig(10, out=out, env_settings=blue, model_dir=models).model_dir == models
    # a resumed run needs the checkpoint's models
    ckpt = _checkpoint(tmp_path / "c", paint_floor=True, model_dir=models, **blue)
    assert TrainConfig(10, out=out, resume=ckpt, model_dir=models, env_settings=blue).resume
    mismatch = {**blue, "allow_model_mismatch": True}  # (past the model check, to the resume's)
    with pytest.raises(ValueError, match=f"trained with --model-dir {models}, but it is None"):
        with pytest.warns(UserWarning, match="allow_model_mismatch=True"):
            TrainConfig(10, out=out, resume=ckpt, env_settings=mismatch)


@pytest.mark.parametrize(
    ("pair", "message"),
    [
        ("model_dir=x", "--set model_dir: use --model-dir (a flag of its own)"),
        ("reward_mode=visibility", "--set reward_mode: use --reward-mode (a flag of its own)"),
        ("paint_floor=false", "--set paint_floor: use --paint-floor (a flag of its own)"),
        ("collision_penalty=-3", "collision_penalty must be a number in [0.0, 100.0], got -3"),
        ("no_such_field=1", "--set must be NAME=VALUE with NAME an EnvConfig field"),
    ],
)
def test_bad_set_pairs_name_the_flag_and_the_value(tmp_path, pair, message):
    ns = build_parser().parse_args(["--timesteps", "10", "--out", str(tmp_path), "--set", pair])
    with pytest.raises(ValueError) as err:
        config_from_namespace(ns)
    assert message in str(err.value)


def test_resume_needs_the_env_settings_it_was_trained_with(tmp_path):
    ckpt = _checkpoint(tmp_path / "c", paint_floor=True, collision_penalty=0.3, num_boxes=2)
    settings = {"collision_penalty": 0.3, "num_boxes": 2}
    resumed = TrainConfig(10, out=tmp_path / "run", resume=ckpt, env_settings=settings)
    assert resumed.resume == ckpt
    with pytest.raises(ValueError) as err:
        TrainConfig(10, out=tmp_path / "run", resume=ckpt)
    assert str(err.value) == (
        f"--resume {str(ckpt)!r} was trained with the env settings "
        "{'num_boxes': 2} (--set), but they are {}"
    )
    # the reward shaping may change: the next stage of a curriculum
    stage = {"collision_penalty": 1.0, "num_boxes": 2, "false_lock_penalty": 1.0}
    stage |= {"clearance_penalty": 0.2, "clearance_margin_m": 0.1}
    nxt = TrainConfig(10, out=tmp_path / "run", resume=ckpt, env_settings=stage)
    assert nxt.env_overrides()["collision_penalty"] == 1.0
    assert nxt.env_overrides()["clearance_penalty"] == 0.2
    assert TrainConfig(10, out=tmp_path / "run", resume=ckpt, env_settings={"num_boxes": 2})
