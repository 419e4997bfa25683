"""Tests of perception.kcf: FFT kernel vs brute force, ridge regression, and tracking."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from perception.kcf import (
    KCFConfig,
    KCFTracker,
    gaussian_correlation,
    gaussian_target,
    kernel_ridge_response,
    kernel_ridge_train,
)

H, W = 96, 128  # non-square camera image


# --------------------------------------------------------------- pure functions


def _brute_force_correlation(x: np.ndarray, z: np.ndarray, sigma: float) -> np.ndarray:
    """k[dy, dx] = kappa(x, P^(dy, dx) z), every cyclic shift written out."""
    x3 = x if x.ndim == 3 else x[:, :, None]
    z3 = z if z.ndim == 3 else z[:, :, None]
    h, w = x3.shape[:2]
    k = np.empty((h, w))
    for dy in range(h):
        for dx in range(w):
            shifted = np.roll(z3, shift=(-dy, -dx), axis=(0, 1))
            k[dy, dx] = np.exp(-np.sum((x3 - shifted) ** 2) / (sigma**2 * x3.size))
    return k


@pytest.mark.parametrize(("shape", "sigma"), [((6, 5, 3), 0.7), ((5, 8), 0.3), ((7, 4, 2), 2.0)])
def test_gaussian_correlation_equals_brute_force_shifts(shape: tuple, sigma: float) -> None:
    rng = np.random.default_rng(0)
    x, z = rng.normal(size=shape), rng.normal(size=shape)
    np.testing.assert_allclose(
        gaussian_correlation(x, z, sigma), _brute_force_correlation(x, z, sigma), atol=1e-8
    )
    # auto-correlation peaks at exactly 1 for the zero shift
    assert gaussian_correlation(x, x, sigma)[0, 0] == pytest.approx(1.0, abs=1e-12)


def test_gaussian_correlation_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="same shape"):
        gaussian_correlation(np.zeros((4, 4)), np.zeros((4, 5)), 1.0)
    with pytest.raises(ValueError, match="sigma"):
        gaussian_correlation(np.zeros((4, 4)), np.zeros((4, 4)), 0.0)


def test_gaussian_target_peaks_at_zero_shift_and_wraps() -> None:
    y = gaussian_target((6, 9), sigma=1.5)
    assert y.shape == (6, 9)
    assert y[0, 0] == 1.0 and y.max() == 1.0
    assert y[1, 0] == pytest.approx(np.exp(-1 / (2 * 1.5**2)))
    assert y[-1, 0] == pytest.approx(y[1, 0])  # shift -1 wraps to the last row
    assert y[0, -2] == pytest.approx(y[0, 2])
    assert y[2, 3] == pytest.approx(np.exp(-(4 + 9) / (2 * 1.5**2)))


def test_trained_filter_reproduces_the_regression_target() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(size=(12, 16, 4))
    y = gaussian_target((12, 16), sigma=1.2)
    lam = 1e-4
    alpha_f = kernel_ridge_train(x, y, sigma=0.5, regularisation=lam)
    response = kernel_ridge_response(alpha_f, x, x, sigma=0.5)
    # exact in the Fourier domain up to the ridge term: r^ = y^ * k^ / (k^ + lambda)
    k_f = np.fft.rfft2(gaussian_correlation(x, x, 0.5))
    expected = np.fft.irfft2(np.fft.rfft2(y) * k_f / (k_f + lam), s=y.shape)
    np.testing.assert_allclose(response, expected, atol=1e-10)
    np.testing.assert_allclose(response, y, atol=1e-2)
    # with a large lambda the response shrinks, as ridge regression should
    shrunk = kernel_ridge_response(kernel_ridge_train(x, y, 0.5, 10.0), x, x, 0.5)
    assert shrunk.max() < 0.9 * response.max()


def test_response_peaks_at_the_displacement_of_the_test_window() -> None:
    rng = np.random.default_rng(2)
    x = rng.normal(size=(10, 14, 3))
    y = gaussian_target((10, 14), sigma=1.0)
    alpha_f = kernel_ridge_train(x, y, sigma=0.5, regularisation=1e-4)
    for dy, dx in [(2, 3), (-3, 1), (0, -4)]:
        z = np.roll(x, shift=(dy, dx), axis=(0, 1))  # content moved by (dy, dx)
        r = kernel_ridge_response(alpha_f, x, z, sigma=0.5)
        py, px = np.unravel_index(np.argmax(r), r.shape)
        assert (py, px) == (dy % 10, dx % 14)
        assert r.max() == pytest.approx(1.0, abs=1e-2)


# -------------------------------------------------------------- synthetic scenes


def _background(rng: np.random.Generator) -> np.ndarray:
    coarse = rng.integers(60, 200, size=(H // 8 + 1, W // 8 + 1, 3)).astype(np.uint8)
    bg = cv2.resize(coarse, (W, H), interpolation=cv2.INTER_LINEAR).astype(np.float64)
    return np.clip(bg + rng.normal(0, 8, size=bg.shape), 0, 255)


def _car(w: int, h: int) -> np.ndarray:
    """A textured, coloured rectangle: red body, blue middle band, darker lower half."""
    obj = np.zeros((h, w, 3))
    obj[:] = (200, 40, 40)
    obj[:, w // 3 : 2 * w // 3] = (40, 40, 200)
    obj[h // 2 :] *= 0.5
    return obj


def _frame(
    bg: np.ndarray,
    obj: np.ndarray,
    cx: float,
    cy: float,
    rng: np.random.Generator,
    occluder: tuple[int, int, int, int] | None = None,
) -> np.ndarray:
    """Paste ``obj`` centred at (cx, cy) (clipped at the image border), add sensor noise."""
    image = bg.copy()
    h, w = obj.shape[:2]
    x0, y0 = int(round(cx - w / 2)), int(round(cy - h / 2))
    ix0, iy0, ix1, iy1 = max(x0, 0), max(y0, 0), min(x0 + w, W), min(y0 + h, H)
    if ix1 > ix0 and iy1 > iy0:
        image[iy0:iy1, ix0:ix1] = obj[iy0 - y0 : iy1 - y0, ix0 - x0 : ix1 - x0]
    if occluder is not None:
        ox, oy, ow, oh = occluder
        image[max(oy, 0) : oy + oh, max(ox, 0) : ox + ow] = 128.0
    return np.clip(image + rng.normal(0, 3, size=image.shape), 0, 255).astype(np.uint8)


def _box_at(cx: float, cy: float, w: float, h: float) -> tuple[float, float, float, float]:
    return (cx - w / 2, cy - h / 2, w, h)


def _centre(box: tuple[float, float, float, float]) -> tuple[float, float]:
    return box[0] + box[2] / 2, box[1] + box[3] / 2


@pytest.mark.parametrize(
    ("size", "velocity"),
    [((20, 12), (1.5, 0.7)), ((20, 12), (0.0, 1.2)), ((20, 12), (-2.5, 0.0)), ((8, 8), (1.0, 0.5))],
)
def test_tracks_a_moving_rectangle_with_high_confidence(
    size: tuple[int, int], velocity: tuple[float, float]
) -> None:
    rng = np.random.default_rng(3)
    bg, obj = _background(rng), _car(*size)
    cx, cy = 64.0 - 17 * velocity[0], 48.0 - 17 * velocity[1]  # the path stays in the image
    tracker = KCFTracker()
    tracker.init(_frame(bg, obj, cx, cy, rng), _box_at(cx, cy, *size))
    for _ in range(35):
        cx, cy = cx + velocity[0], cy + velocity[1]
        box, confidence = tracker.update(_frame(bg, obj, cx, cy, rng))
        tx, ty = _centre(box)
        assert np.hypot(tx - cx, ty - cy) < 2.0
        assert 0.5 < confidence <= 1.0
        assert box == tracker.box


def test_update_is_locate_then_learn_and_init_discards_a_pending_learn() -> None:
    rng = np.random.default_rng(5)
    bg, obj = _background(rng), _car(20, 12)
    frames = [_frame(bg, obj, 40.0 + 1.5 * t, 50.0 + 0.5 * t, rng) for t in range(12)]
    whole, halves = KCFTracker(), KCFTracker()
    for tracker in (whole, halves):
        tracker.init(frames[0], _box_at(40.0, 50.0, 20, 12))
    found = 0  # frames found since the last learning (default update_interval = 4)
    for t, frame in enumerate(frames[1:], start=1):
        box, confidence = whole.update(frame)
        box2, confidence2, learn_due = halves.locate(frame)
        found += confidence >= 0.25
        assert (box2, confidence2, learn_due) == (box, confidence, found == 4)
        if learn_due:
            halves.learn(frame)
            found = 0
        np.testing.assert_array_equal(halves._model_alphaf, whole._model_alphaf)
        if t == 6:  # re-anchoring: locate, then init instead of learn
            fresh = KCFTracker()
            fresh.init(frame, box)
            halves.init(frame, box)
            whole = fresh
            found = 0
    assert halves.update(frames[-1]) == whole.update(frames[-1])


def test_update_interval_learns_every_kth_found_frame_at_the_rate_of_k_frames() -> None:
    # 1 - (1 - 0.05) ** 4 = 1 - 0.81450625 = 0.18549375 and 1 - 0.95 ** 2 = 0.0975 by hand
    assert KCFConfig().update_interval == 4
    assert KCFConfig().interval_learning_rate == pytest.approx(0.18549375, abs=1e-15)
    two = KCFConfig(update_interval=2)
    assert two.interval_learning_rate == pytest.approx(0.0975, abs=1e-15)
    assert KCFConfig(update_interval=1).interval_learning_rate == 0.05
    rng = np.random.default_rng(8)
    bg, obj = _background(rng), _car(20, 12)
    frames = [_frame(bg, obj, 40.0 + 1.5 * t, 50.0 + 0.5 * t, rng) for t in range(14)]
    # reference: the per-frame tracker at rate 0.0975 whose learning the caller does itself
    # on every 2nd frame; and an interval-3 tracker learns on frames 3, 6, 9, 12
    sparse, reference = (
        KCFTracker(two),
        KCFTracker(KCFConfig(update_interval=1, learning_rate=two.interval_learning_rate)),
    )
    third = KCFTracker(KCFConfig(update_interval=3))
    for tracker in (sparse, reference, third):
        tracker.init(frames[0], _box_at(40.0, 50.0, 20, 12))
    third_learned = []
    for t, frame in enumerate(frames[1:], start=1):
        box, confidence = sparse.update(frame)
        box_ref, confidence_ref, found = reference.locate(frame)
        assert found and (box, confidence) == (box_ref, confidence_ref)
        if t % 2 == 0:
            reference.learn(frame)
        np.testing.assert_array_equal(sparse._model_alphaf, reference._model_alphaf)
        before = third._model_alphaf.copy()
        third.update(frame)
        third_learned.append(not np.array_equal(before, third._model_alphaf))
    assert [t for t, learned in enumerate(third_learned, start=1) if learned] == [3, 6, 9, 12]


def test_tracks_a_large_object() -> None:
    rng = np.random.default_rng(4)
    bg, obj = _background(rng), _car(50, 30)
    cx, cy = 40.0, 45.0
    tracker = KCFTracker()
    tracker.init(_frame(bg, obj, cx, cy, rng), _box_at(cx, cy, 50, 30))
    for _ in range(30):
        cx += 1.5
        box, confidence = tracker.update(_frame(bg, obj, cx, cy, rng))
        assert np.hypot(*np.subtract(_centre(box), (cx, cy))) < 3.0
        assert confidence > 0.5


def test_follows_a_growing_object_with_the_scale_search() -> None:
    rng = np.random.default_rng(5)
    bg, big = _background(rng), _car(60, 36)
    cx, cy, w, h = 50.0, 45.0, 20.0, 12.0
    tracker = KCFTracker()

    def render(cx: float, cy: float, w: float, h: float) -> np.ndarray:
        obj = cv2.resize(big, (round(w), round(h)), interpolation=cv2.INTER_AREA)
        return _frame(bg, obj, cx, cy, rng)

    tracker.init(render(cx, cy, w, h), _box_at(cx, cy, w, h))
    for _ in range(40):
        cx, w, h = cx + 0.5, w * 1.015, h * 1.015
        box, _ = tracker.update(render(cx, cy, w, h))
    assert abs(np.log(box[2] / w)) < 0.1  # within 10 % of the true size (36 % growth)
    assert np.hypot(*np.subtract(_centre(box), (cx, cy))) < 2.0
    fixed = KCFTracker(KCFConfig(scales=(1.0,)))
    assert fixed.config.scales == (1.0,)


def test_uniform_occluder_drops_confidence_and_tracking_resumes() -> None:
    rng = np.random.default_rng(6)
    bg, obj = _background(rng), _car(20, 12)
    cx, cy = 40.0, 40.0
    tracker = KCFTracker()
    tracker.init(_frame(bg, obj, cx, cy, rng), _box_at(cx, cy, 20, 12))
    visible = []
    for _ in range(15):
        cx += 1.0
        visible.append(tracker.update(_frame(bg, obj, cx, cy, rng))[1])
    held_box = tracker.box
    occluder = (int(cx) - 18, int(cy) - 14, 36, 28)  # larger than the target
    hidden = []
    for _ in range(5):
        box, confidence = tracker.update(_frame(bg, obj, cx, cy, rng, occluder))
        hidden.append(confidence)
        assert box == held_box  # below update_threshold: box held, model not updated
    assert max(hidden) < 0.3 < 0.5 * np.mean(visible)
    # the occluder goes away: the unspoilt model finds the target again
    box, confidence = tracker.update(_frame(bg, obj, cx, cy, rng))
    assert confidence > 0.5
    assert np.hypot(*np.subtract(_centre(box), (cx, cy))) < 2.0


def test_confidence_drops_when_the_target_leaves_the_image() -> None:
    rng = np.random.default_rng(7)
    bg, obj = _background(rng), _car(20, 12)
    cx, cy = 100.0, 50.0
    tracker = KCFTracker()
    tracker.init(_frame(bg, obj, cx, cy, rng), _box_at(cx, cy, 20, 12))
    confidences = []
    for _ in range(20):
        cx += 3.0
        box, confidence = tracker.update(_frame(bg, obj, cx, cy, rng))
        confidences.append(confidence)
        assert 0.0 <= box[0] + box[2] / 2 <= W  # the centre stays inside the image
    assert confidences[0] > 0.5
    assert max(confidences[-5:]) < 0.3  # the target is 40+ px outside by then


def test_boxes_partly_outside_the_image_work() -> None:
    rng = np.random.default_rng(8)
    bg, obj = _background(rng), _car(20, 12)
    cx, cy = 4.0, 3.0  # the box reaches 6 px beyond the left and top borders
    tracker = KCFTracker()
    tracker.init(_frame(bg, obj, cx, cy, rng), _box_at(cx, cy, 20, 12))
    for _ in range(15):
        cx, cy = cx + 1.0, cy + 0.6
        box, confidence = tracker.update(_frame(bg, obj, cx, cy, rng))
        assert np.hypot(*np.subtract(_centre(box), (cx, cy))) < 2.5
        assert 0.0 <= confidence <= 1.0


def test_confidence_always_in_unit_interval_on_random_frames() -> None:
    rng = np.random.default_rng(9)
    tracker = KCFTracker()
    tracker.init(rng.integers(0, 256, size=(H, W, 3), dtype=np.uint8), (30, 20, 14, 9))
    for i in range(25):
        if i % 3 == 0:
            frame = np.full((H, W, 3), i * 10, dtype=np.uint8)  # uniform frames too
        else:
            frame = rng.integers(0, 256, size=(H, W, 3), dtype=np.uint8)
        box, confidence = tracker.update(frame)
        assert 0.0 <= confidence <= 1.0
        assert np.isfinite(box).all()


def test_fast_path_matches_the_reference_ridge_regression() -> None:
    """The tracker's float32 spectral training equals kernel_ridge_train on its features."""
    rng = np.random.default_rng(10)
    image = _frame(_background(rng), _car(20, 12), 60, 50, rng)
    tracker = KCFTracker()
    tracker.init(image, _box_at(60, 50, 20, 12))
    x = np.moveaxis(tracker._model_x, 0, 2).astype(np.float64)  # (H, W, C)
    cfg = tracker.config
    y = np.fft.irfft2(tracker._yf, s=x.shape[:2])
    reference = kernel_ridge_train(x, y, cfg.kernel_sigma, cfg.regularisation)
    np.testing.assert_allclose(tracker._model_alphaf, reference, rtol=1e-3, atol=1e-3)
    # and re-detecting on the training frame finds no motion with near-perfect confidence
    box, confidence = tracker.update(image)
    np.testing.assert_allclose(box, _box_at(60, 50, 20, 12), atol=0.3)
    assert confidence > 0.9


