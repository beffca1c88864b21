"""The detection stream: order, the detections of detect_marks, errors and stops mid-stream."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import asdict

import cv2
import numpy as np
import pytest
from subprocesses import sigint_default

from visalign_opt._cli_errors import EXIT_ERROR, EXIT_FAILED, EXIT_INTERRUPTED
from visalign_opt.exceptions import InputError
from visalign_opt.vision import MarkSpec, detect_marks, render_marks
from visalign_opt.vision.imageio import read_image, write_image
from visalign_opt.vision.sources import Frame, detect_frames, frame_source
from visalign_opt.vision.stream import prefetch

N = 8
BLANK = 5  # the index of a blank frame: no marks


def _readers() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == "frame-reader"]


def _same(a, b) -> bool:
    """The same status, centres and angle, bit for bit."""
    return (a.status, a.circle, a.cross, a.cross_angle) == (b.status, b.circle, b.cross,
                                                            b.cross_angle)


def _video(path, frames) -> str:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"Y800"), 15.0, (640, 480),
                             isColor=False)
    for image in frames:
        writer.write(image)
    writer.release()
    return str(path)


@pytest.fixture(scope="module")
def frames():
    """N rendered 8-bit frames at random mark positions, one of them blank."""
    rng = np.random.default_rng(3)
    out = []
    for _ in range(N):
        ring = rng.uniform([150.0, 150.0], [490.0, 330.0])
        image, _ = render_marks(MarkSpec.paper(), circle=tuple(ring), cross=tuple(
            ring + rng.uniform(-50.0, 50.0, 2)), noise_sigma=5.0, rng=rng)
        out.append(image)
    out[BLANK] = np.zeros_like(out[0])
    return out


@pytest.fixture(scope="module")
def video(frames, tmp_path_factory):
    return _video(tmp_path_factory.mktemp("stream") / "raw.avi", frames)


@pytest.mark.parametrize("workers", [1, 2])
def test_a_video_gives_detect_marks_on_the_written_frames_in_order(video, frames, workers):
    """Every frame, in order, with the very detection detect_marks gives on the frame written."""
    got = list(detect_frames(frame_source(video), workers=workers))
    assert [f.index for f, _ in got] == list(range(N))
    assert all(_same(d, detect_marks(frames[f.index])) for f, d in got)
    assert got[BLANK][1].status == "no_marks" and sum(d.ok for _, d in got) == N - 1
    assert not _readers()


def test_a_grey_video_is_read_as_written_and_as_through_bgr(video, frames):
    """The grey frames equal the written ones and OpenCV's BGR-then-grey reading of them."""
    capture = cv2.VideoCapture(video)
    via_bgr = []
    while (read := capture.read())[0]:
        via_bgr.append(cv2.cvtColor(read[1], cv2.COLOR_BGR2GRAY))
    capture.release()
    got = [f.image for f in frame_source(video)]
    assert len(got) == len(via_bgr) == N
    assert all(np.array_equal(a, b) and np.array_equal(a, c)
               for a, b, c in zip(got, via_bgr, frames, strict=True))


def test_prefetch_keeps_the_order_of_an_uneven_source():
    """A producer and consumer at random speeds: every item, once, in order."""
    rng = np.random.default_rng(0)
    pauses = rng.exponential(2e-4, 400)

    def slow():
        for i, pause in enumerate(pauses):
            time.sleep(pause)
            yield i

    got = []
    for i in prefetch(slow(), depth=3):
        time.sleep(pauses[-1 - i])
        got.append(i)
    assert got == list(range(len(pauses))) and not _readers()


def test_a_source_error_comes_after_the_items_before_it():
    """The producer's exception is raised in the consumer, after every item it yielded."""
    def failing():
        yield from range(5)
        raise InputError("frame 5 is corrupt", name="source")

    got = []
    with pytest.raises(InputError, match="frame 5 is corrupt"):
        for item in prefetch(failing(), depth=2):
            got.append(item)
    assert got == list(range(5)) and not _readers()


@pytest.mark.parametrize("how", ["close", "interrupt"])
def test_an_early_stop_ends_the_reader_and_closes_the_source(how):
    """Closing the stream, or Ctrl-C in the consumer, ends the thread and the source's finally."""
    closed = threading.Event()

    def endless():
        try:
            i = 0
            while True:
                yield i
                i += 1
        finally:
            closed.set()

    stream = prefetch(endless(), depth=4)
    if how == "close":
        assert [next(stream) for _ in range(3)] == [0, 1, 2]
        stream.close()
    else:
        with pytest.raises(KeyboardInterrupt):
            for item in stream:
                if item == 3:
                    raise KeyboardInterrupt
        stream.close()  # what leaving a `with closing(...)` does
    assert closed.is_set() and not _readers()


