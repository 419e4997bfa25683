"""What perception is trained for: the target's colour and the camera's image size.

Perception recognises one target among look-alikes, and its models are trained for that
target (``perception.train``): the H-S histogram's hue bins and the proposal stage's hue
sectors are centred on the target's hue (its *hue anchor*), and the SVMs learn the target's
colour and shape against its look-alikes. A :class:`TargetSpec` is what a model file
records of this (``perception.classifier.LinearScoreModel.target``), so that a model is
never used for a scene it was not trained for without a word (``envs.targets`` checks it
against the env's config).

Hues here are OpenCV's 8-bit hue units (degrees / 2, in [0, 180)).
"""

from __future__ import annotations

import colorsys
import math
from dataclasses import dataclass
from typing import Any

__all__ = [
    "DEFAULT_IMAGE_SIZE",
    "DEFAULT_TARGET_RGB",
    "TargetSpec",
    "hue_anchor",
    "target_hue",
]

DEFAULT_TARGET_RGB: tuple[float, float, float] = (0.85, 0.12, 0.10)
"""The default target, a red toy car (``envs.EnvConfig.target_colour_rgb``); the shipped
models are trained for it."""
DEFAULT_IMAGE_SIZE: tuple[int, int] = (128, 96)
"""(width, height) of the camera images the shipped models are trained on."""


def _check_rgb(name: str, rgb: Any) -> tuple[float, float, float]:
    if (
        not isinstance(rgb, (tuple, list))
        or len(rgb) != 3
        or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and 0.0 <= v <= 1.0 for v in rgb
        )
    ):
        raise ValueError(f"{name} must be an (r, g, b) triple with values in [0, 1], got {rgb!r}")
    return (float(rgb[0]), float(rgb[1]), float(rgb[2]))


def target_hue(rgb: tuple[float, float, float]) -> float:
    """The hue of an RGB colour (components in [0, 1]) in OpenCV units, in [0, 180).

    ``(0.85, 0.12, 0.10)`` (the default red) -> 0.8; ``(0.1, 0.3, 0.85)`` (a blue) -> 112.0.
    """
    rgb = _check_rgb("rgb", rgb)
    return (colorsys.rgb_to_hsv(*rgb)[0] * 180.0) % 180.0


def hue_anchor(rgb: tuple[float, float, float]) -> int:
    """The integer hue the hue-binned stages centre on for a target of colour ``rgb``:
    ``floor(target_hue(rgb))`` (0 for the default red, 112 for ``(0.1, 0.3, 0.85)``)."""
    return int(math.floor(target_hue(rgb) + 1e-9)) % 180  # (112.0 - 1 ulp is 112)


@dataclass(frozen=True)
class TargetSpec:
    """The scene a model was trained for.

    Attributes:
        rgb: the target's colour (``EnvConfig.target_colour_rgb``), components in [0, 1].
        image_size: (width, height) of the camera images, pixels.
        trained_with: how the model was made (the ``perception.train`` arguments), for
            people; not compared.
    """

    rgb: tuple[float, float, float] = DEFAULT_TARGET_RGB
    image_size: tuple[int, int] = DEFAULT_IMAGE_SIZE
    trained_with: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "rgb", _check_rgb("target rgb", self.rgb))
        size = self.image_size
        if (
            not isinstance(size, (tuple, list))
            or len(size) != 2
            or not all(
                isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 65_536 for v in size
            )
        ):
            raise ValueError(
                f"image_size must be a (width, height) pair of integers in [1, 65536], got {size!r}"
            )
        object.__setattr__(self, "image_size", (int(size[0]), int(size[1])))
        if not isinstance(self.trained_with, str):
            raise ValueError(f"trained_with must be a string, got {self.trained_with!r}")

    @property
    def hue_anchor(self) -> int:
        """:func:`hue_anchor` of the target's colour."""
        return hue_anchor(self.rgb)

    def differences(
        self, rgb: tuple[float, float, float], image_size: tuple[int, int]
    ) -> dict[str, tuple[Any, Any]]:
        """What differs between this spec and a scene's target colour and image size:
        ``{"target_colour_rgb": (ours, theirs), "image_size": (ours, theirs)}``, the
        entries that differ only (colours compared to 1e-9 per component)."""
        theirs = _check_rgb("rgb", rgb)
        out: dict[str, tuple[Any, Any]] = {}
        if any(abs(a - b) > 1e-9 for a, b in zip(self.rgb, theirs, strict=True)):
            out["target_colour_rgb"] = (self.rgb, theirs)
        if tuple(image_size) != self.image_size:
            out["image_size"] = (self.image_size, tuple(image_size))
        return out
