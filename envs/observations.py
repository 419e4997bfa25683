"""The per-robot observation vector: one table of named fields with their bounds, and
:func:`observation_rows`, which fills it.

The table is the documentation (``docs/OBSERVATIONS.md`` is generated from it by
``python -m envs.observations``) and the source of the observation space. Nothing here is
ground truth: poses are the robot's own odometry and what teammates share; the free-space
fields come from the robot's own camera image; every perception/fusion field comes from
camera images through the fusion state; the optional proximity ring (``range_fields``,
``EnvConfig.range_beams``) is the robot's own range sensor (``envs.world.World.range_scan``:
free distances along fixed beams, no poses or identities).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from fusion.association import hypot  # (np.hypot of two floats, bit for bit)

if TYPE_CHECKING:
    from envs.config import EnvConfig
    from fusion import FusionOutput
    from perception.pipeline import FrameMeasurement

FREE_SECTORS = 8
"""Image sectors of the free-space fields (``perception.freespace``), left to right."""
FREE_MAX_RANGE_M = 3.0
"""Free ranges are capped here (metres) and divided by it in the observation."""


@dataclass(frozen=True)
class Field:
    name: str
    low: float
    high: float
    doc: str


def _fields() -> tuple[Field, ...]:
    rows = [
        Field("self_x", -1, 1, "own x position / (arena_x_m / 2)"),
        Field("self_y", -1, 1, "own y position / (arena_y_m / 2)"),
        Field("self_cos_yaw", -1, 1, "cos of own heading"),
        Field("self_sin_yaw", -1, 1, "sin of own heading"),
        Field("last_speed", -1, 1, "last applied forward-speed command (normalised)"),
        Field("last_turn", -1, 1, "last applied turn-rate command (normalised)"),
        Field("collided", 0, 1, "1 if the last move was blocked by a collision"),
    ]
    rows += [
        Field(
            f"free_range_{k}",
            0,
            1,
            f"free floor ahead in image sector {k} of {FREE_SECTORS} (left to right) / "
            f"{FREE_MAX_RANGE_M:g} m, from the own image (perception.freespace)",
        )
        for k in range(FREE_SECTORS)
    ]
    for k in (1, 2):
        rows += [
            Field(f"mate{k}_dx", -1, 1, f"teammate {k}: x offset in own frame / arena diagonal"),
            Field(f"mate{k}_dy", -1, 1, f"teammate {k}: y offset in own frame / arena diagonal"),
            Field(f"mate{k}_cos_rel_yaw", -1, 1, f"teammate {k}: cos of heading relative to own"),
            Field(f"mate{k}_sin_rel_yaw", -1, 1, f"teammate {k}: sin of heading relative to own"),
            Field(f"mate{k}_in_omega", 0, 1, f"teammate {k}: 1 if it is in the voting set Omega"),
        ]
    rows += [
        Field("has_estimate", 0, 1, "1 if the team has a target decision this step"),
        Field("estimate_range", 0, 1, "range to the shared target estimate / arena diagonal"),
        Field("estimate_cos_bearing", -1, 1, "cos of the bearing to the estimate (own frame)"),
        Field("estimate_sin_bearing", -1, 1, "sin of the bearing to the estimate (own frame)"),
        Field("team_confidence", -1, 1, "voting confidence V / 3 (clipped), eq. (2)"),
        Field("flag", 0, 1, "Algorithm 1 flag: 1 while the team tracks a decided target"),
        Field("in_omega", 0, 1, "1 if this robot is in the voting set Omega"),
        Field("own_score", -1, 1, "own fused score d_j on the decision / 2, clipped; eq. (1)"),
        Field("voting_weight", 0, 1, "own voting weight w_j, clipped to [0, 1]; eq. (11)"),
        Field("weight_hog", 0, 1, "own HOG feature weight lambda_j,hog / 4 (clipped), eq. (15)"),
        Field("weight_hs", 0, 1, "own H-S feature weight lambda_j,hs / 4 (clipped), eq. (15)"),
        Field("tracking_confidence", 0, 1, "own KCF tracking confidence T_j"),
        Field("box_visible", 0, 1, "1 if this robot has a box on the decided region"),
        Field("box_cx", 0, 1, "own box centre x / image width"),
        Field("box_cy", 0, 1, "own box centre y / image height"),
        Field("box_w", 0, 1, "own box width / image width"),
        Field("box_h", 0, 1, "own box height / image height"),
        Field("cand_visible", 0, 1, "1 if this robot has a candidate box (decided or not)"),
        Field("cand_score", -1, 1, "own best candidate's fused score (eq. 1, own lambda) / 2"),
        Field("cand_cx", 0, 1, "own best candidate's box centre x / image width"),
        Field("cand_cy", 0, 1, "own best candidate's box centre y / image height"),
        Field("cand_w", 0, 1, "own best candidate's box width / image width"),
        Field("cand_h", 0, 1, "own best candidate's box height / image height"),
    ]
    return tuple(rows)


FIELDS: tuple[Field, ...] = _fields()
INDEX: dict[str, int] = {f.name: i for i, f in enumerate(FIELDS)}
FREE_COLUMNS: list[int] = [INDEX[f"free_range_{k}"] for k in range(FREE_SECTORS)]
"""Indices of ``free_range_0`` .. ``free_range_{FREE_SECTORS - 1}``, left to right."""
SIZE = len(FIELDS)
LOW = np.array([f.low for f in FIELDS], dtype=np.float32)
HIGH = np.array([f.high for f in FIELDS], dtype=np.float32)


def range_fields(range_beams: int) -> tuple[Field, ...]:
    """The proximity ring's fields (``EnvConfig.range_beams``), appended after ``FIELDS``."""
    return tuple(
        Field(
            f"range_{k}",
            0,
            1,
            f"free distance along beam {k} of {range_beams} ({360 * k / range_beams:g} degrees "
            "counter-clockwise from the heading) / range_max_m, from the robot's proximity ring",
        )
        for k in range(range_beams)
    )


