"""The ``retarget`` command (installed as the package ``retarget_cli``); :mod:`retarget_cli.main` is its entry.

Started as the command (the ``retarget`` script, or ``python -m retarget_cli``), a Ctrl-C that comes while the
command's own modules are still imported is recorded here, not raised: raised, Python printed its traceback.
:func:`retarget_cli.main.main` takes the record over and stops with one line. Imported by another program,
this package leaves its signal handlers alone.
"""

import os as _os
import signal as _signal
import sys as _sys

EARLY_CTRL_C: list[int] = []
"""Ctrl-Cs that came before :func:`retarget_cli.main.main` installed its handler."""


def _record_early_ctrl_c(signum, frame) -> None:
    EARLY_CTRL_C.append(signum)


if (
    _os.path.basename(_sys.argv[0]) in ("retarget", "-m")
    and _signal.getsignal(_signal.SIGINT) is _signal.default_int_handler
):
    _signal.signal(_signal.SIGINT, _record_early_ctrl_c)
