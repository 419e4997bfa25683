"""Tests of perception.classifier: linear SVM + Platt calibration, scores and model files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from perception.classifier import (
    MODEL_FORMAT_VERSION,
    LinearScoreModel,
    _fit_platt,
    train_linear_svm,
)
from perception.features import HS_DIM, feature_parameters, hs_hue_offset
from perception.target import TargetSpec

D = 12


def _blobs(n: int, seed: int, dim: int = D, gap: float = 2.5) -> tuple[np.ndarray, np.ndarray]:
    """Two Gaussian classes whose means differ by ``gap`` along a random unit direction."""
    rng = np.random.default_rng(seed)
    direction = np.random.default_rng(99).normal(size=dim)
    direction /= np.linalg.norm(direction)
    y = rng.integers(0, 2, size=n)
    x = rng.normal(size=(n, dim)) * rng.uniform(0.5, 2.0, size=dim)  # unequal feature scales
    x += np.outer(y - 0.5, direction) * gap * 2
    x += 3.0  # non-zero mean: the standardisation must be folded in correctly
    return x, y


@pytest.fixture(scope="module")
def model() -> LinearScoreModel:
    x, y = _blobs(400, seed=0)
    return train_linear_svm(x, y, seed=0, feature="synthetic")


def _reference_score(m: LinearScoreModel, row: np.ndarray) -> float:
    margin = sum(float(w) * float(v) for w, v in zip(m.weights, row, strict=True)) + m.bias
    p = 1.0 / (1.0 + math.exp(-(m.platt_a * margin + m.platt_b)))
    return 2.0 * p - 1.0


def test_batched_score_equals_per_row_reference(model: LinearScoreModel) -> None:
    x, _ = _blobs(50, seed=1)
    batched = model.score(x)
    assert batched.shape == (50,) and batched.dtype == np.float64
    reference = np.array([_reference_score(model, row) for row in x])
    np.testing.assert_allclose(batched, reference, rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.probability(x), 0.5 * (reference + 1.0), atol=1e-12)


def test_float32_features_score_like_float64(model: LinearScoreModel) -> None:
    x, _ = _blobs(20, seed=2)
    np.testing.assert_allclose(model.score(x.astype(np.float32)), model.score(x), atol=1e-5)


def test_scores_are_in_range_and_monotone_in_the_margin(model: LinearScoreModel) -> None:
    x, _ = _blobs(300, seed=3)
    x = np.vstack([x, x * 1e6, -x * 1e6])  # saturating margins must not overflow
    scores = model.score(x)
    assert np.isfinite(scores).all()
    assert (scores >= -1.0).all() and (scores <= 1.0).all()
    order = np.argsort(model.margin(x))
    assert (np.diff(scores[order]) >= 0).all()
    assert model.platt_a > 0


def test_separable_data_gives_high_accuracy_and_sign_is_the_vote(model: LinearScoreModel) -> None:
    x, y = _blobs(1000, seed=4)
    scores = model.score(x)
    accuracy = np.mean((scores > 0) == (y == 1))
    assert accuracy > 0.95
    # calibrated: confident where the classes are far apart
    assert np.mean(np.abs(scores)) > 0.5


def test_training_is_reproducible_for_a_seed() -> None:
    x, y = _blobs(300, seed=5)
    a = train_linear_svm(x, y, seed=7, feature="synthetic")
    b = train_linear_svm(x, y, seed=7, feature="synthetic")
    np.testing.assert_array_equal(a.weights, b.weights)
    assert (a.bias, a.platt_a, a.platt_b) == (b.bias, b.platt_a, b.platt_b)


def test_labels_minus_one_plus_one_equal_zero_one() -> None:
    x, y = _blobs(200, seed=6)
    a = train_linear_svm(x, y, seed=1, feature="synthetic")
    b = train_linear_svm(x, 2 * y - 1, seed=1, feature="synthetic")
    np.testing.assert_array_equal(a.weights, b.weights)
    assert a.platt_b == b.platt_b


def test_platt_fit_matches_weighted_logistic_regression() -> None:
    """Differential: Newton Platt fit == logistic regression on Platt's smoothed targets."""
    from sklearn.linear_model import LogisticRegression

    rng = np.random.default_rng(8)
    y = rng.integers(0, 2, size=200)
    margins = rng.normal(size=200) + 1.5 * (y - 0.5)
    a, c = _fit_platt(margins, y)
    n_pos, n_neg = int(y.sum()), int((1 - y).sum())
    t = np.where(y == 1, (n_pos + 1) / (n_pos + 2), 1 / (n_neg + 2))
    # each sample twice: label 1 with weight t, label 0 with weight 1 - t
    xs = np.concatenate([margins, margins])[:, None]
    ys = np.concatenate([np.ones(200), np.zeros(200)])
    ws = np.concatenate([t, 1 - t])
    lr = LogisticRegression(C=1e12, tol=1e-12, max_iter=10_000).fit(xs, ys, sample_weight=ws)
    assert a == pytest.approx(float(lr.coef_[0, 0]), rel=1e-5)
    assert c == pytest.approx(float(lr.intercept_[0]), rel=1e-5, abs=1e-6)


