"""The team's track of the target: the shared estimate, followed no faster than the target
can move.

The fusion's estimate (``FusionOutput.estimate_xy``) is where the team's decided region is;
when the decision moves to another object it jumps there in one step. The target cannot:
it moves at most ``target_speed_mps * dt_s`` per step. :class:`TeamTrack` follows the
estimate with a speed limit of :data:`TRACK_SLACK` times that (slack for the estimate's
own noise), the limit growing with the steps the team went without an estimate, so after
a jump it stays near where the target was and closes on the new estimate at the target's
possible speed. ``EnvConfig.track_fields`` puts it and its gap to the estimate into the
observation (``envs.observations.TRACK_FIELDS``). It is computed from the fusion's output
only (camera images); no ground truth.
"""

from __future__ import annotations

import math

import numpy as np

TRACK_SLACK = 2.0
"""The track moves at most this many times the target's top speed."""
TRACK_MIN_SPEED_MPS = 0.1
"""The speed limit's floor (m/s), so that the track of a still target can still move."""


class TeamTrack:
    """The speed-limited track of the shared estimate across one episode.

    Args:
        target_speed_mps: the target's top speed (``EnvConfig.target_speed_mps``).
        dt_s: the step's duration (``EnvConfig.dt_s``).

    Attributes:
        xy: the track's position (x, y) in metres, None before the team's first estimate.
        max_step_m: how far it may move per step.
    """

    def __init__(self, target_speed_mps: float, dt_s: float) -> None:
        self.max_step_m = TRACK_SLACK * max(target_speed_mps, TRACK_MIN_SPEED_MPS) * dt_s
        self.xy: np.ndarray | None = None
        self._steps = 0  # (steps since the track last moved)

    def reset(self) -> None:
        """Forget the episode's track."""
        self.xy, self._steps = None, 0

    def update(self, estimate_xy: np.ndarray | None) -> np.ndarray | None:
        """One step: move towards ``estimate_xy`` (None: no decision this step) by at most
        ``max_step_m`` times the steps since the last estimate; return the track."""
        self._steps += 1
        if estimate_xy is None:
            return self.xy
        target = np.asarray(estimate_xy, dtype=np.float64)
        if self.xy is None:
            self.xy = target.copy()
        else:
            reach = self.max_step_m * self._steps
            dx, dy = (target - self.xy).tolist()
            gap = math.hypot(dx, dy)
            if gap <= reach:
                self.xy = target.copy()
            else:
                self.xy = self.xy + np.array([dx, dy]) * (reach / gap)
        self._steps = 0
        return self.xy
