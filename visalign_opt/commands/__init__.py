"""Subcommands of the ``visalign`` CLI, one module each (``configure`` + ``run``)."""
