"""Shared fixtures and closed-loop helpers: seeded generators, the paper's stage, the plant."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from visalign_opt import paper_stage
from visalign_opt.params import PlantParams
from visalign_opt.sim.delay import CommandDelay
from visalign_opt.sim.plant import StagePlant
from visalign_opt.stage import Stage

BASE_ERROR = [[50e-6, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]  # 50 µm on U's base point [m]


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded generator: tests are reproducible."""
    return np.random.default_rng(20051001)


@pytest.fixture
def stage():
    """The paper's 4PPR stage, h = 0.15 m, ±3 mm stroke."""
    return paper_stage()


def make_plant(stage: Stage, params: PlantParams, *, friction: float = 1.0,
               three_axis: bool = False, base_error: bool = True) -> CommandDelay:
    """The simulated stage: optional U base error, friction scaled, X optionally unpowered.

    Its drives apply each command one period late (:class:`CommandDelay`), as the
    controllers are designed for.

    Args:
        stage: nominal stage.
        params: nominal plant parameters.
        friction: factor on the Coulomb and static friction [-].
        three_axis: X unpowered.
        base_error: the true stage has :data:`BASE_ERROR` on U's base point.
    """
    plant_params = dataclasses.replace(
        params, friction_coulomb=params.friction_coulomb * friction,
        friction_static=params.friction_static * friction,
        powered=(True, True, True, not three_axis))
    true_stage = stage.perturbed(base_offsets=BASE_ERROR) if base_error else stage
    return CommandDelay(StagePlant(stage, plant_params, true_stage=true_stage), 1)
