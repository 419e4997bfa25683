"""``python -m agents.train --engine rllib``: RLlib's PPO (new API stack) on the parallel env.

    python -m agents.train --engine rllib --scenario clear --timesteps 2000 \\
        --out runs/rllib --num-env-runners 1

One RLModule (``shared``) drives the three robots: every robot's own observation in, its
``(speed, turn)`` out, the env's own reward (``--reward-mode``). Timesteps and batch sizes
count robot (agent) steps, as the SB3 path's shared mode does. Env runners sample on the
cluster's nodes (``--num-env-runners`` actors, ``--envs-per-runner`` env copies each); the
learner updates in the driver (``num_learners=0``: one CPU process; more runners make
sampling faster, not the update). ``--address HOST:PORT`` joins a running cluster, none
starts a local Ray instance on loopback (``agents.cluster.connect``).

Outputs in ``--out``, as the SB3 path writes them: ``config.json`` (the options, the PPO
settings, the command, versions), ``eval_log.csv`` (the same validation evaluations: the
policy's deterministic action through ``agents.runner.run_episode`` on episodes from seed
900000, at 0, every ``--eval-every`` robot steps and at the end), ``train_summary.json``,
``checkpoints/step_<t>/`` every ``--checkpoint-every`` robot steps and ``final/`` at the end,
each an RLlib checkpoint with this project's ``policy_meta.json`` inside (the robot steps
it was trained on), and ``policy_meta.json`` naming ``final``. A checkpoint is written under
a temporary name and renamed when whole; ``final`` and the run's ``policy_meta.json`` exist
only for a run that finished. ``python -m agents.evaluate --policy OUT`` evaluates it.

``--resume CHECKPOINT`` (a checkpoint directory, or a finished run's ``--out``) restores the
algorithm (module, optimiser, connectors) and goes on from its robot steps to
``--timesteps``; the scenario and env settings must be the checkpoint's.

An env runner that dies is restarted (RLlib's fault tolerance, ``restart_failed_env_runners``):
the iteration it broke samples nothing, the run waits for the runner to come back (up to
``RESTART_TIMEOUT_S``) and goes on; if it does not come back, the run stops with an error
naming the checkpoint to resume from.
"""

from __future__ import annotations

import json
import math
import shutil
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import envs
from agents import learned
from agents.cluster import policy as rllib_policy
from agents.cluster.connect import connect
from agents.training.callbacks import EvalLog, Evaluator, next_multiple
from agents.training.config import EVAL_SEED_BASE, PPO_HYPERPARAMETERS
from agents.training.env_settings import (
    check_training_env,
    flag,
    read_only_settings,
    training_env_overrides,
)
from common.checks import check_choice, check_number
from common.versions import VERSIONED, library_versions
from envs.config import REWARD_MODES

RESTART_TIMEOUT_S = 300.0
"""How long a run waits for a dead env runner to be restarted before it stops."""
HIDDEN = (64, 64)
"""The module's hidden layers (tanh), policy and value apart: the SB3 path's network."""


# ------------------------------------------------------------------------ config
def _count(name: str, value: Any, low: int, high: float = math.inf) -> None:
    check_number(flag(name), value, low, high, integer=True, numpy_scalars=False)


