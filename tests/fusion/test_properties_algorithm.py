"""Property tests of Algorithm 1 (``fusion.algorithm.TeamFusion``) with hypothesis.

``tests/fusion/test_algorithm.py`` checks hand-computed transitions and one seeded random
sequence; ``tests/fusion/test_equations.py`` has the hypothesis tests of the equations. Here
hypothesis drives the whole state machine with arbitrary (valid) measurement sequences:

- invariants after every step, in every mode: weights finite, non-negative and bounded by
  the eq.-(11)/(15) caps; Omega a J-tuple of bools holding only robots the mode allows,
  each with a candidate of its own in the decided region and a non-negative fused score;
  flag, decision, V, estimate and tracker starts consistent with each other; a tracking
  step stays within the gate of the previous estimate;
- V is non-decreasing in each robot's feature scores in a searching step (every mode) and
  in a tracking step of the modes whose feature weights are fixed; V moves with the sign of
  a robot's fused score when its tracking confidence rises.

(In ``adaptive`` and ``single`` tracking steps V is *not* monotone in the raw feature
scores: eq. (15) re-weights the features from the scores themselves, e.g. a robot with
scores (-0.45, 0.46) gets lambda_hs = feature_weight(20) from the tiny fused score and
votes more than with (-0.44, 0.77). That is the paper's rule, so it is not asserted.)
"""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fusion import (
    MAX_CONFIDENCE,
    MAX_FEATURE_RATIO,
    MODES,
    FusionConfig,
    RobotMeasurement,
    TeamFusion,
    feature_weight,
    fuse_features,
    update_feature_weights,
    voting_weight,
)

J = 3
TARGET = np.array([1.0, 1.0])
W_MAX = float(voting_weight(MAX_CONFIDENCE))
LAMBDA_MAX = float(feature_weight(MAX_FEATURE_RATIO))
BOX = [10.0, 20.0, 8.0, 6.0]

score = st.floats(-1.0, 1.0, allow_nan=False)
scores2 = st.tuples(score, score)
likely2 = st.tuples(st.floats(0.1, 1.0), st.floats(-0.2, 1.0))


@st.composite
def measurement(draw, centre=TARGET, tracking=False):
    """One robot's report: 0-4 candidates, most near ``centre`` (the team's current estimate),
    a few far away or off the ground; a robot that tracks usually reports its tracked box."""
    n = draw(st.integers(1 if tracking else 0, 4))
    points = []
    for _ in range(n):
        kind = draw(st.sampled_from(["near", "near", "near", "wide", "far", "off_ground"]))
        if kind == "off_ground":
            points.append([math.nan, math.nan])
        elif kind == "far":
            points.append([draw(st.floats(-50, 50)), draw(st.floats(-50, 50))])
        else:
            spread = 0.4 if kind == "near" else 2.0
            offset = [draw(st.floats(-spread, spread)), draw(st.floats(-spread, spread))]
            points.append(np.asarray(centre) + offset)
    # Candidates near the estimate lean towards "target", as the real target's would.
    feature_scores = [list(draw(scores2 | likely2)) for _ in range(n)]
    tracked = None
    if n and draw(st.floats(0, 1)) < (0.85 if tracking else 0.15):
        tracked = draw(st.integers(0, n - 1))
    confidence = 0.0
    if tracked is not None:
        confidence = draw(st.floats(0.0, 1.0) | st.floats(0.0, 1e6))
    return RobotMeasurement(
        np.tile(BOX, (n, 1)),
        np.array(feature_scores, dtype=float).reshape(n, 2),
        np.array(points, dtype=float).reshape(n, 2),
        tracked,
        confidence,
    )


configs = st.builds(
    FusionConfig,
    mode=st.sampled_from(MODES),
    sigma=st.sampled_from([0.0, 0.05, 0.2]) | st.floats(0.0, 1.5),
    association_radius_m=st.floats(0.05, 2.0),
    gate_radius_m=st.floats(0.1, 3.0),
    single_robot=st.integers(0, J - 1),
)


