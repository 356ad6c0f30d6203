"""``retarget demo [--out DIR]``: the bundled sample, end to end."""

from __future__ import annotations

from pathlib import Path

import click

from ._common import announce_compile, progress_printer, summary_lines, timed_phases, timings_option


@click.command("demo")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=Path("retarget-demo"),
              show_default=True, help="Folder for the results (created if needed).")  # fmt: skip
@click.option("--no-rrd", is_flag=True, help="Skip the rerun recordings.")
@click.option("--force", is_flag=True, help="Overwrite the results of an earlier demo in the folder.")
@timings_option
def command(out_dir: Path, no_rrd: bool, force: bool, timings: bool) -> None:
    """Retarget the bundled walk onto the bundled character and robot: USD, rerun recording and report each.

    The six files are written together or not at all; existing ones are refused unless --force."""
    with timed_phases(timings):
        _demo(out_dir, no_rrd, force)


def _demo(out_dir: Path, no_rrd: bool, force: bool) -> None:
    from retarget.timings import phase

    with phase("imports"):
        from retarget.outputs import OutputSet
        from retarget.pipeline import retarget_file
        from retarget.samples import sample_paths

    samples = sample_paths()
    announce_compile()
    created = not out_dir.exists()
    out_dir.mkdir(parents=True, exist_ok=True)
    names = ("character", "robot")
    files = {n: [out_dir / f"walk_on_{n}.usda", None if no_rrd else out_dir / f"walk_on_{n}.rrd",
                 out_dir / f"walk_on_{n}.report.json"] for n in names}  # fmt: skip
    outputs = OutputSet(tuple(samples.values()), force=force)
    try:
        with outputs:
            for n in names:  # every output checked before any work
                usd_out, rrd, report = files[n]
                outputs.add(usd_out), outputs.add(rrd), outputs.add(report)
            summaries = {}
            for n in names:
                target = samples[f"target_{n}"]
                click.echo(f"\n{samples['source_walk'].name} -> {target.name}")
                usd_out, rrd, report = files[n]
                result = retarget_file(samples["source_walk"], target, usd_out, rrd=rrd, report=report,
                                       outputs=outputs, progress=progress_printer(n))  # fmt: skip
                summaries[n] = summary_lines(result.report)
                for line in summaries[n]:
                    click.echo(f"  {line}")
    except BaseException:
        if created and not any(out_dir.iterdir()):
            out_dir.rmdir()
        raise
    click.echo("\nwrote " + ", ".join(str(p) for n in names for p in files[n] if p is not None))
    if not no_rrd:
        import shlex

        click.echo(f"\nLook at a result with:  rerun {shlex.quote(str(out_dir / 'walk_on_character.rrd'))}")
