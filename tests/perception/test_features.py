"""Tests of perception.features: HOG and H-S histograms of candidate boxes."""

from __future__ import annotations

from collections import Counter

import cv2
import numpy as np
import pytest

from perception.features import (
    HOG_BLOCK_SIZE,
    HOG_BLOCK_STRIDE,
    HOG_CELL_SIZE,
    HOG_DIM,
    HOG_NBINS,
    HOG_WIN_SIZE,
    HS_DIM,
    HS_FLOOR_TOLERANCE,
    HS_HUE_OFFSET,
    HS_SAT_BINS,
    extract_features,
    feature_parameters,
    floor_colour,
    hog_features,
    hs_histograms,
    hs_hue_offset,
)

H, W = 96, 128  # non-square on purpose: axis mix-ups show


def _textured_image(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    coarse = rng.integers(0, 256, size=(H // 8, W // 8, 3)).astype(np.uint8)
    image = cv2.resize(coarse, (W, H), interpolation=cv2.INTER_LINEAR)
    noise = rng.integers(-10, 11, size=image.shape)
    return np.clip(image.astype(int) + noise, 0, 255).astype(np.uint8)


def _hog_cells(descriptor: np.ndarray) -> np.ndarray:
    """Per-cell orientation energy of one descriptor: (blocks, 4 cells, bins) summed."""
    return descriptor.reshape(-1, HOG_NBINS).sum(axis=0)


BOXES = np.array(
    [
        [10.0, 12.0, 30.0, 18.0],
        [50.5, 40.2, 8.0, 8.0],  # small, fractional
        [70.0, 20.0, 57.0, 60.0],  # large
        [-10.0, -5.0, 25.0, 20.0],  # partly outside (top-left)
        [110.0, 80.0, 40.0, 30.0],  # partly outside (bottom-right)
    ]
)


def test_dimensions_match_opencv_and_documented_parameters() -> None:
    hog = cv2.HOGDescriptor(
        HOG_WIN_SIZE, HOG_BLOCK_SIZE, HOG_BLOCK_STRIDE, HOG_CELL_SIZE, HOG_NBINS
    )
    assert hog.getDescriptorSize() == HOG_DIM == 1260
    assert HS_DIM == 128
    assert feature_parameters("hog")["dim"] == HOG_DIM
    assert feature_parameters("hs")["dim"] == HS_DIM
    with pytest.raises(ValueError, match="feature"):
        feature_parameters("sift")


def test_shapes_and_dtypes() -> None:
    image = _textured_image()
    hog, hs = extract_features(image, BOXES)
    assert hog.shape == (len(BOXES), HOG_DIM) and hog.dtype == np.float32
    assert hs.shape == (len(BOXES), HS_DIM) and hs.dtype == np.float32
    assert np.isfinite(hog).all() and np.isfinite(hs).all()
    empty_hog, empty_hs = extract_features(image, np.zeros((0, 4)))
    assert empty_hog.shape == (0, HOG_DIM) and empty_hs.shape == (0, HS_DIM)


def test_hs_histograms_are_l1_normalised() -> None:
    hs = hs_histograms(_textured_image(), BOXES)
    np.testing.assert_allclose(hs.sum(axis=1), 1.0, rtol=1e-6)
    assert (hs >= 0).all()


def test_pure_red_crop_puts_all_mass_in_the_red_bin() -> None:
    image = np.zeros((H, W, 3), dtype=np.uint8)
    image[20:50, 30:90] = (255, 0, 0)  # RGB red: OpenCV hue 0, saturation 255
    hs = hs_histograms(image, [[30, 20, 60, 30]])[0]
    red_bin = 0 * HS_SAT_BINS + (HS_SAT_BINS - 1)  # hue bin 0, top saturation bin
    assert hs[red_bin] == pytest.approx(1.0)
    assert hs.sum() == pytest.approx(1.0)


def test_dark_pixels_are_ignored_and_an_all_dark_crop_still_sums_to_one() -> None:
    image = np.zeros((H, W, 3), dtype=np.uint8)
    image[20:50, 30:60] = (0, 0, 255)  # blue half
    image[20:50, 60:90] = (3, 1, 0)  # nearly black: noisy hue/saturation
    hs = hs_histograms(image, [[30, 20, 60, 30]])[0]
    blue_hue_bin = int((120 + HS_HUE_OFFSET) // (180 / 16))  # OpenCV hue of blue is 120
    assert blue_hue_bin == 11
    assert hs[blue_hue_bin * HS_SAT_BINS + HS_SAT_BINS - 1] == pytest.approx(1.0)
    dark = hs_histograms(image, [[62, 22, 20, 20]])[0]
    assert dark.sum() == pytest.approx(1.0)


def test_hsv_input_gives_the_same_histograms() -> None:
    image = _textured_image(3)
    hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
    np.testing.assert_array_equal(hs_histograms(image, BOXES), hs_histograms(image, BOXES, hsv=hsv))


def test_the_hue_offset_centres_bin_zero_on_the_targets_hue() -> None:
    # offset = (6 - anchor) mod 180; hue h falls in bin floor(((h + offset) mod 180) / 11.25)
    assert hs_hue_offset(0) == 6 and hs_hue_offset(112) == 74 and hs_hue_offset(3) == 3
    assert hs_hue_offset(179) == 7
    # anchor 112 (blue): bin 0 holds 106 .. 117, bin 1 from 118, bin 15 ends at 105
    expected = {106: 0, 112: 0, 117: 0, 118: 1, 105: 15, 95: 15, 94: 14}
    hsv = np.zeros((H, W, 3), dtype=np.uint8)
    hsv[..., 1:] = 255
    for i, hue in enumerate(expected):
        hsv[:8, 8 * i : 8 * i + 8, 0] = hue
    image = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    image[-2:] = _textured_image()[-2:]  # no floor colour: every pixel counts
    boxes = [[8 * i, 0, 8, 8] for i in range(len(expected))]
    hs = hs_histograms(image, boxes, hsv=hsv, hue_offset=74)
    for row, (hue, hue_bin) in zip(hs, expected.items(), strict=True):
        assert row[hue_bin * HS_SAT_BINS + HS_SAT_BINS - 1] == pytest.approx(1.0), hue
    # the same rows through extract_features, and the offset is recorded as a parameter
    _, hs_again = extract_features(image, boxes, hsv=hsv, hue_offset=74)
    np.testing.assert_array_equal(hs_again, hs)
    assert feature_parameters("hs", 74)["hue_offset"] == 74.0
    assert feature_parameters("hs")["hue_offset"] == float(HS_HUE_OFFSET)
    for bad in (180, -1, 6.0, True):
        with pytest.raises(ValueError, match="hue_offset must be an integer hue in"):
            hs_histograms(image, boxes, hue_offset=bad)
    with pytest.raises(ValueError, match="anchor must be an integer hue"):
        hs_hue_offset(200)


def test_hue_bins_are_centred_on_hue_zero() -> None:
    # hue h falls in bin floor(((h + 6) mod 180) / 11.25): bin 0 holds hues 174 .. 5
    expected = {174: 0, 179: 0, 0: 0, 5: 0, 6: 1, 16: 1, 17: 2, 173: 15, 163: 15, 162: 14}
    assert HS_HUE_OFFSET == 6
    hsv = np.zeros((H, W, 3), dtype=np.uint8)
    hsv[..., 1:] = 255
    for i, hue in enumerate(expected):
        hsv[:8, 8 * i : 8 * i + 8, 0] = hue
    image = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    image[-2:] = _textured_image()[-2:]  # no floor colour: every pixel counts
    assert floor_colour(image) is None
    boxes = [[8 * i, 0, 8, 8] for i in range(len(expected))]
    hs = hs_histograms(image, boxes, hsv=hsv)
    for row, (hue, hue_bin) in zip(hs, expected.items(), strict=True):
        assert row[hue_bin * HS_SAT_BINS + HS_SAT_BINS - 1] == pytest.approx(1.0), hue


def _red_car_on_a_tinted_floor() -> np.ndarray:
    image = np.zeros((H, W, 3), dtype=np.uint8)
    image[40:, :] = (150, 170, 120)  # greenish floor: HSV (42, 75, 170)
    image[30:40, 40:50] = (255, 0, 0)  # red object: HSV (0, 255, 255)
    return image


def test_floor_colour_is_the_majority_colour_of_the_bottom_rows() -> None:
    image = _red_car_on_a_tinted_floor()
    assert floor_colour(image) == (150, 170, 120)
    image[-2:, : W // 2] = (90, 90, 90)  # exactly half: no majority
    assert floor_colour(image) is None
    image[-1, W // 2] = (90, 90, 90)  # one pixel more than half
    assert floor_colour(image) == (90, 90, 90)
    # the bottom row's middle pixel (counted first) of another colour: still found
    image[-1, W // 2] = (255, 0, 0)
    image[-1, -1] = (90, 90, 90)
    assert floor_colour(image) == (90, 90, 90)


def test_floor_colour_matches_a_plain_count_of_the_colours() -> None:
    rng = np.random.default_rng(3)
    for _ in range(300):
        image = (rng.integers(0, 3, (6, 9, 3)) * 60).astype(np.uint8)
        if rng.random() < 0.6:  # mostly one colour, the rest random
            image[-2:] = (60, 0, 120)
            k = int(rng.integers(0, 18))
            image[-2:].reshape(18, 3)[rng.permutation(18)[:k]] = rng.integers(0, 3, (k, 3)) * 60
        pixels = [tuple(v) for v in image[-2:].reshape(-1, 3).tolist()]
        colour, count = Counter(pixels).most_common(1)[0]
        assert floor_colour(image) == (colour if 2 * count > len(pixels) else None)


def test_floor_pixels_are_left_out_of_the_histogram() -> None:
    image = _red_car_on_a_tinted_floor()
    box = [[40, 30, 10, 20]]  # 10 x 20 px: 10 x 10 red above 10 x 10 floor
    red_bin = 0 * HS_SAT_BINS + 7  # hue 0, saturation 255 // 32 = 7
    floor_bin = int((42 + HS_HUE_OFFSET) // (180 / 16)) * HS_SAT_BINS + 75 // 32
    assert floor_bin == 4 * 8 + 2
    hs = hs_histograms(image, box)[0]
    assert hs[red_bin] == pytest.approx(1.0)  # the floor's 100 px are left out
    # within the tolerance of the floor colour is floor; beyond it is not
    image[45:50, 40:50] = np.array((150, 170, 120)) + HS_FLOOR_TOLERANCE
    assert hs_histograms(image, box)[0][red_bin] == pytest.approx(1.0)
    image[45:50, 40:50] = (150, 170 + HS_FLOOR_TOLERANCE + 1, 120)
    assert hs_histograms(image, box)[0][red_bin] == pytest.approx(100 / 150)
    # no floor colour in the bottom rows: every pixel counts (100 red, 100 floor)
    image = _red_car_on_a_tinted_floor()
    image[-2:, ::2] = (90, 90, 90)
    hs = hs_histograms(image, box)[0]
    assert hs[red_bin] == pytest.approx(0.5) and hs[floor_bin] == pytest.approx(0.5)
    # a crop of floor only falls back to the whole crop's histogram
    image = _red_car_on_a_tinted_floor()
    assert hs_histograms(image, [[60, 60, 10, 10]])[0][floor_bin] == pytest.approx(1.0)
    # the batched extraction agrees
    np.testing.assert_array_equal(extract_features(image, box)[1], hs_histograms(image, box))


def test_vertical_and_horizontal_edges_fill_the_expected_orientation_bins() -> None:
    vertical = np.zeros((H, W, 3), dtype=np.uint8)
    vertical[:, 64:] = 255  # edge along y: horizontal gradient, orientation 0 deg
    horizontal = np.zeros((H, W, 3), dtype=np.uint8)
    horizontal[48:, :] = 255  # edge along x: vertical gradient, orientation 90 deg
    box = [[48, 32, 32, 32]]  # edge through the middle of the crop
    v = _hog_cells(hog_features(vertical, box)[0])
    h = _hog_cells(hog_features(horizontal, box)[0])
    # unsigned bins of 20 deg: bin 0 covers [0, 20), bin 4 covers [80, 100)
    assert int(np.argmax(v)) == 0
    assert int(np.argmax(h)) == 4
    assert v[0] > 10 * v[4] and h[4] > 10 * h[0]


def test_boxes_partly_outside_are_clamped_to_the_visible_part() -> None:
    image = _textured_image(1)
    outside = [[-10.0, -5.0, 25.0, 20.0], [110.0, 80.0, 40.0, 30.0]]
    inside = [[0.0, 0.0, 15.0, 15.0], [110.0, 80.0, 18.0, 16.0]]
    hog_out, hs_out = extract_features(image, outside)
    hog_in, hs_in = extract_features(image, inside)
    np.testing.assert_array_equal(hog_out, hog_in)
    np.testing.assert_array_equal(hs_out, hs_in)


def test_fractional_boxes_cover_every_touched_pixel() -> None:
    image = _textured_image(2)
    np.testing.assert_array_equal(
        hs_histograms(image, [[10.5, 20.2, 9.0, 9.6]]), hs_histograms(image, [[10, 20, 10, 10]])
    )


def test_batched_results_equal_per_box_results() -> None:
    image = _textured_image(4)
    hog, hs = extract_features(image, BOXES)
    for i, box in enumerate(BOXES):
        np.testing.assert_array_equal(hog[i], hog_features(image, [box])[0])
        np.testing.assert_array_equal(hs[i], hs_histograms(image, [box])[0])


def test_hog_equals_opencv_on_the_resized_crop() -> None:
    """Reference: cv2.HOGDescriptor.compute on the crop alone (the tiling must not leak),
    after widening the crop's shorter side about its centre to the window aspect (4:3) in
    an edge-replicated copy of the image."""
    image = _textured_image(5)
    # the documented parameters: OpenCV defaults except square-root gamma correction on
    hog = cv2.HOGDescriptor(
        HOG_WIN_SIZE,
        HOG_BLOCK_SIZE,
        HOG_BLOCK_STRIDE,
        HOG_CELL_SIZE,
        HOG_NBINS,
        1,
        -1.0,
        cv2.HOGDESCRIPTOR_L2HYS,
        0.2,
        True,
    )
    batch = hog_features(image, BOXES[:3])
    for i, (x, y, w, h) in enumerate(BOXES[:3]):
        x0, y0 = int(np.floor(x)), int(np.floor(y))
        x1, y1 = int(np.ceil(x + w)), int(np.ceil(y + h))
        cw, ch = x1 - x0, y1 - y0
        ww, hh = max(cw, ch * 4 / 3), max(ch, cw * 3 / 4)
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        wx0, wy0 = round(cx - ww / 2), round(cy - hh / 2)
        wx1, wy1 = round(cx + ww / 2), round(cy + hh / 2)
        pad = 64
        padded = cv2.copyMakeBorder(image, pad, pad, pad, pad, cv2.BORDER_REPLICATE)
        window = padded[wy0 + pad : wy1 + pad, wx0 + pad : wx1 + pad]
        crop = cv2.resize(window, HOG_WIN_SIZE, interpolation=cv2.INTER_AREA)
        np.testing.assert_allclose(batch[i], hog.compute(crop).ravel(), atol=1e-6)


@pytest.mark.parametrize(
    "box",
    [
        [10, 10, 0, 5],
        [10, 10, 5, -1],
        [10, np.nan, 5, 5],
        [10, 10, np.inf, 5],
        [200, 10, 5, 5],  # entirely outside
        [-20, -20, 10, 10],  # entirely outside
    ],
)
def test_degenerate_boxes_raise_value_error_naming_boxes(box: list[float]) -> None:
    image = _textured_image()
    for fn in (hog_features, hs_histograms, extract_features):
        with pytest.raises(ValueError, match=r"boxes\[1\]"):
            fn(image, [[0, 0, 10, 10], box])


def test_bad_shapes_raise_value_error() -> None:
    image = _textured_image()
    with pytest.raises(ValueError, match="boxes"):
        hog_features(image, [1, 2, 3, 4])
    with pytest.raises(ValueError, match="image"):
        hog_features(image[:, :, 0], [[0, 0, 4, 4]])
    with pytest.raises(ValueError, match="image"):
        extract_features(image.astype(np.float32), [[0, 0, 4, 4]])


def test_extract_features_reuses_a_given_hsv_image() -> None:
    image = _textured_image(7)
    hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
    hog_a, hs_a = extract_features(image, BOXES)
    hog_b, hs_b = extract_features(image, BOXES, hsv)
    np.testing.assert_array_equal(hog_a, hog_b)
    np.testing.assert_array_equal(hs_a, hs_b)
    with pytest.raises(ValueError, match="hsv must have the image's shape"):
        extract_features(image, BOXES, hsv[:10])


def test_several_images_in_one_batch_equal_each_image_alone() -> None:
    from perception.features import extract_features_many

    images = [_textured_image(s) for s in (1, 2, 3)]
    rng = np.random.default_rng(5)
    boxes = [
        np.column_stack(
            [
                rng.uniform(-10, 60, n),
                rng.uniform(0, 40, n),
                rng.uniform(3, 50, n),
                rng.uniform(3, 40, n),
            ]
        )
        for n in (3, 0, 5)
    ]
    hog, hs = extract_features_many(images, boxes)
    alone = [extract_features(im, b) for im, b in zip(images, boxes, strict=True)]
    assert hog.tobytes() == np.concatenate([a[0] for a in alone]).tobytes()
    assert hs.tobytes() == np.concatenate([a[1] for a in alone]).tobytes()
    assert hog.shape == (8, HOG_DIM) and hs.shape == (8, HS_DIM)
    empty = extract_features_many(images[:1], [np.zeros((0, 4))])
    assert empty[0].shape == (0, HOG_DIM) and empty[1].shape == (0, HS_DIM)
    with pytest.raises(ValueError, match="same length"):
        extract_features_many(images, boxes[:2])
    with pytest.raises(ValueError, match=r"images\[1\]"):
        extract_features_many([images[0], images[1][..., 0]], boxes[:2])
