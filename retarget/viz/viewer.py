"""The rerun viewer process: where its executable is, the environment it runs in, and starting one.

:func:`start_viewer` reuses a viewer listening on 127.0.0.1:``VIEWER_PORT`` or starts one, detached, bound to
127.0.0.1 with its analytics off, and trusts it only once it has stayed up ``VIEWER_SETTLE_SECONDS`` after it
began listening (a viewer without a display listens for a moment, then exits).
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

from retarget.errors import RetargetError

VIEWER_PORT = 9876


def viewer_url(port: int = VIEWER_PORT) -> str:
    """The gRPC address a recording streams to, for a viewer on 127.0.0.1:``port``."""
    return f"rerun+http://127.0.0.1:{port}/proxy"


def rerun_executable() -> str:
    """Path of the ``rerun`` viewer binary shipped with rerun-sdk (or ``$RERUN_CLI_PATH``, or on ``PATH``)."""
    if "RERUN_CLI_PATH" in os.environ:
        return os.environ["RERUN_CLI_PATH"]
    try:
        import rerun_cli

        bundled = Path(rerun_cli.__file__).parent / ("rerun.exe" if sys.platform.startswith("win") else "rerun")
        if bundled.exists():
            return str(bundled)
    except ImportError:
        pass
    found = shutil.which("rerun")
    if found is None:
        raise RetargetError("the rerun viewer is not installed (pip install rerun-sdk)")
    return found


def viewer_env() -> dict[str, str]:
    """The environment to run the ``rerun`` binary in: the caller's, with its usage analytics off (``CI``)."""
    return {**os.environ, "CI": os.environ.get("CI", "1")}


def _listening(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.2)
        return s.connect_ex(("127.0.0.1", port)) == 0


VIEWER_SETTLE_SECONDS = 1.5
"""How long a newly started viewer must stay up after it listens before it is used (seconds)."""


def start_viewer(port: int = VIEWER_PORT, timeout: float = 20.0) -> None:
    """Make sure a rerun viewer listens on 127.0.0.1:``port``: reuse a running one, else start one (bound to
    127.0.0.1, analytics off) detached from this process, and wait until it accepts connections."""
    if _listening(port):
        return
    viewer = subprocess.Popen(
        [rerun_executable(), "--bind", "127.0.0.1", "--port", str(port), "--expect-data-soon"],
        env=viewer_env(),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    # rerun opens its port before its window: a viewer that cannot open one (no display) listens for a moment
    # and then exits, so it is trusted only once it has stayed up VIEWER_SETTLE_SECONDS after listening
    deadline = time.monotonic() + timeout
    listening_since = None
    while listening_since is None or time.monotonic() - listening_since < VIEWER_SETTLE_SECONDS:
        if viewer.poll() is not None:  # it ended: no display, most often
            hint = "" if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") else " (no display: use --rrd)"
            raise RetargetError(f"the rerun viewer exited with code {viewer.returncode} on starting{hint}")
        if listening_since is None and _listening(port):
            listening_since = time.monotonic()
        elif listening_since is None and time.monotonic() > deadline:
            viewer.kill()
            viewer.wait()
            raise RetargetError(f"the rerun viewer did not start listening on port {port} within {timeout:g} s")
        time.sleep(0.05)
