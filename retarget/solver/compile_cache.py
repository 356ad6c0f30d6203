"""Whether numba has compiled the solver on this machine yet, so a command can say why its first run waits.

numba compiles the solver's kernels the first time they run after an install (or an edit of their source) and
caches the machine code beside the sources (or under ``NUMBA_CACHE_DIR``); later runs load it in a fraction of a
second. :func:`compile_notice` reads numba's cache index without loading anything.
"""

from __future__ import annotations

FIRST_COMPILE_SECONDS = 8
"""About how long the first compile takes on two cores (``benchmarks/bench_startup.py``, cold minus warm)."""


def solver_is_cached() -> bool | None:
    """``True`` when numba's cache holds the compiled solver for the current sources, ``False`` when it must be
    compiled, ``None`` when this numba's cache cannot be read (its layout is internal to numba)."""
    from retarget.solver.kernels import solve_frames

    try:
        return bool(solve_frames._cache._cache_file._load_index())
    except Exception:  # noqa: BLE001 - numba internals: any change means "unknown", never a failure
        return None


def compile_notice() -> str | None:
    """The line to show before a first run (``None`` when the solver is cached or that is unknown)."""
    if solver_is_cached() is False:
        return f"compiling the solver, once: about {FIRST_COMPILE_SECONDS} s"
    return None
