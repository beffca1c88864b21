"""Known-answer and random allocation problems, and an independent dense reference solver."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import quadprog

from visalign_opt.pose import Pose2D

STROKE = 3e-3  # the paper stage's default stroke [m]
TARGET = Pose2D(0.75e-3, 0.025e-3, math.radians(-0.5))  # DESIGN §7's example move


@dataclass(frozen=True)
class Instance:
    """One allocation request: the allocator options and the per-step data."""

    kwargs: dict
    pose: Pose2D
    wrench: np.ndarray
    internal_target: float
    q: np.ndarray | None
    qd: np.ndarray | None


def random_instances(rng: np.random.Generator, count: int) -> list[Instance]:
    """Random requests mixing free, force-saturated, stroke-limited and 3-axis cases."""
    out = []
    for k in range(count):
        kind = k % 4
        pose = Pose2D(*rng.uniform([-2e-3, -2e-3, -0.01], [2e-3, 2e-3, 0.01]))
        scale = (20.0, 600.0, 100.0, 60.0)[kind]  # [N]: kind 1 saturates the ±200 N bounds
        wrench = rng.normal(size=3) * np.array([scale, scale, scale * 0.05])
        kwargs: dict = {"smoothness": float(rng.choice([0.0, 1e-4, 1e-2]))}
        q = qd = None
        if kind == 2:  # near a stop, moving towards it: the stroke rows bind
            q = rng.uniform(-1e-3, 1e-3, 4)
            i = int(rng.integers(4))
            side = rng.choice([-1.0, 1.0])
            q[i] = side * rng.uniform(STROKE - 80e-6, STROKE - 20e-6)
            qd = rng.normal(size=4) * 1e-3
            qd[i] = side * rng.uniform(0.0, 0.02)
            wrench = wrench + side * 200.0 * np.eye(3)[i % 2]
        if kind == 3:
            kwargs["failed"] = (int(rng.integers(4)),)
        if rng.random() < 0.3:
            kwargs["reserve"] = float(rng.uniform(0, 150))
        out.append(Instance(kwargs, pose, wrench, float(rng.normal() * 5), q, qd))
    return out


def solve_reference(problem) -> np.ndarray:
    """Solve an AllocationProblem with quadprog directly (Goldfarb–Idnani, dense)."""
    H, c = problem.objective
    lb, ub = problem.lb, problem.ub
    G, lo, hi = problem.rows
    eq = lb == ub
    cols, rhs = [np.eye(4)[eq].T], [lb[eq]]
    free = ~eq
    cols += [np.eye(4)[free].T, -np.eye(4)[free].T]
    rhs += [lb[free], -ub[free]]
    keep_lo, keep_hi = lo > -1e19, hi < 1e19
    cols += [G[keep_lo].T, -G[keep_hi].T]
    rhs += [lo[keep_lo], -hi[keep_hi]]
    C = np.hstack(cols)
    b = np.concatenate(rhs)
    return quadprog.solve_qp(H, -c, C, b, int(eq.sum()))[0]


def objective_value(problem, u: np.ndarray) -> float:
    """½ uᵀ H u + cᵀ u of a problem."""
    H, c = problem.objective
    return float(0.5 * u @ H @ u + c @ u)
