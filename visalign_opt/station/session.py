"""One alignment run of the operator station, in a worker thread, and the station that holds runs.

:class:`RunRequest` is what the page or a host asks for (world, controller, an optional second
controller to compare on the same world, the pace); :class:`Station` starts one :class:`Run`
at a time (a second start while one runs is :class:`~visalign_opt.exceptions.StationBusy`).
A run aligns each controller in turn (a *lane*) through
:func:`~visalign_opt.scenarios.align_setup` — the same alignment as ``visalign align`` — with
the set-up's plant and controller wrapped (:mod:`visalign_opt.station.probes`), so its
:class:`Telemetry` fills while it runs: decimated states, look and live frames with their
detections, per-look misalignment and tact parts, a log. :meth:`Run.delta` gives what is new
since a cursor (for the event stream), :meth:`Run.state` a summary for polling,
:meth:`Run.result` the CLI's JSON.

The set-up comes from a factory (default :func:`~visalign_opt.scenarios.build_setup`, the
simulated stage), so a real :class:`~visalign_opt.loop.protocols.Plant` and
:class:`~visalign_opt.loop.protocols.CameraRig` plug in by giving the :class:`Station` a
factory that builds a :class:`~visalign_opt.scenarios.Setup` around them.
"""

from __future__ import annotations

import dataclasses
import itertools
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._cli_errors import one_line
from .._validate import finite, in_range, integer
from ..exceptions import (
    ParameterError,
    RunNotFound,
    StationBusy,
    StrokeError,
    VisalignError,
)
from ..pose import Pose2D
from ..scenarios import Scenario, Setup, align_setup, build_setup, marks_in_view
from .frames import detection_dict, encode_jpeg, live_view
from .probes import AbortableController, Brake, ObservedPlant, Pacer, StopReport, safe_stop

#: worlds the station offers: key -> label
WORLDS: dict[str, str] = {
    "paper": "the paper's world (Figs. 14-15: marks 9.15 mm off centre, lenses 0.59 % off)",
    "manual": "manual Δx, Δy, Δφ on the nominal stage",
}
#: controllers the station offers: key -> label (the recipes of ``visalign_opt.scenarios``)
CONTROLLER_LABELS: dict[str, str] = {
    "qp4": "4-axis QP", "qp3": "3-axis QP", "pid3": "the paper's recipe (3-axis joint PID)",
    "pid4": "naive 4-axis PID"}
#: one published state every this many control periods (1 ms at the 0.25 ms period)
DECIMATION = 4
#: runs kept for their results
KEEP_RUNS = 20
#: terminal statuses of a run and of a lane
DONE = ("aligned", "failed", "aborted", "error")


