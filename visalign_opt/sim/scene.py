"""The simulated alignment scene: two cameras looking at mask marks and panel marks.

Mask marks (rings) ride on the platform: at platform pose p a mask mark with home position m
is at R(φ) m + t. Panel marks (crosses) are fixed; the panel lies with its own misalignment
``panel_offset``, i.e. its marks are at ``panel_offset.apply(m)``. The mask is aligned when the
platform is at the pose ``panel_offset``. Each camera sees one ring and one cross, rendered by
:func:`visalign_opt.vision.render_marks` from the **true** pose.

Frame timing: frames start at t = k / fps. A capture requested at time t waits for the next
frame start and then one frame period (exposure and read-out), so ``Capture.t_frame`` is
(next start − t) + 1/fps; without a time it is one frame period.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from .._validate import as_array, finite, in_range, positive
from .._validate import rng as as_rng
from ..exceptions import InputError, ParameterError
from ..pose import Pose2D
from ..stage import Stage, paper_stage
from ..vision import Camera, MarkSpec, render_marks
from ..vision.render import MAX_NOISE

#: home positions of the two mark pairs in the stage frame [m] (DESIGN §5)
DEFAULT_MARKS = ((-0.06, 0.0), (0.06, 0.0))
#: illumination and optics of the default frames (see render_marks)
DEFAULT_RENDER = {"gradient": (0.25, 0.10), "vignetting": 0.10, "blur_sigma": 1.0}
#: the keywords of ``render_marks`` a scene's ``render_options`` may set
RENDER_OPTIONS = frozenset({"gradient", "vignetting", "blur_sigma", "dust", "dtype",
                            "background", "foreground"})


@dataclass(frozen=True, eq=False)
class Capture:
    """Two camera frames of one instant, with their ground truth.

    Attributes:
        images: one frame per camera, shape (H, W) each.
        truth: the renderer's :class:`~visalign_opt.vision.render.RenderTruth` per camera
            (true ring and cross centres [px]).
        t_frame: time from the capture request until the frames are available [s].
        pose: the true platform pose the frames show.
        mask_marks: true stage-frame ring centres [m], shape (2, 2).
        panel_marks: true stage-frame cross centres [m], shape (2, 2).
        t_exposure: start of the exposure [s] on the plant's clock, or None if unknown.
    """

    images: tuple[np.ndarray, ...]
    truth: tuple[Any, ...]
    t_frame: float
    pose: Pose2D
    mask_marks: np.ndarray
    panel_marks: np.ndarray
    t_exposure: float | None = None


@dataclass(eq=False)  # holds arrays and a generator: compare by identity
class Scene:
    """Two cameras over the mask (platform) and panel marks.

    Args:
        stage: the stage carrying the mask (for reference; marks use the platform pose).
        cameras: one :class:`~visalign_opt.vision.Camera` per mark pair, as the loop knows
            them (their calibration turns pixels into stage coordinates); default two
            640×480 cameras at 10 µm/px centred on the home mark positions.
        true_cameras: the cameras as they really are, which form the frames (a mount or
            magnification the calibration does not know); default ``cameras``.
        marks: home positions of the mark pairs in the stage frame [m], shape (N, 2).
        panel_offset: the panel's own misalignment (pose of its marks relative to home).
        spec: mark geometry; default :meth:`MarkSpec.paper`, rescaled to each camera's pitch.
        fps: frame rate [1/s].
        noise_sigma: image noise [8-bit grey levels].
        render_options: further keywords for ``render_marks`` (gradient, vignetting, blur).
        illumination_jitter: standard deviation of a random change of each gradient component
            per frame (illumination that varies from frame to frame); 0 keeps it fixed.
        rng: random generator (or seed) for the image noise and the illumination jitter.

    Raises:
        ParameterError: fps ≤ 0, not one camera per mark pair, an unknown render option, or
            another argument of the wrong type or out of range.
        InputError: ``marks`` not a finite (N, 2) array, or ``panel_offset`` not a Pose2D.
    """

    stage: Stage = field(default_factory=paper_stage)
    cameras: Sequence[Camera] | None = None
    true_cameras: Sequence[Camera] | None = None
    marks: Any = DEFAULT_MARKS
    panel_offset: Pose2D = field(default_factory=Pose2D)
    spec: MarkSpec = field(default_factory=MarkSpec.paper)
    fps: float = 15.0
    noise_sigma: float = 5.0
    render_options: dict[str, Any] | None = None
    illumination_jitter: float = 0.0
    rng: np.random.Generator | int | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.stage, Stage):
            raise ParameterError(f"stage must be a Stage, got {type(self.stage).__name__}",
                                 name="stage")
        if not isinstance(self.spec, MarkSpec):
            raise ParameterError(f"spec must be a MarkSpec, got {type(self.spec).__name__}",
                                 name="spec")
        self.marks = as_array(self.marks, "marks", (None, 2))
        if self.cameras is None:
            self.cameras = tuple(Camera(position=(float(m[0]), float(m[1])),
                                        pixel_pitch=self.spec.pixel_pitch)
                                 for m in self.marks)
        self.cameras = self._camera_tuple(self.cameras, "cameras")
        self.true_cameras = (self.cameras if self.true_cameras is None
                             else self._camera_tuple(self.true_cameras, "true_cameras"))
        for cam, true in zip(self.cameras, self.true_cameras, strict=True):
            if cam.shape != true.shape:
                raise ParameterError(f"a true camera's image shape {true.shape} differs from "
                                     f"its calibration's {cam.shape}", name="true_cameras")
        if not isinstance(self.panel_offset, Pose2D):
            raise InputError("panel_offset must be a Pose2D", name="panel_offset")
        self.fps = positive(self.fps, "fps")
        self.noise_sigma = in_range(self.noise_sigma, "noise_sigma", 0.0, MAX_NOISE)
        self.illumination_jitter = in_range(self.illumination_jitter, "illumination_jitter",
                                            0.0, 1.0)
        if self.render_options is not None and not isinstance(self.render_options, dict):
            raise ParameterError(f"render_options must be a dict, got "
                                 f"{type(self.render_options).__name__}", name="render_options")
        self.render_options = dict(DEFAULT_RENDER if self.render_options is None
                                   else self.render_options)
        unknown = sorted(set(self.render_options) - RENDER_OPTIONS, key=str)
        if unknown:
            raise ParameterError(f"unknown render_options {unknown}; allowed: "
                                 f"{sorted(RENDER_OPTIONS)}", name="render_options")
        self.rng = as_rng(self.rng, "rng")
        self._specs = self._specs_for(self.cameras)
        self._true_specs = self._specs_for(self.true_cameras)

    def _camera_tuple(self, cameras: Any, name: str) -> tuple[Camera, ...]:
        """``cameras`` as a tuple of one Camera per mark pair (a ParameterError otherwise)."""
        if isinstance(cameras, str | bytes) or not isinstance(cameras, Sequence):
            raise ParameterError(f"{name} must be a sequence of Camera, got {cameras!r}",
                                 name=name)
        cameras = tuple(cameras)
        if len(cameras) != len(self.marks) or len(self.marks) < 2:
            raise ParameterError(f"need one camera per mark pair and at least 2 pairs, got "
                                 f"{len(cameras)} {name} for {len(self.marks)} pairs",
                                 name=name)
        for cam in cameras:
            if not isinstance(cam, Camera):
                raise ParameterError(f"{name} must be Camera objects, got {cam!r}", name=name)
        return cameras

    def _specs_for(self, cameras: Sequence[Camera]) -> tuple[MarkSpec, ...]:
        """``spec`` in each camera's pixels."""
        return tuple(self.spec.scaled(self.spec.pixel_pitch / cam.pixel_pitch)
                     for cam in cameras)

    @property
    def specs(self) -> tuple[MarkSpec, ...]:
        """The mark geometry the detectors look for, in each calibrated camera's pixels."""
        return self._specs

    # -- geometry ---------------------------------------------------------------------
    def mask_marks(self, pose: Pose2D) -> np.ndarray:
        """Stage-frame ring centres [m] at the true platform ``pose``, shape (N, 2)."""
        return _pose(pose).apply(self.marks)

    @property
    def panel_marks(self) -> np.ndarray:
        """Stage-frame cross centres [m], shape (N, 2)."""
        return self.panel_offset.apply(self.marks)

    @property
    def target_pose(self) -> Pose2D:
        """The platform pose at which every ring is centred on its cross."""
        return self.panel_offset

    def true_misalignment(self, pose: Pose2D) -> Pose2D:
        """The platform move (Δx, Δy, Δφ) about its own centre that aligns the marks.

        It is ``target_pose − pose`` component-wise: moving the platform to
        (x + Δx, y + Δy, φ + Δφ) puts every mask mark on its panel mark.
        """
        p = _pose(pose)
        t = self.panel_offset
        return Pose2D(t.x - p.x, t.y - p.y, t.phi - p.phi)

    # -- frames -----------------------------------------------------------------------
    @property
    def frame_period(self) -> float:
        """Time between frame starts [s]."""
        return 1.0 / self.fps

    def next_frame_time(self, t: float) -> float:
        """Start of the first frame at or after time ``t`` [s] (finite)."""
        k = math.ceil(finite(t, "t") * self.fps - 1e-9)
        return k / self.fps

    def capture(self, source: Any, *, t: float | None = None) -> Capture:
        """Render both cameras' frames of the true pose (through the true cameras).

        Args:
            source: a :class:`~visalign_opt.pose.Pose2D` (true pose) or a plant state with
                ``pose`` and ``t`` (its time is then the request time).
            t: request time [s] on the plant's clock (overrides the state's).

        Returns:
            The :class:`Capture`; ``t_frame`` is the frame wait plus one frame period.
        """
        pose = source if isinstance(source, Pose2D) else getattr(source, "pose", None)
        pose = _pose(pose)
        if t is None and not isinstance(source, Pose2D):
            t = getattr(source, "t", None)
        if t is not None:
            t = finite(t, "t")
        mask, panel = self.mask_marks(pose), self.panel_marks
        images, truths = [], []
        assert self.true_cameras is not None  # a tuple after __post_init__
        for i, (cam, spec) in enumerate(zip(self.true_cameras, self._true_specs, strict=True)):
            ring_px, cross_px = cam.to_pixel(np.array([mask[i], panel[i]]))
            image, truth = render_marks(
                spec, circle=(float(ring_px[0]), float(ring_px[1])),
                cross=(float(cross_px[0]), float(cross_px[1])),
                cross_angle=self._image_angle(cam, self.panel_offset.phi),
                shape=cam.shape, noise_sigma=self.noise_sigma, rng=self.rng,
                **self._frame_options())
            images.append(image)
            truths.append(truth)
        if t is None:
            wait, start = 0.0, None
        else:
            start = self.next_frame_time(t)
            wait = max(start - float(t), 0.0)
        return Capture(tuple(images), tuple(truths), wait + self.frame_period, pose, mask,
                       panel, start)

    def _frame_options(self) -> dict[str, Any]:
        """Render options of one frame: the configured ones, gradient jittered if asked."""
        assert self.render_options is not None  # a dict after __post_init__
        opts = dict(self.render_options)
        if self.illumination_jitter > 0:
            g0 = opts.get("gradient", 0.0)
            g = np.array([float(g0), 0.0] if np.ndim(g0) == 0 else g0, dtype=float)
            rng = cast(np.random.Generator, self.rng)  # a Generator after __post_init__
            g = g + self.illumination_jitter * rng.standard_normal(2)
            opts["gradient"] = (float(g[0]), float(g[1]))
        return opts

    @staticmethod
    def _image_angle(cam: Camera, angle: float) -> float:
        """Direction ``angle`` [rad] of the stage frame expressed in the camera's image axes."""
        d = np.linalg.solve(cam.matrix, [math.cos(angle), math.sin(angle)])
        return math.atan2(d[1], d[0])


def _pose(pose: Any) -> Pose2D:
    if isinstance(pose, Pose2D):
        return pose
    raise InputError(f"expected a Pose2D or a plant state with .pose, got {pose!r}",
                     name="pose")


__all__ = ["DEFAULT_MARKS", "Capture", "Scene"]
