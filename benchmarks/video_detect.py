"""``visalign detect VIDEO`` against ``detect_marks`` on the same frames, and accuracy per source.

600 frames (640×480, the paper's marks at random positions, noise σ 5, illumination gradient)
are rendered with their ground truth and written as two lossless videos — raw 8-bit grey
(``Y800``, what machine-vision recorders write) and FFV1 (compressed) — and as a folder of
16-bit PNGs.

Side by side, in rounds that alternate so that a busy machine slows both alike, on the raw
video:

- ``detect_marks`` on every frame, decoded beforehand into memory (the detector warm);
- the command in this process, ``visalign_opt.cli.main(["detect", VIDEO, "--json"])`` (stdout
  captured): imports and the detector's set-up done, so the per-frame cost of the stream path;
- the command as a new process, its output piped: the per-frame cost from the arrival of its
  first block of JSON lines to that of its last (start-up and the first frame's warm-up
  excluded), and the start-up itself (imports, the detector's set-up, the first frame); its
  CPU per frame is that of the 600-frame run less that of a run on the first frame alone;
- the command with ``--workers 2`` in this process, for comparison.

Per round: ms per frame (wall, and CPU time, which a busy machine disturbs less), the ratio
to ``detect_marks`` of the same round, and a check that every frame's status, centres and angle
are bit-identical to ``detect_marks``'s. Then where the command's time goes: decoding alone
(grey as stored, and through OpenCV's default BGR conversion), formatting the JSON lines, and
the start-up. Last, per source, frames found, frames per second and error against the truth.

Run ``python benchmarks/video_detect.py [--json PATH] [--fast]``; writes
``results/video_detect_benchmark.json`` (``--fast``: 30 frames, one round, ``..._fast.json``).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np
from _common import cli_main, parse_args

from visalign_opt.cli import main as visalign
from visalign_opt.reporting import markdown_table, write_json
from visalign_opt.vision import MarkSpec, detect_marks, render_marks
from visalign_opt.vision.imageio import write_image
from visalign_opt.vision.sources import detect_frames, frame_source

DEFAULT_JSON = "results/video_detect_benchmark.json"
FAST_JSON = "results/video_detect_benchmark_fast.json"
SHAPE = (480, 640)
#: the fields of a detection that must match bit for bit
SAME = ("status", "circle", "cross", "cross_angle")
#: the marks ``visalign detect`` looks for by default (``--pitch-um 10``, dark)
COMMAND_SPEC = MarkSpec(polarity="dark", pixel_pitch=10.0 * 1e-6)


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
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*codec), 15.0,
                             (SHAPE[1], SHAPE[0]), isColor=False)
    for image in frames:
        writer.write(image)
    writer.release()
    return path


def timed(run: Callable[[], object]) -> tuple[float, float, object]:
    """(wall [s], CPU of this process over all its threads [s], result) of ``run()``."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = run()
    return time.perf_counter() - t0, time.process_time() - c0, out


def reference(images: list[np.ndarray]) -> list:
    """``detect_marks`` on every image, with the command's default marks."""
    return [detect_marks(im, COMMAND_SPEC) for im in images]


def as_json(detections: list) -> list[dict]:
    """The detections as the command's JSON lines hold them."""
    return [json.loads(json.dumps(d.to_dict())) for d in detections]


