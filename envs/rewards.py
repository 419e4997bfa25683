"""The rewards: one pure function per reward mode (``envs.config.REWARD_MODES``) and the
components they share, on a small record of plain inputs (:class:`RewardInputs`).

Modes (every robot's own reward; the team's ``total`` is reported in the info):

- ``visibility``: the mean visible fraction of the target over the robots (ground truth),
  minus ``collision_penalty`` per robot whose move was blocked; every robot gets it.
- ``confidence``: ``V / 3`` clipped to [0, 1] when the team decision is on the true
  target, minus ``false_lock_penalty`` when the team decides on anything else, minus
  ``collision_penalty`` per blocked robot; every robot gets it.
- ``contribution``: robot j gets its own term of the vote, ``w_j d_j(z*) / 3`` (eq. 2),
  when the decision is on the true target, minus a third of ``false_lock_penalty`` when it
  is not, minus ``collision_penalty`` if its own move was blocked. The team's total is the
  sum over the robots: ``V / 3`` unclipped, the whole lock penalty and every collision.

Every mode also subtracts the clearance shaping term, ``clearance_penalty`` times each
robot's closeness ``max(0, 1 - gap / clearance_margin_m)`` (``gap``: ground-truth distance
from its edge to the nearest wall, obstacle, object or teammate): the robot's own in
``contribution``, the robots' sum in the team modes. Off (0) by default; a training signal
before contact, since most blocks come from what a forward camera does not see.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class RewardInputs:
    """What the rewards of one step are computed from (J robots).

    Attributes:
        visible_fractions: (J,) each robot's visible fraction of the target (ground truth).
        collided: (J,) bool, whether each robot's move was blocked this step.
        decision: whether the team decided on a target region (fusion).
        on_target: whether that decision is on the true target (ground truth).
        V: the team vote of the decision (eq. 2), 0 without one.
        vote_terms: (J,) each robot's term ``w_j d_j(z*)`` of V (fusion).
        collision_penalty: subtracted per blocked robot.
        false_lock_penalty: subtracted when the team decides on anything but the target.
        clearance_penalty: times each robot's closeness, subtracted (shaping; 0 = off).
        clearance_margin_m: the gap (m) below which closeness is above 0.
        gaps: (J,) each robot's ground-truth gap (m) to the nearest thing it can bump;
            None means none is close (not computed while ``clearance_penalty`` is 0).
    """

    visible_fractions: np.ndarray
    collided: np.ndarray
    decision: bool
    on_target: bool
    V: float
    vote_terms: np.ndarray
    collision_penalty: float
    false_lock_penalty: float
    clearance_penalty: float = 0.0
    clearance_margin_m: float = 0.25
    gaps: np.ndarray | None = None


# ------------------------------------------------------------------ shared components
def visibility(x: RewardInputs) -> float:
    """Mean visible fraction of the target over the robots."""
    return float(np.add.reduce(x.visible_fractions)) / len(x.visible_fractions)  # (one call)


def confidence(x: RewardInputs) -> float:
    """``V / 3`` clipped to [0, 1] when the decision is on the target, else 0."""
    return float(np.clip(x.V / 3.0, 0.0, 1.0)) if x.on_target else 0.0


def false_lock(x: RewardInputs) -> bool:
    """The team decided, but not on the true target."""
    return bool(x.decision and not x.on_target)


def lock_penalty(x: RewardInputs) -> float:
    """``false_lock_penalty`` on a false lock, else 0 (a positive amount to subtract)."""
    return x.false_lock_penalty if false_lock(x) else 0.0


def collision_penalty(x: RewardInputs) -> float:
    """``collision_penalty`` times the number of blocked robots (to subtract)."""
    return x.collision_penalty * int(x.collided.sum())


def clearance_terms(x: RewardInputs) -> np.ndarray:
    """Each robot's clearance shaping term (J,), to subtract: ``clearance_penalty`` times
    its closeness ``max(0, 1 - gap / clearance_margin_m)``, in [0, 1]."""
    if x.gaps is None or x.clearance_penalty == 0.0:
        return np.zeros(len(x.collided))
    return x.clearance_penalty * np.clip(1.0 - x.gaps / x.clearance_margin_m, 0.0, 1.0)


def own_vote_terms(x: RewardInputs) -> np.ndarray:
    """Each robot's vote term over 3, ``w_j d_j(z*) / 3``, when the decision is on the
    target; zeros otherwise. (J,)"""
    return x.vote_terms / 3.0 if x.on_target else np.zeros(len(x.vote_terms))


# ------------------------------------------------------------------ one function per mode
def visibility_reward(x: RewardInputs) -> np.ndarray:
    """Mode ``visibility``: every robot gets ``visibility - collision penalty`` minus the
    robots' clearance terms. (J,)"""
    team = visibility(x) - collision_penalty(x) - float(clearance_terms(x).sum())
    return np.full(len(x.collided), team)


def confidence_reward(x: RewardInputs) -> np.ndarray:
    """Mode ``confidence``: every robot gets ``confidence - lock penalty - collision
    penalty`` minus the robots' clearance terms. (J,)"""
    team = confidence(x) - lock_penalty(x) - collision_penalty(x)
    return np.full(len(x.collided), team - float(clearance_terms(x).sum()))


def contribution_reward(x: RewardInputs) -> np.ndarray:
    """Mode ``contribution``: robot j gets its own vote term, minus ``1/J`` of the lock
    penalty, minus ``collision_penalty`` if it was blocked, minus its clearance term. (J,)"""
    return (
        own_vote_terms(x)
        - lock_penalty(x) / len(x.collided)
        - x.collision_penalty * x.collided.astype(np.float64)
        - clearance_terms(x)
    )


REWARDS: dict[str, Callable[[RewardInputs], np.ndarray]] = {
    "visibility": visibility_reward,
    "confidence": confidence_reward,
    "contribution": contribution_reward,
}
"""The reward function of each of ``envs.config.REWARD_MODES``."""


def rewards(mode: str, x: RewardInputs) -> tuple[dict[str, float], np.ndarray]:
    """Each robot's reward (J,) under ``mode`` and the components reported in
    ``info["reward_components"]``: ``visibility``, ``confidence``, ``contribution`` (the
    sum of :func:`own_vote_terms`), ``false_lock`` (0 or 1), ``false_lock_penalty``,
    ``collision_penalty`` and ``clearance_penalty`` (as subtracted, <= 0), ``collisions``
    and ``total``, the team's reward (the robots' sum in ``contribution``, their common
    value otherwise).

    Raises:
        ValueError: ``mode`` is not one of ``REWARDS``.
    """
    reward = REWARDS.get(mode)
    if reward is None:
        raise ValueError(f"mode must be one of {list(REWARDS)}, got {mode!r}")
    own = reward(x)
    total = float(own.sum()) if mode == "contribution" else float(own[0])
    return {
        "visibility": visibility(x),
        "confidence": confidence(x),
        "contribution": float(own_vote_terms(x).sum()),
        "false_lock": float(false_lock(x)),
        "false_lock_penalty": -lock_penalty(x),
        "collisions": float(int(x.collided.sum())),
        "collision_penalty": -collision_penalty(x),
        "clearance_penalty": -float(clearance_terms(x).sum()),
        "total": total,
    }, own
