"""Logging to rerun: one function per thing shown, each sending a whole clip at once.

Every ``log_*`` function shows one thing and sends a whole clip at once (``send_columns``) on two timelines:
``frame``, the 0-based index of the frame in the logged clip, and ``time``, seconds from its first frame.
What does not change over the clip (colours, radii, labels, triangles) is logged statically, beside the
per-frame component; never the same component both ways, since static data shadows temporal data.

The world is the library's: Y-up, right-handed, metres. Each character is drawn at its own world position
and moved into place by a static ``Transform3D`` on its entity (``p' = R p + offset``), so the logged values
are the animation's own world positions. Which entities a recording holds, and where they stand in the
viewer, is :mod:`retarget.viz.record` and :mod:`retarget.viz.layout`.

rerun is imported inside the functions that use it, so importing this module is cheap.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np

from retarget.animation import Animation
from retarget.mesh import SkinnedMesh, rest_normals, rigid_parts, skinned_normals, skinned_vertices
from retarget.skeleton import Skeleton

FRAME = "frame"
TIME = "time"
UP = np.array([0.0, 1.0, 0.0])

SOURCE_COLOR = (80, 150, 255)
TARGET_COLOR = (255, 140, 40)
GOAL_COLOR = (40, 210, 90)
CONTACT_COLOR = (235, 40, 110)
ERROR_COLOR = (255, 215, 0)
GROUND_COLOR = (92, 96, 104)
GRID_COLOR = (130, 136, 146)
FIGURE_COLORS = (TARGET_COLOR, SOURCE_COLOR, (120, 210, 120), (200, 120, 230))
"""Colours of the figures of :func:`retarget.viz.record.record_files`, in order."""
AXIS_COLORS = ((230, 50, 50), (50, 200, 50), (60, 90, 240))


def _rr():
    import rerun as rr

    return rr


PLANTED_STEP = 0.8
"""How far a foot's trace steps up in its lane of the contact plot while the foot is planted (lanes are 1 apart)."""
MESH_FPS = 30.0
"""Largest rate, in frames per second of the clip, at which a blended mesh's vertices are logged."""


def _indexes(seconds: np.ndarray) -> list:
    """The ``frame`` and ``time`` columns for a clip whose frames fall at ``seconds`` ``(F,)``."""
    rr = _rr()
    seconds = np.asarray(seconds, dtype=np.float64).reshape(-1)
    return [rr.TimeColumn(FRAME, sequence=np.arange(len(seconds))), rr.TimeColumn(TIME, duration=seconds)]


def _log_placement(rec, entity: str, offset, rotation) -> None:
    rr = _rr()
    quat = rr.Quaternion(xyzw=np.asarray(rotation, dtype=np.float64)) if rotation is not None else None
    rec.log(entity, rr.Transform3D(translation=np.asarray(offset, dtype=np.float64), quaternion=quat), static=True)


def lighter(color: Sequence[int], amount: float = 0.35) -> tuple[int, ...]:
    """``color`` (RGB, 0..255) moved ``amount`` of the way to white."""
    c = np.asarray(color, dtype=np.float64)
    return tuple(int(v) for v in np.round(c + (255.0 - c) * amount))


def palette(n: int) -> np.ndarray:
    """``(n, 3)`` uint8 colours spread around the hue circle, for plot series."""
    hue = (np.arange(n) / max(n, 1) + 0.03) % 1.0
    k = (np.array([5.0, 3.0, 1.0])[None] + hue[:, None] * 6.0) % 6.0
    rgb = 0.9 - 0.65 * np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)
    return np.round(rgb * 255).astype(np.uint8)


def entity_name(name: str) -> str:
    """A name usable as one entity path part."""
    return re.sub(r"[^A-Za-z0-9_\-]", "_", name) or "_"


