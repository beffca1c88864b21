"""Position and velocity kinematics of PPR parallel stages (the paper's 4PPR and general).

Joint order is (U, V, W, X); poses are :class:`~visalign_opt.pose.Pose2D` or arrays
(x [m], y [m], phi [rad]) of shape (3,) or (N, 3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, overload

import numpy as np

from .._validate import as_array, as_instance, flag, positive
from ..exceptions import (
    InputError,
    KinematicsError,
    ParameterError,
    StageGeometryError,
    StrokeError,
)
from ..pose import Pose2D
from .geometry import JOINT_NAMES, Limb, grubler_mobility, paper_limbs, perturb_limbs

_SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class ForwardResult:
    """Least-squares forward kinematics with its evidence.

    Attributes:
        pose: the best-fit platform pose.
        residual: q − inverse(pose) [m], shape (L,); zero for consistent readings.
        closure: signed distance of q from consistent readings along the internal
            mode n [m] (paper geometry: (U + W − V − X)/2).
        iterations: Gauss–Newton iterations (0 for the closed form).
    """

    pose: Pose2D
    residual: np.ndarray
    closure: float
    iterations: int


def _pose_array(pose: object) -> np.ndarray:
    """Return a pose as array (3,) or (N, 3): a Pose2D, an array, or a sequence of Pose2D."""
    if isinstance(pose, Pose2D):
        return np.array([pose.x, pose.y, pose.phi])
    if isinstance(pose, list | tuple) and pose and all(isinstance(p, Pose2D) for p in pose):
        return np.array([(p.x, p.y, p.phi) for p in pose])
    if isinstance(pose, np.ndarray):
        ndim = pose.ndim
    else:  # a (nested) sequence: one pose unless its first entry is itself a sequence
        first = pose[0] if isinstance(pose, list | tuple) and pose else None
        ndim = 2 if isinstance(first, list | tuple | np.ndarray) else 1
    if ndim == 1:
        return as_array(pose, "pose", (3,))
    return as_array(pose, "poses", (None, 3), allow_empty=True)  # no poses: no joints


class Stage:
    """A planar PPR parallel stage with ``L`` ≥ 3 limbs (the paper's has four).

    Args:
        limbs: the limb geometry.
        stroke: symmetric active-joint stroke limit ``|qᵢ|`` ≤ stroke [m].
        q0: joint offsets [m], shape (L,); default makes q = 0 at the home pose. A perturbed
            "true" stage keeps its nominal stage's q0 (the encoders were zeroed by the
            nominal model), so base errors along an axis show up as joint errors.
        paper_h: set for the paper's exact square geometry; enables closed-form FK.
    """

    def __init__(self, limbs: tuple[Limb, ...] | list[Limb], stroke: float = 3e-3, *,
                 q0: object = None, paper_h: float | None = None) -> None:
        if not isinstance(limbs, list | tuple) or not all(isinstance(b, Limb) for b in limbs):
            raise StageGeometryError(f"limbs must be a sequence of Limb, got {limbs!r}")
        limbs = tuple(limbs)
        if len(limbs) < 3:
            raise StageGeometryError(f"a planar stage needs at least 3 limbs, got {len(limbs)}")
        if not _positive_real(stroke):
            raise StageGeometryError(f"stroke must be finite and > 0 [m], got {stroke!r}")
        if paper_h is not None and not _positive_real(paper_h):
            raise StageGeometryError(f"paper_h must be None or finite and > 0 [m], got "
                                     f"{paper_h!r}")
        self.limbs = limbs
        self.stroke = float(stroke)
        self.paper_h = None if paper_h is None else float(paper_h)
        self.names = tuple(limb.name or f"q{i}" for i, limb in enumerate(limbs))
        self._axes = np.array([limb.axis for limb in limbs])  # (L, 2)
        att = np.array([limb.attach for limb in limbs])
        base = np.array([limb.base for limb in limbs])
        # a·R(phi)r = cos(phi) α + sin(phi) β with α = a·r, β = a_y r_x − a_x r_y
        self._alpha = np.einsum("ij,ij->i", self._axes, att)
        self._beta = self._axes[:, 1] * att[:, 0] - self._axes[:, 0] * att[:, 1]
        ab = np.einsum("ij,ij->i", self._axes, base)
        home_q0 = self._alpha - ab
        self.q0 = home_q0 if q0 is None else as_array(q0, "q0", (len(limbs),)).copy()
        self._k = ab + self.q0  # q = A t + c α + s β − k
        self._ik_matrix = np.column_stack((self._axes, self._alpha, self._beta))  # (L, 4)
        if np.linalg.matrix_rank(self.jacobian(Pose2D())) < 3:
            raise StageGeometryError("stage Jacobian is rank deficient at home (singular)")

    # -- construction ------------------------------------------------------------------
    def perturbed(self, *, base_offsets: object = None, axis_offsets: object = None,
                  h_scale: float = 1.0, axis_tilt: object = None,
                  attach_offsets: object = None) -> Stage:
        """Return a "true" stage with geometric errors, keeping this stage's q0 and stroke.

        See :func:`~visalign_opt.stage.geometry.perturb_limbs` for the arguments.
        """
        limbs = perturb_limbs(self.limbs, base_offsets=base_offsets, axis_offsets=axis_offsets,
                              h_scale=h_scale, axis_tilt=axis_tilt, attach_offsets=attach_offsets)
        return Stage(limbs, self.stroke, q0=self.q0)

    @property
    def ik_coefficients(self) -> np.ndarray:
        """Rows (a_x, a_y, α, β, k) per limb, shape (L, 5): q = A t + cos φ α + sin φ β − k."""
        return np.column_stack((self._ik_matrix, self._k))

    @property
    def n_limbs(self) -> int:
        """Number of actuated limbs L."""
        return len(self.limbs)

    @property
    def mobility(self) -> int:
        """Grübler mobility: links 2L + 2 (base, platform), joints 3L of one freedom each."""
        n = self.n_limbs
        return grubler_mobility(2 * n + 2, 3 * n, 3 * n)

    @property
    def redundancy(self) -> int:
        """Degree of actuation redundancy, L − 3."""
        return self.n_limbs - 3

    # -- inverse kinematics ------------------------------------------------------------
    def inverse(self, pose: object, *, check: bool = True) -> np.ndarray:
        """Joint strokes [m] for a platform pose: shape (L,), or (N, L) for (N, 3) poses.

        Raises:
            StrokeError: a joint is beyond the stroke (unless ``check=False``).
        """
        if isinstance(pose, Pose2D):  # hot path: one small matmul
            q = self._ik_matrix @ np.array(
                (pose.x, pose.y, math.cos(pose.phi), math.sin(pose.phi))) - self._k
        else:
            p = _pose_array(pose)
            if p.ndim == 1:
                q = self._ik_matrix @ np.array((p[0], p[1], math.cos(p[2]), math.sin(p[2])))
                q -= self._k
            else:
                feats = np.empty((p.shape[0], 4))  # (x, y, cos φ, sin φ) per pose
                feats[:, :2] = p[:, :2]
                np.cos(p[:, 2], out=feats[:, 2])
                np.sin(p[:, 2], out=feats[:, 3])
                q = feats @ self._ik_matrix.T - self._k
        if check is not True and not flag(check, "check"):
            return q
        if q.size and (q.max() > self.stroke or q.min() < -self.stroke):
            self.check_stroke(q)
        return q

    def jacobian(self, pose: object) -> np.ndarray:
        """dq/dp: shape (L, 3) with rows [aᵢᵀ, aᵢᵀ R′(φ) rᵢ]; (N, L, 3) for (N, 3) poses."""
        if isinstance(pose, Pose2D):
            phi = pose.phi
        else:
            p = _pose_array(pose)
            if p.ndim == 2:
                jac = np.empty((p.shape[0], self.n_limbs, 3))
                jac[:, :, :2] = self._axes
                jac[:, :, 2] = (np.outer(np.cos(p[:, 2]), self._beta)
                                - np.outer(np.sin(p[:, 2]), self._alpha))
                return jac
            phi = p[2]
        jac = self._ik_matrix[:, :3].copy()
        jac[:, 2] = math.cos(phi) * self._beta - math.sin(phi) * self._alpha
        return jac

    def internal_mode(self, pose: object = None) -> np.ndarray:
        """Unit null vector n of Jᵀ (4,): forces u = s·n move nothing. Needs L = 4.

        Sign convention: n[0] > 0, which gives n = (1, −1, 1, −1)/2 for the paper's stage.
        """
        if self.n_limbs != 4:
            raise StageGeometryError(f"internal_mode needs 4 limbs, this stage has {self.n_limbs}")
        jac = self.jacobian(Pose2D() if pose is None else pose)
        if jac.ndim == 3:
            return np.array([self._null4(j) for j in jac])
        return self._null4(jac)

    @staticmethod
    def _null4(jac: np.ndarray) -> np.ndarray:
        """Unit null vector of a (4, 3) matrix's transpose, sign fixed (first non-zero > 0)."""
        n = signed_minors(jac)
        norm = math.sqrt(float(n @ n))
        if norm < 1e-15:
            raise StageGeometryError("Jacobian is singular: internal mode is not unique")
        n /= norm
        lead = n[np.flatnonzero(np.abs(n) > 1e-12)[0]]
        return n if lead > 0 else -n

    # -- strokes -----------------------------------------------------------------------
    def _joints(self, q: object) -> np.ndarray:
        """Joint values [m] as a finite array of shape (L,) or (N, L), else InputError."""
        ndim = q.ndim if isinstance(q, np.ndarray) else (
            2 if isinstance(q, list | tuple) and q and isinstance(q[0], list | tuple | np.ndarray)
            else 1)
        if ndim == 1:
            return as_array(q, "q", (self.n_limbs,))
        return as_array(q, "q", (None, self.n_limbs), allow_empty=True)

    def stroke_excess(self, q: object, limit: float | None = None) -> np.ndarray:
        """How far each joint is beyond ±``limit`` [m] (0 inside), same shape as ``q``.

        Args:
            q: joint values [m], shape (L,) or (N, L); finite.
            limit: the usable stroke [m]; default the full ``stroke``.

        Raises:
            InputError: ``q`` of the wrong shape, not real or not finite.
        """
        bound = self.stroke if limit is None else positive(limit, "limit")
        return np.maximum(np.abs(self._joints(q)) - bound, 0.0)

    def check_stroke(self, q: object, limit: float | None = None) -> None:
        """Raise :class:`StrokeError` naming the joints beyond the stroke and by how much.

        Args:
            q: joint values [m], shape (L,) or (N, L).
            limit: the usable stroke [m] (a controller's, inside its braking margin);
                default the full ``stroke``.

        Raises:
            StrokeError: a joint is beyond ±``limit``.
            InputError: ``q`` of the wrong shape (L,) or (N, L), not real or not finite.
        """
        qa = self._joints(q)
        bound = self.stroke if limit is None else positive(limit, "limit")
        excess = self.stroke_excess(qa, bound)
        if not np.any(excess > 0):
            return
        worst = excess if qa.ndim == 1 else excess.max(axis=0)
        out = tuple(i for i in range(self.n_limbs) if worst[i] > 0)
        joints = tuple(self.names[i] for i in out)
        amounts = tuple(float(worst[i]) for i in out)
        desc = ", ".join(f"{j} by {a * 1e6:.1f} µm" for j, a in zip(joints, amounts, strict=True))
        what = "stroke" if limit is None else "usable stroke"
        raise StrokeError(
            f"pose is beyond the ±{bound * 1e3:g} mm {what}: {desc}",
            joints=joints, q=qa, excess=amounts, limit=bound)

    # -- forward kinematics ------------------------------------------------------------
    @overload
    def forward(self, q: object, *, return_report: Literal[False] = False,
                max_inconsistency: float | None = None) -> Pose2D: ...

    @overload
    def forward(self, q: object, *, return_report: Literal[True],
                max_inconsistency: float | None = None) -> ForwardResult: ...

    def forward(self, q: object, *, return_report: bool = False,
                max_inconsistency: float | None = None) -> Pose2D | ForwardResult:
        """Platform pose from all joint readings (least squares when they disagree).

        Closed form for the paper's geometry (exact LS: Δx = (U−W)/2, Δy = (V−X)/2,
        c = mean(q), φ = asin((1 + 2c/h)/√2) − π/4); Gauss–Newton otherwise.

        Args:
            q: joint readings [m], shape (L,).
            return_report: return a :class:`ForwardResult` with residual and closure.
            max_inconsistency: if set, raise :class:`KinematicsError` when the readings'
                closure ``|closure|`` exceeds it [m] (finite, >= 0).

        Raises:
            InputError: ``q`` not a finite array of shape (L,).
            ParameterError: ``max_inconsistency`` not None and not a finite number >= 0.
            KinematicsError: the readings imply no pose, or are inconsistent beyond
                ``max_inconsistency``.
        """
        qa = as_array(q, "q", (self.n_limbs,))
        if max_inconsistency is not None:
            max_inconsistency = positive(max_inconsistency, "max_inconsistency", allow_zero=True)
        if self.paper_h is not None:
            pose, iters = self._forward_paper(qa), 0
        else:
            pose, iters = self._gauss_newton(qa, np.arange(self.n_limbs))
        if return_report is not False:
            return_report = flag(return_report, "return_report")
        if not return_report and max_inconsistency is None:
            return pose
        residual = qa - self.inverse(pose, check=False)
        closure = float(self.internal_mode(pose) @ residual) if self.n_limbs == 4 else float(
            np.linalg.norm(residual))
        if max_inconsistency is not None and abs(closure) > max_inconsistency:
            raise KinematicsError(
                f"joint readings are inconsistent: closure {closure * 1e6:.3f} µm exceeds "
                f"{max_inconsistency * 1e6:.3f} µm (slipped encoder or wrong geometry?)")
        return ForwardResult(pose, residual, closure, iters) if return_report else pose

    def forward_3axis(self, q_uvw: object) -> Pose2D:
        """Platform pose from U, V, W only (the paper's experiment, X inactive).

        Paper geometry: c = (U + W)/2, Δx = (U − W)/2, Δy = V − c.
        """
        qa = as_array(q_uvw, "q_uvw", (3,))
        if self.paper_h is not None:
            u, v, w = qa
            c = 0.5 * (u + w)
            return Pose2D(0.5 * (u - w), v - c, self._phi_from_c(c))
        pose, _ = self._gauss_newton(qa, np.arange(3))
        return pose

    def closure_residual(self, q: object) -> float:
        """Signed inconsistency of joint readings [m] along n (paper: (U + W − V − X)/2)."""
        return self.forward(q, return_report=True).closure

    def _phi_from_c(self, c: float) -> float:
        assert self.paper_h is not None
        arg = (1.0 + 2.0 * c / self.paper_h) / _SQRT2
        if not -1.0 <= arg <= 1.0:
            raise KinematicsError(f"joint readings imply no real rotation (c = {c} m)")
        return math.asin(arg) - math.pi / 4.0

    def _forward_paper(self, q: np.ndarray) -> Pose2D:
        u, v, w, x = q
        return Pose2D(0.5 * (u - w), 0.5 * (v - x), self._phi_from_c(0.25 * (u + v + w + x)))

    def _gauss_newton(self, q: np.ndarray, rows: np.ndarray, *, tol: float = 1e-14,
                      max_iter: int = 30) -> tuple[Pose2D, int]:
        """Least-squares pose from the joints ``rows`` of ``q``; stops when ``|Δp|`` < tol."""
        p = np.zeros(3)
        for it in range(1, max_iter + 1):
            r = q - self.inverse(p, check=False)[rows]
            dp = np.linalg.lstsq(self.jacobian(p)[rows], r, rcond=None)[0]
            p = p + dp
            if np.max(np.abs(dp)) < tol:
                return Pose2D(*p), it
        raise KinematicsError(f"forward kinematics did not converge in {max_iter} steps "
                              f"(last step {dp}); is the pose near a singularity?")


