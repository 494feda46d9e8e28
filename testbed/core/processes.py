"""Worker processes that end with the process that started them.

A sweep's runs and every plan run in forked children. Killed from outside, by the system's
out-of-memory killer or a user's ``kill -9``, the parent leaves them orphaned; on Linux
:func:`end_with_parent` asks the kernel to kill the child the moment its parent dies
(``PR_SET_PDEATHSIG``), so that none is left behind, however the parent ended.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys

PR_SET_PDEATHSIG = 1  # prctl(2)


def end_with_parent() -> None:
    """In a freshly forked child: die with the parent (Linux), and leave Ctrl-C to it (the
    parent ends its children itself when interrupted); SIGTERM ends it at once, whatever the
    parent made of it (:func:`testbed.cli.main.main`'s)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if not sys.platform.startswith("linux"):
        return
    parent = os.getppid()
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL))
    if os.getppid() != parent:  # the parent died before the request was made
        os._exit(1)
