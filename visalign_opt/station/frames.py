"""Camera frames for the page: JPEG encoding, detections as JSON, the simulator's live view.

Frames travel to the browser as base64 JPEG (a 640 × 480 grey frame is ≈ 40 kB and
encodes in under a millisecond); detections as plain numbers in the frame's pixels (the
page draws the ring and cross over the image).
"""

from __future__ import annotations

import base64
import dataclasses
from typing import Any

import numpy as np

from ..exceptions import InputError

#: JPEG quality of the streamed frames (0-100)
JPEG_QUALITY = 85
#: the simulator's live view renders at this fraction of the cameras' resolution
LIVE_SCALE = 0.5


def to_uint8(image: np.ndarray) -> np.ndarray:
    """A frame as 8-bit grey for display: uint8 as is, uint16 and float scaled to their range."""
    if not isinstance(image, np.ndarray) or image.ndim != 2:
        raise InputError(f"a frame must be a 2-D array, got {type(image).__name__}",
                         name="image")
    if image.dtype == np.uint8:
        return image
    if image.dtype == np.uint16:
        return (image >> 8).astype(np.uint8)
    lo, hi = float(np.nanmin(image)), float(np.nanmax(image))
    scale = 255.0 / (hi - lo) if hi > lo else 0.0
    return np.clip((np.nan_to_num(image, nan=lo) - lo) * scale, 0, 255).astype(np.uint8)


def encode_jpeg(image: np.ndarray) -> str:
    """Base64 text of the frame as JPEG (see :func:`to_uint8` for the grey levels)."""
    import cv2

    ok, data = cv2.imencode(".jpg", to_uint8(image), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:  # pragma: no cover - OpenCV encodes any 2-D uint8 array
        raise InputError("the frame could not be encoded as JPEG", name="image")
    return base64.b64encode(data.tobytes()).decode("ascii")


def detection_dict(det: Any) -> dict[str, Any]:
    """A :class:`~visalign_opt.vision.MarkDetection` as JSON: centres [px], angle [rad], status."""
    radii = getattr(det, "circle_radii", None)
    return {"status": str(getattr(det, "status", "")),
            "ok": bool(getattr(det, "ok", False)),
            "circle": None if det.circle is None else [float(v) for v in det.circle],
            "cross": None if det.cross is None else [float(v) for v in det.cross],
            "cross_angle": None if det.cross_angle is None else float(det.cross_angle),
            "circle_radii": None if radii is None else [float(v) for v in radii],
            "vision_ms": float(getattr(det, "timings", {}).get("total", float("nan")))}


def live_view(scene: Any, seed: int = 0) -> Any:
    """A twin of a simulated :class:`~visalign_opt.sim.Scene` for the live camera view, or None.

    Same marks, panel and illumination, cameras at :data:`LIVE_SCALE` of the resolution
    (a quarter of the rendering cost) and a noise generator of its own, so rendering the
    live view leaves the loop's own frames exactly as without it. Anything that is not a
    simulated scene (a real rig) gets None: its looks are what the page shows.
    """
    from ..sim.scene import Scene

    if not isinstance(scene, Scene) or scene.cameras is None or scene.true_cameras is None:
        return None

    def smaller(cam: Any) -> Any:
        h, w = cam.shape
        return dataclasses.replace(cam, shape=(max(int(h * LIVE_SCALE), 1),
                                               max(int(w * LIVE_SCALE), 1)),
                                   pixel_pitch=cam.pixel_pitch / LIVE_SCALE)

    return dataclasses.replace(scene, cameras=tuple(smaller(c) for c in scene.true_cameras),
                               true_cameras=tuple(smaller(c) for c in scene.true_cameras),
                               rng=np.random.default_rng([int(seed), 7]))


__all__ = ["JPEG_QUALITY", "LIVE_SCALE", "detection_dict", "encode_jpeg", "live_view",
           "to_uint8"]
