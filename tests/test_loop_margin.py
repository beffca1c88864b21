"""The task-loop margin measurement: the envelope fit, the continuous design, the plant."""

import math

import numpy as np
import pytest

from visalign_opt.control.analysis import envelope_growth, growth_per_step, hold_step_error


@pytest.mark.parametrize("factor", [0.9, 0.97, 1.0, 1.03])
def test_envelope_growth_recovers_a_known_factor(factor):
    """An oscillation with envelope factorᵏ (phase drifting, so peaks fall between samples)."""
    k = np.arange(300)
    err = 1e-9 * factor**k * np.cos(0.9 * k + 0.3)
    assert math.isclose(envelope_growth(err), factor, rel_tol=0, abs_tol=2e-3)


def test_slow_loop_follows_the_continuous_triple_pole():
    """At 10 Hz (ωT = 0.06) the step error is the design's −(1 + ωt − ω²t²)·e^(−ωt).

    The reference steps with no feed-forward, so x/r = (Kp s + Ki)/(s + ω)³ and the error
    r − x has the Laplace transform s(s + 3ω)/(s + ω)³ per unit step.
    """
    w = 2 * math.pi * 10.0
    t = np.arange(1, 301) * 1e-3
    design = -(1 + w * t - (w * t) ** 2) * np.exp(-w * t) * 1e-9
    err = hold_step_error(10.0, duration=t.size * 1e-3)
    assert np.max(np.abs(err - design)) < 0.075e-9  # 0.065 nm measured; sampling, limbs


def test_loop_past_the_margin_grows_on_the_plant():
    """At 70 Hz the raw error grows tenfold and the measured factor exceeds 1."""
    err = np.abs(hold_step_error(70.0, duration=0.15))
    assert np.max(err[100:]) > 10 * np.max(err[:10])
    assert growth_per_step(70.0, duration=0.1) > 1.0
