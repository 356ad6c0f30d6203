"""Rerun recordings of skeletons, skinned meshes, effector goals and solver figures.

Every ``log_*`` function shows one thing and sends a whole clip at once (``send_columns``) on two timelines:
``frame``, the 0-based index of the frame in the logged clip, and ``time``, seconds from its first frame.
What does not change over the clip (colours, radii, labels, triangles) is logged statically, beside the
per-frame component; never the same component both ways, since static data shadows temporal data.

The world is the library's: Y-up, right-handed, metres. Each character is drawn at its own world position
and moved into place by a static ``Transform3D`` on its entity (``p' = R p + offset``), so the logged values
are the animation's own world positions. A recording made by :func:`record_result` holds::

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
    plots/position_error_mm        Scalars, one series per effector
    plots/orientation_error_deg    Scalars, one series per effector
    plots/passes                   Scalars, solver passes per frame
    plots/violation_deg            Scalars, the largest joint-limit violation and the worst joints
    plots/joint_angles_rad         (robot targets) Scalars, every hinge's angle, one series per joint
    plots/joint_range_fraction     (robot targets) Scalars, every hinge's angle within its range: 0 at its
                                   lower limit, 1 at its upper one, with the two limits as lines

rerun is imported inside the functions that use it, so importing this module is cheap.
"""

from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from retarget.animation import Animation
from retarget.errors import OutputError, RetargetError
from retarget.mesh import SkinnedMesh
from retarget.outputs import check_output_path, final_name, staging
from retarget.skeleton import Skeleton

APPLICATION_ID = "retarget"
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
"""Colours of the figures of :func:`record_files`, in order."""
AXIS_COLORS = ((230, 50, 50), (50, 200, 50), (60, 90, 240))
SKIN_CHUNK_BYTES = 64 * 2**20
"""Memory budget of one batch of frames while skinning a mesh."""
LEGEND_SERIES = 8
"""Plots with more series than this hide their legend."""
VIOLATION_SERIES = 6
"""How many of the most violated joints get their own series beside the maximum."""


def _rr():
    import rerun as rr

    return rr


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


def _lighter(color: Sequence[int], amount: float = 0.35) -> tuple[int, ...]:
    c = np.asarray(color, dtype=np.float64)
    return tuple(int(v) for v in np.round(c + (255.0 - c) * amount))


def palette(n: int) -> np.ndarray:
    """``(n, 3)`` uint8 colours spread around the hue circle, for plot series."""
    hue = (np.arange(n) / max(n, 1) + 0.03) % 1.0
    k = (np.array([5.0, 3.0, 1.0])[None] + hue[:, None] * 6.0) % 6.0
    rgb = 0.9 - 0.65 * np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)
    return np.round(rgb * 255).astype(np.uint8)


# --- one function per thing shown ------------------------------------------------------------------------------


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


def _batch_frames(mesh: SkinnedMesh) -> int:
    v, k = mesh.joint_indices.shape
    return max(1, SKIN_CHUNK_BYTES // (v * k * 16 * 8))


def skinned_vertices(skeleton: Skeleton, animation: Animation, mesh: SkinnedMesh) -> np.ndarray:
    """``(F, V, 3)`` float32 world positions of ``mesh``'s vertices, linear blend skinned over ``animation``.

    The mesh is bound at the skeleton's rest pose in skeleton space; frames are skinned in batches so memory
    stays bounded on long clips.
    """
    bind = skeleton.rest_transforms("skeleton")
    joints = animation.world_transforms()
    batch = _batch_frames(mesh)
    out = np.empty((animation.num_frames, len(mesh.points), 3), dtype=np.float32)
    for start in range(0, animation.num_frames, batch):
        out[start : start + batch] = mesh.skin(bind, joints[start : start + batch])
    return out


def rest_normals(mesh: SkinnedMesh) -> np.ndarray:
    """``(V, 3)`` unit vertex normals of the mesh at rest: the sum of the normals of the triangles around each
    vertex, each weighted by its area (a vertex on no triangle gets +Y)."""
    tri = mesh.triangles
    p = mesh.points
    face = np.cross(p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]])  # length: twice the area
    normals = np.zeros_like(p)
    for corner in range(3):
        np.add.at(normals, tri[:, corner], face)
    length = np.linalg.norm(normals, axis=-1, keepdims=True)
    return np.where(length > 1e-20, normals / np.maximum(length, 1e-300), np.array([0.0, 1.0, 0.0]))


