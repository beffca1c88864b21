"""The operator station served by uvicorn in a thread on a free port (API and browser tests)."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

from visalign_opt.station import Station


@contextmanager
def serving(station: Station | None = None) -> Iterator[tuple[str, Station]]:
    """(base URL, station) of a running server; everything is closed on exit."""
    import uvicorn

    from visalign_opt.station.app import create_app

    station = Station() if station is None else station
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.bind(("127.0.0.1", 0))
    sock.listen(64)
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(create_app(station), log_level="warning",
                                           lifespan="off", ws="none",
                                           timeout_graceful_shutdown=1))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            raise RuntimeError("the test server did not start")
        time.sleep(0.01)
    try:
        yield f"http://127.0.0.1:{port}", station
    finally:
        station.close()
        server.should_exit = True
        thread.join(15)
        sock.close()
