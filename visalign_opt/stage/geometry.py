"""PPR limb geometry: the paper's 4PPR square, general limbs and perturbed "true" geometries.

A PPR limb i is described by (DESIGN §5):

* ``base`` b_i — a point on the active (actuated prismatic) axis, base frame [m], shape (2,);
* ``axis`` a_i — the unit direction of the active axis, base frame, shape (2,);
* ``attach`` r_i — where the limb's revolute joint meets the platform, platform frame [m].

The passive prismatic joint is perpendicular to ``axis``, so the active coordinate is the
projection of the attachment point onto the axis:
``q_i = a_i · (t + R(phi) r_i - b_i) - q0_i``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import as_array, integer, positive
from ..exceptions import InputError, StageGeometryError
from ..pose import rotation

JOINT_NAMES: tuple[str, ...] = ("U", "V", "W", "X")


@dataclass(frozen=True)
class Limb:
    """One PPR limb: active-axis base point, unit axis and platform attachment point.

    Attributes:
        base: point on the active axis in the base frame [m], shape (2,).
        axis: unit direction of the active axis in the base frame, shape (2,).
        attach: revolute-joint position in the platform frame [m], shape (2,).
        name: joint name used in reports (``"U"`` ...).
    """

    base: np.ndarray
    axis: np.ndarray
    attach: np.ndarray
    name: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise InputError(f"limb name must be a string, got {self.name!r}", name="name")
        base = as_array(self.base, f"limb {self.name} base", (2,))
        axis = as_array(self.axis, f"limb {self.name} axis", (2,))
        attach = as_array(self.attach, f"limb {self.name} attach", (2,))
        norm = float(np.hypot(*axis))
        if abs(norm - 1.0) > 1e-9:
            raise StageGeometryError(f"limb {self.name} axis must be a unit vector, |a| = {norm}")
        for attr, arr in (("base", base), ("axis", axis), ("attach", attach)):
            arr.setflags(write=False)
            object.__setattr__(self, attr, arr)


def paper_limbs(h: float = 0.15) -> tuple[Limb, ...]:
    """The four limbs of the paper's 4PPR stage (Kwon & Park 2005, Figs. 5-6), side ``h`` [m].

    Base points P, Q, R, S and platform corners A, B, C, D at (±h/2, ±h/2); joints
    U = x_B - x_Q, V = y_C - y_R, W = x_S - x_D, X = y_P - y_A.
    """
    try:
        h = positive(h, "h")
    except ValueError:
        raise InputError(f"h must be finite and > 0 [m], got {h!r}", name="h") from None
    a = h / 2.0
    p, q, r, s = (-a, -a), (a, -a), (a, a), (-a, a)  # base points P Q R S
    corner_a, corner_b, corner_c, corner_d = p, q, r, s  # platform corners A B C D at home
    return (
        Limb(np.array(q), np.array([1.0, 0.0]), np.array(corner_b), "U"),
        Limb(np.array(r), np.array([0.0, 1.0]), np.array(corner_c), "V"),
        Limb(np.array(s), np.array([-1.0, 0.0]), np.array(corner_d), "W"),
        Limb(np.array(p), np.array([0.0, -1.0]), np.array(corner_a), "X"),
    )


def perturb_limbs(
    limbs: tuple[Limb, ...],
    *,
    base_offsets: object = None,
    axis_offsets: object = None,
    h_scale: float = 1.0,
    axis_tilt: object = None,
    attach_offsets: object = None,
) -> tuple[Limb, ...]:
    """Return limbs with geometric errors applied (for a simulator's "true" stage).

    Args:
        limbs: nominal limbs.
        base_offsets: base-point offsets in the base frame [m], shape (L, 2).
        axis_offsets: base-point offsets along each limb's own active axis [m], shape (L,)
            (an encoder-zero error: the joint reads ``q_nominal - offset``).
        h_scale: scale of all base and attachment points (1.003 = stage 0.3 % larger).
        axis_tilt: rotation of each active axis [rad], shape (L,).
        attach_offsets: attachment-point offsets in the platform frame [m], shape (L, 2).
    """
    if not isinstance(limbs, list | tuple) or not limbs or not all(
            isinstance(b, Limb) for b in limbs):
        raise StageGeometryError(f"limbs must be a non-empty sequence of Limb, got {limbs!r}")
    n = len(limbs)
    base_off = np.zeros((n, 2)) if base_offsets is None else as_array(
        base_offsets, "base_offsets", (n, 2))
    along = np.zeros(n) if axis_offsets is None else as_array(axis_offsets, "axis_offsets", (n,))
    tilt = np.zeros(n) if axis_tilt is None else as_array(axis_tilt, "axis_tilt", (n,))
    att_off = np.zeros((n, 2)) if attach_offsets is None else as_array(
        attach_offsets, "attach_offsets", (n, 2))
    try:
        h_scale = positive(h_scale, "h_scale")
    except ValueError as err:
        raise StageGeometryError(str(err)) from None
    out = []
    for i, limb in enumerate(limbs):
        axis = rotation(float(tilt[i])) @ limb.axis
        base = h_scale * limb.base + base_off[i] + along[i] * limb.axis
        attach = h_scale * limb.attach + att_off[i]
        out.append(Limb(base, axis, attach, limb.name))
    return tuple(out)


def grubler_mobility(n_links: int, n_joints: int, joint_freedoms: int, *, dim: int = 3,
                     passive: int = 0) -> int:
    """Grübler-Kutzbach mobility F = λ(n − j − 1) + Σfᵢ − f_p (paper eq. 6).

    Args:
        n_links: number of links including the fixed base and the platform.
        n_joints: number of joints.
        joint_freedoms: Σfᵢ, the relative freedoms of all joints.
        dim: λ, 3 for planar mechanisms.
        passive: f_p, passive (idle) freedoms.
    """
    n_links = integer(n_links, "n_links", minimum=0)
    n_joints = integer(n_joints, "n_joints", minimum=0)
    joint_freedoms = integer(joint_freedoms, "joint_freedoms", minimum=0)
    dim = integer(dim, "dim", minimum=1)
    passive = integer(passive, "passive", minimum=0)
    return dim * (n_links - n_joints - 1) + joint_freedoms - passive