def test_feature_is_inferred_from_dimension_and_params_stored() -> None:
    x, y = _blobs(120, seed=9, dim=HS_DIM)
    m = train_linear_svm(np.abs(x), y, seed=0)
    assert m.feature == "hs" and m.dim == HS_DIM
    assert dict(m.feature_params) == feature_parameters("hs")
    with pytest.raises(ValueError, match="feature"):
        train_linear_svm(x[:, :5], y, seed=0)  # D=5 is neither HOG nor H-S
    with pytest.raises(ValueError, match="dimension"):
        train_linear_svm(x, y, seed=0, feature="hog")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"y": np.array([0, 2] * 20)}, "y must hold labels"),
        ({"y": np.array([0] * 38 + [1] * 2)}, "at least calibration_folds"),
        ({"y": np.zeros(7)}, r"y must have shape \(40,\)"),
        ({"C": 0.0}, "C must be"),
        ({"seed": -1}, "seed must be"),
        ({"calibration_folds": 1}, "calibration_folds"),
    ],
)
def test_bad_training_inputs_raise_value_error(kwargs: dict, match: str) -> None:
    x, y = _blobs(40, seed=10)
    args = {"y": y, "seed": 0, "feature": "synthetic"} | kwargs
    with pytest.raises(ValueError, match=match):
        train_linear_svm(x, **args)


def test_score_rejects_wrong_dimension(model: LinearScoreModel) -> None:
    with pytest.raises(ValueError, match=rf"X must have shape \(N, {D}\)"):
        model.score(np.zeros((3, D + 1)))


def test_model_is_immutable(model: LinearScoreModel) -> None:
    with pytest.raises(ValueError):
        model.weights[0] = 1.0
    with pytest.raises(TypeError):
        model.feature_params["x"] = 1.0  # type: ignore[index]
    with pytest.raises(AttributeError):
        model.bias = 0.0  # type: ignore[misc]


# ----------------------------------------------------------------------- model files


def test_save_load_round_trip_is_exact(model: LinearScoreModel, tmp_path: Path) -> None:
    path = tmp_path / "synthetic.model"  # no .npz is appended
    model.save(path)
    assert path.exists() and list(tmp_path.iterdir()) == [path]
    loaded = LinearScoreModel.load(path, feature="synthetic", dim=D)
    np.testing.assert_array_equal(loaded.weights, model.weights)
    assert loaded.weights.dtype == np.float64
    assert (loaded.bias, loaded.platt_a, loaded.platt_b) == (
        model.bias,
        model.platt_a,
        model.platt_b,
    )
    assert loaded.feature == model.feature and dict(loaded.feature_params) == dict(
        model.feature_params
    )
    x, _ = _blobs(30, seed=11)
    np.testing.assert_array_equal(loaded.score(x), model.score(x))


def test_saved_file_is_plain_arrays(model: LinearScoreModel, tmp_path: Path) -> None:
    path = tmp_path / "m.npz"
    model.save(path)
    with np.load(path, allow_pickle=False) as data:
        assert int(data["format_version"]) == MODEL_FORMAT_VERSION
        assert data["feature"].dtype.kind == "U" and str(data["feature"]) == "synthetic"
        assert data["weights"].shape == (D,)


def test_hog_model_round_trip_checks_extraction_parameters(tmp_path: Path) -> None:
    rng = np.random.default_rng(12)
    m = LinearScoreModel(
        weights=rng.normal(size=1260),
        bias=0.1,
        platt_a=2.0,
        platt_b=-0.1,
        feature="hog",
        feature_params=feature_parameters("hog"),
    )
    path = tmp_path / "hog.npz"
    m.save(path)
    assert LinearScoreModel.load(path, feature="hog", dim=1260).dim == 1260
    # a model trained with another HOG window is detected
    _rewrite(path, param_values=lambda a: np.where(np.arange(a.size) == 0, 48.0, a))
    with pytest.raises(ValueError, match="win_width"):
        LinearScoreModel.load(path, feature="hog")