@dataclass(frozen=True)
class RunRequest:
    """What to run: the world, the controller(s) and the pace.

    Attributes:
        world: a key of :data:`WORLDS`.
        seed: camera-noise seed (an integer ≥ 0).
        dx_um, dy_um, dphi_urad: the manual world's correction [µm, µm, µrad] (default the
            paper's Fig. 14 start); ignored by the paper's world.
        controller: a key of :data:`CONTROLLER_LABELS`.
        compare: a second controller run on the same world after the first, or None.
        speed: simulated seconds per wall second the run is held to, in (0, 100].
    """

    world: str = "paper"
    seed: int = 0
    dx_um: float = Scenario().dx * 1e6
    dy_um: float = Scenario().dy * 1e6
    dphi_urad: float = Scenario().dphi * 1e6
    controller: str = "qp4"
    compare: str | None = None
    speed: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.world, str) or self.world not in WORLDS:
            raise ParameterError(f"world must be one of {list(WORLDS)}, got {self.world!r}",
                                 name="world")
        object.__setattr__(self, "seed", integer(self.seed, "seed", minimum=0,
                                                 maximum=2**31 - 1))
        for name in ("dx_um", "dy_um", "dphi_urad"):
            object.__setattr__(self, name, finite(getattr(self, name), name))
        for name, allow_none in (("controller", False), ("compare", True)):
            value = getattr(self, name)
            if (value is None and allow_none) or (isinstance(value, str)
                                                  and value in CONTROLLER_LABELS):
                continue
            raise ParameterError(f"{name} must be one of {list(CONTROLLER_LABELS)}"
                                 f"{' or null' if allow_none else ''}, got {value!r}", name=name)
        object.__setattr__(self, "speed", in_range(self.speed, "speed", 0.0, 100.0,
                                                   lo_open=True))
        self.scenario()  # a world beyond the stroke or the cameras' view is refused now

    @classmethod
    def from_json(cls, data: Any) -> RunRequest:
        """The request of a JSON object (unknown keys refused); library errors otherwise."""
        if not isinstance(data, dict):
            raise ParameterError(f"a run request must be a JSON object, got "
                                 f"{type(data).__name__}", name="request")
        unknown = sorted(set(map(str, data)) - set(cls.__dataclass_fields__))
        if unknown:
            raise ParameterError(f"unknown run parameters {unknown}; known: "
                                 f"{sorted(cls.__dataclass_fields__)}", name="request")
        return cls(**data)

    @property
    def controllers(self) -> tuple[str, ...]:
        """The lanes' controllers, in order."""
        return (self.controller,) if self.compare is None else (self.controller, self.compare)

    def scenario(self) -> Scenario:
        """The world as a :class:`~visalign_opt.scenarios.Scenario`.

        Raises:
            StrokeError: the manual correction needs a joint beyond the stroke.
            ParameterError: it would move a mark out of its camera's view.
        """
        if self.world == "paper":
            from ..worlds import paper_world

            return paper_world(self.seed)
        from ..stage import paper_stage

        world = Scenario("manual", dx=self.dx_um * 1e-6, dy=self.dy_um * 1e-6,
                         dphi=self.dphi_urad * 1e-6, seed=self.seed)
        try:
            paper_stage().inverse(world.misalignment)
        except StrokeError as err:  # it names the joints and the excess
            raise StrokeError(f"Δx {self.dx_um:g} µm, Δy {self.dy_um:g} µm, Δφ "
                              f"{self.dphi_urad:g} µrad: {err}", joints=err.joints, q=err.q,
                              excess=err.excess, limit=err.limit) from None
        if not marks_in_view(world):
            from ..scenarios import FOV_MARGIN, HALF_FOV

            raise ParameterError(
                f"Δx {self.dx_um:g} µm, Δy {self.dy_um:g} µm, Δφ {self.dphi_urad:g} µrad moves "
                f"a mark out of its camera's view (each mark must stay within "
                f"±{(HALF_FOV[0] - FOV_MARGIN) * 1e3:.1f} mm in x and "
                f"±{(HALF_FOV[1] - FOV_MARGIN) * 1e3:.1f} mm in y of its camera's centre)",
                name="dx_um")
        return world

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return dataclasses.asdict(self)


def _pose_dict(p: Pose2D | None) -> dict[str, float] | None:
    if p is None:
        return None
    return {"x_um": p.x * 1e6, "y_um": p.y * 1e6, "phi_urad": p.phi * 1e6}


@dataclass
class Frame:
    """One published camera frame (base64 JPEG) with its detection, if it was a look."""

    seq: int
    camera: int
    kind: str  # "look", "live" or "preview"
    t: float
    width: int
    height: int
    jpeg: str
    look: int | None = None
    detection: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return dataclasses.asdict(self)


def frames_of(images: Any, kind: str, t: float, seq: int, *, look: int | None = None,
              detections: Any = ()) -> list[Frame]:
    """Frames of one capture (camera numbers from 1), detections attached when given."""
    dets = list(detections) + [None] * (len(images) - len(detections))
    return [Frame(seq, i + 1, kind, float(t), int(im.shape[1]), int(im.shape[0]),
                  encode_jpeg(im), look, None if d is None else detection_dict(d))
            for i, (im, d) in enumerate(zip(images, dets, strict=True))]


