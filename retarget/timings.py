"""Where a command's wall time goes: named phases, timed where they happen, printed by ``--timings``.

Library code marks its phases with :func:`phase` (a context manager that costs a ``perf_counter`` call when
nobody records); a command records them by making a :class:`Timings` and :meth:`Timings.activate`-ing it. A
phase nested in another is taken out of the outer one, so the phases add up to the time they cover; the time
between them falls in ``other``. Seconds throughout: wall (``time.perf_counter``) and this process's CPU
(``time.process_time``, user + system; on a shared machine the wall includes waiting for a core, the CPU not).
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from contextlib import contextmanager

_ACTIVE: list[Timings] = []


class Timings:
    """Exclusive wall seconds per phase name, in the order the phases first ran."""

    def __init__(self, started: float | None = None, cpu_started: float | None = None) -> None:
        """``started``: the ``perf_counter`` time the covered span began (default: now); ``cpu_started``: the
        ``process_time`` then (default: now)."""
        self.started = time.perf_counter() if started is None else started
        self.cpu_started = time.process_time() if cpu_started is None else cpu_started
        self.seconds: dict[str, float] = {}
        self.cpu: dict[str, float] = {}
        """CPU seconds per phase, exclusive like :attr:`seconds`."""
        self._stack: list[list] = []  # [name, start, cpu start, wall and cpu seconds taken by nested phases]

    def add(self, name: str, seconds: float, cpu: float = 0.0) -> None:
        """Count ``seconds`` more wall (and ``cpu`` seconds more CPU) under ``name``."""
        self.seconds[name] = self.seconds.get(name, 0.0) + seconds
        self.cpu[name] = self.cpu.get(name, 0.0) + cpu

    @contextmanager
    def phase(self, name: str) -> Iterator[None]:
        """Time the block as ``name``, less any phase nested in it."""
        entry = [name, time.perf_counter(), time.process_time(), 0.0, 0.0]
        self._stack.append(entry)
        try:
            yield
        finally:
            self._stack.pop()
            spent, cpu = time.perf_counter() - entry[1], time.process_time() - entry[2]
            self.add(name, spent - entry[3], cpu - entry[4])
            if self._stack:
                self._stack[-1][3] += spent
                self._stack[-1][4] += cpu

    @contextmanager
    def activate(self) -> Iterator[Timings]:
        """Make this the recorder :func:`phase` reports to, for the block."""
        _ACTIVE.append(self)
        try:
            yield self
        finally:
            _ACTIVE.remove(self)

    def lines(self, wall: float | None = None) -> list[str]:
        """One ``name  seconds s  (cpu seconds s)`` line per phase, then ``other`` (the covered span not in any
        phase) and the ``total`` (``wall``, default: from ``started`` until now; its CPU from ``cpu_started``)."""
        total = time.perf_counter() - self.started if wall is None else wall
        cpu_total = time.process_time() - self.cpu_started
        rows = [*((n, s, self.cpu.get(n, 0.0)) for n, s in self.seconds.items()),
                ("other", max(0.0, total - sum(self.seconds.values())), max(0.0, cpu_total - sum(self.cpu.values()))),
                ("total", total, cpu_total)]  # fmt: skip
        width = max(len(n) for n, _, _ in rows)
        return [f"{n:<{width}s}  {s:7.3f} s  (cpu {c:6.3f} s)" for n, s, c in rows]


@contextmanager
def phase(name: str) -> Iterator[None]:
    """Time the block as phase ``name`` of the active :class:`Timings`, if any (else do nothing)."""
    if not _ACTIVE:
        yield
        return
    with _ACTIVE[-1].phase(name):
        yield


def process_age() -> float:
    """Seconds since this process started (Linux: from ``/proc``; elsewhere 0.0): Python's own start-up and the
    imports before the first line of the command."""
    try:
        with open("/proc/self/stat") as f:  # field 22: start time after boot, in clock ticks
            start_ticks = int(f.read().rsplit(")", 1)[1].split()[19])
        return max(0.0, time.clock_gettime(time.CLOCK_BOOTTIME) - start_ticks / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError, AttributeError):
        return 0.0
