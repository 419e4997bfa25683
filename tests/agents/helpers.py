"""Shared helpers of the policy tests: observation vectors, action checks, and a tiny SAC
run with its log and metadata."""

import csv
import json
from pathlib import Path

import numpy as np

from envs.observations import FREE_SECTORS, INDEX, SIZE

AGENTS = ("robot_0", "robot_1", "robot_2")

FORMAT1_PPO = Path(__file__).resolve().parent / "data" / "ppo_format1" / "model.zip"
"""A PPO residual as ``agents.train`` wrote it before SAC, normalisation and the recorded
floor (the ``pretrained`` shipped then, on the rendered floor): the archives users saved
then must keep loading."""


def make_obs(**fields):
    """An observation vector with the named fields set (own heading +x, free floor ahead
    in every sector by default)."""
    v = np.zeros(SIZE, dtype=np.float32)
    v[INDEX["self_cos_yaw"]] = 1.0
    for k in range(FREE_SECTORS):
        v[INDEX[f"free_range_{k}"]] = 1.0
    for name, value in fields.items():
        v[INDEX[name]] = value
    return v


def is_valid_action(action):
    return (
        isinstance(action, np.ndarray)
        and action.dtype == np.float32
        and action.shape == (2,)
        and np.all(np.abs(action) <= 1.0)
    )


TINY_SAC_RUN = dict(
    scenario="clear",
    n_envs=1,
    max_cycles=8,
    algo="sac",
    buffer_size=999,
    learning_starts=24,
    eval_every=0,
    eval_episodes=1,
    checkpoint_every=0,
)
"""TrainConfig options (beside the timesteps and ``out``) of a SAC run of 1 copy of 3
streams on clear, 8-step episodes, evaluated once at its end."""


def last_logged_v(out):
    """``mean_V`` of the last row of the run's ``eval_log.csv``."""
    with (Path(out) / "eval_log.csv").open(newline="") as f:
        return float(list(csv.DictReader(f))[-1]["mean_V"])


def read_meta_as_written(directory, meta):
    """Write ``meta`` as ``directory/policy_meta.json`` beside an empty ``model.zip`` and
    return what ``agents.learned.read_policy_meta`` makes of it."""
    from agents import learned

    (Path(directory) / "model.zip").write_bytes(b"")
    (Path(directory) / "policy_meta.json").write_text(json.dumps(meta))
    return learned.read_policy_meta(Path(directory) / "model.zip")