def test_missing_file_raises_file_not_found_naming_path(tmp_path: Path) -> None:
    path = tmp_path / "nope.npz"
    with pytest.raises(FileNotFoundError, match="nope.npz"):
        LinearScoreModel.load(path)


def test_truncated_file_raises_clear_value_error(model: LinearScoreModel, tmp_path: Path) -> None:
    path = tmp_path / "m.npz"
    model.save(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="not a valid model file"):
        LinearScoreModel.load(path)


@pytest.mark.parametrize(
    "content",
    [b"", b"garbage" * 100, b"PK\x03\x04" + b"\x00" * 50, b"\x93NUMPY broken header"],
)
def test_garbage_file_raises_clear_value_error(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "m.npz"
    path.write_bytes(content)
    with pytest.raises(ValueError, match="not a valid model file"):
        LinearScoreModel.load(path)


def test_single_npy_array_is_not_a_model(tmp_path: Path) -> None:
    path = tmp_path / "m.npz"
    with open(path, "wb") as f:
        np.save(f, np.zeros(3))
    with pytest.raises(ValueError, match="not a valid model file"):
        LinearScoreModel.load(path)


def test_pickled_object_array_is_refused(model: LinearScoreModel, tmp_path: Path) -> None:
    path = tmp_path / "m.npz"
    model.save(path)
    _rewrite(path, weights=lambda a: np.array([{"evil": 1}], dtype=object))
    with pytest.raises(ValueError, match="not a valid model file"):
        LinearScoreModel.load(path)


def _rewrite(path: Path, drop: tuple[str, ...] = (), **changes) -> None:
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files if k not in drop}
    for key, change in changes.items():
        arrays[key] = change(arrays.get(key))
    with open(path, "wb") as f:
        np.savez(f, **arrays)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"drop": ("platt_a",)}, r"missing key\(s\) \['platt_a'\]"),
        ({"extra": lambda a: np.zeros(2)}, r"unexpected key\(s\) \['extra'\]"),
        (
            {"format_version": lambda a: np.array(99)},
            "'format_version' is 99, expected one of 2, 3",
        ),
        ({"drop": ("target_rgb",)}, r"missing key\(s\) \['target_rgb'\]"),
        ({"target_rgb": lambda a: a[:2]}, "'target_rgb' must be 3 finite floats"),
        ({"target_rgb": lambda a: np.array([2.0, 0.0, 0.0])}, "values in \\[0, 1\\]"),
        ({"image_size": lambda a: a.astype(np.float64)}, "'image_size' must be 2 integers"),
        ({"image_size": lambda a: np.array([0, 96])}, "image_size must be a \\(width, height\\)"),
        ({"trained_with": lambda a: np.array(1.0)}, "'trained_with' must be a unicode"),
        ({"format_version": lambda a: np.array(1.0)}, "'format_version' must be an integer"),
        ({"weights": lambda a: a.astype(np.int64)}, "'weights' must be a non-empty 1-D float"),
        ({"weights": lambda a: a.reshape(2, -1)}, "'weights' must be a non-empty 1-D float"),
        ({"weights": lambda a: np.full_like(a, np.nan)}, "'weights' contains non-finite"),
        ({"dim": lambda a: np.array(5)}, "'dim' is 5 but key 'weights' has 12"),
        ({"bias": lambda a: np.array([1.0, 2.0])}, "'bias' must be a float scalar"),
        ({"platt_a": lambda a: np.array(-1.0)}, "'platt_a' is -1.0, expected > 0"),
        ({"feature": lambda a: np.array(3)}, "'feature' must be a unicode string"),
        ({"param_values": lambda a: np.zeros(1)}, "'param_values' must be a float array"),
    ],
)
def test_bad_keys_raise_value_error_naming_key(
    model: LinearScoreModel, tmp_path: Path, change: dict, match: str
) -> None:
    path = tmp_path / "m.npz"
    model.save(path)
    _rewrite(path, **change)
    with pytest.raises(ValueError, match=match) as info:
        LinearScoreModel.load(path)
    assert str(path) in str(info.value)


def test_mismatch_with_caller_expectations_raises(model: LinearScoreModel, tmp_path: Path) -> None:
    path = tmp_path / "m.npz"
    model.save(path)
    with pytest.raises(ValueError, match="'feature' is 'synthetic', expected 'hog'"):
        LinearScoreModel.load(path, feature="hog")
    with pytest.raises(ValueError, match=f"'dim' is {D}, expected 1260"):
        LinearScoreModel.load(path, dim=1260)
    with pytest.raises(ValueError, match="parameters differ"):
        LinearScoreModel.load(path, feature_params={"win_width": 32.0})


