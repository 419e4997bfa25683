"""agents.metrics against hand-computed values."""

import math

import numpy as np
import pytest

from agents.metrics import (
    METRIC_KEYS,
    MIN_TARGET_PIXELS,
    SUCCESS_THRESHOLDS,
    EpisodeAccumulator,
    centre_error,
    iou,
    precision_at,
    success_auc,
    success_curve,
    summarise,
)

# ------------------------------------------------------------------------------ boxes


def test_iou_of_known_boxes():
    assert iou((0, 0, 10, 10), (0, 0, 10, 10)) == pytest.approx(1.0)
    # 5x5 overlap of two 10x10 boxes: 25 / (100 + 100 - 25).
    assert iou((0, 0, 10, 10), (5, 5, 10, 10)) == pytest.approx(1 / 7)
    # Contained: 5x5 inside 10x10.
    assert iou((0, 0, 10, 10), (2, 2, 5, 5)) == pytest.approx(0.25)
    # Non-square, overlapping in x only partly: 4x6 overlap, areas 60 and 48.
    assert iou((0, 0, 10, 6), (6, 0, 8, 6)) == pytest.approx(24 / (60 + 48 - 24))


def test_iou_is_zero_for_disjoint_touching_missing_or_empty_boxes():
    assert iou((0, 0, 10, 10), (20, 20, 5, 5)) == 0.0
    assert iou((0, 0, 10, 10), (10, 0, 10, 10)) == 0.0  # shares an edge only
    assert iou(None, (0, 0, 10, 10)) == 0.0
    assert iou((0, 0, 10, 10), None) == 0.0
    assert iou((0, 0, 0, 10), (0, 0, 10, 10)) == 0.0


def test_iou_is_symmetric():
    a, b = (1.5, 2.0, 7.0, 3.0), (4.0, 0.5, 6.0, 9.0)
    assert iou(a, b) == pytest.approx(iou(b, a))


def test_centre_error():
    assert centre_error((0, 0, 10, 10), (3, 4, 10, 10)) == pytest.approx(5.0)
    # Centres (5, 5) and (6, 5): different sizes, centres 1 px apart.
    assert centre_error((0, 0, 10, 10), (4, 3, 4, 4)) == pytest.approx(1.0)
    assert centre_error(None, (0, 0, 1, 1)) == math.inf


def test_success_curve_is_strict_and_auc_hand_computed():
    # Thresholds 0, 0.05, ..., 1. IoU 1.0 beats 20 of them (all but 1.0); 0.52 beats
    # 0..0.5 (11); 0.27 beats 0..0.25 (6); 0 beats none: (20 + 11 + 6 + 0) / (4 * 21).
    assert success_auc([1.0, 0.52, 0.0, 0.27]) == pytest.approx(37 / 84)
    # Strictly greater: an IoU equal to a threshold does not pass it.
    curve = success_curve([0.5])
    assert SUCCESS_THRESHOLDS[10] == 0.5
    assert curve[9] == 1.0 and curve[10] == 0.0
    assert success_auc([1.0]) == pytest.approx(20 / 21)
    assert success_auc([0.0, 0.0]) == 0.0
    assert math.isnan(success_auc([]))


def test_precision_counts_missing_boxes_as_failures():
    # <= 20 px passes: 5 and 20 pass; 20.5, inf (no box) and nan fail.
    assert precision_at([5.0, 20.0, 20.5, math.inf, math.nan], 20) == pytest.approx(2 / 5)
    assert precision_at([30.0], 50) == 1.0
    assert math.isnan(precision_at([]))


# -------------------------------------------------------------------------- episodes
def _info(
    visible,
    target_box,
    pixels,
    pred_boxes,
    *,
    decision,
    on_target,
    V,
    estimate,
    target_xy=(0.0, 0.0),
    collided=(False, False, False),
    reward=0.0,
    omega=(False, False, False),
):
    """Three robots' infos of one step, in the env's layout (only the fields used)."""
    fusion = {
        "V": V,
        "decision": decision,
        "estimate_xy": estimate,
        "boxes": pred_boxes,
        "omega": omega,
    }
    return {
        f"robot_{j}": {
            "ground_truth": {
                "visible_fraction": visible[j],
                "target_box": target_box[j],
                "target_pixels": pixels[j],
                "target_xy": target_xy,
                "decision_on_target": on_target,
            },
            "fusion": fusion,
            "collided": collided[j],
            "reward_components": {"total": reward},
        }
        for j in range(3)
    }