@pytest.fixture()
def corrupt_folder(tmp_path, frames):
    """A folder of N frames whose fourth file is not a PNG."""
    for i, image in enumerate(frames):
        write_image(tmp_path / f"f{i:03d}.png", image)
    (tmp_path / "f003.png").write_bytes(b"\x89PNG but not really")
    return tmp_path


@pytest.mark.parametrize("workers", [1, 2])
def test_a_corrupt_frame_stops_the_stream_with_the_readers_error(corrupt_folder, frames,
                                                                    workers):
    """Frames 0-2, then read_image's own error for frame 3; the reader thread ended."""
    with pytest.raises(InputError) as want:
        read_image(corrupt_folder / "f003.png")
    got = []
    with pytest.raises(InputError) as err:
        for frame, det in detect_frames(frame_source(corrupt_folder), workers=workers):
            got.append((frame.index, _same(det, detect_marks(frames[frame.index]))))
    assert str(err.value) == str(want.value)
    assert got == [(0, True), (1, True), (2, True)] and not _readers()


@pytest.mark.parametrize("workers", [1, 2])
def test_a_frame_that_is_not_an_image_raises_after_the_frames_before(frames, workers):
    """A bad image in a stream of frames: the detections before it, then detect_marks' error."""
    bad = np.zeros((4, 4), bool)
    with pytest.raises(InputError) as want:
        detect_marks(bad)
    stream = [Frame(i, i / 15.0, bad if i == 2 else frames[i], f"frame {i}") for i in range(N)]
    got = []
    with pytest.raises(InputError) as err:
        for frame, _ in detect_frames(stream, workers=workers):
            got.append(frame.index)
    assert got == [0, 1] and str(err.value) == str(want.value)


def test_cli_reports_a_corrupt_frame_once_after_the_lines_before(corrupt_folder):
    """`visalign detect FOLDER`: lines for frames 0-2, one error line naming the file, exit 2."""
    proc = subprocess.run([sys.executable, "-m", "visalign_opt.cli", "detect",
                           str(corrupt_folder), "--json"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == EXIT_ERROR
    assert [json.loads(line)["index"] for line in proc.stdout.splitlines()] == [0, 1, 2]
    assert proc.stderr.count("\n") == 1 and "f003.png" in proc.stderr


def test_cli_exits_1_on_a_blank_frame_with_the_same_lines(video, frames):
    """Exit 1 for the blank frame; each JSON line holds detect_marks' result on its frame."""
    proc = subprocess.run([sys.executable, "-m", "visalign_opt.cli", "detect", video, "--json"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == EXIT_FAILED, proc.stderr
    lines = [json.loads(line) for line in proc.stdout.splitlines()]
    assert [r["index"] for r in lines] == list(range(N))
    want = [json.loads(json.dumps(detect_marks(im).to_dict())) for im in frames]
    keys = ("status", "circle", "cross", "cross_angle")
    assert all(r[k] == w[k] for r, w in zip(lines, want, strict=True) for k in keys)


@pytest.mark.parametrize("workers", ["1", "2"])
def test_cli_stops_on_ctrl_c(tmp_path, frames, workers):
    """Ctrl-C to the process group mid-video: exit 130, one line on stderr, no hang."""
    long_video = _video(tmp_path / "long.avi", [frames[i % N] for i in range(2000)])
    # Ctrl-C as on a terminal, however the suite was started (see subprocesses.py)
    proc = subprocess.Popen([sys.executable, "-m", "visalign_opt.cli", "detect", long_video,
                             "--json", "--workers", workers], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True,
                            preexec_fn=sigint_default)
    try:
        assert os.read(proc.stdout.fileno(), 1 << 16)  # the stream has started
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:  # pragma: no cover - a hang: do not leave it behind
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == EXIT_INTERRUPTED
    assert err.decode().strip().splitlines() == ["visalign detect: interrupted"]


def test_to_dict_is_dataclasses_asdict_with_plain_status(frames):
    """The one-level copy gives what dataclasses.asdict gives, and a copy of the timings."""
    det = detect_marks(frames[0])
    want = asdict(det)
    want |= {"status": det.status.value, "branch": list(det.branch)}
    got = det.to_dict()
    assert got == want and json.dumps(got) == json.dumps(want)
    got["timings"]["total"] = -1.0
    assert det.timings["total"] != -1.0
