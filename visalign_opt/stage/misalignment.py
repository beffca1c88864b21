"""Mask-to-panel misalignment from mark centres: the paper's eqs. 1-5 and an exact rigid fit.

Marks are (N, 2) arrays of (x, y) [m] in the stage frame; row i of ``panel_marks`` (crosses,
C_i) pairs with row i of ``mask_marks`` (rings, L_i).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._validate import as_array
from ..exceptions import MisalignmentError
from ..pose import Pose2D, rotation, wrap_angle

#: marks closer together than this [m] cannot define a rotation
MIN_MARK_SPREAD = 1e-6


def _mark_pairs(panel_marks: object, mask_marks: object, *,
                exactly: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    panel = as_array(panel_marks, "panel_marks", (exactly, 2))
    mask = as_array(mask_marks, "mask_marks", (exactly, 2))
    if panel.shape != mask.shape:
        raise MisalignmentError(
            f"panel_marks and mask_marks must pair up, got shapes {panel.shape} and {mask.shape}")
    if panel.shape[0] < 2:
        raise MisalignmentError(f"need at least 2 mark pairs, got {panel.shape[0]}")
    for name, arr in (("panel_marks", panel), ("mask_marks", mask)):
        spread = float(np.max(np.hypot(*(arr - arr.mean(axis=0)).T)))  # hypot: no overflow
        if spread < MIN_MARK_SPREAD:
            raise MisalignmentError(
                f"{name} are coincident (spread {spread:.3g} m): rotation is undefined")
    return panel, mask


def misalignment_paper(panel_marks: object, mask_marks: object) -> Pose2D:
    """The paper's misalignment (eqs. 1-5) from exactly two mark pairs.

    Δx, Δy = mean(C) − mean(L); Δφ = atan2(C2 − C1) − atan2(L2 − L1), wrapped to [−π, π).
    It is exact only if the platform rotates about the marks' midpoint.
    """
    panel, mask = _mark_pairs(panel_marks, mask_marks, exactly=2)
    d = panel.mean(axis=0) - mask.mean(axis=0)
    dc, dl = panel[1] - panel[0], mask[1] - mask[0]
    dphi = math.atan2(dc[1], dc[0]) - math.atan2(dl[1], dl[0])
    return Pose2D(float(d[0]), float(d[1]), wrap_angle(dphi))


class MisalignmentFit(NamedTuple):
    """A rigid correction with its fit quality.

    Attributes:
        pose: the correction (Δx, Δy, Δφ) about the rotation centre.
        rms: RMS distance between the moved mask marks and the panel marks [m] (0 for a
            rigid pair; more means the marks are not rigidly related: scale, detection error).
    """

    pose: Pose2D
    rms: float


def _fit(panel_marks: object, mask_marks: object, center: object
         ) -> tuple[Pose2D, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    panel, mask = _mark_pairs(panel_marks, mask_marks)
    c = as_array(center, "center", (2,))
    lc, cc = mask - mask.mean(axis=0), panel - panel.mean(axis=0)
    # the angle does not depend on the scale: normalise so that the products cannot overflow
    lc, cc = lc / np.max(np.abs(lc)), cc / np.max(np.abs(cc))
    phi = math.atan2(float(np.sum(lc[:, 0] * cc[:, 1] - lc[:, 1] * cc[:, 0])),
                     float(np.sum(lc[:, 0] * cc[:, 0] + lc[:, 1] * cc[:, 1])))
    rot = rotation(phi)
    t = panel.mean(axis=0) - c - rot @ (mask.mean(axis=0) - c)
    moved = (mask - c) @ rot.T + c + t
    return Pose2D(float(t[0]), float(t[1]), phi), moved, panel, mask, c


def misalignment(panel_marks: object, mask_marks: object, *,
                 center: object = (0.0, 0.0)) -> Pose2D:
    """Exact rigid correction that brings the mask marks onto the panel marks.

    Finds (x, y, φ) minimising ``Σ |R(φ)(Lᵢ − c) + c + (x, y) − Cᵢ|²`` (2-D Procrustes), i.e. the
    platform move about its real rotation centre ``c`` [m], from two or more mark pairs.

    Args:
        panel_marks: panel (cross) mark centres Cᵢ [m], shape (N, 2), N ≥ 2.
        mask_marks: mask (ring) mark centres Lᵢ [m], shape (N, 2).
        center: the platform's rotation centre c in the stage frame [m], shape (2,).

    Raises:
        MisalignmentError: fewer than two pairs, mismatched shapes, coincident marks.
    """
    return _fit(panel_marks, mask_marks, center)[0]


def misalignment_fit(panel_marks: object, mask_marks: object, *,
                     center: object = (0.0, 0.0)) -> MisalignmentFit:
    """:func:`misalignment` with its RMS fit residual [m] (arguments and errors the same)."""
    pose, moved, panel, _, _ = _fit(panel_marks, mask_marks, center)
    dist = np.hypot(*(moved - panel).T)  # per pair [m]; hypot does not overflow
    peak = float(np.max(dist))
    rms = peak * float(np.sqrt(np.mean((dist / peak) ** 2))) if peak > 0 else 0.0
    return MisalignmentFit(pose, rms)


__all__ = ["MIN_MARK_SPREAD", "MisalignmentFit", "misalignment", "misalignment_fit",
           "misalignment_paper"]
