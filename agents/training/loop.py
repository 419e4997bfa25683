"""The training run: the VecEnv, the PPO or SAC model, ``learn`` with the callbacks, the
outputs.

:func:`train` does what the module docstring of ``agents.train`` describes, for one
:class:`agents.training.config.TrainConfig`.
"""

from __future__ import annotations

import json
import os
import sys
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

import envs
from agents import learned
from agents.actions import check_speed_range
from agents.central import CentralTrackingEnv
from agents.residual import DEFAULT_RESIDUAL_SCALE, check_prior
from agents.training.callbacks import EvalLog, make_periodic_callback, save_model, sb3_evaluator
from agents.training.config import (
    EVAL_SEED_BASE,
    N_MINIBATCHES,
    NORMALIZATIONS,
    NORMALIZE_SETTINGS,
    TrainConfig,
    flag,
    rollout_size,
)
from agents.training.widen import old_columns, widen_model, widen_normalizer
from common.checks import check_choice, check_number
from common.versions import library_versions


# ------------------------------------------------------------------ env building
def make_training_env(
    mode: str,
    scenario: str,
    n_envs: int,
    seed: int,
    overrides: Mapping[str, Any],
    subprocess: bool | None = None,
    prior: str = "none",
    residual_scale: float = DEFAULT_RESIDUAL_SCALE,
    n_workers: int | None = None,
    prior_options: Mapping[str, Any] | None = None,
    variants: Sequence[Mapping[str, Any]] = (),
    speed_range: str = "full",
) -> Any:
    """The VecEnv for ``mode`` (wrapped in SB3's ``VecMonitor`` for episode statistics);
    ``prior`` (shared mode only) makes actions residuals on the heuristic; ``speed_range``
    maps them to commands (``agents.actions``, under a prior ``full`` only); ``n_workers``
    (shared mode only) runs the copies on that many worker processes; ``variants`` (shared
    mode only) are scene variants across the copies (``MultiRobotVecEnv``)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    from agents.sb3_vec import MultiRobotVecEnv, SpeedRangeVecEnv

    check_speed_range(speed_range, prior)
    if mode == "shared":
        venv = MultiRobotVecEnv(
            scenario,
            n_envs=n_envs,
            seed=seed,
            subprocess=subprocess,
            prior=prior,
            residual_scale=residual_scale,
            prior_options=prior_options,
            n_workers=n_workers,
            variants=variants,
            **overrides,
        )
    else:
        check_prior(prior, residual_scale, mode, prior_options)
        if variants:
            raise ValueError(f"variants need mode 'shared', got {mode!r}")
        if n_workers is not None:
            raise ValueError(f"n_workers needs mode 'shared', got {mode!r}")
        factories = [partial(CentralTrackingEnv, scenario, **overrides) for _ in range(n_envs)]
        use_subprocess = n_envs > 1 if subprocess is None else subprocess
        if use_subprocess:
            import multiprocessing as mp

            method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
            venv = SubprocVecEnv(factories, start_method=method)
        else:
            venv = DummyVecEnv(factories)
        venv.seed(seed)
    if speed_range != "full":
        venv = SpeedRangeVecEnv(venv, speed_range)
    return VecMonitor(venv)


def normalize_env(venv: Any, normalize: str, gamma: float, resume: str | Path | None = None) -> Any:
    """``venv`` under SB3's ``VecNormalize`` for ``normalize`` (``obs`` or ``obs+reward``,
    :data:`agents.training.config.NORMALIZE_SETTINGS`, returns discounted by ``gamma``);
    with ``resume``, the statistics saved beside that checkpoint, updated further.

    Raises:
        ValueError: For another ``normalize``.
    """
    from stable_baselines3.common.vec_env import VecNormalize

    check_choice("normalize", normalize, NORMALIZATIONS[1:])
    if resume is not None:
        normalized = learned.load_normalizer(learned.normalizer_path(resume), venv, training=True)
        normalized.norm_reward = normalize == "obs+reward"
        return normalized
    return VecNormalize(
        venv,
        norm_obs=True,
        norm_reward=normalize == "obs+reward",
        gamma=gamma,
        **NORMALIZE_SETTINGS,
    )


def make_logger(out: Path, tensorboard: bool | str | Path, algorithm: str, resumed: bool) -> Any:
    """SB3's logger of a run: ``out/logs/progress.csv``, and TensorBoard events in
    ``out/logs`` (``tensorboard`` True) or where SB3's ``tensorboard_log=tensorboard`` would
    put them (a directory: its ``<algorithm>_<k>`` subdirectory, the last one again when
    ``resumed``)."""
    from stable_baselines3.common.logger import Logger, configure, make_output_format
    from stable_baselines3.common.utils import configure_logger

    logs = out / "logs"
    if isinstance(tensorboard, bool):
        return configure(str(logs), ["csv"] + (["tensorboard"] if tensorboard else []))
    events = configure_logger(0, str(tensorboard), algorithm, reset_num_timesteps=not resumed)
    logs.mkdir(parents=True, exist_ok=True)
    return Logger(str(logs), [make_output_format("csv", str(logs)), *events.output_formats])


def _resume_replay_buffer(model: Any, resume: str | Path, num_envs: int, speed_range: str) -> str:
    """Load the replay buffer saved beside the SAC checkpoint ``resume``, if there is one
    and its actions commanded what they command now (the same ``speed_range``; a stage that
    changes it starts with an empty buffer); return what was done (for ``config.json``)."""
    path = learned.replay_buffer_path(resume)
    meta = Path(resume).with_name(learned.META_NAME)
    trained = learned.read_policy_meta(resume)["speed_range"] if meta.is_file() else speed_range
    if trained != speed_range:
        warnings.warn(
            f"--resume {str(resume)!r} was trained with {flag('speed_range')} {trained}: its "
            f"replay buffer's actions commanded other speeds, so SAC starts this "
            f"{flag('speed_range')} {speed_range} stage with an empty buffer",
            stacklevel=2,
        )
        return f"empty (collected with {flag('speed_range')} {trained})"
    if not path.is_file():
        warnings.warn(
            f"--resume {str(resume)!r}: no replay buffer {path.name} beside it; SAC starts "
            f"with an empty buffer",
            stacklevel=2,
        )
        return "empty (none saved beside the checkpoint)"
    model.load_replay_buffer(path)
    if model.replay_buffer.n_envs != num_envs:
        raise ValueError(
            f"--resume {str(resume)!r}: its replay buffer {path.name} holds "
            f"{model.replay_buffer.n_envs} streams, this run has {num_envs}; resume with the "
            f"{flag('n_envs')} it was trained with"
        )
    return f"loaded from {path}"


def _widened_columns(c: TrainConfig, meta: dict[str, Any]) -> np.ndarray | None:
    """Where the input columns of ``c.resume``'s checkpoint sit in this run's input, when
    this run's rows have more fields (``agents.training.widen``); None otherwise."""
    if c.resume is None or not Path(c.resume).with_name(learned.META_NAME).is_file():
        return None
    n_old = learned.meta_obs_size(learned.read_policy_meta(c.resume))
    n_new = int(meta["obs_size"])
    return None if n_old == n_new else old_columns(n_old, n_new, c.frame_stack)


