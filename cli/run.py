"""``retarget run SOURCE TARGET -o OUT.usd [-c CONFIG.toml] [--rrd OUT.rrd] [--report OUT.json] [--frames A:B]``."""

from __future__ import annotations

from pathlib import Path

import click

from ._common import (
    FRAMES,
    INPUT,
    announce_compile,
    check_interrupted,
    layer_option,
    meters_per_unit_option,
    progress_printer,
    summary_lines,
    timed_phases,
    timings_option,
)


@click.command("run")
@click.argument("source", type=INPUT)
@click.argument("target", type=INPUT)
@click.option(
    "-o",
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="Output USD (.usda, .usdc, .usd or .usdz): the target asset with the retargeted animation; for a robot "
    "target (.xml MJCF, .urdf), its joint trajectory (.npz or .csv, MuJoCo qpos per frame).",
)
@click.option(
    "-c",
    "--config",
    type=INPUT,
    default=None,
    help="Config TOML (default: auto-map the joints and use the humanoid joint limits).",
)
@click.option(
    "--rrd",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Also write a rerun recording of source, target, goals and errors.",
)
@click.option(
    "--report",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Also write the quality and speed figures as JSON.",
)
@click.option("--frames", type=FRAMES, default=None, help="Frames to retarget, as START:STOP (Python slice).")
@click.option("--start-at-zero", is_flag=True, help="Move the output's time codes so that its first frame is 0.")
@click.option("--fps", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Resample the output to this many frames per second (default: the source's).")  # fmt: skip
@layer_option
@meters_per_unit_option
@click.option("--source-skeleton", default=None, help="Source Skeleton prim path, when the file has several.")
@click.option("--target-skeleton", default=None, help="Target Skeleton prim path, when the file has several.")
@click.option(
    "--reference-frame",
    type=int,
    default=None,
    help="Source frame to use as its standing reference pose (default: the config's, else automatic).",
)
@click.option("--allow-partial", is_flag=True, help="Go on when the automatic map misses an arm, a leg or the head.")
@click.option("--force", is_flag=True, help="Overwrite OUT (and the --rrd/--report files) if they exist.")
@click.option("--axes", is_flag=True, help="Show joint axes in the --rrd recording.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar and no summary.")
@timings_option
def command(
    source, target, out, config, rrd, report, frames, start_at_zero, fps, layer, meters_per_unit, source_skeleton,
    target_skeleton, reference_frame, allow_partial, force, axes, quiet, timings,
) -> None:  # fmt: skip
    """Retarget the clip in SOURCE (USD or BVH) onto the skeleton in TARGET (USD, or a robot: MJCF or URDF) and
    write OUT.

    OUT, --rrd and --report are written together or not at all; an existing one is refused unless --force."""
    with timed_phases(timings):
        _run(source, target, out, config, rrd, report, frames, start_at_zero, fps, layer, meters_per_unit,
             source_skeleton, target_skeleton, reference_frame, allow_partial, force, axes, quiet)  # fmt: skip


def _run(
    source, target, out, config, rrd, report, frames, start_at_zero, fps, layer, meters_per_unit, source_skeleton,
    target_skeleton, reference_frame, allow_partial, force, axes, quiet,
) -> None:  # fmt: skip
    from retarget.timings import phase

    with phase("imports"):
        from retarget.io.usd import kept_layers
        from retarget.pipeline import retarget_file

    check_interrupted()  # a Ctrl-C the imports swallowed stops the run before any work
    with kept_layers():  # each USD file read once: the target is read to check, retarget, write and validate
        progress = progress_printer("retargeting", show=not quiet)
        announce_compile()
        result = retarget_file(
            source, target, out, config=config, frames=frames, progress=progress, rrd=rrd, report=report, force=force,
            show_axes=axes, source_skeleton=source_skeleton, target_skeleton=target_skeleton,
            reference_frame=reference_frame, allow_partial=allow_partial,
            layer=layer, fps=fps, start_at_zero=start_at_zero, meters_per_unit=meters_per_unit,
        )  # fmt: skip
        from retarget.io.usd import USD_EXTENSIONS, validation_lines

        if out.suffix.lower() in USD_EXTENSIONS:  # a robot's trajectory (.npz, .csv) is not USD
            with phase("write"):
                lines = validation_lines(out, target)
            for line in lines:
                click.echo(f"warning: {line}", err=True)
        if not quiet:
            ref = result.report["reference"]
            click.echo(f"reference pose: source {ref['source']}, target {ref['target']}")
            for line in summary_lines(result.report):
                click.echo(line)
            robot = result.report.get("robot")
            if robot is not None:
                fastest = (f"fastest joint {robot['fastest_joint']} at {robot['max_joint_speed_rad_s']:.1f} rad/s"
                           if robot["fastest_joint"] is not None else "one frame: no joint speeds")  # fmt: skip
                click.echo(f"robot           qpos of {robot['nq']}, {fastest}, {robot['self_collision_frames']} "
                           f"self-collision frames")  # fmt: skip
            click.echo(f"wrote {out}" + "".join(f", {p}" for p in (rrd, report) if p is not None))
