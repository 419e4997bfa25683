"""--frame-stack: the policy's input is its stream's last K observations. What the learned
policy stacks at evaluation must be what SB3's VecFrameStack (under VecNormalize) gave the
network in training, episode boundaries included; the setting is recorded and checked."""

import json
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack, VecNormalize

import envs
from agents import learned
from agents.training.callbacks import evaluate_learned
from agents.training.config import TrainConfig
from agents.training.loop import train
from envs.observations import SIZE as OBS_SIZE
from tests.agents.helpers import TINY_SAC_RUN, last_logged_v, read_meta_as_written


class _Counting(gymnasium.Env):
    """Observation t of an episode is ``base + t`` in every entry; episodes of 3 steps."""

    def __init__(self, base: float) -> None:
        self.base = base
        self.observation_space = gymnasium.spaces.Box(-1e6, 1e6, (OBS_SIZE,), np.float32)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.t = 0

    def _obs(self):
        return np.full(OBS_SIZE, self.base + self.t, dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        self.t += 1
        return self._obs(), 0.0, self.t == 3, False, {}


class _Recorder:
    """A stand-in model: records each input batch, returns zero actions."""

    def __init__(self, k: int) -> None:
        self.observation_space = gymnasium.spaces.Box(-1e6, 1e6, (k * OBS_SIZE,), np.float32)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.inputs: list[np.ndarray] = []

    def predict(self, batch, deterministic=True):
        self.inputs.append(np.array(batch))
        return np.zeros((len(batch), 2), dtype=np.float32), None


def test_the_policy_stacks_and_normalises_its_inputs_as_the_training_wrappers_do():
    k = 3
    streams = [_Counting(100.0 * (j + 1)) for j in range(3)]  # robot j <-> VecEnv index j
    venv = VecNormalize(
        VecFrameStack(DummyVecEnv([lambda s=s: s for s in streams]), k), norm_reward=False
    )
    rng = np.random.default_rng(0)
    venv.obs_rms.mean = rng.normal(size=k * OBS_SIZE)
    venv.obs_rms.var = rng.uniform(0.5, 4.0, size=k * OBS_SIZE)
    venv.training = False
    meta = {"normalize": "obs", "frame_stack": k}
    model = _Recorder(k)
    policy = learned.LearnedPolicy(model, "shared", meta, normalizer=venv)

    fed = [venv.reset()]
    for _ in range(5):  # across the end of the first episode (3 steps)
        fed.append(venv.step(np.zeros((3, 2), dtype=np.float32))[0])
    policy.reset(None)
    raw = [s.base for s in streams]
    for t in range(6):
        if t == 3:  # the env's episode ended: a new one starts, with an empty history
            policy.reset(None)
        step = t % 3
        observations = {
            a: np.full(OBS_SIZE, raw[j] + step, np.float32) for j, a in enumerate(envs.AGENTS)
        }
        policy.act(observations)
    got = np.stack(model.inputs)
    np.testing.assert_allclose(got, np.stack(fed), rtol=1e-6, atol=1e-6)
    # By hand: the first input of robot 0 is two zero frames then 100, normalised.
    first = np.concatenate([np.zeros(2 * OBS_SIZE), np.full(OBS_SIZE, 100.0)])
    want = np.clip((first - venv.obs_rms.mean) / np.sqrt(venv.obs_rms.var + venv.epsilon), -10, 10)
    np.testing.assert_allclose(got[0, 0], want, rtol=1e-5)


def test_the_input_size_and_statistics_shape_follow_the_stack():
    with pytest.raises(ValueError, match=rf"observation shape \({2 * OBS_SIZE},\)"):
        learned.LearnedPolicy(_Recorder(3), "shared", {"frame_stack": 2})
    with pytest.raises(ValueError, match="frame_stack must be an integer in \\[1, 16\\], got 0"):
        learned.LearnedPolicy(_Recorder(1), "shared", {"frame_stack": 0})


# A stacked SAC run: 1 copy of 3 streams on clear, 8-step episodes.
RUN = dict(TINY_SAC_RUN, normalize="obs", frame_stack=2)


@pytest.fixture(scope="module")
def stacked_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("stacked")
    return train(TrainConfig(120, out=out, **RUN), progress_bar=False)


def test_a_stacked_run_records_the_stack_and_evaluates_as_it_trained(stacked_run):
    out = Path(stacked_run.out)
    meta = json.loads((out / "policy_meta.json").read_text())
    assert meta["frame_stack"] == 2 and meta["obs_size"] == OBS_SIZE
    assert json.loads((out / "config.json").read_text())["args"]["frame_stack"] == 2
    policy = learned.load_learned_policy(out)
    assert policy.model.observation_space.shape == (2 * OBS_SIZE,)
    assert policy.normalizer.obs_rms.mean.shape == (2 * OBS_SIZE,)
    figures = evaluate_learned(policy, "clear", meta["env_overrides"], episodes=1)
    assert last_logged_v(out) == pytest.approx(figures["mean_V"], abs=1e-12)


def test_a_resume_needs_the_same_stack_and_goes_on(stacked_run, tmp_path):
    model = Path(stacked_run.out) / "model.zip"
    with pytest.raises(
        ValueError, match="was trained with --frame-stack 2, but --frame-stack is 1"
    ):
        TrainConfig(30, out=tmp_path, resume=model, **{**RUN, "frame_stack": 1})
    result = train(TrainConfig(30, out=tmp_path / "a", resume=model, **RUN), progress_bar=False)
    assert result.num_timesteps == 150


def test_old_metadata_means_one_frame_and_a_bad_stack_is_refused(stacked_run, tmp_path):
    meta_path = Path(stacked_run.out) / "policy_meta.json"
    meta = json.loads(meta_path.read_text())
    del meta["frame_stack"]
    assert read_meta_as_written(tmp_path, meta)["frame_stack"] == 1
    meta["frame_stack"] = 2.5
    with pytest.raises(ValueError, match="frame_stack must be an integer in \\[1, 16\\], got 2.5"):
        read_meta_as_written(tmp_path, meta)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"frame_stack": 0}, "--frame-stack must be an integer in \\[1, 16\\], got 0"),
        ({"frame_stack": 17}, "--frame-stack must be an integer in \\[1, 16\\], got 17"),
        ({"frame_stack": 2, "init": "heuristic"}, "--init heuristic needs --frame-stack 1"),
    ],
)
def test_the_stack_is_checked_naming_the_flag(options, message, tmp_path):
    with pytest.raises(ValueError, match=message):
        TrainConfig(10, out=tmp_path, **options)