def new_model(
    c: TrainConfig, venv: Any, hyper: dict[str, Any] | None = None, n_steps: int | None = None
) -> Any:
    """A fresh PPO (with :func:`rollout_size`'s rollout) or SAC model on ``venv``, as
    :func:`train` makes it: ``hyper`` (default ``c.hyperparameters()``), ``c.seed``, CPU.

    (``benchmarks/throughput.py`` times SAC learning on it.)
    """
    from stable_baselines3 import PPO, SAC

    if hyper is None:
        hyper = c.hyperparameters()

    if c.algo == "sac":
        return SAC("MlpPolicy", venv, seed=c.seed, device="cpu", verbose=0, **hyper)
    n_steps, batch_size = rollout_size(c.timesteps, venv.num_envs, n_steps)
    return PPO(
        "MlpPolicy",
        venv,
        n_steps=n_steps,
        batch_size=batch_size,
        seed=c.seed,
        device="cpu",
        verbose=0,
        **hyper,
    )


def _update_sizes(model: Any, algo: str) -> tuple[int, int]:
    """``(n_steps, batch_size)``: PPO's rollout per env and minibatch, SAC's env steps
    between updates (``train_freq``) and batch."""
    steps = model.n_steps if algo == "ppo" else model.train_freq.frequency
    return int(steps), int(model.batch_size)


