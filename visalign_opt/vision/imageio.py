"""Reading camera images from files and drawing detection overlays."""

from __future__ import annotations

import math
import os
from pathlib import Path

import cv2
import numpy as np

from ..exceptions import InputError, VisionError
from .marks import MarkSpec
from .result import MarkDetection

SUFFIXES = (".png", ".tif", ".tiff", ".bmp")


def read_image(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a PNG, TIFF or BMP file as a 2-D grey image, keeping 8 or 16 bits.

    Colour images are converted to grey (ITU-R 601 weights); an alpha channel is dropped.

    Raises:
        InputError: the file is missing, of an unsupported type or cannot be decoded.
    """
    p = Path(path)
    if p.suffix.lower() not in SUFFIXES:
        raise InputError(f"image must be one of {', '.join(SUFFIXES)}, got {p.name!r}",
                         name="path")
    if not p.is_file():
        raise InputError(f"no such image file: {p}", name="path")
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(f"cannot decode image {p}", name="path")
    if img.ndim == 3:
        if img.shape[2] == 4:
            img = img[:, :, :3]
        img = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_BGR2GRAY)
    if img.dtype not in (np.uint8, np.uint16, np.float32):
        raise InputError(f"unsupported pixel type {img.dtype} in {p}", name="path")
    return img


def overlay(image: np.ndarray, detection: MarkDetection, spec: MarkSpec) -> np.ndarray:
    """A colour (BGR uint8) picture of ``image`` with the detected ring, cross and angle drawn.

    The ring is drawn in green (its fitted or nominal radii), the cross in magenta along its
    detected angle, the centres as small crosshairs, and the status written top left.
    """
    img = np.asarray(image, dtype=np.float32)
    lo, hi = float(img.min()), float(img.max())
    grey = np.zeros(img.shape, np.uint8) if hi <= lo else (
        (img - lo) * (255.0 / (hi - lo))).astype(np.uint8)
    out = cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
    shift = 4  # sub-pixel drawing: coordinates in 1/16 px
    s = float(1 << shift)

    def pt(x: float, y: float) -> tuple[int, int]:
        return int(round(x * s)), int(round(y * s))

    if detection.circle is not None:
        cx, cy = detection.circle
        radii = detection.circle_radii or (spec.ring_outer_radius, spec.ring_inner_radius)
        for r in radii:
            cv2.circle(out, pt(cx, cy), int(round(r * s)), (0, 200, 0), 1, cv2.LINE_AA, shift)
        _crosshair(out, cx, cy, (0, 200, 0), pt)
    if detection.cross is not None:
        px, py = detection.cross
        a = detection.cross_angle or 0.0
        hl = 0.5 * spec.cross_length
        for b in (a, a + 0.5 * math.pi):
            dx, dy = hl * math.cos(b), hl * math.sin(b)
            cv2.line(out, pt(px - dx, py - dy), pt(px + dx, py + dy), (200, 0, 200), 1,
                     cv2.LINE_AA, shift)
        _crosshair(out, px, py, (200, 0, 200), pt)
        cv2.putText(out, f"{math.degrees(a):.3f} deg", (int(px) + 8, int(py) - 8),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.45, (200, 0, 200), 1, cv2.LINE_AA)
    cv2.putText(out, f"{detection.method}: {detection.status}", (8, 20),
                cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 255) if not detection.ok else (0, 160, 0),
                1, cv2.LINE_AA)
    return out


def _crosshair(out, x, y, colour, pt) -> None:
    for dx, dy in ((6, 0), (0, 6)):
        cv2.line(out, pt(x - dx, y - dy), pt(x + dx, y + dy), colour, 1, cv2.LINE_AA, 4)


def write_image(path: str | os.PathLike[str], image: np.ndarray) -> None:
    """Write an image file (type from the suffix).

    Raises:
        VisionError: the file cannot be written.
    """
    p = Path(path)
    if p.suffix.lower() not in SUFFIXES:
        raise InputError(f"output must be one of {', '.join(SUFFIXES)}, got {p.name!r}",
                         name="path")
    p.parent.mkdir(parents=True, exist_ok=True)
    try:
        ok = cv2.imwrite(str(p), image)
    except cv2.error as err:
        raise VisionError(f"cannot write {p}: {err}") from err
    if not ok:
        raise VisionError(f"cannot write {p}")