def log_skeleton(
    rec,
    entity: str,
    animation: Animation,
    color: Sequence[int],
    offset: Sequence[float] = (0.0, 0.0, 0.0),
    axes: bool = False,
    *,
    rotation: Sequence[float] | None = None,
) -> None:
    """Joints (``entity/joints``, Points3D), bones (``entity/bones``, LineStrips3D) and, with ``axes``, each
    joint's local x, y, z axes (``entity/axes``, Arrows3D in red, green, blue) for every frame of ``animation``.

    Args:
        rec: the ``rerun.RecordingStream``.
        entity: the skeleton's entity path; its static ``Transform3D`` places it.
        animation: the clip; positions are its world positions (metres).
        color: RGB of joints and bones.
        offset: ``(3,)`` metres, where the skeleton is moved in the view.
        axes: also draw joint axes.
        rotation: ``(4,)`` xyzw turn about the world origin, applied before ``offset``.
    """
    rr = _rr()
    skel = animation.skeleton
    f, j = animation.num_frames, skel.num_joints
    world = animation.world_transforms()
    pos = world[..., :3, 3]
    size = max(skel.height(), 0.1)
    idx = _indexes(animation.seconds)
    _log_placement(rec, entity, offset, rotation)

    rec.log(
        f"{entity}/joints",
        rr.Points3D.from_fields(radii=0.012 * size, colors=color, labels=skel.names, show_labels=False),
        static=True,
    )
    rec.send_columns(
        f"{entity}/joints", indexes=idx, columns=rr.Points3D.columns(positions=pos.reshape(-1, 3)).partition([j] * f)
    )

    child = np.flatnonzero(skel.parents >= 0)
    if len(child):
        strips = np.stack([pos[:, skel.parents[child]], pos[:, child]], axis=2)  # (F, B, 2, 3)
        rec.log(f"{entity}/bones", rr.LineStrips3D.from_fields(radii=0.005 * size, colors=color), static=True)
        rec.send_columns(
            f"{entity}/bones",
            indexes=idx,
            columns=rr.LineStrips3D.columns(strips=strips.reshape(-1, 2, 3)).partition([len(child)] * f),
        )

    if axes:
        length = 0.06 * size
        vectors = np.swapaxes(world[..., :3, :3], -1, -2) * length  # (F, J, axis, 3): the matrix columns
        origins = np.repeat(pos[:, :, None], 3, axis=2)
        colors = np.tile(np.asarray(AXIS_COLORS, dtype=np.uint8), (j, 1))
        rec.log(f"{entity}/axes", rr.Arrows3D.from_fields(radii=0.0025 * size, colors=colors), static=True)
        rec.send_columns(
            f"{entity}/axes",
            indexes=idx,
            columns=rr.Arrows3D.columns(origins=origins.reshape(-1, 3), vectors=vectors.reshape(-1, 3)).partition(
                [3 * j] * f
            ),
        )


