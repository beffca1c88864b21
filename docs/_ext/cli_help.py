"""``.. cli-help:: module:function``: the ``--help`` of a command and of each subcommand.

The function returns an :class:`argparse.ArgumentParser`; the subcommands are read from its
subparsers when the docs are built, so a new subcommand appears without editing the docs.
"""

from __future__ import annotations

import argparse
import functools
import importlib
from collections.abc import Iterator
from typing import Any

from docutils import nodes
from sphinx.util.docutils import SphinxDirective

WIDTH = 92  # help text wrapped as on a terminal this wide


def commands(parser: argparse.ArgumentParser) -> Iterator[argparse.ArgumentParser]:
    """The parser, then every subcommand's parser, depth first."""
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield from commands(sub)


def help_text(parser: argparse.ArgumentParser) -> str:
    """``parser``'s ``--help``, wrapped at :data:`WIDTH` whatever the terminal."""
    parser.formatter_class = functools.partial(parser.formatter_class, width=WIDTH)
    return parser.format_help()


class CliHelp(SphinxDirective):
    """One section per command with its help as a literal block."""

    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        """Import the parser factory, and render each command's help."""
        module, _, function = self.arguments[0].partition(":")
        parser = getattr(importlib.import_module(module), function)()
        lines: list[str] = []
        for command in commands(parser):
            lines += [command.prog, "-" * len(command.prog), "", ".. code-block:: text", ""]
            lines += [f"   {line}".rstrip() for line in help_text(command).splitlines()]
            lines.append("")
        return self.parse_text_to_nodes("\n".join(lines), allow_section_headings=True)


def setup(app: Any) -> dict[str, Any]:
    """Register the directive."""
    app.add_directive("cli-help", CliHelp)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
