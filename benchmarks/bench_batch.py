"""Batch throughput: 20 copies of the sample clip onto the sample robot with 1 and with 2 worker processes.

    python benchmarks/bench_batch.py [--copies 20] [--repeats 3]

Prints clips per second (median of the repeats) for each job count and the scaling factor. Each run starts
fresh worker processes, so the figure includes their start-up (imports, loading the numba cache, the target).
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--copies", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    from retarget.batching import batch
    from retarget.samples import sample_paths

    samples = sample_paths()
    with tempfile.TemporaryDirectory() as tmp:
        lib = Path(tmp) / "clips"
        lib.mkdir()
        for k in range(args.copies):
            shutil.copy(samples["source_walk"], lib / f"walk_{k:03d}.usda")
        batch([lib / "walk_000.usda"], samples["target_robot"], Path(tmp) / "warm", jobs=1)  # numba cache
        rates = {}
        for jobs in (1, 2):
            times = []
            for r in range(args.repeats):
                out = Path(tmp) / f"out_{jobs}_{r}"
                started = time.perf_counter()
                result = batch([lib], samples["target_robot"], out, jobs=jobs)
                times.append(time.perf_counter() - started)
                assert result.counts()["ok"] == args.copies, result.table()
            rates[jobs] = args.copies / statistics.median(times)
            print(f"--jobs {jobs}: {rates[jobs]:.2f} clips/s  (median of {args.repeats}: "
                  f"{statistics.median(times):.2f} s for {args.copies} clips of 151 frames)")  # fmt: skip
        print(f"scaling 1 -> 2 jobs: {rates[2] / rates[1]:.2f}x on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
