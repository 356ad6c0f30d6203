"""Long-clip benchmark (issue 19 point 4): ``retarget run LONG sample_data/target_character.usda -o out.usdc
--report r.json`` on the CMU clip repeated ``N`` times (a BVH in a temporary folder, never in the repository),
in a subprocess on one core (``NUMBA_NUM_THREADS=1``, ``CI=1``), after one untimed run of the 1x clip that fills
the numba cache.

Printed per multiple: frames, wall seconds (from outside the child), frames/s, and the child's peak resident
memory (``resource.getrusage(RUSAGE_CHILDREN).ru_maxrss`` of a wrapper process that runs only that one command,
in MB). The issue's figure: the full hour (432,000 frames at 120 Hz, ``--multiples hour``) in at most 1.5 GB at
the short clip's frames/s.

Run (from the project root)::

    .venv/bin/python benchmarks/bench_long.py [--multiples 1,10,hour] [--clip PATH] [--keep DIR]

A multiple is an integer or ``hour`` (the clip repeated until it holds 432,000 frames, cut there).

Before the pieces (commit 3d54136), on the shared 2-core machine (load ~1-1.7), onto
``sample_data/target_character.usda`` (22 joints, 22 effectors), one run each::

        clip   frames   wall s  frames/s  peak MB
           1     2752     1.95      1410      304
          10    27520    12.18      2260      795
          40   110080    52.02      2116     1824
        hour   432000   226.51      1907     6363

With a human target's long clip retargeted in pieces (:meth:`retarget.pipeline.Retargeter._run_in_pieces`,
4096 frames), ``--multiples 1,10,hour``, one run each, the machine at load 5-12 (so the wall times are two to three
times the quiet machine's; the frames/s compare within the run only)::

        clip   frames   wall s  frames/s  peak MB
           1     2752     4.74       581      301
          10    27520    33.24       828      494
        hour   432000   583.20       741     2411

Time stays linear in the clip (the hour runs at the 10x clip's frames/s; the 1x row holds the fixed cost). Memory
is 2.6 times lower but not yet within the issue's 1.5 GB: what is still held over the whole hour, per frame, is the
source clip (float64, 31 joints: 1.74 KB, 753 MB), the output (float32: 0.62 KB), the goals and reached points the
recording draws (float32: 0.89 KB), the errors and violations (0.61 KB) and the report's foot tracks (0.26 KB),
about 4.1 KB (1.78 GB) beside 172 MB of imports and ~150 MB of one piece's temporaries; the report's statistics
add ~250 MB at the end. The largest ``VmRSS`` (``/proc/self/status``, sampled every 5 ms) in each phase of an
in-process ``retarget_file`` of the hour: read 1.02 GB, solve 2.09 GB, report 2.34 GB, write 2.37 GB. The source
alone leaves no room for the rest under 1.5 GB: meeting it needs the source read in pieces too (or held as its
file's channels) and the USD layer filled piece by piece.

With a long BVH held as its motion table (:class:`retarget.io.bvh.MotionTable`, 768 bytes a frame, the values as
read: the same results), the pieces' errors and violations in float32, and without a recording (``retarget run``
without ``--rrd``) neither the reached points, the goals nor the source kept (the source freed before the write),
``--multiples 1,10,hour``, one run, the machine at load 5-6 (a full test suite beside it)::

        clip   frames   wall s  frames/s  peak MB
           1     2752     8.45       326      291
          10    27520    41.63       661      429
        hour   432000   597.34       723     1412

The hour at 1.41 GB, within the issue's 1.5 GB, at the 10x clip's frames/s (723 against 661). With the source
still kept through the write, the hour alone (``--multiples hour``, load ~5) took 1527 MB; the largest ``VmRSS``
per phase then (``benchmarks/long_phases.py``, in-process): read 512, goals and solve 1226, report 1374, write
1486 MB. What is still held over the hour: the motion table (332 MB), the output (float32, 266 MB), the errors and
violations (float32, 114 MB) and, until the report, the copied pose's violations (38 MB) and the feet's tracks
(114 MB); the USD layer adds ~0.3 GB during the write.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLIP = ROOT.parent / "shared" / "data" / "cmu_01_01.bvh"
TARGET = ROOT / "sample_data" / "target_character.usda"
HOUR_FRAMES = 432_000

# runs one command and prints its own peak RSS: the wrapper itself stays small (no numpy, no pxr)
_MEASURE = (
    "import resource, subprocess, sys\n"
    "rc = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL).returncode\n"
    "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, rc)\n"
)


def repeat_bvh(clip: Path, out: Path, frames: int) -> int:
    """Write ``clip``'s hierarchy with its motion rows repeated (and cut) to ``frames`` frames; returns them."""
    text = clip.read_text()
    head, motion = text.split("MOTION", 1)
    lines = motion.strip().splitlines()
    frame_time = next(line for line in lines if line.startswith("Frame Time"))
    rows = [line for line in lines[2:] if line.strip()]
    with out.open("w") as f:
        f.write(f"{head}MOTION\nFrames: {frames}\n{frame_time}\n")
        written = 0
        block = "\n".join(rows) + "\n"
        while written + len(rows) <= frames:
            f.write(block)
            written += len(rows)
        if written < frames:
            f.write("\n".join(rows[: frames - written]) + "\n")
    return frames


def measure(source: Path, folder: Path) -> tuple[float, int]:
    """``(wall seconds, peak RSS in kB)`` of one ``retarget run`` of ``source``."""
    exe = Path(sys.executable).with_name("retarget")
    cmd = [str(exe), "run", str(source), str(TARGET), "-o", str(folder / "out.usdc"), "--report",
           str(folder / "r.json"), "--force"]  # fmt: skip
    env = dict(os.environ, NUMBA_NUM_THREADS="1", CI="1")
    started = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", _MEASURE, *cmd], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - started
    rss, rc = done.stdout.split()
    if rc != "0":
        sys.exit(f"retarget run failed on {source} (exit {rc}):\n{done.stderr}")
    return wall, int(rss)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--multiples", default="1,10", help="comma-separated: integers or 'hour'")
    parser.add_argument("--clip", type=Path, default=CLIP)
    parser.add_argument("--keep", type=Path, help="write the clips and outputs here instead of a temporary folder")
    args = parser.parse_args()
    if not args.clip.exists():
        sys.exit(f"{args.clip}: not found (the CMU clip of ../shared/data)")
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        short = sum(1 for _ in args.clip.read_text().split("MOTION", 1)[1].strip().splitlines()[2:])
        measure(args.clip, folder)  # fill the numba cache
        print(f"{'clip':>8} {'frames':>8} {'wall s':>8} {'frames/s':>9} {'peak MB':>8}")
        for name in args.multiples.split(","):
            frames = HOUR_FRAMES if name == "hour" else int(name) * short
            source = folder / f"long_{name}.bvh"
            repeat_bvh(args.clip, source, frames)
            wall, rss = measure(source, folder)
            print(f"{name:>8} {frames:>8} {wall:8.2f} {frames / wall:9.0f} {rss / 1024:8.0f}", flush=True)


if __name__ == "__main__":
    main()
