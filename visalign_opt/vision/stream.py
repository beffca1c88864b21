"""Detection over a stream of frames, with decoding, detection and writing overlapped.

:func:`detect_frames` pairs every frame of a source (:mod:`visalign_opt.vision.sources`) with
its detection, in order. With one worker (the default) a reader thread (:func:`prefetch`)
decodes up to ``depth`` frames ahead while the calling thread detects and writes; OpenCV's
decoders release the GIL, so on a second core decoding hides behind detection. With more
workers the frames go to forked processes instead, which pays off only on otherwise idle
cores: each frame is copied to a worker and its detection back (``benchmarks/video_detect.py``
measures both).

Either way a frame that cannot be decoded raises its error after the frames before it have
been yielded, and an early stop (an error, ``close()``, Ctrl-C) ends the reader thread or the
worker processes before the call returns.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import queue
import signal
import threading
from collections import deque
from collections.abc import Generator, Iterable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor
from typing import Any, TypeVar

from .._validate import integer
from .detect import MarkDetector, cached_detector
from .result import MarkDetection

T = TypeVar("T")

#: frames decoded ahead of the detector by :func:`detect_frames` (a 640x480 grey frame: 0.3 MB)
DEPTH = 8
#: how long a stopping reader thread is waited for [s] (a live stream may be mid-frame)
JOIN_TIMEOUT_S = 5.0
_POLL_S = 0.05  # how often a reader blocked on a full queue looks for a stop [s]


def prefetch(items: Iterable[T], depth: int = DEPTH) -> Generator[T, None, None]:
    """Iterate ``items`` in a reader thread, at most ``depth`` items ahead of the consumer.

    The items come out in their order; an exception raised by ``items`` is raised here, after
    the items before it. Closing this generator (or leaving a ``for`` over it by an exception,
    once the generator is released) stops the reader, closes ``items`` (its ``finally``
    releases a capture) and waits for the thread.

    Raises:
        ParameterError: ``depth`` is not an integer in 1..1024.
    """
    depth = integer(depth, "depth", minimum=1, maximum=1024)
    slots: queue.Queue[tuple[str, Any]] = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def put(entry: tuple[str, Any]) -> bool:
        while not stop.is_set():
            try:
                slots.put(entry, timeout=_POLL_S)
                return True
            except queue.Full:
                continue
        return False

    def read() -> None:
        source: Iterator[T] | None = None
        try:
            source = iter(items)
            for item in source:
                if not put(("item", item)):
                    return
            put(("end", None))
        except BaseException as err:  # handed to the consumer, raised there
            put(("error", err))
        finally:
            close = getattr(source, "close", None)  # a generator's finally runs here
            if close is not None:
                close()

    reader = threading.Thread(target=read, name="frame-reader", daemon=True)
    reader.start()
    try:
        while True:
            kind, value = slots.get()
            if kind == "item":
                yield value
            elif kind == "end":
                return
            else:
                raise value
    finally:
        stop.set()
        with contextlib.suppress(queue.Empty):
            while True:  # free a put the reader may be blocked in
                slots.get_nowait()
        reader.join(JOIN_TIMEOUT_S)


def detect_frames(frames: Iterable[Any], spec: Any = None, *, method: str = "subpixel",
                  workers: int | None = 1,
                  depth: int = DEPTH) -> Generator[tuple[Any, MarkDetection], None, None]:
    """(frame, :class:`~visalign_opt.vision.MarkDetection`) for every frame, in order.

    Args:
        frames: :class:`~visalign_opt.vision.sources.Frame` objects (anything with an
            ``image``), e.g. from :func:`~visalign_opt.vision.sources.frame_source`.
        spec: the marks; default :meth:`~visalign_opt.vision.MarkSpec.paper`.
        method: the detector (see :func:`~visalign_opt.vision.detect_marks`).
        workers: 1 (default): a reader thread decodes ``depth`` frames ahead and this thread
            detects. More: this thread decodes and ``workers`` processes detect (forked where
            the platform can, with the detector already built; threads elsewhere), at most
            two frames per worker in flight. None: one per core.
        depth: frames decoded ahead with one worker.

    The detections are those of ``detect_marks(frame.image, spec, method=method)``, whatever
    the workers; a long video never sits in memory.

    Raises:
        ParameterError: a bad spec, method, ``workers`` (1..256) or ``depth`` (1..1024).
        InputError: a frame cannot be decoded or is not an image (after the frames before it).
    """
    detector = cached_detector(spec, method=method)  # built once, before any frame
    n = integer(os.cpu_count() or 1 if workers is None else workers, "workers", minimum=1,
                maximum=256)
    if n == 1:
        with contextlib.closing(prefetch(frames, depth)) as decoded:
            for frame in decoded:
                yield frame, detector.detect(frame.image)
    else:
        yield from _pooled(frames, detector, n)


def _pooled(frames: Iterable[Any], detector: MarkDetector,
            n: int) -> Iterator[tuple[Any, MarkDetection]]:
    """:func:`detect_frames` over ``n`` worker processes (threads where fork is missing)."""
    pool: Executor
    if "fork" in multiprocessing.get_all_start_methods():
        # the forked workers inherit the built detector (the initializer's arguments are not
        # pickled under fork); Ctrl-C is left to this process, which stops them
        pool = ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("fork"),
                                   initializer=_adopt, initargs=(detector,))
        detect: Any = _detect_in_worker
    else:  # pragma: no cover - platforms without fork
        pool = ThreadPoolExecutor(max_workers=n)
        detect = detector.detect
    pending: deque[tuple[Any, Future[MarkDetection]]] = deque()
    source = iter(frames)
    try:
        error: Exception | None = None
        while True:
            try:
                frame = next(source)
            except StopIteration:
                break
            except Exception as err:  # a frame that cannot be decoded: the ones before it first
                error = err
                break
            pending.append((frame, pool.submit(detect, frame.image)))
            if len(pending) >= 2 * n:  # a detection's error is raised here, in its turn
                done, future = pending.popleft()
                yield done, future.result()
        while pending:
            done, future = pending.popleft()
            yield done, future.result()
        if error is not None:
            raise error
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        close = getattr(source, "close", None)  # a capture is released now, not at collection
        if close is not None:
            close()


_worker_detector: MarkDetector | None = None  # the detector of a forked worker process


def _adopt(detector: MarkDetector) -> None:
    """Worker start-up: keep the parent's detector; ignore Ctrl-C (the parent stops us)."""
    global _worker_detector
    _worker_detector = detector
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _detect_in_worker(image: Any) -> MarkDetection:
    assert _worker_detector is not None, "a worker started without _adopt"
    return _worker_detector.detect(image)


__all__ = ["DEPTH", "detect_frames", "prefetch"]
