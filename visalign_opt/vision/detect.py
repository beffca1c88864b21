"""``detect_marks``: find the ring (mask) and cross (panel) centres in one frame.

The coarse flow is the paper's (Fig. 10): hat transform, iterative threshold, 3x3 opening and
closing, 8-connected labelling, then by the number of labels
(:func:`~visalign_opt.vision.classify.classify`):

- 0 labels: re-capture (status ``no_marks``);
- more than 2: drop the small areas (dust, speckle) and decide again;
- 2 labels: one ring and one cross (their centroids for ``method="paper"``);
- 1 label (the marks touch): split it — geometric template matching for ``"paper"``, a
  template correlation on the downsampled label for ``"subpixel"``.

Every label is checked against the mark geometry, so a missing mark, a mark cut by the image
border or an unexplained label gives a status (:class:`~visalign_opt.vision.result.Status`),
never a silent wrong centre. The methods themselves live in :mod:`visalign_opt.vision.methods`
(one class each); this module validates the options and dispatches. The ``hough`` baseline
finds only the ring (``cross`` is None with status ``ok``).
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from .._validate import choice, flag, integer
from ..exceptions import MarkNotFound, ParameterError
from .marks import MarkSpec
from .methods import REGISTRY
from .preprocess import as_float_image
from .result import METHODS, STATUSES, DetectionStop, MarkDetection, Status, Timer

__all__ = ["METHODS", "STATUSES", "MarkDetection", "MarkDetector", "Status", "cached_detector",
           "detect_marks"]


class MarkDetector:
    """A detector built once for a mark geometry and method, reused frame after frame.

    Args:
        spec: the marks.
        method: one of :data:`METHODS`.
        factor: downsampling factor of the coarse segmentation (``subpixel``); default: the
            narrowest stroke over 5 px, within 1..4 (4 for the paper's 20-px strokes), so the
            3x3 opening of the coarse mask keeps the strokes.
        n_rays: number of rays across the ring (``subpixel``).

    Attributes:
        impl: the method object (a :class:`~visalign_opt.vision.methods.base.DetectionMethod`
            from :data:`~visalign_opt.vision.methods.REGISTRY`).
    """

    def __init__(self, spec: MarkSpec, method: str = "subpixel", *, factor: int | None = None,
                 n_rays: int = 360) -> None:
        if not isinstance(spec, MarkSpec):
            raise ParameterError(f"spec must be a MarkSpec, got {type(spec).__name__}",
                                 name="spec")
        choice(method, "method", METHODS)
        if factor is None:
            factor = max(1, min(4, int(min(spec.ring_width, spec.cross_width) // 5)))
        factor = integer(factor, "factor", minimum=1, maximum=8)
        n_rays = integer(n_rays, "n_rays", minimum=36, maximum=100_000)
        self.spec = spec
        self.method = method
        self.factor = int(factor)
        self.impl = REGISTRY[method](spec, factor=self.factor, n_rays=n_rays)

    def detect(self, image: np.ndarray) -> MarkDetection:
        """Detect the marks in ``image`` (see :func:`detect_marks`)."""
        timer = Timer()
        img = as_float_image(image)
        timer.lap("validate")
        branch: list[str] = []
        try:
            raw = self.impl.detect(image, img, timer, branch)
        except DetectionStop as stop:
            return MarkDetection(None, None, None, stop.status, self.method, tuple(branch),
                                 timer.done(), message=stop.message)
        status, message = Status.OK, ""
        if raw.circle is None and not self.impl.ring_only:
            status, message = Status.CIRCLE_MISSING, "only the cross was found"
        elif raw.cross is None and not self.impl.ring_only:
            status, message = Status.CROSS_MISSING, "only the ring was found"
        return MarkDetection(raw.circle, raw.cross, raw.angle, status, self.method,
                             tuple(branch), timer.done(), raw.radii, message)


@functools.lru_cache(maxsize=32)
def _detector(spec: MarkSpec, method: str, options: tuple) -> MarkDetector:
    return MarkDetector(spec, method, **dict(options))


def cached_detector(spec: MarkSpec | None = None, *, method: str = "subpixel",
                    **options: Any) -> MarkDetector:
    """The :class:`MarkDetector` :func:`detect_marks` uses, built once per (spec, method, options).

    For a loop over many frames (:func:`~visalign_opt.vision.stream.detect_frames`): the
    arguments are checked once, and ``detector.detect(image)`` gives what
    ``detect_marks(image, spec, method=method, **options)`` gives.

    Raises:
        ParameterError: ``spec`` is not a MarkSpec, an unknown method or option.
    """
    spec = MarkSpec.paper() if spec is None else spec
    if not isinstance(spec, MarkSpec):
        raise ParameterError(f"spec must be a MarkSpec, got {type(spec).__name__}", name="spec")
    choice(method, "method", METHODS)
    unknown = sorted(set(options) - {"factor", "n_rays"})
    if unknown:
        raise ParameterError(f"unknown detector option(s) {unknown}; the options are factor "
                             "and n_rays", name="options")
    if options.get("factor") is not None:  # validated here so that the cache key hashes
        options["factor"] = integer(options["factor"], "factor", minimum=1, maximum=8)
    if "n_rays" in options:
        options["n_rays"] = integer(options["n_rays"], "n_rays", minimum=36, maximum=100_000)
    return _detector(spec, method, tuple(sorted(options.items())))


def detect_marks(image: np.ndarray, spec: MarkSpec | None = None, *, method: str = "subpixel",
                 strict: bool = False, **options: Any) -> MarkDetection:
    """Find the ring and cross centres in one frame.

    Args:
        image: (H, W) grey image, uint8, uint16, float32 or float64 (see
            :mod:`visalign_opt.vision.preprocess` for the dtype policy).
        spec: the marks; default :meth:`MarkSpec.paper`.
        method: ``"subpixel"`` (default), ``"paper"``, ``"ncc"``, ``"ncc_rot"``, ``"pc"`` or
            ``"hough"``.
        strict: raise :class:`~visalign_opt.exceptions.MarkNotFound` unless the status is
            ``ok``.
        **options: passed to :class:`MarkDetector` (``factor``, ``n_rays``); detectors are
            cached per (spec, method, options).

    Returns:
        The :class:`MarkDetection`. Pixel coordinates: the centre of pixel (row i, col j) is
        (x=j, y=i).

    Raises:
        InputError: the image is not a finite 2-D array of an accepted dtype, or is empty.
        ParameterError: unknown method or option.
        MarkNotFound: ``strict`` and the marks were not found.
    """
    strict = flag(strict, "strict")
    result = cached_detector(spec, method=method, **options).detect(image)
    if strict and not result.ok:
        raise MarkNotFound(f"marks not found ({result.status}): {result.message}",
                           status=result.status, detection=result)
    return result
