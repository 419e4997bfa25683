"""The options of one training run: :class:`TrainConfig`, and the sizes derived from them.

A :class:`TrainConfig` is frozen and checks itself when it is built, so a config that
exists is a valid one: ``python -m agents.train`` builds it once from its flags
(``agents.training.cli``), :func:`agents.training.loop.train` takes it as it is. Its fields
mirror the flags one to one (``n_envs`` is ``--n-envs``, ``prior_options`` the repeated
``--prior-option``), and its errors name the flag, the bad value and what is allowed.
Integers must be Python integers (numpy ones are refused, as ``envs.EnvConfig`` refuses
them): the config is written to ``config.json``.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from types import MappingProxyType
from typing import Any

import envs
from agents import learned
from agents.actions import check_speed_range
from agents.residual import DEFAULT_RESIDUAL_SCALE, PRIORS, check_prior, check_prior_options
from agents.training.env_settings import (
    check_training_env,
    flag,
    read_only_settings,
    training_env_overrides,
)
from agents.training.widen import resumable_settings
from common.checks import check_choice, check_number
from envs.config import REWARD_MODES

MODES = learned.MODES
ALGOS = tuple(name.lower() for name in learned.ALGORITHMS)
"""``--algo``: ``ppo`` or ``sac``, Stable-Baselines3's ``PPO`` and ``SAC``."""
NORMALIZATIONS = learned.NORMALIZATIONS
INIT_MODES = ("random", "heuristic")
"""``--init``: the algorithm's own initialisation, or a behaviour clone of the heuristic
(PPO only)."""
EVAL_SEED_BASE = 900_000
MAX_N_ENVS = 64
MAX_N_STEPS = 256  # longest rollout per env
N_STEPS_MULTIPLE = 8  # n_steps is a multiple of this, so the rollout splits into minibatches
N_MINIBATCHES = 4
PRIOR_LOG_STD_INIT = -1.0
"""Initial log standard deviation of the policy under ``--prior heuristic`` (std 0.37 of a
residual that is then scaled by ``residual_scale``)."""

PPO_HYPERPARAMETERS: dict[str, Any] = {
    "learning_rate": 3e-4,
    "n_epochs": 10,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "clip_range": 0.2,
    "ent_coef": 0.0,
    "vf_coef": 0.5,
    "max_grad_norm": 0.5,
    "policy_kwargs": {"net_arch": {"pi": [64, 64], "vf": [64, 64]}},
}

SAC_HYPERPARAMETERS: dict[str, Any] = {
    "learning_rate": 3e-4,
    # ~400 bytes a transition (two 48-float observations): ~40 MB; K times that, K frames
    "buffer_size": 100_000,
    "learning_starts": 1_000,
    "batch_size": 256,
    "tau": 0.005,
    "gamma": 0.99,
    "train_freq": 1,  # one VecEnv step (a transition per stream) between updates
    "gradient_steps": 1,  # a gradient step costs ~10 ms here, a VecEnv step of 6 streams ~35
    "ent_coef": "auto",
    "policy_kwargs": {"net_arch": [64, 64]},
}
"""SAC's settings; ``--learning-rate``, ``--buffer-size``, ``--learning-starts`` and
``--gradient-steps`` override theirs."""
SAC_FLAGS = ("buffer_size", "learning_starts", "gradient_steps")
"""The :class:`TrainConfig` fields that are SAC settings (None: :data:`SAC_HYPERPARAMETERS`)."""
MAX_BUFFER_SIZE = 5_000_000  # ~2 GB of memory, and as much on disk per saved buffer
NORMALIZE_SETTINGS: dict[str, float] = {"clip_obs": 10.0, "clip_reward": 10.0, "epsilon": 1e-8}
"""SB3 ``VecNormalize``'s settings under ``--normalize`` (its defaults; ``gamma`` is the
algorithm's)."""
TENSORBOARD_EXTRA = 'pip install -e ".[tensorboard]"'


# ------------------------------------------------------------------------- sizes
def rollout_size(timesteps: int, num_envs: int, n_steps: int | None = None) -> tuple[int, int]:
    """``(n_steps, batch_size)`` for a budget of ``timesteps`` over ``num_envs`` streams.

    ``n_steps`` (per env) is a multiple of :data:`N_STEPS_MULTIPLE`, at most
    :data:`MAX_N_STEPS`, and as short as splits the budget into whole rollouts, unless given;
    ``batch_size`` is a quarter of the rollout (:data:`N_MINIBATCHES`).
    """
    if n_steps is None:
        per_env = max(1, math.ceil(timesteps / num_envs))
        n_rollouts = math.ceil(per_env / MAX_N_STEPS)
        n_steps = math.ceil(per_env / n_rollouts)
        n_steps = max(N_STEPS_MULTIPLE, math.ceil(n_steps / N_STEPS_MULTIPLE) * N_STEPS_MULTIPLE)
    return n_steps, n_steps * num_envs // N_MINIBATCHES


