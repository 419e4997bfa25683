"""Resuming a run with more observation fields than its checkpoint saw: the model widened.

A stage that switches on ``EnvConfig.track_fields`` (the team track's columns,
``envs.observations.TRACK_FIELDS``, which come after every other field of a row) may
``--resume`` a checkpoint trained without them. The run's model is then built fresh on its
env and :func:`widen_model` copies the checkpoint into it: every layer that reads the
(stacked) observation gets the checkpoint's weights in the columns where the old fields sit
now and zeros in the new fields' columns, so the widened policy and critics compute exactly
what the checkpoint's did until learning moves those weights. :func:`widen_normalizer`
extends the normalisation statistics the same way (the new columns start at mean 0 and
variance 1 and are updated from there). SAC starts with an empty replay buffer (its
transitions lack the new columns) and collects ``learning_starts`` transitions before it
learns again. Only the shared mode (one row per stream) is widened.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from agents.training.env_settings import FLAGGED_ENV_FIELDS, SHAPING_FIELDS

WIDENING_FIELDS = ("track_fields",)
"""``EnvConfig`` fields a resumed run may switch on: they append observation columns."""


def resumable_settings(
    resume: str, mode: str, recorded: Mapping[str, Any], asked: Mapping[str, Any]
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The env settings of a checkpoint (its ``env_overrides``) and of the run resuming it
    (``--set``) that must be equal: all but the flags' own, the reward shaping (a
    curriculum changes it) and a :data:`WIDENING_FIELDS` field the run switches on.

    Raises:
        ValueError: When the run switches one off (the checkpoint's policy reads its
            columns), or switches one on in another mode than shared.
    """
    for name in WIDENING_FIELDS:
        trained, wanted = recorded.get(name) is True, asked.get(name) is True
        if trained and not wanted:
            raise ValueError(
                f"--resume {resume!r} was trained with {name} true (its policy reads those "
                f"observation columns); resume it with --set {name}=true"
            )
        if wanted and not trained and mode != "shared":
            raise ValueError(
                f"--set {name}=true on a --resume of a checkpoint without it widens the "
                f"model's input, which needs --mode shared, got --mode {mode}"
            )
    skip = FLAGGED_ENV_FIELDS + SHAPING_FIELDS + WIDENING_FIELDS
    return (
        {k: v for k, v in recorded.items() if k not in skip},
        {k: v for k, v in asked.items() if k not in SHAPING_FIELDS + WIDENING_FIELDS},
    )


def old_columns(n_old: int, n_new: int, frames: int) -> np.ndarray:
    """Where each input column of a checkpoint with rows of ``n_old`` fields sits in an
    input of ``frames`` stacked rows of ``n_new`` fields (the new fields at each row's end):
    frame ``f``'s field ``i`` moves from ``f * n_old + i`` to ``f * n_new + i``."""
    if not 0 < n_old <= n_new:
        raise ValueError(f"a widened row needs 0 < n_old <= n_new, got {n_old} and {n_new}")
    return np.array([f * n_new + i for f in range(frames) for i in range(n_old)], dtype=np.int64)


def widen_model(old: Any, new: Any, columns: np.ndarray) -> list[str]:
    """Copy the SB3 model ``old`` into ``new``, whose observation input is wider; return
    the names of the widened weights.

    A weight of the same shape is copied; a 2-D weight whose input is ``len(columns)`` +
    ``e`` wide in ``old`` and ``n_in + e`` in ``new`` (``e``: columns after the observation,
    a critic's action) gets the old observation columns at ``columns``, the ``e`` trailing
    ones at its end and zeros elsewhere. SAC's entropy coefficient and the timestep count
    are copied too (checkpoints and logs go on from the checkpoint's).

    Raises:
        ValueError: For a weight that differs otherwise (another architecture).
    """
    import torch

    n_old, n_in = len(columns), int(np.prod(new.observation_space.shape))
    index = torch.as_tensor(columns)
    source, target = old.policy.state_dict(), new.policy.state_dict()
    if source.keys() != target.keys():
        raise ValueError(
            f"the checkpoint's network has the weights {sorted(source)}, the new one "
            f"{sorted(target)}: another architecture cannot be widened"
        )
    widened = []
    for name, weight in target.items():
        value = source[name]
        if value.shape == weight.shape:
            target[name] = value.clone()
            continue
        extra = value.shape[-1] - n_old if value.dim() == 2 else -1
        if extra < 0 or weight.dim() != 2 or tuple(weight.shape) != (value.shape[0], n_in + extra):
            raise ValueError(
                f"the checkpoint's weight {name} has shape {tuple(value.shape)}, the new "
                f"model's {tuple(weight.shape)}: not a wider observation input of "
                f"{n_old} -> {n_in} columns"
            )
        wide = torch.zeros_like(weight)
        wide[:, index] = value[:, :n_old]
        wide[:, n_in:] = value[:, n_old:]
        target[name] = wide
        widened.append(name)
    new.policy.load_state_dict(target)
    if getattr(old, "log_ent_coef", None) is not None and hasattr(new, "log_ent_coef"):
        with torch.no_grad():
            new.log_ent_coef.copy_(old.log_ent_coef)
    new.num_timesteps = old.num_timesteps
    return widened


def widen_normalizer(normalizer: Any, columns: np.ndarray) -> None:
    """Extend the observation statistics of an SB3 ``VecNormalize`` loaded from a narrower
    checkpoint to its env's width, in place: the old mean and variance at ``columns``, 0
    and 1 in the new columns (the count is the old one)."""
    size = int(np.prod(normalizer.observation_space.shape))
    rms = normalizer.obs_rms
    if rms.mean.shape != (len(columns),):
        raise ValueError(
            f"the normalisation statistics have shape {rms.mean.shape}, the checkpoint's "
            f"input ({len(columns)},)"
        )
    mean, var = np.zeros(size), np.ones(size)
    mean[columns], var[columns] = rms.mean, rms.var
    rms.mean, rms.var = mean, var


__all__ = [
    "WIDENING_FIELDS",
    "old_columns",
    "resumable_settings",
    "widen_model",
    "widen_normalizer",
]