# ------------------------------------------------------------------------- train
@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` did."""

    out: str
    model_path: str
    num_timesteps: int  # the model's timestep count at the end (continues on resume)
    trained_timesteps: int  # timesteps trained in this run
    num_envs: int
    n_steps: int  # PPO: rollout length per env; SAC: env steps between updates
    batch_size: int  # PPO: minibatch; SAC: batch of each gradient step
    wall_time_s: float  # everything, from the call to the return
    setup_time_s: float  # building the envs and the model
    train_time_s: float  # model.learn minus the evaluations inside it
    eval_time_s: float  # all evaluations
    agent_steps_per_s: float  # robot steps trained per second of train_time_s
    env_steps_per_s: float  # env steps (3 robot steps each) per second of train_time_s


def _check_n_steps(n_steps: int | None, algo: str) -> None:
    if n_steps is None:
        return
    if algo != "ppo":
        raise ValueError(
            f"n_steps is PPO's rollout length; --algo {algo} updates every env step, got "
            f"n_steps {n_steps!r}"
        )
    check_number("n_steps", n_steps, N_MINIBATCHES, float("inf"), integer=True, numpy_scalars=False)
    if n_steps % N_MINIBATCHES:
        raise ValueError(f"n_steps must be a multiple of {N_MINIBATCHES}, got {n_steps!r}")


def train(
    config: TrainConfig,
    *,
    progress_bar: bool = True,
    subprocess: bool | None = None,
    verbose: bool = False,
    command: str | None = None,
    n_steps: int | None = None,
) -> TrainResult:
    """Train PPO or SAC as the module docstring of ``agents.train`` describes.

    Args:
        config: The run's options (checked when it was built).
        progress_bar: Show SB3's progress bar.
        subprocess: Run env copies in worker processes (default: ``n_envs > 1``).
        verbose: Print one line per evaluation.
        command: The command line to record in ``config.json`` (the CLI passes it).
        n_steps: PPO's rollout length per env instead of :func:`rollout_size`'s choice (a
            multiple of 4, at least 4; ignored on resume, which keeps the checkpoint's).

    Raises:
        TypeError: When ``config`` is not a :class:`TrainConfig`.
        ValueError: For a bad ``n_steps`` (or any with SAC), and for a SAC checkpoint whose
            replay buffer has another number of streams.
    """
    start = time.perf_counter()
    if not isinstance(config, TrainConfig):
        raise TypeError(f"config must be a TrainConfig, got {type(config).__name__}")
    c = config
    _check_n_steps(n_steps, c.algo)
    overrides = c.env_overrides()
    hyper = c.hyperparameters()
    prior_options = dict(c.prior_options)

    import torch

    torch.set_num_threads(1)
    out = Path(c.out)
    checkpoint_dir = out / "checkpoints"
    checkpoint_dir.mkdir(parents=True, exist_ok=True)
    num_envs = c.num_envs
    meta = learned.policy_meta(
        c.mode,
        c.scenario,
        overrides,
        c.prior,
        c.residual_scale,
        prior_options,
        algorithm=c.algorithm,
        normalize=c.normalize,
        frame_stack=c.frame_stack,
        speed_range=c.speed_range,
    )

    venv = make_training_env(
        c.mode,
        c.scenario,
        c.n_envs,
        c.seed,
        overrides,
        subprocess,
        prior=c.prior,
        residual_scale=c.residual_scale,
        n_workers=c.n_workers,
        prior_options=prior_options,
        variants=c.variants,
        speed_range=c.speed_range,
    )
    if c.variants:  # (informational: the policy is evaluated on the run's own scene)
        meta["train_variants"] = [dict(v) for v in c.variants]
    try:
        if c.frame_stack > 1:  # (under the statistics: SAC stores what VecNormalize got)
            from stable_baselines3.common.vec_env import VecFrameStack

            venv = VecFrameStack(venv, c.frame_stack)
        columns = _widened_columns(c, meta)  # (None: the checkpoint's input, if any)
        if c.normalize != "none":
            venv = normalize_env(venv, c.normalize, hyper["gamma"], c.resume)
            if columns is not None:
                widen_normalizer(venv, columns)
        replay_buffer, widened = None, []
        if columns is not None:  # (a fresh model on this input, the checkpoint copied in)
            model = new_model(c, venv, hyper, n_steps)
            widened = widen_model(learned.load_model(c.resume, c.algorithm), model, columns)
            if c.algo == "sac":  # (fresh transitions before SAC learns again)
                model.learning_starts = model.num_timesteps + hyper["learning_starts"]
                replay_buffer = "empty (the observation was widened)"
        elif c.resume is not None:
            model = learned.load_model(c.resume, c.algorithm, env=venv)
            model.set_random_seed(c.seed)
            if c.algo == "sac":
                replay_buffer = _resume_replay_buffer(model, c.resume, num_envs, c.speed_range)
        else:
            model = new_model(c, venv, hyper, n_steps)
        n_steps, batch_size = _update_sizes(model, c.algo)
        warm = {}
        if c.init == "heuristic":
            from agents.warmstart import behaviour_clone, collect_demonstrations

            demo_x, demo_y = collect_demonstrations(c.scenario, c.bc_episodes, c.seed, overrides)
            warm = behaviour_clone(model, demo_x, demo_y, seed=c.seed)
        model.set_logger(make_logger(out, c.tensorboard, c.algorithm, c.resume is not None))
        start_timesteps = int(model.num_timesteps)

        settings: dict[str, Any] = {**hyper, "policy": "MlpPolicy"}
        if c.algo == "ppo":
            settings["n_minibatches"] = N_MINIBATCHES
        record = {
            "args": c.record(),
            "command": command,
            "argv": list(sys.argv),
            "cwd": os.getcwd(),
            "num_envs": num_envs,
            "n_steps": n_steps,
            "batch_size": batch_size,
            "start_timesteps": start_timesteps,
            c.algo: settings,
            "env_overrides": overrides,
            "eval_seed_base": EVAL_SEED_BASE,
            "train_seeds": [c.seed + k for k in range(c.n_envs)],
            "versions": library_versions(),
            "warm_start": warm,
        }
        if c.normalize != "none":
            record["normalize"] = {"gamma": hyper["gamma"], **NORMALIZE_SETTINGS}
        if replay_buffer is not None:
            record["replay_buffer"] = replay_buffer
        if widened:  # (agents.training.widen: the weights that got the new columns)
            record["widened"] = widened
        (out / "config.json").write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")
        learned.write_policy_meta(checkpoint_dir, meta)

        log = EvalLog(out / "eval_log.csv", append=c.resume is not None)
        evaluator = sb3_evaluator(
            model, meta, c.scenario, overrides, c.eval_episodes, log, verbose, start_timesteps
        )
        setup_time = time.perf_counter() - start
        evaluator(start_timesteps)
        callback = make_periodic_callback(
            c.eval_every, c.checkpoint_every, evaluator, checkpoint_dir
        )
        learn_start = time.perf_counter()
        eval_before = evaluator.time_s
        model.learn(
            total_timesteps=c.timesteps,
            callback=callback,
            progress_bar=progress_bar,
            reset_num_timesteps=c.resume is None,
        )
        learn_time = time.perf_counter() - learn_start - (evaluator.time_s - eval_before)
        callback.at_boundary()  # the last update happened after the last rollout start
        evaluator(int(model.num_timesteps))
        model_path = out / "model.zip"
        save_model(model, model_path)
        learned.write_policy_meta(out, meta)
    finally:
        venv.close()

    trained = int(model.num_timesteps) - start_timesteps
    robot_steps = trained * (1 if c.mode == "shared" else len(envs.AGENTS))
    result = TrainResult(
        out=str(out),
        model_path=str(model_path),
        num_timesteps=int(model.num_timesteps),
        trained_timesteps=trained,
        num_envs=num_envs,
        n_steps=n_steps,
        batch_size=batch_size,
        wall_time_s=time.perf_counter() - start,
        setup_time_s=setup_time,
        train_time_s=learn_time,
        eval_time_s=evaluator.time_s,
        agent_steps_per_s=robot_steps / learn_time if learn_time > 0 else float("nan"),
        env_steps_per_s=robot_steps / len(envs.AGENTS) / learn_time
        if learn_time > 0
        else float("nan"),
    )
    (out / "train_summary.json").write_text(json.dumps(asdict(result), indent=2) + "\n")
    return result


__all__ = ["TrainResult", "make_training_env", "new_model", "train"]
