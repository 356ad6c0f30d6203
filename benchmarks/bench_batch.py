"""Batch throughput: `retarget batch` with --jobs 1 and --jobs 2, as a user runs it (a fresh process each time).

    python benchmarks/bench_batch.py [--copies 20] [--repeats 3] [--cmu ../shared/data/cmu_01_01.bvh]

Two libraries: 20 copies of the bundled 151-frame sample clip (5 s at 30 fps), where start-up (imports,
loading the compiled solver from the numba cache, the first clip) weighs as much as the work, and 6 copies of
the 2752-frame CMU clip, where the work dominates. Prints clips per second (median of the repeats), frames per
second, and the scaling factor from 1 to 2 jobs.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_batch(lib: Path, target: Path, out: Path, jobs: int) -> float:
    started = time.perf_counter()
    subprocess.run([sys.executable, "-m", "retarget_cli", "batch", str(lib), "--target", str(target),
                    "--out-dir", str(out), "--jobs", str(jobs), "--quiet"], check=True, cwd=ROOT, capture_output=True,
                   env={**os.environ, "NUMBA_NUM_THREADS": "1", "CI": "1"})  # fmt: skip
    return time.perf_counter() - started


def measure(name: str, lib: Path, target: Path, tmp: Path, copies: int, frames: int, repeats: int) -> None:
    rates = {}
    for jobs in (1, 2):
        times = [run_batch(lib, target, tmp / f"out_{name}_{jobs}_{r}", jobs) for r in range(repeats)]
        t = statistics.median(times)
        rates[jobs] = copies / t
        print(f"{name:28s} --jobs {jobs}: {rates[jobs]:6.2f} clips/s, {copies * frames / t:7.0f} frames/s "
              f"(median of {repeats}: {t:.2f} s)")  # fmt: skip
    print(f"{name:28s} scaling 1 -> 2 jobs: {rates[2] / rates[1]:.2f}x on {os.cpu_count()} cores")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--copies", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cmu", type=Path, default=ROOT.parent / "shared" / "data" / "cmu_01_01.bvh")
    args = parser.parse_args()

    from retarget.io import load
    from retarget.io.usd import write_asset
    from retarget.samples import sample_paths

    samples = sample_paths()
    target = samples["target_robot"]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        lib = tmp / "sample"
        lib.mkdir()
        for k in range(args.copies):
            shutil.copy(samples["source_walk"], lib / f"walk_{k:03d}.usda")
        run_batch(lib / "walk_000.usda", target, tmp / "warm", 1)  # fill the numba cache
        measure(f"{args.copies} x sample (151 frames)", lib, target, tmp, args.copies, 151, args.repeats)
        if args.cmu.exists():
            clip = load(args.cmu).animation
            lib = tmp / "cmu"
            lib.mkdir()
            first = write_asset(lib / "cmu_000.usdc", clip.skeleton, clip)
            for k in range(1, 6):
                shutil.copy(first, lib / f"cmu_{k:03d}.usdc")
            measure("6 x CMU 01_01 (2752 frames)", lib, target, tmp, 6, clip.num_frames, args.repeats)


if __name__ == "__main__":
    main()
