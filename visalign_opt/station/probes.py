"""Wrappers that let the operator station watch and stop a run without changing the loop.

Each wrapper implements the loop's Protocol (:mod:`visalign_opt.loop.protocols`) around the
real part, so the station runs on any plant and controller:

- :class:`ObservedPlant` publishes every ``decimation``-th state to a sink, paces the run to a
  chosen fraction of real time and renders live camera frames from a live-view rig;
- :class:`AbortableController` passes the servo through until an abort is asked for, then
  commands the :class:`Brake` and reports a fault, which ends :func:`~visalign_opt.loop.track`
  and :func:`~visalign_opt.loop.align` at once;
- :func:`safe_stop` goes on braking on the plant until the stage is at rest, and measures the
  stop from the simulator's true state when the plant has one.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from .._validate import as_array, as_instance, count, in_range, instant, positive
from ..control.reference import as_reference
from ..exceptions import ParameterError
from ..loop.protocols import CameraRig, Controller, Plant, PlantState

if TYPE_CHECKING:
    from ..control.allocation import AllocationResult
    from ..control.reference import Reference
    from ..stage import Stage

#: why an aborted controller reports a fault (the loop ends its run with reason "fault")
ABORT_FAULT = "aborted by the operator"
#: a true platform speed below this counts as at rest [m/s]: once the carriages stick, what
#: is left is the limbs' ringing (≈ 360 Hz, ζ 0.05), and 50 µm/s there is an amplitude of
#: 0.02 µm, a fifth of an encoder count
REST_SPEED = 5e-5
#: a true platform turn rate below this counts as at rest [rad/s]
REST_RATE = 1e-4


class Sink(Protocol):
    """Where an :class:`ObservedPlant` publishes (the station's telemetry)."""

    def sample(self, state: PlantState, q_ref: np.ndarray | None) -> None:
        """One decimated state, with the reference joint positions [m], (4,), if known."""
        ...

    def live(self, images: tuple[np.ndarray, ...], t: float) -> None:
        """Live camera frames (one per camera) of plant time ``t`` [s]."""
        ...


class Pacer:
    """Holds a run to ``speed`` × real time: simulated time may not run ahead of the wall clock.

    Args:
        speed: simulated seconds per wall second, in (0, 100]; ``math.inf`` does not pace.
        slack: how far ahead the simulation may run before it sleeps [s of wall time].
    """

    def __init__(self, speed: float = 1.0, *, slack: float = 2e-3) -> None:
        if not (isinstance(speed, float) and speed == math.inf):
            speed = in_range(speed, "speed", 0.0, 100.0, lo_open=True)
        self.speed = float(speed)
        self.slack = positive(slack, "slack")
        self.simulated = 0.0  # simulated time since start [s]
        self._wall0 = time.perf_counter()

    def restart(self) -> None:
        """Start the clocks again (a new lane of a comparison)."""
        self.simulated = 0.0
        self._wall0 = time.perf_counter()

    @property
    def wall(self) -> float:
        """Wall time since start [s]."""
        return time.perf_counter() - self._wall0

    def advance(self, dt: float) -> None:
        """Count ``dt`` [s] of simulated time; sleep while the simulation is ahead."""
        self.simulated += in_range(dt, "dt", 0.0, 3600.0)
        if self.speed == math.inf:
            return
        ahead = self.simulated / self.speed - self.wall
        if ahead > self.slack:
            time.sleep(ahead)

    @property
    def factor(self) -> float:
        """Simulated over wall time so far (the achieved real-time factor)."""
        wall = self.wall
        return self.simulated / wall if wall > 0 else 0.0


class ObservedPlant:
    """A :class:`~visalign_opt.loop.protocols.Plant` that publishes, paces and shows live frames.

    Args:
        plant: the stage (simulated or real); other attributes are reached through the wrapper.
        sink: receives every ``decimation``-th state and the live frames.
        pacer: paces the simulated time (None: run as fast as the plant goes; a real plant
            paces itself).
        decimation: publish one state every this many control periods (≥ 1).
        live_rig: cameras rendered for the live view at ``live_fps`` of plant time, from
            the plant's state (its true pose in simulation), or None. Give the simulator a
            twin of the loop's scene with its own noise generator, so the live view does not
            change what the loop's own looks see.
        live_fps: live frames per second of plant time (> 0).
        q_ref: returns the reference joint positions [m], (4,), of the running move, or None.
    """

    def __init__(self, plant: Plant, sink: Sink, *, pacer: Pacer | None = None,
                 decimation: int = 4, live_rig: CameraRig | None = None,
                 live_fps: float = 15.0,
                 q_ref: Callable[[], np.ndarray | None] | None = None) -> None:
        decimation = count(decimation, "decimation", maximum=10**6)
        self.plant = as_instance(plant, Plant, "plant")
        if not (callable(getattr(sink, "sample", None)) and callable(getattr(sink, "live", None))):
            raise ParameterError(f"sink must have sample(state, q_ref) and live(images, t), got "
                                 f"{sink!r}", name="sink")
        self.sink = sink
        self.pacer = pacer
        self.decimation = decimation
        self.live_rig = live_rig
        self.live_period = 1.0 / positive(live_fps, "live_fps")
        self._q_ref = q_ref
        self._count = 0
        self._next_live = -math.inf

    @property
    def state(self) -> PlantState:
        """The wrapped plant's latest state."""
        return self.plant.state

    def step(self, u: np.ndarray, dt: float) -> PlantState:
        """Step the plant; publish, pace and render the live view as due."""
        state = self.plant.step(u, dt)
        self._count += 1
        if self._count % self.decimation == 0:
            self.sink.sample(state, None if self._q_ref is None else self._q_ref())
        if self.live_rig is not None and state.t >= self._next_live:
            self._next_live = state.t + self.live_period
            self.sink.live(tuple(self.live_rig.capture(state.pose).images), state.t)
        if self.pacer is not None:
            self.pacer.advance(dt)
        return state

    def __getattr__(self, name: str) -> Any:
        return getattr(self.plant, name)


class Brake:
    """The safe stop after an abort: joint-space velocity damping to rest, then no force.

    Each period the joint velocities are estimated from the encoders over ``window`` periods
    and every motor pushes against its own carriage's motion, u = −c·v̂, within the force
    limit; the command is dissipative (it takes energy out along every joint and does not
    drive the internal mode). Once no encoder has moved by more than a count for
    ``rest_time`` the stage is at rest and braked: zero force from then on, and static
    friction holds it (a real stage engages its brakes or holds position in its drives).

    Args:
        dt: control period [s].
        damping: c [N·s/m] per joint (the default stops a 50 mm/s move within about 3 ms at
            the force limit and stays far inside the sampled loop's limit c·dt/m < 0.6).
        force_limit: largest motor force [N].
        window: velocity estimate over this many periods (≥ 1).
        rest_time: encoders still this long count as at rest [s].
        resolution: encoder count [m].
    """

    def __init__(self, dt: float, *, damping: float = 3000.0, force_limit: float = 200.0,
                 window: int = 4, rest_time: float = 2e-3, resolution: float = 1e-7) -> None:
        self.dt = positive(dt, "dt")
        self.damping = positive(damping, "damping")
        self.force_limit = positive(force_limit, "force_limit")
        self.window = count(window, "window", maximum=10**4)
        # at rest: no encoder moved by more than a count (with a margin) for rest_time
        self._count = 1.5 * positive(resolution, "resolution")
        self.rest_time = positive(rest_time, "rest_time")
        self._anchor = np.zeros(4)
        self._still_since = 0.0
        self._history: deque[np.ndarray] = deque(maxlen=self.window + 1)
        self.started_at: float | None = None
        self.at_rest = False

    def start(self, encoders: np.ndarray, t: float) -> None:
        """Begin braking from ``encoders`` [m], (4,), read at ``t`` [s]."""
        enc = np.array(as_array(encoders, "encoders", (4,)))
        t = instant(t, "t")
        self._history.clear()
        self._history.append(enc)
        self._anchor, self._still_since = enc, t
        self.started_at = t
        self.at_rest = False

    def step(self, t: float, encoders: np.ndarray) -> np.ndarray:
        """Motor forces [N], (4,), for ``encoders`` [m] read at ``t`` [s]."""
        if self.started_at is None:
            self.start(encoders, t)
        enc = np.array(as_array(encoders, "encoders", (4,)))
        t = instant(t, "t")
        self._history.append(enc)
        if np.max(np.abs(enc - self._anchor)) > self._count:
            self._anchor, self._still_since = enc, float(t)
        if self.at_rest or t - self._still_since >= self.rest_time:
            self.at_rest = True
            return np.zeros(4)
        span = (len(self._history) - 1) * self.dt
        velocity = (self._history[-1] - self._history[0]) / span if span > 0 else np.zeros(4)
        return np.clip(-self.damping * velocity, -self.force_limit, self.force_limit)


class AbortableController:
    """A :class:`~visalign_opt.loop.protocols.Controller` that an operator can stop.

    Until :meth:`abort` it is the wrapped controller. After it, :meth:`step` commands the
    :class:`Brake` and :attr:`fault` reads :data:`ABORT_FAULT`, so the loop ends the run right
    after that period; :func:`safe_stop` then brakes the stage to rest. :meth:`abort` may be
    called from any thread.

    Args:
        controller: the servo.
        brake: the safe stop (default a :class:`Brake` for the controller's period).
        on_reset: called with (reference, t) at every move or hold the loop starts.
    """

    def __init__(self, controller: Controller, brake: Brake | None = None, *,
                 on_reset: Callable[[Reference, float], None] | None = None) -> None:
        self.controller = as_instance(controller, Controller, "controller")
        self.brake = Brake(controller.dt) if brake is None else as_instance(brake, Brake, "brake")
        if on_reset is not None and not callable(on_reset):
            raise ParameterError(f"on_reset must be callable, got {on_reset!r}",
                                 name="on_reset")
        self._aborted = threading.Event()
        self._on_reset = on_reset
        self.reference: Reference | None = None
        self._t0 = 0.0
        self.aborted_at: float | None = None  # plant time of the first braking period [s]

    def abort(self) -> None:
        """Ask for the safe stop (takes effect at the next control period)."""
        self._aborted.set()

    @property
    def aborted(self) -> bool:
        """An abort was asked for."""
        return self._aborted.is_set()

    @property
    def stage(self) -> Stage:
        """The wrapped controller's nominal stage."""
        return self.controller.stage

    @property
    def dt(self) -> float:
        """The wrapped controller's period [s]."""
        return self.controller.dt

    @property
    def settle_budget(self) -> float:
        """The wrapped controller's settle budget [s]."""
        return self.controller.settle_budget

    @property
    def usable_stroke(self) -> float:
        """The wrapped controller's usable stroke ± [m]."""
        return self.controller.usable_stroke

    @property
    def fault(self) -> str | None:
        """:data:`ABORT_FAULT` after an abort, else the wrapped controller's fault."""
        return ABORT_FAULT if self.aborted else self.controller.fault

    @property
    def last_allocation(self) -> AllocationResult | None:
        """The wrapped controller's last allocation (None while braking)."""
        return None if self.aborted else self.controller.last_allocation

    def q_ref(self) -> np.ndarray | None:
        """Reference joint positions [m], (4,), of the move at the last step, or None."""
        return self._q_ref

    _q_ref: np.ndarray | None = None

    def reset(self, reference: Reference, encoders: np.ndarray, t: float = 0.0, *,
              settle_tolerance: float | None = None, relief: bool | None = None) -> None:
        """Start a move (nothing is started once aborted: the next step brakes)."""
        self.reference, self._t0 = as_reference(reference), instant(t, "t")
        if self._on_reset is not None:
            self._on_reset(reference, float(t))
        if not self.aborted:
            self.controller.reset(reference, encoders, t, settle_tolerance=settle_tolerance,
                                  relief=relief)

    def step(self, t: float, encoders: np.ndarray) -> np.ndarray:
        """The servo's forces [N], (4,), or the brake's after an abort."""
        if self.aborted:
            if self.aborted_at is None:
                self.brake.start(encoders, t)
                self.aborted_at = float(t)
            return self.brake.step(t, encoders)
        if self.reference is not None:
            self._q_ref = self.reference.sample(t - self._t0).q
        return self.controller.step(t, encoders)

    def finished(self, t: float) -> bool:
        """The wrapped controller's verdict (never, once aborted)."""
        return not self.aborted and self.controller.finished(t)


@dataclass(frozen=True)
class StopReport:
    """How the stage came to rest after an abort.

    Attributes:
        aborted_at: plant time of the first braking period [s].
        braked_at: plant time the brake judged the stage at rest from the encoders [s].
        stop_time: from ``aborted_at`` until the stage was at rest for good [s]: by the true
            state (carriages stuck, platform speed below :data:`REST_SPEED`) when the plant
            reports one, else by the encoders.
        speed_at_abort: largest true joint speed when the abort took effect [m/s] (NaN
            without a true state).
        true_state: the stop time is the simulator's true one.
    """

    aborted_at: float
    braked_at: float
    stop_time: float
    speed_at_abort: float
    true_state: bool

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (SI units)."""
        return {"aborted_at_s": self.aborted_at, "braked_at_s": self.braked_at,
                "stop_time_s": self.stop_time, "speed_at_abort_m_s": self.speed_at_abort,
                "true_state": self.true_state}


def true_at_rest(state: Any, speed: float = REST_SPEED) -> bool | None:
    """Whether a simulated state is at rest; None if the state has no true velocities.

    At rest: every carriage stuck (its velocity exactly zero: held by static friction) and
    the platform slower than ``speed`` [m/s] (and :data:`REST_RATE`).
    """
    carriage = getattr(state, "carriage_velocity", None)
    velocity = getattr(state, "velocity", None)
    if carriage is None or velocity is None:
        return None
    v = np.asarray(velocity, dtype=float)
    return bool(np.all(np.asarray(carriage) == 0.0) and math.hypot(v[0], v[1]) < speed
                and abs(v[2]) < REST_RATE)


def _speed(state: Any) -> float:
    carriage = getattr(state, "carriage_velocity", None)
    return float(np.max(np.abs(carriage))) if carriage is not None else math.nan


def safe_stop(plant: Plant, controller: AbortableController, *, confirm: float = 0.005,
              max_time: float = 1.0, rest_speed: float = REST_SPEED) -> StopReport:
    """Brake ``plant`` to rest after ``controller.abort()`` and report when it stopped.

    Runs the controller's brake each period until it judges the stage at rest from the
    encoders and, on a simulator, until the true state has been at rest (:func:`true_at_rest`)
    for ``confirm`` [s] as well, so that a stage that only paused (or still rings on its
    limbs) is not reported stopped.

    Args:
        plant: the stage the aborted run was on.
        controller: the aborted controller (its brake and abort time are used).
        confirm: how long the true state must stay at rest [s].
        max_time: longest braking [s]; a stage not at rest by then has ``stop_time``
            ``max_time``.
        rest_speed: the platform speed that counts as at rest [m/s] (:func:`true_at_rest`).

    Raises:
        ParameterError: the controller was not aborted.
    """
    as_instance(plant, Plant, "plant")
    as_instance(controller, AbortableController, "controller")
    max_time = in_range(max_time, "max_time", 0.0, 3600.0, lo_open=True)
    if not controller.aborted:
        raise ParameterError("safe_stop needs an aborted controller (call abort() first)",
                             name="controller")
    confirm = in_range(confirm, "confirm", 0.0, 1.0)
    rest_speed = positive(rest_speed, "rest_speed")
    dt = controller.dt
    state = plant.state
    if controller.aborted_at is None:  # aborted between moves: brake from here
        state = plant.step(controller.step(state.t, state.encoders), dt)
    assert controller.aborted_at is not None
    t_abort = controller.aborted_at
    speed = _speed(state)
    truth = true_at_rest(state, rest_speed)
    rest_since: float | None = state.t if truth else None
    braked_at: float | None = None
    while state.t < t_abort + max_time:
        state = plant.step(controller.step(state.t, state.encoders), dt)
        if controller.brake.at_rest and braked_at is None:
            braked_at = state.t
        truth = true_at_rest(state, rest_speed)
        if truth:
            rest_since = state.t if rest_since is None else rest_since
        else:
            rest_since = None
        if braked_at is not None and (truth is None or (
                rest_since is not None and state.t - rest_since >= confirm)):
            break
    braked = braked_at if braked_at is not None else state.t
    if truth is None:
        return StopReport(t_abort, braked, braked - t_abort, speed, False)
    stopped = rest_since if rest_since is not None else t_abort + max_time
    return StopReport(t_abort, braked, max(stopped - t_abort, 0.0), speed, True)


__all__ = ["ABORT_FAULT", "REST_RATE", "REST_SPEED", "AbortableController", "Brake",
           "ObservedPlant", "Pacer", "Sink", "StopReport", "safe_stop", "true_at_rest"]
