"""Loading the solver's compiled kernels from numba's on-disk cache without numba's compiler set-up.

Before it loads a cached function, numba refreshes its whole target context: it imports and registers every
typing and lowering registry it has (arrays, lists, dicts, random, linear algebra...), about 0.15 s of CPU, all
of it for the compiler, which a load from the cache never runs. The load itself (unpickling the function's
description and adding its machine code to LLVM's JIT) needs only numba's runtime (NRT) started.
:func:`install` makes the dispatchers of this package's kernels load that way: the runtime is started, then
the cached code is loaded as numba loads it. A signature that is not in the cache is compiled as before (the
compiler refreshes the context itself), so nothing but the start-up changes.

The override is per dispatcher (this package's kernels only, never other libraries' numba functions) and is
left out, silently, when numba's cache does not have the internals it relies on, or when the environment sets
:data:`OWN_LOAD_VARIABLE` (numba's own loading, to compare or to rule this out).
"""

from __future__ import annotations

import os
import sys

PACKAGE = "retarget"
"""Modules under this package have their dispatchers loaded lightly."""
OWN_LOAD_VARIABLE = "RETARGET_NUMBA_OWN_LOAD"
"""Set to 1 to keep numba's own loading (the context refresh included)."""


def install() -> int:
    """Make every numba dispatcher in the loaded modules of :data:`PACKAGE` load from the cache without the
    context refresh. Idempotent; returns how many dispatchers it changed now (none with
    :data:`OWN_LOAD_VARIABLE` set)."""
    if os.environ.get(OWN_LOAD_VARIABLE, "").strip() not in ("", "0"):
        return 0
    try:
        from numba.core.caching import Cache
        from numba.core.dispatcher import Dispatcher
        from numba.core.runtime import rtsys
    except ImportError:  # numba reorganised: keep its own loading
        return 0
    if not all(hasattr(Cache, name) for name in ("_load_overload", "_guard_against_spurious_io_errors")):
        return 0
    changed = 0
    for name, module in list(sys.modules.items()):
        if module is None or not (name == PACKAGE or name.startswith(PACKAGE + ".")):
            continue
        for value in list(vars(module).values()):
            cache = getattr(value, "_cache", None) if isinstance(value, Dispatcher) else None
            if isinstance(cache, Cache) and "load_overload" not in vars(cache):
                cache.load_overload = _light_loader(cache, rtsys)
                changed += 1
    return changed


def _light_loader(cache, rtsys):
    """``cache.load_overload`` without the context refresh: start the runtime, then load as numba does."""

    def load_overload(sig, target_context):
        rtsys.initialize(target_context)
        with cache._guard_against_spurious_io_errors():
            return cache._load_overload(sig, target_context)
        return None  # the guard swallowed an I/O error: compile instead

    return load_overload


def load_kernels() -> bool:
    """Load now, from numba's cache, the compiled kernels a retarget calls from Python (the solve and the
    rectify pass), for the argument types every solver passes them, by solving one frame of a small skeleton
    (:func:`retarget.solver.precompile._helper_solver`): a batch worker does it while the batch still checks
    its inputs. Nothing is compiled: with the solver not in the cache (or that unknown) this returns ``False``
    at once and the first solve compiles it as usual."""
    import numpy as np

    from retarget.solver.compile_cache import solver_is_cached
    from retarget.solver.precompile import _helper_solver

    if not solver_is_cached():
        return False
    solver = _helper_solver()
    rest = solver.solve(None, None, np.zeros((solver.num_effectors, 3)))
    solver.solve_sequence(np.zeros((1, solver.num_effectors, 3)), None, rest.rotations, rest.translations)
    solver.rectify(rest.rotations[None])
    return True
