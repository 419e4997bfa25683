"""Image -> numbers: appearance features, per-feature SVM scores and the KCF tracker.

Everything here takes RGB ``uint8`` images ``(H, W, 3)`` and boxes ``(x, y, w, h)`` in px and
returns numpy arrays or small frozen records; nothing imports the simulator.

- ``target``: ``TargetSpec``, what models are trained for (the target's colour and hue
  anchor, the image size), recorded in every model file.
- ``features``: HOG (``hog_features``) and Hue-Saturation histograms (``hs_histograms``) of
  candidate boxes, or both at once (``extract_features``).
- ``classifier``: ``train_linear_svm`` -> ``LinearScoreModel``, whose ``score`` is the
  calibrated signed score ``d_{j,k}(z)`` in [-1, 1] of eq (1); ``.npz`` files, no pickle.
- ``kcf``: ``KCFTracker`` (Henriques et al. 2015) with confidence ``T_j`` in [0, 1] of eq (11).
- ``freespace``: ``FreeSpace``, how far the floor reaches ahead in each image sector (the
  obstacle cue of the observation).
- ``metrics``: ``box_iou`` (one box against many) and the OTB tracking scores
  (``success_curve``, ``success_auc``, ``precision_at``), the project's only copies.
"""

from perception.classifier import MODEL_FORMAT_VERSION, LinearScoreModel, train_linear_svm
from perception.features import (
    HOG_BLOCK_SIZE,
    HOG_BLOCK_STRIDE,
    HOG_CELL_SIZE,
    HOG_DIM,
    HOG_NBINS,
    HOG_WIN_SIZE,
    HS_DIM,
    HS_HUE_BINS,
    HS_HUE_RANGE,
    HS_MIN_VALUE,
    HS_SAT_BINS,
    HS_SAT_RANGE,
    extract_features,
    feature_parameters,
    hog_features,
    hs_histograms,
    hs_hue_offset,
)
from perception.freespace import FreeSpace, FreeSpaceConfig
from perception.kcf import (
    KCF_FEATURE_TYPES,
    MIN_BOX_SIZE_PX,
    KCFConfig,
    KCFTracker,
    gaussian_correlation,
    gaussian_target,
    kernel_ridge_response,
    kernel_ridge_train,
)
from perception.metrics import (
    PRECISION_THRESHOLD_PX,
    SUCCESS_THRESHOLDS,
    box_iou,
    centre_error,
    precision_at,
    success_auc,
    success_curve,
)
from perception.target import DEFAULT_TARGET_RGB, TargetSpec, hue_anchor, target_hue

__all__ = [
    "DEFAULT_TARGET_RGB",
    "HOG_BLOCK_SIZE",
    "HOG_BLOCK_STRIDE",
    "HOG_CELL_SIZE",
    "HOG_DIM",
    "HOG_NBINS",
    "HOG_WIN_SIZE",
    "HS_DIM",
    "HS_HUE_BINS",
    "HS_HUE_RANGE",
    "HS_MIN_VALUE",
    "HS_SAT_BINS",
    "HS_SAT_RANGE",
    "KCF_FEATURE_TYPES",
    "MIN_BOX_SIZE_PX",
    "MODEL_FORMAT_VERSION",
    "PRECISION_THRESHOLD_PX",
    "SUCCESS_THRESHOLDS",
    "FreeSpace",
    "FreeSpaceConfig",
    "KCFConfig",
    "KCFTracker",
    "LinearScoreModel",
    "TargetSpec",
    "box_iou",
    "centre_error",
    "extract_features",
    "feature_parameters",
    "gaussian_correlation",
    "gaussian_target",
    "hog_features",
    "hs_histograms",
    "hs_hue_offset",
    "hue_anchor",
    "kernel_ridge_response",
    "kernel_ridge_train",
    "precision_at",
    "success_auc",
    "success_curve",
    "target_hue",
    "train_linear_svm",
]
