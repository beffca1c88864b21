"""A camera rig over real frame sources: one camera, video, stream or folder of frames each.

:class:`SourceRig` is a :class:`~visalign_opt.loop.protocols.CameraRig` whose
:meth:`~SourceRig.capture` takes the next frame of every source — a ``cv2.VideoCapture``
device index, a video file, a stream URL, or a folder of recorded frames (anything
:func:`~visalign_opt.vision.sources.frame_source` opens) — so :func:`~visalign_opt.loop.align`
runs on real cameras, or on the frames of a recorded run (:mod:`visalign_opt.loop.record`),
exactly as on the simulated :class:`~visalign_opt.sim.Scene`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from ..exceptions import InputError, ParameterError
from ..pose import Pose2D
from .camera import Camera
from .marks import MarkSpec
from .sources import Frame, frame_source, is_frame_source


@dataclass(frozen=True, eq=False)
class SourceCapture:
    """The frames of one capture request, one per camera.

    Attributes:
        images: one grey frame per camera, (H, W) each, uint8 or uint16.
        t_frame: wall time from the request until every frame was read [s].
        timestamps: each source's own timestamp of its frame [s].
        names: each frame's name (its file name, or ``"frame N"``).
    """

    images: tuple[Any, ...]
    t_frame: float
    timestamps: tuple[float, ...]
    names: tuple[str, ...]


class SourceRig:
    """Calibrated cameras whose frames come from real sources, in order.

    Args:
        cameras: one calibrated :class:`Camera` per mark pair.
        specs: the mark geometry in each camera's pixels (same order).
        sources: one source per camera: a camera index, a video file, a stream URL, a folder
            of frames (see :func:`~visalign_opt.vision.sources.frame_source`), or any iterable
            of :class:`~visalign_opt.vision.sources.Frame`.
        truth: ``truth(pose) -> Pose2D``, the best knowledge of the true correction at a
            platform pose (e.g. a replayed simulation's); default None: a real rig does not
            know it, and :meth:`true_misalignment` returns None.
        fps: frame rate for the timestamps of a folder of frames [1/s].

    Raises:
        ParameterError: not one camera, spec and source per mark pair (at least two), or
            ``truth`` not callable.
        InputError: a source that cannot be opened.
    """

    def __init__(self, cameras: Sequence[Camera], specs: Sequence[MarkSpec],
                 sources: Sequence[Any], *, truth: Callable[[Pose2D], Pose2D] | None = None,
                 fps: float = 15.0) -> None:
        self._cameras = _typed(cameras, Camera, "cameras")
        self._specs = _typed(specs, MarkSpec, "specs")
        if isinstance(sources, str | bytes) or not isinstance(sources, Sequence):
            raise ParameterError(f"sources must be one source per camera, got {sources!r}",
                                 name="sources")
        if not len(self._cameras) == len(self._specs) == len(sources) >= 2:
            raise ParameterError(f"need one camera, spec and source per mark pair (at least "
                                 f"2), got {len(self._cameras)}, {len(self._specs)} and "
                                 f"{len(sources)}", name="sources")
        if truth is not None and not callable(truth):
            raise ParameterError(f"truth must be callable or None, got {truth!r}",
                                 name="truth")
        self._truth = truth
        self._frames: list[Iterator[Frame]] = [iter(_open(s, fps)) for s in sources]
        self.sources = tuple(sources)

    @property
    def cameras(self) -> tuple[Camera, ...]:
        """The calibrated cameras."""
        return self._cameras

    @property
    def specs(self) -> tuple[MarkSpec, ...]:
        """The mark geometry in each camera's pixels."""
        return self._specs

    def capture(self, pose: Pose2D, *, t: float | None = None) -> SourceCapture:
        """The next frame of every source.

        ``pose`` and ``t`` are the loop's; a real rig captures whatever the stage shows.

        Raises:
            InputError: a source has no frame left (a recording or a video at its end, a
                camera that stopped delivering).
        """
        t0 = time.perf_counter()
        frames = []
        for k, frames_of in enumerate(self._frames):
            frame = next(frames_of, None)
            if frame is None:
                raise InputError(f"camera {k + 1}: no frame left in {self.sources[k]!r}",
                                 name="sources")
            if not isinstance(frame, Frame):
                raise InputError(f"camera {k + 1}: a source gave {type(frame).__name__}, "
                                 "not a Frame", name="sources")
            frames.append(frame)
        return SourceCapture(tuple(f.image for f in frames), time.perf_counter() - t0,
                             tuple(f.t for f in frames), tuple(f.name for f in frames))

    def true_misalignment(self, pose: Pose2D) -> Pose2D | None:
        """``truth(pose)`` if the rig was given one, else None (unknown)."""
        return None if self._truth is None else self._truth(pose)


def _typed(items: Any, kind: type, name: str) -> tuple[Any, ...]:
    """``items`` as a tuple of ``kind`` (a :class:`ParameterError` otherwise)."""
    if isinstance(items, str | bytes) or not isinstance(items, Sequence) or not all(
            isinstance(item, kind) for item in items):
        raise ParameterError(f"{name} must be a sequence of {kind.__name__}, got {items!r}",
                             name=name)
    return tuple(items)


def _open(source: Any, fps: float) -> Iterable[Frame]:
    """A source name opened with :func:`frame_source`; an iterable of frames as it is."""
    if is_frame_source(source) or isinstance(source, str | bytes | int):
        return frame_source(source, fps=fps)
    if isinstance(source, Sequence) and not all(isinstance(f, Frame) for f in source):
        raise InputError("a list of frames must hold Frame objects", name="sources")
    if isinstance(source, Iterable):  # a generator of frames is checked frame by frame
        return source
    raise InputError(f"a source must be a camera index, a video, a URL, a folder or frames, "
                     f"got {source!r}", name="sources")


__all__ = ["SourceCapture", "SourceRig"]
