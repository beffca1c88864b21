"""The families of worlds where a fourth axis may pay: their worlds and recipes."""

from __future__ import annotations

import pytest

from visalign_opt.exceptions import ParameterError
from visalign_opt.scenarios import marks_in_view, random_scenarios, recipe
from visalign_opt.worlds import FAMILIES, HEAVY_PLATFORM, family_worlds


def test_family_worlds_keep_the_variant_and_take_the_random_misalignment():
    family = FAMILIES["geometry"]
    worlds = family_worlds(family, 3, seed=2)
    assert len(worlds) == len(family.variants) * 4
    draws = random_scenarios(3, 2)
    for k, variant in enumerate(family.variants):
        mine = worlds[4 * k:4 * k + 4]
        assert mine[0].misalignment == variant.misalignment  # the Fig. 14 start
        for world, draw in zip(mine[1:], draws, strict=True):
            assert (world.dx, world.dy, world.dphi, world.seed) == (draw.dx, draw.dy,
                                                                    draw.dphi, draw.seed)
            assert (world.base_offset_u, world.h_scale) == (variant.base_offset_u,
                                                            variant.h_scale)
        assert all(w.name.startswith(variant.name + " / ") for w in mine)
    assert all(marks_in_view(w) for w in worlds)
    with pytest.raises(ParameterError, match="Family"):
        family_worlds("geometry", 1)


def test_every_family_names_recipes_that_resolve_and_a_failed_drive_is_unpowered():
    for family in FAMILIES.values():
        assert family.variants and all(recipe(r) for r in family.recipes)
    failed = {recipe(r).name: recipe(r) for r in FAMILIES["drive failure"].recipes}
    assert failed["qp4 V failed"].powered == (True, False, True, True)
    assert failed["qp3 V failed"].powered == (True, False, True, False)
    heavy = FAMILIES["payload"].variants[0]
    assert heavy.payload_mass + 8.0 == pytest.approx(HEAVY_PLATFORM)
    assert heavy.plan_to_force_limits


def test_two_drives_left_cannot_run_and_three_still_align():
    """On the same world: V failed on the 4-axis stage aligns; on the 3-axis one it refuses."""
    from visalign_opt.scenarios import run_scenario

    recipes = {recipe(r).name: r for r in FAMILIES["drive failure"].recipes}
    world = FAMILIES["drive failure"].variants[0]
    result, _ = run_scenario(world, recipes["qp4 V failed"], final_hold=0.0)
    assert result.success
    with pytest.raises(ParameterError, match="three are needed"):
        run_scenario(world, recipes["qp3 V failed"])