_MINORS = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])
_MINOR_SIGNS = np.array([1.0, -1.0, 1.0, -1.0])


def signed_minors(jac: np.ndarray) -> np.ndarray:
    """Signed 3x3 minors of a (4, 3) matrix: an unnormalised null vector of its transpose."""
    return _MINOR_SIGNS * np.linalg.det(jac[_MINORS])


def paper_stage(h: float = 0.15, stroke: float = 3e-3) -> Stage:
    """The paper's 4PPR stage: base and platform squares of side ``h`` [m], ±``stroke`` [m]."""
    if not _positive_real(h):
        raise InputError(f"h must be finite and > 0 [m], got {h!r}", name="h")
    return Stage(paper_limbs(float(h)), stroke, paper_h=float(h))


def _positive_real(value: object) -> bool:
    """True for a finite real number > 0 (Python or numpy), False for bools and the rest."""
    try:
        return positive(value, "value") > 0
    except ParameterError:
        return False


def as_stage(value: object, name: str = "stage", *, limbs: int | None = None) -> Stage:
    """A :class:`~visalign_opt.stage.Stage` (with ``limbs`` limbs when given), else raise."""
    st = as_instance(value, Stage, name)
    if limbs is not None and st.n_limbs != limbs:
        raise ParameterError(f"{name} must have {limbs} limbs, got {st.n_limbs}", name=name,
                             value=value)
    return st


__all__ = ["as_stage", "ForwardResult", "JOINT_NAMES", "Stage", "paper_stage"]
