"""Tests of perception.target: the target's hue, its anchor and the spec models record."""

from __future__ import annotations

import colorsys

import cv2
import numpy as np
import pytest

from perception.target import DEFAULT_TARGET_RGB, TargetSpec, hue_anchor, target_hue


@pytest.mark.parametrize(
    ("rgb", "hue", "anchor"),
    [
        (DEFAULT_TARGET_RGB, 0.8, 0),  # (g - b) / (max - min) / 6 = 0.02 / 0.75 / 6 of 180
        ((0.1, 0.3, 0.85), 112.0, 112),  # 4 + (r - g) / (max - min) = 3.7333 of 6, x 30
        ((0.1, 0.7, 0.25), 67.5, 67),
        ((0.9, 0.8, 0.1), 26.25, 26),
        ((1.0, 0.0, 0.01), 179.7, 179),
    ],
)
def test_hue_and_anchor_by_hand(rgb, hue, anchor):
    assert target_hue(rgb) == pytest.approx(hue, abs=1e-9)
    assert hue_anchor(rgb) == anchor


def test_the_anchor_is_opencvs_hue_of_the_colour_to_within_one_unit():
    rng = np.random.default_rng(0)
    for _ in range(200):
        h, s, v = rng.uniform(0, 1), rng.uniform(0.7, 1), rng.uniform(0.5, 1)
        rgb = colorsys.hsv_to_rgb(h, s, v)
        pixel = np.array([[[round(255 * c) for c in rgb]]], np.uint8)
        cv_hue = int(cv2.cvtColor(pixel, cv2.COLOR_RGB2HSV)[0, 0, 0])
        d = abs(cv_hue - hue_anchor(rgb))
        assert min(d, 180 - d) <= 1


def test_spec_validates_and_compares():
    spec = TargetSpec()
    assert spec.rgb == DEFAULT_TARGET_RGB and spec.image_size == (128, 96) and spec.hue_anchor == 0
    assert spec.differences(DEFAULT_TARGET_RGB, (128, 96)) == {}
    assert spec.differences((0.85, 0.12, 0.1 + 1e-12), (128, 96)) == {}
    assert spec.differences((0.1, 0.3, 0.85), (64, 48)) == {
        "target_colour_rgb": (DEFAULT_TARGET_RGB, (0.1, 0.3, 0.85)),
        "image_size": ((128, 96), (64, 48)),
    }
    assert TargetSpec([0, 1, 0], [64, 48]).rgb == (0.0, 1.0, 0.0)  # lists become tuples
    with pytest.raises(ValueError, match=r"target rgb must be an \(r, g, b\) triple"):
        TargetSpec((1.2, 0.0, 0.0))
    with pytest.raises(ValueError, match="image_size must be"):
        TargetSpec(image_size=(128.0, 96))
    with pytest.raises(ValueError, match="trained_with must be a string"):
        TargetSpec(trained_with=None)
