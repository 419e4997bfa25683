"""RLlib training on a local Ray instance (loopback): a short run whose env runner is killed
mid-run and restarted, its checkpoint restored in a fresh process and evaluated, a resume;
a run whose runner does not come back stops without writing results as if whole; Ray-parallel
evaluation gives the serial rows."""

import csv
import json
import os
import signal
import subprocess
import sys

import pytest

pytest.importorskip("ray.rllib")

from agents import learned  # noqa: E402
from agents.cluster import train as rllib_train  # noqa: E402
from agents.cluster.connect import connect, shutdown  # noqa: E402
from agents.cluster.evaluate import execute_on_ray  # noqa: E402
from agents.runner import EvaluationRun  # noqa: E402

pytestmark = pytest.mark.slow

BATCH = 270  # robot steps per iteration: 90 env steps, three episodes of 30
SMALL = {
    "scenario": "clear",
    "max_cycles": 30,
    "train_batch_size": BATCH,
    "minibatch_size": 90,
    "num_epochs": 2,
    "eval_every": BATCH,
    "eval_episodes": 1,
    "checkpoint_every": BATCH,
    "num_env_runners": 1,
}


@pytest.fixture(scope="module")
def local_ray():
    shutdown()
    connect(num_cpus=2)
    yield
    shutdown()


def kill_runner_once():
    killed = []

    def on_iteration(algo, t):
        if not killed:
            pids = algo.env_runner_group.foreach_env_runner(
                lambda runner: os.getpid(), local_env_runner=False
            )
            assert pids and os.getpid() not in pids
            os.kill(pids[0], signal.SIGKILL)
            killed.append(pids[0])

    return on_iteration, killed


@pytest.fixture(scope="module")
def run(local_ray, tmp_path_factory):
    out = tmp_path_factory.mktemp("rllib") / "run"
    config = rllib_train.RllibTrainConfig(timesteps=3 * BATCH, out=out, **SMALL)
    on_iteration, killed = kill_runner_once()
    result = rllib_train.train(config, on_iteration=on_iteration)
    return out, result, killed


def log_rows(out):
    with (out / "eval_log.csv").open() as f:
        return list(csv.DictReader(f))


def test_run_survives_a_killed_runner_and_writes_everything(run):
    out, result, killed = run
    assert len(killed) == 1 and result.runner_restarts >= 1
    assert result.timesteps >= 3 * BATCH and result.trained_timesteps == result.timesteps
    # the iteration of the dead runner sampled nothing: one iteration more than the budget
    assert result.iterations >= 4
    meta = json.loads((out / learned.META_NAME).read_text())
    assert meta["engine"] == "rllib" and meta["checkpoint"] == "final"
    assert meta["timesteps"] == result.timesteps
    assert (out / "final" / "rllib_checkpoint.json").is_file()
    steps = sorted(p.name for p in (out / "checkpoints").iterdir())
    assert steps and all(s.startswith("step_") and not s.endswith(".partial") for s in steps)
    rows = log_rows(out)
    assert rows[0]["timesteps"] == "0" and int(rows[-1]["timesteps"]) == result.timesteps
    assert all(0.0 <= float(r["team_accuracy"]) <= 1.0 for r in rows if r["team_accuracy"] != "nan")
    record = json.loads((out / "config.json").read_text())
    assert record["engine"] == "rllib" and record["ppo"]["train_batch_size_per_learner"] == BATCH


def evaluate_in_fresh_process(policy, json_path):
    command = [
        sys.executable, "-m", "agents.evaluate", "--policy", str(policy), "--scenario", "clear",
        "--episodes", "1", "--max-cycles", "30", "--seed", "900000", "--no-progress",
        "--json", str(json_path),
    ]  # fmt: skip
    done = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(json_path.read_text())


def test_fresh_process_restores_and_evaluates_as_training_did(run, tmp_path):
    out, result, _ = run
    last = log_rows(out)[-1]  # the final evaluation: seed 900000, the final weights
    by_run = evaluate_in_fresh_process(out, tmp_path / "a.json")
    by_checkpoint = evaluate_in_fresh_process(out / "final", tmp_path / "b.json")
    assert by_run["per_episode"] == by_checkpoint["per_episode"]
    assert by_run["mean_confidence"] == pytest.approx(float(last["mean_V"]), abs=1e-12)
    assert by_run["collisions"] == int(last["collisions"])


def test_resume_goes_on_from_the_checkpoint(run, tmp_path):
    out, result, _ = run
    config = rllib_train.RllibTrainConfig(
        timesteps=result.timesteps + BATCH,
        out=tmp_path / "resumed",
        resume=str(out),
        **{**SMALL, "checkpoint_every": 0},
    )
    resumed = rllib_train.train(config)
    assert resumed.trained_timesteps >= BATCH and resumed.timesteps >= result.timesteps + BATCH
    first = log_rows(tmp_path / "resumed")[0]  # the restored weights, before any update
    assert int(first["timesteps"]) == result.timesteps
    assert float(first["mean_V"]) == pytest.approx(float(log_rows(out)[-1]["mean_V"]), abs=1e-12)
    with pytest.raises(ValueError, match="trained with"):
        rllib_train.RllibTrainConfig(
            timesteps=10**6, out=tmp_path / "x", resume=str(out), **{**SMALL, "scenario": "hard"}
        )


def test_run_stops_when_a_runner_does_not_come_back(local_ray, tmp_path, monkeypatch):
    monkeypatch.setattr(rllib_train, "RESTART_TIMEOUT_S", 0.0)
    out = tmp_path / "stopped"
    config = rllib_train.RllibTrainConfig(
        timesteps=3 * BATCH, out=out, **{**SMALL, "eval_episodes": 0}
    )
    on_iteration, killed = kill_runner_once()
    with pytest.raises(RuntimeError, match="died and were not restarted"):
        rllib_train.train(config, on_iteration=on_iteration)
    assert killed
    for name in ("final", learned.META_NAME, "train_summary.json"):
        assert not (out / name).exists(), name


def test_parallel_evaluation_rows_equal_the_serial_ones(local_ray):
    def prepared():
        return EvaluationRun.prepare("heuristic", "hard", 3, 900_000, max_cycles=25, progress=False)

    serial = prepared().execute()
    parallel = execute_on_ray(prepared(), workers=2, progress=False)
    assert parallel["per_episode"] == serial["per_episode"]
    assert parallel == serial
