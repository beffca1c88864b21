"""The plant's friction laws against their published behaviour, on free carriages.

With a backlash of 2 mm the carriages move ±1 mm without touching their limbs, so each one is
a mass on its guide: m c̈ = u − F. The friction a carriage felt over one control period is
then measured by Newton's law from the true state, F = u − m Δv / dt, and compared with the
formulas written out here (Stribeck curve, the quasi-static LuGre pre-sliding solution, an
independent ODE solution of the LuGre bristle) rather than with the kernel's own code.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from visalign_opt import InputError, ParameterError, Pose2D
from visalign_opt.sim import FrictionVariant, PlantParams, StagePlant, draw_friction

FREE = 2e-3  # backlash [m]: the carriages slide ±1 mm with unloaded limbs
M = PlantParams().carriage_mass
LAWS = ("stribeck", "lugre")


def free_plant(law: str, **kw: object) -> StagePlant:
    return StagePlant(params=PlantParams(friction_law=law, backlash=FREE, **kw))


def per_carriage(params: PlantParams) -> dict[str, np.ndarray]:
    """Each carriage's friction parameters, from the PlantParams fields (shape (4,) each)."""
    s = np.asarray(params.friction_scale)
    return {"fc": s * params.friction_coulomb * np.asarray(params.coulomb_scale),
            "fs": s * params.friction_static * np.asarray(params.static_scale),
            "b": s * params.friction_viscous * np.asarray(params.viscous_scale),
            "vs": params.stribeck_velocity * np.asarray(params.stribeck_velocity_scale),
            "s0": s * params.lugre_sigma0 * np.asarray(params.lugre_sigma0_scale),
            "s1": s * params.lugre_sigma1 * np.asarray(params.lugre_sigma1_scale),
            "neg": np.asarray(params.friction_negative_ratio)}


