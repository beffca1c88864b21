"""Simulated hardware: the 4PPR stage plant, its drives' delay, process forces, the cameras."""

from __future__ import annotations

from .._lazy import lazy_getattr
from ..params import PlantParams as PlantParams

_LAZY = {
    "StagePlant": "plant",
    "CommandDelay": "delay",
    "ProcessForce": "disturbance",
    "PlantState": "plant",
    "Scene": "scene",
    "Capture": "scene",
    "MujocoStage": "mujoco_model",
    "build_mjcf": "mujoco_model",
    "FrictionVariant": "friction",
    "draw_friction": "friction",
}

__getattr__ = lazy_getattr(__name__, _LAZY)


__all__ = sorted([*_LAZY, "PlantParams"])
