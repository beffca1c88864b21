"""The paper's Fig. 10 decisions on the label list: which label is the ring, the cross, or both.

Shared by the ``paper`` and ``subpixel`` methods, which segment and label the frame the same
way and differ in how they locate the marks once the labels are sorted.
"""

from __future__ import annotations

from typing import NamedTuple

from . import labeling
from .labeling import Blob
from .marks import MarkSpec
from .result import DetectionStop, Status


class Classified(NamedTuple):
    """The labels sorted by :func:`classify`.

    Either ``merged`` alone (the marks touch: one label holds both), or ``ring`` and/or
    ``cross`` (one of them None when only one mark is in view).

    Attributes:
        ring: the ring's label, or None.
        cross: the cross's label, or None.
        merged: the one label holding both marks, or None.
    """

    ring: Blob | None
    cross: Blob | None
    merged: Blob | None


def classify(blobs: list[Blob], spec: MarkSpec, branch: list[str]) -> Classified:
    """Fig. 10 decisions on the label list.

    Args:
        blobs: the labels of the segmented frame.
        spec: the marks.
        branch: the steps taken are appended to it (see ``MarkDetection.branch``).

    Returns:
        The sorted labels.

    Raises:
        DetectionStop: with the status when the labels are not one ring and one cross.
    """
    branch.append(f"labels={len(blobs)}")
    if not blobs:
        branch.append("recapture")
        raise DetectionStop(Status.NO_MARKS, "no labels: re-capture")
    big = labeling.significant(blobs, spec)
    if len(blobs) > 2 or len(big) < len(blobs):
        branch.append("drop_small")
    if not big:
        branch.append("recapture")
        raise DetectionStop(Status.NO_MARKS, "only small labels: re-capture")
    if len(big) > 2:
        if any(b.at_border for b in big):
            raise DetectionStop(Status.OUT_OF_FOV, f"{len(big)} large labels, some at the border")
        raise DetectionStop(Status.AMBIGUOUS, f"{len(big)} large labels, expected at most 2")
    if len(big) == 2:
        branch.append("two_labels")
        a, b = big
        for ring, crs in ((a, b), (b, a)):
            if labeling.looks_like_ring(ring, spec) and labeling.looks_like_cross(crs, spec):
                if ring.at_border or crs.at_border:
                    raise DetectionStop(Status.OUT_OF_FOV, "a mark touches the image border")
                return Classified(ring, crs, None)
        if a.at_border or b.at_border:
            raise DetectionStop(Status.OUT_OF_FOV,
                                "a mark-sized label is cut by the image border")
        raise DetectionStop(Status.AMBIGUOUS, "two labels that are not a ring and a cross")
    (b,) = big
    branch.append("one_label")
    if b.at_border:
        raise DetectionStop(Status.OUT_OF_FOV, "the only label is cut by the image border")
    if labeling.looks_like_ring(b, spec):
        return Classified(b, None, None)
    if labeling.looks_like_cross(b, spec):
        return Classified(None, b, None)
    if labeling.looks_merged(b, spec):
        return Classified(None, None, b)
    raise DetectionStop(Status.AMBIGUOUS, "one label that is neither mark nor the two touching")
