"""The ``retarget`` command (installed as the package ``retarget_cli``); :mod:`retarget_cli.main` is its entry.

Started as the command (the ``retarget`` script, or ``python -m retarget_cli``), a Ctrl-C, SIGTERM or SIGHUP
that comes while the command's own modules are still imported is recorded here, not acted on: raised, Python
printed its traceback (Ctrl-C); by default, SIGTERM and SIGHUP killed the process without its one line.
:func:`retarget_cli.main.main` takes the record over and stops with one line. Imported by another program,
this package leaves its signal handlers alone.
"""

import _signal  # first, and the C module: ``signal`` runs Python code, a Ctrl-C in which printed a traceback
import os as _os
import sys as _sys

EARLY_SIGNALS: list[int] = []
"""Ctrl-Cs, SIGTERMs and SIGHUPs that came before :func:`retarget_cli.main.main` installed its handlers."""


def _record_early_signal(signum, frame) -> None:
    EARLY_SIGNALS.append(signum)


if _os.path.basename(_sys.argv[0]) in ("retarget", "-m"):
    for _name in ("SIGINT", "SIGTERM", "SIGHUP"):  # left alone when ignored (nohup, a shell's background job)
        _sig = getattr(_signal, _name, None)
        if _sig is not None and _signal.getsignal(_sig) in (_signal.default_int_handler, _signal.SIG_DFL):
            _signal.signal(_sig, _record_early_signal)
