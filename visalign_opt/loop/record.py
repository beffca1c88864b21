"""Recorded runs: everything a look-and-move alignment saw and did, on disk, and read back.

``align(..., record=PATH)`` (or :func:`write_run`) writes a folder a field engineer can carry
home from a machine; :func:`load_run` reads it; :mod:`visalign_opt.loop.replay` re-runs its
vision. The format (``FORMAT``, version ``VERSION``)::

    PATH/
      run.json                      the run: outcome, fit, tolerance, calibrated cameras and
                                    mark specs, and per look its pose estimate, detections,
                                    measured and true misalignment, target, timing
      frames/camera-1/look-00.png   every frame, lossless, as captured (8/16-bit PNG; float32
      frames/camera-2/look-00.png   frames as TIFF); one folder per camera, in look order
      traces.npz                    per move ``move-KK/<signal>`` and ``hold/<signal>``: the
                                    reference, encoders, commands, true pose, limb and
                                    internal forces, solve and step times (see Traces)

Numbers in ``run.json`` are written with Python's shortest round-trip repr, so they read back
bit for bit. Each camera's folder is a folder of frames :class:`~visalign_opt.vision.SourceRig`
can replay through :func:`~visalign_opt.loop.align` again.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from .._validate import as_instance, choice, flag
from .._version import __version__
from ..exceptions import InputError, ParameterError
from ..pose import Pose2D
from .protocols import CameraRig
from .results import FITS, AlignmentResult, Cycle, JointTolerance, Traces

#: the ``format`` field of ``run.json``
FORMAT = "visalign-run"
#: the format version this code writes and reads
VERSION = 1
#: the file names inside a recorded run's folder
RUN_FILE, TRACES_FILE, FRAMES_DIR = "run.json", "traces.npz", "frames"


@dataclass(frozen=True, eq=False)
class RecordedLook:
    """One look of a recorded run.

    Attributes:
        index: the look's number (the look after the hold has the next one).
        after_hold: the look taken after the post-alignment hold.
        frames: each camera's frame file, relative to the run's folder.
        pose_estimate: the platform pose from the encoders at the look.
        detections: each camera's detection as recorded (``MarkDetection.to_dict()``).
        measured: the misalignment measured, or None (marks lost).
        true: the true misalignment (simulation), or None.
        target: the commanded pose, or None.
        traces: the key of the move's traces in ``traces.npz``, or None (no move).
        timing: the tact-time parts [s].
    """

    index: int
    after_hold: bool
    frames: tuple[str, ...]
    pose_estimate: Pose2D
    detections: tuple[dict[str, Any], ...]
    measured: Pose2D | None
    true: Pose2D | None
    target: Pose2D | None
    traces: str | None
    timing: dict[str, float]


@dataclass(frozen=True, eq=False)
class RecordedRun:
    """A run read back by :func:`load_run`.

    Attributes:
        path: the run's folder.
        meta: ``run.json`` as read (outcome, tolerance, versions).
        cameras: the calibrated cameras the run measured with.
        specs: the mark specs its detectors looked for, one per camera.
        fit: how mark centres became a correction (see :data:`~visalign_opt.loop.FITS`).
        detector: ``"default"`` (the sub-pixel detector, or the method each detection names)
            or ``"custom"`` (a caller's detector: replay needs it again).
        looks: every look, in order.
    """

    path: Path
    meta: dict[str, Any]
    cameras: tuple[Any, ...]
    specs: tuple[Any, ...]
    fit: str
    detector: str
    looks: tuple[RecordedLook, ...]

    def image(self, look: RecordedLook, camera: int) -> np.ndarray:
        """The frame of camera ``camera`` (0-based) at ``look``, as recorded."""
        from ..vision import read_image

        return read_image(self.path / look.frames[camera])

    def traces(self, key: str) -> Traces:
        """The traces recorded under ``key`` (a look's ``traces``, or ``"hold"``).

        Raises:
            InputError: no such key in ``traces.npz``.
        """
        with np.load(self.path / TRACES_FILE) as data:
            names = [f"{key}/{f.name}" for f in fields(Traces)]
            if not all(n in data.files for n in names):
                raise InputError(f"{self.path / TRACES_FILE} has no traces {key!r}",
                                 name="key")
            return Traces(*(data[n] for n in names))


def write_run(result: AlignmentResult, path: str | os.PathLike[str], rig: CameraRig, *,
              fit: str = "rigid", custom_detector: bool = False) -> Path:
    """Write ``result`` (with its frames) as a recorded run in the folder ``path``.

    Args:
        result: an :class:`AlignmentResult` that kept its images (``keep_images=True``).
        path: the folder to write; it must not exist or be empty.
        rig: the camera rig of the run (its calibrated cameras and mark specs are recorded).
        fit: the fit the run used.
        custom_detector: the run used a caller's detector (replay must be given it).

    Returns:
        The folder.

    Raises:
        ParameterError: ``result`` is not an AlignmentResult or has no images.
        InputError: ``path`` is a non-empty folder or a file, or cannot be written.
    """
    from ..vision import write_image

    if not isinstance(result, AlignmentResult):
        raise ParameterError(f"result must be an AlignmentResult, got {type(result).__name__}",
                             name="result")

    as_instance(rig, CameraRig, "rig")
    choice(fit, "fit", FITS)
    flag(custom_detector, "custom_detector")
    looks = list(result.cycles) + ([result.final_look] if result.final_look else [])
    n_cameras = len(rig.cameras)
    if any(len(c.images) != n_cameras for c in looks):
        raise ParameterError("a run is recorded with its frames: align(..., keep_images=True)",
                             name="result")
    root = new_run_folder(path)
    arrays: dict[str, np.ndarray] = {}
    entries = []
    for k, cycle in enumerate(looks):
        files = []
        for cam, image in enumerate(cycle.images):
            suffix = ".tif" if image.dtype == np.float32 else ".png"
            name = f"{FRAMES_DIR}/camera-{cam + 1}/look-{cycle.index:02d}{suffix}"
            write_image(root / name, image)
            files.append(name)
        key = None
        if cycle.traces is not None:
            key = f"move-{cycle.index:02d}"
            arrays.update(_trace_arrays(key, cycle.traces))
        entries.append(_look_entry(cycle, files, key, after_hold=k == len(result.cycles)))
    if result.hold is not None:
        arrays.update(_trace_arrays("hold", result.hold))
    meta = {
        "format": FORMAT, "version": VERSION, "visalign_opt": __version__,
        "controller": result.controller, "success": bool(result.success),
        "reason": str(result.reason), "message": result.message, "fit": fit,
        "detector": "custom" if custom_detector else "default",
        "tolerance": _tolerance(result.tolerance),
        "cameras": [asdict(c) for c in rig.cameras], "specs": [asdict(s) for s in rig.specs],
        "looks": entries, "hold": "hold" if result.hold is not None else None,
    }
    try:
        np.savez_compressed(root / TRACES_FILE, allow_pickle=False, **arrays)
        (root / RUN_FILE).write_text(json.dumps(meta, indent=1, allow_nan=False) + "\n")
    except OSError as err:
        raise InputError(f"cannot write the run to {root}: {err.strerror or err}",
                         name="record") from err
    return root


def load_run(path: str | os.PathLike[str]) -> RecordedRun:
    """Read a recorded run's folder (frames are read on demand).

    Raises:
        InputError: not a recorded run (no ``run.json``, another format or version, a field
            missing or malformed).
    """
    from ..vision import Camera, MarkSpec

    root = _folder(path, "path")
    try:
        meta = json.loads((root / RUN_FILE).read_text())
    except FileNotFoundError:
        raise InputError(f"{root} is not a recorded run (no {RUN_FILE})", name="path") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"cannot read {root / RUN_FILE}: {err}", name="path") from err
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise InputError(f"{root / RUN_FILE} is not a {FORMAT} file", name="path")
    if meta.get("version") != VERSION:
        raise InputError(f"{root / RUN_FILE} is version {meta.get('version')!r}; this "
                         f"visalign_opt reads version {VERSION}", name="path")
    try:
        cameras = tuple(Camera(**c) for c in meta["cameras"])
        specs = tuple(MarkSpec(**s) for s in meta["specs"])
        looks = tuple(_read_look(entry) for entry in meta["looks"])
        fit, detector = str(meta["fit"]), str(meta["detector"])
    except (KeyError, TypeError, ValueError) as err:  # the library's own errors are ValueErrors
        raise InputError(f"{root / RUN_FILE} is malformed: {err}", name="path") from err
    if any(len(look.frames) != len(cameras) or len(look.detections) != len(cameras)
           for look in looks) or len(specs) != len(cameras):
        raise InputError(f"{root / RUN_FILE} is malformed: not one spec, frame and detection "
                         "per camera", name="path")
    return RecordedRun(root, meta, cameras, specs, fit, detector, looks)


def _folder(path: Any, name: str) -> Path:
    """``path`` as a Path, if it can name a folder (a :class:`InputError` otherwise)."""
    text = os.fspath(path) if isinstance(path, str | os.PathLike) else None
    if not isinstance(text, str) or not text or "\0" in text:
        raise InputError(f"{name} must be a folder name, got {path!r}", name=name)
    return Path(text)


# -- writing ------------------------------------------------------------------------------
def new_run_folder(path: Any) -> Path:
    """``path`` as a new or empty folder."""
    root = _folder(path, "record")
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        raise InputError(f"record: {root} exists and is not an empty folder", name="record")
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(f"record: cannot create {root}: {err.strerror or err}",
                         name="record") from err
    return root


def _trace_arrays(key: str, traces: Traces) -> dict[str, np.ndarray]:
    return {f"{key}/{f.name}": np.asarray(getattr(traces, f.name)) for f in fields(Traces)}


def _pose(p: Pose2D | None) -> list[float] | None:
    return None if p is None else [p.x, p.y, p.phi]


def _look_entry(cycle: Cycle, files: list[str], traces: str | None, *,
                after_hold: bool) -> dict[str, Any]:
    return {
        "index": cycle.index, "after_hold": after_hold, "frames": files,
        "pose_estimate": _pose(cycle.pose_estimate),
        "detections": [_finite(d.to_dict()) for d in cycle.detections],
        "measured": _pose(cycle.measured), "true": _pose(cycle.true),
        "target": _pose(cycle.target),
        "q_target": None if cycle.q_target is None else [float(v) for v in cycle.q_target],
        "settled": bool(cycle.settled), "traces": traces,
        "timing": {k: float(v) for k, v in cycle.timing.items()},
    }


def _finite(d: dict[str, Any]) -> dict[str, Any]:
    """A detection's dict with non-finite timings dropped (JSON has no NaN)."""
    d["timings"] = {k: v for k, v in d["timings"].items() if math.isfinite(v)}
    return d


def _tolerance(tol: Any) -> dict[str, Any]:
    if isinstance(tol, JointTolerance):
        return {"kind": "joint", "joint": tol.joint, "axes": list(tol.axes)}
    return {"kind": "task", "xy": tol.xy, "phi": tol.phi,
            "uncertainty_xy": tol.uncertainty_xy, "uncertainty_phi": tol.uncertainty_phi}


# -- reading ------------------------------------------------------------------------------
def _read_pose(value: Any) -> Pose2D | None:
    return None if value is None else Pose2D(*(float(v) for v in value))


def _read_look(entry: dict[str, Any]) -> RecordedLook:
    pose_estimate = _read_pose(entry["pose_estimate"])
    if pose_estimate is None:
        raise ValueError("a look without its pose estimate")
    return RecordedLook(
        int(entry["index"]), bool(entry["after_hold"]), tuple(str(f) for f in entry["frames"]),
        pose_estimate, tuple(dict(d) for d in entry["detections"]),
        _read_pose(entry["measured"]), _read_pose(entry["true"]), _read_pose(entry["target"]),
        None if entry["traces"] is None else str(entry["traces"]),
        {str(k): float(v) for k, v in entry["timing"].items()})


__all__ = ["FORMAT", "VERSION", "RecordedLook", "RecordedRun", "load_run", "write_run"]
