"""The operator station (``visalign serve``): a live web view of the alignment, and its JSON API.

:mod:`.probes` watches and stops a run through the loop's Protocols (any plant, rig and
controller); :mod:`.request` is what a run is asked to do; :mod:`.run` runs an alignment in
a worker thread, and :mod:`.telemetry` keeps what it shows; :mod:`.session` holds the
station's runs, one at a time; :mod:`.frames` turns frames and detections into what the page
draws; :mod:`.app` is the web application (FastAPI, the ``serve`` extra) with the page under
``static/``.
"""

from __future__ import annotations

from .probes import AbortableController, Brake, ObservedPlant, Pacer, StopReport, safe_stop
from .request import CONTROLLER_LABELS, WORLDS, RunRequest
from .run import Run
from .session import Station

__all__ = ["CONTROLLER_LABELS", "WORLDS", "AbortableController", "Brake", "ObservedPlant",
           "Pacer", "Run", "RunRequest", "Station", "StopReport", "safe_stop"]
