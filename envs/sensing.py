"""The team's sensing loop of one step: render -> perception -> free space -> geometry ->
fusion (and the team's track) -> tracker control, each stage timed.

Everything here works from the camera images (and the cameras' own poses and intrinsics);
the segmentation masks ride along in the frames for ``envs.ground_truth`` and are never
read here. :class:`TeamSensing` holds the state that lives across steps (trackers, the
free-space floor colour, Algorithm 1); :class:`SensedStep` is what one step produced.
"""

from __future__ import annotations

from dataclasses import dataclass
from time import perf_counter
from typing import Any

import numpy as np

from envs import observations as obs_table
from envs.config import EnvConfig
from envs.geometry import team_candidate_points
from envs.targets import TargetModels
from envs.track import TeamTrack
from envs.world import NUM_ROBOTS, CameraFrame, World
from fusion import FusionConfig, FusionOutput, RobotMeasurement, TeamFusion
from perception.freespace import FreeSpace, FreeSpaceConfig
from perception.pipeline import REANCHOR_IOU, FrameMeasurement, RobotPerception, measure_team
from perception.threads import set_blas_threads, set_opencv_threads

STAGES = ("render", "perception", "free_space", "fusion", "tracker_control")
"""The timed stages of :meth:`TeamSensing.step`, in order."""


@dataclass(frozen=True, eq=False)
class SensedStep:
    """What the team sensed in one step (no ground truth is read to make it).

    Attributes:
        frames: each robot's camera frame (``rgb`` is what perception saw; ``seg`` is
            ground truth, carried for ``envs.ground_truth`` only).
        measurements: each robot's perception of its frame (candidate boxes, scores,
            tracker).
        free_ranges: (J, ``FREE_SECTORS``) free floor ahead per image sector, metres.
        fused: the team fusion's output (decision, V, Omega, weights, estimate).
        track_xy: the team's speed-limited track of the estimate (``envs.track``) after
            this step, None before the episode's first decision.
    """

    frames: list[CameraFrame]
    measurements: list[FrameMeasurement]
    free_ranges: np.ndarray
    fused: FusionOutput
    track_xy: np.ndarray | None = None

    def decided_box(self, j: int) -> tuple[float, float, float, float] | None:
        """Robot ``j``'s box (x, y, w, h) on the team's decided region (its tracked box
        while tracking), None without a decision or without a box of robot j in it."""
        out = self.fused
        if not out.decision or out.target_box_index[j] < 0:
            return None
        return tuple(self.measurements[j].boxes[out.target_box_index[j]].tolist())

    def fusion_state(self) -> dict[str, Any]:
        """The whole fusion state of the step as plain Python values (``info["fusion"]``)."""
        out = self.fused
        return {
            "V": float(out.V),
            "flag": int(out.flag),
            "decision": bool(out.decision),
            "omega": out.omega,  # (a tuple of bools)
            "voting_weights": tuple(out.voting_weights.tolist()),
            "feature_weights": tuple(tuple(row) for row in out.feature_weights.tolist()),
            "fused_scores": tuple(out.fused_scores.tolist()),
            "vote_terms": tuple(out.vote_terms.tolist()),
            "estimate_xy": None if out.estimate_xy is None else tuple(out.estimate_xy.tolist()),
            "tracking_confidences": tuple(m.tracking_confidence for m in self.measurements),
            "boxes": tuple(self.decided_box(j) for j in range(len(self.measurements))),
            "num_candidates": tuple(len(m.boxes) for m in self.measurements),
        }


