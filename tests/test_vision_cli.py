"""Tests of `visalign detect` and the image file reader."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from visalign_opt.cli import main
from visalign_opt.exceptions import InputError
from visalign_opt.vision import NOMINAL, MarkSpec, detect_marks, render_marks
from visalign_opt.vision.imageio import overlay, read_image, write_image

SPEC = MarkSpec.paper()


def _scene(dtype=np.uint8):
    return render_marks(SPEC, circle=(200.3, 240.1), cross=(452.3, 250.6), cross_angle=0.3,
                        rng=0, dtype=dtype, **NOMINAL)


@pytest.mark.parametrize(("suffix", "dtype"), [(".png", np.uint8), (".tif", np.uint16),
                                               (".bmp", np.uint8)])
def test_detect_json_matches_truth(tmp_path, capsys, suffix, dtype):
    """The JSON output of `visalign detect` holds centres within 0.05 px of the truth."""
    img, truth = _scene(dtype)
    path = tmp_path / f"frame{suffix}"
    write_image(path, img)
    assert read_image(path).dtype == dtype
    assert main(["detect", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["status"] == "ok"
    assert math.dist(out["circle"], truth.circle) < 0.05
    assert math.dist(out["cross"], truth.cross) < 0.05
    # µm: pixel offset from the image centre times the pitch, y up
    assert out["circle_um"][0] == pytest.approx((truth.circle[0] - 319.5) * 10, abs=0.5)
    assert out["circle_um"][1] == pytest.approx(-(truth.circle[1] - 239.5) * 10, abs=0.5)


def test_colour_image_and_overlay(tmp_path, capsys):
    """A colour file is read as grey; the overlay is written and marks the ring in green."""
    img, truth = _scene()
    colour = np.dstack([img, img, img])
    src, ov = tmp_path / "colour.png", tmp_path / "out" / "overlay.png"
    write_image(src, colour)
    assert read_image(src).ndim == 2
    assert main(["detect", str(src), "--overlay", str(ov)]) == 0
    text = capsys.readouterr().out
    assert "status ok" in text and "µm" in text
    assert read_image(ov).shape == img.shape
    det = detect_marks(img, SPEC)
    pic = overlay(img, det, SPEC)  # BGR
    x, y = round(truth.circle[0] + 100), round(truth.circle[1])
    win = pic[y - 1:y + 2, x - 1:x + 2].astype(int)
    greenness = win[..., 1] - np.maximum(win[..., 0], win[..., 2])
    assert greenness.max() > 60


def test_missing_marks_exit_status(tmp_path, capsys):
    """A frame without marks exits with status 1 and says why."""
    path = tmp_path / "blank.png"
    write_image(path, np.full((480, 640), 180, np.uint8))
    assert main(["detect", str(path)]) == 1
    assert "no_marks" in capsys.readouterr().out


def test_bad_files(tmp_path, capsys):
    """A missing file, a wrong suffix or an undecodable file is a one-line CLI error, status 2."""
    assert main(["detect", str(tmp_path / "none.png")]) == 2
    bad = tmp_path / "junk.png"
    bad.write_bytes(b"not an image")
    assert main(["detect", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "error" in err and err.count("\n") == 2 and "Traceback" not in err
    with pytest.raises(InputError):
        read_image(tmp_path / "frame.jpg")
