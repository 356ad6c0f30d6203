"""Recordings: a retarget result or a set of files, logged to an ``.rrd`` file and/or a running viewer.

A recording made by :func:`record_result` holds::

    world                          ViewCoordinates RIGHT_HAND_Y_UP
    world/ground                   Mesh3D quad + LineStrips3D grid (static)
    world/source/skeleton          Transform3D (heading, offset);  joints Points3D, bones LineStrips3D, axes Arrows3D
    world/target/skeleton          the same for the target
    world/target/mesh/<name>       Transform3D (offset beside the skeleton, since rerun draws meshes opaque);
                                   a blended mesh: Mesh3D, triangles static, vertex_positions and
                                   vertex_normals per frame; a rigid one (the capsule preview): per joint
                                   <name>/<joint>, Mesh3D static and Transform3D per frame
    world/target/goals/points      Points3D, one per effector, coloured by contact
    world/target/goals/errors      LineStrips3D from each goal to the position reached
    world/target/contacts          Points3D, the foot effectors held by a contact on each frame (CONTACT_COLOR)
    contacts/<foot>                Scalars, one lane per foot effector that is ever planted: the lane while the
                                   source's foot is lifted, the lane + PLANTED_STEP while it is planted;
                                   TextLog "<foot> down/up" on the frames it changes
    plots/position_error_mm        Scalars, one series per effector
    plots/orientation_error_deg    Scalars, one series per effector
    plots/passes                   Scalars, solver passes per frame
    plots/violation_deg            Scalars, the largest joint-limit violation and the worst joints
    plots/joint_angles_rad         (robot targets) Scalars, every hinge's angle, one series per joint
    plots/joint_range_fraction     (robot targets) Scalars, every hinge's angle within its range: 0 at its
                                   lower limit, 1 at its upper one, with the two limits as lines

:func:`record_files` logs every skeleton of some files as ``world/<file stem>/...`` in the same way and, for an
animated humanoid, its feet's contacts found from the motion (:func:`motion_contacts`) as
``contacts/<file stem>/<joint>`` and ``world/<file stem>/skeleton/contacts``.

The entities are logged by :mod:`retarget.viz.log`, placed and laid out by :mod:`retarget.viz.layout`; a viewer
is started by :mod:`retarget.viz.viewer`. rerun is imported inside the functions that use it.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from retarget.animation import Animation
from retarget.errors import OutputError, RetargetError
from retarget.mesh import SkinnedMesh
from retarget.outputs import check_output_path, final_name, staging
from retarget.viz.layout import (
    Figure,
    files_blueprint,
    ground_height,
    lateral_axis,
    place_side_by_side,
    result_blueprint,
    scene_bounds,
    spatial_view,
)
from retarget.viz.log import (
    FIGURE_COLORS,
    SOURCE_COLOR,
    TARGET_COLOR,
    entity_name,
    lighter,
    log_contacts,
    log_goals,
    log_ground,
    log_joint_angles,
    log_mesh,
    log_planted,
    log_series,
    log_skeleton,
    palette,
    preview_mesh,
)
from retarget.viz.viewer import VIEWER_PORT, start_viewer, viewer_url

APPLICATION_ID = "retarget"
VIOLATION_SERIES = 6
"""How many of the most violated joints get their own series beside the maximum."""
FOOT_ROLES = ("left_foot", "left_toe", "right_foot", "right_toe")
"""The joints whose contacts :func:`motion_contacts` finds, by their humanoid role."""


def log_figures(rec, figures: list[Figure], show_axes: bool) -> None:
    """Skeletons and meshes of every figure, and the ground under them."""
    import rerun as rr

    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True)
    for fig in figures:
        base = f"world/{fig.name}"
        if fig.skeleton:
            log_skeleton(
                rec, f"{base}/skeleton", fig.animation, fig.color, fig.offset, show_axes, rotation=fig.rotation
            )
        for mesh in fig.meshes:
            log_mesh(
                rec,
                f"{base}/mesh/{entity_name(mesh.name)}",
                fig.animation.skeleton,
                fig.animation,
                mesh,
                fig.offset,
                color=lighter(fig.color, 0.45),
                rotation=fig.rotation,
            )
    lo, hi = scene_bounds(figures)
    size = (hi[[0, 2]] - lo[[0, 2]]) + 2.0  # a metre beyond the figures' reach on every side
    log_ground(rec, "world/ground", size, ground_height(figures), center=0.5 * (lo[[0, 2]] + hi[[0, 2]]))


def check_rrd_path(path: str | os.PathLike, inputs: Sequence[str | os.PathLike] = ()) -> Path:
    """``path`` as a :class:`Path` if a recording can be written there (an ``.rrd`` in a writable folder,
    not one of ``inputs``), else an :class:`OutputError`; call it before long work."""
    return check_output_path(path, inputs, (".rrd",))


class _Sink:
    """Where a recording goes: an ``.rrd`` file (the temporary name :func:`_record` gives it) and/or a viewer."""

    def __init__(self, rrd_path: Path | None, spawn: bool, blueprint, name: str) -> None:
        import rerun as rr

        self.rec = rr.RecordingStream(APPLICATION_ID)
        sinks = []
        if rrd_path is not None:
            sinks.append(rr.FileSink(str(rrd_path)))
        if spawn:
            sinks.append(rr.GrpcSink(viewer_url()))
        self.rec.set_sinks(*sinks, default_blueprint=blueprint)
        self.rec.send_recording_name(name)

    def close(self) -> None:
        try:
            self.rec.flush(timeout_sec=60.0)
        finally:
            self.rec.disconnect()


def _record(rrd_path: Path | None, spawn: bool, blueprint, name: str, log) -> None:
    """Log a recording to ``rrd_path`` (written through :func:`retarget.outputs.staging`: whole or not at all)
    and/or a viewer. A failure of rerun's writer (a full disk) is an :class:`OutputError` naming the file."""
    if rrd_path is None:
        sink = _Sink(None, spawn, blueprint, name)
        try:
            log(sink.rec)
        finally:
            sink.close()
        return
    with staging(rrd_path) as tmp:
        try:
            sink = _Sink(tmp, spawn, blueprint, name)
            try:
                log(sink.rec)
            finally:
                sink.close()
        except (RuntimeError, OSError) as exc:
            reason = getattr(exc, "strerror", None) or " ".join(str(exc).split())
            raise OutputError(f"{final_name(rrd_path)}: could not write the recording ({reason})") from None