def test_update_before_init_raises_runtime_error() -> None:
    tracker = KCFTracker()
    assert not tracker.is_initialised and tracker.box is None and tracker.confidence == 0.0
    with pytest.raises(RuntimeError, match="before init"):
        tracker.update(np.zeros((H, W, 3), dtype=np.uint8))
    for half in (tracker.locate, tracker.learn):
        with pytest.raises(RuntimeError, match="before init"):
            half(np.zeros((H, W, 3), dtype=np.uint8))
    tracker.init(np.zeros((H, W, 3), dtype=np.uint8), (10, 10, 20, 12))
    assert tracker.is_initialised and tracker.box == (10.0, 10.0, 20.0, 12.0)
    tracker.reset()
    with pytest.raises(RuntimeError):
        tracker.update(np.zeros((H, W, 3), dtype=np.uint8))


@pytest.mark.parametrize(
    "box",
    [
        (10, 10, 1, 10),  # too narrow
        (10, 10, 10, -3),
        (np.nan, 10, 10, 10),
        (10, 10, 10),  # three numbers
        (200, 10, 10, 10),  # outside the 128 x 96 image
        (10, -50, 10, 10),
        "abcd",
    ],
)
def test_bad_box_raises_value_error_naming_box(box: object) -> None:
    with pytest.raises(ValueError, match="box"):
        KCFTracker().init(np.zeros((H, W, 3), dtype=np.uint8), box)  # type: ignore[arg-type]