def test_known_feature_with_wrong_dimension_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="dimension 128"):
        LinearScoreModel(np.ones(5), 0.0, 1.0, 0.0, "hs")


def test_kernel_model_scores_equal_the_per_row_reference(tmp_path) -> None:
    """RBF-map model: the batched score equals exp(-gamma ||x - l||^2) summed by hand."""
    rng = np.random.default_rng(3)
    landmarks = rng.random((7, 12)).astype(np.float32)
    weights = rng.normal(size=7)
    model = LinearScoreModel(weights, -0.2, 1.3, 0.1, "custom", {}, landmarks, 0.8)
    x = rng.random((5, 12))
    expected = []
    for row in x:
        k = [np.exp(-0.8 * np.sum((row - lm.astype(np.float64)) ** 2)) for lm in landmarks]
        margin = float(np.dot(k, weights)) - 0.2
        expected.append(2.0 / (1.0 + np.exp(-(1.3 * margin + 0.1))) - 1.0)
    np.testing.assert_allclose(model.score(x), expected, atol=1e-12)
    # float32 input (what the features are) takes the float32 kernel map: same scores to
    # float32 precision, float64 out.
    scores32 = model.score(x.astype(np.float32))
    assert scores32.dtype == np.float64
    np.testing.assert_allclose(scores32, expected, atol=1e-5)
    assert model.dim == 12
    path = tmp_path / "k.npz"
    model.save(path)
    again = LinearScoreModel.load(path)
    np.testing.assert_array_equal(again.score(x), model.score(x))
    with pytest.raises(ValueError, match="landmarks must be"):
        LinearScoreModel(weights[:3], 0.0, 1.0, 0.0, "custom", {}, landmarks, 0.8)
    with pytest.raises(ValueError, match="gamma must be"):
        LinearScoreModel(weights, 0.0, 1.0, 0.0, "custom", {}, landmarks, 0.0)


def test_shipped_hog_model_float32_path_agrees_with_float64() -> None:
    """On real HOG descriptors the float32 kernel map moves no score by more than 1e-5."""
    from perception.features import hog_features
    from perception.models import load_models

    hog_model, _ = load_models()
    rng = np.random.default_rng(0)
    image = rng.integers(0, 255, (96, 128, 3), dtype=np.uint8)
    image[30:60, 40:90] = (200, 30, 30)
    boxes = np.array([[40, 30, 50, 30], [10, 10, 20, 15], [60, 40, 30, 40], [0, 0, 128, 96]])
    features = hog_features(image, boxes)
    assert features.dtype == np.float32
    np.testing.assert_allclose(
        hog_model.score(features), hog_model.score(features.astype(np.float64)), atol=1e-5
    )


def test_blas_threads_setting_is_validated_and_applied() -> None:
    from threadpoolctl import threadpool_info

    from perception.threads import set_blas_threads

    with pytest.raises(ValueError, match="threads must be an integer >= 0, got -1"):
        set_blas_threads(-1)
    set_blas_threads(1)
    blas = [p for p in threadpool_info() if p["user_api"] == "blas"]
    assert blas and all(p["num_threads"] == 1 for p in blas)


def test_opencv_threads_setting_is_validated_and_applied() -> None:
    import cv2

    from perception.threads import set_opencv_threads

    before = cv2.getNumThreads()
    with pytest.raises(ValueError, match="threads must be an integer >= 0, got 1.5"):
        set_opencv_threads(1.5)
    try:
        set_opencv_threads(1)
        assert cv2.getNumThreads() == 1
        set_opencv_threads(0)  # leaves the setting alone
        assert cv2.getNumThreads() == 1
    finally:
        cv2.setNumThreads(before)


