"""``retarget batch SOURCES... --target T [-c CONFIG] --out-dir DIR [--jobs N] [--skip-existing]``."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import click

from ._common import INPUT, announce_compile, check_interrupted, is_terminal, layer_option, meters_per_unit_option


@click.command("batch")
@click.argument("sources", nargs=-1, required=True)
@click.option("-t", "--target", type=INPUT, required=True, help="Target USD file, or a robot (MJCF .xml, .urdf).")
@click.option("-c", "--config", type=INPUT, default=None, help="Config TOML (default: auto-map each source).")
@click.option(
    "-o",
    "--out-dir",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Folder for the outputs, one per clip, named after it.",
)
@click.option(
    "-j",
    "--jobs",
    type=click.IntRange(min=1),
    default=None,
    help=f"Worker processes (default: the number of cores, {os.cpu_count()}).",
)
@click.option("--skip-existing", is_flag=True, help="Leave clips whose output exists (resume a batch).")
@click.option("--force", is_flag=True, help="Overwrite outputs that exist (without it or --skip-existing: refused).")
@click.option(
    "--summary",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Per-clip figures as JSON, and the same as CSV beside it (default: OUT_DIR/summary.json).",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["usdc", "usda", "usd", "npz", "csv"]),
    default=None,
    help="Output format (default: usdc; npz for a robot target, whose outputs are joint trajectories: npz or csv).",
)
@click.option(
    "--scheduler",
    default=None,
    metavar="ADDRESS",
    help="Run on a Dask distributed cluster (tcp://host:8786) instead of local processes.",
)
@click.option("-q", "--quiet", is_flag=True, help="No progress bar and no table.")
@layer_option
@meters_per_unit_option
@click.option("--allow-partial", is_flag=True,
              help="Retarget clips whose automatic map misses an arm, a leg or the head.")  # fmt: skip
@click.option("--timings", is_flag=True,
              help="Print what each process (this one, the fork server, each worker) did when, its CPU seconds, "
                   "the critical path and the serial part of the wall to stderr.")  # fmt: skip
def command(sources, target, config, out_dir, jobs, skip_existing, force, summary, fmt, scheduler, quiet, layer,
            meters_per_unit, allow_partial, timings) -> None:  # fmt: skip
    """Retarget every clip in SOURCES (files, folders, globs of USD and BVH) onto TARGET.

    A clip that fails does not stop the others; the exit code is 1 at the end if any failed. An output that
    exists is refused before any work unless --skip-existing (keep it) or --force (replace it).
    """
    import time

    from retarget.timings import Span, process_started, span

    origin = process_started()
    spans = [Span("batch", "start-up", origin, time.time(), time.process_time())]
    with span("batch", "start the fork server", spans):
        from retarget.batching import batch, start_fork_server, stop_fork_server

        start_fork_server(jobs, scheduler)  # its imports overlap this process's
    from retarget.io import formats

    check_interrupted()  # the imports are done: a Ctrl-C they swallowed stops the batch before any work
    fmt = fmt or ("npz" if formats.is_a(target, robot=True) else "usdc")
    if not quiet:
        announce_compile()
    bar = None
    if not quiet and is_terminal():
        bar = click.progressbar(length=1, label="clips", file=sys.stderr, show_pos=True)

    def progress(done: int, total: int, clip) -> None:
        check_interrupted()
        if bar is None:
            return
        bar.length = total
        bar.update(done - bar.pos)

    summary = summary or out_dir / "summary.json"
    try:
        result = batch(sources, target, out_dir, config, jobs=jobs, skip_existing=skip_existing, force=force,
                       ext=f".{fmt}", progress=progress, scheduler=scheduler, summary=summary, layer=layer,
                       meters_per_unit=meters_per_unit, allow_partial=allow_partial)  # fmt: skip
    finally:
        stop_fork_server()
        if bar is not None:
            bar.render_finish()
    json_path, csv_path = summary, summary.with_suffix(".csv")
    counts = result.counts()
    if not quiet:
        click.echo(result.table())
    click.echo(f"{counts['ok']} retargeted, {counts['skipped']} skipped, {counts['failed']} failed in "
               f"{result.seconds:.1f} s; summary: {json_path}, {csv_path}")  # fmt: skip
    if timings:
        from retarget.timings import timeline_lines

        for line in timeline_lines([*spans, *result.spans], origin):
            click.echo(f"timings: {line}", err=True)
    if counts["failed"]:
        for line in result.failure_lines():
            click.echo(f"failed: {line}", err=True)
        sys.exit(1)
