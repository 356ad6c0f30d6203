"""Start-up benchmark: the first run of ``retarget demo`` and ``retarget run`` (numba compiles the solver) and
later runs (numba loads it from its cache), as a user runs them.

Each case runs the installed ``retarget`` command in a subprocess. *Cold* runs start with an empty
``NUMBA_CACHE_DIR`` (a fresh install); *warm* runs reuse the cache the cold run wrote. The ``run`` case
retargets the CMU clip (``../shared/data/cmu_01_01.bvh``, 2752 frames) onto the bundled character, writing USD
and a report. Printed per case: wall seconds and CPU seconds (user + system of the command), the median of
``--repeats`` runs. On a shared machine wall time includes waiting for the CPU; CPU time does not.

Run (from the project root)::

    .venv/bin/python benchmarks/bench_startup.py [--repeats N] [--cases demo,run] [--starts cold,warm]

The load average (``uptime``) before and after is printed too: on a busy machine the wall times are not the
figure a user sees. The column ``main cpu s`` is the CPU time of the command's own process, without its
compile helper: on two quiet cores a first run's wall time is that plus the moments it waits for the helper
(about none), so it is the figure to read on a shared machine.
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


_MAIN_CPU = """
import atexit, resource, sys
out = sys.argv.pop(1)
def _write():
    r = resource.getrusage(resource.RUSAGE_SELF)
    with open(out, "w") as f:
        f.write(str(r.ru_utime + r.ru_stime))
atexit.register(_write)
sys.argv[0] = "retarget"
from retarget_cli.main import cli
sys.exit(cli())
"""
"""The ``retarget`` command, run so that it writes its own process's CPU seconds (not its children's) at exit."""


def timed(argv: list[str], env: dict[str, str], cwd: Path) -> tuple[float, float, float]:
    """``(wall, cpu, main_cpu)`` seconds of one ``retarget`` command (``argv`` its arguments): wall time, the CPU
    time of its process and the processes it waits for, and of its process alone; raises if it fails."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    with tempfile.NamedTemporaryFile("r", suffix=".cpu") as own:
        started = time.perf_counter()
        cmd = [sys.executable, "-c", _MAIN_CPU, own.name, *argv]
        proc = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True)
        wall = time.perf_counter() - started
        main_cpu = float(own.read() or "nan")
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"retarget {' '.join(argv)} failed ({proc.returncode}):\n{proc.stderr}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), main_cpu


def case_argv(case: str, work: Path, clip: Path) -> list[str]:
    if case == "demo":
        return ["demo", "--out", str(work / "demo")]
    if case == "run":
        target = ROOT / "sample_data" / "target_character.usda"
        out = work / "run"
        return ["run", str(clip), str(target), "-o", str(out / "cmu.usda"), "--report", str(out / "cmu.json")]
    raise SystemExit(f"unknown case {case!r}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs per row; the median is shown")
    parser.add_argument("--cases", default="demo,run", help="comma-separated: demo, run")
    parser.add_argument("--starts", default="cold,warm", help="comma-separated: cold, warm (warm follows a cold run)")
    parser.add_argument("--clip", type=Path, default=CLIP)
    args = parser.parse_args()
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    if "run" in cases and not args.clip.is_file():
        print(f"(no {args.clip}: skipping the run case)")
        cases.remove("run")

    starts = {s.strip() for s in args.starts.split(",") if s.strip()}
    if not starts <= {"cold", "warm"} or not starts:
        raise SystemExit(f"--starts takes cold and/or warm, not {args.starts!r}")
    load = "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
    head = f"{'case':<6} {'start':<5} {'wall s':>8} {'cpu s':>8} {'main cpu s':>11}"
    print(f"{head}   (median of {args.repeats}; {os.cpu_count()} cores; {load})")
    for case in cases:
        runs = {"cold": [], "warm": []}
        for _ in range(args.repeats):
            with tempfile.TemporaryDirectory() as tmp:
                work = Path(tmp)
                env = {**os.environ, "NUMBA_CACHE_DIR": str(work / "numba-cache"), "CI": "1"}
                for d in ("demo", "run"):
                    (work / d).mkdir()
                runs["cold"].append(timed(case_argv(case, work, args.clip), env, work))
                if "warm" not in starts:
                    continue
                shutil.rmtree(work / case)
                (work / case).mkdir()
                runs["warm"].append(timed(case_argv(case, work, args.clip), env, work))
        for start in ("cold", "warm"):
            if start in starts:
                wall, cpu, own = (statistics.median(column) for column in zip(*runs[start], strict=True))
                each = " ".join(f"{r[0]:.1f}" for r in runs[start])
                print(f"{case:<6} {start:<5} {wall:8.2f} {cpu:8.2f} {own:11.2f}   (wall of each: {each})")
    print("load average {:.2f} {:.2f} {:.2f} at the end".format(*os.getloadavg()))


if __name__ == "__main__":
    main()
