"""The operator station's web application: the page, the JSON API and the event stream.

FastAPI on uvicorn (the ``serve`` extra). The page (``static/``: plain HTML, JavaScript and
canvas plots, nothing fetched from the internet) starts runs and follows them over
server-sent events: one long HTTP response per client, pushed ``STREAM_HZ`` times a second
with what is new (decimated traces, the newest frame per camera, looks, log lines); a host
can read the same stream with ``curl -N``, or poll ``GET /api/runs/{id}``.

Every error is JSON ``{"error": "one line"}`` with a 4xx status (400 a bad parameter, 404 no
such run or route, 409 a run in progress or a result not ready, 422 a body that is not
JSON); an unexpected one is a 500 with one line, and the server keeps running.
"""

from __future__ import annotations

import asyncio
import json
from importlib import resources
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse, Response, StreamingResponse
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException

from .._cli_errors import one_line
from .._version import __version__
from ..exceptions import RunNotFound, StationBusy, VisalignError
from ..reporting.tables import finite_or_none
from .frames import LIVE_SCALE
from .request import CONTROLLER_LABELS, WORLDS, RunRequest
from .run import Run
from .session import Station

#: event-stream updates per second
STREAM_HZ = 20.0
#: a comment line keeps an idle stream open this often [s]
HEARTBEAT = 1.0


def dumps(value: Any) -> str:
    """Compact JSON of ``value`` (non-finite floats as null)."""
    return json.dumps(finite_or_none(value), separators=(",", ":"), allow_nan=False)


class Json(JSONResponse):
    """A JSON response whose NaN and inf become null."""

    def render(self, content: Any) -> bytes:  # noqa: D102 - Starlette's hook
        return dumps(content).encode("utf-8")


def error(status: int, message: str) -> Json:
    """The API's error response: ``{"error": message}`` (one line)."""
    return Json({"error": one_line(message)}, status_code=status)


async def _json_body(request: Request) -> Any:
    try:
        return await request.json()
    except (ValueError, UnicodeDecodeError):
        raise VisalignError("the request body must be a JSON object (Content-Type: "
                            "application/json)") from None


