"""Frame sources beyond single image files: a folder of recorded frames, a video, a camera.

:func:`frame_source` opens what a user points at — a folder of PNG/TIFF/BMP frames (sorted by
name, 8 or 16 bit), a video file, a stream URL or a camera device index — as an iterable of
:class:`Frame` (index, timestamp, grey image). :func:`detect_frames` (from
:mod:`visalign_opt.vision.stream`) runs the mark detector over one. A lossless codec keeps
sub-pixel accuracy — raw 8-bit grey (``Y800``, the fastest to decode, and read as stored, with
no colour conversion) or FFV1 (``benchmarks/video_detect.py`` measures both); a lossy one
(MJPG, H.264) costs it.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from .._validate import positive
from ..exceptions import InputError
from .imageio import SUFFIXES, _quiet_codecs, read_image
from .stream import detect_frames

#: file names taken as videos
VIDEO_SUFFIXES = (".avi", ".mkv", ".mp4", ".mov", ".webm", ".mjpeg")
#: ``CAP_PROP_CODEC_PIXEL_FORMAT`` of an 8-bit grey video (FFmpeg's ``gray``)
GREY_FOURCC = cv2.VideoWriter.fourcc(*"Y800")
#: prefixes taken as stream URLs
STREAM_PREFIXES = ("rtsp://", "rtmp://", "http://", "https://", "udp://", "tcp://")


@dataclass(frozen=True, eq=False)
class Frame:
    """One frame of a source.

    Attributes:
        index: position in the source, from 0.
        t: timestamp [s]: the video's own, or ``index / fps`` for a folder.
        image: the grey frame, 2-D, uint8 or uint16.
        name: the file name (a folder) or ``"frame N"``.
    """

    index: int
    t: float
    image: np.ndarray
    name: str


class FolderFrames:
    """The image files of a folder, in name order, as frames ``fps`` apart.

    Raises:
        InputError: not a folder, or no PNG/TIFF/BMP file in it.
    """

    def __init__(self, folder: str | os.PathLike[str], *, fps: float = 15.0) -> None:
        if not isinstance(folder, str | os.PathLike):
            raise InputError(f"folder must be a path, got {type(folder).__name__}",
                             name="source")
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise InputError(f"no such folder: {self.folder}", name="source")
        self.fps = positive(fps, "fps")
        self.files = sorted(p for p in self.folder.iterdir()
                            if p.is_file() and p.suffix.lower() in SUFFIXES)
        if not self.files:
            raise InputError(f"no {'/'.join(SUFFIXES)} frames in {self.folder}", name="source")

    def __len__(self) -> int:
        return len(self.files)

    def __iter__(self) -> Iterator[Frame]:
        for i, path in enumerate(self.files):
            yield Frame(i, i / self.fps, read_image(path), path.name)


class VideoFrames:
    """The frames of a video file, a stream or a camera, through ``cv2.VideoCapture``.

    Colour frames are converted to grey. The timestamp is the capture's own position
    (``CAP_PROP_POS_MSEC``) where it has one, else ``index / fps``.

    Raises:
        InputError: the source cannot be opened.
    """

    def __init__(self, source: str | int, *, fps: float = 15.0) -> None:
        self.source = source
        self.fps = positive(fps, "fps")
        with _quiet_codecs():
            capture = cv2.VideoCapture(source)
            opened = capture.isOpened()
            ok = opened and capture.grab()  # a file OpenCV cannot decode opens but gives none
        capture.release()
        if not ok:
            raise InputError(f"cannot open the video source {source!r} (missing, not a video, "
                             "or no codec for it)", name="source")

    def __len__(self) -> int:
        capture = cv2.VideoCapture(self.source)
        n = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
        capture.release()
        return max(n, 0)  # a stream or camera does not know: 0

    def __iter__(self) -> Iterator[Frame]:
        capture = cv2.VideoCapture(self.source)
        if capture.get(cv2.CAP_PROP_CODEC_PIXEL_FORMAT) == GREY_FOURCC:
            # an 8-bit grey video as it is stored: no grey -> BGR -> grey round trip (the same
            # pixels, 10x cheaper to decode)
            capture.set(cv2.CAP_PROP_CONVERT_RGB, 0)
        try:
            index = 0
            while True:
                with _quiet_codecs():
                    ok, image = capture.read()
                if not ok:
                    return
                if image.ndim == 3:
                    image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
                msec = capture.get(cv2.CAP_PROP_POS_MSEC)
                t = msec * 1e-3 if msec > 0 or index == 0 else index / self.fps
                yield Frame(index, float(t), np.ascontiguousarray(image), f"frame {index}")
                index += 1
        finally:
            capture.release()


def _kind(source: Any) -> str | None:
    """What ``source`` names: ``"camera"``, ``"stream"``, ``"folder"``, ``"video"`` or None."""
    if isinstance(source, int) and not isinstance(source, bool):
        return "camera"
    if not isinstance(source, str | os.PathLike):
        return None
    text = os.fspath(source)
    if text.isdigit():
        return "camera"
    if text.startswith(STREAM_PREFIXES):
        return "stream"
    if Path(text).is_dir():
        return "folder"
    return "video" if Path(text).suffix.lower() in VIDEO_SUFFIXES else None


def frame_source(source: Any, *, fps: float = 15.0) -> FolderFrames | VideoFrames:
    """Open a folder of frames, a video file, a stream URL or a camera index.

    Args:
        source: a folder path, a video file (``VIDEO_SUFFIXES``), a URL
            (``STREAM_PREFIXES``), or a camera device index (an int or a string of digits).
        fps: frame rate for the timestamps of a folder (and of a video without its own).

    Raises:
        InputError: the source does not exist or cannot be opened.
    """
    kind = _kind(source)
    if kind == "camera":
        return VideoFrames(int(source), fps=fps)
    if kind == "folder":
        return FolderFrames(source, fps=fps)
    if kind == "video" and not Path(source).is_file():
        raise InputError(f"no such video file: {os.fspath(source)}", name="source")
    if kind in ("video", "stream"):
        return VideoFrames(os.fspath(source), fps=fps)
    if isinstance(source, bool) or not isinstance(source, str | int | os.PathLike):
        raise InputError(f"source must be a folder, a video, a URL or a camera index, got "
                         f"{source!r}", name="source")
    raise InputError(f"{str(source)!r} is not a folder, a video "
                     f"({', '.join(VIDEO_SUFFIXES)}), a URL or a camera index", name="source")


def is_frame_source(source: Any) -> bool:
    """Whether ``source`` names a folder, a video, a URL or a camera index (not one image)."""
    return _kind(source) is not None


__all__ = ["STREAM_PREFIXES", "VIDEO_SUFFIXES", "FolderFrames", "Frame", "VideoFrames",
           "detect_frames", "frame_source", "is_frame_source"]
