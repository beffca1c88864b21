"""Correlation baselines the paper compared against, and a Hough ring finder.

- ``ncc`` (:class:`NCC`): ``cv2.matchTemplate`` normalised correlation (TM_CCOEFF_NORMED)
  with a ring template and a cross template at a fixed angle (0), sub-pixel by a parabola
  through the peak; the reported cross angle is that fixed angle.
- ``ncc_rot`` (:class:`NCCRotated`): the same with the cross template swept over 0°..89° in
  1° steps; the angle is refined by a parabola through the best angle's neighbours.
- ``pc`` (:class:`PointCorrelation`): point correlation (Krattenthaler, Mayer and Zeiller
  1994): the normalised correlation evaluated on a small set of template points only (pairs
  just inside and outside the edges) — on a 3-px grid of positions at 3° steps, then at
  every pixel and at 0.25° steps around the best.
- ``hough`` (:class:`HoughRing`): ``cv2.HoughCircles`` (gradient method) for the ring's outer
  edge; ring only.

Templates are drawn by the renderer (blur 1 px, no noise) in the marks' polarity.
"""

from __future__ import annotations

import abc
import math
from typing import cast

import cv2
import numpy as np

from ...pose import rotation
from ..gtm import peak
from ..marks import MarkSpec
from ..render import render_marks
from ..result import DetectionStop, RawMarks, Status, Timer
from .base import DetectionMethod

MIN_SCORE = 0.6  # normalised correlation below this is "not found" (wrong matches score ~0.5)
#: the same for the point correlation: its few points let noise and the other mark score up to
#: ~0.66 where no mark is, while true marks score >= 0.97 (nominal and harsh frames)
MIN_SCORE_PC = 0.8
#: a found mark's window must vary by at least this share of the frame's grey-level range
#: (standard deviation; a real mark's window has about 0.45 of the mark contrast)
MIN_TEXTURE = 0.1


def _template(spec: MarkSpec, kind: str, angle: float = 0.0) -> tuple[np.ndarray, int]:
    """A float32 template of the ring or cross centred in an odd square; (template, half)."""
    if kind == "ring":
        half = int(math.ceil(spec.ring_outer_radius)) + 6
        img, _ = render_marks(spec, circle=(half, half), shape=(2 * half + 1, 2 * half + 1),
                              dtype=np.float32)
    else:
        half = int(math.ceil(spec.cross_extent)) + 6
        img, _ = render_marks(spec, cross=(half, half), cross_angle=angle,
                              shape=(2 * half + 1, 2 * half + 1), dtype=np.float32)
    return img, half


def _no_nan(score: np.ndarray) -> np.ndarray:
    return np.nan_to_num(score, nan=-1.0, posinf=-1.0, neginf=-1.0)


def _scored(ring: tuple[float, float], s_ring: float, cross: tuple[float, float],
            angle: float, s_cross: float, min_score: float = MIN_SCORE) -> RawMarks:
    """The marks, or stop with the status of the mark(s) that correlate below ``min_score``."""
    if s_ring < min_score and s_cross < min_score:
        raise DetectionStop(Status.NO_MARKS, f"correlation too low (ring {s_ring:.2f}, cross "
                                             f"{s_cross:.2f})")
    if s_ring < min_score:
        raise DetectionStop(Status.CIRCLE_MISSING, f"ring correlation too low ({s_ring:.2f})")
    if s_cross < min_score:
        raise DetectionStop(Status.CROSS_MISSING, f"cross correlation too low ({s_cross:.2f})")
    return RawMarks(ring, cross, angle, None)