def streams_per_copy(mode: str) -> int:
    """Sample streams per env copy: one per robot (shared) or one (central)."""
    return len(envs.AGENTS) if mode == "shared" else 1


def _check_count(name: str, value: Any, low: int, high: float = math.inf) -> None:
    check_number(flag(name), value, low, high, integer=True, numpy_scalars=False)


def tensorboard_available() -> bool:
    """Whether the ``tensorboard`` package (the ``tensorboard`` extra) is installed."""
    return importlib.util.find_spec("tensorboard") is not None


# ------------------------------------------------------------------------ config
@dataclass(frozen=True)
class TrainConfig:
    """Every option of a training run (the module docstring of ``agents.train`` has the
    meaning of each; the defaults are the CLI's).

    ``out``, ``resume`` and a ``tensorboard`` directory are kept as given (a ``str`` or a
    ``Path``), ``prior_options`` as a read-only mapping. ``tensorboard`` is False (off), True
    (events in ``out/logs``) or a directory (events in its ``<ALGO>_<k>`` subdirectory, as
    SB3's ``tensorboard_log``). The SAC settings (:data:`SAC_FLAGS`) are None for
    :data:`SAC_HYPERPARAMETERS`' values and must stay None with ``algo="ppo"``.

    Raises:
        ValueError: On construction, for any bad value, naming its flag, the value and what
            is allowed (also for a setting of the other algorithm, for a ``resume`` that is
            missing, not a model archive, or was trained with another algorithm, mode,
            normalisation, floor or prior, and for ``tensorboard`` without the package).
    """

    timesteps: int
    out: str | Path
    scenario: str = "hard"
    seed: int = 0
    algo: str = "ppo"
    mode: str = "shared"
    n_envs: int = 2
    reward_mode: str = "confidence"
    eval_every: int = 10_000
    eval_episodes: int = 3
    checkpoint_every: int = 50_000
    tensorboard: bool | str | Path = False
    resume: str | Path | None = None
    max_cycles: int | None = None
    paint_floor: bool = envs.EnvConfig.paint_floor  # (the env's default: painted)
    init: str = "random"
    bc_episodes: int = 12
    learning_rate: float | None = None
    prior: str = "none"
    residual_scale: float = DEFAULT_RESIDUAL_SCALE
    n_workers: int | None = None
    normalize: str = "none"
    frame_stack: int = 1
    speed_range: str = "full"
    buffer_size: int | None = None
    learning_starts: int | None = None
    gradient_steps: int | None = None
    model_dir: str | None = None
    prior_options: Mapping[str, Any] = field(default_factory=dict, hash=False)
    env_settings: Mapping[str, Any] = field(default_factory=dict, hash=False)
    variants: tuple[Mapping[str, Any], ...] = field(default=(), hash=False)

    def __post_init__(self) -> None:
        _check_count("timesteps", self.timesteps, 1)
        check_choice(flag("scenario"), self.scenario, envs.SCENARIOS)
        check_choice(flag("algo"), self.algo, ALGOS)
        check_choice(flag("mode"), self.mode, MODES)
        check_choice(flag("normalize"), self.normalize, NORMALIZATIONS)
        _check_count("frame_stack", self.frame_stack, 1, learned.MAX_FRAME_STACK)
        self._check_sac_settings()
        _check_count("n_envs", self.n_envs, 1, MAX_N_ENVS)
        _check_count("seed", self.seed, 0)
        if self.seed + self.n_envs > EVAL_SEED_BASE:
            raise ValueError(
                f"--seed must be at most {EVAL_SEED_BASE - self.n_envs} with --n-envs "
                f"{self.n_envs} (seeds from {EVAL_SEED_BASE} on are kept for evaluation), "
                f"got {self.seed}"
            )
        check_choice(flag("reward_mode"), self.reward_mode, REWARD_MODES)
        for name in ("eval_every", "eval_episodes", "checkpoint_every"):  # 0 turns it off
            _check_count(name, getattr(self, name), 0)
        if self.max_cycles is not None:  # (EnvConfig has the upper bound)
            _check_count("max_cycles", self.max_cycles, 1)
        self._check_tensorboard()
        object.__setattr__(self, "env_settings", read_only_settings(self.env_settings))
        check_training_env(self.scenario, self.env_overrides())
        self._check_variants()
        self._check_paths()
        self._check_training_options()

    def _check_variants(self) -> None:
        """Scene variants across the copies (shared mode; one copy at least for each)."""
        variants = tuple(
            read_only_settings(v, f"--variant {i + 1}") for i, v in enumerate(self.variants)
        )
        if variants and (self.mode != "shared" or len(variants) > self.n_envs):
            raise ValueError(
                f"--variant needs --mode shared and at most --n-envs ({self.n_envs}) of them "
                f"(copy k trains on variant k mod their number), got --mode {self.mode} and "
                f"{len(variants)}"
            )
        for i, variant in enumerate(variants):
            scene = {**self.env_overrides(), **variant}
            check_training_env(self.scenario, scene, f"--variant {i + 1}: ")
        object.__setattr__(self, "variants", variants)

    def _check_sac_settings(self) -> None:
        for name in SAC_FLAGS:
            value = getattr(self, name)
            if value is None:
                continue
            if self.algo != "sac":
                raise ValueError(
                    f"{flag(name)} is a SAC setting: it needs --algo sac, got --algo "
                    f"{self.algo} and {flag(name)} {value!r}"
                )
        if self.buffer_size is not None:
            # (at least one batch: a smaller buffer cannot fill a batch with distinct samples)
            low = SAC_HYPERPARAMETERS["batch_size"]
            _check_count("buffer_size", self.buffer_size, low, MAX_BUFFER_SIZE)
        if self.learning_starts is not None:
            _check_count("learning_starts", self.learning_starts, 0)
        if self.gradient_steps is not None:
            _check_count("gradient_steps", self.gradient_steps, 1)

    def _check_tensorboard(self) -> None:
        value = self.tensorboard
        if isinstance(value, bool):
            if not value:
                return
        elif not isinstance(value, (str, os.PathLike)) or not str(value):
            raise ValueError(f"--tensorboard must be a bool or a directory path, got {value!r}")
        elif Path(value).exists() and not Path(value).is_dir():
            raise ValueError(f"--tensorboard must be a directory, got the file {str(value)!r}")
        if not tensorboard_available():
            raise ValueError(
                "--tensorboard needs the tensorboard package, which is not installed: "
                f"install the extra ({TENSORBOARD_EXTRA}) or leave the flag out"
            )

    def _check_paths(self) -> None:
        if not isinstance(self.out, (str, os.PathLike)):
            raise ValueError(f"--out must be a directory path, got {self.out!r}")
        out = Path(self.out)
        if out.exists() and not out.is_dir():
            raise ValueError(f"--out must be a directory, got the file {str(self.out)!r}")
        if self.resume is None:
            return
        if not isinstance(self.resume, (str, os.PathLike)):
            raise ValueError(f"--resume must be a path to a checkpoint .zip, got {self.resume!r}")
        path = Path(self.resume)
        if not path.is_file():
            raise ValueError(
                f"--resume {str(self.resume)!r}: no such file (expected a checkpoint "
                f".zip written by agents.train)"
            )
        try:
            learned.check_archive(path)
        except (ValueError, FileNotFoundError) as exc:
            raise ValueError(f"--resume {str(self.resume)!r}: {exc}") from None

    def _check_training_options(self) -> None:
        """Warm start, learning rate, prior and workers, which depend on the mode."""
        mode, init, prior = self.mode, self.init, self.prior
        check_choice(flag("init"), init, INIT_MODES)
        if init == "heuristic" and self.algo != "ppo":
            raise ValueError(
                f"--init heuristic needs --algo ppo (it clones the heuristic into PPO's "
                f"actor), got --algo {self.algo}; a SAC run can start from the heuristic "
                f"with --prior heuristic"
            )
        if init == "heuristic" and (mode != "shared" or self.resume is not None):
            raise ValueError("--init heuristic needs --mode shared and no --resume")
        if init == "heuristic" and self.frame_stack != 1:
            raise ValueError(
                f"--init heuristic needs --frame-stack 1 (it clones single observations), "
                f"got --frame-stack {self.frame_stack}"
            )
        _check_count("bc_episodes", self.bc_episodes, 1)
        if self.learning_rate is not None:
            check_number(
                flag("learning_rate"),
                self.learning_rate,
                0,
                1,
                low_open=True,
                high_open=True,
                numpy_scalars=False,
            )
        check_choice(flag("prior"), prior, PRIORS)
        if prior != "none" and (mode != "shared" or init != "random"):
            raise ValueError(
                f"--prior {prior} needs --mode shared and --init random, got "
                f"--mode {mode} --init {init}"
            )
        try:
            options = check_prior_options(self.prior_options)
        except ValueError as exc:
            raise ValueError(f"--prior-option: {exc}") from None
        if options and prior == "none":
            raise ValueError(f"--prior-option needs --prior heuristic, got --prior {prior}")
        check_prior(prior, self.residual_scale, mode)  # (the options are checked above)
        check_speed_range(self.speed_range, prior, flag("speed_range"), flag("prior"))
        object.__setattr__(self, "prior_options", MappingProxyType(options))  # read-only
        if self.resume is not None:
            self._check_resume_meta()
        if self.n_workers is not None:
            if mode != "shared":
                raise ValueError(f"--n-workers needs --mode shared, got --mode {mode}")
            _check_count("n_workers", self.n_workers, 1, self.n_envs)

    def _check_resume_meta(self) -> None:
        """A resumed run must act as the checkpoint was trained: the same algorithm, mode,
        normalisation, floor, env settings but the reward shaping (:data:`SHAPING_FIELDS`,
        which a curriculum changes) and the track fields it may switch on
        (``agents.training.widen``), prior, residual scale and prior options (read from the
        ``policy_meta.json`` beside it, when there is one; :meth:`_check_paths` has checked
        the checkpoint itself), and a normalised one needs its statistics beside it.

        The floor is ``env_overrides["paint_floor"]`` (False, the rendered floor, in a
        ``policy_meta.json`` written before it was recorded: ``learned.read_policy_meta``)."""
        path = Path(self.resume)  # type: ignore[arg-type]
        resume = str(self.resume)
        stats = learned.normalizer_path(path)
        if self.normalize != "none" and not stats.is_file():
            raise ValueError(
                f"--resume {resume!r} with --normalize {self.normalize} needs the "
                f"normalisation statistics {stats.name} beside it; not found"
            )
        if not path.with_name(learned.META_NAME).is_file():
            return
        try:
            meta = learned.read_policy_meta(path)
        except ValueError as exc:
            raise ValueError(f"--resume {resume!r}: {exc}") from None
        trained = {
            "algo": meta["algorithm"].lower(),
            "mode": meta["mode"],
            "normalize": meta["normalize"],
            "frame_stack": meta["frame_stack"],
        }
        for name, value in trained.items():
            if getattr(self, name) != value:
                raise ValueError(
                    f"--resume {resume!r} was trained with {flag(name)} {value}, but "
                    f"{flag(name)} is {getattr(self, name)}"
                )
        if meta["env_overrides"].get("model_dir") != self.model_dir:
            raise ValueError(
                f"--resume {resume!r} was trained with --model-dir "
                f"{meta['env_overrides'].get('model_dir')}, but it is {self.model_dir}"
            )
        painted = meta["env_overrides"]["paint_floor"]
        if not isinstance(painted, bool):
            raise ValueError(
                f"--resume {resume!r}: env_overrides.paint_floor of its {learned.META_NAME} "
                f"must be true or false, got {painted!r}"
            )
        if self.paint_floor != painted:
            if painted:
                trained = "the painted floor (paint_floor true)"
            else:  # (what a policy_meta.json from before the floor was recorded says too)
                trained = "the rendered floor (paint_floor false, or none recorded)"
            raise ValueError(
                f"--resume {resume!r} was trained on {trained}, but paint_floor is "
                f"{json.dumps(self.paint_floor)}; pass {floor_flag(painted)} to resume it"
            )
        recorded, asked = resumable_settings(
            resume, self.mode, meta["env_overrides"], self.env_settings
        )
        asked = json.loads(json.dumps(asked))  # (tuples as JSON lists)
        if asked != recorded:
            raise ValueError(
                f"--resume {resume!r} was trained with the env settings {recorded} "
                f"(--set), but they are {asked}"
            )
        if self.prior != meta["prior"]:
            wrong = [f"--prior {self.prior}"]
        elif self.prior == "none":
            return
        else:
            wrong = []
            if float(self.residual_scale) != float(meta["residual_scale"]):
                wrong.append(f"--residual-scale {self.residual_scale}")
            if dict(self.prior_options) != dict(meta["prior_options"]):
                wrong.append(f"prior options {_option_text(self.prior_options)}")
        if wrong:
            trained = f"--prior {meta['prior']}"
            if meta["prior"] != "none":
                trained += (
                    f" --residual-scale {meta['residual_scale']} and prior options "
                    f"{_option_text(meta['prior_options'])}"
                )
            raise ValueError(
                f"--resume {resume!r} was trained with {trained}; pass the same, got "
                + ", ".join(wrong)
            )

    # ------------------------------------------------------------------ derived
    def env_overrides(self) -> dict[str, Any]:
        """The ``envs.EnvConfig`` overrides that training (and the saved policy) use
        (:func:`training_env_overrides`)."""
        return training_env_overrides(
            self.reward_mode, self.max_cycles, self.paint_floor, self.model_dir, self.env_settings
        )

    @property
    def num_envs(self) -> int:
        """Sample streams of the VecEnv: ``n_envs`` copies times :func:`streams_per_copy`."""
        return self.n_envs * streams_per_copy(self.mode)

    @property
    def algorithm(self) -> str:
        """The SB3 class name of ``algo`` (``PPO``, ``SAC``; ``policy_meta.json``'s)."""
        return self.algo.upper()

    def hyperparameters(self) -> dict[str, Any]:
        """:meth:`ppo_hyperparameters` or :meth:`sac_hyperparameters`, after ``algo``."""
        return self.ppo_hyperparameters() if self.algo == "ppo" else self.sac_hyperparameters()

    def sac_hyperparameters(self) -> dict[str, Any]:
        """:data:`SAC_HYPERPARAMETERS` with this run's learning rate and SAC settings."""
        hyper = dict(SAC_HYPERPARAMETERS)
        for name in ("learning_rate", *SAC_FLAGS):
            if getattr(self, name) is not None:
                hyper[name] = getattr(self, name)
        return hyper

    def ppo_hyperparameters(self) -> dict[str, Any]:
        """:data:`PPO_HYPERPARAMETERS` with this run's learning rate and, under a prior, the
        initial log standard deviation :data:`PRIOR_LOG_STD_INIT`."""
        hyper = dict(PPO_HYPERPARAMETERS)
        if self.prior != "none":
            hyper["policy_kwargs"] = {
                **hyper.get("policy_kwargs", {}),
                "log_std_init": PRIOR_LOG_STD_INIT,
            }
        if self.learning_rate is not None:
            hyper["learning_rate"] = self.learning_rate
        return hyper

    def record(self) -> dict[str, Any]:
        """The options as plain JSON values (``config.json``'s ``args``)."""
        args = {f.name: getattr(self, f.name) for f in fields(self)}
        args["out"] = str(self.out)
        args["resume"] = None if self.resume is None else str(self.resume)
        if not isinstance(self.tensorboard, bool):
            args["tensorboard"] = str(self.tensorboard)
        args["prior_options"] = dict(self.prior_options)
        args["env_settings"] = dict(self.env_settings)
        args["variants"] = [dict(v) for v in self.variants]
        return args