def reached_positions(result) -> np.ndarray:
    """``(F, E, 3)`` world positions the effector points reached, as solved (offsets included)."""
    return result.reached_positions


def record_result(
    result, path: str | os.PathLike, target_meshes: Sequence[SkinnedMesh] = (), show_axes: bool = False
) -> Path:
    """Write a retarget :class:`retarget.pipeline.Result` as a rerun recording at ``path`` (``.rrd``).

    Three figures stand side by side, from the viewer's left in the default front view: the source (turned
    by the alignment's heading, at its own size), the target's skeleton with its effector goals (at the
    target's own place), and the target skinned with ``target_meshes`` or, when there are none, a capsule
    preview mesh. The plots show per-effector position (mm) and orientation (degrees) error, solver passes
    and joint-limit violation; under the 3D view, each foot's contact phases (:func:`result_contacts`).
    Written atomically.
    """
    path = check_rrd_path(Path(path))
    target = result.animation
    meshes = tuple(target_meshes) or (preview_mesh(target.skeleton),)
    figures = [
        Figure("source", result.source, (), SOURCE_COLOR, np.asarray(result.alignment.heading, dtype=np.float64)),
        Figure("target", target, (), TARGET_COLOR),
        # rerun draws meshes opaque, so the skinned target stands apart from its skeleton and goals
        Figure("target", target, meshes, TARGET_COLOR, skeleton=False),
    ]
    left = lateral_axis(target.skeleton)
    place_side_by_side(figures, left, anchor=1)
    seconds = target.seconds
    names = list(result.effector_names) or [e["name"] for e in result.report["effectors"]]
    skel = target.skeleton
    feet, phases, held = result_contacts(result)
    foot_names = [names[k] for k in feet]

    def log(rec) -> None:
        log_figures(rec, figures, show_axes)
        if feet:
            log_contacts(rec, "contacts", phases, foot_names, seconds=seconds)
            log_planted(rec, "world/target/contacts", reached_positions(result)[:, feet], held, seconds=seconds,
                        radius=0.03 * max(skel.height(), 0.1))  # fmt: skip
        log_goals(
            rec,
            "world/target/goals",
            result.goals.positions,
            reached_positions(result),
            result.goals.contact,
            seconds=seconds,
            names=names,
            radius=0.015 * max(skel.height(), 0.1),
        )
        colors = palette(len(names))
        log_series(
            rec, "plots/position_error_mm", 1000.0 * result.position_error, names, seconds=seconds, colors=colors
        )
        log_series(rec, "plots/orientation_error_deg", result.orientation_error, names, seconds=seconds, colors=colors)
        log_series(rec, "plots/passes", result.passes, ["passes"], seconds=seconds, colors=[(220, 220, 220)])
        violation = np.asarray(result.violation, dtype=np.float64).reshape(len(seconds), -1)
        worst = [j for j in np.argsort(-violation.max(axis=0))[:VIOLATION_SERIES] if violation[:, j].max() > 0]
        log_series(
            rec,
            "plots/violation_deg",
            np.column_stack([violation.max(axis=1), violation[:, worst]]),
            ["max", *(skel.names[j] for j in worst)],
            seconds=seconds,
            colors=np.vstack([[[240, 240, 240]], palette(len(worst))]),
        )
        if getattr(result, "qpos", None) is not None:
            log_joint_angles(rec, "plots", skel.robot, result.qpos, seconds)

    lo, hi = scene_bounds(figures)
    spatial = spatial_view(lo, hi, left, ground_height(figures), "Source (blue) → target (orange)")
    robot = getattr(result, "qpos", None) is not None
    blueprint = result_blueprint(spatial, target.fps, len(names), np.asarray(result.passes), robot, len(feet))
    _record(path, False, blueprint, f"retarget {skel.prim_path or 'target'}", log)
    return path


