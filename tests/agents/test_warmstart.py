"""Behaviour-cloning warm start: the clone imitates its teacher."""

import subprocess
import sys

import numpy as np
import pytest

from agents.sb3_vec import MultiRobotVecEnv
from agents.warmstart import behaviour_clone, collect_demonstrations


def test_clone_fits_the_demonstrations_and_keeps_exploring():
    from stable_baselines3 import PPO

    x, y = collect_demonstrations("clear", 1, seed=0, overrides={"max_cycles": 15})
    assert x.shape == (45, x.shape[1]) and y.shape == (45, 2)
    assert np.all(np.abs(y) <= 1.0)
    vec = MultiRobotVecEnv("clear", n_envs=1, seed=0, max_cycles=15)
    model = PPO("MlpPolicy", vec, n_steps=16, batch_size=16, seed=0, device="cpu")
    stats = behaviour_clone(model, x, y, epochs=40, seed=0, exploration_std=0.3)
    vec.close()
    assert stats["bc_mse_last_epoch"] < 0.5 * stats["bc_mse_first_epoch"]
    std = np.exp(model.policy.log_std.detach().numpy())
    assert np.allclose(std, 0.3)


@pytest.mark.parametrize(
    "argv, flag",
    [
        (["--init", "teacher"], "--init"),
        (["--init", "heuristic", "--mode", "central"], "--init heuristic"),
        (["--bc-episodes", "0"], "--bc-episodes"),
    ],
)
def test_bad_warm_start_flags_exit_2(tmp_path, argv, flag):
    cmd = [
        sys.executable,
        "-m",
        "agents.train",
        "--timesteps",
        "10",
        "--scenario",
        "clear",
        "--out",
        str(tmp_path / "run"),
        *argv,
    ]
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 2
    assert flag in done.stderr
