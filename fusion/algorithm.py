"""Algorithm 1 of the paper (collaborative visual perception) as a state machine.

Each :meth:`TeamFusion.step` takes one :class:`RobotMeasurement` per robot j: its candidate
boxes, their feature scores ``d_{j,k}`` in [-1, 1] (feature 0 = HOG shape, 1 = H-S colour),
their ground points, which box is its own KCF tracker's (if any) and the tracking
confidence ``T_j``. Candidates of all robots are first associated into world regions z
(:func:`fusion.association.associate`, priority = the candidate's fused score with the
robot's current weights, ``+inf`` for a robot's tracked box so the tracker's box
represents the robot in its region). Then, as in Algorithm 1:

flag = 0 (searching)
    Omega = the robots (allowed by the mode) with at least one candidate on the ground:
    they "detect the interested area". Their ``w_j`` and ``lambda_{j,k}`` are the initial
    values. For each region z, ``d_j(z)`` (eq. 1) for the Omega robots with a candidate in
    z and ``V(z)`` (eq. 2) over those robots. Only regions with at least one Omega
    candidate are eligible; ``z* = argmax V(z)``, ties to the lowest region index
    (regions are numbered as :func:`associate` creates them). If ``V(z*) >= sigma``:
    flag = 1, Omega robots with ``d_j(z*) < 0`` or no candidate in z* exit Omega, the
    others start tracking their box of z*. Else there is no decision.

flag = 1 (tracking)
    z* = of the regions whose centres lie within ``gate_radius_m`` of the previous shared
    estimate, the one holding the most tracked boxes of Omega robots, then the one with the
    largest vote V(z) under the current Omega and weights, then the nearest, then the
    lowest index. If there is none, V = 0 and the machine resets
    (even if ``sigma = 0``: the target has left every view). For every robot in Omega:
    ``w_j = voting_weight(T_j)`` (eq. 11) and, if it has a candidate in z*,
    ``lambda_{j,k} = feature_weight(d_{j,k}(z*) / d_j(z*))`` (eq. 15) with ``d_j`` computed
    from the previous ``lambda`` (``|d_j| < FUSED_SCORE_EPS`` keeps the previous ``lambda``).
    Then ``d_j`` and ``V`` are recomputed (eqs. 1, 2). If ``V >= sigma``: Omega robots with
    ``d_j(z*) < 0`` or no candidate in z* exit Omega and get the initial weights back;
    robots that were outside Omega at the start of the step, have a candidate in z* and
    ``d_j(z*) >= 0`` with the initial weights join Omega and start tracking (a robot that
    has just exited does not rejoin in the same step). If ``V < sigma``: flag = 0 and
    Omega, ``w``, ``lambda`` are re-initialised.

Interpretation decisions beyond the paper:

- A decision needs at least one robot left in Omega to track the target. If none is
  left after the exits (only possible when the voting weights are 0 and ``sigma = 0``), a
  searching step makes no decision and a tracking step resets.
- Re-initialised Omega is empty; it is rebuilt at the next searching step.
- The shared estimate is the mean of the z* ground points of the robots in Omega (after
  exits and joins), weighted by ``w_j`` (equal weights if all are 0); None without a
  decision. It gates the next step. Robots outside Omega receive it in the output.
- ``V`` is reported only with a decision (0 otherwise); ``region_votes`` always hold the
  eq.-2 vote of every region under the step's Omega and weights.
- A robot (re)starts its tracker when it enters tracking, or when its tracked box is not
  its box of z* (the tracker drifted to another region).

Modes: ``adaptive`` as above; ``fixed``: the same set logic with ``w`` and ``lambda``
always at their initial values; ``single``: only robot ``single_robot`` may be in Omega,
adaptive ``lambda``, constant ``w``; ``hog`` / ``hs``: ``lambda`` fixed to
``(initial, 0)`` / ``(0, initial)`` (other features 0), adaptive ``w``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from fusion.association import Association, associate
from fusion.equations import (
    MAX_CONFIDENCE,
    _log_odds_weight,
    _update_finite_feature_weights,
    _weighted_sum_of_finite,
)

# Eqs. (1), (2), (11) and (15) without input checks (eq. 11 is ``_log_odds_weight`` with
# the cap of ``voting_weight``): every array the state machine passes is finite float64
# (validated RobotMeasurement scores and confidences, its own weights), and the checks of
# the public functions cost more than the arithmetic on a step's few candidates.
_fuse = _team_vote = _weighted_sum_of_finite


class _Candidates:
    """Every robot's candidates of one step stacked in robot order, so that eq. (1) for
    all of them is one call: robot ``j``'s rows start at ``offsets[j]``. (Row by row the
    products and sums are those of robot ``j``'s own call with ``lam[j]``, bit for bit.)"""

    def __init__(self, items: list[RobotMeasurement]) -> None:
        counts = [m.num_candidates for m in items]
        self.scores = np.concatenate([m.feature_scores for m in items])
        self.owner = np.repeat(np.arange(len(items)), counts)
        starts = [0]
        for n in counts[:-1]:
            starts.append(starts[-1] + n)
        self.offsets = np.array(starts, dtype=np.int64)

    def fused(self, lam: FloatArray) -> FloatArray:
        """``d_j`` of every candidate under its robot's ``lam[j]``, then one 0 (the score
        of "no candidate" in the regions' gather)."""
        n = len(self.owner)
        out = np.zeros(n + 1)
        out[:n] = _fuse(self.scores, lam[self.owner])
        return out