class _Baseline(DetectionMethod):
    """Shared by the baselines: the ring template and the checks of the frame.

    Args:
        spec: the marks.
        factor: unused.
        n_rays: unused.
    """

    def __init__(self, spec: MarkSpec, *, factor: int, n_rays: int) -> None:
        super().__init__(spec, factor=factor, n_rays=n_rays)
        self.ring_t, self.ring_half = _template(spec, "ring")
        #: the smallest frame side the search can be run on [px] (subclasses widen it)
        self.min_side = self.ring_t.shape[0]

    def detect(self, image: np.ndarray, frame: np.ndarray, timer: Timer,
               branch: list[str]) -> RawMarks:
        """Find the marks (see :meth:`DetectionMethod.detect`); ``branch`` stays empty."""
        img = frame
        h, w = img.shape
        if min(h, w) < self.min_side:
            raise DetectionStop(Status.NO_MARKS, f"image {img.shape} is smaller than the "
                                                 f"{self.min_side} px the {self.name} search "
                                                 "needs to hold the marks")
        if float(img.max()) == float(img.min()):
            raise DetectionStop(Status.NO_MARKS, "constant image")
        raw = self._find(img, timer)
        self._require_in_view(raw, img.shape)
        self._require_visible(raw, img)
        return raw

    def _require_visible(self, raw: RawMarks, img: np.ndarray) -> None:
        """Stop when a found mark's window is nearly flat: a correlation peak on no structure.

        Normalised correlation divides by the window's own spread, so on a (nearly) flat part
        of the frame it can score high on nothing. A real mark covers about a third of its
        window, so the window's standard deviation is about 0.45 of the mark contrast; a
        window below :data:`MIN_TEXTURE` of the frame's grey-level range holds no mark.
        """
        span = float(img.max()) - float(img.min())
        h, w = img.shape
        missing = []
        for centre, reach, what in ((raw.circle, self.spec.ring_outer_radius, "ring"),
                                    (raw.cross, self.spec.cross_extent, "cross")):
            if centre is None:
                continue
            x, y = centre
            x0, x1 = max(int(x - reach), 0), min(int(x + reach) + 1, w)
            y0, y1 = max(int(y - reach), 0), min(int(y + reach) + 1, h)
            window = img[y0:y1, x0:x1]
            if window.size == 0 or float(window.std()) < MIN_TEXTURE * span:
                missing.append(what)
        if len(missing) == 2 or (missing == ["ring"] and self.ring_only):
            raise DetectionStop(Status.NO_MARKS, "correlation peaks on flat parts of the frame")
        if missing == ["ring"]:
            raise DetectionStop(Status.CIRCLE_MISSING, "the ring's peak is on a flat window")
        if missing == ["cross"]:
            raise DetectionStop(Status.CROSS_MISSING, "the cross's peak is on a flat window")

    def _require_in_view(self, raw: RawMarks, shape: tuple[int, ...]) -> None:
        """Stop with ``out_of_fov`` when a found mark would reach beyond the image border.

        A correlation peak (or a Hough circle) near the border is a mark cut by it, whose
        centre cannot be trusted.
        """
        h, w = shape[:2]
        # the search keeps a template (the mark plus a margin) inside the frame, so a peak at
        # the edge of the search range is a mark cut by the border, found where it fits
        margin = 1.5
        for centre, reach, what in ((raw.circle, self.spec.ring_outer_radius, "ring"),
                                    (raw.cross, self.spec.cross_extent, "cross")):
            if centre is None:
                continue
            x, y = centre
            half = math.ceil(reach) + 6 if self.name in ("ncc", "ncc_rot") else reach
            if x - half < margin or y - half < margin or x + half > w - 1 - margin or \
                    y + half > h - 1 - margin:
                raise DetectionStop(Status.OUT_OF_FOV, f"the {what} at ({x:.1f}, {y:.1f}) px "
                                                       "is cut by the image border")

    @abc.abstractmethod
    def _find(self, img: np.ndarray, timer: Timer) -> RawMarks:
        """Search a checked float32 frame."""


class NCC(_Baseline):
    """``ncc``: normalised correlation with ring and cross templates (see the module)."""

    name = "ncc"

    def __init__(self, spec: MarkSpec, *, factor: int, n_rays: int) -> None:
        super().__init__(spec, factor=factor, n_rays=n_rays)
        self.angles = self._angles()
        self.cross_t = [_template(spec, "cross", a)[0] for a in self.angles]
        self.cross_half = _template(spec, "cross")[1]
        self.min_side = max(self.min_side, 2 * self.cross_half + 1)

    @staticmethod
    def _angles() -> np.ndarray:
        """Cross template angles [rad]: the fixed angle 0."""
        return np.array([0.0])

    def _find(self, img: np.ndarray, timer: Timer) -> RawMarks:
        score = _no_nan(cv2.matchTemplate(img, self.ring_t, cv2.TM_CCOEFF_NORMED))
        x, y, s_ring = peak(score)
        ring = (x + self.ring_half, y + self.ring_half)
        timer.lap("ncc_ring")
        cross, angle, s_cross = self._cross(img)
        timer.lap("ncc_cross")
        return _scored(ring, s_ring, cross, angle, s_cross)

    def _cross(self, img: np.ndarray) -> tuple[tuple[float, float], float, float]:
        """Best cross template: centre [px], angle [rad] in [0, π/2), score."""
        best = (-np.inf, 0.0, 0.0, 0)
        per_angle = []
        for k, t in enumerate(self.cross_t):
            x, y, s = peak(_no_nan(cv2.matchTemplate(img, t, cv2.TM_CCOEFF_NORMED)))
            per_angle.append(s)
            if s > best[0]:
                best = (s, x, y, k)
        s, x, y, k = best
        angle = float(self.angles[k])
        n = len(per_angle)
        if n >= 3:
            sl, sr = per_angle[k - 1], per_angle[(k + 1) % n]
            den = sl - 2 * s + sr
            if den < 0:
                angle += float(np.clip(0.5 * (sl - sr) / den, -0.5, 0.5)) * math.radians(1.0)
        return (x + self.cross_half, y + self.cross_half), angle % (0.5 * math.pi), s


