"""The env side of a training run's options, shared by the SB3 path
(``agents.training.config.TrainConfig``) and the RLlib path
(``agents.cluster.train.RllibTrainConfig``): which ``EnvConfig`` fields ``--set`` may give,
the overrides a run trains (and records its policy) with, and the check that their env can be
built with fitting perception models."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import envs
from envs.config import parse_settings
from envs.targets import TargetModels

#: EnvConfig fields that have a training flag of their own (``--set`` may not give them).
FLAGGED_ENV_FIELDS = ("reward_mode", "max_cycles", "paint_floor", "model_dir")
#: Reward-shaping fields a resumed run may change (a curriculum's next stage).
SHAPING_FIELDS = (
    "collision_penalty",
    "false_lock_penalty",
    "clearance_penalty",
    "clearance_margin_m",
)


def flag(name: str) -> str:
    """The command-line flag of the training option ``name`` (a config field)."""
    special = {"prior_options": "--prior-option", "env_settings": "--set"}
    return special.get(name, "--" + name.replace("_", "-"))


def read_only_settings(settings: Mapping[str, Any], option: str = "--set") -> Mapping[str, Any]:
    """``option``'s (``--set``, ``--variant``) settings as a read-only mapping, refusing the
    fields that have a training flag of their own (:data:`FLAGGED_ENV_FIELDS`)."""
    if not isinstance(settings, Mapping):
        raise ValueError(
            f"{option} must be a mapping of EnvConfig fields, got {type(settings).__name__}"
        )
    settings = dict(settings)
    for name in FLAGGED_ENV_FIELDS:
        if name in settings:
            raise ValueError(
                f"{option} {name}: use {flag(name)} (a flag of its own), got {option} "
                f"{name}={settings[name]!r}"
            )
    return MappingProxyType(settings)


def training_env_overrides(
    reward_mode: str,
    max_cycles: int | None,
    paint_floor: bool,
    model_dir: str | None,
    env_settings: Mapping[str, Any],
) -> dict[str, Any]:
    """The ``envs.EnvConfig`` overrides of a training run (SB3 or RLlib) and its policy.
    ``paint_floor`` is always recorded, so a saved policy says which floor it was trained
    with (the env's default changed)."""
    out: dict[str, Any] = {"reward_mode": reward_mode}
    if max_cycles is not None:
        out["max_cycles"] = max_cycles
    out["paint_floor"] = paint_floor
    if model_dir is not None:
        out["model_dir"] = model_dir
    out.update(env_settings)
    return out


def check_training_env(scenario: str, overrides: Mapping[str, Any], where: str = "") -> None:
    """Raise a ``ValueError`` unless the env of ``scenario`` with ``overrides`` can be built
    and its perception models fit its target(s), as the env will check them; ``where``
    (e.g. ``"--variant 2: "``) starts the message."""
    try:
        env_config = envs.make_config(scenario, **overrides)  # (the floor too)
    except ValueError as exc:
        raise ValueError(f"{where}bad env settings: {exc}") from None
    try:
        TargetModels(env_config)
    except (ValueError, FileNotFoundError) as exc:
        raise ValueError(f"{where}--model-dir / --set: {exc}") from None


def parse_variant(text: str) -> dict[str, Any]:
    """One ``--variant``: space-separated ``NAME=VALUE`` pairs as ``--set`` reads them
    (``"num_boxes=5 num_pillars=5"``), or ``none`` for the run's own scene (``{}``)."""
    if text.strip() == "none":
        return {}
    pairs = text.split()
    if not pairs:
        raise ValueError("--variant needs NAME=VALUE pairs or 'none', got an empty value")
    return parse_settings(pairs, "--variant")


__all__ = [
    "FLAGGED_ENV_FIELDS",
    "SHAPING_FIELDS",
    "check_training_env",
    "flag",
    "parse_variant",
    "read_only_settings",
    "training_env_overrides",
]