def result_contacts(result) -> tuple[list[int], np.ndarray, np.ndarray]:
    """The foot contacts of a retarget result: ``(feet, phases, held)``.

    ``feet`` are the effectors whose source foot is planted on some frame (``result.goals.source_contact``, the
    contacts the report counts per foot; ``result.goals.contact`` when the result has no source contacts),
    ``phases`` ``(F, len(feet))`` bool their source's contact state and ``held`` ``(F, len(feet))`` bool the
    frames their goals were held by a contact (all False with contacts off).
    """
    held = np.asarray(result.goals.contact, dtype=bool)
    source = result.goals.source_contact
    phases = held if source is None else np.asarray(source, dtype=bool)
    held = held.reshape(len(held), -1)
    phases = phases.reshape(len(phases), -1)
    feet = [k for k in range(phases.shape[1]) if phases[:, k].any()]
    if held.shape != phases.shape:  # a result whose goals disagree in shape: log_goals names the problem
        return feet, phases[:, feet], np.zeros((len(phases), len(feet)), dtype=bool)
    return feet, phases[:, feet], held[:, feet]


def motion_contacts(animation: Animation) -> tuple[list[int], np.ndarray]:
    """Foot contacts found from a clip's motion, for showing a file that holds no retarget result:
    ``(joints, contact)``, the feet's joint indices and their ``(F, len(joints))`` bool contact state.

    The feet are the humanoid roles :data:`FOOT_ROLES` (:func:`retarget.humanoid.label_skeleton`); contacts come
    from their height and horizontal speed (:func:`retarget.contacts.detect_contacts`), relative to the leg
    length of the skeleton's standing reference pose (:func:`retarget.alignment.leg_length`, hips to ankle
    straightened). A skeleton that is not a humanoid, or a clip of fewer than two frames, has none.
    """
    from retarget.alignment import leg_length
    from retarget.contacts import detect_contacts
    from retarget.humanoid import label_skeleton, reference_pose

    none = ([], np.zeros((animation.num_frames, 0), dtype=bool))
    if animation.num_frames < 2:
        return none
    standing = reference_pose(animation.skeleton, animation).standing_rest
    labels = label_skeleton(standing)
    roles = labels.roles
    joints = [roles[r] for r in FOOT_ROLES if r in roles]
    if not labels.humanoid or not joints or "hips" not in roles:
        return none
    ankle = roles.get("left_foot", roles.get("right_foot"))
    leg = leg_length(standing, roles["hips"], labels.body or None, ankle)
    if not leg > 1e-6:
        return none
    return joints, detect_contacts(animation.world_positions()[:, joints], animation.fps, leg)


