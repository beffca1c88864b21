"""Figures of alignment runs (matplotlib, headless): frames, misalignment, joints, internal force.

Each function takes results and a path, writes one PNG and returns the path. The figures are
:class:`matplotlib.figure.Figure` objects drawn on their own Agg canvas, never registered with
``pyplot``: nothing needs a display, and the backend of a notebook or script that imports this
module is left as it was.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from .._validate import as_instance, indices, output_path
from ..exceptions import InputError, ParameterError
from ..stage.geometry import JOINT_NAMES

if TYPE_CHECKING:
    from ..loop import AlignmentResult, Traces


def _result(result: object) -> AlignmentResult:
    """``result`` if it is an :class:`~visalign_opt.loop.AlignmentResult`, else raise."""
    from ..loop import AlignmentResult

    return as_instance(result, AlignmentResult, "result")


def check_results(results: object) -> Mapping[str, AlignmentResult]:
    """A mapping of label (str) to AlignmentResult, else :class:`ParameterError`."""
    if not isinstance(results, Mapping):
        raise ParameterError(f"results must be a mapping of label -> AlignmentResult, got "
                             f"{type(results).__name__}", name="results")
    for name, res in results.items():
        as_instance(name, str, "results (label)")
        _result(res)
    return results


def check_title(title: object) -> str:
    """A figure's or report's title: a string, else :class:`ParameterError`."""
    return as_instance(title, str, "title")


def _figure(figsize: tuple[float, float]) -> Figure:
    """A new figure of ``figsize`` (width, height) [inch] on its own Agg canvas."""
    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | Path) -> Path:
    """Save ``fig`` as ``path`` (parents created); a bad path is an :class:`InputError`."""
    formats = tuple(f".{k}" for k in fig.canvas.get_supported_filetypes())
    out = output_path(path, "path", suffixes=formats)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.tight_layout()
        fig.savefig(out, dpi=110)
    except OSError as err:
        raise InputError(f"cannot write figure {out}: {err.strerror or err}",
                         name="path") from err
    return out


def plot_frames(result: AlignmentResult, path: str | Path) -> Path:
    """The two camera frames of the first and last look, detections drawn.

    Ring: circle + dot; cross: its two bars at the detected angle.
    """
    result = _result(result)
    looks = [result.cycles[0], result.cycles[-1]] if len(result.cycles) > 1 else result.cycles
    looks = [c for c in looks if c.images]
    fig = _figure(figsize=(10, 3.8 * max(len(looks), 1)))
    axes = fig.subplots(max(len(looks), 1), 2, squeeze=False)
    for row, cycle in enumerate(looks):
        for cam, image in enumerate(cycle.images):
            ax = axes[row, cam]
            ax.imshow(image, cmap="gray", interpolation="nearest")
            det = cycle.detections[cam] if cam < len(cycle.detections) else None
            if det is not None and det.circle is not None:
                cx, cy = det.circle
                ax.plot(cx, cy, "c+", ms=10)
                radii = getattr(det, "circle_radii", None)
                radius = radii[0] if radii else 100.0
                ax.add_patch(Circle((cx, cy), radius, fill=False, color="c", lw=0.8))
            if det is not None and det.cross is not None:
                x, y = det.cross
                ang = float(getattr(det, "cross_angle", 0.0) or 0.0)
                for a in (ang, ang + np.pi / 2):
                    dx, dy = 60 * np.cos(a), 60 * np.sin(a)
                    ax.plot([x - dx, x + dx], [y - dy, y + dy], "m-", lw=0.8)
            ax.set_title(f"look {cycle.index}, camera {cam + 1}", fontsize=9)
            ax.set_axis_off()
    return _save(fig, path)


def plot_misalignment(results: Mapping[str, AlignmentResult], path: str | Path) -> Path:
    """True ``|Δx|``, ``|Δy|`` [µm], ``|Δφ|`` [µrad] at each look; a line per controller, log y."""
    fig = _figure(figsize=(12, 3.6))
    axes = fig.subplots(1, 3)
    for name, res in check_results(results).items():
        known = [c for c in res.cycles if c.true is not None]  # a real rig's are unknown
        looks = [c.index for c in known]
        for ax, attr, scale in zip(axes, ("x", "y", "phi"), (1e6, 1e6, 1e6), strict=True):
            vals = [max(abs(getattr(c.true, attr)) * scale, 1e-3) for c in known]
            ax.semilogy(looks, vals, "o-", label=name)
    for ax, label, tol in zip(axes, ("|Δx| [µm]", "|Δy| [µm]", "|Δφ| [µrad]"), (1, 1, 5),
                              strict=True):
        ax.axhline(tol, color="k", ls=":", lw=0.8)
        ax.set_xlabel("look")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("true misalignment per look (dotted: tolerance)", fontsize=10)
    return _save(fig, path)


def plot_joints(result: AlignmentResult, path: str | Path, *, title: str = "") -> Path:
    """Joint references and encoder readings [µm] over time (paper Fig. 14).

    Below them, the joint tracking errors [µm] (paper Fig. 15).
    """
    result = _result(result)
    title = check_title(title)
    tr = result.traces()
    fig = _figure(figsize=(9, 6))
    axes = fig.subplots(2, 1, sharex=True)
    if tr is not None and tr.t.size:
        for i, name in enumerate(JOINT_NAMES):
            line, = axes[0].plot(tr.t, tr.q_ref[:, i] * 1e6, "--", lw=0.9)
            axes[0].plot(tr.t, tr.encoders[:, i] * 1e6, color=line.get_color(), lw=1.2,
                         label=name)
            axes[1].plot(tr.t, (tr.q_ref[:, i] - tr.encoders[:, i]) * 1e6, lw=0.9, label=name)
    axes[0].set_ylabel("joint [µm] (dashed: reference)")
    axes[1].set_ylabel("reference − encoder [µm]")
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, ncol=4)
    axes[0].set_title(title or f"joints — {result.controller}", fontsize=10)
    return _save(fig, path)


def plot_joint_errors(traces: Traces, path: str | Path, *, joints: tuple[int, ...] = (0, 1, 2),
                      sticks: Mapping[int, Sequence[tuple[float, float]]] | None = None,
                      title: str = "") -> Path:
    """Joint control errors [µm] of one move over time (paper Fig. 15), sticks shaded.

    Args:
        traces: the move's traces.
        path: the PNG to write.
        joints: the joints drawn (default U, V, W: the paper's active ones).
        sticks: per joint index, stick intervals (start, end) [s] to shade
            (:func:`visalign_opt.stick_slip.stick_slip`).
        title: the figure's title.
    """
    from ..loop import Traces

    traces = as_instance(traces, Traces, "traces")
    title = check_title(title)
    joints = indices(joints, "joints", len(JOINT_NAMES))
    if sticks is not None and not isinstance(sticks, Mapping):
        raise ParameterError(f"sticks must be a mapping of joint -> intervals, got {sticks!r}",
                             name="sticks")
    fig = _figure(figsize=(9, 2.4 * len(joints)))
    axes = fig.subplots(len(joints), 1, sharex=True, squeeze=False)[:, 0]
    t = traces.t - traces.t[0] if traces.t.size else traces.t
    for ax, i in zip(axes, joints, strict=True):
        ax.plot(t, (traces.q_ref[:, i] - traces.encoders[:, i]) * 1e6, lw=0.9)
        for a, b in (sticks or {}).get(i, ()):
            ax.axvspan(a - traces.t[0], b - traces.t[0], color="tab:red", alpha=0.15, lw=0)
        ax.set_ylabel(f"{JOINT_NAMES[i]} error [µm]")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time in the move [s] (shaded: stuck)")
    axes[0].set_title(title or "joint control errors (reference − encoder)", fontsize=10)
    return _save(fig, path)


def plot_internal_force(results: Mapping[str, AlignmentResult], path: str | Path) -> Path:
    """Internal force nᵀf [N] over time, one line per controller."""
    fig = _figure(figsize=(9, 3.6))
    ax = fig.subplots()
    for name, res in check_results(results).items():
        tr = res.traces()
        if tr is not None and tr.t.size:
            ax.plot(tr.t, tr.internal_force, lw=1.0, label=name)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("internal force nᵀf [N]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_sweep(rows: Sequence[Mapping[str, Any]], path: str | Path) -> Path:
    """A sweep per controller: success and one-move shares, tact, internal force after the hold.

    ``rows`` are metric rows (:func:`visalign_opt.sweep.read_parquet` of a sweep's table, or
    the JSON lines): ``controller``, ``success``, ``cycles``, ``tact_s`` and
    ``hold_final_internal_N``.
    """
    names = sorted({str(r.get("controller")) for r in rows})
    fig = _figure(figsize=(12, 3.6))
    share_ax, tact_ax, force_ax = fig.subplots(1, 3)
    for k, name in enumerate(names):
        mine = [r for r in rows if str(r.get("controller")) == name]
        ok = [r for r in mine if r.get("success")]
        share_ax.bar(k - 0.2, len(ok) / len(mine), 0.4, color="tab:blue",
                     label="aligned" if k == 0 else None)
        share_ax.bar(k + 0.2, sum(r.get("cycles") == 1 for r in ok) / len(mine), 0.4,
                     color="tab:orange", label="in one move" if k == 0 else None)
        tact = [float(r["tact_s"]) for r in ok if r.get("tact_s") is not None]
        if tact:
            tact_ax.hist(tact, bins=30, histtype="step", label=name)
        force = [abs(float(r["hold_final_internal_N"])) for r in ok
                 if r.get("hold_final_internal_N") is not None]
        if force:
            force_ax.hist(np.maximum(force, 1e-3), bins=np.logspace(-3, 3, 40),
                          histtype="step", label=name)
    share_ax.set_xticks(range(len(names)), names)
    share_ax.set_ylim(0, 1.05)
    share_ax.set_ylabel("share of the worlds")
    share_ax.legend(fontsize=8)
    tact_ax.set_xlabel("tact [s] (aligned runs)")
    force_ax.set_xscale("log")
    force_ax.set_xlabel("|nᵀf| after the hold [N]")
    for ax in (tact_ax, force_ax):
        ax.set_ylabel("worlds")
        ax.legend(fontsize=8)
    for ax in (share_ax, tact_ax, force_ax):
        ax.grid(True, alpha=0.3)
    return _save(fig, path)


__all__ = ["plot_frames", "plot_internal_force", "plot_joint_errors", "plot_joints",
           "plot_misalignment", "plot_sweep"]
