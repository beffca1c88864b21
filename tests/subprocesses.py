"""Child processes the tests interrupt as a user would.

A shell starts background jobs with SIGINT ignored, and Python keeps a SIGINT it finds
ignored (no KeyboardInterrupt). A test that stops its child with Ctrl-C passes
``preexec_fn=sigint_default`` so that it behaves the same however the suite was started.
"""

from __future__ import annotations

import signal


def sigint_default() -> None:
    """In the child before it starts: SIGINT back to its default action."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
