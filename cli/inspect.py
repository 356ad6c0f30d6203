"""``retarget inspect FILE [--json]``."""

from __future__ import annotations

import click

from ._common import INPUT, echo_json, meters_per_unit_option


@click.command("inspect")
@click.argument("file", type=INPUT)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead of a table.")
@meters_per_unit_option
def command(file, as_json: bool, meters_per_unit: float | None) -> None:
    """Show the skeletons in FILE (USD, BVH or any file retarget reads): joints and hierarchy, frames, fps, up
    axis, units, meshes; for a robot (MJCF .xml, URDF): its bodies, joints, axes and ranges."""
    from retarget.io import describe, formats

    info = describe(file, meters_per_unit)
    fmt = formats.reader(file)
    if as_json:
        echo_json(info)
        return
    if "bodies" in info:
        _show_robot(info)
        return

    def authored(flag: bool) -> str:
        return "" if flag else f" (not authored: {fmt.label} fallback)"

    click.echo(f"{info['file']}  [{info['format']}]")
    guess = "its skeleton stands along Z" if info["up_axis"] == "Z" else "taken as Y-up"
    no_axis = f" ({fmt.label} has none: {guess})" if fmt.units else None  # a format without units (BVH)
    click.echo(f"  up axis          {info['up_axis']}{no_axis or authored(info['up_axis_authored'])}")
    units = {"authored": "", "fallback": f" (not authored: {fmt.label} fallback)", "given": " (given)",
             "guessed": " (guessed from the skeleton's height; set it with --meters-per-unit)"}  # fmt: skip
    click.echo(f"  metres per unit  {info['meters_per_unit']:g}{units[info['meters_per_unit_source']]}")
    click.echo(f"  time codes/s     {info['time_codes_per_second']:g}"
               f"{authored(info['time_codes_per_second_authored'])}")  # fmt: skip
    for sk in info["skeletons"]:
        click.echo(f"\nskeleton {sk['path']}: {sk['joints']} joints, {sk['height_m']:.3f} m tall")
        if sk["animated"]:
            span = f"{sk['first_time_code']:g}..{sk['last_time_code']:g}"
            where = f"  ({sk['animation']})" if sk["animation"] else ""
            click.echo(f"  animation  {sk['frames']} frames, time codes {span} at {sk['fps']:g} fps{where}")
        else:
            click.echo("  animation  none (a target skeleton)")
        click.echo(f"  meshes     {', '.join(sk['meshes']) if sk['meshes'] else 'none'}")
        click.echo("  joints")
        depth: dict[int, int] = {}
        for k, j in enumerate(sk["hierarchy"]):
            depth[k] = 0 if j["parent"] < 0 else depth[j["parent"]] + 1
            click.echo(f"    {k:3d}  {'  ' * depth[k]}{j['name']}")


def _show_robot(info: dict) -> None:
    """The table of a robot model: bodies as a tree, then every joint with its axis and range."""
    import math

    click.echo(f"{info['file']}  [{info['format']}]  up axis Z, metres, qpos of {info['nq']}")
    bodies = info["bodies"]
    click.echo(f"\nbodies ({len(bodies)})")
    depth: dict[str, int] = {}
    for b in bodies:
        depth[b["name"]] = 0 if b["parent"] is None else depth[b["parent"]] + 1
        click.echo(f"  {'  ' * depth[b['name']]}{b['name']}")
    click.echo(f"\njoints ({len(info['joints'])})")
    click.echo(f"  {'qpos':>4}  {'joint':<28} {'kind':<6} {'body':<28} {'axis':<22} range (rad / deg)")
    for j in info["joints"]:
        axis = "" if j["kind"] in ("free", "ball") else "[" + ", ".join(f"{v:.3g}" for v in j["axis"]) + "]"
        rng = j["range_rad"]
        if j["kind"] == "free":
            span = "-"
        elif rng is None:
            span = "unlimited"
        else:
            span = f"{rng[0]:.4g} .. {rng[1]:.4g}  ({math.degrees(rng[0]):.1f} .. {math.degrees(rng[1]):.1f})"
        click.echo(f"  {j['qpos']:>4}  {j['name']:<28} {j['kind']:<6} {j['body']:<28} {axis:<22} {span}")
    sk = info["skeleton"]
    click.echo(f"\nas a target skeleton: {sk['joints']} joints, {sk['height_m']:.3f} m tall")
