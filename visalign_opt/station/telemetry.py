"""What one lane of a run has shown so far: decimated states, camera frames, looks, a phase.

:class:`Telemetry` is the sink of the probes (:mod:`visalign_opt.station.probes`): the run's
worker thread writes it, the server reads it (the samples, frames and cycles under its
``lock``). A :class:`Frame` is one published camera frame (base64 JPEG, see
:mod:`visalign_opt.station.frames`) with its detection; :func:`frames_of` makes the frames
of one capture.
"""

from __future__ import annotations

import dataclasses
import itertools
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..pose import Pose2D
from .frames import detection_dict, encode_jpeg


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
                 # a copy first: the loop adds a cycle's tact parts while a handler reads it
                 # (dict.copy runs under the GIL in one piece; iterating the live dict would not)
                 "timing_ms": {k: v * 1e3 for k, v in c.timing.copy().items()},
                 "detections": [detection_dict(d) for d in c.detections]} for c in cycles]


__all__ = ["Frame", "Telemetry", "frames_of"]
