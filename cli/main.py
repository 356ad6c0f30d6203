"""The ``retarget`` command: a click group whose subcommands live in their own modules, imported on use.

Each command module defines one click command named like the module; heavy libraries (pxr, numba, rerun)
are imported inside the commands, so ``retarget --help`` answers at once.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
import warnings

import click

COMMANDS = {
    "demo": ("retarget_cli.demo", "Run the bundled sample end to end: USD, rerun recording, report."),
    "inspect": ("retarget_cli.inspect", "Show the skeletons, joints, frames, units and meshes of a USD or BVH file."),
    "convert": ("retarget_cli.convert", "Convert a BVH clip to UsdSkel."),
    "map": ("retarget_cli.map", "Auto-map source joints onto a target and write a starting config."),
    "run": ("retarget_cli.run", "Retarget one clip onto a target skeleton."),
    "batch": ("retarget_cli.batch", "Retarget many clips onto one target, in parallel."),
    "view": ("retarget_cli.view", "Show USD skeletal animations in rerun."),
}


ARGS_KEY = "retarget.args"
"""Where the group keeps the command line it was given (``ctx.meta``), for the internal-error line."""


class LazyGroup(click.Group):
    """A group that imports a command's module only when that command runs (or its help is shown)."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return [name for name, (module, _) in COMMANDS.items() if importlib.util.find_spec(module)]

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in COMMANDS or not importlib.util.find_spec(COMMANDS[name][0]):
            return None
        return importlib.import_module(COMMANDS[name][0]).command

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        ctx.meta[ARGS_KEY] = list(args)
        try:
            return super().parse_args(ctx, args)
        except click.UsageError as exc:
            exc.exit_code = EXIT_BAD_INPUT
            raise

    def invoke(self, ctx: click.Context):
        from retarget import outputs
        from retarget.errors import RetargetError

        from ._common import STOPS, check_interrupted

        if check_interrupted not in outputs.BEFORE_COMMIT:
            outputs.BEFORE_COMMIT.append(check_interrupted)  # no output is renamed into place after a stop
        args = [a for a in ctx.meta.get(ARGS_KEY, []) if a != "--debug"]
        try:
            check_interrupted()  # a Ctrl-C while the command's module was imported, swallowed there
            value = super().invoke(ctx)
            check_interrupted()  # a stop a library swallowed, in a command that wrote nothing
            return value
        except KeyboardInterrupt:
            raise
        except BaseException:
            if STOPS:  # whatever failed after a stop failed because of it (numba: an ImportError; a viewer gone)
                check_interrupted()
            try:
                raise
            except RetargetError as exc:
                raise click.ClickException(_one_line(str(exc))) from None
            except click.UsageError as exc:  # a malformed command line is bad input too
                exc.exit_code = EXIT_BAD_INPUT
                raise
            except (click.exceptions.ClickException, click.exceptions.Exit, click.exceptions.Abort):
                raise
            except BrokenPipeError:
                raise
            except OSError as exc:
                where = f"{exc.filename}: " if exc.filename else ""
                raise click.ClickException(_one_line(f"{where}{exc.strerror or exc}")) from None
            except Exception as exc:
                report_internal_error(exc, args)
                raise click.exceptions.Exit(EXIT_INTERNAL) from None

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, COMMANDS[name][1]) for name in self.list_commands(ctx)]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


DEBUG_VARIABLE = "RETARGET_DEBUG"
"""Set to 1 (like ``retarget --debug``) to see the full traceback of an internal error."""
EXIT_BAD_INPUT, EXIT_INTERNAL = 1, 70
"""Exit codes: a mistake in the input or on the command line; a bug (``EX_SOFTWARE``). A Ctrl-C ends the process
by SIGINT (:func:`_exit_interrupted`); SIGTERM and SIGHUP exit 128 + the signal's number, after removing the
partial files of the interrupted write."""


class InternalError(Exception):
    """An exception the code did not expect (a bug), raised from ``exc`` while running ``args``."""

    def __init__(self, exc: BaseException, args: list[str]) -> None:
        super().__init__(str(exc))
        self.exc = exc
        self.args_given = args

    def line(self) -> str:
        """One line: the command, the inputs it was given, what failed and where, and how to see more."""
        command = self.args_given[0] if self.args_given else "(no command)"
        inputs = [a for a in self.args_given[1:] if not a.startswith("-") and os.path.lexists(a)]
        on = f" on {', '.join(inputs)}" if inputs else ""
        what = f"{type(self.exc).__name__}: {_one_line(str(self.exc)) or '(no message)'}"
        return (f"retarget {command}: internal error{on}: {what}{_where(self.exc)}. This is a bug; run "
                f"`retarget --debug {command} ...` or set {DEBUG_VARIABLE}=1 to see the traceback")  # fmt: skip


