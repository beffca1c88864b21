"""One alignment run of the operator station, in a worker thread, observable while it goes.

A :class:`Run` of a :class:`~visalign_opt.station.RunRequest` aligns each controller in turn
(a :class:`Lane`) through :func:`~visalign_opt.scenarios.align_setup` — the same alignment as
``visalign align`` — with the set-up's plant and controller wrapped
(:mod:`visalign_opt.station.probes`), so the lane's
:class:`~visalign_opt.station.telemetry.Telemetry` fills while it runs: decimated states,
look and live frames with their detections, per-look misalignment and tact parts; the run
keeps a log. :meth:`Run.abort` asks for the safe stop; :meth:`Run.delta` gives what is new
since a cursor (for the event stream), :meth:`Run.state` a summary for polling,
:meth:`Run.result` the CLI's JSON.

Each lane's set-up comes from a :data:`SetupFactory` (see
:class:`~visalign_opt.station.Station`), its live view from a :data:`LiveViewFactory`.
"""

from __future__ import annotations

import dataclasses
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from .._cli_errors import one_line
from ..exceptions import ParameterError, VisalignError
from ..pose import Pose2D
from ..scenarios import Scenario, Setup, align_setup
from .probes import AbortableController, Brake, ObservedPlant, Pacer, StopReport, safe_stop
from .request import CONTROLLER_LABELS, WORLDS, RunRequest
from .telemetry import Telemetry

#: one published state every this many control periods (1 ms at the 0.25 ms period)
DECIMATION = 4
#: terminal statuses of a run and of a lane
DONE = ("aligned", "failed", "aborted", "error")


