"""The operator station's runs: one at a time, the last few kept, and a world's cameras before one.

:class:`Station` starts one :class:`~visalign_opt.station.Run` at a time (a second start
while one runs is :class:`~visalign_opt.exceptions.StationBusy`) and keeps the last
:data:`KEEP_RUNS` for their results; :meth:`Station.preview` renders a world's cameras with
the stage at home, :meth:`Station.warm_up` builds in the background what a first run needs.

The set-up comes from a factory (default :func:`~visalign_opt.scenarios.build_setup`, the
simulated stage), so a real :class:`~visalign_opt.loop.protocols.Plant` and
:class:`~visalign_opt.loop.protocols.CameraRig` plug in by giving the :class:`Station` a
factory that builds a :class:`~visalign_opt.scenarios.Setup` around them.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from ..exceptions import ParameterError, RunNotFound, StationBusy
from ..pose import Pose2D
from ..scenarios import Setup, build_setup
from .frames import live_view
from .request import RunRequest
from .run import LiveViewFactory, Run, SetupFactory
from .telemetry import Frame, frames_of

#: runs kept for their results
KEEP_RUNS = 20


def _simulated_live_view(setup: Setup, seed: int) -> Any:
    """The live view of a simulated set-up: a twin of its scene with noise of its own."""
    return live_view(setup.scene, seed)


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


__all__ = ["KEEP_RUNS", "Station"]
