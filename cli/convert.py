"""``retarget convert IN.bvh OUT.usd[a|c|z]``."""

from __future__ import annotations

from pathlib import Path

import click

from ._common import INPUT


@click.command("convert")
@click.argument("source", type=INPUT)
@click.argument("out", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--meters-per-unit", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Metres per BVH unit (default: guessed from the skeleton's height).")  # fmt: skip
@click.option("--force", is_flag=True, help="Overwrite OUT if it exists.")
def command(source: Path, out: Path, meters_per_unit: float | None, force: bool) -> None:
    """Convert a clip SOURCE (a BVH, or any file retarget reads) to a UsdSkel file OUT (format from its
    extension), metres, Y-up."""
    from retarget.errors import InputError
    from retarget.io import formats, load, save
    from retarget.outputs import OutputSet

    with OutputSet((source,), force=force) as outputs:
        outputs.add(out, formats.extensions(writes=True, robot=False))  # checked before the clip is read
        anim = load(source, meters_per_unit=meters_per_unit).animation
        if anim is None:
            raise InputError(source, "has no animation to convert")
        save(anim, out, inputs=(source,), outputs=outputs)
    click.echo(f"wrote {out}: {anim.skeleton.num_joints} joints, {anim.num_frames} frames at "
               f"{anim.time_codes_per_second:g} fps, {anim.skeleton.height():.2f} m tall")  # fmt: skip