class Telemetry:
    """What one lane has shown so far; written by the worker thread, read by the server.

    Samples are columns of the decimated states: ``t`` plant time [s], ``q_ref`` and
    ``encoders`` [µm] (4 each), ``u`` motor forces [N] (4), ``internal`` nᵀf [N].
    """

    COLUMNS = ("t", "q_ref", "encoders", "u", "internal")

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.samples: dict[str, list[Any]] = {k: [] for k in self.COLUMNS}
        self.frames: dict[int, Frame] = {}  # the newest frame per camera
        self.look_frames: list[Frame] = []  # every look's frames, in order
        self.cycles: list[Any] = []  # the loop's Cycle objects (filled in as they go on)
        self.cycles_version = 0
        self.after_hold: set[int] = set()  # indices of the looks taken after the hold
        self.phase = "preparing"
        self._seq = itertools.count(1)

    # -- the probes' sink ----------------------------------------------------------------
    def sample(self, state: Any, q_ref: np.ndarray | None) -> None:
        """Record one state (see the class docstring for the units)."""
        ref = [None] * 4 if q_ref is None else [float(v) * 1e6 for v in q_ref]
        with self.lock:
            s = self.samples
            s["t"].append(float(state.t))
            s["q_ref"].append(ref)
            s["encoders"].append([float(v) * 1e6 for v in state.encoders])
            s["u"].append([float(v) for v in state.u_applied])
            s["internal"].append(float(state.internal_force))

    def live(self, images: tuple[np.ndarray, ...], t: float) -> None:
        """Publish live frames of plant time ``t`` [s]."""
        self.publish(frames_of(images, "live", t, next(self._seq)))

    def look(self, cycle: Any, t: float) -> None:
        """Publish a look: its frames with their detections, and the cycle."""
        frames = frames_of(cycle.images, "look", t, next(self._seq), look=cycle.index,
                           detections=cycle.detections)
        with self.lock:
            self.cycles.append(cycle)
            self.cycles_version += 1
            self.look_frames.extend(frames)
        self.publish(frames)

    def publish(self, frames: list[Frame]) -> None:
        """Make ``frames`` the latest of their cameras."""
        with self.lock:
            for f in frames:
                self.frames[f.camera] = f

    def touch_cycles(self) -> None:
        """The cycles changed (their timing filled in)."""
        with self.lock:
            self.cycles_version += 1

    def samples_since(self, start: int) -> dict[str, list[Any]]:
        """Sample columns from index ``start`` on."""
        with self.lock:
            return {k: v[start:] for k, v in self.samples.items()}

    @property
    def n_samples(self) -> int:
        """Samples recorded so far."""
        with self.lock:
            return len(self.samples["t"])

    def cycles_json(self) -> list[dict[str, Any]]:
        """The looks so far: measured and true misalignment [µm, µrad], tact parts [ms]."""
        with self.lock:
            cycles = list(self.cycles)
        return [{"index": c.index, "measured": _pose_dict(c.measured), "true": _pose_dict(c.true),
                 "moved": c.traces is not None, "after_hold": c.index in self.after_hold,
                 "timing_ms": {k: v * 1e3 for k, v in c.timing.items()},
                 "detections": [detection_dict(d) for d in c.detections]} for c in cycles]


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


def _simulated_live_view(setup: Setup, seed: int) -> Any:
    return live_view(setup.scene, seed)


class Run:
    """One run: its lanes aligned in turn in a worker thread, observable while it goes.

    Args:
        request: what to run.
        setup_factory: builds each lane's set-up.
        live_view_factory: the live-view rig of a set-up, or None.
        on_done: called (in the worker thread) when the run has ended.
    """

    def __init__(self, request: RunRequest, *, setup_factory: SetupFactory = build_setup,
                 live_view_factory: LiveViewFactory | None = _simulated_live_view,
                 on_done: Callable[[Run], None] | None = None) -> None:
        self.id = uuid.uuid4().hex[:12]
        self.request = request
        self.scenario = request.scenario()
        self.lanes = [Lane(c) for c in request.controllers]
        self.created = time.time()
        self._setup_factory = setup_factory
        self._live_view_factory = live_view_factory
        self._on_done = on_done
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
            if self._on_done is not None:
                self._on_done(self)

    def _run_lane(self, lane: Lane) -> None:
        from ..metrics import metrics

        tel = lane.telemetry
        label = CONTROLLER_LABELS[lane.controller]
        lane.status = "preparing"
        self._say(f"{label}: building the stage, cameras and planner")
        wall0 = time.perf_counter()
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
        except Exception as err:  # noqa: BLE001 - a bug must not take the server down
            lane.status = "error"
            lane.message = f"internal error: {type(err).__name__}: {one_line(err)}"
            self._say(f"{label}: {lane.message}")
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
        m = cycle.measured
        self._say(f"look {cycle.index}: " + (
            f"measured Δx {m.x * 1e6:.2f} µm, Δy {m.y * 1e6:.2f} µm, Δφ {m.phi * 1e6:.1f} µrad"
            if m is not None else "marks lost") + f" (true Δx {cycle.true.x * 1e6:.2f} µm, "
            f"Δy {cycle.true.y * 1e6:.2f} µm, Δφ {cycle.true.phi * 1e6:.1f} µrad)", t)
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


def _metrics(metrics: Callable[..., dict[str, Any]], result: Any, setup: Setup
             ) -> dict[str, Any]:
    """The CLI's metrics of a run; a rig without a simulated scene gets those it can."""
    try:
        return metrics(result, setup)
    except AttributeError:  # a real rig has no scene ground truth for the hold's error
        return {"success": bool(result.success), "reason": str(result.reason),
                "cycles": result.n_moves, "tact_s": result.tact["total"]}


