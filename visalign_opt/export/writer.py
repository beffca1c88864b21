"""Write a controller set-up as a self-contained C99 folder.

:func:`export_controller` writes the documented header ``visalign_step.h``, the step's source
``visalign_step.c`` (the logic: a port of the Python kernels, kept as templates beside this
module), the set-up's numbers ``visalign_config.h`` / ``visalign_config.inc`` (read from the
Python objects by :mod:`.config`), the test-vector harness ``va_replay.c``, a ``Makefile`` and,
when given, the test vectors ``vectors.txt``.
"""

from __future__ import annotations

import os
from pathlib import Path

from .._validate import output_path
from ..exceptions import ParameterError
from .config import config_header, config_tables, controller_numbers
from .vectors import TestVectors

#: the hand-written C files copied into every export
TEMPLATES = ("visalign_step.h", "visalign_step.c", "va_replay.c", "Makefile")
#: where they live in the package
TEMPLATE_DIR = Path(__file__).parent / "c"


def render(controller: object, title: str = "") -> dict[str, str]:
    """The export's file names and texts (templates and the set-up's numbers)."""
    if not isinstance(title, str):
        raise ParameterError(f"title must be a string, got {type(title).__name__}",
                             name="title")
    numbers = controller_numbers(controller)  # type: ignore[arg-type]
    title = title or f"{type(controller).__name__}, dt {numbers.scalars['VA_DT']} s"
    files = {name: (TEMPLATE_DIR / name).read_text() for name in TEMPLATES}
    files["visalign_config.h"] = config_header(numbers, title)
    files["visalign_config.inc"] = config_tables(numbers)
    return files


def export_controller(controller: object, folder: str | os.PathLike[str], *,
                      vectors: TestVectors | None = None, title: str = "") -> Path:
    """Write ``controller``'s step as C99 into ``folder`` (created; files overwritten).

    Args:
        controller: a :class:`~visalign_opt.control.RedundantQPController` on the paper
            stage (four drives, or three with one failed).
        folder: the output folder.
        vectors: recorded test vectors (:class:`~visalign_opt.export.VectorRecorder`) to
            write as ``vectors.txt`` (``make test`` replays them); none by default.
        title: one line describing the set-up, written into ``visalign_config.h``.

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


__all__ = ["TEMPLATES", "TEMPLATE_DIR", "export_controller", "render"]
