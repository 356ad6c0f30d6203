"""`retarget batch` and `retarget.batch`: many clips, parallel workers, failures isolated, resumable, Dask."""

import json
import os
import re
import shutil
import subprocess
import sys
import time
import uuid

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import SAMPLE_DATA

from retarget.batching import batch, find_clips, output_names
from retarget.errors import InputFileError
from retarget.io import usd
from retarget_cli.main import cli

SOURCE = SAMPLE_DATA / "source_walk.usda"
ROBOT = SAMPLE_DATA / "target_robot.usda"


@pytest.fixture
def library(tmp_path):
    """Three good clips (one BVH-free folder, one nested) and one broken file."""
    lib = tmp_path / "lib"
    (lib / "nested").mkdir(parents=True)
    shutil.copy(SOURCE, lib / "walk_a.usda")
    shutil.copy(SOURCE, lib / "nested" / "walk_b.usda")
    shutil.copy(SOURCE, lib / "nested" / "walk_a.usda")  # same name as the other walk_a
    (lib / "broken.usda").write_text("not usd")
    return lib


def test_find_clips_and_unique_names(library, tmp_path):
    clips = find_clips([library])
    assert len(clips) == 4
    names = [p.name for p in output_names(clips, tmp_path / "out", ".usdc")]
    assert len(set(names)) == 4 and "walk_b.usdc" in names
    assert sorted(n for n in names if "walk_a" in n) == ["lib__walk_a.usdc", "nested__walk_a.usdc"]
    assert find_clips([str(library / "**" / "walk_*.usda")]) == sorted(
        find_clips([str(library / "**" / "walk_*.usda")])
    )
    with pytest.raises(InputFileError, match="no such file"):
        find_clips([library / "missing.usda"])


def test_batch_two_workers_isolates_failures_and_resumes(library, tmp_path):
    out = tmp_path / "out"
    seen = []
    result = batch([library], ROBOT, out, jobs=2, progress=lambda d, n, c: seen.append((d, n, c.status)))
    assert result.counts() == {"ok": 3, "failed": 1, "skipped": 0}
    assert [d for d, _, _ in seen] == [1, 2, 3, 4] and all(n == 4 for _, n, _ in seen)
    (bad,) = result.failed
    assert "broken.usda" in bad.source and "not a readable USD file" in bad.error
    for clip in result.clips:
        if clip.status == "ok":
            assert clip.frames == 151 and clip.position_error_mm_mean > 0
            assert usd.read_animation(clip.output).num_frames == 151
    assert not any(p.name.startswith(".") for p in out.iterdir())  # no partial files
    again = batch([library], ROBOT, out, jobs=1, skip_existing=True)
    assert again.counts() == {"ok": 0, "failed": 1, "skipped": 3}


def test_batch_cli_summary_and_exit_code(library, tmp_path):
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, ["batch", str(library / "walk_a.usda"), str(library / "broken.usda"),
                                      "--target", str(ROBOT), "--out-dir", str(out), "--jobs", "1"])  # fmt: skip
    assert result.exit_code == 1
    assert "1 retargeted, 0 skipped, 1 failed" in result.output
    (failed,) = [line for line in result.output.splitlines() if line.startswith("failed: ")]
    assert failed.startswith(f"failed: {library / 'broken.usda'}: not a readable"), failed  # named once, not twice
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ok"] == 1 and summary["failed"] == 1 and len(summary["clips"]) == 2
    csv = (out / "summary.csv").read_text().splitlines()
    assert csv[0].startswith("source,output,status") and len(csv) == 3
    ok = CliRunner().invoke(cli, ["batch", str(library / "walk_a.usda"), "--target", str(ROBOT),
                                  "--out-dir", str(out), "--skip-existing"])  # fmt: skip
    assert ok.exit_code == 0 and "0 retargeted, 1 skipped" in ok.output