def test_bad_image_raises_value_error() -> None:
    tracker = KCFTracker()
    with pytest.raises(ValueError, match="image"):
        tracker.init(np.zeros((H, W), dtype=np.uint8), (10, 10, 10, 10))
    tracker.init(np.zeros((H, W, 3), dtype=np.uint8), (10, 10, 10, 10))
    with pytest.raises(ValueError, match="image"):
        tracker.update(np.zeros((H, W, 3), dtype=np.float32))


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("padding", 0.1),
        ("padding", float("nan")),
        ("kernel_sigma", 0.0),
        ("regularisation", -1e-4),
        ("learning_rate", 1.5),
        ("output_sigma_factor", 0.0),
        ("cell_size", 0),
        ("cell_size", 2.0),
        ("cell_size", True),
        ("template_size", 8),
        ("features", ()),
        ("features", ("hog", "sift")),
        ("features", ("hog", "hog")),
        ("hog_bins", 2),
        ("scales", (0.9, 1.1)),  # no 1.0
        ("scales", (1.0, 3.0)),
        ("scales", (1.0, 1.0)),
        ("scale_penalty", 0.0),
        ("update_threshold", 1.5),
        ("update_interval", 0),
        ("update_interval", 1.5),
        ("update_interval", 11),
    ],
)
def test_config_validation_names_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=f"KCFConfig.{field}") as info:
        KCFConfig(**{field: value})
    assert repr(value)[:10] in str(info.value) or field in ("features", "scales")