def log_mesh(
    rec,
    entity: str,
    skeleton: Skeleton,
    animation: Animation,
    mesh: SkinnedMesh,
    offset: Sequence[float] = (0.0, 0.0, 0.0),
    *,
    color: Sequence[int] = (200, 200, 200),
    rotation: Sequence[float] | None = None,
) -> None:
    """``mesh`` skinned over ``animation``, with its triangles and colour logged statically.

    A blended mesh is one Mesh3D at ``entity`` whose ``vertex_positions`` (world, metres) and skinned
    ``vertex_normals`` are logged per frame (linear blend skinning in numpy), at most ``MESH_FPS`` times a
    second of the clip (a 120 Hz capture updates its mesh on every 4th frame; the skeleton keeps every frame).
    A rigid mesh (see :func:`retarget.mesh.rigid_parts`) gives the same picture for a fraction of the data: one static
    Mesh3D per joint at ``entity/<joint name>``, in skeleton space, moved per frame by a ``Transform3D``
    holding that joint's skinning transform (posed world transform times inverse bind transform).
    """
    rr = _rr()
    f = animation.num_frames
    idx = _indexes(animation.seconds)
    _log_placement(rec, entity, offset, rotation)
    parts = rigid_parts(mesh)
    if parts is None:
        rec.log(
            entity,
            rr.Mesh3D.from_fields(triangle_indices=mesh.triangles.astype(np.uint32), albedo_factor=color),
            static=True,
        )
        # every vertex every frame is the bulk of a recording: above MESH_FPS, skin every k-th frame only
        keep = np.arange(0, f, max(1, int(round(animation.fps / MESH_FPS))))
        some = animation.at(keep)  # with its per-frame placement, if any
        columns = rr.Mesh3D.columns(
            vertex_positions=skinned_vertices(skeleton, some, mesh).reshape(-1, 3),
            vertex_normals=skinned_normals(skeleton, some, mesh).reshape(-1, 3),
        )
        indexes = [rr.TimeColumn(FRAME, sequence=keep), rr.TimeColumn(TIME, duration=animation.seconds[keep])]
        rec.send_columns(entity, indexes=indexes, columns=columns.partition([len(mesh.points)] * len(keep)))
        return
    from retarget.rotations import matrix_to_quat

    normals = rest_normals(mesh)
    skinning = animation.world_transforms() @ np.linalg.inv(skeleton.rest_transforms("skeleton"))  # (F, J, 4, 4)
    names = unique_names([skeleton.names[joint] for joint, _, _ in parts])
    for (joint, ids, tri), name in zip(parts, names, strict=True):
        part = f"{entity}/{name}"
        rec.log(
            part,
            rr.Mesh3D(
                vertex_positions=mesh.points[ids],
                triangle_indices=tri.astype(np.uint32),
                vertex_normals=normals[ids],
                albedo_factor=color,
            ),
            static=True,
        )
        m = skinning[:, joint]
        rec.send_columns(
            part,
            indexes=idx,
            columns=rr.Transform3D.columns(translation=m[:, :3, 3], quaternion=matrix_to_quat(m[:, :3, :3])),
        )


def preview_mesh(skeleton: Skeleton) -> SkinnedMesh:
    """The capsule preview for a skeleton without a mesh, bound rigidly (``blend=0``): its capsules meet in
    spheres centred on the joints, so nothing cracks, and :func:`log_mesh` sends it as one transform per
    joint and frame instead of every vertex."""
    from retarget.viz.preview_mesh import capsule_mesh

    return capsule_mesh(skeleton, blend=0.0)


def unique_names(names: Sequence[str]) -> list[str]:
    """Entity-safe names, suffixed ``_2``, ``_3``... where they repeat."""
    out: list[str] = []
    for name in names:
        base = entity_name(name)
        unique, n = base, 2
        while unique in out:
            unique, n = f"{base}_{n}", n + 1
        out.append(unique)
    return out


def log_goals(
    rec,
    entity: str,
    goal_positions: np.ndarray,
    reached_positions: np.ndarray,
    contact: np.ndarray,
    *,
    seconds: np.ndarray,
    names: Sequence[str] | None = None,
    offset: Sequence[float] = (0.0, 0.0, 0.0),
    radius: float = 0.02,
) -> None:
    """Effector goals (``entity/points``) and a line from each goal to the position reached (``entity/errors``).

    Args:
        goal_positions: ``(F, E, 3)`` world, metres.
        reached_positions: ``(F, E, 3)`` world, metres.
        contact: ``(F, E)`` bool; goals held by a foot contact are drawn in :data:`CONTACT_COLOR`.
        seconds: ``(F,)`` time of each frame.
        names: the effectors' labels.
    """
    rr = _rr()
    goals = np.asarray(goal_positions, dtype=np.float64)
    reached = np.asarray(reached_positions, dtype=np.float64)
    f, e = goals.shape[:2]
    held = np.asarray(contact, dtype=bool).reshape(f, e)
    colors = np.where(held[..., None], np.array(CONTACT_COLOR, np.uint8), np.array(GOAL_COLOR, np.uint8))
    idx = _indexes(seconds)
    _log_placement(rec, entity, offset, None)
    rec.log(
        f"{entity}/points",
        rr.Points3D.from_fields(radii=radius, labels=list(names) if names else None, show_labels=False),
        static=True,
    )
    rec.send_columns(
        f"{entity}/points",
        indexes=idx,
        columns=rr.Points3D.columns(positions=goals.reshape(-1, 3), colors=colors.reshape(-1, 3)).partition([e] * f),
    )
    rec.log(f"{entity}/errors", rr.LineStrips3D.from_fields(radii=0.3 * radius, colors=ERROR_COLOR), static=True)
    strips = np.stack([goals, reached], axis=2).reshape(-1, 2, 3)
    rec.send_columns(f"{entity}/errors", indexes=idx, columns=rr.LineStrips3D.columns(strips=strips).partition([e] * f))