@dataclass
class Lane:
    """One controller's alignment within a run."""

    controller: str
    telemetry: Telemetry = field(default_factory=Telemetry)
    status: str = "waiting"  # waiting, preparing, running, aligned, failed, aborted, error
    message: str = ""
    reason: str = ""
    result: dict[str, Any] | None = None
    stop: StopReport | None = None
    realtime_factor: float | None = None
    wall_s: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no samples or frames)."""
        return {"controller": self.controller, "label": CONTROLLER_LABELS[self.controller],
                "status": self.status, "message": self.message, "reason": self.reason,
                "phase": self.telemetry.phase, "n_samples": self.telemetry.n_samples,
                "cycles": self.telemetry.cycles_json(),
                "stop": None if self.stop is None else self.stop.to_dict(),
                "realtime_factor": self.realtime_factor, "wall_s": self.wall_s,
                "metrics": None if self.result is None else self.result["metrics"]}


#: builds a set-up for (scenario, controller name)
SetupFactory = Callable[[Scenario, str], Setup]
#: the live-view rig for a set-up (None: no live view), given the run's seed
LiveViewFactory = Callable[[Setup, int], Any]


class Run:
    """One run: its lanes aligned in turn in a worker thread, observable while it goes.

    Args:
        request: what to run.
        setup_factory: builds each lane's set-up (the station's).
        live_view_factory: the live-view rig of a set-up, or None (the station's).
    """

    def __init__(self, request: RunRequest, *, setup_factory: SetupFactory,
                 live_view_factory: LiveViewFactory | None) -> None:
        self.id = uuid.uuid4().hex[:12]
        self.request = request
        self.scenario = request.scenario()
        self.lanes = [Lane(c) for c in request.controllers]
        self.created = time.time()
        self._setup_factory = setup_factory
        self._live_view_factory = live_view_factory
        self._abort = threading.Event()
        self._controller: AbortableController | None = None
        self._lock = threading.Lock()
        self.log: list[dict[str, Any]] = []
        self.lane_index = 0
        self._finished = threading.Event()
        self._over = False  # every lane has ended (set just before the end is announced)
        self.thread = threading.Thread(target=self._work, name=f"visalign-run-{self.id}",
                                       daemon=True)

    # -- control -------------------------------------------------------------------------
    def start(self) -> Run:
        """Start the worker thread."""
        self._say(f"run {self.id}: {WORLDS[self.request.world]}, "
                  + " then ".join(CONTROLLER_LABELS[c] for c in self.request.controllers)
                  + f", at {self.request.speed:g}× real time")
        self.thread.start()
        return self

    def abort(self) -> None:
        """Ask for the safe stop; the run ends as soon as the stage is at rest."""
        if self.done:
            return
        self._abort.set()
        with self._lock:
            controller = self._controller
        if controller is not None:
            controller.abort()
        self._say("abort requested")

    @property
    def done(self) -> bool:
        """The run has ended (every lane aligned, failed, aborted or errored)."""
        return self._finished.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        """Wait for the end of the run; True if it ended."""
        return self._finished.wait(timeout)

    @property
    def status(self) -> str:
        """Where the run is: ``preparing`` or ``running``, then how it ended.

        At the end: ``aligned`` (every lane aligned), ``aborted``, ``error`` or ``failed``.
        """
        if not self._over:
            lane = self.lanes[self.lane_index]
            return "running" if lane.status == "running" else "preparing"
        statuses = [lane.status for lane in self.lanes]
        for s in ("aborted", "error", "failed"):
            if s in statuses:
                return s
        return "aligned"

    # -- the worker ----------------------------------------------------------------------
    def _say(self, text: str, t: float | None = None) -> None:
        with self._lock:
            self.log.append({"wall": time.time(), "t": t, "text": one_line(text)})

    def _work(self) -> None:
        try:
            for i, lane in enumerate(self.lanes):
                self.lane_index = i
                if self._abort.is_set():
                    lane.status, lane.message = "aborted", "not started: the run was aborted"
                    continue
                self._run_lane(lane)
        finally:
            self._over = True
            self._say(f"run {self.id} ended: {self.status}")
            self._finished.set()

    def _run_lane(self, lane: Lane) -> None:
        from ..metrics import metrics

        tel = lane.telemetry
        label = CONTROLLER_LABELS[lane.controller]
        lane.status = "preparing"
        self._say(f"{label}: building the stage, cameras and planner")
        wall0 = time.perf_counter()
        controller: AbortableController | None = None
        plant: ObservedPlant | None = None
        try:
            setup = self._setup_factory(self.scenario, lane.controller)
            params = setup.params
            controller = AbortableController(
                setup.controller,
                Brake(setup.controller.dt, force_limit=params.force_limit,
                      resolution=params.encoder_resolution),
                on_reset=lambda ref, t: self._on_reset(tel, ref, t))
            with self._lock:
                self._controller = controller
            if self._abort.is_set():
                controller.abort()
            pacer = Pacer(self.request.speed)
            live = (None if self._live_view_factory is None
                    else self._live_view_factory(setup, self.request.seed))
            plant = ObservedPlant(setup.plant, tel, pacer=pacer, decimation=DECIMATION,
                                  live_rig=live, q_ref=controller.q_ref)
            observed = dataclasses.replace(setup, plant=plant, controller=controller)
            lane.status = "running"
            tel.phase = "look 0"
            pacer.restart()
            wall0 = time.perf_counter()
            result = align_setup(observed, keep_images=True,
                                 on_look=lambda c: self._on_look(tel, pacer, plant, c))
            tel.touch_cycles()
            if controller.aborted:
                tel.phase = "braking"
                lane.stop = safe_stop(plant, controller)
                lane.status, lane.reason = "aborted", "aborted"
                lane.message = (f"aborted; the stage was at rest "
                                f"{lane.stop.stop_time * 1e3:.1f} ms (stage time) after the "
                                "abort")
            else:
                lane.status = "aligned" if result.success else "failed"
                lane.reason = str(result.reason)
                lane.message = result.message or (
                    f"{result.n_moves} move(s), tact {result.tact['total'] * 1e3:.0f} ms")
            tel.phase = "done"
            lane.wall_s = time.perf_counter() - wall0
            lane.realtime_factor = pacer.factor
            lane.result = {"scenario": self.scenario.to_dict(), "controller": lane.controller,
                           "metrics": _metrics(metrics, result, setup)}
            self._say(f"{label}: {lane.status} — {lane.message}", plant.state.t)
        except VisalignError as err:
            lane.status, lane.message = "error", one_line(err)
            self._say(f"{label}: error: {lane.message}")
            lane.stop = _brake_after_error(plant, controller)
        except Exception as err:  # noqa: BLE001 - a bug must not take the server down
            lane.status = "error"
            lane.message = f"internal error: {type(err).__name__}: {one_line(err)}"
            self._say(f"{label}: {lane.message}")
            lane.stop = _brake_after_error(plant, controller)
        finally:
            with self._lock:
                self._controller = None
            if lane.wall_s is None:
                lane.wall_s = time.perf_counter() - wall0

    def _on_reset(self, tel: Telemetry, reference: Any, t: float) -> None:
        hold = reference.duration == 0
        n = len(tel.cycles)
        tel.phase = "hold" if hold else f"move {n}"
        self._say("hold with internal-force relief" if hold else
                  f"move {n}: {reference.duration * 1e3:.1f} ms planned", t)

    def _on_look(self, tel: Telemetry, pacer: Pacer, plant: Any, cycle: Any) -> None:
        if tel.cycles:  # the previous cycle's planning was wall time on the tact clock
            pacer.advance(tel.cycles[-1].timing.get("planning", 0.0))
        t = float(plant.state.t)
        if tel.phase == "hold":  # the look after the hold: not part of the tact time
            tel.after_hold.add(cycle.index)
        tel.look(cycle, t)
        tel.phase = f"look {cycle.index}"
        m, true = cycle.measured, cycle.true  # true is None on a rig without ground truth
        self._say(f"look {cycle.index}: "
                  + (f"measured {_correction(m)}" if m is not None else "marks lost")
                  + ("" if true is None else f" (true {_correction(true)})"), t)
        pacer.advance(cycle.timing.get("capture", 0.0) + cycle.timing.get("vision", 0.0))

    # -- what the server reads -------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        """A JSON summary for polling: status, lanes (cycles, stop, metrics), the log."""
        with self._lock:
            log = list(self.log)
        return {"id": self.id, "status": self.status, "done": self.done,
                "request": self.request.to_dict(), "lane": self.lane_index,
                "lanes": [lane.to_dict() for lane in self.lanes], "log": log}

    def result(self) -> dict[str, Any] | None:
        """The CLI's JSON (``visalign align --json``) of a finished run; None while it runs.

        A comparison gives ``{"compare": [one per controller]}``.
        """
        if not self.done:
            return None
        results = [lane.result for lane in self.lanes]
        if any(r is None for r in results):
            missing = next(lane for lane in self.lanes if lane.result is None)
            return {"error": f"{missing.controller}: {missing.message or missing.status}"}
        return results[0] if len(results) == 1 else {"compare": results}

    def delta(self, cursor: dict[str, Any] | None = None) -> tuple[dict[str, Any], dict[str, Any]]:
        """What is new since ``cursor`` (None: everything), and the next cursor.

        The update has ``status``, ``done``, ``lane`` and, when they changed, ``lanes``
        (summaries), ``samples`` (new columns of the current lane, with ``start``, the index
        of their first row), ``frames`` (every new look's frames and the newest live frame
        per camera, oldest first), ``log`` (new lines).
        """
        cur = {"lane": -1, "samples": 0, "frames": {}, "looks": 0, "log": 0,
               "status": None} if cursor is None else dict(cursor)
        lane_i = self.lane_index
        lane = self.lanes[lane_i]
        tel = lane.telemetry
        out: dict[str, Any] = {"status": self.status, "done": self.done, "lane": lane_i}
        if cur["lane"] != lane_i:
            cur.update(lane=lane_i, samples=0, frames={}, looks=0)
        summary = (self.status, [(x.status, x.telemetry.phase) for x in self.lanes],
                   tel.cycles_version)
        if summary != cur["status"]:
            out["lanes"] = [x.to_dict() for x in self.lanes]
            cur["status"] = summary
        samples = tel.samples_since(cur["samples"])
        if samples["t"]:
            out["samples"] = {"start": cur["samples"], **samples}
            cur["samples"] += len(samples["t"])
        with tel.lock:  # every look's frames, and the newest live frame per camera
            looks = tel.look_frames[cur["looks"]:]
            latest = list(tel.frames.values())
        seen = dict(cur["frames"])  # camera -> newest seq sent
        new = {(f.camera, f.seq): f for f in looks}
        new.update({(f.camera, f.seq): f for f in latest if f.seq > seen.get(f.camera, 0)})
        if new:
            frames = sorted(new.values(), key=lambda f: f.seq)
            out["frames"] = [f.to_dict() for f in frames]
            for f in frames:
                seen[f.camera] = max(seen.get(f.camera, 0), f.seq)
            cur["frames"] = seen
            cur["looks"] += len(looks)
        with self._lock:
            log = self.log[cur["log"]:]
        if log:
            out["log"] = log
            cur["log"] += len(log)
        return out, cur


def _correction(p: Pose2D) -> str:
    """A correction for the run log (µm, µrad)."""
    return f"Δx {p.x * 1e6:.2f} µm, Δy {p.y * 1e6:.2f} µm, Δφ {p.phi * 1e6:.1f} µrad"


def _brake_after_error(plant: ObservedPlant | None,
                       controller: AbortableController | None) -> StopReport | None:
    """After an error mid-run, brake the stage to rest (a stage is never left moving).

    Returns the stop's report, or None when nothing had started or the brake itself failed
    (the lane already reports the error).
    """
    if plant is None or controller is None:
        return None
    try:
        controller.abort()
        return safe_stop(plant, controller)
    except Exception:  # noqa: BLE001 - the first error is the one the lane reports
        return None


def _metrics(metrics: Callable[..., dict[str, Any]], result: Any, setup: Setup
             ) -> dict[str, Any]:
    """The CLI's metrics of a run; a rig without a simulated scene gets those it can."""
    try:
        return metrics(result, setup)
    except (AttributeError, ParameterError):  # a real rig: no scene, no ground truth
        return {"success": bool(result.success), "reason": str(result.reason),
                "cycles": result.n_moves, "tact_s": result.tact["total"]}


__all__ = ["DECIMATION", "DONE", "Lane", "LiveViewFactory", "Run", "SetupFactory"]
