"""Online friction identification: known answers from synthetic data and from the plant."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from visalign_opt.control import FrictionEstimate, FrictionIdentifier, RedundantQPController
from visalign_opt.control.trajectory import quintic_trajectory
from visalign_opt.exceptions import InputError, ParameterError
from visalign_opt.loop import track
from visalign_opt.params import PlantParams
from visalign_opt.pose import Pose2D
from visalign_opt.sim import CommandDelay, StagePlant
from visalign_opt.stage import paper_stage

DT = 2.5e-4


def stribeck(v: np.ndarray, f_c: np.ndarray, f_s: np.ndarray, sigma: np.ndarray,
             v_s: float) -> np.ndarray:
    """The friction law itself, written out (not the library's)."""
    return np.sign(v) * (f_c + (f_s - f_c) * np.exp(-(v / v_s) ** 2)) + sigma * v


def synthetic_stream(f_c, f_s, sigma, v_s, *, seconds=2.0, offset=(0.0,) * 4, noise=0.3,
                     seed=0):
    """Forces and encoders of a linear compliant stage, written out without the identifier.

    The platform moves in x and y (φ = 0, so q = J p is exact), a sum of sines; its limbs
    carry f = J(JᵀJ)⁻¹ M_p p̈ + s n with s = k α (α(t) the limbs' internal stretch) and
    compress by e = f / (k + iωd) per frequency (linear phasors); the carriages sit at
    c = J p + e and need u = m c̈ + f + F_fric(ċ) − d_offset. u is the period's mean
    force plus white noise [N]; q is c quantised to 0.1 µm. Carriage velocities reach
    ~30 mm/s, both ways.
    """
    p = PlantParams()
    stage = paper_stage()
    jac = stage.jacobian(Pose2D())
    n = stage.internal_mode(Pose2D())
    k = p.limb_stiffness
    d = 2.0 * p.limb_damping_ratio * math.sqrt(k * p.carriage_mass)
    jtp = jac @ np.linalg.inv(jac.T @ jac)
    rng = np.random.default_rng(seed)
    # components: (axis 0 x / 1 y / 2 internal stretch α, amplitude [m], frequency [Hz])
    comps = [(0, 300e-6, 9.0), (1, 200e-6, 13.0), (0, 30e-6, 37.0), (1, 20e-6, 53.0),
             (2, 1e-6, 23.0)]
    phases = rng.uniform(0.0, 2.0 * np.pi, len(comps))
    steps = int(seconds / DT)
    t_end = DT * np.arange(1, steps + 1)
    sub = 8  # sub-samples per period for the period's mean force
    ts = (t_end[:, None] - DT + DT * (np.arange(sub) + 0.5) / sub).ravel()

    def signals(t):
        c = np.zeros((t.size, 4), dtype=complex)
        cd, cdd, f = (np.zeros_like(c) for _ in range(3))
        for (axis, amp, hz), ph in zip(comps, phases, strict=True):
            w = 2.0 * np.pi * hz
            e_iwt = amp * np.exp(1j * (w * t + ph))[:, None]
            if axis == 2:  # internal stretch: limb force k α n, no platform motion
                force = k * n[None, :] * e_iwt
                pos = (force / (k + 1j * w * d))
            else:
                direction = np.zeros(3)
                direction[axis] = 1.0
                mass = p.platform_mass
                force = (jtp @ (-(w ** 2) * mass * direction))[None, :] * e_iwt
                pos = (jac @ direction)[None, :] * e_iwt + force / (k + 1j * w * d)
            c += pos
            cd += 1j * w * pos
            cdd += -(w ** 2) * pos
            f += force
        return c.real, cd.real, cdd.real, f.real

    c, cd, cdd, f = signals(ts)
    force = (p.carriage_mass * cdd + f + stribeck(cd, f_c, f_s, sigma, v_s)
             + np.asarray(offset))
    u = force.reshape(steps, sub, 4).mean(axis=1) + rng.normal(0.0, noise, (steps, 4))
    q = np.round(signals(t_end)[0] / p.encoder_resolution) * p.encoder_resolution
    return u, q


def feed(fid: FrictionIdentifier, u: np.ndarray, q: np.ndarray) -> FrictionEstimate:
    for uk, qk in zip(u, q, strict=True):
        fid.update(uk, qk)
    return fid.estimate


TRUE_FC = np.array([4.0, 6.0, 5.0, 6.5])
TRUE_SIGMA = np.array([40.0, 60.0, 50.0, 65.0])


def test_recovers_coulomb_and_viscous_from_synthetic_data():
    """F_c within 3 %, σ within 10 %, the offset within 0.3 N, the truth within 3 std.

    A constant extra force d the motors must overcome shows as the offset b = −d.
    """
    offset = np.array([3.0, -2.0, 1.0, 0.5])
    u, q = synthetic_stream(TRUE_FC, 1.4 * TRUE_FC, TRUE_SIGMA, 1e-4, offset=offset)
    est = feed(FrictionIdentifier(paper_stage(), PlantParams(), DT), u, q)
    assert np.all(np.abs(est.coulomb / TRUE_FC - 1) < 0.03)
    assert np.all(np.abs(est.viscous / TRUE_SIGMA - 1) < 0.10)
    assert np.all(np.abs(est.offset + offset) < 0.3)
    assert np.all(np.abs(est.coulomb - TRUE_FC) < 3 * est.coulomb_std)
    assert np.all(np.abs(est.viscous - TRUE_SIGMA) < 3 * est.viscous_std)
    assert np.all(est.windows > 100)


def test_finds_a_wide_stribeck_hump_from_synthetic_data():
    """A hump the windows resolve (v_s ≈ 1.1 mm/s, F_s = 2 F_c, the prior's ratio is 1.4).

    v_s within ×1.5, F_s within 15 % and within 3 std: only the hump's tail above the sliding
    threshold (0.8 mm/s) is seen, so F_s is known to about a newton, and the std says so.
    """
    f_s, v_s = 2.0 * TRUE_FC, 1e-4 * 2 ** 3.5
    u, q = synthetic_stream(TRUE_FC, f_s, TRUE_SIGMA, v_s, seconds=4.0, seed=1)
    est = feed(FrictionIdentifier(paper_stage(), PlantParams(), DT), u, q)
    assert abs(math.log(float(np.median(est.stribeck_velocity)) / v_s)) < math.log(1.5)
    assert np.all(np.abs(est.static / f_s - 1) < 0.15)
    assert np.all(np.abs(est.static - f_s) < 3 * est.static_std)
    assert np.all(np.abs(est.coulomb / TRUE_FC - 1) < 0.05)


def test_uncertainty_shrinks_with_data():
    """Each std after 2 s of data is below that after 0.5 s, and that below the prior's."""
    u, q = synthetic_stream(TRUE_FC, 1.4 * TRUE_FC, TRUE_SIGMA, 1e-4)
    fid = FrictionIdentifier(paper_stage(), PlantParams(), DT)
    prior = fid.estimate
    quarter = len(u) // 4
    early = feed(fid, u[:quarter], q[:quarter])
    late = feed(fid, u[quarter:], q[quarter:])
    for name in ("coulomb_std", "viscous_std", "offset_std"):
        assert np.all(getattr(late, name) < getattr(early, name)), name
        assert np.all(getattr(early, name) < getattr(prior, name)), name


def plant_run(scale: tuple[float, float, float, float], moves: int = 6, seed: int = 3):
    """The QP controller drives the simulated stage through random moves; (traces, params)."""
    stage = paper_stage()
    nominal = PlantParams()
    true = replace(nominal, friction_scale=scale)
    plant = CommandDelay(StagePlant(stage, true), 1)
    controller = RedundantQPController(stage, nominal, DT, delay=1)
    rng = np.random.default_rng(seed)
    pose = Pose2D()
    runs = []
    for _ in range(moves):
        goal = Pose2D(*rng.uniform(-4e-4, 4e-4, 2), float(rng.uniform(-2e-3, 2e-3)))
        ref = quintic_trajectory(stage, pose, goal, duration=0.03)
        runs.append(track(plant, controller, ref, dt=DT, timeout=0.1).traces)
        pose = goal
    u = np.concatenate([r.u for r in runs])
    q = np.concatenate([r.encoders for r in runs])
    s = np.concatenate([r.internal_force for r in runs])
    return u, q, s, true


def test_recovers_the_plants_true_coulomb_friction():
    """On recordings of the stage under the QP servo, F_c per carriage within 10 % of the truth."""
    scale = (0.8, 1.25, 1.0, 0.7)
    u, q, s, true = plant_run(scale)
    fid = FrictionIdentifier(paper_stage(), PlantParams(), DT)
    est = feed(fid, u, q)
    f_c = true.friction_coulomb * np.array(scale)
    assert np.all(np.abs(est.coulomb / f_c - 1) < 0.10), est.coulomb / f_c
    assert np.all(np.isfinite(est.static)) and np.all(np.isfinite(est.stribeck_velocity))
    # the identified offset turns the encoders into an internal-force gauge
    s_hat, s_std = fid.internal_force(q[-1])
    assert abs(s_hat - s[-1]) < max(3 * s_std, 1.0)


def test_without_data_the_estimate_is_the_nominal_model():
    """No data, or data at rest: the prior (nominal friction), finite, with its wide std."""
    p = PlantParams()
    fid = FrictionIdentifier(paper_stage(), p, DT)
    for est in (fid.estimate, feed(fid, np.zeros((200, 4)), np.zeros((200, 4)))):
        assert np.allclose(est.coulomb, p.friction_coulomb, rtol=1e-6)
        assert np.allclose(est.static, p.friction_static, rtol=1e-6)
        assert np.all(est.windows == 0)
        for name in FrictionEstimate.__dataclass_fields__:
            assert np.all(np.isfinite(getattr(est, name))), name
    assert np.allclose(fid.friction(np.array([1e-3, -1e-3, 0.0, 1.0])),
                       stribeck(np.array([1e-3, -1e-3, 0.0, 1.0]), p.friction_coulomb,
                                p.friction_static, p.friction_viscous, fid.estimate
                                .stribeck_velocity))


def test_reset_forgets_and_interrupt_keeps():
    """reset() returns to the prior; interrupt() keeps what was learned."""
    u, q = synthetic_stream(TRUE_FC, 1.4 * TRUE_FC, TRUE_SIGMA, 1e-4, seconds=0.5)
    fid = FrictionIdentifier(paper_stage(), PlantParams(), DT)
    learned = feed(fid, u, q)
    fid.interrupt()
    assert np.array_equal(fid.estimate.coulomb, learned.coulomb)
    fid.reset()
    assert np.all(fid.estimate.windows == 0)
    assert np.allclose(fid.estimate.coulomb, PlantParams().friction_coulomb)


def test_release_offset_follows_a_new_process_force():
    """After the offset changes, release_offset lets it be learned afresh; F_c stays right."""
    u, q = synthetic_stream(TRUE_FC, 1.4 * TRUE_FC, TRUE_SIGMA, 1e-4, seed=2)
    fid = FrictionIdentifier(paper_stage(), PlantParams(), DT)
    half = len(u) // 2
    feed(fid, u[:half], q[:half])
    fid.release_offset()
    fid.interrupt()
    shift = np.array([5.0, -5.0, 2.0, 0.0])
    est = feed(fid, u[half:] + shift, q[half:])
    assert np.all(np.abs(est.offset + shift) < 0.5)
    assert np.all(np.abs(est.coulomb / TRUE_FC - 1) < 0.05)


@pytest.mark.parametrize("u, q", [
    (np.array([np.nan, 0, 0, 0]), np.zeros(4)),
    (np.zeros(4), np.array([0, np.inf, 0, 0])),
    (np.zeros(3), np.zeros(4)),
    (np.zeros(4), "abcd"),
    (np.zeros((4, 1)), np.zeros(4)),
])
def test_bad_samples_are_refused_and_change_nothing(u, q):
    """A non-finite or misshapen sample raises InputError and leaves the state as it was."""
    fid = FrictionIdentifier(paper_stage(), PlantParams(), DT)
    fid.update(np.zeros(4), np.zeros(4))
    before = fid._st.copy()
    with pytest.raises(InputError):
        fid.update(u, q)
    assert np.array_equal(before, fid._st)


@pytest.mark.parametrize("kwargs", [
    {"stage": None}, {"params": "nominal"}, {"dt": 0.0}, {"dt": 0.1}, {"window": 2},
    {"window": 8.5}, {"min_counts": 0}, {"stribeck_grid": [1e-4, 1e-5]},
    {"stribeck_grid": [-1e-4]}, {"stribeck_grid": "fast"}, {"stuck_periods": 1},
    {"ramp_limit": 0.0}, {"forgetting": 0.0}, {"forgetting": 1.5}, {"prior_scale": -1.0},
    {"params": PlantParams(encoder_resolution=0.0)},
])
def test_bad_arguments_raise_parameter_error(kwargs):
    """Every constructor argument is checked with a ParameterError."""
    args = {"stage": paper_stage(), "params": PlantParams(), "dt": DT}
    args.update(kwargs)
    with pytest.raises(ParameterError):
        FrictionIdentifier(args.pop("stage"), args.pop("params"), args.pop("dt"), **args)


def test_friction_refuses_bad_velocities():
    """friction() takes (4,) or (N, 4) finite velocities, else InputError."""
    fid = FrictionIdentifier(paper_stage(), PlantParams(), DT)
    assert fid.friction(np.zeros((5, 4))).shape == (5, 4)
    for bad in (np.zeros(3), np.full(4, np.nan), "v", [[1, 2], [3]]):
        with pytest.raises(InputError):
            fid.friction(bad)