def log_ground(
    rec,
    entity: str,
    size: float | Sequence[float],
    height: float,
    *,
    center: Sequence[float] = (0.0, 0.0),
    spacing: float = 0.5,
) -> None:
    """A static ground: a quad of ``size`` metres (one number, or x and z) at ``height`` on Y, centred on
    ``center`` (x, z), with grid lines every ``spacing`` metres (``entity/grid``)."""
    rr = _rr()
    sx, sz = np.broadcast_to(np.asarray(size, dtype=np.float64), (2,))
    cx, cz = center
    xs = np.array([cx - sx / 2, cx + sx / 2])
    zs = np.array([cz - sz / 2, cz + sz / 2])
    corners = np.array([[xs[0], height, zs[0]], [xs[1], height, zs[0]], [xs[1], height, zs[1]], [xs[0], height, zs[1]]])
    rec.log(
        entity,
        rr.Mesh3D(
            vertex_positions=corners,
            triangle_indices=[[0, 2, 1], [0, 3, 2]],
            vertex_normals=np.tile(UP, (4, 1)),
            albedo_factor=GROUND_COLOR,
        ),
        static=True,
    )
    lift = height + 1e-3  # above the quad, so the lines do not flicker through it
    gx = np.arange(np.ceil(xs[0] / spacing), np.floor(xs[1] / spacing) + 1) * spacing
    gz = np.arange(np.ceil(zs[0] / spacing), np.floor(zs[1] / spacing) + 1) * spacing
    lines = [[[x, lift, zs[0]], [x, lift, zs[1]]] for x in gx] + [[[xs[0], lift, z], [xs[1], lift, z]] for z in gz]
    if lines:
        rec.log(f"{entity}/grid", rr.LineStrips3D(lines, radii=0.003, colors=GRID_COLOR), static=True)


def log_series(
    rec,
    entity: str,
    values: np.ndarray,
    names: Sequence[str],
    *,
    seconds: np.ndarray,
    colors: np.ndarray | None = None,
) -> None:
    """Time series ``values`` ``(F, K)`` as ``K`` named lines (Scalars per frame, SeriesLines static)."""
    rr = _rr()
    vals = np.asarray(values, dtype=np.float64)
    if vals.ndim == 1:
        vals = vals[:, None]
    f, k = vals.shape
    if len(names) != k:
        raise ValueError(f"{k} series but {len(names)} names")
    colors = palette(k) if colors is None else np.asarray(colors, dtype=np.uint8).reshape(k, 3)
    rec.log(entity, rr.SeriesLines(names=list(names), colors=colors, widths=np.full(k, 1.5)), static=True)
    rec.send_columns(
        entity, indexes=_indexes(seconds), columns=rr.Scalars.columns(scalars=vals.reshape(-1)).partition([k] * f)
    )


def log_joint_angles(rec, entity: str, robot, qpos: np.ndarray, seconds: np.ndarray) -> None:
    """A robot's hinge angles ``qpos`` ``(F, nq)`` at ``entity/joint_angles_rad``, and each within its range at
    ``entity/joint_range_fraction`` (0 = lower limit, 1 = upper limit, unlimited joints left out), with the
    limits drawn as two constant series."""
    cols, hinges = robot.hinge_columns()
    names = [j.name for j in hinges]
    angles = qpos[:, cols]
    colors = palette(len(names))
    log_series(rec, f"{entity}/joint_angles_rad", angles, names, seconds=seconds, colors=colors)
    limited = [k for k, j in enumerate(hinges) if j.range is not None and j.range[1] > j.range[0]]
    lo = np.array([hinges[k].range[0] for k in limited])
    hi = np.array([hinges[k].range[1] for k in limited])
    fraction = (angles[:, limited] - lo) / (hi - lo)
    bounds = np.broadcast_to([0.0, 1.0], (len(seconds), 2))
    log_series(rec, f"{entity}/joint_range_fraction", np.column_stack([fraction, bounds]),
               [*(names[k] for k in limited), "lower limit", "upper limit"], seconds=seconds,
               colors=np.vstack([colors[limited], [[255, 60, 60], [255, 60, 60]]]))  # fmt: skip


