"""Largest resident memory per phase of one in-process ``retarget_file`` of a long clip (issue 19 point 4): the
CMU clip repeated to ``FRAMES`` frames (default: the hour, 432,000) in a temporary folder, onto
``sample_data/target_character.usda``, to USD with a report and no recording (as ``bench_long.py`` runs it);
``VmRSS`` (``/proc/self/status``, Linux) sampled every 5 ms and kept per :func:`retarget.timings.phase` name.

Run (from the project root)::

    NUMBA_NUM_THREADS=1 CI=1 .venv/bin/python benchmarks/long_phases.py [FRAMES]
"""

from __future__ import annotations

import contextlib
import sys
import tempfile
import threading
import time
from pathlib import Path

from bench_long import CLIP, HOUR_FRAMES, TARGET, repeat_bvh

import retarget.timings as timings
from retarget.pipeline import retarget_file


def _rss_mb() -> int:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) // 1024 for line in f if line.startswith("VmRSS"))


class _Phases(timings.Timings):
    """Timings that also say which phase runs now (the innermost)."""

    current = "outside any phase"

    @contextlib.contextmanager
    def phase(self, name: str):
        before, _Phases.current = _Phases.current, name
        try:
            yield
        finally:
            _Phases.current = before


def main() -> None:
    frames = int(sys.argv[1]) if len(sys.argv) > 1 else HOUR_FRAMES
    peaks: dict[str, int] = {}
    done = threading.Event()

    def sample() -> None:
        while not done.is_set():
            peaks[_Phases.current] = max(peaks.get(_Phases.current, 0), _rss_mb())
            time.sleep(0.005)

    with tempfile.TemporaryDirectory() as tmp:
        source = Path(tmp) / "long.bvh"
        repeat_bvh(CLIP, source, frames)
        threading.Thread(target=sample, daemon=True).start()
        with _Phases().activate():
            retarget_file(source, TARGET, Path(tmp) / "out.usdc", report=Path(tmp) / "r.json")
        done.set()
    print(f"{frames} frames, largest VmRSS per phase, MB:")
    for name, mb in peaks.items():
        print(f"  {name:>20} {mb:6d}")


if __name__ == "__main__":
    main()
