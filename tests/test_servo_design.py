"""Discrete servo design: models, margins (two ways), law (numba == Python), model vs plant."""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np
import pytest

from visalign_opt.control.servo import (
    DEFAULT_DT,
    N_COEF,
    N_STATE,
    design_joint_servo,
    design_servo,
    servo_step,
    servo_step_py,
    task_axis_plants,
)
from visalign_opt.control.servo import law as L
from visalign_opt.control.servo.design import closed_loop_matrix, controller_matrices
from visalign_opt.control.servo.harness import envelope_decay, plant_step_decay
from visalign_opt.control.servo.margins import (
    PlantVariant,
    decay,
    high_frequency_gain,
    loop_response,
    margins,
    noise_force_per_count,
    plant_family,
)
from visalign_opt.control.servo.model import full_task_response
from visalign_opt.params import PlantParams


@pytest.fixture(scope="module")
def design1():
    from visalign_opt import paper_stage

    return design_servo(paper_stage(), PlantParams(), DEFAULT_DT, delay=1)


@pytest.fixture(scope="module")
def design0():
    from visalign_opt import paper_stage

    return design_servo(paper_stage(), PlantParams(), DEFAULT_DT, delay=0)


# -- models ---------------------------------------------------------------------------------
def test_task_axes_decouple_and_match_the_full_stage(stage):
    p = PlantParams()
    axes = task_axis_plants(stage, p)
    assert axes.coupling < 1e-12
    omega = 2 * np.pi * np.array([3.0, 80.0, 450.0, 700.0, 1500.0])
    full = full_task_response(stage, p, omega)  # 7-DOF: platform + 4 carriages
    for i, ax in enumerate(axes.axes):
        a, b, c, _ = ax.continuous()
        two_mass = np.array([(c @ np.linalg.solve(1j * w * np.eye(4) - a, b))[0, 0]
                             for w in omega])
        np.testing.assert_allclose(full[:, i, i], two_mass, rtol=1e-9)
        off = np.abs(np.delete(full[:, i, :], i, axis=1)).max(axis=1)
        assert np.all(off < 1e-9 * np.abs(full).max(axis=(1, 2)))
    x, phi = axes.axes[0], axes.axes[2]
    assert x.drive_mass == pytest.approx(6.0) and x.load_mass == pytest.approx(8.0)
    assert x.nominal_mass == pytest.approx(14.0) and x.gain == pytest.approx(1.0)
    assert phi.nominal_mass == pytest.approx(0.03 + 3.0 * 0.15**2 / 4 * 4)
    assert 2 * np.pi * 500 < x.resonance < 2 * np.pi * 600  # ≈ 544 Hz limb mode


def test_decoupling_holds_off_home_and_is_reported_for_other_geometry(stage):
    from visalign_opt.pose import Pose2D

    assert task_axis_plants(stage, pose=Pose2D(1e-3, -2e-3, 0.01)).coupling < 1e-12
    tilted = stage.perturbed(axis_tilt=[0.01, 0.0, 0.0, 0.0])
    assert task_axis_plants(tilted).coupling == pytest.approx(0.005, rel=0.01)


def test_sampled_model_is_the_zero_order_hold_with_the_delay(stage):
    import control

    ax = task_axis_plants(stage).axes[0]
    for delay in (0, 1):
        mine = ax.sampled(DEFAULT_DT, delay)
        ref = control.c2d(control.ss(*ax.continuous()), DEFAULT_DT, "zoh")
        if delay:
            ref = control.series(control.tf([1.0], [1.0, 0.0], DEFAULT_DT), ref)
        w = 2 * np.pi * np.array([5.0, 60.0, 540.0, 1900.0])
        np.testing.assert_allclose(mine.frequency_response(w),
                                   ref(np.exp(1j * w * DEFAULT_DT)), rtol=1e-7)