def skinned_normals(skeleton: Skeleton, animation: Animation, mesh: SkinnedMesh) -> np.ndarray:
    """``(F, V, 3)`` float32 unit vertex normals: the rest normals turned by the skinning's blended rotations."""
    directions = replace(mesh, points=rest_normals(mesh))
    bind = skeleton.rest_transforms("skeleton")
    bind[:, :3, 3] = 0.0
    joints = animation.world_transforms()
    joints[..., :3, 3] = 0.0
    batch = _batch_frames(mesh)
    out = np.empty((animation.num_frames, len(mesh.points), 3), dtype=np.float32)
    for start in range(0, animation.num_frames, batch):
        n = directions.skin(bind, joints[start : start + batch])
        out[start : start + batch] = n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    return out


def rigid_parts(mesh: SkinnedMesh) -> list[tuple[int, np.ndarray, np.ndarray]] | None:
    """The mesh cut into pieces that each follow one joint rigidly, or ``None`` when it is truly blended.

    A mesh is rigid when every vertex has all its weight on one joint and every triangle's three vertices
    share that joint (as with ``capsule_mesh(..., blend=0)``). Each piece is ``(joint, vertex indices,
    triangles indexing those vertices)``.
    """
    strongest = np.argmax(mesh.joint_weights, axis=1)
    rows = np.arange(len(mesh.points))
    if np.any(mesh.joint_weights[rows, strongest] < 1.0 - 1e-6):
        return None
    owner = mesh.joint_indices[rows, strongest]
    tri = mesh.triangles
    if np.any((owner[tri] != owner[tri[:, :1]]).any(axis=1)):
        return None
    local = np.empty(len(owner), dtype=np.int64)
    parts = []
    for joint in np.unique(owner):
        ids = np.flatnonzero(owner == joint)
        local[ids] = np.arange(len(ids))
        parts.append((int(joint), ids, local[tri[owner[tri[:, 0]] == joint]]))
    return parts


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
    A rigid mesh (see :func:`rigid_parts`) gives the same picture for a fraction of the data: one static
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
    names = _unique_names([skeleton.names[joint] for joint, _, _ in parts])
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


def _unique_names(names: Sequence[str]) -> list[str]:
    """Entity-safe names, suffixed ``_2``, ``_3``... where they repeat."""
    out: list[str] = []
    for name in names:
        base = _entity_name(name)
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


# --- layout -------------------------------------------------------------------------------------------------------


def lateral_axis(skeleton: Skeleton) -> np.ndarray:
    """``(3,)`` horizontal unit vector toward the skeleton's left in its rest pose (world).

    The body frame's left (:func:`retarget.humanoid.label_skeleton`) for a humanoid, else from the joints whose
    names say left or right, else along the widest horizontal spread of the rest joints, else +X.
    """
    from retarget.humanoid import label_skeleton, parse_name

    pos = skeleton.rest_positions()
    labels = label_skeleton(skeleton)
    across = labels.left.copy() if labels.humanoid else np.zeros(3)
    if np.linalg.norm(across[[0, 2]]) < 1e-6:
        sides = np.array([parse_name(n).side for n in skeleton.names])
        if np.any(sides == "left") and np.any(sides == "right"):
            across = pos[sides == "left"].mean(axis=0) - pos[sides == "right"].mean(axis=0)
    across[1] = 0.0
    if np.linalg.norm(across) < 1e-6 and len(pos) > 1:
        flat = pos[:, [0, 2]] - pos[:, [0, 2]].mean(axis=0)
        _, s, vt = np.linalg.svd(flat, full_matrices=False)
        if s[0] > 1e-6:
            across = np.array([vt[0, 0], 0.0, vt[0, 1]])
    if np.linalg.norm(across) < 1e-6:
        across = np.array([1.0, 0.0, 0.0])
    return across / np.linalg.norm(across)


def _rotate(rotation: Sequence[float] | None, points: np.ndarray) -> np.ndarray:
    if rotation is None:
        return points
    from retarget.rotations import quat_rotate

    return quat_rotate(np.asarray(rotation, dtype=np.float64), points)


@dataclass
class _Figure:
    """One character in the scene: what is drawn and where it goes."""

    name: str
    animation: Animation
    meshes: tuple[SkinnedMesh, ...]
    color: tuple[int, ...]
    rotation: np.ndarray | None = None
    offset: np.ndarray | None = None
    skeleton: bool = True

    def points(self) -> np.ndarray:
        """``(F, J, 3)`` joint positions after the figure's rotation (before its offset)."""
        return _rotate(self.rotation, self.animation.world_positions())


