"""Per-feature linear SVM with a calibrated signed score ``d_{j,k}(z)`` in [-1, 1].

The paper measures every feature k of a candidate region z with an SVM [15] and fuses the
results with eq (1), ``d_j(z) = sum_k lambda_{j,k} d_{j,k}(z)``. The fusion weights of eq (15)
use the ratio ``d_{j,k} / d_j``, so the per-feature results must be on one common scale;
this module makes them calibrated probabilities mapped to [-1, 1]:

- margin ``m = w . x + b`` of a linear SVM (scikit-learn ``LinearSVC``, squared hinge) trained
  on standardised features; the standardisation is folded into ``w`` and ``b``, so inference
  needs the raw features only;
- Platt scaling (Platt 1999, with the Newton method of Lin, Lin & Weng 2007):
  ``p = P(target | x) = sigmoid(a * m + c)`` with ``a > 0``, fitted on out-of-fold margins
  (stratified K-fold cross-validation over the training data) with Platt's smoothed targets;
- signed score ``s = 2 p - 1 = tanh((a * m + c) / 2)`` in [-1, 1]: ``s > 0`` is the feature's
  vote "target", ``s < 0`` "not target", ``|s|`` its certainty.

Labels: ``y`` holds either {0, 1} or {-1, 1}; 1 is the target in both cases.

Model files are ``.npz`` archives of plain arrays (no pickle), see ``LinearScoreModel.save``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import types
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from perception.features import HOG_DIM, HS_DIM, feature_parameters, hs_hue_offset
from perception.target import TargetSpec

__all__ = [
    "MODEL_FORMAT_VERSION",
    "READABLE_FORMAT_VERSIONS",
    "LinearScoreModel",
    "train_linear_svm",
]

MODEL_FORMAT_VERSION: int = 3
"""Version of the ``.npz`` layout written by ``LinearScoreModel.save`` (3: the target spec,
``target_rgb``, ``image_size`` and ``trained_with``, beside the version 2 keys)."""
READABLE_FORMAT_VERSIONS: tuple[int, ...] = (2, 3)
"""Versions ``LinearScoreModel.load`` reads. A version 2 file records no target: it was
made before a target could be chosen, for the default red car on 128 x 96 images, and it
loads with that spec (``TargetSpec()``)."""

_NAME_LEN = 32  # fixed width of the unicode arrays in a model file
_KNOWN_DIMS = {"hog": HOG_DIM, "hs": HS_DIM}
_MODEL_KEYS = (
    "format_version",
    "feature",
    "weights",
    "bias",
    "platt_a",
    "platt_b",
    "dim",
    "param_names",
    "param_values",
    "landmarks",
    "gamma",
    "margin_cap",
)
# Keys a model file may lack (files written before the key existed): their default values.
_OPTIONAL_KEYS = {"margin_cap": math.inf}
# The target spec's keys (format version 3).
_TARGET_KEYS = ("target_rgb", "image_size", "trained_with")


@dataclasses.dataclass(frozen=True, eq=False)
class LinearScoreModel:
    """A trained linear scorer for one feature.

    Attributes:
        weights: ``(D,)`` float64 weights on the raw (unstandardised) feature vector.
        bias: SVM bias, so the margin is ``m = X @ weights + bias``.
        platt_a: Platt slope ``a > 0``.
        platt_b: Platt offset, so ``p = sigmoid(platt_a * m + platt_b)``.
        feature: feature name, ``"hog"`` or ``"hs"`` for the extractors of
            ``perception.features`` (any other short name is allowed for custom features).
        feature_params: extraction parameters as numbers (``features.feature_parameters``).
        margin_cap: margins above it count as ``margin_cap`` in the score (``+inf``: no
            cap). A feature that cannot tell the target from its look-alikes (HOG and the
            target's shape twins, H-S and its colour twins) has no more evidence to give
            beyond some margin; without the cap, Platt's single slope is a compromise
            between its confident "no" and its bounded "yes", and its "yes" can outvote the
            other feature's "no" in the equal-weight sum.
        target: what the model was trained for (target colour, image size); an H-S model's
            ``hue_offset`` parameter must be the one of its target
            (``features.hs_hue_offset`` of its hue anchor).
    """

    weights: NDArray[np.float64]
    bias: float
    platt_a: float
    platt_b: float
    feature: str
    feature_params: Mapping[str, float] = dataclasses.field(default_factory=dict)
    landmarks: NDArray[np.float32] | None = None
    gamma: float = 0.0
    margin_cap: float = math.inf
    target: TargetSpec = dataclasses.field(default_factory=TargetSpec)

    def __post_init__(self) -> None:
        if not isinstance(self.target, TargetSpec):
            raise ValueError(f"target must be a perception.target.TargetSpec, got {self.target!r}")
        cap = self.margin_cap
        if (
            isinstance(cap, bool)
            or not isinstance(cap, (int, float, np.floating))
            or math.isnan(cap)
            or cap == -math.inf
        ):
            raise ValueError(f"margin_cap must be a real number or +inf, got {cap!r}")
        object.__setattr__(self, "margin_cap", float(cap))
        if self.landmarks is not None:
            marks = np.array(self.landmarks, dtype=np.float32)
            if (
                marks.ndim != 2
                or marks.shape[0] != np.asarray(self.weights).size
                or not np.isfinite(marks).all()
            ):
                raise ValueError(
                    f"landmarks must be a finite (M, D) array with M = len(weights) = "
                    f"{np.asarray(self.weights).size}, got shape {marks.shape}"
                )
            if isinstance(self.gamma, bool) or not (math.isfinite(self.gamma) and self.gamma > 0):
                raise ValueError(
                    f"gamma must be a finite number > 0 with landmarks, got {self.gamma!r}"
                )
            marks.setflags(write=False)
            object.__setattr__(self, "landmarks", marks)
            # Converted once, in both precisions (see ``margin``).
            marks_t = np.ascontiguousarray(marks.T, dtype=np.float64)
            landmark_sq = (marks.astype(np.float64) ** 2).sum(axis=1)
            object.__setattr__(self, "_landmarks_t", marks_t)
            object.__setattr__(self, "_landmark_sq", landmark_sq)
            object.__setattr__(self, "_landmarks_t32", marks_t.astype(np.float32))
            object.__setattr__(self, "_landmark_sq32", landmark_sq.astype(np.float32))
            object.__setattr__(self, "gamma", float(self.gamma))
        weights = np.array(self.weights, dtype=np.float64)  # private copy
        if weights.ndim != 1 or weights.size == 0:
            raise ValueError(f"weights must be a non-empty 1-D array, got shape {weights.shape}")
        if not np.isfinite(weights).all():
            raise ValueError("weights must be finite")
        weights.setflags(write=False)
        object.__setattr__(self, "weights", weights)
        for name in ("bias", "platt_a", "platt_b"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
                raise ValueError(f"{name} must be a real number, got {value!r}")
            if not math.isfinite(float(value)):
                raise ValueError(f"{name} must be finite, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.platt_a <= 0.0:
            raise ValueError(
                f"platt_a must be > 0 (score increasing with the margin), got {self.platt_a!r}"
            )
        if not isinstance(self.feature, str) or not 0 < len(self.feature) <= _NAME_LEN:
            raise ValueError(
                f"feature must be a non-empty string of at most {_NAME_LEN} characters, "
                f"got {self.feature!r}"
            )
        known_dim = _KNOWN_DIMS.get(self.feature)
        if known_dim is not None and self.dim != known_dim:
            raise ValueError(
                f"the model takes {self.dim} features but feature {self.feature!r} "
                f"has dimension {known_dim}"
            )
        params: dict[str, float] = {}
        for key, value in dict(self.feature_params).items():
            if not isinstance(key, str) or not 0 < len(key) <= _NAME_LEN:
                raise ValueError(
                    f"feature_params keys must be strings of 1-{_NAME_LEN} characters, got {key!r}"
                )
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
                raise ValueError(f"feature_params[{key!r}] must be a number, got {value!r}")
            params[key] = float(value)
        if self.feature == "hs" and "hue_offset" in params:
            offset = hs_hue_offset(self.target.hue_anchor)
            if params["hue_offset"] != offset:
                raise ValueError(
                    f"feature_params['hue_offset'] is {params['hue_offset']:g}, but the target "
                    f"{self.target.rgb} (hue anchor {self.target.hue_anchor}) needs {offset}"
                )
        object.__setattr__(self, "feature_params", types.MappingProxyType(params))

    @property
    def dim(self) -> int:
        """Feature dimension D."""
        if self.landmarks is not None:
            return int(self.landmarks.shape[1])
        return int(np.asarray(self.weights).size)

    def _check_x(self, x: ArrayLike) -> NDArray[Any]:
        arr = np.asarray(x)
        if arr.ndim != 2 or arr.shape[1] != self.dim:
            raise ValueError(
                f"X must have shape (N, {self.dim}) for feature {self.feature!r}, "
                f"got shape {arr.shape}"
            )
        return arr

    def margin(self, x: ArrayLike) -> NDArray[np.float64]:
        """SVM margins of ``X`` ``(N, D)``, shape ``(N,)``: ``X @ weights + bias``, or with
        landmarks ``K @ weights + bias`` where ``K[n, m] = exp(-gamma ||x_n - l_m||^2)``
        (an RBF kernel map; still one matrix product for the whole batch).

        The kernel map runs in float32 for float32 ``X`` (what ``perception.features``
        returns; the landmarks are stored in float32), which halves the cost of the
        product, and in float64 for any other dtype. The float32 squared distances carry an
        absolute error of about ``1e-7 (||x||^2 + ||l||^2)``, far below what moves a score.
        The margins are float64 either way."""
        xa = self._check_x(x)
        if self.landmarks is None:
            return xa @ self.weights + self.bias
        if xa.dtype == np.float32:
            marks_t, marks_sq = self._landmarks_t32, self._landmark_sq32
        else:
            xa = xa.astype(np.float64, copy=False)
            marks_t, marks_sq = self._landmarks_t, self._landmark_sq
        sq = (xa * xa).sum(axis=1)[:, None] + marks_sq[None, :]
        sq -= 2.0 * (xa @ marks_t)  # one product for the whole batch
        np.maximum(sq, 0.0, out=sq)
        sq *= -self.gamma
        return np.exp(sq, out=sq) @ self.weights + self.bias

    def probability(self, x: ArrayLike) -> NDArray[np.float64]:
        """Calibrated ``P(target | x)`` of ``X`` ``(N, D)``, shape ``(N,)``."""
        return 0.5 * (self.score(x) + 1.0)

    def score(self, x: ArrayLike) -> NDArray[np.float64]:
        """Calibrated signed scores ``d_{j,k}(z) = 2 p - 1`` in [-1, 1] of ``X`` ``(N, D)``.

        One matrix-vector product plus an elementwise ``tanh``
        (``2 sigmoid(t) - 1 = tanh(t / 2)``, which cannot overflow) of
        ``platt_a * min(margin, margin_cap) + platt_b``.

        Args:
            x: features ``(N, D)``, any real dtype.

        Returns:
            ``(N,)`` float64 scores.

        Raises:
            ValueError: if ``x`` is not ``(N, D)``.
        """
        t = self.margin(x)
        if self.margin_cap < math.inf:
            np.minimum(t, self.margin_cap, out=t)
        t *= self.platt_a
        t += self.platt_b
        t *= 0.5
        return np.tanh(t, out=t)

    # ------------------------------------------------------------------ persistence

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the model to ``path`` as an uncompressed ``.npz`` of plain arrays.

        Keys: ``format_version`` (int64 scalar), ``feature`` (``<U32`` scalar), ``weights``
        (float64 ``(D,)``), ``bias``, ``platt_a``, ``platt_b`` (float64 scalars), ``dim``
        (int64 scalar), ``param_names`` (``<U32`` ``(P,)``), ``param_values`` (float64
        ``(P,)``), ``landmarks``, ``gamma``, ``margin_cap`` (float64 scalar, may be inf;
        files without it load with ``+inf``), and the target spec: ``target_rgb`` (float64
        ``(3,)``), ``image_size`` (int64 ``(2,)``: width, height), ``trained_with``
        (unicode scalar). The file is written to a temporary name and
        renamed, so a crash never leaves half a model behind. ``path`` is used as given
        (no ``.npz`` is appended).
        """
        path = os.fspath(path)
        names = list(self.feature_params)
        arrays = {
            "format_version": np.array(MODEL_FORMAT_VERSION, dtype=np.int64),
            "feature": np.array(self.feature, dtype=f"<U{_NAME_LEN}"),
            "weights": self.weights,
            "bias": np.array(self.bias, dtype=np.float64),
            "platt_a": np.array(self.platt_a, dtype=np.float64),
            "platt_b": np.array(self.platt_b, dtype=np.float64),
            "dim": np.array(self.dim, dtype=np.int64),
            "param_names": np.array(names, dtype=f"<U{_NAME_LEN}"),
            "param_values": np.array([self.feature_params[n] for n in names], dtype=np.float64),
            "landmarks": np.zeros((0, 0), np.float32) if self.landmarks is None else self.landmarks,
            "gamma": np.array(self.gamma, dtype=np.float64),
            "margin_cap": np.array(self.margin_cap, dtype=np.float64),
            "target_rgb": np.array(self.target.rgb, dtype=np.float64),
            "image_size": np.array(self.target.image_size, dtype=np.int64),
            "trained_with": np.array(self.target.trained_with, dtype=np.str_),
        }
        tmp = f"{path}.tmp{os.getpid()}"
        try:
            with open(tmp, "wb") as f:
                np.savez(f, **arrays)
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.remove(tmp)

    @classmethod
    def load(
        cls,
        path: str | os.PathLike[str],
        *,
        feature: str | None = None,
        dim: int | None = None,
        feature_params: Mapping[str, float] | None = None,
    ) -> LinearScoreModel:
        """Read and validate a model written by ``save`` (never unpickles).

        Args:
            path: the ``.npz`` file.
            feature: expected feature name, or None to accept any.
            dim: expected feature dimension, or None (for ``"hog"``/``"hs"`` the dimension is
                always checked against the extractor).
            feature_params: expected extraction parameters; None means the current
                parameters of ``perception.features`` for ``"hog"``/``"hs"`` (for ``"hs"``
                with the hue offset of the file's target) and no check for other features.

        Returns:
            The model.

        Raises:
            FileNotFoundError: ``path`` does not exist.
            ValueError: the file is not a valid model file, or a key is missing or has a bad
                dtype, shape or value, or the model does not match the expectations.
        """
        path = os.fspath(path)
        if not os.path.exists(path):
            raise FileNotFoundError(f"model file not found: {path!r}")
        raw = _read_npz(path)
        try:
            return cls._from_arrays(raw, feature=feature, dim=dim, feature_params=feature_params)
        except ValueError as err:
            raise ValueError(f"model file {path!r}: {err}") from None

    @classmethod
    def _from_arrays(
        cls,
        raw: dict[str, NDArray[Any]],
        *,
        feature: str | None,
        dim: int | None,
        feature_params: Mapping[str, float] | None,
    ) -> LinearScoreModel:
        version = _scalar(raw, "format_version", "iu") if "format_version" in raw else None
        if version is not None and version not in READABLE_FORMAT_VERSIONS:
            raise ValueError(
                f"key 'format_version' is {version}, expected one of "
                f"{', '.join(map(str, READABLE_FORMAT_VERSIONS))} (this version writes "
                f"{MODEL_FORMAT_VERSION})"
            )
        keys = _MODEL_KEYS + (() if version == 2 else _TARGET_KEYS)
        missing = [k for k in keys if k not in raw and k not in _OPTIONAL_KEYS]
        if missing:
            raise ValueError(
                f"missing key(s) {missing}; a version {version or MODEL_FORMAT_VERSION} model "
                f"file has keys {list(keys)}"
            )
        extra = sorted(set(raw) - set(keys))
        if extra:
            raise ValueError(
                f"unexpected key(s) {extra}; a version {version} model file has keys {list(keys)}"
            )
        target = TargetSpec() if version == 2 else _target_spec(raw)
        name = str(_scalar(raw, "feature", "U"))
        if feature is not None and name != feature:
            raise ValueError(f"key 'feature' is {name!r}, expected {feature!r}")

        weights = raw["weights"]
        if weights.dtype.kind != "f" or weights.ndim != 1 or weights.size == 0:
            raise ValueError(
                f"key 'weights' must be a non-empty 1-D float array, "
                f"got dtype {weights.dtype} and shape {weights.shape}"
            )
        if not np.isfinite(weights).all():
            raise ValueError("key 'weights' contains non-finite values")
        stored_dim = _scalar(raw, "dim", "iu")
        landmarks = raw["landmarks"]
        if landmarks.dtype.kind != "f" or landmarks.ndim != 2:
            raise ValueError(
                f"key 'landmarks' must be a 2-D float array, got dtype "
                f"{landmarks.dtype} and shape {landmarks.shape}"
            )
        gamma = float(_scalar(raw, "gamma", "f"))
        kernel = landmarks.size > 0
        if kernel:
            if landmarks.shape != (weights.size, stored_dim) or not np.isfinite(landmarks).all():
                raise ValueError(
                    f"key 'landmarks' must be finite with shape ({weights.size}, "
                    f"{stored_dim}), got shape {landmarks.shape}"
                )
            if not (math.isfinite(gamma) and gamma > 0):
                raise ValueError(f"key 'gamma' is {gamma}, expected a finite number > 0")
        elif stored_dim != weights.size:
            raise ValueError(
                f"key 'dim' is {stored_dim} but key 'weights' has {weights.size} entries"
            )
        expected_dims = {d for d in (dim, _KNOWN_DIMS.get(name)) if d is not None}
        for expected in sorted(expected_dims):
            if stored_dim != expected:
                raise ValueError(
                    f"key 'dim' is {stored_dim}, expected {expected} for feature {name!r}"
                )

        margin_cap = (
            float(_scalar(raw, "margin_cap", "f"))
            if "margin_cap" in raw
            else _OPTIONAL_KEYS["margin_cap"]
        )
        if math.isnan(margin_cap) or margin_cap == -math.inf:
            raise ValueError(f"key 'margin_cap' is {margin_cap}, expected a number or +inf")
        scalars = {}
        for key in ("bias", "platt_a", "platt_b"):
            value = float(_scalar(raw, key, "f"))
            if not math.isfinite(value):
                raise ValueError(f"key {key!r} is {value}, expected a finite number")
            scalars[key] = value
        if scalars["platt_a"] <= 0.0:
            raise ValueError(f"key 'platt_a' is {scalars['platt_a']}, expected > 0")

        names, values = raw["param_names"], raw["param_values"]
        if names.dtype.kind != "U" or names.ndim != 1:
            raise ValueError(
                f"key 'param_names' must be a 1-D unicode array, "
                f"got dtype {names.dtype} and shape {names.shape}"
            )
        if values.dtype.kind != "f" or values.shape != names.shape:
            raise ValueError(
                f"key 'param_values' must be a float array of shape {names.shape}, "
                f"got dtype {values.dtype} and shape {values.shape}"
            )
        params = {str(n): float(v) for n, v in zip(names.tolist(), values.tolist(), strict=True)}
        if feature_params is None and name in _KNOWN_DIMS:
            feature_params = feature_parameters(name, hs_hue_offset(target.hue_anchor))
        if feature_params is not None:
            expected_params = {str(k): float(v) for k, v in feature_params.items()}
            if params != expected_params:
                diff = sorted(
                    k
                    for k in set(params) | set(expected_params)
                    if params.get(k) != expected_params.get(k)
                )
                shown = {k: (params.get(k), expected_params.get(k)) for k in diff}
                raise ValueError(
                    "key 'param_names'/'param_values': feature-extraction parameters differ "
                    f"from the expected ones (name: (stored, expected)) {shown}"
                )
        return cls(
            weights=weights.astype(np.float64),
            bias=scalars["bias"],
            platt_a=scalars["platt_a"],
            platt_b=scalars["platt_b"],
            feature=name,
            feature_params=params,
            landmarks=landmarks.astype(np.float32) if kernel else None,
            gamma=gamma if kernel else 0.0,
            margin_cap=margin_cap,
            target=target,
        )


def _target_spec(raw: Mapping[str, NDArray[Any]]) -> TargetSpec:
    """The target spec of a version 3 file's arrays."""
    rgb, size = raw["target_rgb"], raw["image_size"]
    if rgb.dtype.kind != "f" or rgb.shape != (3,) or not np.isfinite(rgb).all():
        raise ValueError(
            f"key 'target_rgb' must be 3 finite floats, got dtype {rgb.dtype} and shape {rgb.shape}"
        )
    if size.dtype.kind not in "iu" or size.shape != (2,):
        raise ValueError(
            f"key 'image_size' must be 2 integers (width, height), got dtype {size.dtype} "
            f"and shape {size.shape}"
        )
    trained_with = str(_scalar(raw, "trained_with", "U"))
    try:
        return TargetSpec(tuple(rgb.tolist()), tuple(size.tolist()), trained_with)
    except ValueError as err:
        raise ValueError(f"keys 'target_rgb'/'image_size': {err}") from None


def _read_npz(path: str) -> dict[str, NDArray[Any]]:
    """All arrays of an ``.npz`` file, with any low-level failure turned into one ValueError."""
    try:
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise ValueError("it holds a single .npy array, not an .npz archive")
        with data:
            arrays = {key: data[key] for key in data.files}
        for key, value in arrays.items():
            if not isinstance(value, np.ndarray):  # numpy returns raw bytes for non-.npy
                raise ValueError(f"member {key!r} is not a .npy array")
        return arrays
    # Parsing a damaged file can fail inside zipfile, zlib or numpy's format reader with
    # many exception types; the caller only needs to know that this is not a model file.
    except Exception as err:
        raise ValueError(
            f"{path!r} is not a valid model file ({type(err).__name__}: {err})"
        ) from None


def _scalar(raw: Mapping[str, NDArray[Any]], key: str, kinds: str) -> Any:
    """The value of a 0-d array whose dtype kind is one of ``kinds`` ("iu", "f" or "U")."""
    arr = raw[key]
    if arr.shape != () or arr.dtype.kind not in kinds:
        wanted = {"iu": "an integer", "f": "a float", "U": "a unicode string"}[kinds]
        raise ValueError(
            f"key {key!r} must be {wanted} scalar, got dtype {arr.dtype} and shape {arr.shape}"
        )
    return arr.item()


# ---------------------------------------------------------------------- training


def _labels_to_01(y: ArrayLike, n: int) -> NDArray[np.int64]:
    arr = np.asarray(y)
    if arr.shape != (n,):
        raise ValueError(f"y must have shape ({n},) to match X, got shape {arr.shape}")
    if arr.dtype.kind not in "iufb":
        raise ValueError(f"y must hold numbers in {{0, 1}} or {{-1, 1}}, got dtype {arr.dtype}")
    values = set(np.unique(arr).tolist())
    if values <= {0, 1}:
        out = arr.astype(np.int64)
    elif values <= {-1, 1}:
        out = (arr > 0).astype(np.int64)
    else:
        raise ValueError(
            f"y must hold labels in {{0, 1}} or {{-1, 1}} (1 = target), got values {sorted(values)}"
        )
    return out


def _fit_platt(margins: NDArray[np.float64], y01: NDArray[np.int64]) -> tuple[float, float]:
    """Platt's sigmoid ``p = sigmoid(a m + c)`` by Newton's method with backtracking.

    Minimises the cross-entropy against Platt's smoothed targets
    ``t+ = (N+ + 1) / (N+ + 2)``, ``t- = 1 / (N- + 2)``, which keeps ``a`` finite on separable
    data (Lin, Lin & Weng 2007, "A note on Platt's probabilistic outputs", Algorithm 1, in
    the sign convention p = sigmoid(+a m + c)).
    """
    n_pos = int(y01.sum())
    n_neg = int(y01.size - n_pos)
    t = np.where(y01 == 1, (n_pos + 1.0) / (n_pos + 2.0), 1.0 / (n_neg + 2.0))
    m = margins.astype(np.float64)

    def loss(a: float, c: float) -> float:
        f = a * m + c
        # sum of -t log p - (1 - t) log(1 - p), written stably: log(1 + e^f) - t f
        return float(np.sum(np.logaddexp(0.0, f) - t * f))

    a, c = 0.0, math.log((n_pos + 1.0) / (n_neg + 1.0))
    current = loss(a, c)
    for _ in range(100):
        p = 0.5 * (np.tanh(0.5 * (a * m + c)) + 1.0)
        g = p - t
        grad_a, grad_c = float(g @ m), float(g.sum())
        if max(abs(grad_a), abs(grad_c)) < 1e-9:
            break
        h = p * (1.0 - p)
        # a tiny ridge keeps the 2 x 2 Hessian invertible when all p saturate
        h_aa, h_ac, h_cc = float(h @ (m * m)) + 1e-12, float(h @ m), float(h.sum()) + 1e-12
        det = h_aa * h_cc - h_ac * h_ac
        d_a = -(h_cc * grad_a - h_ac * grad_c) / det
        d_c = -(h_aa * grad_c - h_ac * grad_a) / det
        slope = grad_a * d_a + grad_c * d_c  # < 0 for a descent direction
        step, new = 1.0, current
        while step >= 1e-10:
            new = loss(a + step * d_a, c + step * d_c)
            if new <= current + 1e-4 * step * slope:
                break
            step *= 0.5
        else:
            break  # no decrease possible: at the minimum up to rounding
        a, c = a + step * d_a, c + step * d_c
        converged = current - new < 1e-12 * max(1.0, abs(current))
        current = new
        if converged:
            break
    return a, c


def _fit_svm(
    x: NDArray[np.float64], y01: NDArray[np.int64], c: float, seed: int, max_iter: int
) -> tuple[NDArray[np.float64], float]:
    """LinearSVC on standardised features, folded back to raw-feature weights and bias."""
    import warnings

    from sklearn.exceptions import ConvergenceWarning
    from sklearn.svm import LinearSVC

    mean = x.mean(axis=0)
    scale = x.std(axis=0)
    scale[scale < 1e-12] = 1.0  # constant feature: leave it unscaled (its weight goes to 0)
    xs = (x - mean) / scale
    svm = LinearSVC(C=c, loss="squared_hinge", dual="auto", random_state=seed, max_iter=max_iter)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        svm.fit(xs, y01)
    coef = svm.coef_.ravel().astype(np.float64)
    weights = coef / scale
    bias = float(svm.intercept_[0]) - float(weights @ mean)
    return weights, bias


def train_linear_svm(
    x: ArrayLike,
    y: ArrayLike,
    *,
    seed: int,
    C: float = 0.1,
    feature: str | None = None,
    feature_params: Mapping[str, float] | None = None,
    calibration_folds: int = 3,
    max_iter: int = 5000,
    target: TargetSpec | None = None,
) -> LinearScoreModel:
    """Train one feature's linear SVM and its Platt calibration.

    Steps: (1) stratified ``calibration_folds``-fold split (shuffled with ``seed``); an SVM
    trained on the other folds gives every sample an out-of-fold margin; (2) Platt's sigmoid
    is fitted on those margins; (3) the final SVM is trained on all samples. Each SVM is a
    ``LinearSVC`` (squared hinge loss, L2 penalty) on features standardised with the training
    mean and standard deviation; the standardisation is folded into the returned weights.

    Args:
        x: training features ``(N, D)``.
        y: labels ``(N,)`` in {0, 1} or {-1, 1}; 1 is the target.
        seed: seed of the fold split and of liblinear's coordinate order; the same seed and
            data give the same model.
        C: SVM regularisation (> 0; smaller is stronger regularisation).
        feature: ``"hog"``, ``"hs"`` or a custom name; None infers ``"hog"``/``"hs"`` from D.
        feature_params: extraction parameters to store; None takes
            ``features.feature_parameters(feature)`` for ``"hog"``/``"hs"`` (with the
            target's hue offset) and ``{}`` otherwise.
        calibration_folds: folds for the out-of-fold margins (>= 2); every class needs at
            least this many samples.
        max_iter: iteration limit of liblinear.
        target: what the training data shows (None: the default ``TargetSpec()``).

    Returns:
        The trained ``LinearScoreModel``.

    Raises:
        ValueError: bad shapes, labels, hyper-parameters, or a classifier that does not
            separate the classes better than chance on held-out data.
    """
    from sklearn.model_selection import StratifiedKFold

    xa = np.asarray(x, dtype=np.float64)
    if xa.ndim != 2 or xa.shape[0] == 0 or xa.shape[1] == 0:
        raise ValueError(f"X must be a non-empty 2-D array (N, D), got shape {xa.shape}")
    if not np.isfinite(xa).all():
        raise ValueError("X must be finite")
    y01 = _labels_to_01(y, xa.shape[0])
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if isinstance(C, bool) or not isinstance(C, (int, float)) or not 0 < C < math.inf:
        raise ValueError(f"C must be a finite number > 0, got {C!r}")
    if (
        isinstance(calibration_folds, bool)
        or not isinstance(calibration_folds, int)
        or calibration_folds < 2
    ):
        raise ValueError(f"calibration_folds must be an integer >= 2, got {calibration_folds!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 1:
        raise ValueError(f"max_iter must be a positive integer, got {max_iter!r}")
    counts = np.bincount(y01, minlength=2)
    if counts.min() < calibration_folds:
        raise ValueError(
            f"y must have at least calibration_folds={calibration_folds} samples of each "
            f"class, got {int(counts[0])} negatives and {int(counts[1])} positives"
        )
    dim = xa.shape[1]
    if feature is None:
        inferred = [name for name, d in _KNOWN_DIMS.items() if d == dim]
        if not inferred:
            raise ValueError(
                f"feature=None infers the feature from D, but D={dim} is neither "
                f"HOG_DIM={HOG_DIM} nor HS_DIM={HS_DIM}; pass feature="
            )
        feature = inferred[0]
    if feature in _KNOWN_DIMS and dim != _KNOWN_DIMS[feature]:
        raise ValueError(
            f"X has D={dim} columns but feature {feature!r} has dimension {_KNOWN_DIMS[feature]}"
        )
    target = TargetSpec() if target is None else target
    if feature_params is None:
        feature_params = _default_params(feature, target)

    seed = int(seed)
    margins = np.empty(xa.shape[0], dtype=np.float64)
    folds = StratifiedKFold(n_splits=calibration_folds, shuffle=True, random_state=seed)
    for fit_idx, held_idx in folds.split(xa, y01):
        w, b = _fit_svm(xa[fit_idx], y01[fit_idx], float(C), seed, max_iter)
        margins[held_idx] = xa[held_idx] @ w + b
    platt_a, platt_b = _fit_platt(margins, y01)
    if not platt_a > 0.0:
        raise ValueError(
            "the SVM margins do not separate the classes on held-out data (fitted Platt "
            f"slope a = {platt_a:.3g} <= 0); check X and y"
        )
    weights, bias = _fit_svm(xa, y01, float(C), seed, max_iter)
    return LinearScoreModel(
        weights=weights,
        bias=bias,
        platt_a=platt_a,
        platt_b=platt_b,
        feature=feature,
        feature_params=feature_params,
        target=target,
    )


def _default_params(feature: str, target: TargetSpec) -> dict[str, float]:
    """The extraction parameters of a known feature for ``target``; ``{}`` for others."""
    if feature not in _KNOWN_DIMS:
        return {}
    return feature_parameters(feature, hs_hue_offset(target.hue_anchor))


def calibrate(
    model: LinearScoreModel,
    x: ArrayLike,
    y: ArrayLike,
    *,
    balanced: bool = True,
    margin_cap: float | None = None,
) -> LinearScoreModel:
    """Refit a model's Platt sigmoid on held-out data ``(x, y)``, keeping its SVM.

    This separates what the SVM learns (its direction: e.g. "car shape" for HOG) from what
    the score means (evidence for the target): the sigmoid is fitted on labels ``y`` (1 =
    target) that may differ from the SVM's training labels.

    With ``balanced`` the fitted offset is moved from the data's class balance to equal
    priors, ``b' = b - log(n_pos / n_neg)``: the calibrated score ``2 p - 1`` then has
    ``p = L / (1 + L)`` with ``L`` the feature's likelihood ratio, so its sign says whether
    the feature's evidence favours the target regardless of how common each class is.

    Args:
        model: a trained model (its weights and bias are kept).
        x: held-out features ``(N, D)``.
        y: held-out labels ``(N,)`` in {0, 1} or {-1, 1}.
        balanced: move the offset to equal class priors.
        margin_cap: the model's new ``margin_cap`` (the sigmoid is fitted on the capped
            margins ``min(m, margin_cap)``); None keeps the model's own.

    Returns:
        A new ``LinearScoreModel`` with the refitted ``platt_a``, ``platt_b`` (and
        ``margin_cap``).

    Raises:
        ValueError: bad shapes or labels, a single class, or margins that do not rank the
            classes (fitted slope <= 0).
    """
    xa = model._check_x(x)
    y01 = _labels_to_01(y, xa.shape[0])
    counts = np.bincount(y01, minlength=2)
    if counts.min() == 0:
        raise ValueError(
            f"y must contain both classes, got {int(counts[0])} negatives and "
            f"{int(counts[1])} positives"
        )
    cap = model.margin_cap if margin_cap is None else margin_cap
    model = dataclasses.replace(model, margin_cap=cap)  # validates the cap
    a, b = _fit_platt(np.minimum(model.margin(xa), model.margin_cap), y01)
    if not a > 0.0:
        raise ValueError(f"the margins do not rank the classes (fitted Platt slope {a:.3g} <= 0)")
    if balanced:
        b -= math.log(counts[1] / counts[0])
    return dataclasses.replace(model, platt_a=a, platt_b=b)


def fit_linear_svm(
    x: ArrayLike,
    y: ArrayLike,
    *,
    seed: int,
    C: float = 0.1,
    feature: str,
    max_iter: int = 5000,
    target: TargetSpec | None = None,
) -> LinearScoreModel:
    """One ``LinearSVC`` fit (standardisation folded in), with a provisional sigmoid
    (``a = 1, b = 0``) to be replaced by :func:`calibrate` on held-out data; ``target``
    (None: the default) is recorded and gives the H-S hue offset."""
    xa = np.asarray(x, dtype=np.float64)
    if xa.ndim != 2 or xa.shape[0] == 0:
        raise ValueError(f"X must be a non-empty 2-D array (N, D), got shape {xa.shape}")
    y01 = _labels_to_01(y, xa.shape[0])
    if np.bincount(y01, minlength=2).min() == 0:
        raise ValueError("y must contain both classes")
    if isinstance(C, bool) or not isinstance(C, (int, float)) or not 0 < C < math.inf:
        raise ValueError(f"C must be a finite number > 0, got {C!r}")
    weights, bias = _fit_svm(xa, y01, float(C), int(seed), max_iter)
    target = TargetSpec() if target is None else target
    return LinearScoreModel(
        weights=weights,
        bias=bias,
        platt_a=1.0,
        platt_b=0.0,
        feature=feature,
        feature_params=_default_params(feature, target),
        target=target,
    )


def fit_kernel_svm(
    x: ArrayLike,
    y: ArrayLike,
    *,
    seed: int,
    C: float = 0.05,
    feature: str,
    n_landmarks: int = 300,
    gamma_scale: float = 2.0,
    max_iter: int = 5000,
    target: TargetSpec | None = None,
) -> LinearScoreModel:
    """A linear SVM on a Nystroem approximation of the RBF kernel (scikit-learn's
    ``Nystroem``), folded into one landmark model: ``margin = K(x, L) @ w + b``.

    ``gamma = gamma_scale / (2 * total variance of x)``; the map's normalisation and the
    standardisation of the mapped features are folded into ``w`` and ``b``, so scoring is one
    matrix product with the landmarks plus one with ``w``. The sigmoid is provisional
    (``a = 1, b = 0``): call :func:`calibrate` on held-out data. ``target`` (None: the
    default) is recorded.
    """
    import warnings

    from sklearn.exceptions import ConvergenceWarning
    from sklearn.kernel_approximation import Nystroem
    from sklearn.svm import LinearSVC

    xa = np.asarray(x, dtype=np.float64)
    if xa.ndim != 2 or xa.shape[0] < n_landmarks:
        raise ValueError(
            f"X must be (N, D) with N >= n_landmarks={n_landmarks}, got shape {xa.shape}"
        )
    y01 = _labels_to_01(y, xa.shape[0])
    if np.bincount(y01, minlength=2).min() == 0:
        raise ValueError("y must contain both classes")
    gamma = float(gamma_scale / (2.0 * max(xa.var(axis=0).sum(), 1e-12)))
    mapper = Nystroem(gamma=gamma, n_components=n_landmarks, random_state=int(seed)).fit(xa)
    phi = mapper.transform(xa)
    mean, scale = phi.mean(axis=0), phi.std(axis=0)
    scale[scale < 1e-12] = 1.0
    svm = LinearSVC(C=C, dual="auto", random_state=int(seed), max_iter=max_iter)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        svm.fit((phi - mean) / scale, y01)
    w_phi = svm.coef_.ravel() / scale
    bias = float(svm.intercept_[0]) - float(w_phi @ mean)
    # phi = K(x, L) @ normalization_.T, so phi @ w_phi = K @ (normalization_.T @ w_phi).
    weights = mapper.normalization_.T @ w_phi
    target = TargetSpec() if target is None else target
    return LinearScoreModel(
        weights=weights,
        bias=bias,
        platt_a=1.0,
        platt_b=0.0,
        feature=feature,
        feature_params=_default_params(feature, target),
        landmarks=mapper.components_.astype(np.float32),
        gamma=gamma,
        target=target,
    )
