"""Importing this module loads the solver's compiled kernels from numba's cache
(:func:`retarget.solver.cache_load.load_kernels`): it is in the preload list of the fork server batch workers
come from (:mod:`retarget.batching`), so that every worker starts with the kernels in memory, loaded once for
the whole batch. Importing it never raises (a fork server that fails to preload breaks its pool): when the
kernels cannot be loaded, each worker's first solve loads or compiles them as it would anyway."""

from __future__ import annotations

LOADED = False
"""Whether the import loaded the kernels (``False`` with the solver not in numba's cache)."""

try:
    from retarget.solver.cache_load import load_kernels

    LOADED = load_kernels()
except Exception:  # noqa: BLE001 - see the module's docstring
    LOADED = False
