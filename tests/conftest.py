"""Shared fixtures: seeded generators and the paper's stage."""

from __future__ import annotations

import numpy as np
import pytest

from visalign_opt import paper_stage


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded generator: tests are reproducible."""
    return np.random.default_rng(20051001)


@pytest.fixture
def stage():
    """The paper's 4PPR stage, h = 0.15 m, ±3 mm stroke."""
    return paper_stage()
