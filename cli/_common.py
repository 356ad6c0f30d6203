"""Helpers shared by the commands: reading any supported input, printing JSON."""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import click

INPUT = click.Path(path_type=Path)
"""An input file; its existence and format are checked by the library, so a bad one exits 1 with one line."""


STOPS: list[int] = []
"""The stopping signals this process took (SIGINT for Ctrl-C, SIGTERM, SIGHUP), in order (:func:`on_stop_signal`):
some libraries swallow the KeyboardInterrupt a Ctrl-C raises (trimesh's optional imports catch BaseException;
numba turns one inside its import into an ImportError; pxr's module loader prints it as a warning and goes
on), so the commands check this record too (:func:`check_interrupted`)."""

_STOPPING: list[int] = []
"""Not empty once the stop was raised (or the command has ended): later signals are only recorded."""


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP arrived: unwinds like Ctrl-C (partial files are removed on the way out)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _stop(signum: int) -> KeyboardInterrupt:
    """The exception a stopping signal unwinds the command with; later signals only add to :data:`STOPS`."""
    import signal

    _STOPPING.append(signum)
    sys.unraisablehook = _quiet  # what objects half made by the unwinding say when collected: not the user's
    return KeyboardInterrupt() if signum == signal.SIGINT else Terminated(signum)


def _quiet(unraisable) -> None:
    pass


def on_stop_signal(signum, frame) -> None:
    """Handler of SIGINT, SIGTERM and SIGHUP: record the signal; raise the first one (KeyboardInterrupt for
    Ctrl-C, :class:`Terminated` for the others) as Python's own Ctrl-C handler does, except inside pxr's Python
    code (its imports), whose module loader catches it and prints it, traceback and all, as a warning: there it
    is only recorded, to be raised at the next :func:`check_interrupted`. Once the stop is raised, a second
    Ctrl-C (or a SIGTERM after it) is only recorded: raised, it cut short the removal of the partial files."""
    STOPS.append(signum)
    if not _STOPPING and not _inside_pxr(frame):
        raise _stop(STOPS[0])


def stopped() -> None:
    """The command has ended (its outcome is decided): from now on the stopping signals are ignored, so that a
    late one neither prints a traceback while Python shuts down nor, once Python has put back the default
    handlers for its finalisation, kills the process that was exiting with its own status."""
    import signal

    from . import replace_stop_handlers

    _STOPPING.append(0)
    replace_stop_handlers(signal.SIG_IGN, (on_stop_signal,))


_PXR_FOLDER = f"{os.sep}pxr{os.sep}"


def _inside_pxr(frame) -> bool:
    while frame is not None:
        if _PXR_FOLDER in frame.f_code.co_filename:
            return True
        frame = frame.f_back
    return False


def check_interrupted() -> None:
    """Raise the stop (KeyboardInterrupt or :class:`Terminated`) of the first stopping signal that came, when
    one did that a library swallowed: the command stops here instead of running to its end."""
    if STOPS:
        raise _stop(STOPS[0])


def echo_json(obj) -> None:
    from retarget.outputs import json_default

    click.echo(json.dumps(obj, indent=2, default=json_default))


def is_terminal() -> bool:
    return sys.stderr.isatty()


class FrameRange(click.ParamType):
    """``START:STOP`` (either may be empty), Python slice semantics over frame indices."""

    name = "START:STOP"

    def convert(self, value, param, ctx):
        if isinstance(value, tuple):
            return value
        parts = str(value).split(":")
        if len(parts) != 2:
            self.fail(f"{value!r} is not START:STOP (e.g. 0:100, 50:, :-10)", param, ctx)
        try:
            return tuple(int(p) if p.strip() else None for p in parts)
        except ValueError:
            self.fail(f"{value!r}: START and STOP must be whole numbers", param, ctx)


FRAMES = FrameRange()


def meters_per_unit_option(fn):
    """``--meters-per-unit``: the unit of a BVH input (default: guessed from the skeleton's height)."""
    return click.option("--meters-per-unit", type=click.FloatRange(min=0, min_open=True), default=None,
                        help="Metres per unit of a BVH source (default: guessed from the skeleton's height, "
                             "shown as guessed by `inspect`). USD files carry their own.")(fn)  # fmt: skip


def layer_option(fn):
    """``--layer [sublayer|reference]``: write only the animation as a layer over the target."""
    return click.option("--layer", type=click.Choice(["sublayer", "reference"]), is_flag=False,
                        flag_value="sublayer", default=None,
                        help="Write only the animation, as a layer over TARGET (a `sublayer`, the default, "
                             "or a `reference` to its root prim) named by its path relative to the output, "
                             "instead of a flattened copy of the target.")(fn)  # fmt: skip


