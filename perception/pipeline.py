"""One robot's perception per frame: proposals -> features -> per-feature scores, + KCF.

``RobotPerception.measure(rgb)`` returns the candidate boxes of the frame and, for each, the
signed scores ``d_{j,k}`` of the HOG and H-S models (level 1 of the paper's method), plus the
KCF tracker's box and confidence ``T_j`` while the robot tracks. The only input is the RGB
image.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from time import perf_counter

import numpy as np
from numpy.typing import NDArray

from perception.classifier import LinearScoreModel
from perception.features import extract_features_many, hs_hue_offset
from perception.kcf import MIN_BOX_SIZE_PX, KCFConfig, KCFTracker
from perception.metrics import box_iou
from perception.models import load_models
from perception.proposals import ProposalConfig, ProposalExtractor


@dataclass(frozen=True)
class FrameMeasurement:
    """What one robot perceives in one frame.

    Attributes:
        boxes: (N, 4) candidate boxes (x, y, w, h) in pixels.
        scores: (N, 2) signed scores in [-1, 1]: column 0 HOG (shape), 1 H-S (colour).
        tracked_index: row of ``boxes`` that is the KCF box, or None when not tracking.
        tracking_confidence: KCF confidence T_j in [0, 1] (0 when not tracking).
    """

    boxes: NDArray[np.float64]
    scores: NDArray[np.float64]
    tracked_index: int | None
    tracking_confidence: float


DUPLICATE_IOU = 0.2
# Defaults of ``RobotPerception(reanchor_iou=..., reanchor_margin=...)``.
REANCHOR_IOU = 0.5
REANCHOR_MARGIN = 0.2


def clip_box(
    box: NDArray[np.float64], width: int, height: int, min_size_px: float = 2.0
) -> NDArray[np.float64] | None:
    """The part of ``box`` (x, y, w, h) inside the image, or None if under ``min_size_px``."""
    x0, y0 = max(box[0], 0.0), max(box[1], 0.0)
    x1, y1 = min(box[0] + box[2], float(width)), min(box[1] + box[3], float(height))
    if x1 - x0 < min_size_px or y1 - y0 < min_size_px:
        return None
    return np.array([x0, y0, x1 - x0, y1 - y0])


class RobotPerception:
    """Per-robot perception state (the tracker) around shared, read-only models.

    Args:
        models: ``(hog, hs)`` score models; the shipped ones if None. The H-S histograms
            are extracted with the hue offset of the models' target, and without a
            ``proposal_config`` the proposal sectors are centred on its hue.
        proposal_config: settings of the candidate regions; None: ``ProposalConfig`` with
            ``hue_centre`` the models' target's hue anchor.
        kcf_config: settings of the KCF tracker.
        reanchor_iou: while tracking, the proposal with the largest IoU with the KCF box,
            if at least this, competes with that box for the tracked candidate: both are
            scored, and the proposal replaces the KCF box when the sum of its two feature
            scores is at least ``reanchor_margin`` above the KCF box's; the tracker then
            restarts on it (tracking by detection). The confidence ``T_j`` of the frame is
            still the KCF update's. None keeps the KCF box always.
        reanchor_margin: in [0, 4] (the range of a difference of two summed scores). The
            margin keeps a tracker from creeping, one near-tie at a time, onto a proposal
            that merges its object with a neighbour of the same hue.
    """

    def __init__(
        self,
        models: tuple[LinearScoreModel, LinearScoreModel] | None = None,
        proposal_config: ProposalConfig | None = None,
        kcf_config: KCFConfig | None = None,
        reanchor_iou: float | None = REANCHOR_IOU,
        reanchor_margin: float = REANCHOR_MARGIN,
    ) -> None:
        if reanchor_iou is not None and (
            isinstance(reanchor_iou, bool)
            or not isinstance(reanchor_iou, (int, float))
            or not 0.0 < reanchor_iou <= 1.0
        ):
            raise ValueError(
                f"reanchor_iou must be None or a number in (0, 1], got {reanchor_iou!r}"
            )
        if (
            isinstance(reanchor_margin, bool)
            or not isinstance(reanchor_margin, (int, float))
            or not 0.0 <= reanchor_margin <= 4.0
        ):
            raise ValueError(f"reanchor_margin must be a number in [0, 4], got {reanchor_margin!r}")
        self.reanchor_iou = reanchor_iou
        self.reanchor_margin = float(reanchor_margin)
        self._learn_pending = False  # the KCF locate of this frame awaits its learn
        self._proposal_config = proposal_config
        self.tracker = KCFTracker(kcf_config)
        self._tracking = False
        self.use_models(models if models is not None else load_models())
        # Time spent per stage since creation (seconds), for the throughput benchmark.
        self.stage_seconds = dict.fromkeys(("proposals", "kcf", "features", "scoring"), 0.0)

    @property
    def tracking(self) -> bool:
        return self._tracking

    def use_models(self, models: tuple[LinearScoreModel, LinearScoreModel]) -> None:
        """Perceive with ``(hog, hs)`` from now on (e.g. another target's models at an
        episode's start): the H-S hue offset and, unless a proposal config was given, the
        proposal sectors follow the models' target. The tracker is stopped."""
        self.stop_tracking()
        self.hog_model, self.hs_model = models
        target = self.hs_model.target
        self.hue_offset = hs_hue_offset(target.hue_anchor)
        config = self._proposal_config or ProposalConfig(hue_centre=target.hue_anchor)
        if getattr(self, "proposals", None) is None or self.proposals.config != config:
            self.proposals = ProposalExtractor(config)

    def reset(self) -> None:
        self.stop_tracking()

    def start_tracking(self, image: NDArray[np.uint8], box: NDArray[np.float64]) -> None:
        """Start the tracker on ``box``; a box under ``MIN_BOX_SIZE_PX`` (a sliver at the
        image edge) is not trackable, so the robot then stays without a tracker."""
        if min(box[2], box[3]) < MIN_BOX_SIZE_PX:
            self.stop_tracking()
            return
        self.tracker.init(image, tuple(float(v) for v in box))
        self._tracking = True

    def stop_tracking(self) -> None:
        if self._tracking:
            self.tracker.reset()
        self._tracking = False

    def score(
        self, image: NDArray[np.uint8], boxes: NDArray[np.float64], hsv: NDArray[np.uint8]
    ) -> NDArray[np.float64]:
        """(N, 2) signed scores of ``boxes``: one batched matrix product per feature."""
        return _score_boxes([self], [image], [boxes], [hsv])

    def measure(self, image: NDArray[np.uint8]) -> FrameMeasurement:
        """Perceive one frame (updates the tracker when tracking)."""
        return measure_team([self], [image])[0]

    def _propose(
        self, image: NDArray[np.uint8]
    ) -> tuple[NDArray[np.float64], int | None, float, bool]:
        """Candidate boxes of one frame (proposals, plus the tracker's box while tracking),
        the tracked box's row, the tracking confidence, and whether the row before the
        tracked one is a re-anchoring rival (the proposal on the tracked object, to be
        settled by :meth:`_settle` once both are scored)."""
        t0 = perf_counter()
        boxes = self.proposals(image)
        t1 = perf_counter()
        self.stage_seconds["proposals"] += t1 - t0
        tracked_index = None
        confidence = 0.0
        rival = False
        if self._tracking:
            # KCF update in its two halves: the learning waits when a rival proposal may
            # restart the tracker (``_settle``), which would discard it.
            tbox, confidence, learn_due = self.tracker.locate(image)
            clipped = clip_box(np.asarray(tbox, dtype=np.float64), image.shape[1], image.shape[0])
            if clipped is not None:
                # The tracked box stands for its object: drop proposals of the same object,
                # so that each object gives one candidate per robot.
                if len(boxes):
                    overlap = box_iou(boxes, clipped)
                    best = int(np.argmax(overlap))
                    rival = self.reanchor_iou is not None and overlap[best] >= self.reanchor_iou
                    kept = boxes[overlap < DUPLICATE_IOU]
                    boxes = np.vstack([kept, boxes[best : best + 1]]) if rival else kept
                boxes = np.vstack([boxes, clipped[None, :]])
                tracked_index = len(boxes) - 1
            self._learn_pending = learn_due and rival
            if learn_due and not rival:
                self.tracker.learn(image)
            self.stage_seconds["kcf"] += perf_counter() - t1
        return boxes, tracked_index, float(confidence), rival

    def _settle(
        self, image: NDArray[np.uint8], boxes: NDArray[np.float64], scores: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Re-anchoring: the tracked object's proposal (row -2) replaces the KCF box (row
        -1) as the tracked box (last row) when its summed score is at least the margin
        above the KCF box's, and the tracker restarts on it; otherwise the KCF box stays.
        The proposal follows the object's extent where the KCF box keeps its first aspect
        ratio and drifts in scale; a proposal that merges the object with a neighbour
        scores lower and is not taken."""
        t0 = perf_counter()
        if scores[-2].sum() >= scores[-1].sum() + self.reanchor_margin:
            # (proposals are >= min_side_px >= MIN_BOX_SIZE_PX: always trackable)
            self.tracker.init(image, tuple(float(v) for v in boxes[-2]))
            keep = slice(0, len(boxes) - 1)  # every row but the KCF box
        else:
            if self._learn_pending:  # the rest of the KCF update
                self.tracker.learn(image)
            keep = [*range(len(boxes) - 2), len(boxes) - 1]  # every row but the proposal
        self._learn_pending = False
        self.stage_seconds["kcf"] += perf_counter() - t0
        return boxes[keep].copy(), scores[keep].copy()


def measure_team(
    perceptions: Sequence[RobotPerception], images: Sequence[NDArray[np.uint8]]
) -> list[FrameMeasurement]:
    """``RobotPerception.measure`` for several robots' frames of one step, robot ``j``'s
    frame ``images[j]``. Proposals and trackers run per robot; the features of all robots'
    boxes are then extracted in one batch and scored with one matrix product per feature
    (the models' per-call cost is paid once per step, not once per robot). Every robot's
    scores are those of its own boxes; all perceptions must share the same models.

    Raises:
        ValueError: different numbers of perceptions and images, or perceptions with
            different models.
    """
    if len(perceptions) != len(images):
        raise ValueError(
            f"one image per perception is needed, got {len(perceptions)} "
            f"perceptions and {len(images)} images"
        )
    if not perceptions:
        return []
    first = perceptions[0]
    for j, p in enumerate(perceptions):
        if p.hog_model is not first.hog_model or p.hs_model is not first.hs_model:
            raise ValueError(
                f"perceptions[{j}] has other models than perceptions[0]; "
                "measure_team scores every robot with the same models"
            )
    proposed = [p._propose(image) for p, image in zip(perceptions, images, strict=True)]
    boxes = [b for b, _, _, _ in proposed]
    counts = [len(b) for b in boxes]
    scores = _score_boxes(perceptions, images, boxes, [p.proposals.last_hsv for p in perceptions])
    out, start = [], 0
    for p, image, (b, tracked_index, confidence, rival), n in zip(
        perceptions, images, proposed, counts, strict=True
    ):
        s = scores[start : start + n]
        start += n
        if rival:
            b, s = p._settle(image, b, s)
            tracked_index = len(b) - 1
        out.append(FrameMeasurement(b, s, tracked_index, confidence))
    return out


def _score_boxes(
    perceptions: Sequence[RobotPerception],
    images: Sequence[NDArray[np.uint8]],
    boxes: Sequence[NDArray[np.float64]],
    hsvs: Sequence[NDArray[np.uint8] | None],
) -> NDArray[np.float64]:
    """(sum of N_j, 2) scores of every image's boxes, in order: the features of all boxes in
    one batch, one matrix product per feature with the first perception's models; the time
    is shared between the perceptions by box count."""
    counts = [len(b) for b in boxes]
    total = sum(counts)
    if total == 0:
        return np.zeros((0, 2))
    first = perceptions[0]
    t0 = perf_counter()
    hog, hs = extract_features_many(list(images), list(boxes), list(hsvs), first.hue_offset)
    t1 = perf_counter()
    scores = np.column_stack([first.hog_model.score(hog), first.hs_model.score(hs)])
    t2 = perf_counter()
    for p, n in zip(perceptions, counts, strict=True):
        p.stage_seconds["features"] += (t1 - t0) * n / total
        p.stage_seconds["scoring"] += (t2 - t1) * n / total
    return scores
