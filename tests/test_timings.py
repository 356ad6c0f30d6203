"""`retarget run --timings`: one line per phase on stderr, the phases adding up to the command's wall."""

import os
import re
import subprocess
import sys
import time

from click.testing import CliRunner
from conftest import SAMPLE_DATA

from retarget.timings import Timings, phase
from retarget_cli.main import cli

SOURCE = SAMPLE_DATA / "source_walk.usda"
CHARACTER = SAMPLE_DATA / "target_character.usda"
PHASES = ("start-up", "imports", "read", "compiled-code load", "map and setup", "goals", "solve", "post-solve",
          "report", "write")  # fmt: skip
LINE = re.compile(r"^timings: (.+?)\s+(\d+\.\d+) s(?:\s+\(cpu\s+(\d+\.\d+) s\))?$")


def _phases(stderr: str) -> dict[str, float]:
    return {m[1].strip(): float(m[2]) for m in map(LINE.match, stderr.splitlines()) if m}


def test_run_timings_print_every_phase_summing_to_the_wall(tmp_path):
    out, rep = tmp_path / "walk.usda", tmp_path / "walk.json"
    argv = [sys.executable, "-m", "retarget_cli", "run", str(SOURCE), str(CHARACTER), "-o", str(out), "--report",
            str(rep), "--frames", "0:20", "--timings", "-q"]  # fmt: skip
    started = time.perf_counter()
    proc = subprocess.run(argv, capture_output=True, text=True, env={**os.environ, "CI": "1"})
    wall = time.perf_counter() - started
    assert proc.returncode == 0, proc.stderr
    assert out.is_file() and rep.is_file() and "timings" not in proc.stdout
    found = _phases(proc.stderr)
    assert set(PHASES) <= set(found), proc.stderr
    assert all(found[p] > 0 for p in PHASES), proc.stderr
    parts = sum(s for name, s in found.items() if name != "total")
    assert abs(parts - found["total"]) < 0.01  # the lines add up to the total (3 decimals each)
    # the total covers the process from its start to the command's end: most of the wall seen from outside
    assert 0.5 * wall < found["total"] <= wall, (found, wall)


def test_run_without_timings_prints_none(tmp_path):
    args = ["run", str(SOURCE), str(CHARACTER), "-o", str(tmp_path / "w.usda"), "--frames", "0:5", "-q"]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    assert "timings:" not in result.output


def test_nested_phases_are_taken_out_of_the_outer_one():
    timings = Timings()
    with timings.activate():
        started = time.perf_counter()
        with phase("outer"):
            time.sleep(0.01)
            with phase("inner"):
                time.sleep(0.05)
        span = time.perf_counter() - started
    with phase("unrecorded"):  # no recorder active: nothing is counted
        pass
    assert set(timings.seconds) == {"outer", "inner"}
    assert timings.seconds["inner"] >= 0.05 and timings.seconds["outer"] >= 0.01
    assert timings.seconds["outer"] + timings.seconds["inner"] <= span  # the inner phase counted once
    assert timings.lines()[-1].startswith("total")


def test_demo_timings(tmp_path):
    argv = [sys.executable, "-m", "retarget_cli", "demo", "--out", str(tmp_path / "demo"), "--no-rrd", "--timings"]
    proc = subprocess.run(argv, capture_output=True, text=True, env={**os.environ, "CI": "1"})
    assert proc.returncode == 0, proc.stderr
    found = _phases(proc.stderr)
    assert {"start-up", "imports", "read", "solve", "write", "report", "total"} <= set(found), proc.stderr
    assert all(s > 0 for name, s in found.items() if name != "other"), proc.stderr
    assert (tmp_path / "demo" / "walk_on_robot.report.json").is_file()
