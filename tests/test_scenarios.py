"""Scenarios: the default is the paper's Fig. 14 start; random worlds keep marks in view."""

from __future__ import annotations

import numpy as np

from visalign_opt import paper_stage
from visalign_opt.scenarios import Scenario, marks_in_view, random_scenarios


def test_default_scenario_is_paper_fig14_start():
    """The default misalignment has IK (U, V, W) = (132.4, −592.6, −1367.6) µm (paper Fig. 14)."""
    q = paper_stage().inverse(Scenario().misalignment) * 1e6
    assert np.allclose(q[:3], [132.4, -592.6, -1367.6], rtol=0, atol=1e-9)


def test_marks_in_view():
    """A panel 1 mm and 0.5° off puts the aligned ring past the 2.4 mm half-height: rejected."""
    assert marks_in_view(Scenario())
    assert not marks_in_view(Scenario(dx=0.0, dy=1e-3, dphi=np.radians(0.5)))
    assert not marks_in_view(Scenario(dx=2.5e-3, dy=0.0, dphi=0.0))


def test_random_scenarios_reproducible_and_in_range():
    """Same seed, same worlds; all within ±1 mm, ±0.5° and in view."""
    a, b = random_scenarios(50, seed=3), random_scenarios(50, seed=3)
    assert a == b and len({s.name for s in a}) == 50
    for s in a:
        assert abs(s.dx) <= 1e-3 and abs(s.dy) <= 1e-3 and abs(s.dphi) <= np.radians(0.5)
        assert marks_in_view(s)


def test_friction_family_worlds():
    """The friction family changes only the guides, and reaches the set-up's true plant.

    Both laws are drawn, the rest of each world is kept and the JSON form round-trips.
    """
    from dataclasses import replace

    from visalign_opt.scenarios import build_setup
    from visalign_opt.sim.friction import FrictionVariant

    plain = random_scenarios(40, seed=2, perturbed=True)
    family = random_scenarios(40, seed=2, perturbed=True, friction_family=True)
    assert {s.friction.law for s in family} == {"stribeck", "lugre"}
    assert all(p.friction == FrictionVariant() for p in plain)
    for p, f in zip(plain, family, strict=True):
        assert replace(f, name=p.name, friction=FrictionVariant()) == p
        assert Scenario.from_dict(f.to_dict()) == f
    lugre = next(s for s in family if s.friction.law == "lugre")
    plant = build_setup(lugre, "qp4").plant
    assert plant.params.friction_law == "lugre"
    assert np.allclose(plant.params.coulomb_scale, lugre.friction.coulomb, rtol=0, atol=0)