def _four_steps():
    none3 = (None, None, None)
    return [
        # 1: nobody sees the target, no decision; robot_0 bumps into something.
        _info(
            (0, 0, 0),
            none3,
            (0, 0, 0),
            none3,
            decision=False,
            on_target=False,
            V=0.0,
            estimate=None,
            collided=(True, False, False),
            reward=-0.1,
        ),
        # 2: robot_0 sees it; the team locks onto something else (false lock).
        _info(
            (0.5, 0, 0),
            ((20, 20, 10, 10), None, None),
            (100, 0, 0),
            ((0, 0, 10, 10), None, None),
            decision=True,
            on_target=False,
            V=0.4,
            estimate=(1.0, 1.0),
            reward=-0.5,
        ),
        # 3: on target, estimate 0.5 m off; robot_0 box exact, robot_1 has none, robot_2's
        #    GT box is too small to be scored.
        _info(
            (1, 1, 0.1),
            ((0, 0, 10, 10), (5, 5, 10, 10), (0, 0, 2, 2)),
            (100, 100, 4),
            ((0, 0, 10, 10), None, (0, 0, 2, 2)),
            decision=True,
            on_target=True,
            V=1.0,
            estimate=(0.3, 0.4),
            reward=0.3,
            omega=(True, False, True),
        ),
        # 4: on target, estimate 1 m off; robot_1's box overlaps by 1/7, centres 7.07 px.
        _info(
            (0, 1, 0),
            (None, (0, 0, 10, 10), None),
            (0, 100, 0),
            (None, (5, 5, 10, 10), None),
            decision=True,
            on_target=True,
            V=0.6,
            estimate=(1.0, 0.0),
            target_xy=(1.0, 1.0),
            collided=(False, True, True),
            reward=0.1,
            omega=(False, True, False),
        ),
    ]


def _accumulate(steps, dt_s=0.1):
    acc = EpisodeAccumulator(dt_s)
    for infos in steps:
        acc.add(infos)
    return acc


def test_accumulator_on_a_four_step_episode():
    row = _accumulate(_four_steps()).metrics()
    assert set(row) == set(METRIC_KEYS)
    assert row["steps"] == 4
    assert row["team_accuracy"] == pytest.approx(2 / 3)  # steps 2-4 visible, 3 and 4 on
    assert row["false_lock_rate"] == pytest.approx(1 / 4)
    assert row["mean_confidence"] == pytest.approx((0 + 0.4 + 1.0 + 0.6) / 4)
    assert row["localization_error_m"] == pytest.approx((0.5 + 1.0) / 2)
    assert row["time_to_first_lock_s"] == pytest.approx(0.3)  # third step, dt 0.1 s
    assert row["lock_fraction"] == 1.0
    # Frames: (iou 0, 28.3 px), (1, 0 px), (0, no box), (1/7, 7.07 px); robot_2's 4-px box
    # in step 3 is below MIN_TARGET_PIXELS.
    assert MIN_TARGET_PIXELS > 4
    assert row["box_frames"] == 4
    assert row["success_auc"] == pytest.approx((0 + 20 + 0 + 3) / (4 * 21))
    assert row["precision_20px"] == pytest.approx(2 / 4)
    assert row["collisions"] == 3
    assert row["mean_reward"] == pytest.approx((-0.1 - 0.5 + 0.3 + 0.1) / 4)
    # On-target steps 3 and 4: Omega of 2 and 1 robots; outside it robot_1 in step 3 (sees
    # the target) and robots 0 and 2 in step 4 (do not).
    assert row["mean_omega_size"] == pytest.approx(1.5)
    assert row["unseen_outside_omega"] == pytest.approx(2 / 3)


def test_accumulator_without_any_lock_or_visible_target():
    none3 = (None, None, None)
    step = _info(
        (0, 0, 0), none3, (0, 0, 0), none3, decision=False, on_target=False, V=0.0, estimate=None
    )
    row = _accumulate([step, step]).metrics()
    assert row["steps"] == 2
    assert row["team_accuracy"] is None
    assert row["mean_omega_size"] is None and row["unseen_outside_omega"] is None
    assert row["localization_error_m"] is None
    assert row["time_to_first_lock_s"] is None
    assert row["lock_fraction"] == 0.0
    assert row["success_auc"] is None and row["precision_20px"] is None
    assert row["box_frames"] == 0
    assert row["false_lock_rate"] == 0.0


def test_summarise_pools_steps_not_episode_means():
    a = _accumulate(_four_steps()).totals()
    none3 = (None, None, None)
    empty = _info(
        (0, 0, 0), none3, (0, 0, 0), none3, decision=False, on_target=False, V=0.0, estimate=None
    )
    b = _accumulate([empty, empty]).totals()
    pooled = summarise([a, b])
    assert pooled["steps"] == 6
    assert pooled["team_accuracy"] == pytest.approx(2 / 3)  # b adds no visible steps
    assert pooled["false_lock_rate"] == pytest.approx(1 / 6)  # not (1/4 + 0) / 2
    assert pooled["mean_confidence"] == pytest.approx(2.0 / 6)
    assert pooled["time_to_first_lock_s"] == pytest.approx(0.3)  # over episodes that locked
    assert pooled["lock_fraction"] == 0.5
    assert pooled["collisions"] == 3
    assert pooled["box_frames"] == 4


def test_accumulator_rejects_bad_input():
    with pytest.raises(ValueError, match="dt_s"):
        EpisodeAccumulator(0.0)
    with pytest.raises(ValueError, match="infos"):
        EpisodeAccumulator(0.1).add({})
    with pytest.raises(ValueError, match="at least one"):
        summarise([])


def test_metrics_rows_are_plain_json_values():
    import json

    row = _accumulate(_four_steps()).metrics()
    text = json.dumps(row, allow_nan=False)
    assert json.loads(text)["steps"] == 4
    assert all(not isinstance(v, np.generic) for v in row.values())
