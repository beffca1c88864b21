"""The interface every detection method implements (one subclass per method)."""

from __future__ import annotations

import abc
from typing import ClassVar

import numpy as np

from ..marks import MarkSpec
from ..result import DetectionStop, RawMarks, Status, Timer


class DetectionMethod(abc.ABC):
    """One way of finding the marks in a frame, built once per mark geometry.

    Subclasses set :attr:`name` and implement :meth:`detect`; they are listed in
    :data:`visalign_opt.vision.methods.REGISTRY` and driven by
    :class:`~visalign_opt.vision.detect.MarkDetector`, which validates the options, times
    the stages and turns the :class:`RawMarks` or a :class:`DetectionStop` into a
    :class:`~visalign_opt.vision.result.MarkDetection`.

    Args:
        spec: the marks.
        factor: downsampling factor of a coarse segmentation (validated by the detector;
            only the methods that downsample use it).
        n_rays: number of rays across the ring (only the edge-fitting method uses it).

    Attributes:
        name: the method's name in :data:`~visalign_opt.vision.result.METHODS`.
        ring_only: the method finds the ring only, so a missing cross is not a failure.
    """

    name: ClassVar[str]
    ring_only: ClassVar[bool] = False

    def __init__(self, spec: MarkSpec, *, factor: int, n_rays: int) -> None:
        self.spec = spec

    @abc.abstractmethod
    def detect(self, image: np.ndarray, frame: np.ndarray, timer: Timer,
               branch: list[str]) -> RawMarks:
        """Find the marks.

        Args:
            image: the caller's (H, W) image, already validated.
            frame: the same image as C-contiguous float32 (H, W), grey levels kept.
            timer: stage laps are recorded on it.
            branch: the Fig. 10 steps taken are appended to it.

        Returns:
            The marks found (None for a mark not in view).

        Raises:
            DetectionStop: the flow ended with a status other than ``ok``.
        """

    def require_room(self, img: np.ndarray) -> None:
        """Stop with ``no_marks`` when ``img`` is smaller than the ring's outer radius.

        Raises:
            DetectionStop: the image is too small to hold the marks.
        """
        if min(img.shape) < self.spec.ring_outer_radius:
            raise DetectionStop(Status.NO_MARKS,
                                f"image {img.shape} is too small to hold the marks")