# -- margins of the default tuning, and a second way to get them --------------------------
def test_default_margins_on_the_nominal_model_with_one_period_of_delay(design1):
    for ax in design1.axes:
        m = margins(ax.coef, ax.model)
        assert m.stable
        assert m.phase_margin_deg >= 40.0, (ax.name, m)
        assert m.gain_margin_db >= 6.0, (ax.name, m)
        assert m.decay_per_ms <= 0.9
        assert m.gain_reduction_db < -6.0  # the conditionally stable type-3 loop


@pytest.mark.slow
def test_margins_agree_with_python_control(design1):
    import control

    for ax in design1.axes[::2]:
        ac, bc, cc, dc = controller_matrices(ax.coef)
        k = control.ss(ac, bc, -cc, -dc, design1.dt)  # K = −(law's y → a)
        loop = control.series(k, ax.model.to_control())
        # python-control's own response of the state space and its own crossing search on
        # it (its 'poly' route is numerically useless for a 12-state loop with poles
        # clustered at z = 1, and 'frd' converts to a transfer function first)
        omega = np.geomspace(2 * np.pi, np.pi / design1.dt * (1 - 1e-6), 20000)
        resp = control.frequency_response(loop, omega)
        data = (np.abs(resp.complex).ravel(), np.degrees(np.angle(resp.complex)).ravel(),
                omega)
        gm, pm, _, wpc, wgc, _ = control.stability_margins(data, returnall=True)
        keep = np.atleast_1d(wpc) > 0.0
        gm_db = 20 * np.log10(np.atleast_1d(gm)[keep])
        mine = margins(ax.coef, ax.model)
        assert mine.phase_margin_deg == pytest.approx(float(np.min(pm)), abs=0.05)
        assert mine.gain_margin_db == pytest.approx(float(gm_db[gm_db > 0].min()), abs=0.05)
        assert mine.gain_reduction_db == pytest.approx(float(gm_db[gm_db < 0].max()), abs=0.05)
        np.testing.assert_allclose(mine.phase_crossovers_hz,
                                   np.atleast_1d(wpc)[keep] / (2 * np.pi), rtol=1e-3)
        assert mine.crossovers_hz[0] == pytest.approx(float(np.min(wgc)) / (2 * np.pi),
                                                      rel=1e-3)
        # and the loop at the crossover is exactly on the unit circle
        w = 2 * np.pi * mine.pm_frequency_hz
        assert abs(loop_response(ax.coef, ax.model, np.array([w]))[0]) == pytest.approx(1.0)


def test_decay_agrees_with_a_time_simulation_of_the_sampled_loop(design1, stage):
    # the spectral radius against the growth of the state norm over a long simulation of
    # the same closed loop from a random start (normalised power iteration)
    for k in (10e6, 40e6):
        ax = design1.axes[0]
        plant = task_axis_plants(stage, replace(PlantParams(), limb_stiffness=k),
                                 nominal=PlantParams()).axes[0]
        model = plant.sampled(design1.dt, 1)
        a = closed_loop_matrix(model, ax.coef)
        rho, rho_ms, _ = decay(ax.coef, model)
        x = np.random.default_rng(3).normal(size=a.shape[0])
        logs = []
        for i in range(6000):
            x = a @ x
            norm = float(np.linalg.norm(x))
            x /= norm
            if i >= 2000:
                logs.append(math.log(norm))
        assert math.exp(np.mean(logs)) == pytest.approx(rho, abs=2e-4)
        assert rho_ms <= 0.9


def test_family_decay_target_on_every_member(design0, design1):
    from visalign_opt import paper_stage

    st, nom = paper_stage(), PlantParams()
    worst = 0.0
    for var in plant_family():
        design = design1 if var.delay else design0
        plants = task_axis_plants(st, var.params(nom), nominal=nom).axes
        for ax, plant in zip(design.axes, plants, strict=True):
            worst = max(worst, decay(ax.coef, plant.sampled(design.dt, var.delay))[1])
    assert worst <= 0.9


