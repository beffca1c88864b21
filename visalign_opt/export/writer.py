"""Write a controller set-up as a self-contained C99 folder.

:func:`export_controller` writes the step's sources (:func:`step_sources`: the documented
header ``visalign_step.h`` with the ``va_params`` declaration, the logic ``visalign_step.c``,
a port of the Python kernels kept as templates beside this module, and the structural
constants ``visalign_config.h``; the same for every set-up), the set-up's numbers as the
filled initializer ``va_default_params`` in ``visalign_params.c`` (read from the Python
objects by :mod:`.config`), the test-vector harness ``va_replay.c``, a ``Makefile`` and, when
given, the test vectors ``vectors.txt``.
"""

from __future__ import annotations

import os
from pathlib import Path

from .._validate import output_path
from ..exceptions import ParameterError
from .build import PARAMS_SOURCE
from .config import controller_params, structural_header
from .params import params_source, struct_declaration
from .vectors import TestVectors

#: the hand-written C files copied into every export
TEMPLATES = ("visalign_step.h", "visalign_step.c", "va_replay.c", "Makefile")
#: where they live in the package
TEMPLATE_DIR = Path(__file__).parent / "c"
#: the line of the header template that the ``va_params`` declaration replaces
PARAMS_MARK = "/* @VA_PARAMS@ */"


def step_sources() -> dict[str, str]:
    """The sources of the step itself (name → text): the same for every set-up.

    The header (with the ``va_params`` declaration made from
    :data:`~visalign_opt.export.params.FIELDS`), the logic and the structural constants;
    what the shared library is compiled from.
    """
    header = (TEMPLATE_DIR / "visalign_step.h").read_text()
    if header.count(PARAMS_MARK) != 1:  # the template and this module belong together
        raise RuntimeError(f"visalign_step.h must hold {PARAMS_MARK} once")
    return {"visalign_step.h": header.replace(PARAMS_MARK, struct_declaration()),
            "visalign_step.c": (TEMPLATE_DIR / "visalign_step.c").read_text(),
            "visalign_config.h": structural_header()}


def render(controller: object, title: str = "") -> dict[str, str]:
    """The export's file names and texts (the step, its harness and the set-up's numbers)."""
    if not isinstance(title, str):
        raise ParameterError(f"title must be a string, got {type(title).__name__}",
                             name="title")
    values = controller_params(controller)  # type: ignore[arg-type]
    title = title or f"{type(controller).__name__}, dt {values['dt']} s"
    files = step_sources()
    for name in TEMPLATES:
        files.setdefault(name, (TEMPLATE_DIR / name).read_text())
    files[PARAMS_SOURCE] = params_source(values, title)
    return files


def export_controller(controller: object, folder: str | os.PathLike[str], *,
                      vectors: TestVectors | None = None, title: str = "") -> Path:
    """Write ``controller``'s step as C99 into ``folder`` (created; files overwritten).

    Args:
        controller: a :class:`~visalign_opt.control.RedundantQPController` (four drives, or
            three with one failed) or a joint-PID baseline
            (:class:`~visalign_opt.control.ThreeAxisPID`,
            :class:`~visalign_opt.control.FourAxisPID`), on the paper stage.
        folder: the output folder.
        vectors: recorded test vectors (:class:`~visalign_opt.export.VectorRecorder`) to
            write as ``vectors.txt`` (``make test`` replays them); none by default.
        title: one line describing the set-up, written into ``visalign_params.c``.

    Returns:
        The folder.

    Raises:
        ParameterError: a controller the C step does not cover, or ``vectors`` of the wrong
            type.
        InputError: a ``folder`` that cannot be written (not a path, a file, read-only).
    """
    if vectors is not None and not isinstance(vectors, TestVectors):
        raise ParameterError(f"vectors must be TestVectors, got {type(vectors).__name__}",
                             name="vectors")
    out = output_path(folder, "folder", kind="dir")
    files = render(controller, title)
    out.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (out / name).write_text(text)
    if vectors is not None:
        vectors.write(out / "vectors.txt")
    return out


__all__ = ["PARAMS_MARK", "TEMPLATES", "TEMPLATE_DIR", "export_controller",
           "render", "step_sources"]
