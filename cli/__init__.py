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

STOP_SIGNALS = tuple(getattr(_signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(_signal, n))
"""The signals that stop the command: Ctrl-C, ``kill``, a closed terminal."""

EARLY_SIGNALS: list[int] = []
"""Ctrl-Cs, SIGTERMs and SIGHUPs that came before :func:`retarget_cli.main.main` installed its handlers."""


def replace_stop_handlers(handler, replacing: tuple) -> None:
    """Set ``handler`` for each of :data:`STOP_SIGNALS` whose handler is one of ``replacing``; the others (ignored
    by nohup or a shell's background job, or set by a program that imported this package) are left alone."""
    if isinstance(handler, int):  # signal.SIG_IGN and SIG_DFL are enums, which the C module does not take
        handler = int(handler)
    for sig in STOP_SIGNALS:
        if _signal.getsignal(sig) in replacing:
            _signal.signal(sig, handler)


def _record_early_signal(signum, frame) -> None:
    EARLY_SIGNALS.append(signum)


if _os.path.basename(_sys.argv[0]) in ("retarget", "-m"):
    replace_stop_handlers(_record_early_signal, (_signal.default_int_handler, _signal.SIG_DFL))
