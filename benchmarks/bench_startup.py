"""Start-up benchmark: the first run of ``retarget demo`` and ``retarget run`` (numba compiles the solver) and
later runs (numba loads it from its cache), as a user runs them.

Each case runs the installed ``retarget`` command in a subprocess. *Cold* runs start with an empty
``NUMBA_CACHE_DIR`` (a fresh install); *warm* runs reuse the cache the cold run wrote. The ``run`` case
retargets the CMU clip (``../shared/data/cmu_01_01.bvh``, 2752 frames) onto the bundled character, writing USD
and a report. Printed per case: wall seconds and CPU seconds (user + system of the command), the median of
``--repeats`` runs. On a shared machine wall time includes waiting for the CPU; CPU time does not.

Run (from the project root)::

    .venv/bin/python benchmarks/bench_startup.py [--repeats N] [--cases demo,run] [--starts cold,warm]
        [--retarget PATH]

The load average (``uptime``) before and after is printed too: on a busy machine the wall times are not the
figure a user sees. ``--nice -15`` (root only) runs the commands ahead of the machine's other work, which
comes near the figure of a quiet machine; say so when you quote it.
"""

from __future__ import annotations

import argparse
import os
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


def timed(argv: list[str], env: dict[str, str], cwd: Path, nice: int = 0) -> tuple[float, float]:
    """``(wall, cpu)`` seconds of one command (and the processes it waits for), run at niceness ``nice``;
    raises if it fails."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    renice = (lambda: os.setpriority(os.PRIO_PROCESS, 0, nice)) if nice else None
    proc = subprocess.run(argv, env=env, cwd=cwd, capture_output=True, text=True, preexec_fn=renice)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed ({proc.returncode}):\n{proc.stderr}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def case_argv(case: str, exe: str, work: Path, clip: Path) -> list[str]:
    if case == "demo":
        return [exe, "demo", "--out", str(work / "demo")]
    if case == "run":
        target = ROOT / "sample_data" / "target_character.usda"
        out = work / "run"
        return [exe, "run", str(clip), str(target), "-o", str(out / "cmu.usda"), "--report", str(out / "cmu.json")]
    raise SystemExit(f"unknown case {case!r}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs per row; the median is shown")
    parser.add_argument("--cases", default="demo,run", help="comma-separated: demo, run")
    parser.add_argument("--starts", default="cold,warm", help="comma-separated: cold, warm (warm follows a cold run)")
    parser.add_argument("--nice", type=int, default=0, help="run the commands at this niceness (below 0: root)")
    parser.add_argument("--clip", type=Path, default=CLIP)
    parser.add_argument("--retarget", default=None, help="the retarget command (default: beside this Python)")
    args = parser.parse_args()
    exe = args.retarget or str(Path(sys.executable).with_name("retarget"))
    if not Path(exe).exists() and not shutil.which(exe):
        raise SystemExit(f"no retarget command at {exe}")
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    if "run" in cases and not args.clip.is_file():
        print(f"(no {args.clip}: skipping the run case)")
        cases.remove("run")

    starts = {s.strip() for s in args.starts.split(",") if s.strip()}
    if not starts <= {"cold", "warm"} or not starts:
        raise SystemExit(f"--starts takes cold and/or warm, not {args.starts!r}")
    load = "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
    head = f"{'case':<6} {'start':<5} {'wall s':>8} {'cpu s':>8}"
    niced = f"; nice {args.nice}" if args.nice else ""
    print(f"{head}   (median of {args.repeats}; {os.cpu_count()} cores; {load}{niced})")
    for case in cases:
        cold_wall, cold_cpu, warm_wall, warm_cpu = [], [], [], []
        for _ in range(args.repeats):
            with tempfile.TemporaryDirectory() as tmp:
                work = Path(tmp)
                env = {**os.environ, "NUMBA_CACHE_DIR": str(work / "numba-cache"), "CI": "1"}
                for d in ("demo", "run"):
                    (work / d).mkdir()
                wall, cpu = timed(case_argv(case, exe, work, args.clip), env, work, args.nice)
                cold_wall.append(wall)
                cold_cpu.append(cpu)
                if "warm" not in starts:
                    continue
                shutil.rmtree(work / case)
                (work / case).mkdir()
                wall, cpu = timed(case_argv(case, exe, work, args.clip), env, work, args.nice)
                warm_wall.append(wall)
                warm_cpu.append(cpu)
        med = statistics.median
        for start, walls, cpus in (("cold", cold_wall, cold_cpu), ("warm", warm_wall, warm_cpu)):
            if start in starts:
                each = " ".join(f"{w:.1f}" for w in walls)
                print(f"{case:<6} {start:<5} {med(walls):8.2f} {med(cpus):8.2f}   (wall of each: {each})")
    print("load average {:.2f} {:.2f} {:.2f} at the end".format(*os.getloadavg()))


if __name__ == "__main__":
    main()