class NCCRotated(NCC):
    """``ncc_rot``: :class:`NCC` with the cross template swept over 0°..89° in 1° steps."""

    name = "ncc_rot"

    @staticmethod
    def _angles() -> np.ndarray:
        """Cross template angles [rad]: 0°, 1°, ..., 89°."""
        return np.deg2rad(np.arange(0.0, 90.0, 1.0))


class PointCorrelation(_Baseline):
    """``pc``: normalised correlation on a few template points (see the module)."""

    name = "pc"

    def __init__(self, spec: MarkSpec, *, factor: int, n_rays: int) -> None:
        super().__init__(spec, factor=factor, n_rays=n_rays)
        self.angles = np.deg2rad(np.arange(0.0, 90.0, 3.0))
        self._points()
        # the search grid keeps each mark's points 7 px inside the frame (see _grid)
        reach = max(spec.ring_outer_radius, spec.cross_extent) + 7
        self.min_side = max(self.min_side, 2 * math.ceil(reach) + 2)

    def _find(self, img: np.ndarray, timer: Timer) -> RawMarks:
        ring, s_ring = self._ring(img)
        cross, angle, s_cross = self._cross(img)
        timer.lap("pc")
        return _scored(ring, s_ring, cross, angle, s_cross, MIN_SCORE_PC)

    def _points(self) -> None:
        """Template point sets.

        Pairs of points 3 px inside (dark) and outside (bright) the marks' edges, so the
        correlation peak is a few pixels wide.
        """
        spec = self.spec
        th = np.linspace(0, 2 * math.pi, 24, endpoint=False)
        pts, val = [], []
        ro, ri = spec.ring_outer_radius, spec.ring_inner_radius
        for r, v in ((ro - 3, 0.0), (ro + 3, 1.0), (ri + 3, 0.0), (ri - 3, 1.0)):
            pts.append(np.column_stack([r * np.cos(th), r * np.sin(th)]))
            val.append(np.full(th.size, v))
        self.ring_pts = np.vstack(pts)
        self.ring_val = np.concatenate(val)
        hl, hw = 0.5 * spec.cross_length, 0.5 * spec.cross_width
        t = np.linspace(hw + 4, hl - 4, 3)
        arm_pts, arm_val = [], []
        for sgn in (1.0, -1.0):
            for tt in t:
                arm_pts += [(sgn * tt, hw - 3), (sgn * tt, -hw + 3), (sgn * tt, hw + 3),
                            (sgn * tt, -hw - 3)]
                arm_val += [0.0, 0.0, 1.0, 1.0]
            arm_pts += [(sgn * (hl - 3), 0.0), (sgn * (hl + 3), 0.0)]
            arm_val += [0.0, 1.0]
        a = np.array(arm_pts)
        both = np.vstack([a, a[:, ::-1] * [1.0, -1.0]])  # second bar: the first turned 90°
        self.cross_pts = both
        self.cross_val = np.concatenate([arm_val, arm_val])

    @staticmethod
    def _score(img: np.ndarray, pts: np.ndarray, val: np.ndarray, xs: np.ndarray,
               ys: np.ndarray) -> np.ndarray:
        """Normalised correlation of the point set at each candidate centre (xs, ys)."""
        h, w = img.shape
        px = np.rint(xs[..., None] + pts[:, 0]).astype(np.intp)
        py = np.rint(ys[..., None] + pts[:, 1]).astype(np.intp)
        np.clip(px, 0, w - 1, out=px)
        np.clip(py, 0, h - 1, out=py)
        v = img[py, px]
        wv = val - val.mean()
        vc = v - v.mean(axis=-1, keepdims=True)
        num = vc @ wv
        den = np.sqrt(np.sum(vc * vc, axis=-1) * np.sum(wv * wv)) + 1e-12
        return num / den  # > 0 for dark marks on a bright background

    @staticmethod
    def _grid(img: np.ndarray, margin: float, stride: int) -> tuple[np.ndarray, ...]:
        """Candidate centres (xs, ys) every ``stride`` px, ``margin`` px from the border."""
        h, w = img.shape
        m = int(math.ceil(margin))
        ys, xs = np.mgrid[m:h - m:stride, m:w - m:stride]
        return xs.astype(float), ys.astype(float)

    def _ring(self, img: np.ndarray) -> tuple[tuple[float, float], float]:
        """Ring centre [px] and score."""
        pol = 1.0 if self.spec.dark else -1.0
        xs, ys = self._grid(img, self.spec.ring_outer_radius + 7, 3)
        s = pol * self._score(img, self.ring_pts, self.ring_val, xs, ys)
        i, j = np.unravel_index(int(np.argmax(s)), s.shape)
        cx, cy = xs[i, j], ys[i, j]
        fy, fx = np.mgrid[-4:5, -4:5].astype(float)
        fine = pol * self._score(img, self.ring_pts, self.ring_val, cx + fx, cy + fy)
        x, y, best = peak(fine.astype(np.float32))
        return (cx - 4 + x, cy - 4 + y), best

    def _cross(self, img: np.ndarray) -> tuple[tuple[float, float], float, float]:
        """Cross centre [px], angle [rad] in [0, π/2) and score."""
        pol = 1.0 if self.spec.dark else -1.0
        xs, ys = self._grid(img, self.spec.cross_extent + 7, 3)
        best = (-np.inf, 0.0, 0.0, 0.0)
        for a in self.angles:
            pts = self.cross_pts @ rotation(a).T
            s = pol * self._score(img, pts, self.cross_val, xs, ys)
            k = int(np.argmax(s))
            if s.flat[k] > best[0]:
                best = (float(s.flat[k]), xs.flat[k], ys.flat[k], a)
        _, cx, cy, a0 = best
        fy, fx = np.mgrid[-4:5, -4:5].astype(float)
        top: tuple[float, np.ndarray | None, float] = (-np.inf, None, 0.0)
        fine: np.ndarray | None
        fine_angles = a0 + np.deg2rad(np.arange(-2.0, 2.01, 0.25))
        for a in fine_angles:
            pts = self.cross_pts @ rotation(a).T
            fine = pol * self._score(img, pts, self.cross_val, cx + fx, cy + fy)
            if fine.max() > top[0]:
                top = (float(fine.max()), fine, a)
        score, fine, a = top
        # None only if no angle scored above -inf (all-NaN scores)
        x, y, _ = peak(cast(np.ndarray, fine).astype(np.float32))
        return (cx - 4 + x, cy - 4 + y), float(a) % (0.5 * math.pi), score


class HoughRing(_Baseline):
    """``hough``: ``cv2.HoughCircles`` for the ring's outer edge; finds the ring only."""

    name = "hough"
    ring_only = True

    def _find(self, img: np.ndarray, timer: Timer) -> RawMarks:
        circle = self._hough(img)
        timer.lap("hough")
        if circle is None:
            raise DetectionStop(Status.CIRCLE_MISSING, "no circle of the ring's radius found")
        return RawMarks(circle, None, None, None)

    def _hough(self, img: np.ndarray) -> tuple[float, float] | None:
        """Centre [px] of the strongest circle of about the ring's outer radius, or None."""
        lo, hi = float(img.min()), float(img.max())
        u8 = np.clip((img - lo) * (255.0 / (hi - lo)), 0, 255).astype(np.uint8)
        r = self.spec.ring_outer_radius
        circles = cv2.HoughCircles(u8, cv2.HOUGH_GRADIENT, dp=1, minDist=2 * r,
                                   param1=100, param2=30, minRadius=int(r - 5),
                                   maxRadius=int(r + 5))
        if circles is None or len(circles) == 0:
            return None
        x, y, _ = (float(v) for v in np.asarray(circles).reshape(-1, 3)[0])
        return x, y