@dataclass(frozen=True)
class RllibTrainConfig:
    """Every option of an RLlib training run (the flags of ``--engine rllib``, one to one).

    Raises:
        ValueError: On construction, for any bad value, naming its flag, the value and what
            is allowed.
    """

    timesteps: int
    out: str | Path
    scenario: str = "hard"
    seed: int = 0
    reward_mode: str = "confidence"
    max_cycles: int | None = None
    paint_floor: bool = envs.EnvConfig.paint_floor
    eval_every: int = 10_000
    eval_episodes: int = 3
    checkpoint_every: int = 50_000
    resume: str | Path | None = None
    num_env_runners: int = 1
    envs_per_runner: int = 1
    address: str | None = None
    num_cpus: int | None = None
    learning_rate: float = PPO_HYPERPARAMETERS["learning_rate"]
    train_batch_size: int = 4_000
    minibatch_size: int = 128
    num_epochs: int = PPO_HYPERPARAMETERS["n_epochs"]
    model_dir: str | None = None
    env_settings: Mapping[str, Any] = field(default_factory=dict, hash=False)

    def __post_init__(self) -> None:
        _count("timesteps", self.timesteps, 1)
        check_choice("--scenario", self.scenario, envs.SCENARIOS)
        _count("seed", self.seed, 0, EVAL_SEED_BASE - 1)
        check_choice("--reward-mode", self.reward_mode, REWARD_MODES)
        if self.max_cycles is not None:
            _count("max_cycles", self.max_cycles, 1)
        for name in ("eval_every", "eval_episodes", "checkpoint_every"):
            _count(name, getattr(self, name), 0)
        _count("num_env_runners", self.num_env_runners, 0, 1024)
        _count("envs_per_runner", self.envs_per_runner, 1, 64)
        if self.num_cpus is not None:
            _count("num_cpus", self.num_cpus, 1, 4096)
            if self.address is not None:
                raise ValueError(
                    f"--num-cpus sizes a local instance; a cluster (--address "
                    f"{self.address}) has its own CPUs, got --num-cpus {self.num_cpus}"
                )
        if self.address is not None and (not isinstance(self.address, str) or not self.address):
            raise ValueError(f"--address must be HOST:PORT or 'auto', got {self.address!r}")
        check_number("--learning-rate", self.learning_rate, 0.0, 1.0, low_open=True)
        _count("minibatch_size", self.minibatch_size, 1, 1_000_000)
        _count("train_batch_size", self.train_batch_size, self.minibatch_size, 10_000_000)
        _count("num_epochs", self.num_epochs, 1, 1000)
        object.__setattr__(self, "env_settings", read_only_settings(self.env_settings))
        check_training_env(self.scenario, self.env_overrides())  # (on a cluster: every node)
        if self.resume is not None:
            self._check_resume()

    def _check_resume(self) -> None:
        try:
            checkpoint = rllib_policy.resolve_checkpoint(self.resume)
            meta = rllib_policy.read_checkpoint_meta(checkpoint)
        except (FileNotFoundError, ValueError) as exc:
            raise ValueError(f"--resume {self.resume}: {exc}") from None
        ours = {"scenario": self.scenario, "env_overrides": self.env_overrides()}
        theirs = {"scenario": meta["scenario"], "env_overrides": meta["env_overrides"]}
        if json.loads(json.dumps(ours)) != theirs:
            raise ValueError(
                f"--resume {self.resume}: the checkpoint was trained with {theirs}, this run "
                f"asks for {ours}; give the checkpoint's scenario and env settings"
            )
        if meta["timesteps"] >= self.timesteps:
            raise ValueError(
                f"--timesteps {self.timesteps} is not more than the checkpoint's "
                f"{meta['timesteps']} robot steps: nothing to train"
            )

    def env_overrides(self) -> dict[str, Any]:
        """The ``envs.EnvConfig`` overrides of training, its evaluations and the checkpoint
        (as the SB3 path's: ``agents.training.config.training_env_overrides``)."""
        return training_env_overrides(
            self.reward_mode, self.max_cycles, self.paint_floor, self.model_dir, self.env_settings
        )

    def record(self) -> dict[str, Any]:
        """The options as plain JSON values (``config.json``'s ``args``)."""
        args = {f.name: getattr(self, f.name) for f in fields(self)}
        args["out"] = str(self.out)
        args["resume"] = None if self.resume is None else str(self.resume)
        args["env_settings"] = dict(self.env_settings)
        return args


# --------------------------------------------------------------------- algorithm
def to_shared(agent_id: Any, *args: Any, **kwargs: Any) -> str:
    """RLlib's ``policy_mapping_fn``: every robot to the one shared module."""
    return rllib_policy.MODULE_ID


def ppo_settings(c: RllibTrainConfig) -> dict[str, Any]:
    """PPO's training settings: the SB3 path's (:data:`PPO_HYPERPARAMETERS`) in RLlib's names;
    no KL penalty and no value clipping, as SB3's PPO. A budget below ``--train-batch-size``
    is one batch of the budget's size."""
    h = PPO_HYPERPARAMETERS
    batch = min(c.train_batch_size, c.timesteps)
    return {
        "lr": c.learning_rate,
        "gamma": h["gamma"],
        "lambda_": h["gae_lambda"],
        "clip_param": h["clip_range"],
        "entropy_coeff": h["ent_coef"],
        "vf_loss_coeff": h["vf_coef"],
        "grad_clip": h["max_grad_norm"],
        "use_kl_loss": False,
        "vf_clip_param": 1e6,
        "train_batch_size_per_learner": batch,
        "minibatch_size": min(c.minibatch_size, batch),
        "num_epochs": c.num_epochs,
    }


