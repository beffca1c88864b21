"""The operator station's must-reach figures: first frame, real-time factor, updates, abort stop.

Starts ``visalign serve --port 0`` as a subprocess and measures over HTTP, as a browser or a
host sees it:

- time from the process start until the first camera frames are served (the page's preview of
  the world at home) and until the first frames of a run arrive on its event stream — with
  the compiled kernels cached, and with an empty kernel cache (what a fresh install sees);
- a paper-world run with the 4-axis QP at 1× real time: the achieved real-time factor
  (simulated stage and look time over wall time), the event-stream updates per second and the
  camera frames per second per camera while it runs;
- the stop time after an abort over the API (from the simulator's true state), and, on the
  probes directly, aborts at 12 points through the paper world's first move for every
  controller: the true stop time at the station's rest speed (50 µm/s, a fifth of an
  encoder count of limb ringing) and at a stricter 10 µm/s.

Run ``python benchmarks/serve.py [--json PATH] [--fast]``; writes
``results/serve_benchmark.json`` by default. ``--fast`` skips the cold start, the paper's
recipe's live run and the qp4 abort over the API, and aborts each controller once on the probes.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from _common import cli_main, parse_args

from visalign_opt.reporting import markdown_table, write_json

DEFAULT_JSON = "results/serve_benchmark.json"


def start_server(env: dict[str, str]) -> tuple[subprocess.Popen, str, float]:
    """(process, base URL, its start time on perf_counter) of ``visalign serve --port 0``.

    The server's stderr goes to a temporary file (:func:`server_said` reads it).
    """
    t0 = time.perf_counter()
    log = tempfile.TemporaryFile(mode="w+")  # the server's stderr, read if a run fails
    proc = subprocess.Popen([sys.executable, "-m", "visalign_opt.cli", "serve", "--port", "0"],
                            stdout=subprocess.PIPE, stderr=log, text=True, env=env)
    _LOGS[proc.pid] = log
    assert proc.stdout is not None
    line = proc.stdout.readline()
    url = line.split(" at ", 1)[1].split(" ", 1)[0].rstrip("/")
    return proc, url, t0


#: the stderr file of each server started, by process id
_LOGS: dict[int, Any] = {}


def server_said(proc: subprocess.Popen) -> str:
    """The last 2000 characters the server ``proc`` wrote to stderr."""
    log = _LOGS[proc.pid]
    log.seek(0)
    return log.read()[-2000:]


def stop_server(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(20)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    if proc.stdout is not None:
        proc.stdout.close()
    log = _LOGS.pop(proc.pid, None)
    if log is not None:
        log.close()


def follow(client: Any, url: str) -> list[tuple[float, str, dict]]:
    """Every event of a run's stream: (perf_counter time, event, data)."""
    events = []
    with client.stream("GET", url, timeout=120) as stream:
        event = ""
        for line in stream.iter_lines():
            if line.startswith("event: "):
                event = line[7:]
            elif line.startswith("data: "):
                events.append((time.perf_counter(), event, json.loads(line[6:])))
                if event == "end":
                    break
    return events


def first_frames(cold: bool) -> dict[str, Any]:
    """Times from the process start to the first preview frame and the first run frame [s]."""
    import httpx

    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as cache:
        if cold:
            env["NUMBA_CACHE_DIR"] = cache
        proc, url, t0 = start_server(env)
        try:
            with httpx.Client(base_url=url, timeout=120) as client:
                t_listen = time.perf_counter() - t0
                frames = client.post("/api/preview", json={"world": "paper"}).json()["frames"]
                t_preview = time.perf_counter() - t0
                run = client.post("/api/runs", json={"world": "paper", "controller": "qp4"}
                                  ).json()
                events = follow(client, url + run["links"]["events"])
                framed = [t for t, _, d in events if d.get("frames")]
                status = events[-1][2].get("status") if events else None
                if not framed:  # say what the run did instead of a bare StopIteration
                    raise RuntimeError(f"the run streamed no frames: {len(events)} events, "
                                       f"the last {events[-1] if events else None}; the "
                                       f"server said: {server_said(proc)}")
                t_run = framed[0] - t0
        finally:
            stop_server(proc)
    return {"kernel_cache": "empty" if cold else "warm", "listening_s": t_listen,
            "first_preview_frame_s": t_preview, "first_run_frame_s": t_run,
            "preview_frames": len(frames), "run_status": status}


def live_run(client: Any, controller: str) -> dict[str, Any]:
    """A paper-world run at 1× real time: real-time factor, updates and frames per second."""
    run = client.post("/api/runs", json={"world": "paper", "controller": controller,
                                         "speed": 1}).json()
    events = follow(client, client.base_url.join(run["links"]["events"]).__str__())
    state = client.get(run["links"]["state"]).json()
    lane = state["lanes"][0]
    moving = [(t, d) for t, e, d in events if e == "update" and (d.get("samples")
                                                                  or d.get("frames"))]
    span = moving[-1][0] - moving[0][0]
    frames = [f for _, d in moving for f in d.get("frames", []) if f["camera"] == 1]
    gaps = np.diff([t for t, _ in moving])
    return {"controller": controller, "status": state["status"],
            "realtime_factor": lane["realtime_factor"], "wall_s": lane["wall_s"],
            "updates_per_s": (len(moving) - 1) / span, "longest_gap_ms": float(gaps.max() * 1e3),
            "frames_per_s_per_camera": (len(frames) - 1) / span,
            "samples": lane["n_samples"]}


