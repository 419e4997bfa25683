"""How a learned policy's action becomes the robots' command: its speed range.

A policy's action is ``(speed, turn)`` per robot in ``[-1, 1]`` (a central policy's six
values are the three robots' pairs, robot_0 first). With ``speed_range="full"`` (the default
of every policy) the action is the env's command as it is, and a negative speed drives
backwards, where the forward camera sees nothing. With ``"forward"`` the speed value ``a``
commands ``(a + 1) / 2``: the robot can stop, turn in place and drive forward at any speed,
never backwards. With ``"no-reverse"`` it commands ``max(0, a)``: the full range with
backing replaced by standing still (half the actions stop the robot, as half of the full
range's do not drive it forward). The turn is unchanged. A policy trained with
``agents.train --speed-range forward`` (or ``no-reverse``) learned through this mapping
(``agents.sb3_vec.SpeedRangeVecEnv`` sits between the network and the env), records it in
``policy_meta.json`` and is evaluated through it (``agents.learned.LearnedPolicy``), in the
env's own action space: the env, its reward and the heuristic it is compared with are the
same.

    >>> import numpy as np
    >>> to_commands(np.array([[-1.0, 0.5], [0.2, -1.0]]), "forward")
    array([[ 0. ,  0.5],
           [ 0.6, -1. ]], dtype=float32)
    >>> to_commands(np.array([[-1.0, 0.5], [0.2, -1.0]]), "no-reverse")
    array([[ 0. ,  0.5],
           [ 0.2, -1. ]], dtype=float32)

A residual (``--prior heuristic``) corrects the heuristic's full-range command, so it keeps
``"full"``.

This module imports neither SB3 nor torch.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from common.checks import check_choice

SPEED_RANGES = ("full", "forward", "no-reverse")
"""``--speed-range``: the speed action ``a`` commands ``a`` (``full``), ``(a + 1) / 2``
(``forward``) or ``max(0, a)`` (``no-reverse``)."""


def check_speed_range(
    speed_range: Any, prior: str = "none", name: str = "speed_range", prior_name: str = "prior"
) -> None:
    """Raise ``ValueError`` naming ``speed_range`` (as ``name``) unless it is one of
    :data:`SPEED_RANGES`, and when it is not ``"full"`` with a ``prior`` (named
    ``prior_name``) other than ``"none"``."""
    check_choice(name, speed_range, SPEED_RANGES)
    if speed_range != "full" and prior != "none":
        raise ValueError(
            f"{name} {speed_range} needs {prior_name} none (a residual corrects the "
            f"prior's full-range command), got {prior_name} {prior}"
        )


def to_commands(actions: Any, speed_range: str) -> np.ndarray:
    """The commands for ``actions`` (last axis: ``(speed, turn)`` pairs), clipped to
    ``[-1, 1]``, as float32; every pair's speed ``a`` is ``(a + 1) / 2`` under ``"forward"``,
    ``max(0, a)`` under ``"no-reverse"``."""
    check_speed_range(speed_range)
    commands = np.clip(np.asarray(actions, dtype=np.float32), -1.0, 1.0)
    if commands.ndim == 0 or commands.shape[-1] % 2:
        raise ValueError(f"actions must end in (speed, turn) pairs, got shape {commands.shape}")
    if speed_range == "forward":
        commands[..., 0::2] = (commands[..., 0::2] + np.float32(1.0)) * np.float32(0.5)
    elif speed_range == "no-reverse":
        commands[..., 0::2] = np.maximum(commands[..., 0::2], np.float32(0.0))
    return commands


__all__ = ["SPEED_RANGES", "check_speed_range", "to_commands"]