def _load_figures(paths: Sequence[str | os.PathLike]) -> list[Figure]:
    """Every skeleton of every file, with its meshes or a capsule preview; rest pose when not animated."""
    from retarget.io import load_all

    figures: list[Figure] = []
    for path in paths:
        assets = load_all(path)
        for asset in assets:
            name = entity_name(Path(path).stem)
            if len(assets) > 1:
                name += "/" + entity_name(asset.skeleton.prim_path.rsplit("/", 1)[-1])
            taken = {fig.name for fig in figures}
            unique, n = name, 2
            while unique in taken:
                unique, n = f"{name}_{n}", n + 1
            anim = asset.animation or Animation.rest(asset.skeleton, 1, asset.info.time_codes_per_second)
            meshes = tuple(asset.meshes) or (preview_mesh(asset.skeleton),)
            figures.append(Figure(unique, anim, meshes, FIGURE_COLORS[len(figures) % len(FIGURE_COLORS)]))
    return figures


def record_files(
    paths: Sequence[str | os.PathLike],
    rrd_path: str | os.PathLike | None = None,
    spawn: bool = False,
    *,
    show_axes: bool = False,
) -> Path | None:
    """Show every skeleton of the USD or BVH files ``paths`` side by side, each with its own skinned meshes
    or a capsule preview, in a viewer (``spawn``) and/or an ``.rrd`` file written atomically. An animated
    humanoid's foot contacts, found from its motion (:func:`motion_contacts`), are shown on the timeline under
    the 3D view and as its planted joints.

    All files are read before anything is written, so a bad input leaves nothing behind.
    Returns ``rrd_path`` when a file was written.
    """
    if not paths:
        raise RetargetError("no files to show")
    if rrd_path is None and not spawn:
        raise RetargetError("nowhere to show the files: give an .rrd path or spawn a viewer")
    out = check_rrd_path(Path(rrd_path), paths) if rrd_path is not None else None
    figures = _load_figures(paths)
    left = lateral_axis(figures[0].animation.skeleton)
    place_side_by_side(figures, left)
    lo, hi = scene_bounds(figures)
    feet = [(fig, *motion_contacts(fig.animation)) for fig in figures]
    feet = [(fig, [fig.animation.skeleton.names[j] for j in joints], joints, c) for fig, joints, c in feet if joints]
    lanes = sum(len(names) for _, names, _, _ in feet)

    def log(rec) -> None:
        log_figures(rec, figures, show_axes)
        top = lanes
        for fig, names, joints, contact in feet:  # every figure's feet in lanes of one plot, the first on top
            anim = fig.animation
            top -= len(names)
            log_contacts(rec, f"contacts/{fig.name}", contact, names, seconds=anim.seconds,
                         lanes=top + np.arange(len(names) - 1, -1, -1))  # fmt: skip
            log_planted(rec, f"world/{fig.name}/skeleton/contacts", anim.world_positions()[:, joints], contact,
                        seconds=anim.seconds, radius=0.03 * max(anim.skeleton.height(), 0.1))  # fmt: skip

    title = ", ".join(Path(p).name for p in paths)
    fps = max(fig.animation.fps for fig in figures)
    blueprint = files_blueprint(spatial_view(lo, hi, left, ground_height(figures), title), fps, lanes)
    if spawn:
        start_viewer()
    try:
        _record(out, spawn, blueprint, title, log)
    except (RuntimeError, ConnectionError, OSError) as exc:
        if not spawn:
            raise
        reason = " ".join(str(exc).split())[:200]
        raise RetargetError(
            f"could not show the files in the rerun viewer on 127.0.0.1:{VIEWER_PORT} ({reason}); "
            f"without a display, write a recording with --rrd"
        ) from None
    return out
