"""``visalign detect IMAGE|FOLDER|VIDEO [--json] [--overlay OUT.png]``: find the marks.

One image file gives one detection; a folder of frames, a video file, a stream URL or a
camera index (:mod:`visalign_opt.vision.sources`) gives one per frame — a line each (a JSON
object each with ``--json``), with a progress bar on stderr.
"""

from __future__ import annotations

import argparse
import json
import math

from ..vision.result import METHODS


def configure(parser: argparse.ArgumentParser) -> None:
    """Register the detect arguments."""
    from .._cli_errors import int_in, output_image, positive_float

    parser.add_argument("image", help="PNG, TIFF or BMP file (8 or 16 bit; colour -> grey), or "
                                      "a folder of them, a video file, a URL or a camera index")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument("--overlay", metavar="OUT.png", type=output_image,
                        help="write a picture with the detected ring, cross and angle")
    parser.add_argument("--method", choices=METHODS, default="subpixel",
                        help="detector (default: subpixel)")
    parser.add_argument("--pitch-um", type=positive_float, default=10.0,
                        help="object-side pixel pitch [µm/px] (default 10)")
    parser.add_argument("--polarity", choices=("dark", "bright"), default="dark",
                        help="marks darker or brighter than the background (default dark)")
    parser.add_argument("--workers", type=int_in(1, 256), default=1,
                        help="detection processes for a folder or video (default 1: a reader "
                             "thread decodes ahead while this process detects; more pays off "
                             "only on idle cores)")


def run_frames(args: argparse.Namespace, spec: object) -> int:
    """One detection per frame of a folder, video, URL or camera; exit 0 only when all found."""
    import contextlib
    import sys

    from tqdm.auto import tqdm

    from ..exceptions import ParameterError
    from ..vision.sources import detect_frames, frame_source

    if args.overlay:
        raise ParameterError("--overlay applies to one image, not to a folder or video",
                             name="overlay")
    frames = frame_source(args.image)
    missed = 0
    # a progress bar on a terminal only: piped or logged, stderr keeps to the one-line errors
    bar = tqdm(total=len(frames) or None, unit="frame", file=sys.stderr, dynamic_ncols=True,
               disable=None)
    stream = detect_frames(frames, spec, method=args.method, workers=args.workers)
    # closing: an error or Ctrl-C stops the reader thread (or the workers) before we return
    with bar, contextlib.closing(stream):
        for frame, det in stream:
            bar.update()
            missed += not det.ok
            if args.json:
                print(json.dumps({"index": frame.index, "t_s": frame.t, "name": frame.name,
                                  **det.to_dict()}))
            else:
                ring = "-" if det.circle is None else f"({det.circle[0]:.3f}, {det.circle[1]:.3f})"
                cross = "-" if det.cross is None else f"({det.cross[0]:.3f}, {det.cross[1]:.3f})"
                print(f"{frame.index:6d} {frame.t:9.3f} s  {det.status:10s} ring {ring} px  "
                      f"cross {cross} px")
    return 0 if missed == 0 else 1


def run(args: argparse.Namespace) -> int:
    """Detect, print px and µm, optionally write the overlay; exit 0 only when found."""
    from .._cli_errors import native_stderr_silenced
    from ..vision import Camera, MarkSpec, detect_marks
    from ..vision.imageio import overlay, read_image, write_image
    from ..vision.sources import is_frame_source

    spec = MarkSpec(polarity=args.polarity, pixel_pitch=args.pitch_um * 1e-6)
    if is_frame_source(args.image):
        return run_frames(args, spec)
    with native_stderr_silenced():  # a corrupt file is reported once, in one line
        image = read_image(args.image)
    det = detect_marks(image, spec, method=args.method)
    cam = Camera(pixel_pitch=spec.pixel_pitch, shape=image.shape)
    result = det.to_dict()
    result["image"] = str(args.image)
    result["shape"] = list(image.shape)
    result["dtype"] = str(image.dtype)
    for key in ("circle", "cross"):
        p = getattr(det, key)
        # µm in the camera frame: origin at the image centre, x right, y up
        result[f"{key}_um"] = None if p is None else [v * 1e6 for v in cam.to_stage(p)]
    if det.circle is not None and det.cross is not None:
        result["offset_um"] = [(b - a) for a, b in zip(result["circle_um"], result["cross_um"],
                                                       strict=True)]
    if args.overlay:
        write_image(args.overlay, overlay(image, det, spec))
        result["overlay"] = args.overlay
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"{args.image}: {image.shape[1]}x{image.shape[0]} {image.dtype}, "
              f"method {det.method}, status {det.status}"
              + (f" ({det.message})" if det.message else ""))
        for key, name in (("circle", "ring "), ("cross", "cross")):
            p = getattr(det, key)
            if p is not None:
                um = result[f"{key}_um"]
                print(f"  {name} centre  x = {p[0]:9.3f} px  y = {p[1]:9.3f} px   "
                      f"({um[0]:9.2f}, {um[1]:9.2f}) µm")
        if det.cross_angle is not None:
            print(f"  cross angle  {math.degrees(det.cross_angle):.4f} deg")
        if "offset_um" in result:
            dx, dy = result["offset_um"]
            print(f"  cross - ring   ({dx:.2f}, {dy:.2f}) µm")
        print(f"  time {det.timings.get('total', 0.0):.2f} ms")
        if args.overlay:
            print(f"  overlay written to {args.overlay}")
    return 0 if det.ok else 1
