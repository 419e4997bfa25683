"""Every reward mode on small fabricated inputs, against values worked out by hand.

The numbers are binary fractions where possible, so most checks are exact.
"""

import numpy as np
import pytest

from envs.config import REWARD_MODES
from envs.rewards import REWARDS, RewardInputs, rewards


def inputs(**changes):
    base = dict(
        visible_fractions=np.array([0.5, 0.25, 0.0]),
        collided=np.array([False, True, False]),  # robot 1 was blocked
        decision=True,
        on_target=True,
        V=1.5,
        vote_terms=np.array([0.75, 0.75, 0.0]),  # (sum to V)
        collision_penalty=0.125,
        false_lock_penalty=0.5,
    )
    base.update(changes)
    return RewardInputs(**base)


def test_every_mode_has_its_function():
    assert tuple(REWARDS) == REWARD_MODES


def test_visibility_mode():
    # mean visible fraction (0.5 + 0.25 + 0) / 3 = 0.25, minus 0.125 for one collision
    components, own = rewards("visibility", inputs())
    assert own.tolist() == [0.125, 0.125, 0.125]
    assert components["visibility"] == 0.25 and components["total"] == 0.125
    assert components["collisions"] == 1.0 and components["collision_penalty"] == -0.125
    # the fusion plays no part: a false lock changes nothing
    _, own = rewards("visibility", inputs(on_target=False))
    assert own.tolist() == [0.125, 0.125, 0.125]


def test_confidence_mode_on_the_target():
    # V / 3 = 1.5 / 3 = 0.5 (inside [0, 1]), no lock penalty, minus 0.125: 0.375 each
    components, own = rewards("confidence", inputs())
    assert own.tolist() == [0.375, 0.375, 0.375]
    assert components["confidence"] == 0.5 and components["total"] == 0.375
    assert components["false_lock"] == 0.0 and components["false_lock_penalty"] == 0.0


def test_confidence_mode_clips_v_over_3():
    # V = 4.5: V / 3 = 1.5 is clipped to 1; V = -0.6: -0.2 is clipped to 0 (no collision)
    _, own = rewards("confidence", inputs(V=4.5, collided=np.zeros(3, bool)))
    assert own.tolist() == [1.0, 1.0, 1.0]
    _, own = rewards("confidence", inputs(V=-0.6, collided=np.zeros(3, bool)))
    assert own.tolist() == [0.0, 0.0, 0.0]


def test_confidence_mode_false_lock_and_no_decision():
    # decided off the target: confidence 0, minus the lock 0.5, minus 0.125 = -0.625
    components, own = rewards("confidence", inputs(on_target=False, V=2.4))
    assert own.tolist() == [-0.625, -0.625, -0.625]
    assert components["confidence"] == 0.0 and components["false_lock"] == 1.0
    assert components["false_lock_penalty"] == -0.5
    # no decision at all is no false lock: only the collision's -0.125
    components, own = rewards("confidence", inputs(decision=False, on_target=False, V=0.0))
    assert own.tolist() == [-0.125, -0.125, -0.125] and components["false_lock"] == 0.0


def test_contribution_mode_on_the_target():
    # own vote terms / 3: [0.25, 0.25, 0]; robot 1 blocked: -0.125 -> [0.25, 0.125, 0]
    components, own = rewards("contribution", inputs())
    assert own.tolist() == [0.25, 0.125, 0.0]
    assert components["total"] == 0.375  # the robots' sum
    assert components["contribution"] == 0.5  # V / 3, the sum of the own terms


def test_contribution_mode_is_not_clipped():
    # V = 4.5 from terms [1.5, 1.5, 1.5]: each robot 0.5, total 1.5 (confidence clips to 1)
    x = inputs(V=4.5, vote_terms=np.array([1.5, 1.5, 1.5]), collided=np.zeros(3, bool))
    components, own = rewards("contribution", x)
    assert own.tolist() == [0.5, 0.5, 0.5]
    assert components["total"] == 1.5 and components["confidence"] == 1.0


def test_contribution_mode_false_lock_is_shared_by_thirds():
    # off the target: no own terms; each robot -0.5 / 3 = -1/6, robot 1 also -0.125;
    # the team's total is the whole lock and the collision: -0.625
    components, own = rewards("contribution", inputs(on_target=False, V=2.4))
    np.testing.assert_allclose(own, [-1 / 6, -1 / 6 - 0.125, -1 / 6], rtol=0, atol=1e-15)
    assert components["total"] == pytest.approx(-0.625, abs=1e-15)
    assert components["contribution"] == 0.0 and components["false_lock_penalty"] == -0.5


def test_clearance_shaping_in_every_mode():
    # gaps [0.25, 0.75, 0.375] at margin 0.5: closeness max(0, 1 - gap / 0.5) = [0.5, 0,
    # 0.25]; times 0.25: own terms [0.125, 0, 0.0625], sum 0.1875
    gaps = np.array([0.25, 0.75, 0.375])
    x = inputs(clearance_penalty=0.25, clearance_margin_m=0.5, gaps=gaps)
    components, own = rewards("contribution", x)
    assert own.tolist() == [0.125, 0.125, -0.0625]  # [0.25, 0.125, 0] minus own terms
    assert components["clearance_penalty"] == -0.1875 and components["total"] == 0.1875
    _, own = rewards("confidence", x)  # 0.375 minus the robots' sum
    assert own.tolist() == [0.1875] * 3
    _, own = rewards("visibility", x)  # 0.125 minus the sum
    assert own.tolist() == [-0.0625] * 3
    # off: the gaps play no part, and without them nothing is subtracted either
    for mode in REWARD_MODES:
        c_on, own_on = rewards(mode, inputs(clearance_margin_m=0.5, gaps=gaps))
        c_off, own_off = rewards(mode, inputs())
        assert c_on == c_off and own_on.tolist() == own_off.tolist()
        assert c_off["clearance_penalty"] == 0.0


def test_unknown_mode_names_the_allowed_ones():
    with pytest.raises(ValueError) as err:
        rewards("speed", inputs())
    message = str(err.value)
    assert "'speed'" in message and all(m in message for m in REWARD_MODES)