def report_internal_error(exc: BaseException, args: list[str]) -> None:
    """Print the one line of an internal error on stderr (after the traceback, with ``--debug``)."""
    if _debug():
        import traceback

        traceback.print_exception(exc)
    click.echo(InternalError(exc, args).line(), err=True)


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _where(exc: BaseException) -> str:
    """`` (in FILE:LINE, FUNCTION)``: the innermost frame of this project's code in the traceback."""
    import traceback

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    ours = tuple(os.path.join(root, package) + os.sep for package in ("retarget", "cli"))
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if os.path.abspath(f.filename).startswith(ours)]
    if not frames:
        return ""
    f = frames[-1]
    return f" (in {os.path.relpath(f.filename, root)}:{f.lineno}, {f.name})"


def _debug() -> bool:
    return os.environ.get(DEBUG_VARIABLE, "").strip().lower() not in ("", "0", "false", "no")


def _set_debug(ctx: click.Context, param: click.Parameter, value: bool) -> bool:
    if value:
        os.environ[DEBUG_VARIABLE] = "1"
    return value


def _handle_termination() -> None:
    """Ctrl-C, SIGTERM and SIGHUP are recorded and unwind the stack (:func:`retarget_cli._common.on_stop_signal`),
    so every partial file is removed before exit; those that came while the command imported
    (:data:`retarget_cli.EARLY_SIGNALS`) are raised by the group's first check. A signal this process was
    started with ignored stays ignored."""
    import signal

    from . import EARLY_SIGNALS, _record_early_signal, replace_stop_handlers
    from ._common import STOPS, on_stop_signal

    replace_stop_handlers(on_stop_signal, (signal.default_int_handler, signal.SIG_DFL, None, _record_early_signal))
    STOPS.extend(EARLY_SIGNALS)


def _exit_interrupted() -> None:
    """Print ``Interrupted.`` and end the process by SIGINT after a Ctrl-C, everything partial already removed.

    Python ends a process whose KeyboardInterrupt was not handled by SIGINT once it has finalised, and a shell
    shows that as status 130; a shell loop around the command (``for f in *.bvh; do retarget run ...``) stops
    only when its command ended so, not when it exited 130. It did so anyway, at random: a Ctrl-C raised inside
    code a library runs through Python's C API (pxr's imports) marks the interrupt unhandled whatever catches it
    later. So the KeyboardInterrupt goes on out of :func:`main`, its traceback silenced."""
    click.echo("Interrupted.", err=True)
    sys.excepthook = lambda *args: None
    raise KeyboardInterrupt from None


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="retarget")
@click.option("--debug", is_flag=True, expose_value=False, is_eager=True, callback=_set_debug,
              help=f"Show the full traceback of an internal error (or set {DEBUG_VARIABLE}=1).")  # fmt: skip
def cli() -> None:
    """Move skeletal animation from one skeleton to another: UsdSkel and BVH in, DMIK-solved USD out."""


def main() -> None:
    """Console entry point: user mistakes print one line and exit 1, never a traceback; a bug prints one line
    and exits 70 (``--debug`` or ``RETARGET_DEBUG=1``: the traceback too); Ctrl-C prints one line and ends it
    by SIGINT (status 130 in a shell). Warnings are printed at the end of a command that did its work (exit 0,
    or a batch's exit 1 when some clips failed: the others' warnings still count), never after a refusal."""
    import logging

    logging.getLogger("trimesh").setLevel(logging.ERROR)
    if not (_debug() or "--debug" in sys.argv[1:2]):  # rerun logging a failed file sink: not one line
        os.environ.setdefault("RUST_LOG", "off")
    warnings.formatwarning = lambda message, category, *args, **kw: f"warning: {message}\n"
    held: list[str] = []
    if not _debug():  # warnings are shown once the command succeeded: a refusal stays one line
        warnings.showwarning = lambda message, *args, **kw: held.append(f"warning: {message}")
    _handle_termination()
    from ._common import stopped

    try:
        try:
            code, done = cli.main(prog_name="retarget", standalone_mode=False), False
        except SystemExit as exc:  # a command that did its work and exits non-zero (batch: some clips failed)
            code, done = exc.code, True
        for line in dict.fromkeys(held) if code in (0, None) or done else ():
            click.echo(line, err=True)
    except BaseException as exc:
        stopped()  # the outcome is decided: a signal from now on is only recorded, never a traceback
        _end(exc)
    stopped()
    sys.exit(code if isinstance(code, int) else 0)


def _end(exc: BaseException) -> None:
    """End the process after ``exc`` ended the command: one line, and its exit status."""
    from ._common import Terminated

    if isinstance(exc, click.exceptions.Abort):  # click's form of a KeyboardInterrupt
        exc = exc.__cause__ or exc.__context__ or KeyboardInterrupt()
    if isinstance(exc, Terminated):
        click.echo("Terminated.", err=True)
        sys.exit(128 + exc.signum)
    if isinstance(exc, KeyboardInterrupt):
        _exit_interrupted()
    if isinstance(exc, click.ClickException):
        exc.show()
        sys.exit(exc.exit_code)
    if isinstance(exc, BrokenPipeError):
        # the reader went away (``| head``): stop quietly, without Python's flush error at exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(0)
    if isinstance(exc, SystemExit):
        raise exc
    if isinstance(exc, Exception):
        report_internal_error(exc, sys.argv[1:])
        sys.exit(EXIT_INTERNAL)
    raise exc