def one_candidate(scores, tracked=False, confidence=0.0):
    """A robot with one candidate on the target (every robot's candidate is one region)."""
    return RobotMeasurement(
        np.array([BOX]),
        np.array([scores], dtype=float),
        TARGET[None, :].copy(),
        0 if tracked else None,
        confidence,
    )


def raised(scores, increase):
    return tuple(min(1.0, s + d) for s, d in zip(scores, increase, strict=True))


@settings(max_examples=80, deadline=None)
@given(config=configs, length=st.integers(1, 15), data=st.data())
def test_invariants_hold_for_any_measurement_sequence(config, length, data):
    fusion = TeamFusion(config)
    allowed = config.allowed_in_omega()
    previous = None
    for _ in range(length):
        # Measurements follow the team (candidates near its estimate, trackers reporting
        # their boxes) so that long tracking phases are explored, not only searching.
        centre = TARGET if fusion.estimate_xy is None else fusion.estimate_xy
        tracking = [fusion.flag == 1 and o for o in fusion.omega]
        items = [data.draw(measurement(centre, tracking[j])) for j in range(J)]
        out = fusion.step(items)
        w, lam = np.asarray(out.voting_weights), np.asarray(out.feature_weights)
        assert w.shape == (J,) and lam.shape == (J, 2)
        assert np.isfinite(w).all() and (w >= 0).all() and (w <= W_MAX + 1e-12).all()
        assert np.isfinite(lam).all() and (lam >= 0).all() and (lam <= LAMBDA_MAX + 1e-12).all()
        if config.mode == "hog":
            assert (lam[:, 1] == 0).all()
        if config.mode == "hs":
            assert (lam[:, 0] == 0).all()
        if config.mode == "fixed":
            assert (w == config.initial_voting_weight).all()
            assert (lam == config.initial_feature_weight).all()
        # Omega: one bool per robot, only robots the mode allows.
        assert isinstance(out.omega, tuple) and len(out.omega) == J
        assert all(isinstance(o, bool) for o in out.omega)
        omega = np.array(out.omega)
        assert not (omega & ~allowed).any()
        assert out.omega == fusion.omega
        # Flag, decision, V and estimate agree.
        assert out.flag in (0, 1) and out.flag == int(out.decision)
        assert np.isfinite(out.V) and np.isfinite(out.region_votes).all()
        assert out.decision == (out.target_region >= 0) == (out.estimate_xy is not None)
        starts = np.array(out.start_tracking)
        assert not (starts & ~np.array(out.tracking)).any()
        if out.decision:
            assert out.V >= config.sigma
            assert omega.any()
            assert 0 <= out.target_region < len(out.region_centres)
            points = []
            for j in np.flatnonzero(omega):
                # Every robot in Omega has its own candidate in z* with d_j(z*) >= 0.
                index = int(out.target_box_index[j])
                assert 0 <= index < items[j].num_candidates
                assert out.region_members[out.target_region, j] == index
                assert out.fused_scores[j] >= 0.0
                points.append(items[j].ground_xy[index])
            points = np.array(points)
            assert np.isfinite(out.estimate_xy).all()
            assert (out.estimate_xy >= points.min(axis=0) - 1e-9).all()
            assert (out.estimate_xy <= points.max(axis=0) + 1e-9).all()
            if previous is not None and previous.decision:
                centre = out.region_centres[out.target_region]
                gap = np.hypot(*(centre - previous.estimate_xy))
                assert gap <= config.gate_radius_m + 1e-9
        else:
            assert out.V == 0.0
            assert (np.asarray(out.fused_scores) == 0).all()
            assert (np.asarray(out.target_box_index) == -1).all()
            assert not starts.any()
            # Without a decision Omega holds robots that saw a candidate on the ground.
            for j in np.flatnonzero(omega):
                assert np.isfinite(items[j].ground_xy).all(axis=1).any()
        previous = out


