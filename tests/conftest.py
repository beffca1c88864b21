"""Shared fixtures and closed-loop helpers: seeded generators, the paper's stage, the plant.

Also how the suite shares the machine's cores (pytest-xdist, ``-n auto --dist loadgroup`` in
``pyproject.toml``): how many workers, which tests stay together on one worker, and the order
the tests are handed out in (see :func:`pytest_collection_modifyitems`).
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest

from visalign_opt import paper_stage
from visalign_opt.params import PlantParams
from visalign_opt.sim.delay import CommandDelay
from visalign_opt.sim.plant import StagePlant
from visalign_opt.stage import Stage

BASE_ERROR = [[50e-6, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]  # 50 µm on U's base point [m]

#: At most this many workers for ``-n auto``: past it the run is as long as its longest
#: test (a benchmark script), and each worker costs its own imports and memory.
MAX_WORKERS = 8
#: Fixture scopes that tie a module's tests together (built once, used in the module's order).
_SHARED_SCOPES = {"module", "class", "package"}


def pytest_xdist_auto_num_workers(config: pytest.Config) -> int | None:
    """``-n auto``: one worker per CPU this process may use (logical CPUs), at most 8.

    xdist's own count is the physical cores, which is 1 on a 2-vCPU machine with two threads
    per core. One test file on the command line runs in this process (0 workers): starting
    the workers would cost more than they save. ``PYTEST_XDIST_AUTO_NUM_WORKERS`` still wins
    (None hands over to xdist).
    """
    if os.environ.get("PYTEST_XDIST_AUTO_NUM_WORKERS"):
        return None
    paths = {str(arg).split("::", 1)[0] for arg in config.args}
    if len(paths) == 1 and os.path.isfile(paths.pop()):
        return 0
    usable = (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
              else os.cpu_count() or 1)
    return max(1, min(usable, MAX_WORKERS))


def _shares_a_fixture(item: pytest.Item) -> bool:
    """Whether the test uses a fixture of module (or class, package) scope."""
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return False
    return any(defs[-1].scope in _SHARED_SCOPES for defs in info.name2fixturedefs.values())


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Group the tests of modules with shared fixtures; hand out the slow tests first.

    - A module one of whose tests uses a module-scoped fixture (a built documentation, a
      recorded run, a running server, a planner) runs on one worker, in its own order: the
      fixture is built once, never twice at the same time (the docs build writes into the
      source tree), and its tests see it as they do in one process.
    - Order: tests marked ``slow`` (and the whole module of a grouped one) first, then the
      grouped modules, then the rest, each in collection order. The long tests start while
      the short ones remain to fill in around them, so the workers end together.
    """
    by_module: dict[str, list[pytest.Item]] = {}
    for item in items:
        by_module.setdefault(item.nodeid.split("::", 1)[0], []).append(item)
    tier: dict[str, int] = {}
    for module, members in by_module.items():
        slow = [item.get_closest_marker("slow") is not None for item in members]
        if any(_shares_a_fixture(item) for item in members):
            for item in members:
                item.add_marker(pytest.mark.xdist_group(module))
                tier[item.nodeid] = 0 if any(slow) else 1
        else:
            for item, is_slow in zip(members, slow, strict=True):
                tier[item.nodeid] = 0 if is_slow else 2
    items.sort(key=lambda item: tier[item.nodeid])  # stable: collection order within a tier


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