TRACK_FIELDS: tuple[Field, ...] = (
    Field("has_track", 0, 1, "1 once the team has a track (its first decision on)"),
    Field("track_range", 0, 1, "range to the team's track / arena diagonal"),
    Field("track_cos_bearing", -1, 1, "cos of the bearing to the track (own frame)"),
    Field("track_sin_bearing", -1, 1, "sin of the bearing to the track (own frame)"),
    Field(
        "track_gap",
        0,
        1,
        "distance from the track to the shared estimate / arena diagonal (0 without a "
        "decision): a jump of the team decision shows here",
    ),
)
"""The team track's fields (``EnvConfig.track_fields``; ``envs.track``: the shared estimate
followed no faster than the target can move), appended after the proximity ring's."""


def observation_fields(range_beams: int = 0, track: bool = False) -> tuple[Field, ...]:
    """Every field of an observation row of an env with ``range_beams`` and, with
    ``track``, the track fields (neither: ``FIELDS``)."""
    return FIELDS + range_fields(range_beams) + (TRACK_FIELDS if track else ())


def observation_size(range_beams: int = 0, track: bool = False) -> int:
    """Length of an observation row of an env with ``range_beams`` (and ``track``)."""
    return SIZE + range_beams + (len(TRACK_FIELDS) if track else 0)


def range_beams_of(env_overrides: object) -> int:
    """The proximity ring's beams in a policy's ``env_overrides`` (``EnvConfig`` fields it
    was trained with); 0 without a ring or without readable overrides."""
    beams = env_overrides.get("range_beams", 0) if isinstance(env_overrides, Mapping) else 0
    return beams if isinstance(beams, int) and not isinstance(beams, bool) else 0


def layout_of(env_overrides: object) -> dict[str, Any]:
    """The observation layout of a policy's ``env_overrides`` as keywords of
    :func:`observation_fields` and :func:`observation_size`: its ring's ``range_beams`` and
    whether it has the ``track`` fields (``track_fields`` True)."""
    track = isinstance(env_overrides, Mapping) and env_overrides.get("track_fields") is True
    return {"range_beams": range_beams_of(env_overrides), "track": track}


def layout_note(meta: object) -> str:
    """What a policy's metadata (``policy_meta.json``) says beyond ``FIELDS`` in its rows,
    for errors: " (a proximity ring of range_beams=B)" and/or " (the track fields)"."""
    overrides = meta.get("env_overrides") if isinstance(meta, Mapping) else None
    layout = layout_of(overrides)
    note = f" (a proximity ring of range_beams={layout['range_beams']})"
    return (note if layout["range_beams"] else "") + (
        " (the track fields)" if layout["track"] else ""
    )


def sensor_overrides(env_overrides: object) -> dict[str, Any]:
    """The ``EnvConfig`` fields among ``env_overrides`` that shape the observation (the
    proximity ring's ``range_beams`` and ``range_max_m``, and ``track_fields``), so that a
    policy is evaluated with the sensors it was trained with; empty without either."""
    if not isinstance(env_overrides, Mapping):
        return {}
    names = ("range_beams", "range_max_m") if range_beams_of(env_overrides) else ()
    if layout_of(env_overrides)["track"]:
        names += ("track_fields",)
    return {k: env_overrides[k] for k in names if k in env_overrides}


