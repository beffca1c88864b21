"""Rest-to-rest platform moves: a CasADi planner (minimum time, minimum jerk) and baselines.

Where the moves live. For the paper's square stage the joints are linear in
z = (x, y, c) with c(φ) = h(cos φ + sin φ − 1)/2:  q = M z,  M rows (1,0,1), (0,1,1),
(−1,0,1), (0,−1,1). Every move here follows the straight line in joint space,
q(t) = q0 + s(t)(q1 − q0), with one scalar time law s: [0, T] → [0, 1]. Both ends satisfy the
closure U + W = V + X and the closure is linear in q, so it holds on the whole move by
construction (the rounding of one multiply-add, ~1e-19 m). The pose follows from z by the exact
inverse of c(φ). With purely kinematic limits that are equal for all joints (the default) the
straight line is also time-optimal: its limiting joint is the one with the largest ``|Δqᵢ|``, and no
path can move that joint faster than its own one-dimensional bound (the ruckig
phase-synchronised duration). With unequal per-joint limits, different joints may bind
velocity, acceleration and jerk; the line is then optimal only among straight-line moves
(ruckig falls back to time synchronisation there, which breaks the closure by up to ~0.1 mm).

The planner (:class:`TrajectoryPlanner`) discretises s on a fixed grid of ``n_intervals`` equal
segments of normalised time τ = t/T with piecewise-constant jerk, in scaled variables
s' = T ṡ, s'' = T² s̈, s''' = T³ s⃛, so that the dynamics of the grid do not depend on T.
The limits then read ``|s'|`` ≤ κ_v T, ``|s''|`` ≤ κ_a T², ``|s'''|`` ≤ κ_j T³ and, with a
dynamic model, ``|uᵢ|`` T² ≤ ūᵢ T². T² and T³ are replaced by their tangents at a guess T_k,
which lie below them (T³ − 3T_k²T + 2T_k³ = (T − T_k)²(T + 2T_k) ≥ 0), so every iterate is
feasible for the true limits. The resulting LP (minimum time) or QP (minimum jerk at fixed T) is
a CasADi ``qpsol`` built once with parameters for the move, the limits and T_k; ``plan`` updates
T_k until it is stationary (a Newton iteration on T), each solve given the previous iterate as
initial guess. The first T_k is the exact 1-D bound of the line times a fixed grid ratio, so one
or two LPs suffice (the loss from the tangents is ≈ ((T − T_k)/T)²/2). Nothing carries over from
one ``plan`` call to the next: the same move always gives the same trajectory, whatever was
planned before (a closed-loop run must not depend on the runs before it).

Modules: :mod:`.limits` (kinematic limits, the nominal friction and force budget),
:mod:`.laws` (time laws), :mod:`.trajectory` (the line geometry, :class:`Trajectory` and its
feed-forward), :mod:`.baselines` (quintics and bounds) and :mod:`.planner` (the only module
that imports CasADi; :class:`TrajectoryPlanner` loads it on first use, so the baselines do not).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..._lazy import lazy_getattr
from .baselines import fastest_quintic, kinematic_bound, min_time_1d, quintic_trajectory
from .limits import KinematicLimits, nominal_friction, usable_force
from .trajectory import JOINT_MAP, Trajectory, TrajectoryArrays

if TYPE_CHECKING:  # loaded lazily below: importing it imports CasADi
    from .planner import TrajectoryPlanner

__getattr__ = lazy_getattr(__name__, {"TrajectoryPlanner": "planner"})

__all__ = ["JOINT_MAP", "KinematicLimits", "Trajectory", "TrajectoryArrays", "TrajectoryPlanner",
           "fastest_quintic", "kinematic_bound", "min_time_1d", "nominal_friction",
           "quintic_trajectory", "usable_force"]
