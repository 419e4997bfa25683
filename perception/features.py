"""Appearance features of candidate boxes: HOG (shape) and Hue-Saturation histogram (colour).

These are the two features of the paper's experiment (Sec. IV: "Each robot uses HOG [13]
and H-S to represent the shape and color information of the target"). Every function takes
one RGB ``uint8`` image of shape ``(H, W, 3)`` and a batch of boxes ``(N, 4)`` given as
``(x, y, w, h)`` in pixels (x to the right, y down, top-left corner) and returns one row per
box.

Cropping: a box covers the pixels it touches, ``floor(x) .. ceil(x + w)`` by
``floor(y) .. ceil(y + h)``, clamped to the image. A box with a non-finite value, a
non-positive width or height, or no pixel inside the image is rejected with a
``ValueError`` that names ``boxes`` and the offending row.

HOG (Dalal & Triggs 2005, computed by ``cv2.HOGDescriptor``):
    The crop is first widened on its shorter side (about its centre, image edges
    replicated) to the window's aspect ratio, so a tall pillar and a long car keep their
    silhouettes, then resized (``cv2.INTER_AREA``) to a fixed window of
    ``HOG_WIN_SIZE = (32, 24)`` px (width, height): a 4:3 window is a compromise between a
    car seen from the side (about 2:1) and from the front (about 1.3:1).
    ``blockSize = (8, 8)``, ``blockStride = (4, 4)``, ``cellSize = (4, 4)``, ``nbins = 9``
    (unsigned gradients, 0-180 deg), OpenCV's defaults otherwise (Gaussian block weighting,
    L2-Hys block normalisation with threshold 0.2, square-root gamma correction). That is
    8 x 6 cells, 7 x 5 overlapping blocks of 2 x 2 cells, so
    ``HOG_DIM = 7 * 5 * 2 * 2 * 9 = 1260``. OpenCV takes the strongest gradient of the three
    colour channels, so the RGB crop is used directly.
    For speed all crops of one call are tiled into one strip (each with a one-pixel
    ``BORDER_REFLECT_101`` frame, the border rule OpenCV applies at an image edge) and
    described by one ``compute`` call; this gives exactly the per-crop descriptors.

H-S histogram:
    The image is converted to HSV once (``cv2.COLOR_RGB2HSV``: H in [0, 180), S and V in
    [0, 256)). Each crop gets a ``HS_HUE_BINS x HS_SAT_BINS = 16 x 8`` histogram over
    ``[0, 180) x [0, 256)`` (``cv2.calcHist``), flattened hue-major (index
    ``hue_bin * 8 + sat_bin``) and L1-normalised. The hue is first turned by a hue offset
    (mod 180) that centres hue bin 0 on the target's hue: ``hs_hue_offset(anchor) =
    (HS_HUE_OFFSET - anchor) mod 180`` with ``HS_HUE_OFFSET = 6`` (about half a bin) and the
    target's integer hue ``anchor`` (``perception.target.hue_anchor``), so bin 0 holds the
    hues ``anchor - 6 .. anchor + 5`` and the bins are centred on ``anchor + k * 11.25``.
    A model records its offset (``feature_parameters``) and its target, and the pipeline
    extracts with the offset of its models. For the default red target (hue 0.8, anchor 0)
    the offset is 6 and the bins are centred on 0, 11.25, 22.5, ... (hue bin 0 holds hues
    174 .. 5): as in the proposals' sectors, red, which wraps around 0/180, falls in one bin,
    and the target's red and its near twins (22 degrees off: hue about 12 and 170) lie in the
    middle of three bins rather than on bin edges, where a little shading moved pixels
    between the target's bin and a twin's (held-out evaluator: near twins 0.914 -> 0.986
    fused, fused accuracy 0.962 -> 0.973). A target of any other hue gets the same
    arrangement around its own hue. The other H-S settings assume no hue: 16 x 8 bins over
    the whole hue and saturation ranges, and the two pixel rules below (dark pixels, the
    floor's colour) read brightness and the frame's floor, not a hue.
    Nearly black pixels (V < ``HS_MIN_VALUE`` = 24) are left out through a mask, because
    their hue and saturation are dominated by noise (a pixel (5, 0, 2) has S = 255). Nearly
    white pixels are kept: their saturation is close to 0, which is stable and informative
    (grey and white surfaces fall in the first saturation bin).
    Pixels of the frame's floor colour are left out too: the floor is one untextured,
    nearly grey plane, so its rendered colour is the tint of the camera's light (saturation
    up to about 100, any hue) and says nothing about the object in the box. The floor colour
    comes from the image alone (``floor_colour``: the colour of more than half of the bottom
    ``HS_FLOOR_ROWS = 2`` rows, the ground just ahead of the robot); pixels within
    ``HS_FLOOR_TOLERANCE = 6`` of it on every RGB channel are floor; a frame without such a
    colour keeps every pixel (evaluator: fused accuracy 0.973 -> 0.975). White-balancing the
    crops by the floor's tint instead (von Kries gains that make the floor grey) was measured
    and is worse (fused 0.962 -> 0.953, near twins 0.914 -> 0.83): the floor is lit by the
    tinted diffuse light from above, the objects' visible sides mostly by the untinted
    ambient term, so the floor's gains over-correct the objects.
    If every pixel of a crop is left out, the histogram of the whole crop is used instead,
    so every row always sums to 1.
"""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from common.checks import check_image

