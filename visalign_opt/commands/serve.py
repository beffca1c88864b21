"""``visalign serve``: the operator station, a live web view of the alignment and its JSON API.

Starts the web application of :mod:`visalign_opt.station` on ``--host``/``--port`` (local only
by default) and builds the compiled kernels in the background. Needs the ``serve`` extra
(``python -m pip install "visalign_opt[serve]"``).
"""

from __future__ import annotations

import argparse
import ipaddress
import socket
import sys

#: what to install when the web stack is missing
INSTALL_HINT = 'python -m pip install "visalign_opt[serve]"'


def configure(parser: argparse.ArgumentParser) -> None:
    """Register the serve arguments."""
    from .._cli_errors import int_in

    parser.add_argument("--host", default="127.0.0.1",
                        help="address to listen on (default 127.0.0.1: this machine only)")
    parser.add_argument("--port", type=int_in(0, 65535), default=8765,
                        help="port, 0 for any free one (default 8765)")


def is_local(host: str) -> bool:
    """True when ``host`` is a loopback address or ``localhost``."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def listen(host: str, port: int) -> socket.socket:
    """A socket bound to (host, port), listening; an :class:`InputError` if it cannot be."""
    from ..exceptions import InputError

    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as err:
        raise InputError(f"--host {host!r} is not an address of this machine: {err.strerror}",
                         name="--host") from None
    family, _, _, _, address = infos[0]
    sock = socket.socket(family, socket.SOCK_STREAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(address)
        sock.listen(128)
    except OSError as err:
        sock.close()
        raise InputError(f"cannot listen on {host}:{port}: {err.strerror}",
                         name="--port") from None
    return sock


def run(args: argparse.Namespace) -> int:
    """Serve until Ctrl-C."""
    from .._cli_errors import EXIT_ERROR

    try:
        import uvicorn

        from ..station.app import create_app
    except ModuleNotFoundError as err:
        print(f"visalign serve: error: the operator station needs the serve extra "
              f"({err.name} is missing): {INSTALL_HINT}", file=sys.stderr)
        return EXIT_ERROR
    from ..station import Station

    if not is_local(args.host):
        print(f"visalign serve: warning: --host {args.host} makes the station reachable from "
              "other machines; it has no authentication, and anyone who reaches it can move "
              "the stage", file=sys.stderr)
    sock = listen(args.host, args.port)
    station = Station()
    station.warm_up()
    server = uvicorn.Server(uvicorn.Config(create_app(station), log_level="warning",
                                           timeout_graceful_shutdown=2))
    host, port = sock.getsockname()[:2]
    shown = f"[{host}]" if ":" in host else host
    print(f"visalign serve: the operator station is at http://{shown}:{port}/ "
          f"(API under /api/; Ctrl-C stops it)", flush=True)
    try:
        server.run(sockets=[sock])
    finally:
        station.close()
        sock.close()
    return 0