def test_config_is_frozen_and_accepts_lists() -> None:
    cfg = KCFConfig(features=["gray"], scales=[1.0])  # type: ignore[arg-type]
    assert cfg.features == ("gray",) and cfg.scales == (1.0,) and cfg.n_channels == 1
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.padding = 2.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="config"):
        KCFTracker({"padding": 1.0})  # type: ignore[arg-type]


@pytest.mark.parametrize("features", [("hog",), ("gray",), ("color",), ("hog", "gray", "color")])
def test_every_feature_type_tracks(features: tuple[str, ...]) -> None:
    rng = np.random.default_rng(11)
    bg, obj = _background(rng), _car(20, 12)
    cx, cy = 50.0, 40.0
    tracker = KCFTracker(KCFConfig(features=features, cell_size=4 if "gray" in features else 2))
    tracker.init(_frame(bg, obj, cx, cy, rng), _box_at(cx, cy, 20, 12))
    for _ in range(15):
        cx += 1.0
        box, _ = tracker.update(_frame(bg, obj, cx, cy, rng))
    assert np.hypot(*np.subtract(_centre(box), (cx, cy))) < 3.0


@pytest.mark.parametrize("features", [("color",), ("gray", "color"), ("hog", "color", "gray")])
def test_gray_and_colour_channels_are_the_windowed_cell_means(features: tuple[str, ...]) -> None:
    from perception.kcf import _CellFeatures

    cfg = KCFConfig(features=features, cell_size=2)
    hc, wc, cs, n = 5, 8, 2, 3
    cells = _CellFeatures(cfg, (hc, wc), n)
    rng = np.random.default_rng(5)
    cells.patches[:] = rng.integers(0, 256, cells.patches.shape, dtype=np.uint8)
    out = cells.compute()
    # the reference: block means of the patch in [-0.5, 0.5] (float64), times the Hann window
    rgb = cells.patches.astype(np.float64) / 255.0
    means = rgb.reshape(n, hc, cs, wc, cs, 3).mean(axis=(2, 4))  # (n, hc, wc, 3)
    window = np.outer(np.hanning(hc + 2)[1:-1], np.hanning(wc + 2)[1:-1])
    sizes = {"hog": cfg.hog_bins, "gray": 1, "color": 3}
    start = sum(sizes[f] for f in features[: features.index("color")])
    for c in range(3):  # R, G, B
        expected = (means[..., c] - 0.5) * window
        np.testing.assert_allclose(out[:, start + c], expected, atol=1e-6)
    if "gray" in features:
        g = sum(sizes[f] for f in features[: features.index("gray")])
        grey = rgb @ np.array([0.299, 0.587, 0.114])
        expected = (grey.reshape(n, hc, cs, wc, cs).mean(axis=(2, 4)) - 0.5) * window
        np.testing.assert_allclose(out[:, g], expected, atol=1e-5)
