"""--speed-range forward / no-reverse: the speed action a commands (a + 1) / 2 / max(0, a),
never backwards. What the env gets in training must be what the learned policy commands at
evaluation; the setting is recorded in policy_meta.json, may change on resume (a stage that starts
SAC's replay buffer afresh) and is refused with a prior."""

import json
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from stable_baselines3.common.save_util import load_from_pkl
from stable_baselines3.common.vec_env import DummyVecEnv

import envs
from agents import learned
from agents.actions import check_speed_range, to_commands
from agents.sb3_vec import MultiRobotVecEnv, SpeedRangeVecEnv
from agents.training.callbacks import evaluate_learned
from agents.training.config import TrainConfig
from agents.training.loop import make_training_env, train
from envs.observations import INDEX
from envs.observations import SIZE as OBS_SIZE
from tests.agents.helpers import TINY_SAC_RUN, last_logged_v, read_meta_as_written


def test_commands_by_hand():
    actions = np.array([[-1.0, 0.5], [0.0, -1.0], [0.2, 0.3], [1.0, 0.0]], np.float32)
    want = np.array([[0.0, 0.5], [0.5, -1.0], [0.6, 0.3], [1.0, 0.0]], np.float32)
    np.testing.assert_allclose(to_commands(actions, "forward"), want, atol=1e-7)
    np.testing.assert_array_equal(to_commands(actions, "full"), actions)
    want = np.array([[0.0, 0.5], [0.0, -1.0], [0.2, 0.3], [1.0, 0.0]], np.float32)
    np.testing.assert_array_equal(to_commands(actions, "no-reverse"), want)
    # A central action: the speeds are every pair's first value; out-of-range values clip.
    joint = np.array([[-3.0, 2.0, 0.0, 0.1, 0.5, -0.2]], np.float32)
    np.testing.assert_allclose(
        to_commands(joint, "forward"), [[0.0, 1.0, 0.5, 0.1, 0.75, -0.2]], atol=1e-7
    )
    np.testing.assert_array_equal(
        to_commands(joint, "full"), np.array([[-1.0, 1.0, 0.0, 0.1, 0.5, -0.2]], np.float32)
    )
    np.testing.assert_array_equal(
        to_commands(joint, "no-reverse"),
        np.array([[0.0, 1.0, 0.0, 0.1, 0.5, -0.2]], np.float32),
    )
    assert to_commands(actions, "forward").dtype == np.float32
    np.testing.assert_array_equal(actions[0], [-1.0, 0.5])  # (the input is not changed)


def test_bad_ranges_shapes_and_a_prior_are_refused():
    allowed = r"\['full', 'forward', 'no-reverse'\]"
    with pytest.raises(ValueError, match=rf"speed_range must be one of {allowed}, got 'back'"):
        to_commands(np.zeros(2), "back")
    with pytest.raises(ValueError, match=r"end in \(speed, turn\) pairs, got shape \(3,\)"):
        to_commands(np.zeros(3), "forward")
    with pytest.raises(ValueError, match="speed_range forward needs prior none"):
        check_speed_range("forward", "heuristic")
    with pytest.raises(ValueError, match="speed_range no-reverse needs prior none"):
        check_speed_range("no-reverse", "heuristic")
    check_speed_range("full", "heuristic")


class _Recording(gymnasium.Env):
    """Records the actions it is stepped with."""

    def __init__(self) -> None:
        self.observation_space = gymnasium.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.actions: list[np.ndarray] = []

    def reset(self, *, seed=None, options=None):
        return np.zeros(1, np.float32), {}

    def step(self, action):
        self.actions.append(np.array(action))
        return np.zeros(1, np.float32), 0.0, False, False, {}


def test_the_training_wrapper_steps_the_env_with_the_commands():
    inner = _Recording()
    venv = SpeedRangeVecEnv(DummyVecEnv([lambda: inner]), "forward")
    venv.reset()
    venv.step(np.array([[-0.5, 0.25]], np.float32))
    np.testing.assert_allclose(inner.actions[-1], [0.25, 0.25])
    # Differential on the real env: wrapped with actions a == unwrapped with the commands.
    rng = np.random.default_rng(3)
    wrapped = SpeedRangeVecEnv(
        MultiRobotVecEnv("clear", n_envs=1, seed=5, subprocess=False, max_cycles=6), "forward"
    )
    plain = MultiRobotVecEnv("clear", n_envs=1, seed=5, subprocess=False, max_cycles=6)
    try:
        np.testing.assert_array_equal(wrapped.reset(), plain.reset())
        for _ in range(6):
            a = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
            got, want = wrapped.step(a), plain.step(to_commands(a, "forward"))
            np.testing.assert_array_equal(got[0], want[0])
            np.testing.assert_array_equal(got[1], want[1])
    finally:
        wrapped.close()
        plain.close()