def test_margin_cap_limits_the_score_by_hand_computed_values(tmp_path: Path) -> None:
    """score = tanh((a * min(m, cap) + b) / 2): with w = 1, bias 0, a = 2, b = -1, cap = 1
    the margins 0.5, 1, 3 and -4 give tanh(0), tanh(0.5), tanh(0.5) and tanh(-4.5)."""
    capped = LinearScoreModel(
        weights=np.array([1.0]),
        bias=0.0,
        platt_a=2.0,
        platt_b=-1.0,
        feature="synthetic",
        margin_cap=1.0,
    )
    x = np.array([[0.5], [1.0], [3.0], [-4.0]])
    expected = [0.0, math.tanh(0.5), math.tanh(0.5), math.tanh(-4.5)]
    np.testing.assert_allclose(capped.score(x), expected, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(capped.margin(x), x[:, 0])  # the margin itself is not capped
    uncapped = LinearScoreModel(
        weights=np.array([1.0]), bias=0.0, platt_a=2.0, platt_b=-1.0, feature="synthetic"
    )
    assert uncapped.margin_cap == math.inf
    assert uncapped.score(x)[2] == pytest.approx(math.tanh(2.5), abs=1e-15)
    # saved and loaded exactly; a file written before the key existed loads uncapped
    path = tmp_path / "m.npz"
    capped.save(path)
    assert LinearScoreModel.load(path).margin_cap == 1.0
    _rewrite(path, drop=("margin_cap",))
    assert LinearScoreModel.load(path).margin_cap == math.inf
    with pytest.raises(ValueError, match="margin_cap"):
        LinearScoreModel(
            weights=np.array([1.0]),
            bias=0.0,
            platt_a=1.0,
            platt_b=0.0,
            feature="synthetic",
            margin_cap=float("nan"),
        )


def test_calibrate_with_a_margin_cap_fits_the_sigmoid_on_capped_margins() -> None:
    from perception.classifier import calibrate

    x, y = _blobs(300, seed=3)
    base = train_linear_svm(x, y, seed=0, feature="synthetic")
    capped = calibrate(base, x, y, balanced=False, margin_cap=0.5)
    a, b = _fit_platt(np.minimum(base.margin(x), 0.5), y)
    assert (capped.platt_a, capped.platt_b, capped.margin_cap) == (a, b, 0.5)
    top = x[base.margin(x) > 0.5]  # every margin above the cap has the same score
    np.testing.assert_allclose(capped.score(top), math.tanh((a * 0.5 + b) / 2), atol=1e-15)
    assert calibrate(capped, x, y).margin_cap == 0.5  # None keeps the model's cap


BLUE = TargetSpec((0.1, 0.3, 0.85), (160, 120), '{"scenario": "hard"}')


def test_the_target_spec_is_saved_and_read_back(model: LinearScoreModel, tmp_path: Path) -> None:
    import dataclasses

    blue = dataclasses.replace(model, target=BLUE)
    path = tmp_path / "m.npz"
    blue.save(path)
    with np.load(path, allow_pickle=False) as data:
        assert int(data["format_version"]) == MODEL_FORMAT_VERSION == 3
        np.testing.assert_array_equal(data["target_rgb"], [0.1, 0.3, 0.85])
        np.testing.assert_array_equal(data["image_size"], [160, 120])
    loaded = LinearScoreModel.load(path)
    assert loaded.target == BLUE and loaded.target.hue_anchor == 112
    # a model built without a target is of the default one: the red car on 128 x 96
    assert model.target == TargetSpec() and model.target.image_size == (128, 96)


def test_a_version_2_file_loads_as_the_default_target(model: LinearScoreModel, tmp_path) -> None:
    path = tmp_path / "m.npz"
    model.save(path)
    # a file as version 2 wrote it: no target keys
    _rewrite(
        path, ("target_rgb", "image_size", "trained_with"), format_version=lambda a: np.array(2)
    )
    old = LinearScoreModel.load(path)
    assert old.target == TargetSpec()
    np.testing.assert_array_equal(old.weights, model.weights)
    # ... and a version 2 file may not carry them
    model.save(path)
    _rewrite(path, format_version=lambda a: np.array(2))
    with pytest.raises(ValueError, match=r"unexpected key\(s\) \['image_size', 'target_rgb'"):
        LinearScoreModel.load(path)


def test_an_hs_model_records_its_targets_hue_offset(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    x = rng.random((60, HS_DIM))
    y = np.arange(60) % 2
    hs = train_linear_svm(x, y, seed=0, feature="hs", target=BLUE)
    # blue's hue is 112 (OpenCV units): (6 - 112) mod 180 = 74 centres bin 0 on it
    assert hs.feature_params["hue_offset"] == 74.0 == hs_hue_offset(112)
    path = tmp_path / "hs.npz"
    hs.save(path)
    assert LinearScoreModel.load(path, feature="hs").feature_params["hue_offset"] == 74.0
    # the offset of another target is refused, on construction and on load
    with pytest.raises(ValueError, match="'hue_offset'\\] is 6, but the target"):
        LinearScoreModel(hs.weights, 0.0, 1.0, 0.0, "hs", feature_parameters("hs"), target=BLUE)
    _rewrite(path, target_rgb=lambda a: np.array([0.85, 0.12, 0.1]))
    with pytest.raises(ValueError, match=r"'hue_offset': \(74.0, 6.0\)"):
        LinearScoreModel.load(path, feature="hs")
