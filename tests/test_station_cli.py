"""``visalign serve``: local by default, a warning for other hosts, one-line errors."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys

import pytest
from subprocesses import sigint_default

from visalign_opt.commands.serve import is_local, listen
from visalign_opt.exceptions import InputError


@pytest.mark.parametrize("host, local", [("127.0.0.1", True), ("localhost", True),
                                         ("::1", True), ("0.0.0.0", False),
                                         ("192.168.1.4", False), ("example.org", False)])
def test_is_local(host, local):
    """Only loopback addresses count as local."""
    assert is_local(host) is local


def test_a_busy_port_is_one_line():
    """A port in use is an InputError naming --port, in one line."""
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        with pytest.raises(InputError, match=f"cannot listen on 127.0.0.1:{port}") as info:
            listen("127.0.0.1", port)
    assert info.value.name == "--port" and "\n" not in str(info.value)


def test_without_the_serve_extra_it_says_how_to_install():
    """Without FastAPI/uvicorn ``visalign serve`` exits 2 with one line naming the extra."""
    code = ("import sys; sys.modules['uvicorn'] = None; from visalign_opt.cli import main; "
            "sys.exit(main(['serve', '--port', '0']))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and 'visalign_opt[serve]' in proc.stderr


def test_other_hosts_get_a_warning_and_ctrl_c_stops_it():
    """``--host 0.0.0.0`` warns on stderr; the server prints its address and stops on Ctrl-C."""
    proc = subprocess.Popen([sys.executable, "-m", "visalign_opt.cli", "serve", "--host",
                             "0.0.0.0", "--port", "0"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=sigint_default)
    try:
        assert proc.stdout is not None and proc.stderr is not None
        assert "the operator station is at http://0.0.0.0:" in proc.stdout.readline()
        warning = proc.stderr.readline()
        assert warning.startswith("visalign serve: warning: --host 0.0.0.0")
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(30)
        proc.stdout.close()
        proc.stderr.close()
    assert proc.returncode in (0, 130)  # 130: the CLI's status after Ctrl-C
