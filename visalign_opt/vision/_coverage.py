"""Exact area coverage of pixels by the ring and the cross: the renderer's compiled kernels.

Each pixel's value is the fraction of its unit square the mark covers: in closed form for the
ring (the difference of two discs, :func:`_disc_pixel`) and by polygon clipping for the cross's
bars (:func:`_clip_area`), computed only in a thin window around each edge (pixels farther
than :data:`HALF_DIAG` from every edge are fully in or out). Pixel centres are at integers,
(x, y) = (column, row). :func:`~.render.coverage` and :func:`~.render.render_marks` call them.
"""

from __future__ import annotations

import math

import numba
import numpy as np

HALF_DIAG = 0.7072  # half a pixel diagonal [px], slightly rounded up


@numba.njit(cache=True)
def _prim(u: float, r: float) -> float:
    """∫_0^u sqrt(r² - t²) dt for ``|u|`` <= r."""
    s = math.sqrt(max(r * r - u * u, 0.0))
    return 0.5 * (u * s + r * r * math.asin(min(max(u / r, -1.0), 1.0)))


@numba.njit(cache=True)
def _disc_corner(x: float, y: float, r: float) -> float:
    """Area of the disc of radius r at the origin inside {u <= x, v <= y}."""
    xc = min(max(x, -r), r)
    yc = min(max(y, -r), r)
    w = math.sqrt(max(r * r - yc * yc, 0.0))
    xm = min(max(xc, -w), w)
    mid = yc * (xm + w) + _prim(xm, r) - _prim(-w, r)
    if yc < 0.0:
        return mid
    left = 2.0 * (_prim(min(xc, -w), r) - _prim(-r, r))
    right = 2.0 * (_prim(max(xc, w), r) - _prim(w, r))
    return left + mid + right


@numba.njit(cache=True)
def _disc_pixel(x0: float, y0: float, r: float) -> float:
    """Area of the disc of radius r at the origin inside the unit square [x0, x0+1]x[y0, y0+1]."""
    x1 = x0 + 1.0
    y1 = y0 + 1.0
    return (_disc_corner(x1, y1, r) - _disc_corner(x0, y1, r) - _disc_corner(x1, y0, r)
            + _disc_corner(x0, y0, r))


@numba.njit(cache=True)
def _ring_window(out: np.ndarray, i0: int, j0: int, cx: float, cy: float, r_in: float,
                 r_out: float) -> None:
    """Write the ring's coverage into ``out`` (a window whose pixel [0, 0] is (i0, j0))."""
    h, w = out.shape
    for a in range(h):
        y = i0 + a - cy
        for b in range(w):
            x = j0 + b - cx
            d = math.sqrt(x * x + y * y)
            if d <= r_in - HALF_DIAG or d >= r_out + HALF_DIAG:
                out[a, b] = 0.0
            elif r_in + HALF_DIAG <= d <= r_out - HALF_DIAG:
                out[a, b] = 1.0
            else:
                v = 0.0
                if d > r_out - HALF_DIAG:
                    v += _disc_pixel(x - 0.5, y - 0.5, r_out)
                else:
                    v += 1.0
                if d < r_in + HALF_DIAG:
                    v -= _disc_pixel(x - 0.5, y - 0.5, r_in)
                out[a, b] = min(max(v, 0.0), 1.0)


