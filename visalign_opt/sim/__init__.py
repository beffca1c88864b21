"""Simulated hardware: the 4PPR stage plant and the two-camera scene."""

from __future__ import annotations

import importlib
from typing import Any

from .params import PlantParams as PlantParams

_LAZY = {
    "StagePlant": "plant",
    "PlantState": "plant",
    "Scene": "scene",
    "Capture": "scene",
    "MujocoStage": "mujoco_model",
    "build_mjcf": "mujoco_model",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = sorted([*_LAZY, "PlantParams"])
