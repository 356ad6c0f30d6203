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
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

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


def process_started() -> float:
    """The wall-clock time (``time.time()``, seconds) this process started: comparable between the processes
    of one machine, unlike ``perf_counter``."""
    return time.time() - process_age()


@dataclass(frozen=True)
class Span:
    """One timed stretch of one process (a batch's, its fork server's or a worker's): ``what`` ran from
    ``start`` to ``end`` (wall clock, ``time.time()`` seconds) using ``cpu`` seconds of ``process``'s CPU
    (user + system). ``process`` is its label (``"worker 1234"``: the pid), ``clips`` how many clips it holds."""

    process: str
    what: str
    start: float
    end: float
    cpu: float
    clips: int = 0


@contextmanager
def span(process: str, what: str, into: list[Span], clips: int = 0) -> Iterator[None]:
    """Append the block's :class:`Span` to ``into`` when it ends (raising or not)."""
    start, cpu = time.time(), time.process_time()
    try:
        yield
    finally:
        into.append(Span(process, what, start, time.time(), time.process_time() - cpu, clips))


def timeline_lines(spans: Iterable[Span], origin: float) -> list[str]:
    """A batch's timeline from its processes' :class:`Span` s, in seconds since ``origin`` (the batch process's
    start): one line per span (a worker's clips in one: from its first clip's start to its last's end), each
    process's CPU, then the critical path and how much of the wall ran serially.

    The critical path, in CPU seconds (which do not depend on how loaded the machine is): the batch process's
    spans until the workers existed, the fork server's, then the worker whose warm-up and clips took the most.
    "serial" is the wall time when fewer than two workers ran clips (the start-up, the warm-up, the tail where
    one worker has no clip left)."""
    spans = sorted(spans, key=lambda s: s.start)
    names = {}
    for s in spans:  # workers numbered in the order they first appear
        if s.process.startswith("worker ") and s.process not in names:
            names[s.process] = f"worker {len(names) + 1}"
    label = {s.process: names.get(s.process, s.process) for s in spans}
    shown = [s for s in spans if not s.clips]
    for who in dict.fromkeys(label[s.process] for s in spans if s.clips):  # a process's clips: one line
        mine = [s for s in spans if s.clips and label[s.process] == who]
        shown.append(Span(mine[0].process, "clips", mine[0].start, max(s.end for s in mine),
                          sum(s.cpu for s in mine), sum(s.clips for s in mine)))  # fmt: skip
    width = max(len(v) for v in label.values())
    lines = []
    for s in sorted(shown, key=lambda s: (s.start, s.end)):
        what = f"{s.clips} clip{'s' * (s.clips != 1)}" if s.clips else s.what
        lines.append(f"{label[s.process]:<{width}s}  {s.start - origin:6.3f} - {s.end - origin:6.3f} s  "
                     f"{what} (cpu {s.cpu:.3f} s)")  # fmt: skip
    cpu: dict[str, float] = {}
    for s in spans:
        cpu[label[s.process]] = cpu.get(label[s.process], 0.0) + s.cpu
    lines.append("cpu per process: " + ", ".join(f"{n} {c:.3f} s" for n, c in cpu.items()))
    clips = [s for s in spans if s.clips]
    if not clips:
        return lines
    first, end = min(s.start for s in clips), max(s.end for s in spans)
    runners = {label[s.process] for s in clips}
    path = sum(s.cpu for s in spans if s.process.startswith("batch") and s.start < first)
    path += sum(s.cpu for s in spans if s.process == "fork server")
    path += max(sum(s.cpu for s in spans if label[s.process] == r and (r in names.values() or s.start >= first))
                for r in runners)  # fmt: skip
    line = f"critical path {path:.3f} s of cpu (the batch's start, the fork server, the busiest clips' process)"
    if len(runners) >= 2:
        serial = end - origin - _time_with(clips, 2, label)
        line += f"; serial {serial:.3f} s of the {end - origin:.3f} s wall ({serial / max(end - origin, 1e-9):.0%}: "
        line += "fewer than two workers on clips)"
    lines.append(line)
    return lines


def _time_with(spans: list[Span], count: int, label: dict[str, str]) -> float:
    """Wall seconds during which at least ``count`` different processes ran one of ``spans``."""
    edges = sorted([(s.start, 1, label[s.process]) for s in spans] + [(s.end, -1, label[s.process]) for s in spans])
    running: dict[str, int] = {}
    total, last = 0.0, None
    for t, step, who in edges:
        if last is not None and sum(1 for v in running.values() if v > 0) >= count:
            total += t - last
        running[who] = running.get(who, 0) + step
        last = t
    return total
