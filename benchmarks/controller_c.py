"""The controller step in C beside the Python step, on the same closed-loop input.

The paper world is aligned ``RUNS`` times with the Python ``RedundantQPController`` (the
recipe ``qp4``, commissioned, 0.25 ms, one period of delay), after one warm-up alignment;
every ``step`` is timed inside the running loop (median, p99.9, worst). One more alignment
is recorded step by step (:class:`~visalign_opt.export.VectorRecorder`); the set-up is exported
(:func:`~visalign_opt.export.export_controller`), built with the system compiler under
``-std=c99 -Wall -Wextra -Werror -O2`` and its harness ``va_replay`` first checks the C step
against every recorded step (same codes, forces within 1e-9 N + 1e-9 relative), then times
10⁶ calls of ``va_step`` on the recorded input, replayed in a loop (median, p99.99, worst).
For the loop on C, the same alignment with :class:`~visalign_opt.export.CompiledController`
(ctypes) is timed too, ``RUNS`` times, interleaved with the Python runs: what a step costs
from Python, call overhead included, and the wall time of the whole alignment (vision,
planning and the simulated plant included) on either controller.

On a shared machine the tail of the C timings is the operating system's (preemption by
other processes), not the step's; the harness therefore also reports, for each recorded step,
its fastest call over the passes, and the worst of those: the step's own worst cost.

The targets of the issue: C median ≤ 2 µs, p99.99 ≤ 5 µs, worst ≤ 20 µs; ≥ 10× the
Python median and ≥ 20× its worst.

Run ``python benchmarks/controller_c.py [--json PATH] [--fast]``; writes
``results/controller_c_benchmark.json`` by default (``--fast``: one Python run, 10⁴ C steps).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from _common import cli_main, parse_args

from visalign_opt.export import CompiledController, VectorRecorder, build, export_controller
from visalign_opt.export.build import HARNESS
from visalign_opt.reporting import markdown_table, write_json
from visalign_opt.scenarios import STANDARD_SCENARIOS, align_setup, build_setup

DEFAULT_JSON = "results/controller_c_benchmark.json"
RUNS = 5
C_STEPS = 1_000_000
#: the issue's targets [µs] and speed-ups
TARGETS = {"median_us": 2.0, "p9999_us": 5.0, "worst_us": 20.0, "speedup_median": 10.0,
           "speedup_worst": 20.0}


def _step_times(result) -> np.ndarray:
    """Every controller step's wall time in one alignment (moves and the hold) [s]."""
    parts = [c.traces.step_time for c in result.cycles if c.traces is not None]
    if result.hold is not None:
        parts.append(result.hold.step_time)
    return np.concatenate(parts)


def _row(name: str, times_s: np.ndarray, tail: float) -> dict:
    us = times_s * 1e6
    return {"step": name, "n": int(us.size), "median_us": float(np.median(us)),
            "tail": f"p{tail * 100:g}", "tail_us": float(np.quantile(us, tail)),
            "worst_us": float(us.max())}


def _aligned(scenario: object, compiled: bool) -> tuple[np.ndarray, float]:
    """One alignment on the Python or the compiled controller: step times [s], wall time [s]."""
    setup = build_setup(scenario, "qp4")  # type: ignore[arg-type]
    if compiled:
        setup = replace(setup, controller=CompiledController(setup.controller))
    t0 = time.perf_counter()
    result = align_setup(setup)
    return _step_times(result), time.perf_counter() - t0


def run(fast: bool = False) -> dict:
    """Time the Python and C steps (see the module docstring); the results."""
    scenario = STANDARD_SCENARIOS[0]
    _aligned(scenario, False)  # warm-ups (kernel cache, planner, detector), not counted
    _aligned(scenario, True)
    python, python_wall, on_c, c_wall = [], [], [], []
    for _ in range(1 if fast else RUNS):  # interleaved: the machine's load hits both alike
        steps, wall = _aligned(scenario, False)
        python.append(steps)
        python_wall.append(wall)
        steps, wall = _aligned(scenario, True)
        on_c.append(steps)
        c_wall.append(wall)
    setup = build_setup(scenario, "qp4")
    recorder = VectorRecorder(setup.controller)
    align_setup(replace(setup, controller=recorder))
    with tempfile.TemporaryDirectory() as tmp:
        folder = export_controller(setup.controller, tmp, vectors=recorder.vectors)
        build(folder)
        n = 10_000 if fast else C_STEPS
        proc = subprocess.run([f"./{HARNESS}", "vectors.txt", "--time", str(n)], cwd=folder,
                              capture_output=True, text=True, check=False)
    harness = json.loads(proc.stdout)
    py = _row("Python RedundantQPController.step, in the loop", np.concatenate(python), 0.999)
    c = {"step": "C va_step, harness", "n": harness["timed_steps"],
         "median_us": harness["median_ns"] * 1e-3, "tail": "p99.99",
         "tail_us": harness["p9999_ns"] * 1e-3, "worst_us": harness["worst_ns"] * 1e-3}
    # the same calls at p99.9, and each recorded step's fastest call over the passes: the
    # step's own cost when the operating system does not interrupt it
    c_detail = {"p999_us": harness["p999_ns"] * 1e-3, "passes": harness["passes"],
                "worst_uninterrupted_us": harness["worst_uninterrupted_ns"] * 1e-3}
    ctypes_row = _row("CompiledController.step (ctypes), in the loop", np.concatenate(on_c),
                      0.999)
    return {
        "rows": [py, c, ctypes_row],
        "equivalence": {k: harness[k] for k in ("steps", "mismatches", "code_mismatches",
                                                 "max_abs_error")},
        "c_detail": c_detail,
        # the whole alignment (vision, planning, the simulated plant, the controller) [s]
        "alignment_wall_s": {"python": float(np.median(python_wall)),
                             "compiled": float(np.median(c_wall))},
        "speedup_median": py["median_us"] / c["median_us"],
        "speedup_worst": py["worst_us"] / c["worst_us"],
        "targets": TARGETS,
        "python_runs": len(python), "scenario": scenario.name, "fast": fast,
    }


@cli_main("controller_c.py")
def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(__doc__.splitlines()[0], argv, default_json=DEFAULT_JSON)
    res = run(args.fast)
    eq = res["equivalence"]
    print(f"## Controller step, paper world ({res['python_runs']} Python alignment(s))\n")
    print(markdown_table(res["rows"], ["step", "n", "median_us", "tail", "tail_us", "worst_us"],
                         ["step", "steps timed", "median [µs]", "tail", "tail [µs]",
                          "worst [µs]"]))
    print(f"\nC vs Python: {res['speedup_median']:.0f}x at the median, "
          f"{res['speedup_worst']:.0f}x at the worst; equivalence over {eq['steps']} recorded "
          f"steps: {eq['mismatches']} mismatches, max force difference "
          f"{eq['max_abs_error']:.1e} N")
    d = res["c_detail"]
    wall = res["alignment_wall_s"]
    print(f"one alignment, wall time (median): Python {wall['python']:.3f} s, on the "
          f"CompiledController {wall['compiled']:.3f} s")
    print(f"C step p99.9 {d['p999_us']:.2f} µs; worst over the recorded steps of each one's "
          f"fastest of {d['passes']} calls {d['worst_uninterrupted_us']:.2f} µs (the tail "
          "beyond is the operating system's: other processes share the cores)")
    out = args.json or DEFAULT_JSON
    write_json(out, res)
    print(f"wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
