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
    "demo": ("cli.demo", "Run the bundled sample end to end: USD, rerun recording, report."),
    "inspect": ("cli.inspect", "Show the skeletons, joints, frames, units and meshes of a USD or BVH file."),
    "convert": ("cli.convert", "Convert a BVH clip to UsdSkel."),
    "map": ("cli.map", "Auto-map source joints onto a target and write a starting config."),
    "run": ("cli.run", "Retarget one clip onto a target skeleton."),
    "batch": ("cli.batch", "Retarget many clips onto one target, in parallel."),
    "view": ("cli.view", "Show USD skeletal animations in rerun."),
}


class LazyGroup(click.Group):
    """A group that imports a command's module only when that command runs (or its help is shown)."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return [name for name, (module, _) in COMMANDS.items() if importlib.util.find_spec(module)]

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in COMMANDS or not importlib.util.find_spec(COMMANDS[name][0]):
            return None
        return importlib.import_module(COMMANDS[name][0]).command

    def invoke(self, ctx: click.Context):
        from retarget.errors import RetargetError

        try:
            return super().invoke(ctx)
        except RetargetError as exc:
            raise click.ClickException(str(exc)) from None
        except BrokenPipeError:
            raise
        except OSError as exc:
            where = f"{exc.filename}: " if exc.filename else ""
            raise click.ClickException(f"{where}{exc.strerror or exc}") from None

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, COMMANDS[name][1]) for name in self.list_commands(ctx)]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="retarget")
def cli() -> None:
    """Move skeletal animation from one skeleton to another: UsdSkel and BVH in, DMIK-solved USD out."""


def main() -> None:
    """Console entry point: user mistakes print one line and exit 1, never a traceback; Ctrl-C exits 130."""
    import logging

    logging.getLogger("trimesh").setLevel(logging.ERROR)
    warnings.formatwarning = lambda message, category, *args, **kw: f"warning: {message}\n"
    try:
        cli.main(prog_name="retarget", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("Interrupted.", err=True)
        sys.exit(130)
    except click.ClickException as exc:
        exc.show()
        sys.exit(exc.exit_code)
    except KeyboardInterrupt:
        click.echo("Interrupted.", err=True)
        sys.exit(130)
    except BrokenPipeError:
        # the reader went away (``| head``): stop quietly, without Python's flush error at exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(0)
