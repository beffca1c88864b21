"""Vision front end: the marks, synthetic frames, mark detection and camera calibration.

Names load lazily so that ``import visalign_opt.vision`` does not import OpenCV until a
detector or the renderer is used.

Layout: :mod:`.marks` (geometry), :mod:`.render` (synthetic frames; its exact-coverage
kernels in :mod:`._coverage`), :mod:`.preprocess` (dtype policy, segmentation),
:mod:`.labeling`, :mod:`.classify` (the Fig. 10 decisions), :mod:`.gtm` (splitting one
label), :mod:`.edgefit` (edge refiners), :mod:`.methods` (one class per detection method),
:mod:`.result` (statuses and results), :mod:`.detect` (:func:`detect_marks`, the
dispatcher), :mod:`.camera` and :mod:`.imageio`.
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
    "MarkDetector": "detect",
    "MarkDetection": "result",
    "METHODS": "result",
    "STATUSES": "result",
    "Status": "result",
    "read_image": "imageio",
    "write_image": "imageio",
    "overlay": "imageio",
    "SourceRig": "rig",
    "SourceCapture": "rig",
    "Frame": "sources",
    "FolderFrames": "sources",
    "VideoFrames": "sources",
    "frame_source": "sources",
    "detect_frames": "stream",
}

__getattr__ = lazy_getattr(__name__, _LAZY)


__all__ = sorted(_LAZY)
