"""Edge fits: sub-pixel refinement of the ring and cross from their edges.

Each edge position comes from the integral of an illumination-normalised profile across the
edge: with the profile q(δ) running from the mark (q = 0) to the background (q = 1) over
δ ∈ [-w, w], a step at δ_e gives ∫ q dδ = w - δ_e. Blur that is symmetric about the edge
leaves the integral unchanged, and the profile is normalised by a quadratic illumination
model fitted to background pixels around the mark in the same frame (illumination varies
from frame to frame), so gradients and vignetting do not shift the edges.

- Ring: profiles along N rays across both edges; a concentric circle fit (centre, two radii)
  linearised about the current centre, with robust rejection, iterated with narrowing windows.
- Cross: profiles across both long edges of each bar (between the crossing and the bar ends)
  and across the four end caps; one linearised rigid fit of the outline (centre shift,
  rotation, half width, half length), iterated with narrowing windows.

Where the marks touch, profiles that sample the other mark are dropped. The ``subpixel``
detection method (:mod:`visalign_opt.vision.methods.subpixel`) drives these refiners.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from ..exceptions import ParameterError
from .marks import MarkSpec


@dataclass
class RingFit:
    """Refined ring: centre (x, y) [px], radii [px], residual RMS [px], profiles used."""

    center: np.ndarray
    r_out: float
    r_in: float
    rms: float
    used: int
    total: int


@dataclass
class CrossFit:
    """Refined cross.

    Centre (x, y) [px], angle [rad], half width [px], residual RMS [px], profiles used per
    bar, profiles tried, half length [px].
    """

    center: np.ndarray
    angle: float
    half_width: float
    rms: float
    used: tuple[int, int]
    total: int
    half_length: float


# A "zone" is a row (kind, cx, cy, a, b, c, d): kind 1 = annulus a <= r² <= b about
# (cx, cy); kind 2 = cross with direction (a, b) = (cos, sin), half length c, half width d.
NO_ZONE = np.zeros((0, 7))


def ring_zone(center: np.ndarray, r_lo: float, r_hi: float) -> np.ndarray:
    """Zone row of an annulus about ``center``."""
    lo = max(r_lo, 0.0)
    return np.array([[1.0, center[0], center[1], lo * lo, r_hi * r_hi, 0.0, 0.0]])


def cross_zone(center: np.ndarray, angle: float, half_len: float, half_wid: float
               ) -> np.ndarray:
    """Zone row of a cross."""
    return np.array([[2.0, center[0], center[1], math.cos(angle), math.sin(angle),
                      half_len, half_wid]])


@numba.njit(cache=True)
def _in_zones(x: float, y: float, zones: np.ndarray) -> bool:
    for k in range(zones.shape[0]):
        kind = zones[k, 0]
        dx = x - zones[k, 1]
        dy = y - zones[k, 2]
        if kind == 1.0:
            d2 = dx * dx + dy * dy
            if zones[k, 3] <= d2 <= zones[k, 4]:
                return True
        elif kind == 2.0:
            c = zones[k, 3]
            s = zones[k, 4]
            u = abs(dx * c + dy * s)
            v = abs(-dx * s + dy * c)
            hl = zones[k, 5]
            hw = zones[k, 6]
            if (u <= hl and v <= hw) or (u <= hw and v <= hl):
                return True
    return False


@numba.njit(cache=True)
def _light_at(coef: np.ndarray, lx: float, ly: float, scale: float, x: float,
              y: float) -> float:
    u = (x - lx) / scale
    v = (y - ly) / scale
    return (coef[0] + coef[1] * u + coef[2] * v + coef[3] * u * u + coef[4] * u * v
            + coef[5] * v * v)


@numba.njit(cache=True)
def _profiles(img, bx, by, dx, dy, s0, half, step, coef, lx, ly, lscale, level, zones,
              margin):
    """Edge offsets of K profiles p = (bx, by) + (s0 + δ)(dx, dy), δ ∈ [-half, half].

    Returns (delta_e (K,), ok (K,)): ok is False for profiles that leave the image or touch
    an excluded zone.
    """
    h, w = img.shape
    n = bx.size
    m = int(round(2.0 * half / step)) + 1
    out = np.zeros(n)
    ok = np.zeros(n, dtype=np.bool_)
    for k in range(n):
        acc = 0.0
        good = True
        for j in range(m):
            d = s0[k] - half + j * step
            x = bx[k] + d * dx[k]
            y = by[k] + d * dy[k]
            if x < margin or y < margin or x > w - 1 - margin or y > h - 1 - margin:
                good = False
                break
            if _in_zones(x, y, zones):
                good = False
                break
            x0 = int(math.floor(x))
            y0 = int(math.floor(y))
            fx = x - x0
            fy = y - y0
            top = img[y0, x0] + fx * (img[y0, x0 + 1] - img[y0, x0])
            bot = img[y0 + 1, x0] + fx * (img[y0 + 1, x0 + 1] - img[y0 + 1, x0])
            val = top + fy * (bot - top)
            q = (val / _light_at(coef, lx, ly, lscale, x, y) - level) / (1.0 - level)
            acc += q if 0 < j < m - 1 else 0.5 * q
        if good:
            out[k] = half - step * acc
            ok[k] = True
    return out, ok


@numba.njit(cache=True)
def _lattice(img, x0, x1, y0, y1, step, zones, keep_out):
    """Lattice points of a window that are outside (keep_out) or inside all ``zones``...

    keep_out=True: points in none of the zones (background); False: points in the first
    zone and in none of the others (mark interior).
    Returns (xs, ys, values).
    """
    nx = (x1 - x0 + step - 1) // step
    ny = (y1 - y0 + step - 1) // step
    xs = np.empty(nx * ny)
    ys = np.empty(nx * ny)
    vs = np.empty(nx * ny)
    n = 0
    for i in range(y0, y1, step):
        for j in range(x0, x1, step):
            if keep_out:
                use = not _in_zones(float(j), float(i), zones)
            else:
                use = _in_zones(float(j), float(i), zones[:1]) and not _in_zones(
                    float(j), float(i), zones[1:])
            if use:
                xs[n] = j
                ys[n] = i
                vs[n] = img[i, j]
                n += 1
    return xs[:n], ys[:n], vs[:n]


class Illumination:
    """Quadratic illumination model a + b·u + c·v + d·u² + e·uv + f·v² about a centre.

    u, v are the (x, y) offsets from the centre over ``scale``.
    """

    def __init__(self, coef: np.ndarray, center: np.ndarray, scale: float) -> None:
        self.coef = np.ascontiguousarray(coef, dtype=np.float64)
        self.center = np.asarray(center, dtype=float)
        self.scale = float(scale)

    @staticmethod
    def _basis(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.column_stack([np.ones_like(u), u, v, u * u, u * v, v * v])

    @classmethod
    def fit(cls, img: np.ndarray, center: np.ndarray, half: float, exclude: np.ndarray,
            step: int = 4) -> Illumination | None:
        """Fit to the lattice pixels of a square about ``center`` outside the ``exclude`` zones.

        The square has half size ``half``; one robust re-fit without outliers (dust).

        Returns:
            The model, or None with fewer than 30 usable background points.
        """
        h, w = img.shape
        x0, x1 = max(int(center[0] - half), 0), min(int(center[0] + half) + 1, w)
        y0, y1 = max(int(center[1] - half), 0), min(int(center[1] + half) + 1, h)
        if x1 <= x0 or y1 <= y0:
            return None
        xs, ys, vals = _lattice(img, x0, x1, y0, y1, step, exclude, True)
        if xs.size < 30:
            return None
        scale = max(half, 1.0)
        A = cls._basis((xs - center[0]) / scale, (ys - center[1]) / scale)
        coef = _solve(A, vals)
        res = vals - A @ coef
        sigma = 1.2533 * np.mean(np.abs(res))  # mean |r| -> sigma for Gaussian residuals
        good = np.abs(res) <= max(3.0 * sigma, 1e-12)
        if good.sum() >= 30 and not good.all():
            coef = _solve(A[good], vals[good])
        return cls(coef, center, scale)

    def level(self, img: np.ndarray, half: float, zones: np.ndarray) -> float:
        """The mark's relative level: median ratio image / illumination.

        Taken over the lattice points in ``zones[0]`` and outside the other zones; NaN when
        there are none.
        """
        h, w = img.shape
        c = self.center
        x0, x1 = max(int(c[0] - half), 0), min(int(c[0] + half) + 1, w)
        y0, y1 = max(int(c[1] - half), 0), min(int(c[1] + half) + 1, h)
        if x1 <= x0 or y1 <= y0:
            return math.nan
        xs, ys, vals = _lattice(img, x0, x1, y0, y1, 2, zones, False)
        if xs.size < 10:
            return math.nan
        lit = self(xs, ys)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = vals / lit
        return float(_median(ratio)) if np.isfinite(ratio).all() else math.nan

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Illumination at (x, y) [grey levels]."""
        u = (x - self.center[0]) / self.scale
        v = (y - self.center[1]) / self.scale
        c = self.coef
        return c[0] + c[1] * u + c[2] * v + c[3] * u * u + c[4] * u * v + c[5] * v * v