def steady_force(params: PlantParams, v: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Published steady sliding force: sign(v) L(c, dir) g(v) + σ2 v, per carriage."""
    p = per_carriage(params)
    g = p["fc"] + (p["fs"] - p["fc"]) * np.exp(-(v / p["vs"]) ** 2)
    level = (1.0 + params.friction_ripple * np.sin(2 * np.pi * c / params.friction_ripple_wavelength
                                                   + np.asarray(params.friction_ripple_phase)))
    level = level * np.where(v < 0, p["neg"], 1.0)
    return np.sign(v) * level * g + p["b"] * v


def servo(plant: StagePlant, v_ref, dt: float, seconds: float, *,
          carriage: object = None) -> dict[str, np.ndarray]:
    """Drive the four carriages at velocities ``v_ref(t)`` (4,) with a stiff velocity loop.

    The loop feeds the friction measured over the last period forward, plus a gain of half
    the deadbeat one. Returns per-period time, mid position and velocity and the measured
    friction (each (n, 4), time (n,)).
    """
    state = plant.reset(carriage=carriage, carriage_velocity=v_ref(0.0))
    gain = 0.5 * M / dt
    f_prev = np.zeros(4)
    rows = []
    for k in range(round(seconds / dt)):
        v0, c0 = state.carriage_velocity, state.carriage
        u = f_prev + gain * (v_ref((k + 1) * dt) - v0)
        state = plant.step(u, dt)
        f_prev = state.u_applied - M * (state.carriage_velocity - v0) / dt
        rows.append(((k + 0.5) * dt, 0.5 * (c0 + state.carriage),
                     0.5 * (v0 + state.carriage_velocity), f_prev))
    return {"t": np.array([r[0] for r in rows]), "c": np.array([r[1] for r in rows]),
            "v": np.array([r[2] for r in rows]), "f": np.array([r[3] for r in rows])}


SPREAD = dict(coulomb_scale=(1.0, 1.2, 0.8, 1.1), static_scale=(1.0, 1.25, 0.9, 1.3),
              viscous_scale=(1.0, 2.0, 0.5, 1.5), stribeck_velocity_scale=(1.0, 0.7, 1.3, 1.0),
              friction_negative_ratio=(1.0, 1.0, 0.8, 1.2))
DIRECTION = np.array([1.0, 1.0, -1.0, -1.0])  # U, V slide towards +q, W, X towards −q


# -- the default law is today's ---------------------------------------------------------------
def test_default_law_reproduces_the_karnopp_kick_written_out():
    """Default params: a free carriage follows the old Karnopp–Stribeck sub-step exactly.

    The reference integrates one carriage with position Verlet and the Moreau-type friction
    kick of the original kernel, written out here in Python.
    """
    params = PlantParams(backlash=FREE)
    assert params.friction_law == "stribeck"
    plant = StagePlant(params=params)
    dt = 1e-3
    n_sub = plant.substeps(dt)
    h = dt / n_sub
    f_c, f_s, b, v_s = (params.friction_coulomb, params.friction_static,
                        params.friction_viscous, params.stribeck_velocity)
    x = v = 0.0
    got, want = [], []
    for k in range(40):
        u = 10.0 * math.sin(2 * math.pi * 40 * k * dt)  # through breakaway and back
        state = plant.step([u, 0.0, 0.0, 0.0], dt)
        for _ in range(n_sub):
            x += 0.5 * h * v
            z = M * v + h * u
            if abs(z) <= h * f_s:
                v = 0.0
            else:
                s = 1.0 if z > 0 else -1.0
                r = v / v_s
                f = f_c + (f_s - f_c) * math.exp(-r * r) if r * r < 40.0 else f_c
                v = (z - h * s * f) / (M + h * b)
            x += 0.5 * h * v
        got.append((state.carriage[0], state.carriage_velocity[0]))
        want.append((x, v))
    got_a, want_a = np.array(got), np.array(want)
    assert np.abs(want_a[:, 0]).max() > 1e-6  # it broke away and slid
    np.testing.assert_allclose(got_a, want_a, rtol=1e-12, atol=1e-18)


# -- the Stribeck curve at steady sliding -----------------------------------------------------
@pytest.mark.parametrize("law", LAWS)
def test_steady_sliding_force_is_the_stribeck_curve_per_carriage(law):
    """At constant velocity each carriage's friction is L·g(v) + σ2 v with its own parameters.

    Velocities 0.5–10 v_s, U and V towards +q, W and X towards −q (with their own
    negative-direction ratios); both laws share the curve at steady sliding.
    """
    params = PlantParams(friction_law=law, backlash=FREE, **SPREAD)
    plant = StagePlant(params=params)
    dt = 25e-6
    for ratio in (0.5, 1.0, 2.0, 4.0, 10.0):
        v = DIRECTION * ratio * params.stribeck_velocity
        seconds = 0.1 / min(ratio, 1.0)  # LuGre's bristles settle in ~g/(σ0 |v|)
        run = servo(plant, lambda t, v=v: v, dt, seconds)
        tail = run["t"] > 0.8 * seconds
        measured = run["f"][tail].mean(axis=0)
        expected = steady_force(params, run["v"][tail].mean(axis=0), np.zeros(4))
        np.testing.assert_allclose(run["v"][tail].mean(axis=0), v, rtol=2e-3)
        np.testing.assert_allclose(measured, expected, rtol=0.01, err_msg=f"v = {ratio} v_s")


# -- pre-sliding: the hysteresis loop ---------------------------------------------------------
def test_lugre_presliding_loop_is_the_published_quasi_static_loop():
    """A slow ±4 N force (below F_c) gives a closed hysteretic loop of < 1 µm.

    Quasi-statically LuGre gives F = σ0 z and dz/dx = 1 − sign(ẋ) σ0 z / F_s, so the branches
    are x = ∓(F_s/σ0) ln(1 ∓ F/F_s) + const: total travel (F_s/σ0) ln((F_s+A)/(F_s−A)), loop
    width at F = 0 (F_s/σ0) ln(F_s²/(F_s²−A²)), virgin stiffness σ0.
    """
    params = PlantParams(friction_law="lugre", backlash=FREE)
    plant = StagePlant(params=params)
    amp, freq, dt = 4.0, 0.5, 1e-3
    n = round(1 / freq / dt)
    u = amp * np.sin(2 * np.pi * freq * (np.arange(2 * n) + 0.5) * dt)
    x = np.array([plant.step([ui, 0, 0, 0], dt).carriage[0] for ui in u])
    g, s0 = params.friction_static, params.lugre_sigma0
    travel = g / s0 * math.log((g + amp) / (g - amp))
    width = g / s0 * math.log(g * g / (g * g - amp * amp))
    # virgin curve: x = −(g/σ0) ln(1 − F/g) ≈ F/σ0 at first
    k = 20
    assert x[k] == pytest.approx(-(g / s0) * math.log(1 - u[k] / g), rel=0.03)
    second = x[n:]
    assert np.ptp(second) == pytest.approx(travel, rel=0.03)
    assert np.ptp(second) < 1e-6
    assert abs(x[n - 1] - x[2 * n - 1]) < 1e-3 * travel  # the loop closes
    rising = np.diff(u[n:], prepend=u[n - 1]) > 0
    at_zero = np.abs(u[n:]) < 0.02 * amp
    gap = second[at_zero & ~rising].mean() - second[at_zero & rising].mean()
    assert gap == pytest.approx(width, rel=0.05)
    # the rising branch from the lowest point follows the log law
    lo = np.argmin(second)
    up = slice(lo, lo + n // 2)
    branch = second[lo] + g / s0 * (np.log1p(amp / g) - np.log1p(-u[n:][up] / g))
    np.testing.assert_allclose(second[up], branch, atol=0.03 * travel)


def test_stribeck_law_has_no_presliding():
    """The same force below breakaway leaves a Karnopp–Stribeck carriage exactly still."""
    plant = free_plant("stribeck")
    for k in range(500):
        state = plant.step([4.0 * math.sin(2 * math.pi * k / 1000), 0, 0, 0])
        assert state.carriage[0] == 0.0 and state.carriage_velocity[0] == 0.0


def test_presliding_stiffness_and_damping_per_carriage():
    """A small force step rings each carriage on its own bristle spring σ0 and damping σ1.

    First peak and overshoot (over the quasi-static deflection −(F_s/σ0) ln(1 − F/F_s)) are
    those of the linearised mode m ẍ + (σ1 + σ2) ẋ + σ0 x = F: at π/ω_d, exp(−πζ/√(1−ζ²)).
    A carriage that barely overshoots (ζ ≥ 0.7) rests at the
    quasi-static deflection −(F_s/σ0) ln(1 − F/F_s); one that rings reverses its bristles,
    and the hysteresis leaves it elsewhere.
    """
    params = PlantParams(friction_law="lugre", backlash=FREE,
                         lugre_sigma0_scale=(1.0, 2.0, 1.0, 0.5),
                         lugre_sigma1_scale=(0.3, 1.0, 1.5, 1.0))
    p = per_carriage(params)
    plant = StagePlant(params=params)
    force, dt = 0.5, 10e-6
    x = np.array([plant.step(np.full(4, force), dt).carriage for _ in range(4000)])
    zeta = (p["s1"] + p["b"]) / (2 * np.sqrt(p["s0"] * M))
    assert np.all(zeta < 1) and np.any(zeta < 0.3) and np.any(zeta > 0.7)
    omega_d = np.sqrt(p["s0"] / M) * np.sqrt(1 - zeta ** 2)
    overshoot = np.exp(-np.pi * zeta / np.sqrt(1 - zeta ** 2))
    quasi_static = -(p["fs"] / p["s0"]) * np.log(1 - force / p["fs"])
    np.testing.assert_allclose(x.max(axis=0) / quasi_static - 1.0, overshoot, atol=0.03)
    peak = (np.argmax(x, axis=0) + 1) * dt
    ringing = zeta < 0.6  # a clear first peak
    np.testing.assert_allclose(peak[ringing], np.pi / omega_d[ringing], rtol=0.05)
    np.testing.assert_allclose(x[-1][~ringing], quasi_static[~ringing], rtol=0.01)


# -- frictional lag ---------------------------------------------------------------------------
def lugre_ode_force(params: PlantParams, t: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Carriage U's LuGre force under the velocity history v(t), by an independent solver."""
    p = {k: a[0] for k, a in per_carriage(params).items()}

    def g(vel: float) -> float:
        return p["fc"] + (p["fs"] - p["fc"]) * math.exp(-(vel / p["vs"]) ** 2)

    def rhs(tt: float, z: np.ndarray) -> np.ndarray:
        vel = float(np.interp(tt, t, v))
        return np.array([vel - p["s0"] * abs(vel) * z[0] / g(vel)])

    sol = solve_ivp(rhs, (0.0, t[-1]), [0.0], t_eval=t, method="LSODA", rtol=1e-8,
                    atol=1e-14, max_step=2e-4)
    z = sol.y[0]
    zdot = v - p["s0"] * np.abs(v) * z / np.array([g(vi) for vi in v])
    return p["s0"] * z + p["s1"] * zdot + p["b"] * v


@pytest.mark.parametrize("law", LAWS)
def test_frictional_lag_under_periodic_velocity(law):
    """Velocity 1.5 v_s ± v_s at 10 Hz: LuGre's force is higher accelerating than decelerating.

    The friction–velocity plot of LuGre is a loop (frictional lag, Canudas de Wit et al.
    1995) and its force follows an independent ODE solution of the bristle; the static
    Stribeck map has no loop.
    """
    params = PlantParams(friction_law=law, backlash=FREE)
    v_s = params.stribeck_velocity
    plant = StagePlant(params=params)
    freq, dt = 10.0, 25e-6

    def v_ref(t: float) -> np.ndarray:
        return np.full(4, v_s * (1.5 + math.sin(2 * math.pi * freq * t)))

    run = servo(plant, v_ref, dt, 0.3)
    t, v, f = run["t"], run["v"][:, 0], run["f"][:, 0]
    last = t >= 0.2
    phase = (2 * np.pi * freq * t) % (2 * np.pi)
    near = np.abs(v - 1.5 * v_s) < 0.05 * v_s
    accel = last & near & ((phase < 0.5) | (phase > 2 * np.pi - 0.5))
    decel = last & near & (np.abs(phase - np.pi) < 0.5)
    lag = f[accel].mean() - f[decel].mean()
    if law == "lugre":
        assert lag > 0.2  # [N]
        ode = lugre_ode_force(params, t, v)
        np.testing.assert_allclose(f[last], ode[last], atol=0.03)
    else:
        assert abs(lag) < 0.05
        np.testing.assert_allclose(f[last], steady_force(params, run["v"][last], 0 * run["c"][last])
                                   [:, 0], atol=0.05)


# -- break-away -------------------------------------------------------------------------------
@pytest.mark.parametrize("law", LAWS)
def test_breakaway_force_is_each_carriages_static_level(law):
    """A slow force ramp breaks each carriage away at its own F_s, in its own direction.

    Karnopp–Stribeck breaks away exactly at F_s (within the ramp's step); LuGre creeps ever
    faster as the force nears F_s and slides a little before it (2–4 % at 2 N/s).
    """
    params = PlantParams(friction_law=law, backlash=FREE, **SPREAD)
    p = per_carriage(params)
    plant = StagePlant(params=params)
    # Karnopp carriages are exactly still until they break away; LuGre ones pre-slide µm
    rate, travel = (10.0, 0.0) if law == "stribeck" else (2.0, 20e-6)  # [N/s], [m]
    dt = 1e-3
    broke = np.full(4, np.nan)
    for k in range(round(12.0 / rate / dt)):
        u = DIRECTION * rate * k * dt * np.isnan(broke)  # let go of a carriage once it slid
        state = plant.step(u, dt)
        moved = (np.abs(state.carriage) > travel) & np.isnan(broke)
        broke[moved] = np.abs(u[moved])
    ratio = broke / (p["fs"] * np.where(DIRECTION < 0, p["neg"], 1.0))
    if law == "stribeck":
        np.testing.assert_allclose(ratio, 1.0, rtol=0.005)
    else:
        assert np.all((ratio > 0.96) & (ratio <= 1.0)), ratio


# -- asymmetry and ripple reach their carriage ------------------------------------------------
@pytest.mark.parametrize("law", LAWS)
def test_ripple_and_asymmetry_follow_each_carriage(law):
    """Sliding 1.5 mm at 2 mm/s: F = dir·ratio·F_c·(1 + A sin(2πc/λ + φ_i)) + σ2 v per carriage."""
    params = PlantParams(friction_law=law, backlash=FREE, friction_ripple=0.2,
                         friction_ripple_wavelength=0.4e-3,
                         friction_ripple_phase=(0.0, 1.0, 2.0, 3.0), **SPREAD)
    plant = StagePlant(params=params)
    v = 2e-3 * DIRECTION
    run = servo(plant, lambda t: v, 0.5e-3, 0.75, carriage=-0.75e-3 * DIRECTION)
    keep = run["t"] > 0.02
    expected = steady_force(params, run["v"][keep], run["c"][keep])
    assert np.ptp(expected[:, 0]) > 1.5  # the ripple is seen
    np.testing.assert_allclose(run["f"][keep], expected, atol=0.05)


# -- stability --------------------------------------------------------------------------------
def test_lugre_plant_is_stable_in_closed_loop_and_at_rest():
    """LuGre on the coupled stage: a PD move and a hold stay finite, bristles within F_s/σ0."""
    params = PlantParams(friction_law="lugre")
    plant = StagePlant(params=params)
    stage = plant.stage
    q_ref = stage.inverse(Pose2D(0.5e-3, -0.2e-3, 1e-3))
    state = plant.state
    prev = state.encoders
    bound = params.friction_static / params.lugre_sigma0
    for k in range(3000):
        enc = state.encoders
        u = 5e5 * (q_ref - enc) - 1000 * (enc - prev) / 1e-3 if k < 1500 else np.zeros(4)
        state = plant.step(u)
        prev = enc
        assert np.all(np.abs(state.friction_state) <= bound * (1 + 1e-9))
    assert np.all(np.isfinite(state.carriage)) and not state.stop_hit.any()
    assert np.abs(state.carriage - q_ref).max() < 5e-6  # it got there and stays
    assert np.abs(state.carriage_velocity).max() < 1e-6


@pytest.mark.parametrize("law", LAWS)
def test_unforced_energy_never_grows(law):
    """With no input the energy (with the bristle springs for LuGre) decreases every period."""
    plant = StagePlant(params=PlantParams(friction_law=law))
    plant.reset(carriage_velocity=[5e-3, -3e-3, 2e-3, -1e-3], velocity=[1e-3, 0.0, 0.0])
    energy = [plant.energy()]
    for _ in range(300):
        state = plant.step(np.zeros(4))
        energy.append(plant.energy())
    e = np.array(energy)
    assert np.all(np.diff(e) <= 1e-12 * e[0])
    assert e[-1] < 0.05 * e[0] and np.all(np.isfinite(state.carriage))


def test_lugre_kick_is_stable_at_long_substeps():
    """The implicit bristle update stays bounded with sub-steps 50× the default."""
    base = StagePlant(params=PlantParams(friction_law="lugre", backlash=FREE))
    plant = StagePlant(params=base.params, substep=50 * base.substep)
    for k in range(2000):
        state = plant.step([20.0 * math.sin(2 * math.pi * k / 200), 0, 0, 0])
    assert abs(state.friction_state[0]) <= 7.0 / 1e7 * (1 + 1e-9)
    assert abs(state.carriage_velocity[0]) < 0.1


# -- parameters -------------------------------------------------------------------------------
@pytest.mark.parametrize("override", [
    {"friction_law": "coulomb"}, {"friction_law": 1.0}, {"lugre_sigma0": 0.0},
    {"lugre_sigma1": -1.0}, {"coulomb_scale": (1.0, 1.0, 0.0, 1.0)},
    {"viscous_scale": (1.0, 1.0, 1.0)}, {"stribeck_velocity_scale": 2.0},
    {"lugre_sigma0_scale": (1, 1, 1, True)}, {"friction_negative_ratio": (1, -1, 1, 1)},
    {"friction_ripple": 1.0}, {"friction_ripple": -0.1}, {"friction_ripple_wavelength": 0.0},
    {"friction_ripple_phase": (0, 0, math.inf, 0)}, {"static_scale": (1.0, 0.7, 1.0, 1.0)},
])
def test_bad_friction_parameters_are_refused(override):
    """Each new friction field refuses bad values with a ParameterError naming it."""
    with pytest.raises(ParameterError, match=next(iter(override))):
        PlantParams(**override)


def test_friction_state_only_under_lugre():
    """StagePlant.reset takes bristle deflections under LuGre and refuses them under Stribeck."""
    lugre = free_plant("lugre")
    assert lugre.reset(friction_state=[1e-7, 0, 0, -1e-7]).friction_state[0] == 1e-7
    with pytest.raises(InputError, match="friction_state"):
        free_plant("stribeck").reset(friction_state=[1e-7, 0, 0, 0])


def test_with_friction_scales_every_lugre_force():
    """with_friction(2) doubles the LuGre friction of the same motion (σ0, σ1 scale too)."""
    forces = []
    for factor in (1.0, 2.0):
        params = PlantParams(friction_law="lugre", backlash=FREE).with_friction(factor)
        run = servo(StagePlant(params=params),
                    lambda t: np.full(4, 1e-4 * (1 + math.sin(60 * t))), 25e-6, 0.05)
        forces.append(run["f"][100:, 0])
    np.testing.assert_allclose(forces[1], 2 * forces[0], rtol=0.02, atol=0.02)


# -- the family -------------------------------------------------------------------------------
def test_default_variant_changes_nothing():
    """FrictionVariant() applied to PlantParams() gives PlantParams() back."""
    assert FrictionVariant().apply(PlantParams()) == PlantParams()
    assert FrictionVariant().apply(PlantParams(backlash=1e-6)) == PlantParams(backlash=1e-6)


def test_draws_stay_in_the_family():
    """200 draws: both laws, factors within ±30 %, F_s ≥ F_c per carriage, valid plants."""
    nominal = PlantParams()
    laws = set()
    for seed in range(200):
        v = draw_friction(np.random.default_rng(seed))
        laws.add(v.law)
        for name in ("coulomb", "viscous", "stribeck_velocity", "sigma0", "sigma1"):
            assert all(0.7 <= x <= 1.3 for x in getattr(v, name)), name
        assert all(0.9 <= x <= 1.1 for x in v.negative_ratio)
        assert 0.0 <= v.ripple <= 0.05 and 1e-3 <= v.ripple_wavelength <= 10e-3
        p = per_carriage(v.apply(nominal))
        assert np.all(p["fs"] >= p["fc"])
    assert laws == {"stribeck", "lugre"}


def test_draw_is_seeded_and_round_trips():
    """The same seed gives the same variant; to_dict/from_dict give it back."""
    a, b = draw_friction(7), draw_friction(np.random.default_rng(7))
    assert a == b and draw_friction(8) != a
    assert FrictionVariant.from_dict(a.to_dict()) == a
    plant = a.apply(PlantParams())
    assert plant.friction_law == a.law and plant.coulomb_scale == a.coulomb
    with pytest.raises(ParameterError, match="unknown"):
        FrictionVariant.from_dict({"laww": "lugre"})
    with pytest.raises(ParameterError, match="spread"):
        draw_friction(0, spread=1.0)
    assert draw_friction(0, lugre_share=1.0).law == "lugre"
    assert draw_friction(0, lugre_share=0.0).law == "stribeck"
