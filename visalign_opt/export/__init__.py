"""The controller off the desk: a generated, allocation-free C step of a controller set-up.

The controllers it covers: the redundant QP controller and the joint-PID baselines (one step,
``va_params.kind`` choosing which).

* :func:`export_controller` writes a controller set-up as a self-contained C99 folder
  (:mod:`.writer`; the numbers come from the Python objects, :mod:`.config`, as a runtime
  ``va_params`` block whose one field list is :mod:`.params`);
* :class:`VectorRecorder` / :class:`TestVectors` record the Python controller in the closed
  loop as test vectors the C harness replays (:mod:`.vectors`);
* :func:`build` compiles a folder with the system compiler (:mod:`.build`);
* :class:`CompiledController` runs the loop on the compiled step (:mod:`.compiled`): one
  build serves every set-up, whose numbers it hands over at ``va_init``.
"""

from __future__ import annotations

from .build import BuildError, build, compiler
from .compiled import CompiledController
from .vectors import TestVectors, VectorRecorder
from .writer import export_controller

__all__ = ["BuildError", "CompiledController", "TestVectors", "VectorRecorder", "build", "compiler",
           "export_controller"]