def progress_printer(label: str, show: bool = True):
    """A ``progress(done, total)`` callback: a bar on a terminal (when ``show``), nothing in a pipe; either way
    it stops the work when a Ctrl-C came that a library swallowed (:func:`check_interrupted`), so that the
    command's partial files are removed instead of finished."""
    state = {}
    bar_shown = show and is_terminal()

    def update(done: int, total: int) -> None:
        check_interrupted()
        if not bar_shown:
            return
        bar = state.get("bar")
        if bar is None:
            bar = state["bar"] = click.progressbar(length=total, label=label, file=sys.stderr, show_eta=True)
            bar.__enter__()
        bar.update(done - bar.pos)
        if done >= total:
            bar.__exit__(None, None, None)

    return update


def summary_lines(report: dict) -> list[str]:
    """The closing summary of a retarget, from its report."""
    pe, pct, oe = report["position_error_mm"], report["position_error_pct_height"], report["orientation_error_deg"]
    return [
        f"{report['frames']} frames in {report['seconds']:.2f} s ({report['frames_per_second']:.0f} frames/s solving)",
        f"effector error  mean {pe['mean']:.1f} mm, max {pe['max']:.1f} mm "
        f"({pct['mean']:.2f}% / {pct['max']:.2f}% of the target's {report['target_height_m']:.2f} m height)",
        f"orientation     mean {oe['mean']:.2f} deg, max {oe['max']:.2f} deg",
        f"joint limits    max violation {report['constraint_violation_deg']['max']:.3f} deg",
        _limits_line(report.get("limits")),
        *_feet_lines(report.get("feet") or []),
    ] + (
        [f"(first run: the solver was compiled in {report['warm_up_seconds']:.0f} s; numba caches it for next time)"]
        if report.get("warm_up_seconds", 0) > 5
        else []
    )


def _feet_lines(feet: list[dict]) -> list[str]:
    """One line per foot effector: contact frames, slide, float, penetration and the error relative to the hips
    joint and to the hip joints' midpoint, the first four beside the source's own figure (in parentheses)."""
    out = []
    for i, f in enumerate(feet):
        head = "feet" if i == 0 else ""
        out.append(
            f"{head:<16s}{f['name']}: {f['contact_frames']} contact frames, slide {f['slide_leg_per_s']:.3f} leg/s "
            f"({f['source_slide_leg_per_s']:.3f}), float {f['float_mm']:.1f} mm = {100 * f['float_leg']:.2f}% leg "
            f"({f['source_float_mm']:.1f} mm), sink {f['penetration_mm']:.1f} mm = {100 * f['penetration_leg']:.2f}% "
            f"({f['source_penetration_mm']:.1f} mm), from hips {f['hips_relative_error_mm']:.0f} mm = "
            f"{100 * f['hips_relative_error_leg']:.1f}% leg"
            + (
                f", from the hip joints {f['hip_joints_relative_error_mm']:.0f} mm = "
                f"{100 * f['hip_joints_relative_error_leg']:.1f}%"
                if f.get("hip_joints_relative_error_leg") is not None
                else ""
            )
        )
    if feet:
        out.append("                (in parentheses: the source's own figures over the same contact frames)")
    return out


def _limits_line(moved: dict | None) -> str:
    if not moved or not moved["frames_percent"]:
        return "                limits moved no frame"
    return (f"                limits moved {moved['frames_percent']:.1f}% of frames, mean {moved['mean_deg']:.1f} deg, "
            f"max {moved['max_deg']:.1f} deg at {moved['max_joint']}")  # fmt: skip


def announce_compile() -> None:
    """Say on stderr, before the wait, that this run compiles the solver (the first run after an install)."""
    from retarget.solver.compile_cache import compile_notice

    notice = compile_notice()
    if notice:
        click.echo(notice, err=True)
        from retarget.solver.precompile import start_helper

        start_helper()  # it compiles while the command reads its inputs


def timings_option(fn):
    """``--timings``: print the seconds spent per phase to stderr when the command ends."""
    return click.option("--timings", is_flag=True,
                        help="Print the wall seconds spent per phase (start-up and imports, read, setup, "
                             "compiled-code load, goals, solve, post-solve, report, write) to stderr.")(fn)  # fmt: skip


@contextmanager
def timed_phases(enabled: bool) -> Iterator[None]:
    """Record the phases of the block (:mod:`retarget.timings`) and, when ``enabled``, print them to stderr at
    its end (wall and CPU seconds), Python's start-up first, then a total over the process's whole life so far.
    Nothing when not."""
    if not enabled:
        yield
        return
    import time

    from retarget.timings import Timings, process_age

    age, cpu = process_age(), time.process_time()  # this process's CPU so far: its start-up's
    timings = Timings(started=time.perf_counter() - age, cpu_started=0.0)
    timings.add("start-up", age, cpu)
    with timings.activate():
        yield
    for line in timings.lines():
        click.echo(f"timings: {line}", err=True)