def api_abort(client: Any, controller: str, speed: float) -> dict[str, Any]:
    """Abort a run over the API as soon as its first move starts; the stop from the true state."""
    run = client.post("/api/runs", json={"world": "paper", "controller": controller,
                                         "speed": speed}).json()
    while client.get(run["links"]["state"]).json()["lanes"][0]["phase"] != "move 1":
        time.sleep(0.002)
    client.post(run["links"]["abort"])
    while not (state := client.get(run["links"]["state"]).json())["done"]:
        time.sleep(0.02)
    stop = state["lanes"][0]["stop"]
    return {"controller": controller, "speed": speed, "status": state["status"],
            "aborted_at_s": stop["aborted_at_s"], "speed_at_abort_mm_s":
            stop["speed_at_abort_m_s"] * 1e3, "stop_time_ms": stop["stop_time_s"] * 1e3}


def probe_aborts(n_points: int) -> list[dict[str, Any]]:
    """Aborts at ``n_points`` instants through the first move, per controller."""
    from visalign_opt.loop import track
    from visalign_opt.pose import Pose2D
    from visalign_opt.scenarios import build_setup
    from visalign_opt.station import AbortableController, safe_stop
    from visalign_opt.worlds import paper_world

    world = paper_world(0)
    rows = []
    for name in ("qp4", "qp3", "pid4", "pid3"):
        setup = build_setup(world, name)
        duration = setup.plan(setup.stage, Pose2D(), world.misalignment).duration
        stops, strict, speeds = [], [], []
        for frac in np.linspace(0.02, 1.1, n_points):
            for rest_speed, out in ((5e-5, stops), (1e-5, strict)):
                setup = build_setup(world, name)
                ctrl = AbortableController(setup.controller)
                reference = setup.plan(setup.stage, Pose2D(), world.misalignment)
                k_abort = max(int(frac * duration / ctrl.dt), 1)
                track(setup.plant, ctrl, reference, dt=ctrl.dt, timeout=0.5,
                      on_step=lambda k, ka=k_abort, c=ctrl: k == ka and c.abort())
                if not ctrl.aborted:  # the move ended before: abort at rest
                    ctrl.abort()
                report = safe_stop(setup.plant, ctrl, rest_speed=rest_speed)
                out.append(report.stop_time)
                if rest_speed == 5e-5:
                    speeds.append(report.speed_at_abort)
        rows.append({"controller": name, "move_ms": duration * 1e3, "aborts": n_points,
                     "peak_speed_at_abort_mm_s": max(speeds) * 1e3,
                     "stop_max_ms": max(stops) * 1e3, "stop_median_ms": float(
                         np.median(stops) * 1e3), "stop_max_10um_s_ms": max(strict) * 1e3})
    return rows


@cli_main("serve.py")
def main(argv: Sequence[str] | None = None) -> int:
    import httpx

    args = parse_args(__doc__.splitlines()[0], argv, default_json=DEFAULT_JSON)
    out = Path(args.json or DEFAULT_JSON)
    starts = [first_frames(cold=False)] + ([] if args.fast else [first_frames(cold=True)])
    print("## first frames from the process start\n")
    print(markdown_table(starts, ["kernel_cache", "listening_s", "first_preview_frame_s",
                                  "first_run_frame_s", "run_status"],
                         ["kernel cache", "listening [s]", "first preview frame [s]",
                          "first run frame [s]", "run"]))
    env = dict(os.environ)
    proc, url, _ = start_server(env)
    try:
        with httpx.Client(base_url=url, timeout=120) as client:
            while not client.get("/api/health").json()["warm"]:
                time.sleep(0.2)
            live = [live_run(client, c) for c in (("qp4",) if args.fast else ("qp4", "pid3"))]
            aborts = [api_abort(client, "pid3", 1.0)] + (
                [] if args.fast else [api_abort(client, "qp4", 0.1)])
    finally:
        stop_server(proc)
    print("\n## a paper-world run at 1× real time\n")
    print(markdown_table(live, ["controller", "status", "realtime_factor", "updates_per_s",
                                "longest_gap_ms", "frames_per_s_per_camera", "wall_s"],
                         ["controller", "run", "× real time", "updates/s", "longest gap [ms]",
                          "frames/s per camera", "wall [s]"]))
    print("\n## abort over the API (stop from the simulator's true state)\n")
    print(markdown_table(aborts, ["controller", "speed", "status", "speed_at_abort_mm_s",
                                  "stop_time_ms"],
                         ["controller", "pace", "run", "speed at abort [mm/s]", "stop [ms]"]))
    scan = probe_aborts(1 if args.fast else 12)
    print("\n## aborts through the first move (probes, true state)\n")
    print(markdown_table(scan, ["controller", "move_ms", "aborts", "peak_speed_at_abort_mm_s",
                                "stop_median_ms", "stop_max_ms", "stop_max_10um_s_ms"],
                         ["controller", "move [ms]", "aborts", "peak speed [mm/s]",
                          "stop median [ms]", "stop max [ms]", "stop max at 10 µm/s [ms]"]))
    write_json(out, {"first_frames": starts, "live_runs": live, "api_aborts": aborts,
                     "probe_aborts": scan, "fast": args.fast})
    return 0


if __name__ == "__main__":
    sys.exit(main())
