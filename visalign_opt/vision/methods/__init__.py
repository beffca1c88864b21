"""The detection methods, one class each, behind a name → class registry.

:data:`REGISTRY` maps every name in :data:`~visalign_opt.vision.result.METHODS` to its
:class:`~visalign_opt.vision.methods.base.DetectionMethod` subclass;
:class:`~visalign_opt.vision.detect.MarkDetector` looks the method up here. A new method is
a new module with one subclass, added to the registry below.
"""

from __future__ import annotations

from ..result import METHODS
from .base import DetectionMethod
from .baselines import NCC, HoughRing, NCCRotated, PointCorrelation
from .paper import PaperMethod
from .subpixel import SubpixelMethod

#: method name → its class, in :data:`~visalign_opt.vision.result.METHODS` order
REGISTRY: dict[str, type[DetectionMethod]] = {
    cls.name: cls
    for cls in (SubpixelMethod, PaperMethod, NCC, NCCRotated, PointCorrelation, HoughRing)
}

__all__ = ["DetectionMethod", "HoughRing", "METHODS", "NCC", "NCCRotated", "PaperMethod",
           "PointCorrelation", "REGISTRY", "SubpixelMethod"]