def test_a_failed_clip_does_not_hide_the_other_clips_warnings(tmp_path):
    """A batch where one clip fails exits 1, and still says what the good clips' retargets warned about (here
    a clip without authored units), as it does when none fails."""
    lib = tmp_path / "lib"
    lib.mkdir()
    text = SOURCE.read_text()
    (lib / "nounits.usda").write_text("\n".join(ln for ln in text.splitlines() if "metersPerUnit" not in ln))
    (lib / "bad.bvh").write_text("HIERARCHY\nROOT x\n")
    argv = [sys.executable, "-m", "retarget_cli", "batch", str(lib), "--target", str(ROBOT), "--out-dir",
            str(tmp_path / "out"), "--jobs", "1"]  # fmt: skip
    proc = subprocess.run(argv, capture_output=True, text=True, env={**os.environ, "NUMBA_NUM_THREADS": "1"})
    assert proc.returncode == 1, proc.stderr
    assert "failed: " in proc.stderr and "bad.bvh" in proc.stderr
    assert "nounits.usda: no authored metersPerUnit" in proc.stderr, proc.stderr


@pytest.mark.parametrize("jobs", [1, 2])
def test_the_targets_warnings_are_said_once_by_the_batch_with_or_without_workers(tmp_path, jobs):
    """A target without authored units warns (in the batch's process, once), whether the batch's process or a
    worker read it; no worker prints it on its own."""
    target = tmp_path / "character.usda"
    text = (SAMPLE_DATA / "target_character.usda").read_text()
    target.write_text("\n".join(ln for ln in text.splitlines() if "metersPerUnit" not in ln))
    clips = [tmp_path / "a.usda", tmp_path / "b.usda"]
    for clip in clips:
        shutil.copy(SOURCE, clip)
    with pytest.warns(UserWarning) as said:
        result = batch(clips, target, tmp_path / "out", jobs=jobs)
    assert result.counts()["ok"] == 2
    lines = [str(w.message) for w in said if "no authored metersPerUnit" in str(w.message)]
    assert len(lines) == 1 and str(target) in lines[0], [str(w.message) for w in said]


