"""Render the README picture: a retarget of the bundled walk onto the bundled character, in the rerun viewer.

    .venv/bin/python benchmarks/screenshot.py [--out docs/images/retarget.png] [--frame 52] [--files]

Needs ``xvfb-run`` and a Vulkan software rasterizer (Debian: ``apt-get install xvfb mesa-vulkan-drivers
xauth``). The steps:

1. retarget ``sample_data/source_walk.usda`` onto ``sample_data/target_character.usda`` with
   :func:`retarget.pipeline.retarget` and record it with :func:`retarget.viz.record.record_result`
   (``--files``, or a pipeline that fails, records the two files side by side with ``record_files``
   instead); the sample files are made with :mod:`retarget.samples` when ``sample_data/`` lacks them;
2. start the viewer on that recording under Xvfb::

       CI=1 RUST_LOG=error xvfb-run -a -s "-screen 0 2560x1600x24" \\
           rerun --bind 127.0.0.1 --port PORT --window-size 1200x700 retarget.rrd

   (``CI`` turns the viewer's analytics off, ``RUST_LOG=error`` keeps its "software rasterizer" and "Docker"
   warning toasts out of the picture, ``--bind`` keeps it off the network);
3. pause the viewer on ``--frame`` through its gRPC control API, so the picture does not depend on how far
   playback got, let it render, and save the screenshot.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "sample_data"
SOURCE, TARGET = "source_walk.usda", "target_character.usda"
WINDOW = "1200x700"
SCREEN = "2560x1600"


def sample_files(tmp: Path) -> tuple[Path, Path]:
    if (SAMPLES / SOURCE).exists() and (SAMPLES / TARGET).exists():
        return SAMPLES / SOURCE, SAMPLES / TARGET
    from retarget.samples import make_samples

    make_samples(tmp)
    return tmp / SOURCE, tmp / TARGET


def record(source: Path, target: Path, rrd: Path, files_only: bool) -> str:
    """Write the recording; returns what it shows."""
    from retarget.viz.record import record_files, record_result

    if not files_only:
        try:
            from retarget.io import load
            from retarget.pipeline import retarget

            result = retarget(source, target)
            record_result(result, rrd, target_meshes=load(target).meshes)
            return f"retarget {source.name} -> {target.name}"
        except Exception as exc:  # noqa: BLE001 - the picture of the files is the documented fallback
            print(f"the pipeline failed ({type(exc).__name__}: {exc}); showing the two files instead", file=sys.stderr)
    record_files([source, target], rrd)
    return f"{source.name} and {target.name} side by side"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def screenshot(rrd: Path, out: Path, frame: int, timeout: float = 120.0) -> None:
    from rerun.experimental import ViewerClient

    from retarget.viz.viewer import rerun_executable, viewer_env

    port = free_port()
    # the pointer starts at the screen's centre: a screen twice the window's size keeps it (and its hover
    # tooltip) off the window
    command = ["xvfb-run", "-a", "-s", f"-screen 0 {SCREEN}x24", rerun_executable(), "--bind", "127.0.0.1",
               "--port", str(port), "--window-size", WINDOW, str(rrd)]  # fmt: skip
    env = {**viewer_env(), "RUST_LOG": "error"}
    # its own session, so the viewer and Xvfb under xvfb-run end together with it
    viewer = subprocess.Popen(
        command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
    )
    try:
        client = _connect(ViewerClient, port, viewer, timeout)
        deadline = time.monotonic() + timeout
        while True:
            state = client.get_state()
            if state.recordings and not state.loading:
                break
            if time.monotonic() > deadline:
                raise RuntimeError("the viewer did not load the recording")
            time.sleep(0.2)
        client.set_time("frame", sequence=frame, play_state="paused")
        time.sleep(3.0)  # a few frames of the software rasterizer
        out.parent.mkdir(parents=True, exist_ok=True)
        client.save_screenshot(str(out))
        deadline = time.monotonic() + 30.0
        while not out.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        if not out.exists():
            raise RuntimeError("the viewer wrote no screenshot")
    finally:
        if viewer.poll() is None:
            os.killpg(viewer.pid, signal.SIGTERM)
        try:
            viewer.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(viewer.pid, signal.SIGKILL)
            viewer.wait()


def _connect(client_class, port: int, viewer: subprocess.Popen, timeout: float):
    deadline = time.monotonic() + timeout
    while True:
        if viewer.poll() is not None:
            raise RuntimeError(f"the viewer exited: {viewer.stderr.read().decode(errors='replace')[-2000:]}")
        try:
            client = client_class(f"rerun+http://127.0.0.1:{port}/proxy")
            client.get_state()
            return client
        except Exception:  # noqa: BLE001 - not listening yet
            if time.monotonic() > deadline:
                raise
            time.sleep(0.3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "images" / "retarget.png")
    parser.add_argument("--frame", type=int, default=100, help="frame shown (default: 100, crouching for the jump)")
    parser.add_argument("--files", action="store_true", help="show the two sample files, not a retarget")
    parser.add_argument("--keep-rrd", type=Path, default=None, help="also keep the recording here")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        source, target = sample_files(tmp)
        rrd = tmp / "retarget.rrd"
        what = record(source, target, rrd, args.files)
        screenshot(rrd, args.out, args.frame)
        if args.keep_rrd is not None:
            os.replace(rrd, args.keep_rrd)
    print(f"wrote {args.out}: {what}, frame {args.frame}")


if __name__ == "__main__":
    main()
