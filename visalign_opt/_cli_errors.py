"""Command-line error handling shared by ``visalign`` and the repository's scripts.

One policy for every entry point (the ``visalign`` subcommands, ``experiments/*.py`` and
``benchmarks/*.py``):

- a bad argument is refused while the arguments are parsed, in one line on stderr that names
  it (``PROG: error: argument --n: must be an integer >= 1, got '-5'``), exit status 2;
  output paths (``--json``, ``--overlay``, ``--out``, ``--plots``, ``--results``) are
  checked then too, before any work starts;
- a library error (:class:`~visalign_opt.exceptions.VisalignError`) or an OS error while
  reading or writing files is one line on stderr, exit status 2; a failed alignment
  (:class:`~visalign_opt.exceptions.AlignmentFailed`) exits 1;
- anything else is a bug: one line naming the exception, exit status
  :data:`EXIT_INTERNAL`;
- ``--debug`` adds the traceback to any of these.

Scripts use it as::

    @cli_main("monte_carlo.py")
    def main(argv=None) -> int:
        parser = ArgumentParser(description=__doc__)
        parser.add_argument("--n", type=positive_int, default=1000)
        ...
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import os
import sys
import traceback
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

from . import _validate
from .exceptions import AlignmentFailed, VisalignError

#: exit status of a run whose alignment (or detection) failed
EXIT_FAILED = 1
#: exit status of a bad argument or a library error
EXIT_ERROR = 2
#: exit status of an unexpected exception (a bug; ``--debug`` shows where)
EXIT_INTERNAL = 70
#: exit status after Ctrl-C
EXIT_INTERRUPTED = 130

_F = TypeVar("_F", bound=Callable[..., Any])


def one_line(text: object) -> str:
    """``text`` with all whitespace runs (newlines included) collapsed to single spaces."""
    return " ".join(str(text).split())


class ArgumentParser(argparse.ArgumentParser):
    """:class:`argparse.ArgumentParser` with one-line errors and a ``--debug`` flag.

    Args:
        *args: as for :class:`argparse.ArgumentParser`.
        debug_flag: add ``--debug`` (show tracebacks); subcommand parsers add it with a
            suppressed default so that ``visalign --debug CMD`` and ``visalign CMD --debug``
            both work.
        **kwargs: as for :class:`argparse.ArgumentParser`.
    """

    def __init__(self, *args: Any, debug_flag: bool | str = True, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if debug_flag:
            self.add_argument("--debug", action="store_true",
                              default=argparse.SUPPRESS if debug_flag == "suppress" else False,
                              help="show the full traceback of an error")

    def error(self, message: str) -> Any:  # noqa: D102 - argparse's hook
        self.exit(EXIT_ERROR, f"{self.prog}: error: {one_line(message)} (see --help)\n")


def report(prog: str, err: BaseException, *, debug: bool) -> int:
    """Print ``err`` as one line on stderr (after its traceback with ``debug``); the status."""
    if debug:
        traceback.print_exception(type(err), err, err.__traceback__, file=sys.stderr)
    if isinstance(err, AlignmentFailed):
        print(f"{prog}: {one_line(err)}", file=sys.stderr)
        return EXIT_FAILED
    if isinstance(err, VisalignError):
        print(f"{prog}: error: {one_line(err)}", file=sys.stderr)
        return EXIT_ERROR
    if isinstance(err, OSError):
        where = f" {err.filename}" if getattr(err, "filename", None) else ""
        print(f"{prog}: error: cannot access{where}: {one_line(err.strerror or err)}",
              file=sys.stderr)
        return EXIT_ERROR
    if isinstance(err, KeyboardInterrupt):
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    hint = "" if debug else " (run with --debug for the traceback)"
    print(f"{prog}: internal error: {type(err).__name__}: {one_line(err)}{hint}",
          file=sys.stderr)
    return EXIT_INTERNAL


def guarded(prog: str, run: Callable[[], int | None], *, debug: bool = False) -> int:
    """Run ``run()`` and return its exit status; an exception becomes one line (see module).

    ``SystemExit`` (``--help``, ``--version``, a parse error) passes through unchanged.
    """
    try:
        return int(run() or 0)
    except (Exception, KeyboardInterrupt) as err:
        return report(prog, err, debug=debug)


def wants_debug(argv: Sequence[str] | None) -> bool:
    """True when ``--debug`` is among the arguments (``sys.argv[1:]`` when None)."""
    args = sys.argv[1:] if argv is None else argv
    try:
        return "--debug" in list(args)
    except TypeError:
        return False


def cli_main(prog: str) -> Callable[[_F], _F]:
    """Decorate a script's ``main(argv=None) -> int`` with this module's error policy.

    Args:
        prog: the name used in the error line (``"monte_carlo.py"``).
    """

    def decorate(main: _F) -> _F:
        @functools.wraps(main)
        def wrapper(argv: Sequence[str] | None = None) -> int:
            return guarded(prog, lambda: main(argv), debug=wants_debug(argv))

        return wrapper  # type: ignore[return-value]

    return decorate


# -- argument types: each raises ArgumentTypeError, which argparse reports with the flag -------
def _wrap(check: Callable[[str], Any]) -> Callable[[str], Any]:
    @functools.wraps(check)
    def convert(text: str) -> Any:
        try:
            return check(text)
        except (VisalignError, ValueError, TypeError, OverflowError) as err:
            # the argparse prefix names the option: drop the internal name of the value
            msg = one_line(err).removeprefix("value: ").removeprefix("value ")
            named = "got" in msg or (len(text) > 2 and text in msg)  # paths quote themselves
            raise argparse.ArgumentTypeError(msg if named else f"{msg}, got {text!r}") from None

    return convert


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ValueError("must be a number") from None


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise ValueError("must be an integer") from None


@_wrap
def finite_float(text: str) -> float:
    """A finite number."""
    return _validate.finite(_number(text), "value")


@_wrap
def positive_float(text: str) -> float:
    """A finite number > 0."""
    return _validate.positive(_number(text), "value")


@_wrap
def nonnegative_float(text: str) -> float:
    """A finite number >= 0."""
    return _validate.positive(_number(text), "value", allow_zero=True)


@_wrap
def positive_int(text: str) -> int:
    """An integer >= 1."""
    return _validate.integer(_int(text), "value", minimum=1)


def int_in(lo: int, hi: int) -> Callable[[str], int]:
    """An argument type: an integer in [lo, hi]."""

    @_wrap
    def convert(text: str) -> int:
        return _validate.integer(_int(text), "value", minimum=lo, maximum=hi)

    convert.__name__ = f"integer in [{lo}, {hi}]"
    return convert


@_wrap
def nonnegative_int(text: str) -> int:
    """An integer >= 0."""
    return _validate.integer(_int(text), "value", minimum=0)


@_wrap
def seed_int(text: str) -> int:
    """A random seed: an integer in [0, 2**63 - 1]."""
    value = _int(text)
    if not 0 <= value <= _validate.MAX_SEED:
        raise ValueError("must be an integer >= 0 (a random seed)")
    return value


@_wrap
def n_jobs_int(text: str) -> int:
    """Number of joblib workers: an integer >= 1, or negative (-1: all cores); not 0."""
    n = _validate.integer(_int(text), "value", minimum=-1024, maximum=1024)
    if n == 0:
        raise ValueError("must be >= 1, or negative (-1: all cores)")
    return n


@_wrap
def joblib_backend(text: str) -> str:
    """A registered joblib backend name (loky, threading, ..., ray); Dask goes by --scheduler."""
    from joblib.parallel import BACKENDS

    from .sweep import RAY_BACKEND

    if text == "dask":
        raise ValueError("for Dask give --scheduler local or --scheduler ADDRESS")
    names = sorted({*BACKENDS, RAY_BACKEND})
    if text not in names:
        raise ValueError(f"must be one of {', '.join(names)} (for Dask: --scheduler)")
    return text


@_wrap
def output_file(text: str) -> str:
    """A file name that can be written (see :func:`visalign_opt._validate.output_path`)."""
    _validate.output_path(text, "value")
    return text


@_wrap
def output_dir(text: str) -> str:
    """A folder that can be created or written to."""
    _validate.output_path(text, "value", kind="dir")
    return text


@_wrap
def output_image(text: str) -> str:
    """An image file name (``.png``, ``.tif``, ``.tiff``, ``.bmp``) that can be written."""
    _validate.output_path(text, "value", suffixes=(".png", ".tif", ".tiff", ".bmp"))
    return text


@contextlib.contextmanager
def native_stderr_silenced() -> Iterator[None]:
    """Send what native libraries print to file descriptor 2 to the null device meanwhile.

    Image codecs (libpng: "libpng error: Read Error") write their complaints about a corrupt
    file straight to the process's stderr, beside the one-line error this module prints.
    For the command line only (it redirects the whole process's descriptor 2); Python's own
    ``sys.stderr`` object is not touched.
    """
    try:
        saved = os.dup(2)
        null = os.open(os.devnull, os.O_WRONLY)
    except OSError:  # no descriptor 2 (embedded interpreters): nothing to silence
        yield
        return
    try:
        sys.stderr.flush()
        os.dup2(null, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(null)


def check_output(path: object, option: str, *, kind: str = "file") -> None:
    """Check an output path chosen after parsing (a script's default), naming ``option``.

    Raises:
        InputError: the path cannot be written.
    """
    _validate.output_path(path, option, kind=kind)


__all__ = ["EXIT_ERROR", "EXIT_FAILED", "EXIT_INTERNAL", "EXIT_INTERRUPTED", "ArgumentParser",
           "check_output", "cli_main", "finite_float", "guarded", "int_in", "joblib_backend",
           "n_jobs_int", "native_stderr_silenced", "nonnegative_float", "nonnegative_int",
           "one_line", "output_dir",
           "output_file", "output_image", "positive_float", "positive_int", "report", "seed_int",
           "wants_debug"]
