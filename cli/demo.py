"""``retarget demo [--out DIR]``: the bundled sample, end to end."""

from __future__ import annotations

from pathlib import Path

import click

from cli._common import announce_compile, progress_printer, summary_lines, write_json_atomic


@click.command("demo")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=Path("retarget-demo"),
              show_default=True, help="Folder for the results (created if needed).")  # fmt: skip
@click.option("--no-rrd", is_flag=True, help="Skip the rerun recordings.")
def command(out_dir: Path, no_rrd: bool) -> None:
    """Retarget the bundled walk onto the bundled character and robot: USD, rerun recording and report each."""
    from retarget.pipeline import retarget_files
    from retarget.samples import sample_paths

    samples = sample_paths()
    announce_compile()
    out_dir.mkdir(parents=True, exist_ok=True)
    for name in ("character", "robot"):
        target = samples[f"target_{name}"]
        click.echo(f"\n{samples['source_walk'].name} -> {target.name}")
        usd_out = out_dir / f"walk_on_{name}.usda"
        result = retarget_files(samples["source_walk"], target, usd_out, progress=progress_printer(name))
        report = out_dir / f"walk_on_{name}.report.json"
        write_json_atomic(report, result.report)
        written = [usd_out, report]
        if not no_rrd:
            from retarget.viz.rerun_log import record_result

            written.append(record_result(result, out_dir / f"walk_on_{name}.rrd", target_meshes=result.target_meshes))
        for line in summary_lines(result.report):
            click.echo(f"  {line}")
        click.echo("  wrote " + ", ".join(str(p) for p in written))
    click.echo(f"\nLook at a result with:  rerun {out_dir / 'walk_on_character.rrd'}")
