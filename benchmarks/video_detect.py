"""Detection over a video and a folder of frames: frames per second and error against truth.

300 frames (640×480, the paper's marks at random positions, noise σ 5, illumination gradient)
are rendered with their ground truth and written as two lossless videos — raw 8-bit grey
(``Y800``, what machine-vision recorders write; decodes in ~0.9 ms) and FFV1 (compressed;
~4 ms) — and as a folder of 16-bit PNGs; ``visalign_opt.vision.sources`` reads them back and
the sub-pixel detector runs on every frame, the way ``visalign detect VIDEO_OR_FOLDER`` does
(decoding here, detection in one worker per core; timed together). Per source: frames found,
frames per second, RMS and largest centre error [px].

Run ``python benchmarks/video_detect.py [--json PATH] [--fast]``; writes
``results/video_detect_benchmark.json`` (``--fast``: 30 frames, ``..._fast.json``).
"""

from __future__ import annotations

import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from _common import cli_main, parse_args

from visalign_opt.reporting import markdown_table, write_json
from visalign_opt.vision import MarkSpec, render_marks
from visalign_opt.vision.imageio import write_image
from visalign_opt.vision.sources import detect_frames, frame_source

DEFAULT_JSON = "results/video_detect_benchmark.json"
FAST_JSON = "results/video_detect_benchmark_fast.json"
SHAPE = (480, 640)


def render(n: int, seed: int = 0) -> tuple[list[np.ndarray], np.ndarray]:
    """``n`` frames and their true (ring x, y, cross x, y) [px], shape (n, 4)."""
    rng = np.random.default_rng(seed)
    spec, frames, truth = MarkSpec.paper(), [], []
    for _ in range(n):
        ring = rng.uniform([130.0, 130.0], [510.0, 350.0])
        cross = ring + rng.uniform(-60.0, 60.0, 2)
        image, t = render_marks(spec, circle=tuple(ring), cross=tuple(cross), shape=SHAPE,
                                noise_sigma=5.0, gradient=(0.2, 0.1), rng=rng)
        frames.append(image)
        truth.append([*t.circle, *t.cross])
    return frames, np.array(truth)


def write_video(frames: list[np.ndarray], path: Path, codec: str = "Y800") -> Path:
    """A lossless video (``codec``: ``"Y800"`` raw grey or ``"FFV1"``) of ``frames``, 15 fps."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*codec), 15.0,
                             (SHAPE[1], SHAPE[0]), isColor=False)
    for image in frames:
        writer.write(image)
    writer.release()
    return path


def measure(source: str, truth: np.ndarray) -> dict:
    """Frames found, frames per second, RMS / largest centre error of one source."""
    spec = MarkSpec.paper()
    found, errors = 0, []
    t0 = time.perf_counter()
    for frame, det in detect_frames(frame_source(source), spec):
        if det.ok:
            found += 1
            got = np.array([*det.circle, *det.cross])
            errors.append(np.hypot(*(got - truth[frame.index]).reshape(2, 2).T))
    wall = time.perf_counter() - t0
    err = np.concatenate(errors) if errors else np.array([np.nan])
    return {"frames": len(truth), "found": found, "fps": len(truth) / wall,
            "rms_px": float(np.sqrt(np.mean(err ** 2))), "max_px": float(np.max(err))}


@cli_main("video_detect.py")
def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args("Detection over a video and a folder: fps and accuracy.", argv,
                      default_json=DEFAULT_JSON)
    cv2.setNumThreads(1)
    n = 30 if args.fast else 300
    frames, truth = render(n)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        raw = write_video(frames, Path(tmp) / "raw.avi", "Y800")
        ffv1 = write_video(frames, Path(tmp) / "ffv1.avi", "FFV1")
        folder = Path(tmp) / "frames"
        folder.mkdir()
        for i, image in enumerate(frames):  # 16-bit, as a scientific camera writes them
            write_image(folder / f"frame_{i:05d}.png", image.astype(np.uint16) * 257)
        for name, source in (("raw (Y800) video", raw), ("FFV1 video", ffv1),
                             ("16-bit PNG folder", folder)):
            rows.append({"source": name, **measure(str(source), truth)})
    print(markdown_table(rows, ["source", "frames", "found", "fps", "rms_px", "max_px"],
                         ["source", "frames", "found", "frames/s", "RMS [px]", "max [px]"]))
    print("\ndecoding in this process, detection in one forked worker per core (OpenCV "
          "single-threaded); decode and detection timed together")
    write_json(args.json or (FAST_JSON if args.fast else DEFAULT_JSON),
               {"rows": rows, "fast": args.fast, "shape": SHAPE})
    return 0


if __name__ == "__main__":
    sys.exit(main())
