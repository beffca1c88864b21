"""Benchmarks behind ``visalign bench NAME`` and ``experiments/*_benchmark.py``.

Each module has ``main(argv) -> int`` taking ``--json PATH`` and ``--fast``; it prints a
Markdown table and writes JSON. Shared helpers are in :mod:`visalign_opt.bench.report`.
"""
