"""Reading camera images from files and drawing detection overlays."""

from __future__ import annotations

import contextlib
import math
import os
import threading
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from .._validate import output_path
from ..exceptions import InputError, ParameterError, VisionError
from .marks import MarkSpec
from .preprocess import as_float_image
from .result import MarkDetection

SUFFIXES = (".png", ".tif", ".tiff", ".bmp")


_QUIET_LOCK = threading.Lock()
_quiet_depth = 0  # the _quiet_codecs blocks open, over all threads
_quiet_saved: int | None = None  # the log level to restore when the last one closes


@contextlib.contextmanager
def _quiet_codecs() -> Iterator[None]:
    """Silence OpenCV's own log while a file is decoded or encoded.

    The codecs (libtiff above all) print their complaints about a corrupt file to the process's
    stderr; the failure is reported once, as this module's exception, instead. The level is
    process-wide, so the blocks are counted: a reader thread and this one may overlap, and the
    level the first one found comes back when the last one closes.
    """
    global _quiet_depth, _quiet_saved
    log = getattr(getattr(cv2, "utils", None), "logging", None)
    if log is None:  # pragma: no cover - OpenCV builds without the logging module
        yield
        return
    with _QUIET_LOCK:
        if _quiet_depth == 0:
            _quiet_saved = log.getLogLevel()
            log.setLogLevel(log.LOG_LEVEL_SILENT)
        _quiet_depth += 1
    try:
        yield
    finally:
        with _QUIET_LOCK:
            _quiet_depth -= 1
            if _quiet_depth == 0 and _quiet_saved is not None:
                log.setLogLevel(_quiet_saved)


def read_image(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a PNG, TIFF or BMP file as a 2-D grey image, keeping 8 or 16 bits.

    Colour images are converted to grey (ITU-R 601 weights); an alpha channel is dropped.

    Raises:
        InputError: the file is missing, of an unsupported type or cannot be decoded.
    """
    if not isinstance(path, str | os.PathLike) or not os.fspath(path):
        raise InputError(f"path must be a file name, got {path!r}", name="path")
    p = Path(path)
    if p.suffix.lower() not in SUFFIXES:
        raise InputError(f"image must be one of {', '.join(SUFFIXES)}, got {p.name!r}",
                         name="path")
    if not p.is_file():
        raise InputError(f"no such image file: {p}", name="path")
    try:
        with _quiet_codecs():
            img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    except cv2.error as err:  # a corrupt file some decoders raise on
        raise InputError(f"cannot decode image {p}: {err}", name="path") from err
    if img is None or img.size == 0:
        raise InputError(f"cannot decode image {p} (corrupt, empty or not an image)",
                         name="path")
    if img.ndim == 3:
        channels = img.shape[2]
        if channels in (1, 2):  # grey, or grey + alpha
            img = img[:, :, 0]
        elif channels in (3, 4):  # BGR, or BGR + alpha
            img = cv2.cvtColor(np.ascontiguousarray(img[:, :, :3]), cv2.COLOR_BGR2GRAY)
        else:
            raise InputError(f"unsupported image with {channels} channels in {p}", name="path")
    if img.ndim != 2 or img.dtype not in (np.uint8, np.uint16, np.float32):
        raise InputError(f"unsupported pixel type {img.dtype} (shape {img.shape}) in {p}",
                         name="path")
    return np.ascontiguousarray(img)


def overlay(image: np.ndarray, detection: MarkDetection, spec: MarkSpec) -> np.ndarray:
    """A colour (BGR uint8) picture of ``image`` with the detected ring, cross and angle drawn.

    The ring is drawn in green (its fitted or nominal radii), the cross in magenta along its
    detected angle, the centres as small crosshairs, and the status written top left.

    Raises:
        InputError: ``image`` is not a finite 2-D image of an accepted dtype.
        ParameterError: ``detection`` is not a MarkDetection or ``spec`` not a MarkSpec.
    """
    img = as_float_image(image)
    if not isinstance(detection, MarkDetection):
        raise ParameterError(f"detection must be a MarkDetection, got "
                             f"{type(detection).__name__}", name="detection")
    if not isinstance(spec, MarkSpec):
        raise ParameterError(f"spec must be a MarkSpec, got {type(spec).__name__}", name="spec")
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


def check_image_path(path: str | os.PathLike[str], name: str = "path") -> Path:
    """Check that an image file can be written at ``path`` (suffix, folder), before the work.

    Raises:
        InputError: an unsupported suffix, a folder, or a parent that is a file or not
            writable.
    """
    return output_path(path, name, suffixes=SUFFIXES)


def write_image(path: str | os.PathLike[str], image: np.ndarray) -> None:
    """Write an image file (type from the suffix; parent folders are created).

    Args:
        path: a ``.png``, ``.tif``/``.tiff`` or ``.bmp`` file name.
        image: (H, W) grey or (H, W, 3) BGR / (H, W, 4) BGRA, uint8 (any format), uint16
            (PNG, TIFF) or float32 (TIFF).

    Raises:
        InputError: a bad path (see :func:`check_image_path`) or an image the format cannot
            hold.
        VisionError: the file cannot be written.
    """
    p = check_image_path(path)
    suffix = p.suffix.lower()
    allowed = {np.dtype(np.uint8): SUFFIXES, np.dtype(np.uint16): (".png", ".tif", ".tiff"),
               np.dtype(np.float32): (".tif", ".tiff")}
    if not isinstance(image, np.ndarray) or image.dtype not in allowed:
        what = image.dtype if isinstance(image, np.ndarray) else type(image).__name__
        raise InputError(f"image must be a uint8, uint16 or float32 array, got {what}",
                         name="image")
    if suffix not in allowed[image.dtype]:
        raise InputError(f"a {p.suffix} file cannot hold a {image.dtype} image", name="image")
    if image.size == 0 or not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] in (3, 4))):
        raise InputError(f"image must be (H, W), (H, W, 3) or (H, W, 4), got {image.shape}",
                         name="image")
    if image.dtype.kind == "f" and not np.isfinite(image).all():
        raise InputError("image contains NaN or inf", name="image")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        with _quiet_codecs():
            ok = cv2.imwrite(str(p), np.ascontiguousarray(image))
    except OSError as err:
        raise InputError(f"cannot write {p}: {err.strerror or err}", name="path") from err
    except cv2.error as err:
        raise VisionError(f"cannot write {p}: {err}") from err
    if not ok:
        raise VisionError(f"cannot write {p}")