@pytest.mark.parametrize("speed_range", ["full", "forward", "no-reverse"])
def test_the_training_env_of_a_forward_run_does_not_back(speed_range):
    venv = make_training_env(
        "shared", "clear", 1, 0, {"max_cycles": 4}, subprocess=False, speed_range=speed_range
    )
    xy = [INDEX["self_x"], INDEX["self_y"]]
    try:
        before = venv.reset()[:, xy]
        after = venv.step(np.tile(np.float32([-1.0, 0.0]), (3, 1)))[0][:, xy]
    finally:
        venv.close()
    moved = np.abs(after - before).max(axis=1)
    if speed_range != "full":  # speed action -1 is the command 0: nobody moves
        np.testing.assert_array_equal(moved, 0.0)
    else:  # full backwards
        assert moved.min() > 0.0


class _Fixed:
    """A stand-in model that always predicts the same actions."""

    def __init__(self, actions: np.ndarray) -> None:
        self.observation_space = gymnasium.spaces.Box(-1e6, 1e6, (OBS_SIZE,), np.float32)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.actions = actions

    def predict(self, batch, deterministic=True):
        return self.actions[: len(batch)], None


def test_the_learned_policy_commands_through_its_range():
    actions = np.array([[-1.0, 0.4], [-0.2, -0.4], [0.6, 1.0]], np.float32)
    obs = {a: np.zeros(OBS_SIZE, np.float32) for a in envs.AGENTS}
    forward = learned.LearnedPolicy(_Fixed(actions), "shared", {"speed_range": "forward"})
    got = forward.act(obs)
    for j, a in enumerate(envs.AGENTS):
        np.testing.assert_allclose(got[a], [(actions[j, 0] + 1) / 2, actions[j, 1]], atol=1e-7)
    full = learned.LearnedPolicy(_Fixed(actions), "shared", {}).act(obs)  # (old metadata)
    np.testing.assert_array_equal(full["robot_0"], actions[0])
    with pytest.raises(ValueError, match="speed_range must be one of"):
        learned.LearnedPolicy(_Fixed(actions), "shared", {"speed_range": "reverse"})


# A forward SAC run: 1 copy of 3 streams on clear, 8-step episodes.
RUN = dict(TINY_SAC_RUN, speed_range="forward")


@pytest.fixture(scope="module")
def forward_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("forward")
    return train(TrainConfig(96, out=out, **RUN), progress_bar=False)


def test_a_forward_run_records_its_range_and_never_backs(forward_run):
    out = Path(forward_run.out)
    meta = json.loads((out / "policy_meta.json").read_text())
    assert meta["speed_range"] == "forward"
    assert json.loads((out / "config.json").read_text())["args"]["speed_range"] == "forward"
    policy = learned.load_learned_policy(out)
    env = envs.parallel_env("clear", **meta["env_overrides"])  # (8-step episodes)
    obs, _ = env.reset(seed=1)
    policy.reset(env, seed=1)
    speeds = []
    while env.agents:
        batch = np.stack([obs[a] for a in env.agents])
        raw, _ = policy.model.predict(batch, deterministic=True)
        commands = policy.act(obs)
        for j, a in enumerate(env.agents):
            want = (np.clip(raw[j, 0], -1, 1) + 1) / 2
            np.testing.assert_allclose(commands[a][0], want, atol=1e-6)
            speeds.append(commands[a][0])
        obs, *_ = env.step(commands)
    assert min(speeds) >= 0.0
    figures = evaluate_learned(policy, "clear", meta["env_overrides"], episodes=1)
    assert last_logged_v(out) == pytest.approx(figures["mean_V"], abs=1e-12)


def test_a_resume_may_change_the_range_and_then_starts_an_empty_buffer(forward_run, tmp_path):
    """A curriculum stage (forward, then full): the stored actions commanded (a + 1) / 2,
    which the new stage does not, so SAC does not learn from them."""
    model = Path(forward_run.out) / "model.zip"
    assert learned.replay_buffer_path(model).is_file()
    options = {**RUN, "speed_range": "full", "eval_episodes": 0}
    with pytest.warns(UserWarning, match="trained with --speed-range forward: its replay buffer"):
        result = train(TrainConfig(30, out=tmp_path, resume=model, **options), progress_bar=False)
    assert result.num_timesteps == 96 + 30
    config = json.loads((tmp_path / "config.json").read_text())
    assert config["replay_buffer"] == "empty (collected with --speed-range forward)"
    assert load_from_pkl(tmp_path / "model_replay_buffer.pkl").pos == 10  # the stage's own
    assert learned.read_policy_meta(tmp_path / "model.zip")["speed_range"] == "full"


def test_old_metadata_means_full_and_a_bad_range_is_refused(forward_run, tmp_path):
    meta = json.loads((Path(forward_run.out) / "policy_meta.json").read_text())
    del meta["speed_range"]
    assert read_meta_as_written(tmp_path, meta)["speed_range"] == "full"
    meta["speed_range"] = "sideways"
    with pytest.raises(ValueError, match="speed_range must be one of .* got 'sideways'"):
        read_meta_as_written(tmp_path, meta)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (
            {"speed_range": "back"},
            r"--speed-range must be one of \['full', 'forward', 'no-reverse'\], got 'back'",
        ),
        (
            {"speed_range": "forward", "prior": "heuristic"},
            "--speed-range forward needs --prior none .* got --prior heuristic",
        ),
    ],
)
def test_the_range_is_checked_naming_the_flag(options, message, tmp_path):
    with pytest.raises(ValueError, match=message):
        TrainConfig(10, out=tmp_path, **options)
