"""Frame sources: a folder of recorded frames and a video, read back against renderer truth."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from visalign_opt.exceptions import InputError
from visalign_opt.vision import MarkSpec, render_marks
from visalign_opt.vision.imageio import write_image
from visalign_opt.vision.sources import (
    FolderFrames,
    VideoFrames,
    detect_frames,
    frame_source,
    is_frame_source,
)

N = 12


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """N frames at random mark positions, as a 16-bit PNG folder and a raw grey video."""
    rng = np.random.default_rng(7)
    spec, truth, frames = MarkSpec.paper(), [], []
    for _ in range(N):
        ring = rng.uniform([150.0, 150.0], [490.0, 330.0])
        image, t = render_marks(spec, circle=tuple(ring), cross=tuple(ring + rng.uniform(
            -50.0, 50.0, 2)), noise_sigma=5.0, gradient=(0.2, 0.1), rng=rng)
        frames.append(image)
        truth.append([*t.circle, *t.cross])
    root = tmp_path_factory.mktemp("recorded")
    folder = root / "frames"
    folder.mkdir()
    for i, image in enumerate(frames):
        write_image(folder / f"f{i:03d}.png", image.astype(np.uint16) * 257)
    (folder / "notes.txt").write_text("not a frame")
    video = root / "raw.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"Y800"), 15.0, (640, 480),
                             isColor=False)
    for image in frames:
        writer.write(image)
    writer.release()
    return folder, video, np.array(truth), frames


@pytest.mark.parametrize("kind", ["folder", "video"])
def test_every_frame_in_order_and_within_0p02_px(recorded, kind):
    folder, video, truth, frames = recorded
    source = frame_source(str(folder if kind == "folder" else video))
    assert isinstance(source, FolderFrames if kind == "folder" else VideoFrames)
    assert len(source) == N
    got = list(detect_frames(source, MarkSpec.paper(), workers=2))
    assert [f.index for f, _ in got] == list(range(N))
    assert [f.t for f, _ in got] == pytest.approx(np.arange(N) / 15.0, abs=1e-6)
    if kind == "video":  # lossless: the very pixels that were written
        assert all(np.array_equal(f.image, frames[f.index]) for f, _ in got)
    err = np.concatenate([np.hypot(*(np.array([*d.circle, *d.cross]) - truth[f.index])
                                   .reshape(2, 2).T) for f, d in got])
    assert all(d.ok for _, d in got) and np.sqrt(np.mean(err ** 2)) <= 0.02


def test_one_worker_gives_the_same_detections(recorded):
    folder = recorded[0]
    one = [d.circle for _, d in detect_frames(frame_source(folder), workers=1)]
    two = [d.circle for _, d in detect_frames(frame_source(folder), workers=2)]
    assert one == two


def test_bad_sources_are_refused(tmp_path, recorded):
    (tmp_path / "empty").mkdir()
    (tmp_path / "junk.avi").write_bytes(b"not a video at all")
    for bad, match in ((tmp_path / "empty", "no .png"), (tmp_path / "missing.avi", "no such"),
                       (tmp_path / "junk.avi", "cannot open"), (tmp_path / "x.png", "not a"),
                       (None, "source must be"), (True, "source must be")):
        with pytest.raises(InputError, match=match):
            frame_source(bad)
    assert is_frame_source(recorded[0]) and is_frame_source("3") and not is_frame_source("a.png")


def test_cli_prints_one_json_line_per_frame(recorded):
    folder = recorded[0]
    proc = subprocess.run([sys.executable, "-m", "visalign_opt.cli", "detect", str(folder),
                           "--json"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = [json.loads(line) for line in proc.stdout.splitlines()]
    assert [r["index"] for r in lines] == list(range(N)) and all(r["status"] == "ok"
                                                                 for r in lines)
    proc = subprocess.run([sys.executable, "-m", "visalign_opt.cli", "detect", str(folder),
                           "--overlay", str(folder / "o.png")], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "overlay" in proc.stderr
