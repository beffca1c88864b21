"""CommandDelay: each command reaches the plant whole periods later, and is checked when given."""

from __future__ import annotations

import numpy as np
import pytest

from visalign_opt import InputError
from visalign_opt.sim import CommandDelay, StagePlant

#: a command well inside the force limit [N], so the plant applies it unchanged
FIRST = np.array([1.5, -2.0, 0.25, -0.75])


def test_command_is_applied_whole_periods_late():
    """The command given at period k is the force the plant applies at period k + periods."""
    plant = CommandDelay(StagePlant(), 2)
    commands = [FIRST * (k + 1) for k in range(5)]
    applied = [plant.step(u, 1e-3).u_applied for u in commands]
    np.testing.assert_array_equal(applied[:2], np.zeros((2, 4)))
    np.testing.assert_array_equal(applied[2:], commands[:3])


def test_caller_may_reuse_its_array():
    """The command is copied when given: changing the caller's array afterwards changes nothing."""
    plant = CommandDelay(StagePlant(), 1)
    u = FIRST.copy()
    plant.step(u, 1e-3)
    u[:] = 9.0
    np.testing.assert_array_equal(plant.step(np.zeros(4), 1e-3).u_applied, FIRST)


@pytest.mark.parametrize("u", [
    np.array([0.0, 0.0, np.nan, 0.0]), np.array([np.inf, 0.0, 0.0, 0.0]),
    np.array([0.0, -np.inf, 0.0, 0.0]), np.zeros(3), np.zeros((4, 1)),
    np.full(4, np.nan, dtype=np.float32), [0.0, float("nan"), 0.0, 0.0], "abcd", None])
def test_bad_command_is_refused_when_given(u):
    """NaN, inf, a wrong shape or a non-number raise InputError at once; nothing is queued."""
    plant = CommandDelay(StagePlant(), 1)
    plant.step(FIRST, 1e-3)
    with pytest.raises(InputError, match="u"):
        plant.step(u, 1e-3)
    # the refused command took no period: the one in flight is applied next, then the new one
    np.testing.assert_array_equal(plant.step(np.zeros(4), 1e-3).u_applied, FIRST)
    np.testing.assert_array_equal(plant.step(np.zeros(4), 1e-3).u_applied, np.zeros(4))


def test_finite_command_with_an_overflowing_sum_is_accepted():
    """Finite forces whose sum overflows are a valid command: applied, saturated, a period late."""
    plant = CommandDelay(StagePlant(), 1)
    plant.step(np.array([1e308, 1e308, -1e308, 0.0]), 1e-3)
    limit = plant.params.force_limit
    np.testing.assert_array_equal(plant.step(np.zeros(4), 1e-3).u_applied,
                                  [limit, limit, -limit, 0.0])