@numba.njit(cache=True)
def _median(x: np.ndarray) -> float:
    return np.median(x)


def _solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Least squares by the normal equations (small, well-scaled problems)."""
    try:
        return np.linalg.solve(A.T @ A, A.T @ b)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(A, b, rcond=None)[0]


class EdgeSampler:
    """Samples illumination-normalised edge profiles of one frame."""

    def __init__(self, img: np.ndarray, margin: float = 1.0) -> None:
        self.img = img
        self.margin = float(margin)

    def edge_offsets(self, bx, by, dx, dy, s0, half: float, step: float, light: Illumination,
                     level: float, zones: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Edge offsets of profiles from base points (bx, by) along unit directions (dx, dy).

        The profiles are centred at distance s0 and run from the mark to the background.

        Returns:
            (δ_e, ok): δ_e = half - ∫ q dδ per profile, and which profiles are usable.
        """
        return _profiles(self.img, bx, by, dx, dy, s0, half, step, light.coef,
                         light.center[0], light.center[1], light.scale, level, zones,
                         self.margin)


def _step(half: float, fine: float) -> float:
    """Sample spacing of a profile: coarse (1 px) for the wide first passes."""
    return fine if half <= 3.0 else 1.0


def _robust_lstsq(A: np.ndarray, b: np.ndarray, *, floor: float = 0.15,
                  rounds: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Least squares with rejection of residuals beyond max(4 sigma, floor).

    Sigma comes from the median absolute residual; returns (solution, inlier mask).
    """
    keep = np.ones(b.size, dtype=bool)
    sol = _solve(A, b)
    for _ in range(rounds):
        res = np.abs(b - A @ sol)
        sig = 1.4826 * _median(res[keep])
        new = res <= max(4.0 * sig, floor)
        if new.sum() < A.shape[1] + 3 or np.array_equal(new, keep):
            break
        keep = new
        sol = _solve(A[keep], b[keep])
    return sol, keep


class RingRefiner:
    """Concentric circle fit to both ring edges."""

    def __init__(self, spec: MarkSpec, n_rays: int = 360, step: float = 0.5) -> None:
        self.spec = spec
        self.step = step
        th = np.linspace(0.0, 2.0 * math.pi, n_rays, endpoint=False)
        self.cos = np.concatenate([np.cos(th), np.cos(th)])
        self.sin = np.concatenate([np.sin(th), np.sin(th)])
        self.outer = np.concatenate([np.ones(n_rays, bool), np.zeros(n_rays, bool)])
        self.sign = np.where(self.outer, 1.0, -1.0)  # profile direction: mark -> background
        self.A0 = np.column_stack([self.cos, self.sin, self.outer.astype(float),
                                   (~self.outer).astype(float)])

    def refine(self, sampler: EdgeSampler, center: np.ndarray, light: Illumination,
               level: float, halves: tuple[float, ...], zones: np.ndarray,
               r_out: float | None = None, r_in: float | None = None) -> RingFit | None:
        """One pass per window half width in ``halves``, profiles touching ``zones`` dropped.

        Returns None when too few profiles remain.
        """
        c = np.asarray(center, dtype=float).copy()
        ro = self.spec.ring_outer_radius if r_out is None else r_out
        ri = self.spec.ring_inner_radius if r_in is None else r_in
        fit = None
        dx, dy = self.sign * self.cos, self.sign * self.sin
        for half in halves:
            # the wide first passes only centre the windows: every third ray is enough
            sub = slice(None, None, 3 if half > 3.0 else 1)
            outer, sign = self.outer[sub], self.sign[sub]
            radius = np.where(outer, ro, ri)
            s0 = sign * radius  # distance along the (signed) direction from the centre
            bx = np.full(radius.size, c[0])
            by = np.full(radius.size, c[1])
            de, ok = sampler.edge_offsets(bx, by, dx[sub], dy[sub], s0, half,
                                          _step(half, self.step), light, level, zones)
            if ok[outer].sum() < 12 or ok[~outer].sum() < 12:
                return None
            edge = radius[ok] + sign[ok] * de[ok]
            A = self.A0[sub][ok]
            sol, keep = _robust_lstsq(A, edge)
            c = c + sol[:2]
            ro, ri = float(sol[2]), float(sol[3])
            res = edge[keep] - A[keep] @ sol
            fit = RingFit(c.copy(), ro, ri, float(np.sqrt(np.mean(res**2))), int(keep.sum()),
                          ok.size)
        return fit


class CrossRefiner:
    """Rigid fit of the cross outline: long edges of both bars and their end caps.

    Every profile starts at a point p of the nominal outline (cross frame) with outward
    normal n. A small move (Δc, δ) of the cross and a change of half width Δw and half
    length Δl shift that edge outward by n·Δc + δ n·(J p) + Δw [long edge] + Δl [end cap]
    (J = rotation by 90°), so all profiles together give one linear least-squares problem.
    """

    def __init__(self, spec: MarkSpec, station_step: float = 0.75, step: float = 0.5,
                 gap: float = 2.0, end: float = 3.0, cap_inset: float = 3.0) -> None:
        self.spec = spec
        self.step = step
        hl, hw = 0.5 * spec.cross_length, 0.5 * spec.cross_width
        t = np.arange(hw + gap, hl - end + 1e-9, station_step)
        if t.size < 2:  # no arm left between the centre square and the end caps to fit
            raise ParameterError(
                f"the cross is too small for the edge fits: its arms must reach at least "
                f"{gap + end + station_step:g} px beyond the centre square, got "
                f"{hl - hw:g} px (cross_length {spec.cross_length:g}, cross_width "
                f"{spec.cross_width:g}); use larger marks or method='paper'", name="spec")
        t = np.concatenate([-t[::-1], t])
        v = np.arange(-hw + cap_inset, hw - cap_inset + 1e-9, station_step)
        rows = []  # (t along, across, n_u, n_v, is_long, is_cap, bar) in the cross frame
        for sgn in (1.0, -1.0):
            for tt in t:
                rows.append((tt, sgn, 0.0, sgn, 1, 0, 0))  # bar A long edges: p=(t, s*hw)
                rows.append((sgn, tt, sgn, 0.0, 1, 0, 1))  # bar B long edges: p=(s*hw, t)
            for vv in v:
                rows.append((sgn, vv, sgn, 0.0, 0, 1, 0))  # bar A caps: p=(s*hl, v)
                rows.append((vv, sgn, 0.0, sgn, 0, 1, 1))  # bar B caps: p=(v, s*hl)
        r = np.array(rows)
        self.a_, self.b_ = r[:, 0], r[:, 1]
        self.nu, self.nv = r[:, 2], r[:, 3]
        self.long = r[:, 4].astype(bool)
        self.cap = r[:, 5].astype(bool)
        self.bar = r[:, 6].astype(int)

    def _outline(self, hw: float, hl: float) -> tuple[np.ndarray, np.ndarray]:
        """Nominal outline points (u, v) in the cross frame for the current sizes."""
        a, b = self.a_, self.b_
        # long edges of bar A: (t, s*hw); bar B: (s*hw, t); caps A: (s*hl, v); caps B: (v, s*hl)
        pu = np.where(self.long & (self.bar == 0), a,
                      np.where(self.long, a * hw, np.where(self.bar == 0, a * hl, a)))
        pv = np.where(self.long & (self.bar == 0), b * hw,
                      np.where(self.long, b, np.where(self.bar == 0, b, b * hl)))
        return pu, pv

    def refine(self, sampler: EdgeSampler, center: np.ndarray, angle: float,
               light: Illumination, level: float, halves: tuple[float, ...],
               zones: np.ndarray, half_width: float | None = None,
               half_length: float | None = None) -> CrossFit | None:
        """One pass per window half width; None when too few profiles constrain the fit."""
        c = np.asarray(center, dtype=float).copy()
        a = float(angle)
        hw = 0.5 * self.spec.cross_width if half_width is None else half_width
        hl = 0.5 * self.spec.cross_length if half_length is None else half_length
        fit = None
        for half in halves:
            pu, pv = self._outline(hw, hl)
            ca, sa = math.cos(a), math.sin(a)
            bx = c[0] + ca * pu - sa * pv
            by = c[1] + sa * pu + ca * pv
            nx = ca * self.nu - sa * self.nv
            ny = sa * self.nu + ca * self.nv
            de, ok = sampler.edge_offsets(bx, by, nx, ny, np.zeros(pu.size), half,
                                          _step(half, self.step), light, level, zones)
            lng = self.long[ok]
            if lng.sum() < 12:
                return None
            rot = self.nu[ok] * (-pv[ok]) + self.nv[ok] * pu[ok]  # n · (J p)
            cols = [nx[ok], ny[ok], rot, lng.astype(float)]
            fit_len = self.cap[ok].sum() >= 6
            if fit_len:
                cols.append(self.cap[ok].astype(float))
            A = np.column_stack(cols)
            # both bars and both sides of the fit must be represented to fix Δc, δ, Δw
            if np.linalg.matrix_rank(A.T @ A, tol=1e-6 * np.trace(A.T @ A)) < A.shape[1]:
                return None
            sol, keep = _robust_lstsq(A, de[ok])
            if keep.sum() < A.shape[1] + 8:
                return None
            res = de[ok][keep] - A[keep] @ sol
            c = c + sol[:2]
            a = a + float(sol[2])
            hw = hw + float(sol[3])
            if fit_len:
                hl = hl + float(sol[4])
            bar = self.bar[ok][keep]
            fit = CrossFit(c.copy(), a % (0.5 * math.pi), hw, float(np.sqrt(np.mean(res**2))),
                           (int((bar == 0).sum()), int((bar == 1).sum())), pu.size, hl)
        return fit


def cross_angle_moments(xs: np.ndarray, ys: np.ndarray, weights: np.ndarray | None = None
                        ) -> tuple[np.ndarray, float]:
    """Centroid and four-fold orientation of a cross from its pixels.

    The angle is arg(Σ w (z - z̄)^4) / 4 with z = x + iy, in [0, π/2).
    """
    w = np.ones_like(xs) if weights is None else weights
    cx = float(np.sum(w * xs) / np.sum(w))
    cy = float(np.sum(w * ys) / np.sum(w))
    z = (xs - cx) + 1j * (ys - cy)
    m4 = np.sum(w * z**4)
    return np.array([cx, cy]), (float(np.angle(m4)) / 4.0) % (0.5 * math.pi)