@numba.njit(cache=True)
def _clip_area(px: np.ndarray, py: np.ndarray, n: int, x0: float, y0: float) -> float:
    """Area of a convex polygon (n vertices, counter-clockwise or not) inside a unit square."""
    ax = np.empty(16)
    ay = np.empty(16)
    bx = np.empty(16)
    by = np.empty(16)
    for k in range(n):
        ax[k] = px[k]
        ay[k] = py[k]
    m = n
    for edge in range(4):
        cnt = 0
        for k in range(m):
            sx, sy = ax[k], ay[k]
            ex, ey = ax[(k + 1) % m], ay[(k + 1) % m]
            if edge == 0:
                ds, de = sx - x0, ex - x0
            elif edge == 1:
                ds, de = x0 + 1.0 - sx, x0 + 1.0 - ex
            elif edge == 2:
                ds, de = sy - y0, ey - y0
            else:
                ds, de = y0 + 1.0 - sy, y0 + 1.0 - ey
            if ds >= 0.0:
                bx[cnt] = sx
                by[cnt] = sy
                cnt += 1
            if (ds >= 0.0) != (de >= 0.0):
                t = ds / (ds - de)
                bx[cnt] = sx + t * (ex - sx)
                by[cnt] = sy + t * (ey - sy)
                cnt += 1
        m = cnt
        if m == 0:
            return 0.0
        for k in range(m):
            ax[k] = bx[k]
            ay[k] = by[k]
    area = 0.0
    for k in range(m):
        area += ax[k] * ay[(k + 1) % m] - ax[(k + 1) % m] * ay[k]
    return abs(0.5 * area)


@numba.njit(cache=True)
def _rect_pixel(u: float, v: float, hu: float, hv: float, corners_x: np.ndarray,
                corners_y: np.ndarray, x0: float, y0: float) -> float:
    """Coverage of a unit pixel by a rectangle; (u, v) = pixel centre in the rectangle frame."""
    if abs(u) <= hu - HALF_DIAG and abs(v) <= hv - HALF_DIAG:
        return 1.0
    if abs(u) >= hu + HALF_DIAG or abs(v) >= hv + HALF_DIAG:
        return 0.0
    return _clip_area(corners_x, corners_y, 4, x0, y0)


@numba.njit(cache=True)
def _cross_window(out: np.ndarray, i0: int, j0: int, cx: float, cy: float, ang: float,
                  half_len: float, half_wid: float) -> None:
    """Write the cross's coverage into ``out`` (a window whose pixel [0, 0] is (i0, j0))."""
    c = math.cos(ang)
    s = math.sin(ang)
    # corners of bar A (along (c, s)), bar B (along (-s, c)) and their common square
    sgn_u = np.array([1.0, -1.0, -1.0, 1.0])
    sgn_v = np.array([1.0, 1.0, -1.0, -1.0])
    ax = np.empty(4)
    ay = np.empty(4)
    bx = np.empty(4)
    by = np.empty(4)
    qx = np.empty(4)
    qy = np.empty(4)
    for k in range(4):
        ua, va = sgn_u[k] * half_len, sgn_v[k] * half_wid
        ax[k] = cx + ua * c - va * s
        ay[k] = cy + ua * s + va * c
        ub, vb = sgn_u[k] * half_wid, sgn_v[k] * half_len
        bx[k] = cx + ub * c - vb * s
        by[k] = cy + ub * s + vb * c
        uq, vq = sgn_u[k] * half_wid, sgn_v[k] * half_wid
        qx[k] = cx + uq * c - vq * s
        qy[k] = cy + uq * s + vq * c
    h, w = out.shape
    for a in range(h):
        y = i0 + a
        for b in range(w):
            x = j0 + b
            dx = x - cx
            dy = y - cy
            u = dx * c + dy * s
            v = -dx * s + dy * c
            va = _rect_pixel(u, v, half_len, half_wid, ax, ay, x - 0.5, y - 0.5)
            vb = _rect_pixel(u, v, half_wid, half_len, bx, by, x - 0.5, y - 0.5)
            if va > 0.0 and vb > 0.0:
                vq = _rect_pixel(u, v, half_wid, half_wid, qx, qy, x - 0.5, y - 0.5)
            else:
                vq = 0.0
            out[a, b] = min(max(va + vb - vq, 0.0), 1.0)


def _window(center: tuple[float, float], radius: float, shape: tuple[int, int]):
    """Clip the square of half-size ``radius`` around ``center`` to the frame; None if empty."""
    h, w = shape
    j0 = max(int(math.floor(center[0] - radius)), 0)
    j1 = min(int(math.ceil(center[0] + radius)) + 1, w)
    i0 = max(int(math.floor(center[1] - radius)), 0)
    i1 = min(int(math.ceil(center[1] + radius)) + 1, h)
    if i0 >= i1 or j0 >= j1:
        return None
    return i0, i1, j0, j1
