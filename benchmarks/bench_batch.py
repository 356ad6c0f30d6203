"""Batch throughput (issue 19 point 5): `retarget batch` with --jobs 1, --jobs 2 and on a Dask cluster, as a user
runs it (a fresh command each time).

    python benchmarks/bench_batch.py [--copies 20] [--repeats 5] [--cmu ../shared/data/cmu_01_01.bvh] [--no-dask]

Two libraries: ``--copies`` copies of the bundled 151-frame sample clip (5 s at 30 fps), where start-up (imports,
loading the compiled solver from the numba cache, the first clip's setup) weighs as much as the work, and 6
copies of the 2752-frame CMU clip, where the work dominates. The runs of one library alternate (--jobs 1,
--jobs 2, Dask, --jobs 1, ...) so that each sees the same load on a shared machine. Printed per row: clips per
second and frames per second of the median wall, the wall of every run (how noisy it is), and the scaling from
1 to 2 jobs: the ratio of the median walls, and the median of the ratios of the runs taken side by side. The
issue asks at least 1.85x on the long clips and 1.6x on the short ones.

The Dask row runs the same command with ``--scheduler`` on a local cluster of 2 single-threaded worker
processes, started once (a cluster outlives a batch): its first batch (workers importing and loading the solver
from cold) is shown apart, the median is of the later ones. "per core" is clips/s divided by the worker processes
(2 for both); the issue asks the Dask path at least as fast per core as the local pool.

The load average before each library is printed: on a machine shared with other work, a second job cannot get a
second core that is busy, and the walls say so. The CPU seconds (the command, its fork server and workers) do not
depend on the load: the CPU of --jobs 2 over that of --jobs 1 is what running in workers adds, and --jobs 1's CPU
over half of --jobs 2's bounds the scaling two idle cores could give.

Every run is made with ``--timings``: printed per row beside the walls are the median critical path in CPU
seconds (the command's start, the fork server's start-up, the busiest worker's warm-up and clips: the wall two
idle cores would take) and the median serial fraction of the wall (when fewer than two processes were on clips);
the ratio of the two rows' critical paths is the scaling the CPU costs allow, whatever the load.
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "CI": "1"}


CRITICAL = re.compile(r"^timings: critical path (\d+\.\d+) s of cpu[^;\n]*(?:; serial (\d+\.\d+) s of the "
                      r"(\d+\.\d+) s wall)?", re.M)  # fmt: skip


def run_batch(lib: Path, target: Path, out: Path, jobs: int, scheduler: str | None = None) -> tuple[float, ...]:
    """``(wall, cpu, critical path cpu, serial fraction)`` of one ``retarget batch --timings`` command (raises
    if it fails). The CPU is that of the command, its fork server and its workers (the command waits for the
    server, which waits for the workers); a Dask cluster's workers are not counted. The critical path (CPU
    seconds: the command's start, the fork server, the busiest worker) and the serial fraction of the wall
    (fewer than two processes on clips; 1 for one job) are the command's ``--timings`` figures."""
    where = ["--scheduler", scheduler] if scheduler else ["--jobs", str(jobs)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "retarget_cli", "batch", str(lib), "--target", str(target),
                           "--out-dir", str(out), *where, "--quiet", "--timings"], check=True, cwd=ROOT,
                          capture_output=True, text=True, env={**os.environ, **ENV})  # fmt: skip
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    found = CRITICAL.search(proc.stderr)
    path = float(found[1]) if found else float("nan")
    serial = float(found[2]) / float(found[3]) if found and found[2] else 1.0
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), path, serial


