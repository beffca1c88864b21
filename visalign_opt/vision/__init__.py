"""Vision front end: the marks, synthetic frames, mark detection and camera calibration.

Names load lazily so that ``import visalign_opt.vision`` does not import OpenCV until a
detector or the renderer is used.
"""

from __future__ import annotations

from .._lazy import lazy_getattr

_LAZY = {
    "MarkSpec": "marks",
    "render_marks": "render",
    "RenderTruth": "render",
    "coverage": "render",
    "overlap_case": "render",
    "NOMINAL": "render",
    "HARSH": "render",
    "Camera": "camera",
    "CameraCalibration": "camera",
    "calibrate_camera": "camera",
    "calibrate_cameras": "camera",
    "detect_marks": "detect",
    "detect_marks_strict": "detect",
    "MarkDetection": "detect",
    "MarkDetector": "detect",
    "METHODS": "detect",
    "STATUSES": "detect",
    "read_image": "imageio",
    "overlay": "imageio",
}

__getattr__ = lazy_getattr(__name__, _LAZY)


__all__ = sorted(_LAZY)