def test_batch_bad_target_or_config_fails_before_work(library, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("version = 2\n")
    result = CliRunner().invoke(cli, ["batch", str(library), "--target", str(ROBOT), "-c", str(bad),
                                      "--out-dir", str(tmp_path / "out")])  # fmt: skip
    assert result.exit_code == 1 and "version" in result.output
    assert not (tmp_path / "out").exists()


def test_batch_on_a_dask_local_cluster(library, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        result = batch([library / "walk_a.usda", library / "broken.usda"], ROBOT, tmp_path / "out",
                       scheduler=cl.scheduler_address)  # fmt: skip
    assert result.counts() == {"ok": 1, "failed": 1, "skipped": 0}
    assert usd.read_animation(result.clips[0].output).num_frames == 151


def test_clips_go_longest_first_and_come_back_in_the_order_given(tmp_path):
    lib = tmp_path / "lib"
    lib.mkdir()
    clip = usd.read_animation(SOURCE)
    usd.write_asset(lib / "a_short.usda", clip.skeleton, clip.frames(0, 30))
    shutil.copy(SOURCE, lib / "b_long.usda")
    done = []
    result = batch([lib / "a_short.usda", lib / "b_long.usda"], ROBOT, tmp_path / "out", jobs=1,
                   progress=lambda d, n, c: done.append(c.frames))  # fmt: skip
    assert done == [151, 30]  # the longer file first
    assert [c.frames for c in result.clips] == [30, 151]  # the results in the order given


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_bad_target_or_config_is_the_same_error_with_workers(library, tmp_path, jobs):
    from retarget.errors import ConfigError, InputError

    bad = tmp_path / "bad.toml"
    bad.write_text("version = 2\n")
    with pytest.raises(ConfigError, match="version") as config_error:
        batch([library / "walk_a.usda", library / "nested"], ROBOT, tmp_path / "out", bad, jobs=jobs)
    not_usd = tmp_path / "target.usda"
    not_usd.write_text("not usd")
    with pytest.raises(InputError, match="target.usda") as target_error:
        batch([library / "walk_a.usda", library / "nested"], not_usd, tmp_path / "out", jobs=jobs)
    assert not (tmp_path / "out").exists()  # refused before anything was written
    reference = {}
    for name, path, cfg in (("config", ROBOT, bad), ("target", not_usd, None)):  # as one process finds them
        try:
            from retarget.batching import _read_inputs

            _read_inputs(str(path), None if cfg is None else str(cfg))
        except (ConfigError, InputError) as exc:
            reference[name] = str(exc)
    assert str(config_error.value) == reference["config"] and str(target_error.value) == reference["target"]


WARM_PROBE = """
import sys
from retarget import batching
from retarget.solver import kernels
batching.warm_up(sys.argv[1], None)
loaded = (len(kernels.solve_frames.overloads), len(kernels._rectify_pose.overloads))
kept = len(batching._CACHE["reuse"]._targets)
result = batching.retarget_clip(sys.argv[2], sys.argv[3], sys.argv[1], None)
after = (len(kernels.solve_frames.overloads), len(kernels._rectify_pose.overloads))
misses = sum(kernels.solve_frames.stats.cache_misses.values())
print(result.status, loaded, kept, after, misses)
"""


def test_a_worker_warms_up_with_what_its_clips_then_use(tmp_path):
    """warm_up reads the target and loads the compiled kernels for exactly the argument types a clip passes:
    the clip adds no overload (a type drift in the small solver it loads them with would)."""
    import os
    import subprocess
    import sys

    from retarget.pipeline import retarget

    retarget(SOURCE, ROBOT, frames=(0, 3))  # the solver in numba's cache (else there is nothing to load)
    argv = [sys.executable, "-c", WARM_PROBE, str(ROBOT), str(SOURCE), str(tmp_path / "walk.usdc")]
    proc = subprocess.run(argv, capture_output=True, text=True, env={**os.environ, "NUMBA_NUM_THREADS": "1"})
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split(None, 1)[1].strip() == "(1, 1) 1 (1, 1) 0", proc.stdout
    assert proc.stdout.startswith("ok")


def kernel_state() -> tuple[int, int, bool]:
    """In a worker: the solve kernel's overloads in memory, the loads from numba's cache that gave them, and
    whether the fork server it came from had loaded them before forking it."""
    import sys

    from retarget.solver import kernels

    preload = sys.modules.get("retarget.solver.preload")
    hits = sum(kernels.solve_frames.stats.cache_hits.values())
    return len(kernels.solve_frames.overloads), hits, preload is not None and preload.LOADED


def test_workers_start_with_the_kernels_the_fork_server_loaded(tmp_path):
    from retarget import batching
    from retarget.pipeline import retarget

    retarget(SOURCE, ROBOT, frames=(0, 3))  # the solver in numba's cache (else there is nothing to load)
    batching.stop_fork_server()  # a new server, which preloads the cached kernels
    with batching._pool(2, str(ROBOT), None) as pool:
        states = {pool.submit(kernel_state).result() for _ in range(4)}
    batching.stop_fork_server()
    assert states == {(1, 1, True)}  # loaded once, by the server, before it forked the workers


SPAN_LINE = re.compile(
    r"^timings: (batch|fork server|worker \d+)\s+(\d+\.\d+) -\s+(\d+\.\d+) s  (.+) \(cpu (\d+\.\d+) s\)$"
)


def _processes_with(marker: str) -> list[int]:
    """The pids of the processes whose environment holds ``marker`` (Linux ``/proc``; those this test's
    subprocess started, its fork server and workers inheriting it)."""
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/environ", "rb") as f:
                    if marker.encode() in f.read():
                        found.append(int(entry))
            except OSError:
                pass
    return found


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads /proc")
def test_batch_timings_show_each_process_and_no_process_is_left_running(tmp_path):
    """``batch --timings`` prints what the batch's process, the fork server and each worker did when (start-up,
    warm-up, clips) with their CPU, the critical path and the serial part; when the command ends, none of the
    processes it started runs on."""
    lib = tmp_path / "lib"
    lib.mkdir()
    for k in range(4):
        shutil.copy(SOURCE, lib / f"walk_{k}.usda")
    marker = f"RETARGET_TEST_MARK={uuid.uuid4().hex}"
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "CI": "1", marker.split("=")[0]: marker.split("=")[1]}
    argv = [sys.executable, "-m", "retarget_cli", "batch", str(lib), "--target", str(ROBOT), "--out-dir",
            str(tmp_path / "out"), "--jobs", "2", "-q", "--timings"]  # fmt: skip
    proc = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "timings:" not in proc.stdout
    spans = [m.groups() for m in map(SPAN_LINE.match, proc.stderr.splitlines()) if m]
    who = {s[0] for s in spans}
    assert who == {"batch", "fork server", "worker 1", "worker 2"}, proc.stderr
    assert all(float(start) <= float(end) for _, start, end, _, _ in spans), proc.stderr
    whats = {(p, what) for p, _, _, what, _ in spans}
    assert {("batch", "start-up"), ("worker 1", "warm-up: the target, the config")} <= whats, proc.stderr
    clips = {p: int(what.split()[0]) for p, _, _, what, _ in spans if re.fullmatch(r"\d+ clips?", what)}
    assert sum(clips.values()) == 4 and set(clips) <= {"worker 1", "worker 2"}, proc.stderr
    server = next(s for s in spans if s[0] == "fork server")
    first_clip = min(float(start) for p, start, _, what, _ in spans if re.fullmatch(r"\d+ clips?", what))
    assert float(server[2]) <= first_clip  # the workers fork once the server has preloaded
    assert re.search(r"^timings: critical path \d+\.\d+ s of cpu .*; serial \d+\.\d+ s of the", proc.stderr, re.M)
    assert re.search(r"^timings: cpu per process: batch \d+\.\d+ s, .*worker 2 \d+\.\d+ s$", proc.stderr, re.M)
    time.sleep(0.2)  # a process that was ending as the command returned has gone
    assert _processes_with(marker) == []


def test_batch_outputs_are_those_of_single_runs(tmp_path):
    """Each output of a two-worker batch is the animation a single ``retarget_file`` run writes for that clip
    (read back from both files: the same values)."""
    from retarget.pipeline import retarget_file

    lib = tmp_path / "lib"
    lib.mkdir()
    clip = usd.read_animation(SOURCE)
    usd.write_asset(lib / "short.usda", clip.skeleton, clip.frames(0, 40))
    shutil.copy(SOURCE, lib / "long.usda")
    result = batch([lib], ROBOT, tmp_path / "out", jobs=2, ext=".usda")
    assert result.counts()["ok"] == 2
    for name in ("short", "long"):
        single = tmp_path / f"single_{name}.usda"
        retarget_file(lib / f"{name}.usda", ROBOT, single)
        a, b = usd.read_animation(tmp_path / "out" / f"{name}.usda"), usd.read_animation(single)
        assert a.skeleton.names == b.skeleton.names and a.num_frames == b.num_frames
        for field in ("translations", "rotations", "scales", "time_codes"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), (name, field)


LEFT_RUNNING = """
import os, sys, time
from concurrent.futures import ProcessPoolExecutor
from retarget import batching
pool = ProcessPoolExecutor(max_workers=1, mp_context=batching._worker_context())
worker = pool.submit(os.getpid).result()  # a worker left running, the pool never shut down
started = time.perf_counter()
batching.stop_fork_server()
waited = time.perf_counter() - started
time.sleep(0.5)
try:
    os.kill(worker, 0)
    alive = not open(f"/proc/{worker}/stat").read().split(")")[1].split()[0] == "Z"
except ProcessLookupError:
    alive = False
print(f"{waited:.1f}", alive)
os._exit(0)
"""


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads /proc")
def test_ending_the_fork_server_does_not_wait_for_ever_on_a_worker_left_running():
    """A worker that outlives its pool (an interrupt during the pool's shutdown) holds the fork server open, which
    stop_fork_server would wait for as long as the worker waits for this process: it ends both instead."""
    proc = subprocess.run([sys.executable, "-c", LEFT_RUNNING], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "NUMBA_NUM_THREADS": "1"})  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    waited, alive = proc.stdout.split()
    assert alive == "False" and float(waited) < 60, proc.stdout
