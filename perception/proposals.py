"""Candidate regions from the camera image alone.

The scene's background (floor, walls, sky) is weakly coloured, while the target and its
look-alikes are strongly coloured objects. Saturation does not change when the light scales
the image, and the tinted part of the light only reaches the diffuse term, so a fixed
saturation threshold separates them under every light of the ``illumination`` preset
(measured over 450 random lights: floor saturation <= 102, target median >= 215, in OpenCV
units). The stage keeps the saturated, not-too-dark pixels, splits them into hue sectors
(adjacent objects of different colours give separate boxes), closes small gaps (cabin/body)
and returns the bounding boxes of the connected components.

Nothing here uses ground truth: the only input is the RGB image.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from common.checks import check_image, check_number


@dataclass(frozen=True)
class ProposalConfig:
    """Parameters of the proposal stage (OpenCV units: hue in [0, 180), S and V in [0, 255]).

    Attributes:
        min_saturation: saturation at or above which a pixel is foreground.
        min_value: brightness below which a pixel is ignored (too dark for a stable hue).
        sky_level: pixels with every channel at or above this are background (the renderer's
            clear colour is white).
        hue_bins: number of hue sectors; components are found per sector (adjacent objects
            of different colour stay apart).
        hue_centre: the hue sector 0 is centred on: the target's hue anchor
            (``perception.target.hue_anchor``; ``RobotPerception`` takes it from its
            models), so the target's pixels fall in the middle of one sector, not on a
            sector edge where shading would split the car into two components. 0 for the
            default red, which wraps around 0/180 and so falls in one sector.
        close_px: size of the morphological closing kernel.
        min_area_px: components smaller than this are dropped.
        min_side_px: components narrower or shorter than this are dropped (a tracker needs
            a few pixels on each side).
        max_boxes: at most this many boxes (largest first).
        grow_bottom: fraction of the box height added below (wheels are dark, not coloured).
    """

    min_saturation: int = 140
    min_value: int = 40
    sky_level: int = 250
    hue_bins: int = 6
    hue_centre: int = 0
    close_px: int = 3
    min_area_px: int = 10
    min_side_px: int = 3
    max_boxes: int = 12
    grow_bottom: float = 0.0

    def __post_init__(self) -> None:
        for name, low, high in (
            ("min_saturation", 0, 255),
            ("min_value", 0, 255),
            ("sky_level", 0, 256),
            ("hue_bins", 1, 36),
            ("hue_centre", 0, 179),
            ("close_px", 1, 15),
            ("min_area_px", 1, 10_000),
            ("min_side_px", 2, 64),
            ("max_boxes", 1, 256),
        ):
            check_number(name, getattr(self, name), low, high, integer=True)
            object.__setattr__(self, name, int(getattr(self, name)))
        check_number("grow_bottom", self.grow_bottom, 0.0, 1.0)
        object.__setattr__(self, "grow_bottom", float(self.grow_bottom))


class ProposalExtractor:
    """Image -> candidate boxes (x, y, w, h). Reuses its buffers between calls."""

    def __init__(self, config: ProposalConfig | None = None) -> None:
        self.config = config or ProposalConfig()
        k = self.config.close_px
        self._kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (k, k))
        # Hue -> sector, sector 0 centred on hue_centre (0: red wraps around 0/180).
        bins = self.config.hue_bins
        hue = np.arange(256) - self.config.hue_centre
        # (1 + sector: 0 is left for the background)
        self._sector_lut = (1 + (((hue + 90 // bins) % 180) * bins) // 180).astype(np.uint8)
        self.last_hsv: NDArray[np.uint8] | None = None
        # An 8-bit pixel with every channel >= L has saturation
        # 255 (max - min) / max <= 255 (255 - L) / L; when min_saturation is above that (by
        # a rounding margin), no sky pixel is foreground and the sky mask is skipped.
        level = self.config.sky_level
        self._sky_can_pass = level == 0 or (
            self.config.min_saturation <= 255 * (255 - level) / level + 1
        )

    def __call__(self, image: NDArray[np.uint8]) -> NDArray[np.float64]:
        """Candidate boxes, shape (N, 4), float, as (x, y, w, h) in pixels, largest first.

        Also leaves the image's HSV in ``last_hsv`` for the colour features, so the image
        is converted once.

        Raises:
            ValueError: ``image`` is not a ``uint8`` RGB array ``(H, W, 3)``, ``H, W >= 1``.
        """
        check_image("image", image)
        cfg = self.config
        h, w = image.shape[:2]
        hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
        self.last_hsv = hsv
        fg = cv2.inRange(hsv, (0, cfg.min_saturation, cfg.min_value), (180, 255, 255))
        if self._sky_can_pass:
            sky = cv2.inRange(image, (cfg.sky_level,) * 3, (255, 255, 255))
            cv2.bitwise_and(fg, cv2.bitwise_not(sky), dst=fg)
        # The per-pixel work below runs inside the foreground's bounding rectangle (about a
        # sixth of a typical frame); the sector masks are zero outside it, as they would be
        # if computed on the whole image.
        fx, fy, fw, fh = cv2.boundingRect(fg)
        if fw == 0:
            return np.zeros((0, 4))
        if fw == 1 and fh == 1:  # (OpenCV's compare takes a 1 x 1 array for a scalar)
            fx, fw = min(fx, w - 2), 2
        inside = (slice(fy, fy + fh), slice(fx, fx + fw))
        # 1 + hue sector where foreground, 0 elsewhere (fg is 0 or 255).
        labels = cv2.bitwise_and(
            cv2.LUT(cv2.extractChannel(hsv[inside], 0), self._sector_lut), fg[inside]
        )
        mask = np.zeros((h, w), dtype=np.uint8)
        sector = mask[inside]  # a view: the compares write into the whole-image mask
        pad = cfg.close_px  # the closing never reaches this far past the sector's pixels
        found, origins = [], []
        # pixels per sector, all in one histogram of the label image (exact counts in
        # float32); a sector's mask is made only when it has enough of them
        counts = cv2.calcHist([labels], [0], None, [cfg.hue_bins + 1], [0, cfg.hue_bins + 1])
        min_area = cfg.min_area_px
        sectors = [b for b, count in enumerate(counts.ravel().tolist()[1:]) if count >= min_area]
        for b in sectors:
            cv2.compare(labels, b + 1, cv2.CMP_EQ, dst=sector)
            # Work on the sector's bounding rectangle plus a margin: the closing and the
            # components are the same as on the whole image, at a fraction of the cost.
            rx, ry, rw, rh = cv2.boundingRect(sector)
            rx, ry = rx + fx, ry + fy
            # (even origin: the labelling scans 2x2 blocks, so the component order, which
            # breaks ties between equal areas, stays that of the whole image)
            x0, y0 = max(rx - pad, 0) & ~1, max(ry - pad, 0) & ~1
            x1, y1 = min(rx + rw + pad, w), min(ry + rh + pad, h)
            roi = cv2.morphologyEx(mask[y0:y1, x0:x1], cv2.MORPH_CLOSE, self._kernel)
            _, _, stats, _ = cv2.connectedComponentsWithStats(roi, connectivity=8)
            found.append(stats[1:])
            origins.append((x0, y0))
        # Every sector's components in image coordinates, the size test, largest first
        # (a stable sort: equal areas keep the sectors' order). Plain Python on the few
        # rows: numpy's per-call cost is larger than the arithmetic (IEEE double either
        # way; ``round`` is half-to-even like ``np.round``).
        rows = []
        min_side = cfg.min_side_px
        for stats, (x0, y0) in zip(found, origins, strict=True):
            for x, y, bw, bh, area in stats.tolist():
                if area >= min_area and min(bw, bh) >= min_side:
                    rows.append((x + x0, y + y0, bw, bh, area))
        if not rows:
            return np.zeros((0, 4))
        rows.sort(key=lambda row: -row[4])
        grow_bottom = cfg.grow_bottom
        return np.array(
            [
                (x, y, min(bw, w - x), min(bh + round(bh * grow_bottom), h - y))
                for x, y, bw, bh, _ in rows[: cfg.max_boxes]
            ],
            dtype=np.float64,
        )