class TeamSensing:
    """The three robots' perception, free space and the team fusion, across steps.

    Args:
        cfg: the env's config (threads, models, camera, fusion and tracker settings).

    Attributes:
        targets: the config's target(s) and their checked models (``envs.targets``).
        perception: each robot's ``RobotPerception`` (proposals, scores, KCF tracker).
        free_space: each robot's ``FreeSpace`` (it learns the floor colour over frames).
        fusion: the team's ``TeamFusion`` (eqs. 1, 2, 11, 15 and Algorithm 1).
        track: the team's speed-limited track of the fusion's estimate (``envs.track``).
        stage_seconds: seconds spent per stage (``STAGES``) since creation.

    Raises:
        ValueError: a camera pitch and field of view under which the free space sees no
            floor (naming both), a model directory without valid models, or models trained
            for another target colour or image size (``envs.targets.check_models``).
    """

    def __init__(self, cfg: EnvConfig) -> None:
        set_blas_threads(cfg.blas_threads)
        set_opencv_threads(cfg.opencv_threads)
        self.targets = TargetModels(cfg)
        self._target_index = 0
        models = self.targets.models[0]
        try:
            self.free_space = [
                FreeSpace(
                    cfg.image_width,
                    cfg.image_height,
                    cfg.fov_deg,
                    cfg.camera_mount_height_m,
                    cfg.camera_pitch_deg,
                    cfg.camera_mount_forward_m,
                    FreeSpaceConfig(
                        sectors=obs_table.FREE_SECTORS, max_range_m=obs_table.FREE_MAX_RANGE_M
                    ),
                )
                for _ in range(NUM_ROBOTS)
            ]
        except ValueError as error:
            raise ValueError(
                f"camera_pitch_deg={cfg.camera_pitch_deg} with fov_deg={cfg.fov_deg}: {error}"
            ) from None
        reanchor = REANCHOR_IOU if cfg.reanchor_tracker else None
        self.perception = [
            RobotPerception(models, reanchor_iou=reanchor) for _ in range(NUM_ROBOTS)
        ]
        self.fusion = TeamFusion(
            FusionConfig(
                mode=cfg.fusion_mode,
                sigma=cfg.sigma,
                association_radius_m=cfg.association_radius_m,
                gate_radius_m=cfg.gate_radius_m,
                num_robots=NUM_ROBOTS,
                num_features=2,
                research_on_loss=cfg.research_on_loss,
            )
        )
        self.track = TeamTrack(cfg.target_speed_mps, cfg.dt_s)
        self.stage_seconds = dict.fromkeys(STAGES, 0.0)

    def draw_target(self, rng: np.random.Generator) -> EnvConfig:
        """The next episode's target (``TargetModels.draw``): the robots perceive with its
        models from now on; returns the episode's config (its target colour)."""
        index = self.targets.draw(rng)
        if index != self._target_index:
            for perception in self.perception:
                perception.use_models(self.targets.models[index])
            self._target_index = index
        return self.targets.config(index)

    def reset(self) -> None:
        """Forget the episode: trackers stopped, free-space floor colour, fusion and track
        reset."""
        for perception in self.perception:
            perception.reset()
        for free_space in self.free_space:
            free_space.reset()
        self.fusion.reset()
        self.track.reset()

    def perception_stages(self) -> dict[str, float]:
        """Seconds per perception stage, summed over the robots."""
        total = dict.fromkeys(("proposals", "kcf", "features", "scoring"), 0.0)
        for p in self.perception:
            for k, v in p.stage_seconds.items():
                total[k] += v
        return total

    def step(self, world: World) -> SensedStep:
        """Render every robot's camera, perceive (image only), find the free floor, place
        the candidates on the ground, fuse; then start or stop the trackers as Algorithm 1
        decided."""
        t0 = perf_counter()
        frames = [world.render(j) for j in range(NUM_ROBOTS)]
        t1 = perf_counter()
        measurements = measure_team(self.perception, [f.rgb for f in frames])
        t2 = perf_counter()
        free_ranges = np.zeros((NUM_ROBOTS, obs_table.FREE_SECTORS))
        for j, frame in enumerate(frames):
            free_ranges[j] = self.free_space[j](frame.rgb)
        t3 = perf_counter()
        grounds = team_candidate_points(
            [m.boxes for m in measurements], world.camera.model, [f.pose for f in frames]
        )
        # Perception's boxes, scores in [-1, 1], ground points, tracked rows and confidences
        # meet RobotMeasurement's rules by construction (tests/envs check them on the env's
        # own steps): no checks per step.
        fused = self.fusion.step(
            [
                RobotMeasurement.trusted(
                    m.boxes, m.scores, ground, m.tracked_index, m.tracking_confidence
                )
                for m, ground in zip(measurements, grounds, strict=True)
            ]
        )
        track_xy = self.track.update(fused.estimate_xy if fused.decision else None)
        t4 = perf_counter()
        # Trackers follow Algorithm 1: start on the decided region, stop when leaving Omega.
        for j, perception in enumerate(self.perception):
            if fused.start_tracking[j]:
                perception.start_tracking(
                    frames[j].rgb, measurements[j].boxes[fused.target_box_index[j]]
                )
            elif not fused.tracking[j]:
                perception.stop_tracking()
        t5 = perf_counter()
        stages = self.stage_seconds
        stages["render"] += t1 - t0
        stages["perception"] += t2 - t1
        stages["free_space"] += t3 - t2
        stages["fusion"] += t4 - t3  # geometry, association, Algorithm 1
        stages["tracker_control"] += t5 - t4
        return SensedStep(frames, measurements, free_ranges, fused, track_xy)
