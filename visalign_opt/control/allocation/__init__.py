"""The per-step redundant-actuation QP: four motor forces for a three-DOF platform wrench.

Each control period the allocator solves (DESIGN §6)::

    min_u   ‖Jᵀu − w*‖²_W  +  ρ (nᵀu − f*)²  +  ε ‖u − u_prev‖²
    s.t.    lb ≤ u ≤ ub                          force limits (failed actuator: [0, 0])
            v_lo ≤ q̇ + dt·A u ≤ v_hi              stroke (braking distance + discrete CBF)
                                                 and optional joint-velocity limits

with J the (4, 3) Jacobian dq/dp, n the unit null vector of Jᵀ (the internal-force mode),
w* the desired platform wrench [N, N, N·m] and f* the commanded internal force [N]
(0 minimises it, > 0 is a backlash-removing preload). A = J M⁻¹ Jᵀ maps motor forces to
joint accelerations through the rigid task-space inertia M = M_p + Jᵀ diag(m) J. Written as
½uᵀHu + cᵀu (:class:`Objective`) with two-sided rows (:class:`Constraint`).

Scaling (DESIGN §6 measured facts): W weights wrench component k by 1/‖J[:, k]‖² at the
current pose, so that JWJᵀ is (for the paper's orthogonal columns exactly) the projector onto
range(J): the Hessian is well conditioned and, for the paper's stage, constant (the solver
then refactors nothing between steps); stroke rows are divided by their norms so they are in
newtons. H is refreshed when an entry moved by more than 1e-12 and the unit-norm stroke rows
when an entry moved by more than 1e-6 (the braking prediction is then off by at most
1e-6 relative, far below its neglect of friction), so the solver refactors rarely.

Weights: ρ = 0.01 by default (not DESIGN §6's ρ = 2 that makes the Hessian 2I): the internal
force is a secondary objective, so when a force bound binds, or an actuator has failed, the
wrench is tracked first. The Hessian's condition number is then ~100, harmless for the exact
active-set backends; OSQP runs at eps 1e-9.

Safety (DESIGN §6c): a solver's "optimal" is evidence only after it is checked. Each step's
data is checked before the solver is called (finite; no bound above its upper bound; every
row within reach of the force bounds), the answer is verified against the bounds and rows
(1 mN + 1e-6 relative), and every solver call is bounded (iteration and time limits, see
:mod:`.backends`). Without a verified answer the result has ``found=False``, a status naming
why and a safe command that respects the force bounds and accelerates no joint towards a
stop its row brakes it from (:class:`AllocationResult`); strict mode raises
:class:`~visalign_opt.exceptions.AllocationInfeasible` instead.

The QP is built once; each step overwrites preallocated arrays, updates a persistent solver
and warm-starts it. Modules: :mod:`.problem` (the typed data and result), :mod:`.allocator`
(:class:`RedundantAllocator`, :func:`allocate`), :mod:`.backends` (DAQP, OSQP, qpsolvers and
the registry behind :func:`make_backend`), :mod:`.active_set` (the compiled Goldfarb–Idnani
solver), :mod:`._kernels` (the compiled fill, check and verification kernels) and
:mod:`._safe_kernel` (the compiled safe command); inside the allocator, :mod:`._qpdata` (its
preallocated QP data) and :mod:`._recovery` (its path without a verified solution).
"""

from __future__ import annotations

from .allocator import RedundantAllocator, allocate
from .backends import BACKENDS, Backend, BackendError, QPBackend, make_backend
from .problem import STATUSES, AllocationProblem, AllocationResult, Constraint, Objective

__all__ = ["BACKENDS", "STATUSES", "AllocationProblem", "AllocationResult", "Backend",
           "BackendError", "Constraint", "Objective", "QPBackend", "RedundantAllocator",
           "allocate", "make_backend"]
