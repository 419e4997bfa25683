"""The paper's experiment replayed (Section IV, Fig. 4): who votes when."""

import numpy as np
import pytest

from agents.evaluate import evaluate


@pytest.fixture(scope="module")
def trace(tmp_path_factory):
    path = tmp_path_factory.mktemp("paper") / "trace.json"
    evaluate("scripted", "paper", episodes=1, seed=0, trace_path=str(path))
    import json

    return json.loads(path.read_text())


def _frames(weights, first, last):
    """Effective voting weights of frames first..last (1-based, inclusive)."""
    return np.asarray(weights[first - 1 : last])


def test_robot_3_votes_only_once_it_sees_the_target(trace):
    w = trace["voting_weights"]["robot_2"]
    assert np.all(_frames(w, 1, 18) == 0.0)
    assert np.mean(_frames(w, 25, 40) > 0) >= 0.9


def test_robot_2_drops_out_while_blocked_and_votes_again(trace):
    w = trace["voting_weights"]["robot_1"]
    assert np.mean(_frames(w, 1, 25) > 0) >= 0.9
    assert np.mean(_frames(w, 42, 58) == 0) >= 0.9
    assert np.mean(_frames(w, 64, 100) > 0) >= 0.9


def test_robot_1_votes_throughout(trace):
    w = trace["voting_weights"]["robot_0"]
    assert np.mean(np.asarray(w) > 0) >= 0.9
    assert np.mean(trace["decision_on_target"]) >= 0.9