__all__ = [
    "HOG_BLOCK_SIZE",
    "HOG_BLOCK_STRIDE",
    "HOG_CELL_SIZE",
    "HOG_DIM",
    "HOG_NBINS",
    "HOG_WIN_SIZE",
    "HS_DIM",
    "HS_FLOOR_ROWS",
    "HS_FLOOR_TOLERANCE",
    "HS_HUE_BINS",
    "HS_HUE_OFFSET",
    "HS_HUE_RANGE",
    "HS_MIN_VALUE",
    "HS_SAT_BINS",
    "HS_SAT_RANGE",
    "colour_range",
    "extract_features",
    "extract_features_many",
    "feature_parameters",
    "floor_colour",
    "hog_features",
    "hs_histograms",
    "hs_hue_offset",
]

HOG_WIN_SIZE: tuple[int, int] = (32, 24)
"""HOG window (width, height) in px; every crop is resized to it."""
HOG_BLOCK_SIZE: tuple[int, int] = (8, 8)
"""HOG block (width, height) in px (2 x 2 cells)."""
HOG_BLOCK_STRIDE: tuple[int, int] = (4, 4)
"""HOG block stride (x, y) in px (blocks overlap by half)."""
HOG_CELL_SIZE: tuple[int, int] = (4, 4)
"""HOG cell (width, height) in px."""
HOG_NBINS: int = 9
"""Unsigned orientation bins over 0-180 deg."""
HOG_DIM: int = (
    ((HOG_WIN_SIZE[0] - HOG_BLOCK_SIZE[0]) // HOG_BLOCK_STRIDE[0] + 1)
    * ((HOG_WIN_SIZE[1] - HOG_BLOCK_SIZE[1]) // HOG_BLOCK_STRIDE[1] + 1)
    * (HOG_BLOCK_SIZE[0] // HOG_CELL_SIZE[0])
    * (HOG_BLOCK_SIZE[1] // HOG_CELL_SIZE[1])
    * HOG_NBINS
)
"""Length of one HOG descriptor (1260)."""
_HOG_RESIZE_INTERPOLATION: int = cv2.INTER_AREA
_HOG_L2HYS_THRESHOLD: float = 0.2

HS_HUE_BINS: int = 16
"""Hue bins over ``HS_HUE_RANGE`` (OpenCV 8-bit hue, degrees / 2)."""
HS_SAT_BINS: int = 8
"""Saturation bins over ``HS_SAT_RANGE``."""
HS_HUE_RANGE: tuple[int, int] = (0, 180)
HS_SAT_RANGE: tuple[int, int] = (0, 256)
HS_MIN_VALUE: int = 24
"""Pixels with HSV value (brightness) below this are left out of the histogram."""
HS_DIM: int = HS_HUE_BINS * HS_SAT_BINS
"""Length of one H-S histogram (128)."""
HS_HUE_OFFSET: int = 6
"""About half a bin: the hue offset of a target whose hue anchor is 0 (the default red), for
which the bins are centred on hue 0 + k * 11.25; ``hs_hue_offset`` gives any target's."""
HS_FLOOR_ROWS: int = 2
"""Bottom image rows the floor colour is read from (``floor_colour``)."""
HS_FLOOR_TOLERANCE: int = 6
"""Largest difference per RGB channel of a floor pixel from the floor colour."""

# Frame added around every tiled HOG crop; one pixel is all the [-1, 0, 1] gradient reads.
_TILE_BORDER = 1


def hs_hue_offset(anchor: int) -> int:
    """The H-S hue offset that centres hue bin 0 on the integer hue ``anchor`` (OpenCV
    units, ``perception.target.hue_anchor`` of the target): ``(HS_HUE_OFFSET - anchor) mod
    180``; 6 for the default red (anchor 0), 74 for anchor 112 (a blue).

    Raises:
        ValueError: ``anchor`` is not an integer in [0, 180).
    """
    _check_hue("anchor", anchor)
    return (HS_HUE_OFFSET - int(anchor)) % 180


def _check_hue(name: str, value: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 0 <= value < 180:
        raise ValueError(f"{name} must be an integer hue in [0, 180), got {value!r}")


def feature_parameters(feature: str, hue_offset: int = HS_HUE_OFFSET) -> dict[str, float]:
    """The extraction parameters of one feature, as plain numbers.

    Stored inside every classifier model file so that a model trained with other
    parameters is detected when it is loaded.

    Args:
        feature: ``"hog"`` or ``"hs"``.
        hue_offset: the H-S hue offset (``hs_hue_offset`` of the target's hue anchor).

    Returns:
        A fresh dict ``name -> number``.

    Raises:
        ValueError: if ``feature`` is not ``"hog"`` or ``"hs"``, or a bad ``hue_offset``.
    """
    _check_hue("hue_offset", hue_offset)
    if feature == "hog":
        return {
            "win_width": float(HOG_WIN_SIZE[0]),
            "win_height": float(HOG_WIN_SIZE[1]),
            "block_width": float(HOG_BLOCK_SIZE[0]),
            "block_height": float(HOG_BLOCK_SIZE[1]),
            "block_stride_x": float(HOG_BLOCK_STRIDE[0]),
            "block_stride_y": float(HOG_BLOCK_STRIDE[1]),
            "cell_width": float(HOG_CELL_SIZE[0]),
            "cell_height": float(HOG_CELL_SIZE[1]),
            "nbins": float(HOG_NBINS),
            "l2hys_threshold": _HOG_L2HYS_THRESHOLD,
            "resize_interpolation": float(_HOG_RESIZE_INTERPOLATION),
            "dim": float(HOG_DIM),
        }
    if feature == "hs":
        return {
            "hue_bins": float(HS_HUE_BINS),
            "sat_bins": float(HS_SAT_BINS),
            "hue_max": float(HS_HUE_RANGE[1]),
            "hue_offset": float(hue_offset),
            "sat_max": float(HS_SAT_RANGE[1]),
            "min_value": float(HS_MIN_VALUE),
            "floor_rows": float(HS_FLOOR_ROWS),
            "floor_tolerance": float(HS_FLOOR_TOLERANCE),
            "dim": float(HS_DIM),
        }
    raise ValueError(f"feature must be 'hog' or 'hs', got {feature!r}")


@functools.lru_cache(maxsize=1)
def _hog_descriptor() -> cv2.HOGDescriptor:
    # Created on first use (not at import) and reused: construction costs more than a compute.
    return cv2.HOGDescriptor(
        HOG_WIN_SIZE,
        HOG_BLOCK_SIZE,
        HOG_BLOCK_STRIDE,
        HOG_CELL_SIZE,
        HOG_NBINS,
        1,  # derivAperture
        -1.0,  # winSigma: default Gaussian block weighting
        cv2.HOGDESCRIPTOR_L2HYS,
        _HOG_L2HYS_THRESHOLD,
        True,  # gammaCorrection
        cv2.HOGDESCRIPTOR_DEFAULT_NLEVELS,
        False,  # signedGradient
    )


def _crop_bounds(boxes: ArrayLike, width: int, height: int) -> list[tuple[int, int, int, int]]:
    """Validated integer crop bounds, one ``(x0, y0, x1, y1)`` per box (end exclusive).

    Plain Python on the few boxes of a frame: numpy's per-call overhead is larger than
    the arithmetic here (IEEE double either way, so the bounds are the same)."""
    arr = np.asarray(boxes, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"boxes must have shape (N, 4) as (x, y, w, h), got shape {arr.shape}")
    rows = arr.tolist()
    for i, (x, y, w, h) in enumerate(rows):
        if not (
            math.isfinite(x)
            and math.isfinite(y)
            and math.isfinite(w)
            and math.isfinite(h)
            and w > 0
            and h > 0
        ):
            raise ValueError(
                f"boxes[{i}] = {(x, y, w, h)} is degenerate: "
                "(x, y, w, h) must be finite with w > 0 and h > 0"
            )
    bounds = []
    for i, (x, y, w, h) in enumerate(rows):
        x0, y0 = min(max(math.floor(x), 0), width), min(max(math.floor(y), 0), height)
        x1 = min(max(math.ceil(x + w), 0), width)
        y1 = min(max(math.ceil(y + h), 0), height)
        if x1 <= x0 or y1 <= y0:
            raise ValueError(
                f"boxes[{i}] = {(x, y, w, h)} has no pixel inside the {width} x {height} image"
            )
        bounds.append((x0, y0, x1, y1))
    return bounds


def _hog_windows(bounds: list[tuple[int, int, int, int]]) -> list[tuple[int, int, int, int]]:
    """Windows of the HOG aspect ratio around the crops: the shorter side of each crop is
    widened (about its centre) so that the window has the aspect of ``HOG_WIN_SIZE``; the
    object keeps its shape in the descriptor instead of being stretched to the window.
    (``round`` is half-to-even, like ``np.round``.)"""
    aspect = HOG_WIN_SIZE[0] / HOG_WIN_SIZE[1]
    out = []
    for x0, y0, x1, y1 in bounds:
        w, h = float(x1 - x0), float(y1 - y0)
        cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        ww, hh = max(w, h * aspect), max(h, w / aspect)
        out.append((round(cx - ww / 2), round(cy - hh / 2), round(cx + ww / 2), round(cy + hh / 2)))
    return out


def _hog_of_crops(
    crops: list[tuple[NDArray[np.uint8], list[tuple[int, int, int, int]]]],
) -> NDArray[np.float32]:
    """HOG descriptors of the crops of one or more images, in order, with one ``compute``
    call over one strip of tiles (the descriptors do not depend on the batch)."""
    n = sum(len(bounds) for _, bounds in crops)
    if n == 0:
        return np.zeros((0, HOG_DIM), dtype=np.float32)
    win_w, win_h = HOG_WIN_SIZE
    b = _TILE_BORDER
    tile_h, tile_w = win_h + 2 * b, win_w + 2 * b
    strip = np.empty((n * tile_h, tile_w, 3), dtype=np.uint8)
    tiles = strip.reshape(n, tile_h, tile_w, 3)  # a view: tile i is rows i * tile_h ...
    i = 0
    for image, bounds in crops:
        if not bounds:
            continue
        windows = _hog_windows(bounds)
        # Windows may reach past the image: read them from an edge-replicated copy.
        height, width = image.shape[:2]
        pad = max(0, max(max(-x0, -y0, x1 - width, y1 - height) for x0, y0, x1, y1 in windows))
        source = (
            image
            if pad == 0
            else cv2.copyMakeBorder(image, pad, pad, pad, pad, cv2.BORDER_REPLICATE)
        )
        for x0, y0, x1, y1 in windows:
            # (OpenCV writes into the tile's interior, a strided view of the strip)
            cv2.resize(
                source[y0 + pad : y1 + pad, x0 + pad : x1 + pad],
                HOG_WIN_SIZE,
                dst=tiles[i, b : b + win_h, b : b + win_w],
                interpolation=_HOG_RESIZE_INTERPOLATION,
            )
            i += 1
    # Every tile's border at once, as cv2.BORDER_REFLECT_101 makes it (the border pixel k
    # away from the edge mirrors the interior pixel k + 1 inside it): rows, then columns
    # over the full height, so the corners mirror on both axes.
    for k in range(b):
        tiles[:, b - 1 - k] = tiles[:, b + 1 + k]
        tiles[:, b + win_h + k] = tiles[:, b + win_h - 2 - k]
    for k in range(b):
        tiles[:, :, b - 1 - k] = tiles[:, :, b + 1 + k]
        tiles[:, :, b + win_w + k] = tiles[:, :, b + win_w - 2 - k]
    locations = tuple((b, k * tile_h + b) for k in range(n))
    descriptors = _hog_descriptor().compute(strip, HOG_BLOCK_STRIDE, (0, 0), locations)
    return np.ascontiguousarray(descriptors, dtype=np.float32).reshape(n, HOG_DIM)


@functools.lru_cache(maxsize=16)
def _hue_offset_lut(hue_offset: int) -> NDArray[np.uint8]:
    """``cv2.LUT`` table of an HSV image: hue ``h -> (h + hue_offset) mod 180``,
    saturation and value unchanged (read-only: it is shared)."""
    lut = np.repeat(np.arange(256, dtype=np.uint8)[:, None], 3, axis=1)
    lut[:180, 0] = (np.arange(180) + hue_offset) % 180
    lut = lut.reshape(256, 1, 3)
    lut.setflags(write=False)
    return lut


def floor_colour(
    image: NDArray[np.uint8], rows: int = HS_FLOOR_ROWS
) -> tuple[int, int, int] | None:
    """The frame's floor colour: the RGB colour of more than half of the pixels of the
    bottom ``rows`` rows, or None if no colour covers that many (also the free-space
    stage's per-frame vote, ``perception.freespace``).

    Such a colour, if any, is unique and is the per-channel median of those pixels, so the
    median is the only candidate and one count checks it. The colour of the bottom row's
    middle pixel is counted first: when it covers more than half, it is that colour (the
    floor, in most frames), and the median is not needed.
    """
    bottom = image[-rows:]
    n = bottom.shape[0] * bottom.shape[1]
    c = tuple(bottom[-1, bottom.shape[1] // 2].tolist())
    if 2 * cv2.countNonZero(cv2.inRange(bottom, c, c)) > n:
        return c
    c = tuple(int(v) for v in np.partition(bottom.reshape(n, 3), n // 2, axis=0)[n // 2])
    if 2 * cv2.countNonZero(cv2.inRange(bottom, c, c)) > n:
        return c
    return None


def colour_range(
    rgb: tuple[int, int, int], tolerance: int
) -> tuple[tuple[int, int, int], tuple[int, int, int]]:
    """``(low, high)``, the ``cv2.inRange`` bounds of the colours within ``tolerance`` of
    ``rgb`` in every channel, clipped to [0, 255]: what counts as the floor colour here (the
    H-S histograms leave such pixels out) and in ``perception.freespace``."""
    r, g, b = rgb
    low = (max(r - tolerance, 0), max(g - tolerance, 0), max(b - tolerance, 0))
    return low, (min(r + tolerance, 255), min(g + tolerance, 255), min(b + tolerance, 255))


def _hs_from_bounds(
    hsv: NDArray[np.uint8],
    bounds: list[tuple[int, int, int, int]],
    image: NDArray[np.uint8] | None = None,
    hue_offset: int = HS_HUE_OFFSET,
) -> NDArray[np.float32]:
    """H-S histograms of the crops; with the RGB ``image``, its floor-coloured pixels are
    left out (see the module docstring)."""
    n = len(bounds)
    out = np.empty((n, HS_DIM), dtype=np.float32)
    bins = [HS_HUE_BINS, HS_SAT_BINS]
    ranges = [HS_HUE_RANGE[0], HS_HUE_RANGE[1], HS_SAT_RANGE[0], HS_SAT_RANGE[1]]
    if n == 0:
        return out
    # the mask of kept pixels (255), over the rectangle that holds every crop
    x0s, y0s, x1s, y1s = zip(*bounds, strict=True)
    ux0, uy0, ux1, uy1 = min(x0s), min(y0s), max(x1s), max(y1s)
    rect = hsv[uy0:uy1, ux0:ux1]
    bright = cv2.inRange(rect, (0, 0, HS_MIN_VALUE), (255, 255, 255))
    # hue turned by hue_offset (saturation and value unchanged): bin 0 centred on the
    # target's hue
    shifted = cv2.LUT(rect, _hue_offset_lut(int(hue_offset)))
    floor = None if image is None else floor_colour(image)
    if floor is not None:
        on_floor = cv2.inRange(image[uy0:uy1, ux0:ux1], *colour_range(floor, HS_FLOOR_TOLERANCE))
        cv2.subtract(bright, on_floor, dst=bright)  # 255 - 255 = 0: floor pixels left out
    # the counts of every crop straight into its row of ``out`` (a contiguous view)
    for i, (x0, y0, x1, y1) in enumerate(bounds):
        crop = shifted[y0 - uy0 : y1 - uy0, x0 - ux0 : x1 - ux0]
        mask = bright[y0 - uy0 : y1 - uy0, x0 - ux0 : x1 - ux0]
        cv2.calcHist([crop], [0, 1], mask, bins, ranges, hist=out[i].reshape(bins))
    totals = out.sum(axis=1, dtype=np.float64)  # (integer counts: exact)
    empty = [i for i, total in enumerate(totals.tolist()) if total <= 0.0]
    for i in empty:  # every pixel left out: the whole crop
        x0, y0, x1, y1 = bounds[i]
        crop = shifted[y0 - uy0 : y1 - uy0, x0 - ux0 : x1 - ux0]
        cv2.calcHist([crop], [0, 1], None, bins, ranges, hist=out[i].reshape(bins))
        totals[i] = out[i].sum(dtype=np.float64)
    # float32 counts times the float32 of 1 / total, row by row
    out *= (1.0 / totals).astype(np.float32)[:, None]
    return out


def hog_features(image: NDArray[np.uint8], boxes: ArrayLike) -> NDArray[np.float32]:
    """HOG descriptors of the boxes of one RGB image.

    Args:
        image: RGB ``uint8`` array ``(H, W, 3)``.
        boxes: ``(N, 4)`` boxes ``(x, y, w, h)`` in px; clamped to the image.

    Returns:
        ``(N, HOG_DIM)`` float32, one descriptor per box (row order of ``boxes``).

    Raises:
        ValueError: bad ``image`` or a degenerate box in ``boxes``.
    """
    image = check_image("image", image)
    bounds = _crop_bounds(boxes, image.shape[1], image.shape[0])
    return _hog_of_crops([(image, bounds)])


def _hsv_of(image: NDArray[np.uint8], hsv: NDArray[np.uint8] | None) -> NDArray[np.uint8]:
    """``hsv`` checked against the (checked) RGB ``image``, or ``image`` converted to HSV."""
    if hsv is None:
        return cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
    if check_image("hsv", hsv).shape != image.shape:
        raise ValueError(f"hsv must have the image's shape {image.shape}, got {hsv.shape}")
    return hsv


def hs_histograms(
    image: NDArray[np.uint8],
    boxes: ArrayLike,
    hsv: NDArray[np.uint8] | None = None,
    hue_offset: int = HS_HUE_OFFSET,
) -> NDArray[np.float32]:
    """L1-normalised Hue-Saturation histograms of the boxes of one RGB image, without the
    frame's floor-coloured pixels (see the module docstring).

    Args:
        image: RGB ``uint8`` ``(H, W, 3)`` image (the floor colour is read from it).
        boxes: ``(N, 4)`` boxes ``(x, y, w, h)`` in px; clamped to the image.
        hsv: the same image already converted with ``cv2.COLOR_RGB2HSV`` (pass it when
            several calls share one frame, to convert it only once), or None.
        hue_offset: added to the hue before binning (``hs_hue_offset`` of the target).

    Returns:
        ``(N, HS_DIM)`` float32 histograms, index ``hue_bin * HS_SAT_BINS + sat_bin``, each
        row summing to 1.

    Raises:
        ValueError: bad image, a degenerate box in ``boxes`` or a bad ``hue_offset``.
    """
    image = check_image("image", image)
    _check_hue("hue_offset", hue_offset)
    bounds = _crop_bounds(boxes, image.shape[1], image.shape[0])
    return _hs_from_bounds(_hsv_of(image, hsv), bounds, image, hue_offset)


def extract_features(
    image: NDArray[np.uint8],
    boxes: ArrayLike,
    hsv: NDArray[np.uint8] | None = None,
    hue_offset: int = HS_HUE_OFFSET,
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Both features of the boxes of one RGB image, validating and converting it once.

    Args:
        image: RGB ``uint8`` array ``(H, W, 3)``.
        boxes: ``(N, 4)`` boxes ``(x, y, w, h)`` in px; clamped to the image.
        hsv: the same image already converted with ``cv2.COLOR_RGB2HSV`` (e.g. by the
            proposal stage), or None to convert it here.
        hue_offset: the H-S hue offset (``hs_hue_offset`` of the target).

    Returns:
        ``(hog, hs)``: ``(N, HOG_DIM)`` and ``(N, HS_DIM)`` float32 arrays.

    Raises:
        ValueError: bad ``image``, a degenerate box in ``boxes`` or a bad ``hue_offset``.
    """
    return extract_features_many([image], [boxes], [hsv], hue_offset)


def extract_features_many(
    images: list[NDArray[np.uint8]],
    boxes: list[ArrayLike],
    hsvs: list[NDArray[np.uint8] | None] | None = None,
    hue_offset: int = HS_HUE_OFFSET,
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """``extract_features`` of several images at once (e.g. the robots' frames of one
    step): the rows of every image's boxes, in order, as one array per feature. The HOG
    descriptors of all crops come from one ``compute`` call; each row equals what
    ``extract_features`` gives for its image alone.

    Raises:
        ValueError: lists of different lengths, or as ``extract_features`` (the message
            names the image's index).
    """
    _check_hue("hue_offset", hue_offset)
    hsvs = [None] * len(images) if hsvs is None else hsvs
    if not len(images) == len(boxes) == len(hsvs):
        raise ValueError(
            f"images, boxes and hsvs must have the same length, got "
            f"{len(images)}, {len(boxes)} and {len(hsvs)}"
        )
    crops, hs_rows = [], []
    for k, (image, image_boxes, hsv) in enumerate(zip(images, boxes, hsvs, strict=True)):
        image = check_image("image" if len(images) == 1 else f"images[{k}]", image)
        bounds = _crop_bounds(image_boxes, image.shape[1], image.shape[0])
        crops.append((image, bounds))
        hs_rows.append(_hs_from_bounds(_hsv_of(image, hsv), bounds, image, hue_offset))
    hs = np.concatenate(hs_rows) if hs_rows else np.zeros((0, HS_DIM), np.float32)
    return _hog_of_crops(crops), hs