def log_contacts(
    rec,
    entity: str,
    contact: np.ndarray,
    names: Sequence[str],
    *,
    seconds: np.ndarray,
    lanes: Sequence[float] | None = None,
) -> None:
    """Foot contact phases on the timeline, drawn like a logic analyser's traces: for each foot ``entity/<name>``
    holds a Scalars series in its own lane, ``lane`` while the foot is lifted and ``lane + PLANTED_STEP`` while it
    is planted, and a TextLog ``"<name> down"`` / ``"<name> up"`` on each frame its state changes (``down`` on
    frame 0 when it starts planted).

    Args:
        contact: ``(F, K)`` bool, per frame and foot.
        names: the ``K`` feet's labels (entity parts are made safe and unique).
        seconds: ``(F,)`` time of each frame.
        lanes: ``(K,)`` each foot's lane, whole numbers; default ``K - 1, ..., 0`` (the first foot on top).
    """
    rr = _rr()
    seconds = np.asarray(seconds, dtype=np.float64).reshape(-1)
    state = np.asarray(contact, dtype=bool).reshape(len(seconds), -1)
    k_feet = state.shape[1]
    if k_feet != len(names):
        raise ValueError(f"{k_feet} feet but {len(names)} names")
    lanes = np.arange(k_feet - 1, -1, -1.0) if lanes is None else np.asarray(lanes, dtype=np.float64)
    colors = palette(k_feet)
    idx = _indexes(seconds)
    for k, (name, part) in enumerate(zip(names, unique_names(names), strict=True)):
        path = f"{entity}/{part}"
        trace = lanes[k] + PLANTED_STEP * state[:, k]
        rec.log(path, rr.SeriesLines(names=[name], colors=[colors[k]], widths=[2.0]), static=True)
        rec.send_columns(path, indexes=idx, columns=rr.Scalars.columns(scalars=trace))
        changes = np.flatnonzero(np.diff(state[:, k].astype(np.int8), prepend=np.int8(0)))
        if len(changes):
            text = [f"{name} {'down' if state[c, k] else 'up'}" for c in changes]
            rec.send_columns(
                path,
                indexes=[rr.TimeColumn(FRAME, sequence=changes), rr.TimeColumn(TIME, duration=seconds[changes])],
                columns=rr.TextLog.columns(text=text, level=["INFO"] * len(text)),
            )


def log_planted(
    rec, entity: str, positions: np.ndarray, contact: np.ndarray, *, seconds: np.ndarray, radius: float
) -> None:
    """The planted foot joints in the 3D view: at ``entity`` (Points3D in :data:`CONTACT_COLOR`), on each frame
    the joints of ``positions`` whose ``contact`` is set, and nothing on the frames none is.

    Args:
        positions: ``(F, K, 3)`` the foot joints' positions in the entity's parent space, metres.
        contact: ``(F, K)`` bool.
        seconds: ``(F,)`` time of each frame.
        radius: of the points, metres.
    """
    rr = _rr()
    pos = np.asarray(positions, dtype=np.float64)
    state = np.asarray(contact, dtype=bool).reshape(pos.shape[:2])
    rec.log(entity, rr.Points3D.from_fields(radii=radius, colors=CONTACT_COLOR), static=True)
    rec.send_columns(
        entity,
        indexes=_indexes(seconds),
        columns=rr.Points3D.columns(positions=pos[state].reshape(-1, 3)).partition(state.sum(axis=1)),
    )
