"""Scores -> team decision: the paper's eqs. (1), (2), (11), (15), Algorithm 1 and
multi-view association on the ground plane. Pure numpy; no simulator imports."""

from fusion.algorithm import (
    FEATURE_HOG,
    FEATURE_HS,
    MODES,
    FusionConfig,
    FusionOutput,
    RobotMeasurement,
    TeamFusion,
)
from fusion.association import (
    Association,
    CameraModel,
    CameraPose,
    associate,
    boxes_to_ground,
    boxes_to_ground_many,
    pixels_to_ground,
    project_points,
    project_points_many,
)
from fusion.equations import (
    FUSED_SCORE_EPS,
    MAX_CONFIDENCE,
    MAX_FEATURE_RATIO,
    feature_weight,
    fuse_features,
    team_vote,
    update_feature_weights,
    voting_weight,
)

__all__ = [
    "FEATURE_HOG",
    "FEATURE_HS",
    "FUSED_SCORE_EPS",
    "MAX_CONFIDENCE",
    "MAX_FEATURE_RATIO",
    "MODES",
    "Association",
    "CameraModel",
    "CameraPose",
    "FusionConfig",
    "FusionOutput",
    "RobotMeasurement",
    "TeamFusion",
    "associate",
    "boxes_to_ground",
    "boxes_to_ground_many",
    "feature_weight",
    "fuse_features",
    "pixels_to_ground",
    "project_points",
    "project_points_many",
    "team_vote",
    "update_feature_weights",
    "voting_weight",
]