def algorithm_config(c: RllibTrainConfig) -> Any:
    """The ``PPOConfig`` of a run."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    from agents.cluster.env import RllibEnv, env_config

    return (
        PPOConfig()
        .environment(
            RllibEnv,
            env_config=env_config(c.scenario, c.env_overrides()),
            disable_env_checking=True,  # the env is checked by its own tests
        )
        .env_runners(
            num_env_runners=c.num_env_runners,
            num_envs_per_env_runner=c.envs_per_runner,
            num_cpus_per_env_runner=1,
        )
        .multi_agent(
            policies={rllib_policy.MODULE_ID},
            policy_mapping_fn=to_shared,
            count_steps_by="agent_steps",
        )
        .rl_module(
            model_config=DefaultModelConfig(
                fcnet_hiddens=list(HIDDEN), fcnet_activation="tanh", vf_share_layers=False
            )
        )
        .training(**ppo_settings(c))
        .learners(num_learners=0)
        .fault_tolerance(restart_failed_env_runners=True)
        .debugging(seed=c.seed)
    )


def sampled_agent_steps(result: Mapping[str, Any]) -> int:
    """Robot steps an ``Algorithm.train()`` result sampled (0 where RLlib reports NaN: an
    iteration without a healthy env runner)."""
    per_agent = result.get("env_runners", {}).get("num_agent_steps_sampled", {})
    values = per_agent.values() if isinstance(per_agent, Mapping) else [per_agent]
    total = sum(float(v) for v in values if not math.isnan(float(v)))
    return int(total)


def wait_for_runners(algo: Any, expected: int, timeout_s: float | None = None) -> int:
    """Wait until ``expected`` remote env runners are healthy (RLlib restarts dead ones);
    return how many were restored.

    Raises:
        RuntimeError: When they are not back within ``timeout_s`` (default:
            :data:`RESTART_TIMEOUT_S`).
    """
    timeout_s = RESTART_TIMEOUT_S if timeout_s is None else timeout_s
    group = algo.env_runner_group
    restored: list[int] = []
    deadline = time.monotonic() + timeout_s
    while group.num_healthy_remote_workers() < expected:
        if time.monotonic() > deadline:
            raise RuntimeError(
                f"{expected - group.num_healthy_remote_workers()} of {expected} env runner(s) "
                f"died and were not restarted within {timeout_s:.0f} s"
            )
        time.sleep(2.0)
        restored += list(algo.restore_env_runners(group) or [])
    return len(restored)


def save_checkpoint(algo: Any, path: Path, meta: Mapping[str, Any]) -> Path:
    """``algo.save_to_path`` under a temporary name, ``policy_meta.json`` inside, then renamed
    to ``path`` (an older ``path`` replaced): a directory named ``path`` is always whole."""
    partial = path.with_name(path.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    algo.save_to_path(str(partial.resolve()))
    learned.write_policy_meta(partial, meta)
    if path.exists():
        old = path.with_name(path.name + ".old")
        shutil.rmtree(old, ignore_errors=True)
        path.rename(old)
        partial.rename(path)
        shutil.rmtree(old)
    else:
        partial.rename(path)
    return path


@dataclass(frozen=True)
class RllibTrainResult:
    out: str
    checkpoint: str
    timesteps: int
    trained_timesteps: int
    iterations: int
    runner_restarts: int
    wall_time_s: float
    train_time_s: float  # Algorithm.train calls (sampling and learning)
    eval_time_s: float
    agent_steps_per_s: float  # robot steps trained per second of train_time_s


def train(
    config: RllibTrainConfig,
    *,
    verbose: bool = False,
    command: str | None = None,
    on_iteration: Callable[[Any, int], None] | None = None,
) -> RllibTrainResult:
    """Train as the module docstring says; return the figures of the run.

    ``on_iteration(algo, timesteps)`` is called after every ``algo.train()`` (before the
    health check, checkpoints and evaluations of that iteration).

    Raises:
        TypeError: ``config`` is not an :class:`RllibTrainConfig`.
        ConnectionError: ``--address`` does not answer.
        RuntimeError: An env runner died and was not restarted (nothing of the run is
            written as finished; the last periodic checkpoint is whole).
    """
    if not isinstance(config, RllibTrainConfig):
        raise TypeError(f"config must be an RllibTrainConfig, got {type(config).__name__}")
    start = time.perf_counter()
    c = config
    import torch

    torch.set_num_threads(1)
    out = Path(c.out)
    checkpoints = out / "checkpoints"
    checkpoints.mkdir(parents=True, exist_ok=True)
    overrides = c.env_overrides()
    resources = connect(c.address, c.num_cpus)
    algo = algorithm_config(c).build_algo()
    try:
        t = 0
        if c.resume is not None:
            checkpoint = rllib_policy.resolve_checkpoint(c.resume)
            algo.restore_from_path(str(checkpoint.resolve()))
            t = int(rllib_policy.read_checkpoint_meta(checkpoint)["timesteps"])
        start_t = t
        record = {
            "args": c.record(),
            "engine": "rllib",
            "command": command,
            "argv": list(sys.argv),
            "start_timesteps": start_t,
            "ppo": {**ppo_settings(c), "hidden": list(HIDDEN), "activation": "tanh"},
            "env_overrides": overrides,
            "eval_seed_base": EVAL_SEED_BASE,
            "cluster_resources": resources,
            "versions": library_versions((*VERSIONED, "ray")),
        }
        (out / "config.json").write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")
        log = EvalLog(out / "eval_log.csv", append=c.resume is not None)

        def policy() -> rllib_policy.RllibPolicy:
            module = algo.get_module(rllib_policy.MODULE_ID)
            return rllib_policy.RllibPolicy(module, {"env_overrides": overrides})

        evaluator = Evaluator(policy, c.scenario, overrides, c.eval_episodes, log, verbose, start_t)
        evaluator(t)
        next_eval = next_multiple(t, c.eval_every)
        next_ckpt = next_multiple(t, c.checkpoint_every)
        train_time = 0.0
        iterations = restarts = 0
        last_checkpoint: Path | None = None
        while t < c.timesteps:
            t0 = time.perf_counter()
            result = algo.train()
            train_time += time.perf_counter() - t0
            iterations += 1
            t += sampled_agent_steps(result)
            if on_iteration is not None:
                on_iteration(algo, t)
            if (
                c.num_env_runners
                and algo.env_runner_group.num_healthy_remote_workers() < c.num_env_runners
            ):
                try:
                    restarts += wait_for_runners(algo, c.num_env_runners)
                except RuntimeError as exc:
                    resume = f"; resume from {last_checkpoint}" if last_checkpoint else ""
                    raise RuntimeError(
                        f"training stopped at {t} robot steps: {exc}{resume}"
                    ) from None
                if verbose:
                    print(f"env runner(s) restarted at {t} robot steps", flush=True)
            if t >= next_ckpt:
                meta = rllib_policy.rllib_meta(c.scenario, overrides, t)
                last_checkpoint = save_checkpoint(algo, checkpoints / f"step_{t:09d}", meta)
                next_ckpt = next_multiple(t, c.checkpoint_every)
            if t >= next_eval:
                evaluator(t)
                next_eval = next_multiple(t, c.eval_every)
        evaluator(t)
        meta = rllib_policy.rllib_meta(c.scenario, overrides, t)
        final = save_checkpoint(algo, out / "final", meta)
        learned.write_policy_meta(out, {**meta, "checkpoint": final.name})
    finally:
        algo.stop()
    trained = t - start_t
    summary = RllibTrainResult(
        out=str(out),
        checkpoint=str(final),
        timesteps=t,
        trained_timesteps=trained,
        iterations=iterations,
        runner_restarts=restarts,
        wall_time_s=time.perf_counter() - start,
        train_time_s=train_time,
        eval_time_s=evaluator.time_s,
        agent_steps_per_s=trained / train_time if train_time > 0 else float("nan"),
    )
    (out / "train_summary.json").write_text(json.dumps(asdict(summary), indent=2) + "\n")
    return summary


__all__ = [
    "HIDDEN",
    "RESTART_TIMEOUT_S",
    "RllibTrainConfig",
    "RllibTrainResult",
    "algorithm_config",
    "ppo_settings",
    "sampled_agent_steps",
    "save_checkpoint",
    "to_shared",
    "train",
    "wait_for_runners",
]
