"""The per-robot observation vector: one table of named fields with their bounds.

The table is the documentation (``docs/OBSERVATIONS.md`` is generated from it by
``python -m envs.observations``) and the source of the observation space. Nothing here is
ground truth: poses are the robot's own odometry and what teammates share; the free-space
fields come from the robot's own camera image; every perception/fusion field comes from
camera images through the fusion state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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


def markdown_table() -> str:
    lines = ["| index | field | range | meaning |", "|---|---|---|---|"]
    for i, f in enumerate(FIELDS):
        lines.append(f"| {i} | `{f.name}` | [{f.low:g}, {f.high:g}] | {f.doc} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown_table())