def command_in_process(video: Path, *extra: str) -> list[dict]:
    """``visalign detect VIDEO --json`` in this process: its JSON lines."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = visalign(["detect", str(video), "--json", *extra])
    if code != 0:
        raise RuntimeError(f"visalign detect exited {code}")
    return [json.loads(line) for line in out.getvalue().splitlines()]


def command_process(video: Path) -> tuple[list[dict], float, float, float]:
    """``visalign detect VIDEO --json`` as a new process, its output piped as a user's would be.

    Returns:
        The JSON lines; the per-frame cost [s] from when the first block of lines arrived to
        when the last did (so without start-up and the first frame's warm-up); the start-up
        [s] (from launch to the first block, less that block's frames at the per-frame cost);
        the CPU time of the process [s], start-up included.
    """
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "visalign_opt.cli", "detect", str(video),
                             "--json"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    assert proc.stdout is not None
    chunks: list[tuple[float, int]] = []  # (arrival [s], lines so far)
    data = b""
    while block := os.read(proc.stdout.fileno(), 1 << 16):
        data += block
        chunks.append((time.perf_counter(), data.count(b"\n")))
    if proc.wait(timeout=600) != 0:
        raise RuntimeError(f"visalign detect exited {proc.returncode}")
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    (t_first, k), (t_last, n) = chunks[0], chunks[-1]
    per_frame = (t_last - t_first) / max(n - k, 1)
    lines = [json.loads(line) for line in data.decode().splitlines()]
    return lines, per_frame, t_first - t0 - k * per_frame, cpu


def identical(got: list[dict], want: list[dict]) -> bool:
    """Every frame in order, with the same status, centres and angle, bit for bit."""
    return (len(got) == len(want) and [g.get("index", i) for i, g in enumerate(got)]
            == list(range(len(want)))
            and all(g[k] == w[k] for g, w in zip(got, want, strict=True) for k in SAME))


def side_by_side(video: Path, first: Path, n: int, rounds: int) -> tuple[list[dict], bool]:
    """Rounds of detect_marks and the command on the same ``n`` frames: rows and sameness.

    The order of the measurements is reversed every other round, so that a load that rises
    or falls during the run weighs on both sides alike.
    """
    images = [f.image for f in frame_source(str(video))]
    want = as_json(reference(images))  # and warm: the detector built, its kernels loaded
    command_in_process(first)
    checks: list[bool] = []

    def marks(row: dict) -> None:
        wall, cpu, _ = timed(lambda: reference(images))
        row.update(detect_marks_ms=wall / n * 1e3, detect_marks_cpu_ms=cpu / n * 1e3)

    def command(row: dict) -> None:
        wall, cpu, got = timed(lambda: command_in_process(video))
        checks.append(identical(got, want))  # type: ignore[arg-type]
        row.update(command_ms=wall / n * 1e3, command_cpu_ms=cpu / n * 1e3)

    def process(row: dict) -> None:
        wall, _, (got, per_frame, startup, cpu) = timed(lambda: command_process(video))
        checks.append(identical(got, want))
        got, _, _, cpu_1 = command_process(first)  # the CPU of start-up and one frame
        checks.append(identical(got, want[:1]))
        row.update(process_ms=per_frame * 1e3, process_total_ms=wall / n * 1e3,
                   startup_s=startup, process_cpu_ms=(cpu - cpu_1) / (n - 1) * 1e3,
                   startup_cpu_s=cpu_1)

    def workers2(row: dict) -> None:
        wall, _, got = timed(lambda: command_in_process(video, "--workers", "2"))
        checks.append(identical(got, want))  # type: ignore[arg-type]
        row.update(workers2_ms=wall / n * 1e3)

    steps = [marks, command, process, workers2]
    rows = []
    for r in range(rounds):
        row: dict = {"round": r + 1}
        for step in steps if r % 2 == 0 else steps[::-1]:
            step(row)
        for key in ("command", "process", "process_total", "workers2"):
            row[f"{key}_ratio"] = row[f"{key}_ms"] / row["detect_marks_ms"]
        for key in ("command", "process"):
            row[f"{key}_cpu_ratio"] = row[f"{key}_cpu_ms"] / row["detect_marks_cpu_ms"]
        rows.append(row)
    return rows, all(checks)


def where_it_goes(video: Path, n: int) -> dict:
    """Per frame [ms]: decoding grey as stored and through the BGR conversion, JSON lines."""
    def decode(convert: bool) -> float:
        capture = cv2.VideoCapture(str(video))
        if not convert:
            capture.set(cv2.CAP_PROP_CONVERT_RGB, 0)
        t0 = time.perf_counter()
        while True:
            ok, image = capture.read()
            if not ok:
                break
            if convert:
                image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        capture.release()
        return (time.perf_counter() - t0) / n * 1e3

    frames = list(frame_source(str(video)))
    dets = reference([f.image for f in frames])
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        for f, d in zip(frames, dets, strict=True):
            print(json.dumps({"index": f.index, "t_s": f.t, "name": f.name, **d.to_dict()}))
    write = (time.perf_counter() - t0) / n * 1e3
    return {"decode_grey_ms": decode(False), "decode_bgr_ms": decode(True), "write_ms": write}


def accuracy(source: str, truth: np.ndarray) -> dict:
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
    args = parse_args("visalign detect VIDEO against detect_marks; accuracy per source.", argv,
                      default_json=DEFAULT_JSON)
    n, rounds = (30, 1) if args.fast else (600, 3)
    load = os.getloadavg()  # the machine may be shared: the figures are only as quiet as it
    frames, truth = render(n)
    with tempfile.TemporaryDirectory() as tmp:
        raw = write_video(frames, Path(tmp) / "raw.avi", "Y800")
        first = write_video(frames[:1], Path(tmp) / "first.avi", "Y800")
        rows, same = side_by_side(raw, first, n, rounds)
        costs = where_it_goes(raw, n)
        ffv1 = write_video(frames, Path(tmp) / "ffv1.avi", "FFV1")
        folder = Path(tmp) / "frames"
        folder.mkdir()
        for i, image in enumerate(frames):  # 16-bit, as a scientific camera writes them
            write_image(folder / f"frame_{i:05d}.png", image.astype(np.uint16) * 257)
        sources = [{"source": name, **accuracy(str(source), truth)}
                   for name, source in (("raw (Y800) video", raw), ("FFV1 video", ffv1),
                                        ("16-bit PNG folder", folder))]
    median = {key: statistics.median(r[key] for r in rows)
              for key in rows[0] if key.endswith(("_ms", "_ratio", "_s"))}
    best = {key: min(r[f"{key}_ms"] for r in rows) for key in
            ("detect_marks", "command", "process", "process_total", "workers2")}
    best_ratio = {key: best[key] / best["detect_marks"] for key in best}
    print(f"visalign detect VIDEO --json, {n} lossless {SHAPE[1]}x{SHAPE[0]} frames "
          f"(raw Y800), per frame [ms]; ratio = / detect_marks of the same round; load "
          f"average {load[0]:.1f} on {os.cpu_count()} cores at the start\n")
    print(markdown_table(
        rows, ["round", "detect_marks_ms", "command_ms", "command_ratio", "process_ms",
               "process_ratio", "process_total_ms", "process_total_ratio", "startup_s",
               "workers2_ms", "workers2_ratio"],
        ["round", "detect_marks", "command", "ratio", "new process", "ratio",
         "with start-up", "ratio", "start-up [s]", "--workers 2", "ratio"]))
    print(f"\nratio, median of the rounds (of the best times): command "
          f"{median['command_ratio']:.3f} ({best_ratio['command']:.3f}), new process "
          f"{median['process_ratio']:.3f} ({best_ratio['process']:.3f}), with its start-up "
          f"{median['process_total_ratio']:.3f} ({best_ratio['process_total']:.3f}), --workers 2 "
          f"{median['workers2_ratio']:.3f} ({best_ratio['workers2']:.3f})")
    print(f"CPU per frame (median): detect_marks {median['detect_marks_cpu_ms']:.2f} ms, "
          f"command {median['command_cpu_ms']:.2f} ms (ratio {median['command_cpu_ratio']:.3f}; "
          f"the reader thread included), new process {median['process_cpu_ms']:.2f} ms "
          f"(ratio {median['process_cpu_ratio']:.3f}; start-up, {median['startup_cpu_s']:.2f} s "
          f"of CPU, excluded); detections identical: {same}")
    print(f"where the rest goes, per frame: decoding {costs['decode_grey_ms']:.2f} ms (grey as "
          f"stored; {costs['decode_bgr_ms']:.2f} ms through OpenCV's BGR conversion), JSON "
          f"lines {costs['write_ms']:.3f} ms; start-up {median['startup_s']:.2f} s once\n")
    print(markdown_table(sources, ["source", "frames", "found", "fps", "rms_px", "max_px"],
                         ["source", "frames", "found", "frames/s", "RMS [px]", "max [px]"]))
    write_json(args.json or (FAST_JSON if args.fast else DEFAULT_JSON),
               {"frames": n, "shape": SHAPE, "rounds": rows, "median": median, "best": best,
                "best_ratio": best_ratio, "identical": same,
                "load_average": {"start": load, "end": os.getloadavg()}, "costs": costs,
                "sources": sources, "fast": args.fast})
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