def test_quantisation_noise_gain_is_bounded(design1, stage):
    # one encoder count (0.1 µm) moves a motor force by at most ~1 N at high frequency
    force = noise_force_per_count(design1, stage, 1e-7)
    assert np.all(force < 1.0)
    ax = design1.axes[0]
    assert force[0] == pytest.approx(0.25 * 14.0 * 1e-7 * high_frequency_gain(ax.coef))


def test_joint_design_has_margins_and_decays_on_the_family(stage):
    from visalign_opt.control.servo import joint_axis_plant

    designs = {d: design_joint_servo(stage, PlantParams(), DEFAULT_DT, delay=d) for d in (0, 1)}
    assert designs[1].coef.shape == (4, N_COEF)
    assert designs[1].names == ("U", "V", "W", "X")
    m = margins(designs[1].axes[0].coef, designs[1].axes[0].model)
    assert m.phase_margin_deg >= 40.0 and m.gain_margin_db >= 6.0 and m.decay_per_ms <= 0.9
    nom = PlantParams()
    worst = max(decay(designs[v.delay].axes[0].coef,
                      joint_axis_plant(stage, v.params(nom), 0, nominal=nom)
                      .sampled(DEFAULT_DT, v.delay))[1] for v in plant_family())
    assert worst <= 0.9


# -- the runtime law --------------------------------------------------------------------------
def test_controller_matrices_are_the_law(design1, design0, rng):
    for design in (design0, design1):
        coef = design.coef[:1].copy()
        ac, bc, cc, dc = controller_matrices(coef[0])
        for _ in range(5):
            state = rng.normal(size=(1, N_STATE)) * [1e-6, 1e-4, 1e-9, 1e-2, 1e-2, 1e-2]
            y = rng.normal(size=1) * 1e-6
            nxt = ac @ state[0] + bc[:, 0] * y[0]
            a_lin = float((cc @ state[0])[0] + dc[0, 0] * y[0])
            out = np.zeros(1)
            zero = np.zeros(1)
            servo_step_py(coef, state, y, zero, zero, zero, True, out)
            np.testing.assert_allclose(state[0], nxt, rtol=1e-12, atol=1e-18)
            assert out[0] == pytest.approx(a_lin, rel=1e-12, abs=1e-15)


def test_numba_law_equals_the_python_reference(design1, design0, rng):
    for design in (design0, design1):
        coef = design.coef.copy()
        coef[1, L.COEF_I_DEADBAND] = 2e-9  # exercise the dead band on y
        coef[2, L.COEF_I_LIMIT] = 1e-12  # and the clamp on φ
        s_nb = design.initial_state(np.zeros(3))
        s_py = s_nb.copy()
        out_nb, out_py = np.zeros(3), np.zeros(3)
        for k in range(300):
            y = rng.normal(size=3) * 1e-8
            r = rng.normal(size=3) * 1e-8
            rd = rng.normal(size=3) * 1e-5
            rdd = rng.normal(size=3) * 1e-3
            integrate = k % 7 != 0
            servo_step(coef, s_nb, y, r, rd, rdd, integrate, out_nb)
            servo_step_py(coef, s_py, y, r, rd, rdd, integrate, out_py)
            np.testing.assert_allclose(out_nb, out_py, rtol=1e-12, atol=1e-18)
            np.testing.assert_allclose(s_nb, s_py, rtol=1e-12, atol=1e-24)
        assert np.all(np.abs(s_nb[2, L.ST_INT]) <= 1e-12)


