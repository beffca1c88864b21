"""The compiled stage maths (stage/_kernels.py) against Stage and plain numpy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from visalign_opt.control.allocation import RedundantAllocator
from visalign_opt.exceptions import KinematicsError
from visalign_opt.params import PlantParams
from visalign_opt.pose import Pose2D
from visalign_opt.stage import Stage, paper_stage, task_inertia
from visalign_opt.stage._kernels import (
    FK_OK,
    FK_OUT_OF_RANGE,
    jacobian_into,
    jacobian_phi,
    null_vector_into,
    paper_forward_into,
    task_inertia_into,
)

NOMINAL = paper_stage()
PERTURBED = NOMINAL.perturbed(
    base_offsets=[[50e-6, -20e-6], [0.0, 30e-6], [-10e-6, 0.0], [5e-6, 5e-6]],
    axis_offsets=[2e-6, 0.0, -3e-6, 1e-6], h_scale=1.002, axis_tilt=[1e-3, -2e-3, 0.5e-3, 0.0],
    attach_offsets=[[0.0, 40e-6], [-25e-6, 0.0], [0.0, 0.0], [10e-6, -10e-6]])
STAGES = {"nominal": NOMINAL, "perturbed": PERTURBED}


def poses(rng: np.random.Generator, count: int = 50) -> list[Pose2D]:
    """Seeded poses within ±2 mm, ±1° (some joints beyond the ±3 mm stroke)."""
    scale = np.array([2e-3, 2e-3, math.radians(1.0)])
    return [Pose2D(*rng.uniform(-1, 1, 3) * scale) for _ in range(count)]


def plain_task_inertia(jac: np.ndarray, params: PlantParams, masses: np.ndarray) -> np.ndarray:
    """diag(m_p, m_p, I) + Σᵢ mᵢ Jᵢᵀ Jᵢ, limb by limb."""
    out = np.diag([params.platform_mass, params.platform_mass, params.inertia])
    for row, m in zip(jac, masses, strict=True):
        out = out + m * np.outer(row, row)
    return out


@pytest.mark.parametrize("name", STAGES)
def test_jacobian_equals_stage(name, rng):
    """jacobian_into and jacobian_phi reproduce Stage.jacobian exactly from the coefficients."""
    stage = STAGES[name]
    coef = np.ascontiguousarray(stage.ik_coefficients)
    jac = np.empty((4, 3))
    for pose in poses(rng):
        c, s = math.cos(pose.phi), math.sin(pose.phi)
        jacobian_into(coef, c, s, jac)
        np.testing.assert_array_equal(jac, stage.jacobian(pose))
        assert [jacobian_phi(coef, i, c, s) for i in range(4)] == list(jac[:, 2])


@pytest.mark.parametrize("name", STAGES)
def test_null_vector_equals_internal_mode(name, rng):
    """null_vector_into gives Stage.internal_mode (unit, same sign) and Jᵀn = 0."""
    stage = STAGES[name]
    n = np.empty(4)
    for pose in poses(rng):
        jac = stage.jacobian(pose)
        norm = null_vector_into(jac, n)
        assert norm > 0
        np.testing.assert_allclose(n, stage.internal_mode(pose), rtol=0, atol=1e-12)
        assert np.linalg.norm(n) == pytest.approx(1.0, abs=1e-15)
        np.testing.assert_allclose(jac.T @ n, 0.0, atol=1e-15)


def test_null_vector_of_a_singular_jacobian_is_flagged():
    """A rank-2 Jacobian gives norm 0 and a zero vector, not NaN."""
    jac = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    n = np.full(4, np.nan)
    assert null_vector_into(jac, n) == 0.0
    np.testing.assert_array_equal(n, 0.0)


def test_paper_forward_equals_stage_forward(rng):
    """paper_forward_into equals Stage.forward on consistent and noisy (inconsistent) readings."""
    out = np.empty(3)
    for pose in poses(rng):
        for noise in (0.0, 1e-6):
            q = NOMINAL.inverse(pose, check=False) + noise * rng.normal(size=4)
            assert paper_forward_into(q, NOMINAL.paper_h, out) == FK_OK
            ref = NOMINAL.forward(q)
            assert (out[0], out[1]) == (ref.x, ref.y)
            assert out[2] == pytest.approx(ref.phi, abs=1e-15)
            if noise == 0.0:
                np.testing.assert_allclose(out, pose.as_array(), atol=1e-15)


@pytest.mark.parametrize("c", [0.04, -0.2, math.nan])
def test_paper_forward_flags_readings_out_of_range(c):
    """|(1 + 2c/h)/√2| > 1 (or NaN) sets the flag and leaves φ NaN; Stage.forward raises."""
    q = np.full(4, c)
    out = np.zeros(3)
    assert paper_forward_into(q, NOMINAL.paper_h, out) == FK_OUT_OF_RANGE
    assert math.isnan(out[2])
    if math.isfinite(c):
        with pytest.raises(KinematicsError):
            NOMINAL.forward(q)


def test_paper_forward_at_the_edge_of_the_range_is_ok():
    """At |arg| = 1 exactly (c = h(√2 − 1)/2 up to rounding) the kernel does not flag."""
    h = NOMINAL.paper_h
    c = h * (math.sqrt(2.0) - 1.0) / 2.0
    out = np.empty(3)
    for value in (np.nextafter(c, 0.0), c - 1e-12):
        assert paper_forward_into(np.full(4, value), h, out) == FK_OK
        assert out[2] == pytest.approx(math.pi / 4, abs=1e-5)


@pytest.mark.parametrize("name", STAGES)
def test_task_inertia_equals_plain_numpy(name, rng):
    """task_inertia_into and task_inertia give M_p + Jᵀ diag(m_c) J (symmetric)."""
    stage, params = STAGES[name], PlantParams(carriage_mass=2.5, platform_inertia=0.04)
    masses = np.full(4, params.carriage_mass)
    uneven = np.array([2.0, 2.5, 3.0, 3.5])
    out = np.empty((3, 3))
    batch = poses(rng, 20)
    many = task_inertia(stage, params, np.array([p.as_array() for p in batch]))
    assert many.shape == (20, 3, 3)
    for k, pose in enumerate(batch):
        jac = stage.jacobian(pose)
        expected = plain_task_inertia(jac, params, masses)
        task_inertia_into(jac, params.platform_mass, params.inertia, masses, out)
        tol = 1e-14 * np.abs(expected).max()  # [kg]: the small cross terms cancel
        np.testing.assert_allclose(out, expected, rtol=0, atol=tol)
        np.testing.assert_array_equal(out, out.T)
        np.testing.assert_allclose(task_inertia(stage, params, pose), expected, rtol=0, atol=tol)
        np.testing.assert_allclose(many[k], expected, rtol=0, atol=tol)
        task_inertia_into(jac, params.platform_mass, params.inertia, uneven, out)
        np.testing.assert_allclose(out, plain_task_inertia(jac, params, uneven), rtol=0,
                                   atol=tol)


def test_task_inertia_is_the_kinetic_energy():
    """½ṗᵀMṗ equals the platform's plus the carriages' kinetic energy (q̇ = J ṗ)."""
    params, pose, pd = PlantParams(), Pose2D(1e-3, -5e-4, 3e-3), np.array([0.02, -0.01, 0.3])
    jac = PERTURBED.jacobian(pose)
    energy = 0.5 * (params.platform_mass * (pd[0] ** 2 + pd[1] ** 2) + params.inertia * pd[2] ** 2
                    + params.carriage_mass * np.sum((jac @ pd) ** 2))
    assert 0.5 * pd @ task_inertia(PERTURBED, params, pose) @ pd == pytest.approx(energy,
                                                                                   rel=1e-13)


@pytest.mark.parametrize("name", STAGES)
def test_allocator_problem_uses_the_stage_kinematics(name, rng):
    """The allocation fill kernel's J and n equal Stage.jacobian and Stage.internal_mode."""
    stage: Stage = STAGES[name]
    alloc = RedundantAllocator(stage, PlantParams())
    for pose in poses(rng, 10):
        problem = alloc.build(pose, [10.0, -4.0, 0.2], q=stage.inverse(pose, check=False),
                              qd=np.zeros(4))
        np.testing.assert_array_equal(problem.jacobian, stage.jacobian(pose))
        np.testing.assert_allclose(problem.internal_mode, stage.internal_mode(pose), atol=1e-12)
