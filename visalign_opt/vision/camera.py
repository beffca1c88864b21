"""Cameras: pixel <-> stage-frame conversion, and calibration from known stage moves.

A camera looks at the stage from above. Pixel coordinates (x, y) (x right, y down, pixel
centres at integers) map to stage-frame metres by

    p = position + R(rotation) · F · pixel_pitch · (px - centre),

where ``centre`` = ((W-1)/2, (H-1)/2) is the image centre, R a rotation and F = diag(1, -1)
when ``flip_y`` (image y down, stage y up: a camera looking down at a right-handed stage),
else the identity.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validate import as_array, as_points, positive
from ..exceptions import CalibrationError, InputError
from ..pose import Pose2D, rotation

#: the largest sensor side a camera may have [px] (beyond any real sensor)
MAX_SENSOR_SIDE = 100_000

#: largest stage move and pixel coordinate :func:`calibrate_camera` accepts [m], [px]
MAX_MOVE = 1.0
MAX_PIXEL = 1e6


@dataclass(frozen=True)
class Camera:
    """A camera's mount in the stage frame.

    Args:
        position: stage-frame position of the image centre (x, y) [m].
        rotation: angle from the image x axis to the stage x axis [rad].
        pixel_pitch: object-side pixel size [m/px].
        shape: image shape (H, W) [px].
        flip_y: True when image y (down) is stage -y (camera looking down on the stage).
    """

    position: tuple[float, float] = (0.0, 0.0)
    rotation: float = 0.0
    pixel_pitch: float = 10e-6
    shape: tuple[int, int] = (480, 640)
    flip_y: bool = True

    def __post_init__(self) -> None:
        pos = as_array(self.position, "position", (2,))
        object.__setattr__(self, "position", (float(pos[0]), float(pos[1])))
        rot = float(as_array(self.rotation, "rotation", ()))
        object.__setattr__(self, "rotation", rot)
        object.__setattr__(self, "pixel_pitch", positive(self.pixel_pitch, "pixel_pitch"))
        shp = as_array(self.shape, "shape", (2,))
        if np.any(shp < 1) or np.any(shp > MAX_SENSOR_SIDE) or np.any(shp != np.round(shp)):
            raise InputError(f"shape must be two positive integers, got {self.shape!r}",
                             name="shape")
        object.__setattr__(self, "shape", (int(shp[0]), int(shp[1])))
        if not isinstance(self.flip_y, bool | np.bool_):
            raise InputError(f"flip_y must be a bool, got {self.flip_y!r}", name="flip_y")
        object.__setattr__(self, "flip_y", bool(self.flip_y))

    @property
    def center_px(self) -> np.ndarray:
        """Pixel coordinates (x, y) of the image centre, shape (2,)."""
        h, w = self.shape
        return np.array([0.5 * (w - 1), 0.5 * (h - 1)])

    @property
    def matrix(self) -> np.ndarray:
        """The 2x2 map from pixel offsets to stage metres, R(rotation) · F · pixel_pitch."""
        flip = np.diag([1.0, -1.0 if self.flip_y else 1.0])
        return rotation(self.rotation) @ flip * self.pixel_pitch

    def to_stage(self, px: Any) -> np.ndarray:
        """Pixel coordinates (x, y), shape (2,) or (N, 2), to stage-frame points [m], same shape."""
        arr, single = as_points(px, "px")
        out = (arr - self.center_px) @ self.matrix.T + np.asarray(self.position)
        return out[0] if single else out

    def to_pixel(self, points_m: Any) -> np.ndarray:
        """Stage-frame points [m], shape (2,) or (N, 2), to pixel coordinates (x, y), same shape."""
        arr, single = as_points(points_m, "points_m")
        out = (arr - np.asarray(self.position)) @ np.linalg.inv(self.matrix).T + self.center_px
        return out[0] if single else out

    def moved(self, *, position: tuple[float, float] | None = None,
              rotation: float | None = None, pixel_pitch: float | None = None) -> Camera:
        """A copy with some mount parameters replaced."""
        return Camera(self.position if position is None else position,
                      self.rotation if rotation is None else rotation,
                      self.pixel_pitch if pixel_pitch is None else pixel_pitch,
                      self.shape, self.flip_y)


@dataclass(frozen=True)
class CameraCalibration:
    """Result of :func:`calibrate_camera` for one camera.

    Attributes:
        camera: the estimated camera.
        mark_home: estimated stage-frame position of the observed mark at the stage's home [m].
        residual_rms: RMS of the fit residual [m] (stage frame).
        residual_max: largest residual norm [m].
        n_images: number of observations used.
    """

    camera: Camera
    mark_home: tuple[float, float]
    residual_rms: float
    residual_max: float
    n_images: int


def calibrate_camera(poses: Any, pixels: Any, *, shape: tuple[int, int] = (480, 640),
                     flip_y: bool = True,
                     mark_home: tuple[float, float] | None = None) -> CameraCalibration:
    """Estimate one camera's position, rotation and pixel pitch from known stage moves.

    A mark fixed on the platform at (unknown) home position m is seen at pixel u_k after the
    stage moved to pose k = (x_k, y_k, phi_k):  t_k + R(phi_k) m = c + M (u_k - centre), with
    M = s R(theta) F. The model is linear in (c, m, s cos theta, s sin theta), so it is solved
    by linear least squares. Translations alone fix only c - m; rotations of the stage (a
    degree or two) separate the camera position from the mark position. Give ``mark_home``
    when the mark's position on the platform is known.

    Args:
        poses: stage poses, shape (N, 3) of (x [m], y [m], phi [rad]), or Pose2D objects.
        pixels: observed mark centres (x, y) [px], shape (N, 2); rows with NaN are skipped.
        shape: image shape (H, W).
        flip_y: the camera's image-axis orientation (see :class:`Camera`).
        mark_home: known home position of the mark [m], or None to estimate it.

    Returns:
        The :class:`CameraCalibration`.

    Raises:
        CalibrationError: too few valid observations or a degenerate set of moves.
    """
    q = _poses(poses)
    if np.any(np.abs(q[:, :2]) > MAX_MOVE) or np.any(np.abs(q[:, 2]) > 2 * math.pi):
        raise CalibrationError(f"poses must be stage moves in m and rad (|x|, |y| <= "
                               f"{MAX_MOVE:g} m, |phi| <= 2 pi)")
    u = as_array(pixels, "pixels", (q.shape[0], 2), finite=False)
    if np.any(np.abs(u[np.isfinite(u)]) > MAX_PIXEL):
        raise CalibrationError(f"pixels must be within ±{MAX_PIXEL:g} px")
    if not isinstance(flip_y, bool | np.bool_):
        raise InputError(f"flip_y must be a bool, got {flip_y!r}", name="flip_y")
    ok = np.all(np.isfinite(u), axis=1)
    q, u = q[ok], u[ok]
    n = q.shape[0]
    need = 3 if mark_home is None and n and np.ptp(q[:, 2]) > 0 else 2
    if n < need:
        raise CalibrationError(f"need at least {need} valid observations, got {n}")
    cam0 = Camera(shape=shape, flip_y=flip_y)
    d = u - cam0.center_px
    fy = -1.0 if flip_y else 1.0
    # M d = [[a, -b], [b, a]] @ [dx, fy*dy]
    ex, ey = d[:, 0], fy * d[:, 1]
    rows_x = np.column_stack([ex, -ey, np.ones(n), np.zeros(n)])
    rows_y = np.column_stack([ey, ex, np.zeros(n), np.ones(n)])
    cph, sph = np.cos(q[:, 2]), np.sin(q[:, 2])
    if mark_home is None:
        # unknown m enters as -R(phi_k) m
        rows_x = np.column_stack([rows_x, -cph, sph])
        rows_y = np.column_stack([rows_y, -sph, -cph])
        rhs_x, rhs_y = q[:, 0], q[:, 1]
    else:
        m = as_array(mark_home, "mark_home", (2,))
        rhs_x = q[:, 0] + cph * m[0] - sph * m[1]
        rhs_y = q[:, 1] + sph * m[0] + cph * m[1]
    A = np.vstack([rows_x, rows_y])
    b = np.concatenate([rhs_x, rhs_y])
    # scale columns so pixel and metre unknowns are comparably conditioned
    scale = np.maximum(np.linalg.norm(A, axis=0), 1e-300)
    As = A / scale
    if not (np.all(np.isfinite(As)) and np.all(np.isfinite(b))):
        raise CalibrationError("the poses and pixels are too large to calibrate from "
                               "(non-finite normal equations); give them in m, rad and px")
    try:
        sv = np.linalg.svd(As, compute_uv=False)
    except np.linalg.LinAlgError as err:
        raise CalibrationError(f"calibration failed: {err}") from err
    if sv[-1] < 1e-9 * sv[0]:
        raise CalibrationError(
            "the stage moves do not determine the camera: add translations in x and y"
            + (" and a few rotations (or give mark_home)" if mark_home is None else ""))
    sol = np.linalg.lstsq(As, b, rcond=None)[0] / scale
    a, bb, cx, cy = sol[:4]
    home = (float(sol[4]), float(sol[5])) if mark_home is None else (float(m[0]), float(m[1]))
    res = (A @ sol - b).reshape(2, n).T
    norms = np.linalg.norm(res, axis=1)
    pitch = math.hypot(a, bb)
    if not pitch > 0:
        raise CalibrationError("calibration gave a zero pixel pitch")
    if not (math.isfinite(pitch) and np.all(np.isfinite(sol))):
        raise CalibrationError("calibration gave a non-finite camera")
    cam = Camera((float(cx), float(cy)), math.atan2(bb, a), pitch, shape, flip_y)
    return CameraCalibration(cam, home, float(np.sqrt(np.mean(norms**2))), float(norms.max()),
                             n)


def calibrate_cameras(poses: Any, pixels_per_camera: Sequence[Any], **kwargs: Any
                      ) -> list[CameraCalibration]:
    """Calibrate several cameras that watched the same stage moves.

    Args:
        poses: stage poses, shape (N, 3) (x [m], y [m], phi [rad]) or Pose2D objects.
        pixels_per_camera: for each camera, the observed mark centres, shape (N, 2) [px]
            (NaN rows for frames where the mark was not found).
        **kwargs: passed to :func:`calibrate_camera` (``shape``, ``flip_y``, ``mark_home``).

    Returns:
        One :class:`CameraCalibration` per camera.
    """
    if isinstance(pixels_per_camera, str | bytes) or not isinstance(
            pixels_per_camera, Sequence | np.ndarray) or len(pixels_per_camera) == 0:
        raise InputError("pixels_per_camera must be a non-empty sequence of (N, 2) pixel "
                         f"arrays, got {type(pixels_per_camera).__name__}",
                         name="pixels_per_camera")
    return [calibrate_camera(poses, px, **kwargs) for px in pixels_per_camera]


def _poses(poses: Any) -> np.ndarray:
    if isinstance(poses, list | tuple) and poses and all(isinstance(p, Pose2D) for p in poses):
        return np.array([(p.x, p.y, p.phi) for p in poses])
    return as_array(poses, "poses", (None, 3))
