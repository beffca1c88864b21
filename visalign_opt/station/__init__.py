"""The operator station (``visalign serve``): a live web view of the alignment, and its JSON API.

:mod:`.probes` watches and stops a run through the loop's Protocols (any plant, rig and
controller); :mod:`.session` runs alignments in a worker thread and keeps what they show;
:mod:`.frames` turns frames and detections into what the page draws; :mod:`.app` is the web
application (FastAPI, the ``serve`` extra) with the page under ``static/``.
"""

from __future__ import annotations

from .probes import AbortableController, Brake, ObservedPlant, Pacer, StopReport, safe_stop
from .session import CONTROLLER_LABELS, WORLDS, Run, RunRequest, Station

__all__ = ["CONTROLLER_LABELS", "WORLDS", "AbortableController", "Brake", "ObservedPlant",
           "Pacer", "Run", "RunRequest", "Station", "StopReport", "safe_stop"]