def observation_bounds(range_beams: int = 0, track: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 of an observation row of an env with ``range_beams`` (and
    ``track``)."""
    fields = observation_fields(range_beams, track)
    return (
        np.array([f.low for f in fields], dtype=np.float32),
        np.array([f.high for f in fields], dtype=np.float32),
    )


# Robot j's teammates 1 and 2 (the other robots in index order, of three) and their
# columns per quantity; the columns of a box (visible, cx, cy, w, h), for "box" and "cand".
_MATES = [[m for m in range(3) if m != j] for j in range(3)]
_MATE_COLUMNS = {
    q: [INDEX[f"mate{k}_{q}"] for k in (1, 2)]
    for q in ("dx", "dy", "cos_rel_yaw", "sin_rel_yaw", "in_omega")
}
_BOX_COLUMNS = {
    p: tuple(INDEX[f"{p}_{q}"] for q in ("visible", "cx", "cy", "w", "h")) for p in ("box", "cand")
}


def observation_rows(
    cfg: EnvConfig,
    poses: np.ndarray,
    commands: np.ndarray,
    collided: np.ndarray,
    free_ranges: np.ndarray,
    fused: FusionOutput,
    measurements: Sequence[FrameMeasurement],
    decided_boxes: Sequence[tuple[float, float, float, float] | None],
    ranges: np.ndarray | None = None,
    track: bool = False,
    track_xy: np.ndarray | None = None,
) -> np.ndarray:
    """Every robot's observation row, all three robots at once: (3, SIZE) float32, clipped
    to ``LOW``/``HIGH``, then the proximity ring's columns when ``ranges`` is given and the
    track's (``TRACK_FIELDS``) with ``track`` (3, ``observation_size(range_beams, track)``);
    robot ``j``'s row is row ``j``.

    Args:
        cfg: the env's config (arena and image sizes, the observations' scales).
        poses: (3, 3) robot poses (x, y, yaw) (the robots' odometry, shared in the team).
        commands: (3, 2) the last applied commands (speed, turn) in [-1, 1].
        collided: (3,) whether each robot's last move was blocked.
        free_ranges: (3, FREE_SECTORS) free floor per sector in metres (own images).
        fused: the team fusion's output of the step.
        measurements: each robot's perception of the step (boxes, scores, tracker).
        decided_boxes: each robot's box on the decided region, or None.
        ranges: (3, range_beams) the proximity ring's readings in metres
            (``envs.world.World.range_scan``), or None without a ring.
        track: whether the rows end with the track's fields.
        track_xy: the team's track (``envs.track.TeamTrack``), None before it exists.

    The rows are filled as plain floats (IEEE double, the operations of the array formulas
    in the same order; ``math``'s cos, sin and atan2 and the C library's hypot, as numpy's)
    and turned into float32 at once: numpy's per-call cost on three-element columns would
    be most of the time.
    """
    ix = INDEX
    diag = float(np.hypot(cfg.arena_x_m, cfg.arena_y_m))
    width, height = cfg.image_width, cfg.image_height
    half_x, half_y = cfg.arena_x_m / 2, cfg.arena_y_m / 2
    omega = [float(o) for o in fused.omega]
    decided = fused.decision and fused.estimate_xy is not None
    estimate = fused.estimate_xy.tolist() if decided else None
    fused_scores = fused.fused_scores.tolist()
    voting_weights = fused.voting_weights.tolist()
    feature_weights = fused.feature_weights.tolist()
    V, flag = fused.V / 3.0, float(fused.flag)
    poses = poses.tolist()
    rows = []
    for j, ((x, y, yaw), command, blocked, free, m, box) in enumerate(
        zip(
            poses,
            commands.tolist(),
            collided.tolist(),
            free_ranges.tolist(),
            measurements,
            decided_boxes,
            strict=True,
        )
    ):
        row = [0.0] * SIZE
        c, s = math.cos(yaw), math.sin(yaw)
        row[ix["self_x"]] = x / half_x
        row[ix["self_y"]] = y / half_y
        row[ix["self_cos_yaw"]] = c
        row[ix["self_sin_yaw"]] = s
        row[ix["last_speed"]], row[ix["last_turn"]] = command
        row[ix["collided"]] = float(blocked)
        for k, mate in enumerate(_MATES[j]):
            mx, my, myaw = poses[mate]
            dx, dy = mx - x, my - y
            row[_MATE_COLUMNS["dx"][k]] = (c * dx + s * dy) / diag
            row[_MATE_COLUMNS["dy"][k]] = (-s * dx + c * dy) / diag
            rel = myaw - yaw
            row[_MATE_COLUMNS["cos_rel_yaw"][k]] = math.cos(rel)
            row[_MATE_COLUMNS["sin_rel_yaw"][k]] = math.sin(rel)
            row[_MATE_COLUMNS["in_omega"][k]] = omega[mate]
        for col, r in zip(FREE_COLUMNS, free, strict=True):
            row[col] = r / FREE_MAX_RANGE_M
        if estimate is not None:
            row[ix["has_estimate"]] = 1.0
            (
                row[ix["estimate_range"]],
                row[ix["estimate_cos_bearing"]],
                row[ix["estimate_sin_bearing"]],
            ) = _range_bearing(estimate, x, y, yaw, diag)
        row[ix["team_confidence"]] = V
        row[ix["flag"]] = flag
        row[ix["in_omega"]] = omega[j]
        row[ix["own_score"]] = fused_scores[j] / 2.0
        row[ix["voting_weight"]] = voting_weights[j]
        row[ix["weight_hog"]] = feature_weights[j][0] / 4.0
        row[ix["weight_hs"]] = feature_weights[j][1] / 4.0
        row[ix["tracking_confidence"]] = m.tracking_confidence
        if box is not None:
            _box_fields(row, "box", box, width, height)
        # The robot's own best candidate, whether or not the team has decided: what it
        # would vote for alone (lets a searching robot approach a promising object).
        if len(m.boxes):
            scores = m.scores @ fused.feature_weights[j]
            best = int(np.argmax(scores))
            row[ix["cand_score"]] = float(scores[best]) / 2.0
            _box_fields(row, "cand", m.boxes[best].tolist(), width, height)
        rows.append(row)
    v = np.array(rows, dtype=np.float32)
    np.clip(v, LOW, HIGH, out=v)
    parts = [v]
    if ranges is not None:
        ring = np.clip(np.asarray(ranges, dtype=np.float64) / cfg.range_max_m, 0.0, 1.0)
        parts.append(ring.astype(np.float32))
    if track:
        parts.append(_track_columns(poses, estimate, track_xy, diag))
    return parts[0] if len(parts) == 1 else np.hstack(parts)


def _track_columns(
    poses: list[list[float]],
    estimate: list[float] | None,
    track_xy: np.ndarray | None,
    diag: float,
) -> np.ndarray:
    """The ``TRACK_FIELDS`` columns of the three rows (3, 5) float32, clipped."""
    out = np.zeros((len(poses), len(TRACK_FIELDS)), dtype=np.float32)
    if track_xy is None:
        return out
    tx, ty = track_xy.tolist()
    gap = 0.0 if estimate is None else hypot(estimate[0] - tx, estimate[1] - ty) / diag
    for j, (x, y, yaw) in enumerate(poses):
        out[j] = (1.0, *_range_bearing((tx, ty), x, y, yaw, diag), gap)
    return np.clip(out, -1.0, 1.0, out=out)


def _range_bearing(
    point: Sequence[float], x: float, y: float, yaw: float, diag: float
) -> tuple[float, float, float]:
    """Range to ``point`` from a robot at (x, y) heading ``yaw`` / ``diag``, and the cos and
    sin of its bearing in the robot's frame (plain floats)."""
    dx, dy = point[0] - x, point[1] - y
    bearing = math.atan2(dy, dx) - yaw
    return hypot(dx, dy) / diag, math.cos(bearing), math.sin(bearing)


def _box_fields(row: list[float], prefix: str, box, width: int, height: int) -> None:
    """``{prefix}_visible`` = 1 and the box's centre and size relative to the image."""
    bx, by, bw, bh = box
    visible, cx, cy, w, h = _BOX_COLUMNS[prefix]
    row[visible] = 1.0
    row[cx] = (bx + bw / 2) / width
    row[cy] = (by + bh / 2) / height
    row[w] = bw / width
    row[h] = bh / height


def markdown_table() -> str:
    lines = ["| index | field | range | meaning |", "|---|---|---|---|"]
    for i, f in enumerate(FIELDS):
        lines.append(f"| {i} | `{f.name}` | [{f.low:g}, {f.high:g}] | {f.doc} |")
    lines.append(
        f"| {SIZE}.. | `range_0`.. | [0, 1] | only with `EnvConfig.range_beams` > 0 (off by "
        "default): the proximity ring, one field per beam, the first along the heading, "
        "counter-clockwise; free distance from the robot's edge / `range_max_m` |"
    )
    for k, f in enumerate(TRACK_FIELDS):
        lines.append(
            f"| +{k} | `{f.name}` | [{f.low:g}, {f.high:g}] | only with "
            f"`EnvConfig.track_fields` (off by default), after the ring: {f.doc} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown_table())