def floor_flag(paint_floor: bool) -> str:
    """The flag that asks for ``paint_floor``: ``--paint-floor`` or ``--no-paint-floor``."""
    return "--paint-floor" if paint_floor else "--no-paint-floor"


def _option_text(options: Mapping[str, Any]) -> str:
    """``{"standoff_m": 0.7}`` as ``--prior-option standoff_m=0.7`` flags, or ``none``."""
    if not options:
        return "none"
    return " ".join(f"--prior-option {k}={json.dumps(v)}" for k, v in sorted(options.items()))


__all__ = [
    "ALGOS",
    "EVAL_SEED_BASE",
    "INIT_MODES",
    "MAX_BUFFER_SIZE",
    "MAX_N_ENVS",
    "MAX_N_STEPS",
    "MODES",
    "NORMALIZATIONS",
    "NORMALIZE_SETTINGS",
    "N_MINIBATCHES",
    "N_STEPS_MULTIPLE",
    "PPO_HYPERPARAMETERS",
    "PRIOR_LOG_STD_INIT",
    "SAC_FLAGS",
    "SAC_HYPERPARAMETERS",
    "TENSORBOARD_EXTRA",
    "TrainConfig",
    "flag",
    "floor_flag",
    "rollout_size",
    "streams_per_copy",
    "tensorboard_available",
]