def _place_side_by_side(figures: list[_Figure], left: np.ndarray, anchor: int = 0) -> None:
    """Offsets laying the figures out along ``left`` (the first one on the viewer's left when seen from the
    front), so that no two overlap on any frame; figure ``anchor`` keeps offset 0."""
    extents, heights = [], []
    for fig in figures:
        across = fig.points() @ left
        extents.append((float(across.min()), float(across.max())))
        heights.append(max(fig.animation.skeleton.height(), 0.1))
    gap = 0.4 * max(heights)
    shift, where = 0.0, []
    for k, (lo, _) in enumerate(extents):
        if k:
            shift += extents[k - 1][1] - lo + gap
        where.append(shift)
    for fig, w in zip(figures, where, strict=True):
        fig.offset = (w - where[anchor]) * left


def _scene_bounds(figures: list[_Figure]) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for fig in figures:
        p = fig.points() + fig.offset
        lo, hi = np.minimum(lo, p.reshape(-1, 3).min(axis=0)), np.maximum(hi, p.reshape(-1, 3).max(axis=0))
    return lo, hi


def _camera(lo: np.ndarray, hi: np.ndarray, left: np.ndarray, ground: float) -> tuple[np.ndarray, np.ndarray]:
    """Eye and look-at point of a three-quarter front view that frames the box ``lo``..``hi``."""
    forward = np.cross(left, UP)
    center = 0.5 * (lo + hi)
    look = center.copy()
    look[1] = ground + 0.3 * (hi[1] - ground)
    width = float(abs((hi - lo) @ left))
    depth = float(abs((hi - lo) @ forward))
    # far enough that the figures still fit across the view when they reach the near end of their path
    distance = 0.5 * depth + 0.95 * max(width, 1.5 * (hi[1] - ground))
    view = forward * np.cos(np.radians(15)) + left * np.sin(np.radians(15))
    eye = look + distance * view + UP * (0.18 * distance)
    return eye, look


def _spatial_view(lo: np.ndarray, hi: np.ndarray, left: np.ndarray, ground: float, name: str):
    import rerun.blueprint as rrb

    eye, look = _camera(lo, hi, left, ground)
    return rrb.Spatial3DView(
        origin="/world",
        name=name,
        background=rrb.Background(color=(34, 36, 40)),
        line_grid=rrb.LineGrid3D(visible=False),
        eye_controls=rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=eye, look_target=look, eye_up=UP),
    )


def _time_panel(fps: float):
    """The time panel on the frame timeline, looping the whole clip.

    rerun-sdk 0.45 removed ``play_state`` (the viewer starts playback by itself); older versions need it to play.
    """
    import inspect

    import rerun.blueprint as rrb

    options = {"timeline": FRAME, "fps": fps, "state": "collapsed", "loop_mode": "all"}
    if "play_state" in inspect.signature(rrb.TimePanel.__init__).parameters:
        options["play_state"] = "playing"
    return rrb.TimePanel(**options)


def _ground_height(figures: list[_Figure]) -> float:
    """The lowest rest-pose joint of any figure: where the ground is drawn."""
    return min(float(fig.animation.skeleton.rest_positions()[:, 1].min()) for fig in figures)


def _log_figures(rec, figures: list[_Figure], show_axes: bool) -> None:
    """Skeletons and meshes of every figure, and the ground under them."""
    rr = _rr()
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
                f"{base}/mesh/{_entity_name(mesh.name)}",
                fig.animation.skeleton,
                fig.animation,
                mesh,
                fig.offset,
                color=_lighter(fig.color, 0.45),
                rotation=fig.rotation,
            )
    lo, hi = _scene_bounds(figures)
    size = (hi[[0, 2]] - lo[[0, 2]]) + 2.0  # a metre beyond the figures' reach on every side
    log_ground(rec, "world/ground", size, _ground_height(figures), center=0.5 * (lo[[0, 2]] + hi[[0, 2]]))


# --- recordings ---------------------------------------------------------------------------------------------------


def _entity_name(name: str) -> str:
    """A name usable as one entity path part."""
    return re.sub(r"[^A-Za-z0-9_\-]", "_", name) or "_"


def check_rrd_path(path: str | os.PathLike, inputs: Sequence[str | os.PathLike] = ()) -> Path:
    """``path`` as a :class:`Path` if a recording can be written there (an ``.rrd`` in a writable folder,
    not one of ``inputs``), else an :class:`OutputError`; call it before long work."""
    return check_output_path(path, inputs, (".rrd",))