__all__ = [
    "FEATURE_HOG",
    "FEATURE_HS",
    "MODES",
    "FusionConfig",
    "FusionOutput",
    "RobotMeasurement",
    "TeamFusion",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: Index of the HOG (shape) feature in ``feature_scores`` and ``feature_weights``.
FEATURE_HOG: int = 0
#: Index of the H-S histogram (colour) feature.
FEATURE_HS: int = 1
#: Allowed values of :attr:`FusionConfig.mode`.
MODES: tuple[str, ...] = ("adaptive", "fixed", "single", "hog", "hs")


def _is_int(value: object) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def _is_real(value: object) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


def _readonly(array: npt.ArrayLike, dtype: type = np.float64) -> npt.NDArray:
    out = np.array(array, dtype=dtype, copy=True)
    out.setflags(write=False)
    return out


def _frozen(array: npt.NDArray) -> npt.NDArray:
    """``array`` itself made read-only: for arrays a step has just made and nothing else
    holds (no copy, unlike ``_readonly``)."""
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class FusionConfig:
    """Settings of Algorithm 1.

    Attributes:
        mode: One of :data:`MODES` (see the module docstring).
        sigma: Decision threshold on V, finite and >= 0 (the paper's sigma).
        initial_voting_weight: Initial ``w_j``, finite and >= 0.
        initial_feature_weight: Initial ``lambda_{j,k}``, finite and >= 0.
        association_radius_m: Join radius of world regions in metres, finite and > 0.
        gate_radius_m: Max distance in metres from the previous estimate to the tracked
            region's centre, finite and > 0.
        single_robot: The robot allowed in Omega in ``single`` mode, in [0, num_robots).
        num_robots: Number of robots J, >= 1.
        num_features: Number of features K, >= 1 (>= 2 for ``hog`` / ``hs``).
        research_on_loss: When a tracking step fails (no region in the gate, or
            ``V < sigma``), run the searching step on the same frame at once instead of
            leaving the frame without a decision (the paper searches from the next frame).
    """

    mode: str = "adaptive"
    sigma: float = 0.0
    initial_voting_weight: float = 0.5
    initial_feature_weight: float = 0.5
    association_radius_m: float = 0.5
    gate_radius_m: float = 1.0
    single_robot: int = 0
    num_robots: int = 3
    num_features: int = 2
    research_on_loss: bool = False

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        for name in ("sigma", "initial_voting_weight", "initial_feature_weight"):
            value = getattr(self, name)
            if not _is_real(value) or not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        for name in ("association_radius_m", "gate_radius_m"):
            value = getattr(self, name)
            if not _is_real(value) or not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0 (metres), got {value!r}")
        if not isinstance(self.research_on_loss, (bool, np.bool_)):
            raise ValueError(f"research_on_loss must be a bool, got {self.research_on_loss!r}")
        if not _is_int(self.num_robots) or self.num_robots < 1:
            raise ValueError(f"num_robots must be an integer >= 1, got {self.num_robots!r}")
        min_features = 2 if self.mode in ("hog", "hs") else 1
        if not _is_int(self.num_features) or self.num_features < min_features:
            raise ValueError(
                f"num_features must be an integer >= {min_features} in mode {self.mode!r}, "
                f"got {self.num_features!r}"
            )
        if not _is_int(self.single_robot) or not 0 <= self.single_robot < self.num_robots:
            raise ValueError(
                f"single_robot must be an integer in [0, {self.num_robots}), "
                f"got {self.single_robot!r}"
            )

    def initial_feature_weights(self) -> FloatArray:
        """Initial ``lambda_j`` of one robot, shape (K,), as the mode fixes it."""
        weights = np.full(self.num_features, float(self.initial_feature_weight))
        if self.mode == "hog":
            weights[:] = 0.0
            weights[FEATURE_HOG] = self.initial_feature_weight
        elif self.mode == "hs":
            weights[:] = 0.0
            weights[FEATURE_HS] = self.initial_feature_weight
        return weights

    def allowed_in_omega(self) -> npt.NDArray[np.bool_]:
        """Which robots the mode lets into Omega, shape (J,)."""
        if self.mode == "single":
            allowed = np.zeros(self.num_robots, dtype=bool)
            allowed[self.single_robot] = True
            return allowed
        return np.ones(self.num_robots, dtype=bool)


@dataclass(frozen=True, eq=False)
class RobotMeasurement:
    """What one robot reports at one step.

    Attributes:
        boxes: Candidate boxes ``(x, y, w, h)`` in pixels, shape (N, 4), finite, w, h >= 0.
        feature_scores: ``d_{j,k}`` per candidate, shape (N, K), finite, in [-1, 1].
        ground_xy: Ground point per candidate in world metres, shape (N, 2); a non-finite
            row means "not on the ground" and the candidate takes no part in association.
        tracked_index: Which box is the robot's own KCF tracker box, None if not tracking.
        tracking_confidence: ``T_j`` (normalised KCF peak, 0 when not tracking), finite, >= 0.
    """

    boxes: FloatArray
    feature_scores: FloatArray
    ground_xy: FloatArray
    tracked_index: int | None = None
    tracking_confidence: float = 0.0

    def __post_init__(self) -> None:
        boxes = _readonly(self.boxes)
        scores = _readonly(self.feature_scores)
        ground = _readonly(self.ground_xy)
        if boxes.ndim != 2 or boxes.shape[1] != 4:
            raise ValueError(f"boxes must have shape (N, 4), got shape {boxes.shape}")
        n = boxes.shape[0]
        if not np.isfinite(boxes).all() or (boxes[:, 2:] < 0.0).any():
            raise ValueError(f"boxes must be finite with w, h >= 0, got {boxes!r}")
        if scores.ndim != 2 or scores.shape[0] != n or scores.shape[1] < 1:
            raise ValueError(f"feature_scores must have shape ({n}, K>=1), got {scores.shape}")
        if not (np.abs(scores) <= 1.0).all():  # (NaN and inf fail too)
            raise ValueError(f"feature_scores must be finite and in [-1, 1], got {scores!r}")
        if ground.shape != (n, 2):
            raise ValueError(f"ground_xy must have shape ({n}, 2), got shape {ground.shape}")
        if self.tracked_index is not None and (
            not _is_int(self.tracked_index) or not 0 <= self.tracked_index < n
        ):
            raise ValueError(
                f"tracked_index must be None or an integer in [0, {n}), got {self.tracked_index!r}"
            )
        confidence = self.tracking_confidence
        if not _is_real(confidence) or not (math.isfinite(confidence) and confidence >= 0.0):
            raise ValueError(
                f"tracking_confidence must be a finite number >= 0, got {confidence!r}"
            )
        object.__setattr__(self, "boxes", boxes)
        object.__setattr__(self, "feature_scores", scores)
        object.__setattr__(self, "ground_xy", ground)
        if self.tracked_index is not None:
            object.__setattr__(self, "tracked_index", int(self.tracked_index))
        object.__setattr__(self, "tracking_confidence", float(confidence))

    @classmethod
    def _unchecked(
        cls,
        boxes: FloatArray,
        feature_scores: FloatArray,
        ground_xy: FloatArray,
        tracked_index: int | None,
        tracking_confidence: float,
    ) -> RobotMeasurement:
        """A measurement of arrays that already meet every rule of the class (float64,
        shapes, ranges; ``tracked_index`` an int or None, ``tracking_confidence`` a float),
        as the env's perception makes them, without the checks and copies of
        ``__post_init__``: they cost more than the fusion step's arithmetic. The arrays
        are kept as read-only views; the caller must not change them afterwards."""
        self = object.__new__(cls)
        for name, array in (
            ("boxes", boxes),
            ("feature_scores", feature_scores),
            ("ground_xy", ground_xy),
        ):
            view = array.view()
            view.setflags(write=False)
            object.__setattr__(self, name, view)
        object.__setattr__(self, "tracked_index", tracked_index)
        object.__setattr__(self, "tracking_confidence", tracking_confidence)
        return self

    @classmethod
    def empty(cls, num_features: int = 2) -> RobotMeasurement:
        """A robot that sees no candidate (and does not track)."""
        return cls(np.zeros((0, 4)), np.zeros((0, num_features)), np.zeros((0, 2)))

    @property
    def num_candidates(self) -> int:
        """Number of candidates N."""
        return int(self.boxes.shape[0])

    @property
    def num_features(self) -> int:
        """Number of features K."""
        return int(self.feature_scores.shape[1])


@dataclass(frozen=True, eq=False)
class FusionOutput:
    """Result of one :meth:`TeamFusion.step` (arrays are read-only).

    Attributes:
        flag: Algorithm 1's flag after the step: 0 searching, 1 tracking.
        decision: Whether the team decided on a target region this step.
        V: Team vote of the target region (eq. 2); 0 without a decision.
        target_region: Index of z* in the region arrays, -1 without a decision.
        estimate_xy: Shared target estimate (2,) in world metres, None without a decision.
        omega: Per robot, whether it is in Omega after the step.
        voting_weights: ``w_j`` after the step, (J,), finite, >= 0.
        feature_weights: ``lambda_{j,k}`` after the step, (J, K), finite, >= 0.
        fused_scores: ``d_j(z*)`` (eq. 1) as used for the decision, (J,); 0 where robot j
            has no candidate in z* or there is no decision.
        vote_terms: Each robot's term ``w_j d_j(z*)`` of the team vote V of the decision
            (eq. 2), (J,): they sum to V (up to rounding); 0 for a robot that does not vote
            for z* and without a decision.
        region_centres: World regions' centres (M, 2).
        region_votes: ``V(z)`` of every region (M,) under the step's Omega and weights.
        region_members: (M, J) candidate index of robot j in region m, -1 if none.
        target_box_index: Per robot, its candidate index in z* (-1 if none), (J,).
        start_tracking: Per robot, whether its tracker must (re)start on that box.
    """

    flag: int
    decision: bool
    V: float
    target_region: int
    estimate_xy: FloatArray | None
    omega: tuple[bool, ...]
    voting_weights: FloatArray
    feature_weights: FloatArray
    fused_scores: FloatArray
    vote_terms: FloatArray
    region_centres: FloatArray
    region_votes: FloatArray
    region_members: IntArray
    target_box_index: IntArray
    start_tracking: tuple[bool, ...]

    @property
    def tracking(self) -> tuple[bool, ...]:
        """Per robot, whether it tracks the target (in Omega while flag = 1)."""
        return tuple(bool(o and self.flag == 1) for o in self.omega)


class TeamFusion:
    """Algorithm 1: the two-level adaptive fusion of a team of robots.

    Args:
        config: Settings; the defaults of :class:`FusionConfig` if None.
    """

    def __init__(self, config: FusionConfig | None = None) -> None:
        self._config = config if config is not None else FusionConfig()
        self._allowed = self._config.allowed_in_omega()
        self._initial_lambda = self._config.initial_feature_weights()
        # every robot's initial lambda, (J, K), and the all-zero / all-False defaults of
        # an output (shared: outputs are read-only)
        self._initial_lambdas = _frozen(
            np.repeat(self._initial_lambda[None, :], self._config.num_robots, axis=0)
        )
        self._zeros = _frozen(np.zeros(self._config.num_robots))
        self._no_box = _frozen(np.full(self._config.num_robots, -1, dtype=np.int64))
        self._no_start = (False,) * self._config.num_robots
        self.reset()

    @property
    def config(self) -> FusionConfig:
        """The settings."""
        return self._config

    @property
    def flag(self) -> int:
        """0 searching, 1 tracking."""
        return self._flag

    @property
    def omega(self) -> tuple[bool, ...]:
        """Per robot, whether it is in Omega."""
        return tuple(bool(o) for o in self._omega)

    @property
    def voting_weights(self) -> FloatArray:
        """Copy of ``w_j``, (J,)."""
        return self._w.copy()

    @property
    def feature_weights(self) -> FloatArray:
        """Copy of ``lambda_{j,k}``, (J, K)."""
        return self._lam.copy()

    @property
    def estimate_xy(self) -> FloatArray | None:
        """Copy of the shared estimate, None if the team has no target."""
        return None if self._estimate is None else self._estimate.copy()

    def reset(self) -> None:
        """Back to Algorithm 1's initial state (lines 1-2): flag 0, initial weights."""
        cfg = self._config
        self._flag = 0
        self._omega = np.zeros(cfg.num_robots, dtype=bool)
        self._w = np.full(cfg.num_robots, float(cfg.initial_voting_weight))
        self._lam = self._initial_lambdas.copy()
        self._estimate: FloatArray | None = None

    def _reinitialise(self, robots: npt.NDArray[np.bool_]) -> None:
        self._w[robots] = self._config.initial_voting_weight
        self._lam[robots] = self._initial_lambda

    def _check(self, measurements: Sequence[RobotMeasurement]) -> list[RobotMeasurement]:
        cfg = self._config
        items = list(measurements)
        if len(items) != cfg.num_robots:
            raise ValueError(
                f"measurements must hold one RobotMeasurement per robot ({cfg.num_robots}), "
                f"got {len(items)}"
            )
        for j, m in enumerate(items):
            if not isinstance(m, RobotMeasurement):
                raise ValueError(f"measurements[{j}] must be a RobotMeasurement, got {m!r}")
            if m.num_features != cfg.num_features:
                raise ValueError(
                    f"measurements[{j}].feature_scores must have {cfg.num_features} "
                    f"columns, got {m.num_features}"
                )
        return items

    @staticmethod
    def _region_scores(
        batch: _Candidates,
        regions: Association,
        lam: FloatArray,
        candidate_scores: FloatArray | None = None,
    ) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
        # d_j(z) of every region and robot (eq. 1), 0 where robot j has no candidate in z.
        # ``candidate_scores``: ``batch.fused(lam)``, when the caller has it.
        flat = batch.fused(lam) if candidate_scores is None else candidate_scores
        members = regions.members
        present = members >= 0
        # one gather from all robots' candidate scores (flat ends with the 0 of "none")
        return flat[np.where(present, members + batch.offsets, len(flat) - 1)], present

    def _estimate_from(
        self,
        items: list[RobotMeasurement],
        regions: Association,
        region: int,
        robots: npt.NDArray[np.bool_],
    ) -> FloatArray:
        indices = np.flatnonzero(robots)
        points = np.stack([items[j].ground_xy[regions.members[region, j]] for j in indices])
        weights = self._w[indices]
        if weights.sum() <= 0.0:
            weights = np.ones_like(weights)
        return (weights[:, None] * points).sum(axis=0) / weights.sum()

    def step(self, measurements: Sequence[RobotMeasurement]) -> FusionOutput:
        """Run one time step of Algorithm 1.

        Args:
            measurements: One :class:`RobotMeasurement` per robot, in robot order.

        Returns:
            The team decision, weights and per-region results.

        Raises:
            ValueError: If the measurements do not match the configuration.
        """
        items = self._check(measurements)
        batch = _Candidates(items)
        candidate_scores = batch.fused(self._lam)
        priorities = []
        for m, start in zip(items, batch.offsets.tolist(), strict=True):
            priority = candidate_scores[start : start + m.num_candidates].copy()
            if m.tracked_index is not None:
                priority[m.tracked_index] = np.inf
            priorities.append(priority)
        regions = associate(
            [m.ground_xy for m in items], self._config.association_radius_m, priorities
        )
        if self._flag == 0:
            return self._search(items, batch, regions)
        out = self._track(items, batch, regions, candidate_scores)
        if not out.decision and self._config.research_on_loss:
            # The track failed (flag is back to 0): search the same frame at once instead
            # of leaving it without a decision until the next one.
            return self._search(items, batch, regions)
        return out

    def _output(
        self,
        regions: Association,
        region_votes: FloatArray,
        region: int = -1,
        vote: float = 0.0,
        fused: FloatArray | None = None,
        start: npt.NDArray[np.bool_] | None = None,
        terms: FloatArray | None = None,
    ) -> FusionOutput:
        # (``region_votes``, ``fused``, ``start`` and ``terms`` are arrays this step has
        # just made: frozen as they are; the state arrays are copied)
        return FusionOutput(
            flag=self._flag,
            decision=region >= 0,
            V=float(vote),
            target_region=int(region),
            estimate_xy=None if self._estimate is None else _readonly(self._estimate),
            omega=tuple(self._omega.tolist()),
            voting_weights=_readonly(self._w),
            feature_weights=_readonly(self._lam),
            fused_scores=self._zeros if fused is None else _frozen(fused),
            vote_terms=self._zeros if terms is None else _frozen(terms),
            region_centres=regions.centres,  # (read-only already, as associate returns it)
            region_votes=_frozen(region_votes),
            region_members=regions.members,  # (read-only int64 already)
            target_box_index=(
                _frozen(regions.members[region].copy()) if region >= 0 else self._no_box
            ),
            start_tracking=self._no_start if start is None else tuple(start.tolist()),
        )

    def _search(
        self, items: list[RobotMeasurement], batch: _Candidates, regions: Association
    ) -> FusionOutput:
        # Algorithm 1, lines 4-15.
        cfg = self._config
        self.reset()
        sees = np.array(
            [
                any(math.isfinite(x) and math.isfinite(y) for x, y in m.ground_xy.tolist())
                for m in items
            ]
        )
        omega = self._allowed & sees
        self._omega = omega.copy()
        scores, present = self._region_scores(batch, regions, self._lam)
        voters = present & omega[None, :]
        votes = np.atleast_1d(_team_vote(scores, self._w[None, :] * voters))
        eligible = np.flatnonzero(voters.any(axis=1))
        if eligible.size == 0:
            return self._output(regions, votes)
        best = int(eligible[np.argmax(votes[eligible])])
        if votes[best] < cfg.sigma:
            return self._output(regions, votes)
        trackers = omega & present[best] & (scores[best] >= 0.0)
        if not trackers.any():
            return self._output(regions, votes)
        self._flag = 1
        self._omega = trackers
        self._estimate = self._estimate_from(items, regions, best, trackers)
        terms = self._w * voters[best] * scores[best]
        return self._output(
            regions,
            votes,
            best,
            votes[best],
            scores[best] * present[best],
            trackers,
            terms,
        )

    def _track(
        self,
        items: list[RobotMeasurement],
        batch: _Candidates,
        regions: Association,
        candidate_scores: FloatArray,
    ) -> FusionOutput:
        # ``candidate_scores``: every candidate's d_j under the weights at the start of the
        # step (what the association's priorities were made of), as ``batch.fused`` gives.
        # Algorithm 1, lines 16-34.
        cfg = self._config
        omega = self._omega.copy()
        if self._estimate is None:  # flag 1 always has an estimate; guard the invariant
            raise RuntimeError("TeamFusion is tracking without an estimate")
        centres = regions.centres
        distance = np.hypot(*(centres - self._estimate[None, :]).T)
        inside = np.flatnonzero(distance <= cfg.gate_radius_m)
        scores, present = self._region_scores(batch, regions, self._lam, candidate_scores)
        if inside.size == 0:
            votes = np.atleast_1d(_team_vote(scores, self._w[None, :] * (present & omega)))
            self.reset()
            return self._output(regions, votes)
        # The tracked region: of the regions inside the gate, the one that holds the most
        # tracked boxes of Omega robots (the trackers follow the target), then the one they
        # vote for most, then the nearest to the previous estimate. The nearest region
        # alone can be a stray candidate of one robot next to the target's true region.
        prior_votes = np.atleast_1d(_team_vote(scores, self._w[None, :] * (present & omega)))
        tracked = np.zeros(len(centres), dtype=np.int64)
        for j in np.flatnonzero(omega):
            if items[j].tracked_index is not None:
                tracked += regions.members[:, j] == items[j].tracked_index
        order = np.lexsort((distance[inside], -prior_votes[inside], -tracked[inside]))
        region = int(inside[order[0]])
        members = regions.members[region]

        # eqs. (11) and (15) for the robots of Omega, as one batch each (element-wise, so
        # each robot gets what its own call would give)
        voters = np.flatnonzero(omega).tolist()
        if voters and cfg.mode in ("adaptive", "hog", "hs"):
            confidences = np.array([items[j].tracking_confidence for j in voters])
            self._w[voters] = _log_odds_weight(confidences, MAX_CONFIDENCE)
        seen = [j for j in voters if members[j] >= 0]
        if seen and cfg.mode in ("adaptive", "single"):
            feature_scores = np.array([items[j].feature_scores[members[j]] for j in seen])
            fused_before = candidate_scores[batch.offsets[seen] + members[seen]]
            self._lam[seen] = _update_finite_feature_weights(
                feature_scores, fused_before, self._lam[seen]
            )

        scores, present = self._region_scores(batch, regions, self._lam)
        votes = np.atleast_1d(_team_vote(scores, self._w[None, :] * (present & omega)))
        vote = float(votes[region])
        if vote < cfg.sigma:
            self.reset()
            return self._output(regions, votes)

        here = present[region]
        terms = self._w * (here & omega) * scores[region]  # (before the leavers' reset)
        stay = omega & here & (scores[region] >= 0.0)
        self._reinitialise(omega & ~stay)
        initial_scores, _ = self._region_scores(batch, regions, self._initial_lambdas)
        joiners = ~omega & self._allowed & here & (initial_scores[region] >= 0.0)
        new_omega = stay | joiners
        if not new_omega.any():
            self.reset()
            return self._output(regions, votes)
        fused = np.where(joiners, initial_scores[region], scores[region]) * here
        restart = joiners.copy()
        for j in np.flatnonzero(stay):
            restart[j] = items[j].tracked_index != int(members[j])
        self._omega = new_omega
        self._estimate = self._estimate_from(items, regions, region, new_omega)
        return self._output(regions, votes, region, vote, fused, restart, terms)