class Station:
    """The operator station's runs: one at a time, the last :data:`KEEP_RUNS` kept.

    Args:
        setup_factory: builds a lane's set-up for (scenario, controller name); default the
            simulated stage (:func:`~visalign_opt.scenarios.build_setup`).
        live_view_factory: the live-view rig of a set-up (default: a twin of a simulated
            scene, none for anything else), or None for no live view.
    """

    def __init__(self, *, setup_factory: SetupFactory = build_setup,
                 live_view_factory: LiveViewFactory | None = _simulated_live_view) -> None:
        self.setup_factory = setup_factory
        self.live_view_factory = live_view_factory
        self.runs: dict[str, Run] = {}
        self.current: Run | None = None
        self._lock = threading.Lock()
        self.warm = threading.Event()
        self.closing = threading.Event()
        self._previews: dict[tuple[Any, ...], list[Frame]] = {}
        self._first_preview = threading.Event()  # the default world's preview is cached
        self._warming = False

    def start(self, request: RunRequest) -> Run:
        """Start a run of ``request``.

        Raises:
            StationBusy: a run is in progress.
        """
        if not isinstance(request, RunRequest):
            raise ParameterError(f"request must be a RunRequest, got "
                                 f"{type(request).__name__}", name="request")
        with self._lock:
            if self.current is not None and not self.current.done:
                raise StationBusy(f"run {self.current.id} is in progress: abort it or wait for "
                                  "its end before starting another", run_id=self.current.id)
            run = Run(request, setup_factory=self.setup_factory,
                      live_view_factory=self.live_view_factory)
            self.runs[run.id] = run
            self.current = run
            for old in list(self.runs)[:-KEEP_RUNS]:
                del self.runs[old]
        return run.start()

    def get(self, run_id: str) -> Run:
        """The run with id ``run_id`` (``"current"``: the latest).

        Raises:
            RunNotFound: no such run.
        """
        with self._lock:
            run = self.current if run_id == "current" else self.runs.get(run_id)
        if run is None:
            raise RunNotFound(f"no run {run_id!r}" + (
                "" if run_id == "current" else "; GET /api/runs lists the runs"))
        return run

    def warm_up(self) -> threading.Thread:
        """Compile and build in the background what a first run needs (kernels, planner).

        On a fresh install the compiled kernels take ~15 s to build once; the page works
        meanwhile (a run started then waits for them).
        """
        self._warming = True

        def work() -> None:
            try:  # first what the page shows at once: the default world's cameras
                self.preview(RunRequest())
            except Exception:  # noqa: BLE001 - the request itself will say what is wrong
                pass
            finally:
                self._first_preview.set()
            try:
                from ..control.reference import HoldReference
                from ..loop import track
                from ..worlds import paper_world

                for name in ("qp4", "pid3", "pid4"):
                    setup = build_setup(paper_world(0), name)
                    track(setup.plant, setup.controller, HoldReference(setup.stage),
                          dt=setup.controller.dt, timeout=2e-3, stop_when_done=False)
                    if self.closing.is_set():
                        return
                setup.plan(setup.stage, Pose2D(), Pose2D(1e-5, 0.0, 0.0))
            except Exception:  # noqa: BLE001 - warming up is an optimisation only
                pass
            finally:
                self.warm.set()

        thread = threading.Thread(target=work, name="visalign-warm-up", daemon=True)
        thread.start()
        return thread

    def preview(self, request: RunRequest) -> list[Frame]:
        """The cameras' frames of ``request``'s world before any move (the stage at home).

        Rendered once per world and kept; while :meth:`warm_up` renders the default world's
        (its first job, so that a page opened right after the start shows frames at once) a
        request for it waits for that instead of compiling the renderer a second time.
        """
        key = self._key(request)
        if key == self._key(RunRequest()) and self._warming and \
                not self._first_preview.is_set() and \
                threading.current_thread().name != "visalign-warm-up":
            self._first_preview.wait(60.0)
        cached = self._previews.get(key)
        if cached is not None:
            return cached
        from ..scenarios import scene_cameras
        from ..sim.scene import Scene

        scenario = request.scenario()
        _, true_cameras = scene_cameras(scenario)
        scene = Scene(cameras=true_cameras, true_cameras=true_cameras, marks=scenario.marks,
                      panel_offset=scenario.misalignment,
                      noise_sigma=5.0 * scenario.camera_noise_scale,
                      rng=np.random.default_rng([scenario.seed, 11]))
        frames = frames_of(scene.capture(Pose2D()).images, "preview", 0.0, 0)
        if len(self._previews) < 64:
            self._previews[key] = frames
        return frames

    @staticmethod
    def _key(request: RunRequest) -> tuple[Any, ...]:
        return (request.world, request.seed) + (() if request.world == "paper" else (
            request.dx_um, request.dy_um, request.dphi_urad))

    def close(self, timeout: float = 5.0) -> None:
        """Abort the run in progress and wait for its safe stop."""
        self.closing.set()
        run = self.current
        if run is not None and not run.done:
            run.abort()
            run.wait(timeout)


__all__ = ["CONTROLLER_LABELS", "DECIMATION", "DONE", "KEEP_RUNS", "WORLDS", "Frame", "Lane",
           "LiveViewFactory", "Run", "RunRequest", "SetupFactory", "Station", "Telemetry",
           "frames_of"]