class _Sink:
    """Where a recording goes: an ``.rrd`` file (the temporary name :func:`_record` gives it) and/or a viewer."""

    def __init__(self, rrd_path: Path | None, spawn: bool, blueprint, name: str) -> None:
        rr = _rr()
        self.rec = rr.RecordingStream(APPLICATION_ID)
        sinks = []
        if rrd_path is not None:
            sinks.append(rr.FileSink(str(rrd_path)))
        if spawn:
            sinks.append(rr.GrpcSink(_viewer_url()))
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
    and joint-limit violation. Written atomically.
    """
    path = check_rrd_path(Path(path))
    target = result.animation
    meshes = tuple(target_meshes) or (preview_mesh(target.skeleton),)
    figures = [
        _Figure("source", result.source, (), SOURCE_COLOR, np.asarray(result.alignment.heading, dtype=np.float64)),
        _Figure("target", target, (), TARGET_COLOR),
        # rerun draws meshes opaque, so the skinned target stands apart from its skeleton and goals
        _Figure("target", target, meshes, TARGET_COLOR, skeleton=False),
    ]
    left = lateral_axis(target.skeleton)
    _place_side_by_side(figures, left, anchor=1)
    seconds = target.seconds
    names = list(result.effector_names) or [e["name"] for e in result.report["effectors"]]
    skel = target.skeleton

    def log(rec) -> None:
        _log_figures(rec, figures, show_axes)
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

    lo, hi = _scene_bounds(figures)
    spatial = _spatial_view(lo, hi, left, _ground_height(figures), "Source (blue) → target (orange)")
    robot = getattr(result, "qpos", None) is not None
    blueprint = _result_blueprint(spatial, target.fps, len(names), np.asarray(result.passes), robot)
    _record(path, False, blueprint, f"retarget {skel.prim_path or 'target'}", log)
    return path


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


def _result_blueprint(spatial, fps: float, effectors: int, passes: np.ndarray, robot: bool = False):
    import rerun.blueprint as rrb

    # with many effectors a legend would hide the lines; hovering a line names it
    legend = rrb.PlotLegend(corner="RightTop", visible=effectors <= LEGEND_SERIES)
    # the first frame may spend many more passes than the warm-started ones; keep those readable
    later = passes[1:] if len(passes) > 1 else passes
    passes_axis = rrb.ScalarAxis(range=(0.0, 1.15 * float(max(later.max(initial=1), 1))))
    plots = rrb.Vertical(
        rrb.Tabs(
            rrb.TimeSeriesView(
                origin="/plots/position_error_mm", name="Effector position error (mm)", plot_legend=legend
            ),
            rrb.TimeSeriesView(
                origin="/plots/orientation_error_deg", name="Effector orientation error (°)", plot_legend=legend
            ),
        ),
        rrb.TimeSeriesView(
            origin="/plots/passes", name="Solver passes", axis_y=passes_axis, plot_legend=rrb.PlotLegend(visible=False)
        ),
        rrb.TimeSeriesView(origin="/plots/violation_deg", name="Joint-limit violation (°)"),
        row_shares=[2, 1, 1],
    )
    if robot:  # the joint angles against their limits beside the solver's figures
        joints = rrb.Vertical(
            rrb.TimeSeriesView(origin="/plots/joint_range_fraction", plot_legend=rrb.PlotLegend(visible=False),
                               name="Joint angles in their ranges (0 = min, 1 = max)"),
            rrb.TimeSeriesView(origin="/plots/joint_angles_rad", name="Joint angles (rad)",
                               plot_legend=rrb.PlotLegend(visible=False)),
            name="Joints",
        )  # fmt: skip
        plots = rrb.Tabs(plots, joints, active_tab=0)
    return rrb.Blueprint(
        rrb.Horizontal(spatial, plots, column_shares=[3, 2]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        _time_panel(fps),
    )


def _load_figures(paths: Sequence[str | os.PathLike]) -> list[_Figure]:
    """Every skeleton of every file, with its meshes or a capsule preview; rest pose when not animated."""
    from retarget.io import load_all

    figures: list[_Figure] = []
    for path in paths:
        assets = load_all(path)
        for asset in assets:
            name = _entity_name(Path(path).stem)
            if len(assets) > 1:
                name += "/" + _entity_name(asset.skeleton.prim_path.rsplit("/", 1)[-1])
            taken = {fig.name for fig in figures}
            unique, n = name, 2
            while unique in taken:
                unique, n = f"{name}_{n}", n + 1
            anim = asset.animation or Animation.rest(asset.skeleton, 1, asset.info.time_codes_per_second)
            meshes = tuple(asset.meshes) or (preview_mesh(asset.skeleton),)
            figures.append(_Figure(unique, anim, meshes, FIGURE_COLORS[len(figures) % len(FIGURE_COLORS)]))
    return figures


def record_files(
    paths: Sequence[str | os.PathLike],
    rrd_path: str | os.PathLike | None = None,
    spawn: bool = False,
    *,
    show_axes: bool = False,
) -> Path | None:
    """Show every skeleton of the USD or BVH files ``paths`` side by side, each with its own skinned meshes
    or a capsule preview, in a viewer (``spawn``) and/or an ``.rrd`` file written atomically.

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
    _place_side_by_side(figures, left)
    lo, hi = _scene_bounds(figures)
    import rerun.blueprint as rrb

    title = ", ".join(Path(p).name for p in paths)
    blueprint = rrb.Blueprint(
        _spatial_view(lo, hi, left, _ground_height(figures), title),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        _time_panel(max(fig.animation.fps for fig in figures)),
    )
    if spawn:
        start_viewer()
    try:
        _record(out, spawn, blueprint, title, lambda rec: _log_figures(rec, figures, show_axes))
    except (RuntimeError, ConnectionError, OSError) as exc:
        if not spawn:
            raise
        reason = " ".join(str(exc).split())[:200]
        raise RetargetError(
            f"could not show the files in the rerun viewer on 127.0.0.1:{VIEWER_PORT} ({reason}); "
            f"without a display, write a recording with --rrd"
        ) from None
    return out


