"""``retarget view FILE [MORE ...] [--rrd OUT.rrd] [--axes]``."""

from __future__ import annotations

from pathlib import Path

import click

from ._common import INPUT


@click.command("view")
@click.argument("files", nargs=-1, required=True, type=INPUT)
@click.option("--rrd", "rrd", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the recording to this .rrd file instead of opening the viewer.")  # fmt: skip
@click.option("--axes", is_flag=True, help="Draw every joint's local x, y, z axes.")
@click.option("--force", is_flag=True, help="Overwrite the --rrd file if it exists.")
def command(files: tuple[Path, ...], rrd: Path | None, axes: bool, force: bool) -> None:
    """Show the skeletal animations in FILES (USD or BVH; a robot model, MJCF or URDF, in its reference pose)
    side by side in rerun, with their own skinned meshes or a capsule preview; without --rrd, the rerun viewer
    opens (analytics off, bound to 127.0.0.1)."""
    from retarget.outputs import OutputSet
    from retarget.viz.record import record_files

    with OutputSet(files, force=force) as outputs:
        outputs.add(rrd, (".rrd",))
        staged = None if rrd is None else outputs.staged(rrd)
        out = record_files(files, rrd_path=staged, spawn=rrd is None, show_axes=axes) and rrd
    if out is not None:
        click.echo(f"wrote {out}")
