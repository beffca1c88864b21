"""Image checks and the coarse segmentation steps of the paper's flow.

Dtype policy: uint8, uint16, float32 and float64 images are accepted. Integer images keep
their grey levels (converted to float32 without loss); float images must be finite and are
divided by their largest absolute value when that exceeds 1e6 or is below 1e-6 (a positive
factor keeps the multiplicative illumination model intact, and the levels stay well inside
float32's range either way). Everything else (bool, signed integers, complex,
colour stacks) is rejected with :class:`~visalign_opt.exceptions.InputError`.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from ..exceptions import InputError

#: the image dtypes accepted by the detectors and produced by the renderer
ACCEPTED_DTYPES = (np.uint8, np.uint16, np.float32, np.float64)
ACCEPTED_DTYPE_NAMES = "uint8, uint16, float32 or float64"  # for error messages


def as_float_image(image: Any) -> np.ndarray:
    """Validate an image and return it as a C-contiguous float32 array (H, W).

    Raises:
        InputError: not a 2-D array of an accepted dtype, empty, or non-finite.
    """
    if not isinstance(image, np.ndarray):
        raise InputError(f"image must be a numpy array, got {type(image).__name__}",
                         name="image")
    if image.dtype.type not in ACCEPTED_DTYPES:
        raise InputError(f"image dtype must be {ACCEPTED_DTYPE_NAMES}, got {image.dtype}",
                         name="image")
    if image.ndim != 2:
        raise InputError(f"image must be 2-D (H, W) grey levels, got shape {image.shape}; "
                         "convert colour images to grey first", name="image")
    if image.size == 0:
        raise InputError(f"image is empty, shape {image.shape}", name="image")
    if image.dtype.kind == "f":
        if not np.isfinite(image).all():
            raise InputError("image contains NaN or inf", name="image")
        peak = float(np.abs(image).max())
        if peak > 1e6 or 0.0 < peak < 1e-6:
            return np.ascontiguousarray(image / peak, dtype=np.float32)
    return np.ascontiguousarray(image, dtype=np.float32)


def downsample(img: np.ndarray, factor: int) -> np.ndarray:
    """Area-average ``img`` by an integer ``factor``.

    The trailing rows/cols that do not fill a block are dropped.
    """
    if factor == 1:
        return img
    h, w = (img.shape[0] // factor) * factor, (img.shape[1] // factor) * factor
    return cv2.resize(img[:h, :w], (w // factor, h // factor), interpolation=cv2.INTER_AREA)


def hat(img: np.ndarray, kernel: np.ndarray, *, dark: bool) -> np.ndarray:
    """Bottom-hat (closing - f) for dark marks, top-hat (f - opening) for bright ones."""
    if dark:
        return cv2.morphologyEx(img, cv2.MORPH_CLOSE, kernel) - img
    return img - cv2.morphologyEx(img, cv2.MORPH_OPEN, kernel)


def iterative_threshold(values: np.ndarray, *, tol: float = 1e-3, max_iter: int = 100) -> float:
    """The paper's iterative threshold: T = (m1 + m2) / 2 until T is stable.

    Args:
        values: the pixel values (any shape).
        tol: stop when T moves by less than ``tol`` times the value range.
        max_iter: at most this many updates of T; the last T is returned if it has not
            settled by then.

    Returns:
        The threshold; for a constant input, its value.
    """
    v = values.ravel()
    lo, hi = float(v.min()), float(v.max())
    if not hi > lo:
        return hi
    # a 256-bin histogram makes each iteration O(bins) instead of O(pixels)
    bins = np.minimum(((v - lo) * (256.0 / (hi - lo))).astype(np.intp), 255)
    hist = np.bincount(bins, minlength=256)
    centres = lo + (np.arange(256) + 0.5) * ((hi - lo) / 256.0)
    weighted = hist * centres
    cum_n, cum_w = np.cumsum(hist), np.cumsum(weighted)
    total_n, total_w = cum_n[-1], cum_w[-1]
    t = total_w / total_n
    for _ in range(max_iter):
        k = int(np.searchsorted(centres, t, side="right"))
        n1 = cum_n[k - 1] if k > 0 else 0
        w1 = cum_w[k - 1] if k > 0 else 0.0
        n2, w2 = total_n - n1, total_w - w1
        m1 = w1 / n1 if n1 else lo
        m2 = w2 / n2 if n2 else hi
        t_new = 0.5 * (m1 + m2)
        if abs(t_new - t) < tol * (hi - lo):
            return float(t_new)
        t = t_new
    return float(t)


_K3 = np.ones((3, 3), np.uint8)


def open_close(mask: np.ndarray, *, close: bool = True) -> np.ndarray:
    """3x3 opening then (optionally) closing of a uint8 mask (removes speckle, fills pinholes).

    On a downsampled mask the closing would bridge gaps of a few full-resolution pixels
    between the marks, so the coarse sub-pixel flow opens only.
    """
    out = cv2.morphologyEx(mask, cv2.MORPH_OPEN, _K3)
    return cv2.morphologyEx(out, cv2.MORPH_CLOSE, _K3) if close else out


def segment(img: np.ndarray, kernel: np.ndarray, *, dark: bool, min_contrast: float,
            close: bool = True) -> tuple[np.ndarray, np.ndarray, float]:
    """Hat transform, iterative threshold and 3x3 open/close.

    Args:
        img: float32 image.
        kernel: structuring element of the hat transform.
        dark: polarity of the marks.
        min_contrast: the threshold is raised to at least this hat value, so a frame of
            pure noise does not segment into speckle.
        close: also close the mask (see :func:`open_close`).

    Returns:
        (mask uint8 0/1, hat image, threshold).
    """
    h = hat(img, kernel, dark=dark)
    t = max(iterative_threshold(h), min_contrast)
    mask = (h > t).astype(np.uint8)
    return open_close(mask, close=close), h, t


def noise_level(img: np.ndarray) -> float:
    """Robust estimate of the per-pixel noise sigma from horizontal second differences."""
    d = img[:, 2:] - 2.0 * img[:, 1:-1] + img[:, :-2] if img.shape[1] >= 3 else img * 0.0
    if d.size == 0:
        return 0.0
    step = max(1, d.size // 4000)
    sample = d.ravel()[::step]
    return float(1.4826 * np.median(np.abs(sample - np.median(sample))) / np.sqrt(6.0))


def min_contrast(img: np.ndarray) -> float:
    """Floor of the segmentation threshold, so a frame of pure noise segments into nothing.

    Args:
        img: the (float) image that is segmented.

    Returns:
        max(6 σ, 4 % of the median ``|grey level|``, 1e-12), σ from :func:`noise_level`.
    """
    sigma = noise_level(img)
    sample = np.abs(img.ravel()[:: max(1, img.size // 4000)])
    return max(6.0 * sigma, 0.04 * float(np.median(sample)), 1e-12)
