"""Importing this module loads the solver's compiled kernels from numba's cache
(:func:`retarget.solver.cache_load.load_kernels`): it is in the preload list of the fork server batch workers
come from (:mod:`retarget.batching`), so that every worker starts with the kernels in memory, loaded once for
the whole batch. Importing it never raises (a fork server that fails to preload breaks its pool): when the
kernels cannot be loaded, each worker's first solve loads or compiles them as it would anyway."""

from __future__ import annotations

LOADED = False
"""Whether the import loaded the kernels (``False`` with the solver not in numba's cache)."""
SPAN = None
"""The :class:`retarget.timings.Span` of the importing process from its start until this import ended (the fork
server's Python start-up, its preload and this load), which its workers inherit and send back with their first
clip (``None`` if it could not be made)."""

try:
    from retarget.solver.cache_load import load_kernels

    LOADED = load_kernels()
except Exception:  # noqa: BLE001 - see the module's docstring
    LOADED = False
try:
    import time

    from retarget.timings import Span, process_started

    SPAN = Span("fork server", "start-up, imports, compiled-code load", process_started(), time.time(),
                time.process_time())  # fmt: skip
except Exception:  # noqa: BLE001 - see the module's docstring
    SPAN = None
