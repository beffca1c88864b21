"""Compile an exported controller folder with the system C compiler.

:func:`compiler` finds the compiler (``CC``, else ``cc``, ``gcc`` or ``clang`` on the path);
:func:`build` compiles the shared library and the test-vector harness with the flags the
generated code is held to (:data:`CFLAGS`), without needing ``make``. The library holds the
step and, when the folder has them, the set-up's numbers (``visalign_params.c``); without
them (the step's sources only, as :class:`~visalign_opt.export.CompiledController` builds it)
it serves any set-up whose ``va_params`` the caller fills.
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
from pathlib import Path

from .._validate import output_path
from ..exceptions import CompilerNotFound, InputError, VisalignError

#: the flags the generated code compiles under without a warning
CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-O2")
LIBRARY = "libvisalign_step.so"
HARNESS = "va_replay"
#: the set-up's numbers in an export (``va_default_params``)
PARAMS_SOURCE = "visalign_params.c"


class BuildError(VisalignError):
    """The C compiler refused the exported code (its output is the message)."""


def compiler() -> list[str]:
    """The C compiler command (``CC`` split like a shell would, or the first one found).

    Raises:
        CompilerNotFound: none on this machine.
    """
    env = os.environ.get("CC")
    if env:
        cmd = shlex.split(env)
        if shutil.which(cmd[0]):
            return cmd
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return [path]
    raise CompilerNotFound("no C compiler found (tried $CC, cc, gcc, clang): install one "
                           "(e.g. apt-get install gcc) or set CC to build the C step")


def _run(cmd: list[str], folder: Path) -> None:
    proc = subprocess.run(cmd, cwd=folder, capture_output=True, text=True, check=False)
    if proc.returncode != 0 or proc.stderr.strip():
        raise BuildError(f"{' '.join(cmd)} failed in {folder.name}:\n{proc.stderr.strip()}")


def build(folder: str | os.PathLike[str], *, harness: bool = True) -> Path:
    """Compile ``folder``'s step into :data:`LIBRARY` (and the harness); the library's path.

    Any compiler message (a warning too: ``-Werror``) fails the build. The harness needs
    the set-up's numbers (:data:`PARAMS_SOURCE`); the library takes them when present.

    Raises:
        InputError: ``folder`` is not a folder holding an export.
        CompilerNotFound: no C compiler.
        BuildError: the compiler refused the code.
    """
    out = output_path(folder, "folder", kind="dir")
    if not (out / "visalign_step.c").is_file():
        raise InputError(f"folder: {out} holds no exported step (visalign_step.c)",
                         name="folder")
    sources = ["visalign_step.c"]
    if (out / PARAMS_SOURCE).is_file():
        sources.append(PARAMS_SOURCE)
    elif harness:
        raise InputError(f"folder: {out} holds no set-up's numbers ({PARAMS_SOURCE}) for the "
                         "harness", name="folder")
    cc = compiler()
    _run([*cc, *CFLAGS, "-fPIC", "-shared", "-o", LIBRARY, *sources, "-lm"], out)
    if harness:
        _run([*cc, *CFLAGS, "-o", HARNESS, "va_replay.c", *sources, "-lm"], out)
    return out / LIBRARY


__all__ = ["CFLAGS", "HARNESS", "LIBRARY", "PARAMS_SOURCE", "BuildError", "build", "compiler"]