def test_integrator_freezes_holds_in_the_dead_band_and_is_clamped(design1):
    coef = design1.coef[:1].copy()
    zero = np.zeros(1)
    out = np.zeros(1)
    state = design1.initial_state(np.zeros(3))[:1]
    servo_step(coef, state, zero, np.array([1e-6]), zero, zero, False, out)
    assert state[0, L.ST_INT] == 0.0  # frozen
    coef[0, L.COEF_I_DEADBAND] = 2e-6
    servo_step(coef, state, zero, np.array([1e-6]), zero, zero, True, out)
    assert state[0, L.ST_INT] == 0.0  # inside the dead band
    coef[0, L.COEF_I_DEADBAND] = 0.0
    servo_step(coef, state, zero, np.array([1e-6]), zero, zero, True, out)
    assert state[0, L.ST_INT] == pytest.approx(1e-6 * design1.dt)
    lim = design1.coef[0, L.COEF_I_LIMIT]
    ki = design1.coef[0, L.COEF_KI]
    cap = design1.axes[0].accel_capacity
    assert ki * lim == pytest.approx(0.5 * cap)  # |k_i I| ≤ half the axis's capacity
    servo_step(coef, state, zero, np.array([1.0]), zero, zero, True, out)
    servo_step(coef, state, zero, np.array([1e6]), zero, zero, True, out)
    assert state[0, L.ST_INT] == pytest.approx(lim)


def test_bumpless_restart_keeps_the_integrator(design1):
    state = design1.initial_state(np.zeros(3))
    state[:, L.ST_INT] = 1e-9
    again = design1.initial_state(np.full(3, 2e-6), previous=state)
    assert np.all(again[:, L.ST_INT] == 1e-9) and np.all(again[:, L.ST_POS] == 2e-6)


def test_law_costs_under_two_microseconds(design1):
    state = design1.initial_state(np.zeros(3))
    y, r, z, out = np.zeros(3), np.full(3, 1e-9), np.zeros(3), np.zeros(3)
    servo_step(design1.coef, state, y, r, z, z, True, out)
    samples = []
    clock = time.perf_counter
    for _ in range(20):
        t0 = clock()
        for _ in range(500):
            servo_step(design1.coef, state, y, r, z, z, True, out)
        samples.append((clock() - t0) / 500)
    assert np.median(samples) < 2e-6


# -- the model predicts the simulator -------------------------------------------------------
@pytest.mark.parametrize("stiffness", [10e6, 20e6, 40e6])
def test_model_predicts_stageplant_decay(design1, stage, stiffness):
    plant = PlantVariant(stiffness=stiffness).params(PlantParams())
    for axis in (0, 2) if stiffness == 20e6 else (0,):
        res = plant_step_decay(design1, stage, plant, axis=axis, duration=0.12)
        # the simulator follows the sampled model's trajectory, so the same envelope fit
        # gives the same decay
        assert res.trajectory_mismatch < 1e-3, res
        assert res.measured_per_ms == pytest.approx(res.model_fit_per_ms, rel=1e-3)
        # and a step's envelope never decays slower than the slowest closed-loop pole
        assert res.measured_per_ms <= res.model_rho_per_ms * 1.005
        if stiffness != 10e6:  # at 10 N/µm the slowest pole is the limb mode, which a
            assert res.relative_error < 0.02, res  # task step excites 1000× less


def test_envelope_decay_recovers_a_known_rate():
    k = np.arange(3000)
    cases = ((0.99**k * np.cos(0.05 * k), 0.99), (0.995**k, 0.995),
             (0.99**k * (1 + 0.3 * np.cos(0.3 * k)), 0.99))
    for signal, rate in cases:
        assert envelope_decay(signal) == pytest.approx(rate, abs=2e-4)


def test_reporting_the_applied_command_keeps_the_observer_honest(design0, design1):
    for design in (design0, design1):
        coef = design.coef[:1].copy()
        zero, out = np.zeros(1), np.zeros(1)
        real = design.initial_state(np.zeros(3))[:1]
        servo_step(coef, real, zero, np.array([1e-6]), zero, zero, True, out)
        other = real.copy()
        L.servo_applied(coef, real, np.array([0.25 * out[0]]))
        L.servo_applied_py(coef, other, np.array([0.25 * out[0]]))
        np.testing.assert_allclose(real, other, rtol=1e-14)
        assert real[0, L.ST_CMD] == pytest.approx(0.25 * out[0])
        if design.delay == 0:  # the prediction now uses the realised command
            dt = design.dt
            assert real[0, L.ST_VEL] == pytest.approx(dt * 0.25 * out[0], rel=1e-9, abs=1e-18)