# --- the viewer ---------------------------------------------------------------------------------------------------

VIEWER_PORT = 9876


def _viewer_url(port: int = VIEWER_PORT) -> str:
    return f"rerun+http://127.0.0.1:{port}/proxy"


def rerun_executable() -> str:
    """Path of the ``rerun`` viewer binary shipped with rerun-sdk (or ``$RERUN_CLI_PATH``, or on ``PATH``)."""
    if "RERUN_CLI_PATH" in os.environ:
        return os.environ["RERUN_CLI_PATH"]
    try:
        import rerun_cli

        bundled = Path(rerun_cli.__file__).parent / ("rerun.exe" if sys.platform.startswith("win") else "rerun")
        if bundled.exists():
            return str(bundled)
    except ImportError:
        pass
    found = shutil.which("rerun")
    if found is None:
        raise RetargetError("the rerun viewer is not installed (pip install rerun-sdk)")
    return found


def viewer_env() -> dict[str, str]:
    """The environment to run the ``rerun`` binary in: the caller's, with its usage analytics off (``CI``)."""
    return {**os.environ, "CI": os.environ.get("CI", "1")}


def _listening(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.2)
        return s.connect_ex(("127.0.0.1", port)) == 0


VIEWER_SETTLE_SECONDS = 1.5
"""How long a newly started viewer must stay up after it listens before it is used (seconds)."""


def start_viewer(port: int = VIEWER_PORT, timeout: float = 20.0) -> None:
    """Make sure a rerun viewer listens on 127.0.0.1:``port``: reuse a running one, else start one (bound to
    127.0.0.1, analytics off) detached from this process, and wait until it accepts connections."""
    if _listening(port):
        return
    viewer = subprocess.Popen(
        [rerun_executable(), "--bind", "127.0.0.1", "--port", str(port), "--expect-data-soon"],
        env=viewer_env(),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    # rerun opens its port before its window: a viewer that cannot open one (no display) listens for a moment
    # and then exits, so it is trusted only once it has stayed up VIEWER_SETTLE_SECONDS after listening
    deadline = time.monotonic() + timeout
    listening_since = None
    while listening_since is None or time.monotonic() - listening_since < VIEWER_SETTLE_SECONDS:
        if viewer.poll() is not None:  # it ended: no display, most often
            hint = "" if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") else " (no display: use --rrd)"
            raise RetargetError(f"the rerun viewer exited with code {viewer.returncode} on starting{hint}")
        if listening_since is None and _listening(port):
            listening_since = time.monotonic()
        elif listening_since is None and time.monotonic() > deadline:
            viewer.kill()
            viewer.wait()
            raise RetargetError(f"the rerun viewer did not start listening on port {port} within {timeout:g} s")
        time.sleep(0.05)