def measure(name: str, lib: Path, target: Path, tmp: Path, copies: int, frames: int, repeats: int,
            scheduler: str | None) -> None:  # fmt: skip
    print(f"{name}: load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}, {os.cpu_count()} cores")
    rows = {"--jobs 1": [], "--jobs 2": [], "dask, 2 workers": []}
    if scheduler:
        first, *_ = run_batch(lib, target, tmp / f"out_{name}_dask_first", 2, scheduler)
        print(f"  dask, 2 workers, first batch on the fresh cluster: {copies / first:6.2f} clips/s ({first:.2f} s)")
    for r in range(repeats):
        rows["--jobs 1"].append(run_batch(lib, target, tmp / f"out_{name}_1_{r}", 1))
        rows["--jobs 2"].append(run_batch(lib, target, tmp / f"out_{name}_2_{r}", 2))
        if scheduler:
            rows["dask, 2 workers"].append(run_batch(lib, target, tmp / f"out_{name}_d_{r}", 2, scheduler))
    med = {}
    for label, runs in rows.items():
        if not runs:
            continue
        walls = [r[0] for r in runs]
        med[label] = t = statistics.median(walls)
        cpu = "" if label.startswith("dask") else f", cpu {statistics.median(r[1] for r in runs):.2f} s"
        print(f"  {label:16s} {copies / t:6.2f} clips/s ({copies / t / 2:5.2f} per core), {copies * frames / t:7.0f} "
              f"frames/s; median {t:.2f} s of {' '.join(f'{w:.2f}' for w in walls)}{cpu}; critical path "
              f"{statistics.median(r[2] for r in runs):.2f} s of cpu, serial "
              f"{statistics.median(r[3] for r in runs):.0%} of the wall")  # fmt: skip
    pairs = [a[0] / b[0] for a, b in zip(rows["--jobs 1"], rows["--jobs 2"], strict=True)]
    cpu1, cpu2 = (statistics.median(r[1] for r in rows[k]) for k in ("--jobs 1", "--jobs 2"))
    path1, path2 = (statistics.median(r[2] for r in rows[k]) for k in ("--jobs 1", "--jobs 2"))
    print(f"  CPU of --jobs 2 / --jobs 1: {cpu2 / cpu1:.2f} (what the workers' start-ups add); on two idle cores "
          f"--jobs 2 could not beat {cpu1 / (cpu2 / 2):.2f}x")  # fmt: skip
    print(f"  critical paths (cpu, load-free): --jobs 1 / --jobs 2 = {path1 / path2:.2f}x, what two idle cores "
          f"would give at these CPU costs")  # fmt: skip
    print(f"  scaling 1 -> 2 jobs: {med['--jobs 1'] / med['--jobs 2']:.2f}x (ratio of medians); side by side "
          f"{statistics.median(pairs):.2f}x, from {min(pairs):.2f}x to {max(pairs):.2f}x")  # fmt: skip
    if "dask, 2 workers" in med:
        print(f"  dask per core / local pool per core: {med['--jobs 2'] / med['dask, 2 workers']:.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--copies", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--cmu", type=Path, default=ROOT.parent / "shared" / "data" / "cmu_01_01.bvh")
    parser.add_argument("--no-dask", action="store_true", help="leave out the Dask rows")
    parser.add_argument("--only", choices=("short", "long"), default=None, help="one library only")
    args = parser.parse_args()

    from retarget.io import load
    from retarget.io.usd import write_asset
    from retarget.samples import sample_paths

    samples = sample_paths()
    target = samples["target_robot"]
    cluster = client = None
    if not args.no_dask:
        os.environ.update(ENV)  # the workers' environment
        from distributed import Client, LocalCluster

        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
    scheduler = None if cluster is None else cluster.scheduler_address
    try:
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            lib = tmp / "sample"
            lib.mkdir()
            for k in range(args.copies):
                shutil.copy(samples["source_walk"], lib / f"walk_{k:03d}.usda")
            run_batch(lib / "walk_000.usda", target, tmp / "warm", 1)  # fill the numba cache
            if args.only != "long":
                measure(f"{args.copies} x sample (151 frames)", lib, target, tmp, args.copies, 151, args.repeats,
                        scheduler)  # fmt: skip
            if args.cmu.exists() and args.only != "short":
                clip = load(args.cmu).animation
                lib = tmp / "cmu"
                lib.mkdir()
                first = write_asset(lib / "cmu_000.usdc", clip.skeleton, clip)
                for k in range(1, 6):
                    shutil.copy(first, lib / f"cmu_{k:03d}.usdc")
                measure("6 x CMU 01_01 (2752 frames)", lib, target, tmp, 6, clip.num_frames, args.repeats, scheduler)
    finally:
        if client is not None:
            client.close()
            cluster.close()


if __name__ == "__main__":
    main()
