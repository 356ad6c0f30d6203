"""Warm-run benchmark (issue 19 point 1): ``retarget run`` of the CMU clip onto the bundled character, to USD with
``--report``, with numba's cache already filled, on one core; and the same on its first 10 frames, whose wall is
the command's fixed cost (start-up, imports, reading, compiled-code loads, writing).

Each row runs the installed ``retarget`` command in a subprocess (``NUMBA_NUM_THREADS=1``, ``CI=1``) with
``--timings``, after one untimed run that fills the numba cache. Printed: the median wall of ``--repeats`` runs
as seen from outside, the median CPU seconds (user + system), then the median seconds of each phase
``--timings`` reports (Python's start-up and imports, read, compiled-code load, map and setup, goals, solve,
post-solve, report, write), wall, then the same phases' CPU seconds (``PHASE cpu``, from builds that print
them). A command without ``--timings`` (an older build, through ``--retarget``) gets its wall and CPU only.
The machine's load average is printed first: on a shared machine wall time includes waiting for the CPU. The
issue's figures: at most 1.0 s wall for the whole clip and 0.35 s for 10 frames.

Python's bytecode cache matters for the fixed cost (every module compiled from source costs ~0.2 s more): the
project's modules are compiled first (``compileall``), as an installed package would have them.

Run (from the project root)::

    .venv/bin/python benchmarks/bench_warm.py [--repeats 5] [--clip PATH] [--retarget PATH] [--baseline PATH]

``--baseline`` (another build's ``retarget`` command) is run in turn with this one, run for run (A, B, A, B...),
so that both see the same load; its columns are printed beside.

``--in-process`` times only what grows with the clip, steadier on a loaded machine: one :class:`Retargeter`, then
``Retargeter.run`` of a freshly read clip ``--repeats`` times in this process, the median seconds of its phases
(goals, solve, post-solve, report) printed.
"""

from __future__ import annotations

import argparse
import compileall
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
CLIP = ROOT / ".." / "shared" / "data" / "cmu_01_01.bvh"
TARGET = ROOT / "sample_data" / "target_character.usda"
LINE = re.compile(r"^timings: (.+?)\s+(\d+\.\d+) s(?:\s+\(cpu\s+(\d+\.\d+) s\))?$")


def run_once(argv: list[str], env: dict[str, str]) -> tuple[float, float, dict[str, float]]:
    """``(wall, cpu, phases)`` of one command; raises if it fails."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    proc = subprocess.run(argv, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed ({proc.returncode}):\n{proc.stderr}")
    phases = {m[1].strip(): float(m[2]) for m in map(LINE.match, proc.stderr.splitlines()) if m}
    phases.update({f"{m[1].strip()} cpu": float(m[3]) for m in map(LINE.match, proc.stderr.splitlines()) if m and m[3]})
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), phases


def has_timings(exe: str) -> bool:
    proc = subprocess.run([exe, "run", "--help"], capture_output=True, text=True)
    return "--timings" in proc.stdout


def in_process(clip_path: Path, repeats: int) -> None:
    """Median seconds of each phase of ``Retargeter.run`` on a freshly read ``clip_path``, ``repeats`` runs."""
    from retarget.io import load
    from retarget.pipeline import Reuse, retarget
    from retarget.timings import Timings

    cache = Reuse(keep=True)
    retarget(clip_path, TARGET, cache=cache)  # builds the retargeter and loads the compiled code
    (_, _, retargeter), *_ = cache._retargeters.values()
    runs = []
    for _ in range(repeats):
        clip = load(clip_path).animation  # nothing kept from an earlier run
        timings = Timings()
        with timings.activate():
            retargeter.run(clip)
        runs.append(timings.seconds)
    import retarget

    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}; Retargeter.run of {clip_path.name} "
          f"in one process, median of {repeats}; {Path(retarget.__file__).parent}")  # fmt: skip
    for name in runs[0]:
        print(f"  {name:<18s}{statistics.median(r[name] for r in runs):10.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="runs per row; medians are shown")
    parser.add_argument("--clip", type=Path, default=CLIP)
    parser.add_argument("--retarget", default=None, help="the retarget command (default: beside this Python)")
    parser.add_argument("--baseline", default=None, help="another retarget command, run in turn with this one")
    parser.add_argument("--in-process", action="store_true", help="time Retargeter.run's phases in this process")
    args = parser.parse_args()
    if args.in_process:
        return in_process(args.clip, args.repeats)
    exe = args.retarget or str(Path(sys.executable).with_name("retarget"))
    builds = {"": exe} if args.baseline is None else {"base ": args.baseline, "new ": exe}
    for cmd in builds.values():
        if not Path(cmd).exists() and not shutil.which(cmd):
            raise SystemExit(f"no retarget command at {cmd}")
    if not args.clip.is_file():
        raise SystemExit(f"no clip at {args.clip}")
    if args.retarget is None:
        for package in ("retarget", "cli"):
            compileall.compile_dir(ROOT / package, quiet=1)
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "CI": "1"}
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}; {os.cpu_count()} cores; "
          f"median of {args.repeats}; " + ", ".join(f"{k}{v}" for k, v in builds.items()))  # fmt: skip
    rows: dict[str, list] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, extra in (("cmu", []), ("cmu 0:10", ["--frames", "0:10"])):
            argvs = {}
            for label, cmd in builds.items():
                argvs[label] = [cmd, "run", str(args.clip), str(TARGET), "-o", f"{tmp}/out.usda", "--report",
                                f"{tmp}/out.json", "--force", "-q", *extra,
                                *(["--timings"] if has_timings(cmd) else [])]  # fmt: skip
                run_once(argvs[label], env)  # fills the numba cache if it was not
            for label in builds:
                rows[f"{label}{name}"] = []
            for _ in range(args.repeats):
                for label, argv in argvs.items():
                    rows[f"{label}{name}"].append(run_once(argv, env))
    med = statistics.median
    phases = list(dict.fromkeys(p for runs in rows.values() for _, _, ph in runs for p in ph if p != "total"))
    phases.sort(key=lambda p: p.endswith(" cpu"))  # the wall of every phase, then their CPU
    print(f"{'':<28s}" + "".join(f"{name:>14s}" for name in rows))
    for label, pick in (("wall s", lambda r: r[0]), ("cpu s", lambda r: r[1])):
        print(f"{label:<28s}" + "".join(f"{med(pick(r) for r in runs):14.3f}" for runs in rows.values()))
    for p in phases:  # a build without --timings: "-"
        cells = [[r[2][p] for r in runs if p in r[2]] for runs in rows.values()]
        print(f"  {p:<26s}" + "".join(f"{med(c):14.3f}" if c else f"{'-':>14s}" for c in cells))


if __name__ == "__main__":
    main()