def create_app(station: Station | None = None) -> FastAPI:
    """The web application around ``station`` (default a new simulated :class:`Station`)."""
    station = Station() if station is None else station
    app = FastAPI(title="visalign operator station", version=__version__, docs_url="/api/docs",
                  redoc_url=None, openapi_url="/api/openapi.json")
    app.state.station = station
    static = resources.files(__package__) / "static"
    app.mount("/static", StaticFiles(directory=str(static)), name="static")

    # -- errors: one JSON line, never a traceback ------------------------------------------
    @app.exception_handler(StationBusy)
    async def busy(request: Request, err: StationBusy) -> Json:
        return error(409, str(err))

    @app.exception_handler(RunNotFound)
    async def not_found(request: Request, err: RunNotFound) -> Json:
        return error(404, str(err))

    @app.exception_handler(VisalignError)
    async def bad_input(request: Request, err: VisalignError) -> Json:
        return error(400, str(err))

    @app.exception_handler(RequestValidationError)
    async def invalid(request: Request, err: RequestValidationError) -> Json:
        first = err.errors()[0] if err.errors() else {}
        where = ".".join(str(p) for p in first.get("loc", ()))
        return error(422, f"{where}: {first.get('msg', 'invalid request')}")

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, err: StarletteHTTPException) -> Json:
        text = {404: f"no such page or endpoint: {request.url.path}",
                405: f"{request.method} is not allowed on {request.url.path}"}
        return error(err.status_code, text.get(err.status_code, str(err.detail)))

    @app.exception_handler(Exception)
    async def internal(request: Request, err: Exception) -> Json:
        return error(500, f"internal error: {type(err).__name__}: {err}")

    # -- the page --------------------------------------------------------------------------
    @app.get("/", response_class=HTMLResponse, include_in_schema=False)
    async def index() -> HTMLResponse:
        return HTMLResponse((static / "index.html").read_text(encoding="utf-8"))

    @app.get("/favicon.ico", include_in_schema=False)
    async def favicon() -> Response:
        return Response(status_code=204)

    # -- the API ---------------------------------------------------------------------------
    @app.get("/api")
    async def api_index() -> Json:
        """The endpoints."""
        return Json({"version": __version__, "endpoints": {
            "GET /api/health": "the server is up; warm: the compiled kernels are built",
            "GET /api/options": "worlds, controllers and the defaults of a run",
            "POST /api/check": "validate a run request: 200 with ok and error, starts nothing",
            "POST /api/preview": "the cameras' frames of a world before it moves",
            "POST /api/runs": "start a run (JSON body: see /api/options)",
            "GET /api/runs": "the runs kept",
            "GET /api/runs/{id}": "a run's state (id 'current': the latest)",
            "GET /api/runs/{id}/events": "the run as server-sent events",
            "GET /api/runs/{id}/samples?lane=0&since=0": "its decimated traces",
            "GET /api/runs/{id}/frames/{camera}.jpg": "its newest frame of camera 1 or 2",
            "GET /api/runs/{id}/result": "its result, the JSON of visalign align --json",
            "POST /api/runs/{id}/abort": "stop it: the stage brakes to rest",
        }})

    @app.get("/api/health")
    async def health() -> Json:
        """Liveness and warm-up."""
        current = station.current
        return Json({"ok": True, "version": __version__, "warm": station.warm.is_set(),
                     "running": None if current is None or current.done else current.id})

    @app.get("/api/options")
    async def options() -> Json:
        """What a run may ask for."""
        from ..stage import paper_stage

        return Json({"worlds": WORLDS, "controllers": CONTROLLER_LABELS,
                     "defaults": RunRequest().to_dict(),
                     "stroke_um": paper_stage().stroke * 1e6, "live_scale": LIVE_SCALE,
                     "stream_hz": STREAM_HZ})

    @app.post("/api/check")
    async def check(request: Request) -> Json:
        """Whether a run request is valid (always 200: the page asks before it starts)."""
        try:
            body = await _json_body(request)
            checked = RunRequest.from_json(body)
        except VisalignError as err:
            return Json({"ok": False, "error": one_line(err)})
        return Json({"ok": True, "request": checked.to_dict()})

    @app.post("/api/preview")
    async def preview(request: Request) -> Json:
        """The frames of a world at home (the run request's world)."""
        body = await _json_body(request)
        frames = await asyncio.to_thread(station.preview, RunRequest.from_json(body))
        return Json({"frames": [f.to_dict() for f in frames]})

    @app.post("/api/runs", status_code=201)
    async def start(request: Request) -> Json:
        """Start a run; 409 while another is in progress."""
        body = await _json_body(request)
        run = station.start(RunRequest.from_json(body))
        return Json({**_links(run), "status": run.status}, status_code=201)

    @app.get("/api/runs")
    async def runs() -> Json:
        """The runs kept, oldest first."""
        return Json({"runs": [{**_links(r), "status": r.status, "created": r.created,
                               "controllers": list(r.request.controllers)}
                              for r in list(station.runs.values())]})

    @app.get("/api/runs/{run_id}")
    async def state(run_id: str) -> Json:
        """A run's state."""
        return Json({**station.get(run_id).state(), **_links(station.get(run_id))})

    @app.get("/api/runs/{run_id}/samples")
    async def samples(run_id: str, lane: int = 0, since: int = 0) -> Json:
        """Decimated traces of one lane from sample ``since`` on (µm, N, s)."""
        run = station.get(run_id)
        if not 0 <= lane < len(run.lanes) or since < 0:
            raise VisalignError(f"lane must be in 0..{len(run.lanes) - 1} and since >= 0, got "
                                f"lane={lane}, since={since}")
        return Json({"lane": lane, "start": since,
                     **run.lanes[lane].telemetry.samples_since(since)})

    @app.get("/api/runs/{run_id}/frames/{camera}.jpg")
    async def frame(run_id: str, camera: int) -> Response:
        """The newest frame of ``camera`` (1 or 2) as JPEG."""
        import base64

        run = station.get(run_id)
        tel = run.lanes[run.lane_index].telemetry
        with tel.lock:
            latest = tel.frames.get(camera)
        if latest is None:
            return error(404, f"run {run.id} has no frame of camera {camera} yet")
        return Response(base64.b64decode(latest.jpeg), media_type="image/jpeg")

    @app.get("/api/runs/{run_id}/result")
    async def result(run_id: str) -> Json:
        """The CLI's JSON of a finished run; 409 while it runs."""
        run = station.get(run_id)
        out = run.result()
        if out is None:
            return error(409, f"run {run.id} is still {run.status}: its result is not ready")
        return Json(out)

    @app.post("/api/runs/{run_id}/abort", status_code=202)
    async def abort(run_id: str) -> Json:
        """Abort a run (the stage brakes to rest); a finished run stays as it ended."""
        run = station.get(run_id)
        run.abort()
        return Json({**_links(run), "status": run.status}, status_code=202)

    @app.get("/api/runs/{run_id}/events")
    async def events(run_id: str, request: Request) -> StreamingResponse:
        """Server-sent events: ``update`` (JSON, see :meth:`Run.delta`), then ``end``."""
        run = station.get(run_id)
        return StreamingResponse(_stream(run, station, request), media_type="text/event-stream",
                                 headers={"Cache-Control": "no-store", "X-Accel-Buffering": "no"})

    return app


def _links(run: Run) -> dict[str, Any]:
    base = f"/api/runs/{run.id}"
    return {"id": run.id, "links": {"state": base, "events": f"{base}/events",
                                    "result": f"{base}/result", "abort": f"{base}/abort"}}


async def _stream(run: Run, station: Station, request: Request) -> Any:  # noqa: ARG001
    """The event stream of ``run``: an update whenever something is new, then ``end``."""
    cursor = None
    quiet = 0.0
    period = 1.0 / STREAM_HZ
    while not station.closing.is_set():
        done = run.done  # read before the delta: nothing published after it is missed
        update, cursor = run.delta(cursor)
        if len(update) > 3 or done:  # more than status, done and lane
            yield f"event: update\ndata: {dumps(update)}\n\n"
            quiet = 0.0
        elif quiet >= HEARTBEAT:
            yield ": still running\n\n"
            quiet = 0.0
        if done:
            yield f"event: end\ndata: {dumps({'status': run.status})}\n\n"
            return
        # a client that goes away cancels this generator (Starlette listens for it)
        await asyncio.sleep(period)
        quiet += period


__all__ = ["HEARTBEAT", "STREAM_HZ", "Json", "create_app", "dumps", "error"]