@settings(max_examples=100, deadline=None)
@given(
    config=configs,
    team=st.lists(st.none() | scores2, min_size=J, max_size=J),
    robot=st.integers(0, J - 1),
    increase=st.tuples(st.floats(0, 2), st.floats(0, 2)),
)
def test_search_vote_is_non_decreasing_in_each_robot_score(config, team, robot, increase):
    base = team[robot] if team[robot] is not None else (-1.0, -1.0)
    higher = list(team)
    higher[robot] = raised(base, increase)
    lower = list(team)
    lower[robot] = base
    votes = []
    for scores in (lower, higher):
        fusion = TeamFusion(config)
        items = [one_candidate(s) if s is not None else RobotMeasurement.empty() for s in scores]
        votes.append(fusion.step(items).V)
    assert votes[1] >= votes[0] - 1e-12


@settings(max_examples=100, deadline=None)
@given(
    mode=st.sampled_from(["fixed", "hog", "hs"]),
    sigma=st.floats(0.0, 0.5),
    first=st.lists(likely2, min_size=J, max_size=J),
    second=st.lists(scores2, min_size=J, max_size=J),
    confidences=st.lists(st.floats(0.0, 1.0), min_size=J, max_size=J),
    robot=st.integers(0, J - 1),
    increase=st.tuples(st.floats(0, 2), st.floats(0, 2)),
)
def test_tracking_vote_is_non_decreasing_in_each_robot_score_with_fixed_lambda(
    mode, sigma, first, second, confidences, robot, increase
):
    votes = []
    for raise_it in (False, True):
        fusion = TeamFusion(FusionConfig(mode=mode, sigma=sigma))
        decided = fusion.step([one_candidate(s) for s in first])
        if not decided.decision:
            return
        now = list(second)
        if raise_it:
            now[robot] = raised(now[robot], increase)
        out = fusion.step(
            [
                one_candidate(now[j], decided.omega[j], confidences[j] if decided.omega[j] else 0.0)
                for j in range(J)
            ]
        )
        votes.append(out.V)
    assert votes[1] >= votes[0] - 1e-12


@settings(max_examples=100, deadline=None)
@given(
    mode=st.sampled_from(["adaptive", "hog", "hs"]),
    first=st.lists(likely2, min_size=J, max_size=J),
    second=st.lists(scores2, min_size=J, max_size=J),
    confidences=st.lists(st.floats(0.0, 1.0), min_size=J, max_size=J),
    robot=st.integers(0, J - 1),
    increase=st.floats(0.0, 1.0),
)
def test_tracking_vote_follows_the_sign_of_a_robot_score_as_its_confidence_rises(
    mode, first, second, confidences, robot, increase
):
    votes, lam_before, omega = [], None, None
    for raise_it in (False, True):
        fusion = TeamFusion(FusionConfig(mode=mode, sigma=0.0))
        decided = fusion.step([one_candidate(s) for s in first])
        if not decided.decision or not decided.omega[robot]:
            return
        lam_before, omega = np.asarray(decided.feature_weights[robot]), decided.omega
        conf = list(confidences)
        if raise_it:
            conf[robot] += increase
        out = fusion.step(
            [one_candidate(second[j], omega[j], conf[j] if omega[j] else 0.0) for j in range(J)]
        )
        votes.append(out.V)
    # The robot's fused score in this step, with eq. (15)'s update where the mode adapts.
    s = np.array(second[robot])
    lam = lam_before
    if mode == "adaptive":
        lam = update_feature_weights(s, fuse_features(s, lam_before), lam_before)
    d = float(fuse_features(s, lam))
    if d >= 0:
        assert votes[1] >= votes[0] - 1e-12
    else:
        assert votes[1] <= votes[0] + 1e-12
