"""A preview skin for skeletons that have no mesh: one capsule around every bone of the rest pose.

Each bone from a joint ``p`` to its child ``c`` gets a capsule whose two hemispheres are centred on ``p`` and
``c``; a joint without children gets a short capsule continuing its parent bone (a hand, a head, a toe). The
capsule follows ``p``, the joint whose rotation swings the bone. With ``blend > 0`` the vertices near either
end share their weight with the joint across that end, reaching 1/2 at the joint itself, so neighbouring
capsules bend together instead of cracking open:

.. math:: w_{c}(t) = \\tfrac12\\,S\\!\\left(\\frac{t - (1 - b)}{b}\\right), \\qquad
          w_{\\mathrm{parent}(p)}(t) = \\tfrac12\\,S\\!\\left(\\frac{b - t}{b}\\right)

where ``t`` is the vertex's position along the bone (0 at ``p``, 1 at ``c``), ``b`` the blend fraction and
``S`` the clamped smoothstep. Points are in the skeleton's space, metres, bound at the rest pose, so

>>> mesh = capsule_mesh(skeleton)
>>> world = mesh.skin(skeleton.rest_transforms("skeleton"), animation.world_transforms("world"))  # (F, V, 3)
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from retarget.mesh import SkinnedMesh
from retarget.rotations import quat_between, quat_to_matrix
from retarget.skeleton import Skeleton

_EPS = 1e-9
_WEIGHT_DIGITS = 6
"""Decimal places of the blend weights (the files store them rounded)."""


def capsule_mesh(
    skeleton: Skeleton,
    radius: float | None = None,
    *,
    radii: Mapping[str, float] | None = None,
    thickness: float = 0.028,
    blend: float = 0.25,
    leaf_length: float = 0.5,
    count: tuple[int, int] = (8, 12),
    name: str = "Body",
) -> SkinnedMesh:
    """Capsules around every bone of ``skeleton``'s rest pose, skinned to its joints.

    Args:
        skeleton: the skeleton; its rest pose in skeleton space gives the bones.
        radius: one radius for every capsule, metres; ``None`` sizes each capsule from the skeleton's height
            and from how many joints hang below the bone (a spine is thicker than a forearm).
        radii: radius overrides in metres keyed by joint name, for the capsules that joint drives.
        thickness: with ``radius=None``, the radius of a capsule with nothing below it, as a fraction of the
            skeleton's height; a bone carrying ``n`` joints gets ``(1 + n) ** 0.25`` times that.
        blend: fraction of each bone's length over which its weights blend into the neighbouring joint,
            in ``[0, 0.5]``; 0 binds every vertex rigidly to one joint (one influence per vertex).
        leaf_length: length of a childless joint's capsule, as a fraction of its parent bone; 0 makes a ball.
        count: ``(latitude, longitude)`` resolution of each capsule (see :func:`_capsule`).
        name: the mesh prim's name.

    Returns:
        A :class:`SkinnedMesh` with points ``(V, 3)`` in skeleton space (metres), triangles, and ``(V, 2)``
        joint indices and weights (``(V, 1)`` when ``blend == 0``).
    """
    if not 0.0 <= blend <= 0.5:
        raise ValueError(f"blend must be in [0, 0.5], got {blend}")
    if leaf_length < 0:
        raise ValueError(f"leaf_length must be >= 0, got {leaf_length}")
    radii = dict(radii or {})
    unknown = sorted(set(radii) - set(skeleton.names))
    if unknown:
        raise ValueError(f"radii name joints not in the skeleton: {', '.join(unknown)}")

    start, end, owner, after, before, below = _segments(skeleton, leaf_length)
    size = _size(skeleton)
    if radius is None:
        r = size * thickness * (1.0 + below) ** 0.25
    else:
        r = np.full(len(owner), float(radius))
    for joint, value in radii.items():
        r[owner == skeleton.index(joint)] = value
    if np.any(r <= 0):
        raise ValueError("capsule radii must be positive")

    axis = end - start
    length = np.linalg.norm(axis, axis=-1)
    rings = _ring_positions(blend)
    point_parts, face_parts, offset = [], [], 0
    for a, b, d, rad in zip(start, end, length, r, strict=True):
        verts, tris = _capsule(float(d), float(rad), rings if d > _EPS else (), count)
        direction = (b - a) / d if d > _EPS else np.array([0.0, 0.0, 1.0])
        turn = quat_to_matrix(quat_between(np.array([0.0, 0.0, 1.0]), direction))
        point_parts.append(verts @ turn.T + 0.5 * (a + b))
        face_parts.append(tris + offset)
        offset += len(verts)
    points = np.concatenate(point_parts)
    faces = np.concatenate(face_parts)
    segment = np.repeat(np.arange(len(point_parts)), [len(p) for p in point_parts])

    # Position of each vertex along its bone: 0 at the driving joint, 1 at the child.
    t = np.einsum("vi,vi->v", points - start[segment], axis[segment]) / np.maximum(length[segment] ** 2, _EPS)
    if blend > 0:
        toward_after = np.where(after[segment] >= 0, 0.5 * _smoothstep((t - (1.0 - blend)) / blend), 0.0)
        toward_before = np.where(before[segment] >= 0, 0.5 * _smoothstep((blend - t) / blend), 0.0)
        mine = owner[segment]
        partner = np.where(toward_after > 0, after[segment], np.where(toward_before > 0, before[segment], mine))
        # weights are written rounded; a vertex whose share rounds to 0 keeps its own joint in both slots, so
        # the file does not depend on which joint a float-noise share (1e-30) happened to name
        weight = np.round(toward_after + toward_before, _WEIGHT_DIGITS)
        partner = np.where(weight > 0.0, partner, mine)
        indices = np.stack([mine, partner], axis=-1)
        weights = np.stack([1.0 - weight, weight], axis=-1)
    else:
        indices = owner[segment][:, None]
        weights = np.ones((len(points), 1))
    return SkinnedMesh(name, points, np.full(len(faces), 3), faces.reshape(-1), indices, weights)


def _ring_positions(blend: float) -> tuple[float, ...]:
    """Where along a bone (0 to 1) to put extra rings of vertices, so the weights can fall from 1/2 at a joint
    to 0 within ``blend`` of it and the middle of the bone stays rigid."""
    if blend <= 0:
        return ()
    return tuple(sorted({0.5 * blend, blend, 1.0 - blend, 1.0 - 0.5 * blend}))


def _capsule(length: float, radius: float, rings: tuple[float, ...], count: tuple[int, int]):
    """A capsule along +Z centred on the origin, hemispheres centred at ``z = +-length/2``, with extra rings at
    the fractions ``rings`` of its length: ``(points (V, 3), triangles (T, 3))``.

    ``count = (latitude, longitude)``: each hemisphere has ``latitude / 2`` rings of ``longitude`` vertices from its
    pole to the equator (both rounded up to even). Built here rather than with trimesh, so the vertex layout (and
    the sample files written from it) is the same with every trimesh version.
    """
    lat = count[0] + count[0] % 2
    theta = np.concatenate([np.linspace(-np.pi / 2, 0.0, lat // 2 + 1), np.linspace(0.0, np.pi / 2, lat // 2 + 1)])
    cap = np.column_stack([np.cos(theta), np.sin(theta)]) * radius
    half = len(cap) // 2
    cap[:half, 1] -= 0.5 * length
    cap[half:, 1] += 0.5 * length
    middle = np.column_stack([np.full(len(rings), radius), (np.asarray(rings, dtype=np.float64) - 0.5) * length])
    # the two equators coincide when the capsule has no length: keep one
    lower, upper = cap[:half], cap[half + 1 :] if length <= _EPS and not rings else cap[half:]
    return _revolve(np.concatenate([lower, middle, upper]), count[1] + count[1] % 2)


def _revolve(profile: np.ndarray, sections: int) -> tuple[np.ndarray, np.ndarray]:
    """Revolve a ``(N, 2)`` profile of ``(radius, z)``, from the bottom pole (radius 0) to the top pole, about +Z
    into ``sections`` segments: ``(points (V, 3), triangles (T, 3))``, one vertex at each pole, outward normals."""
    rings = profile[1:-1]
    angle = np.arange(sections) * (2.0 * np.pi / sections)
    ring_points = np.stack(
        [rings[:, :1] * np.cos(angle), rings[:, :1] * np.sin(angle), np.repeat(rings[:, 1:], sections, axis=1)],
        axis=-1,
    ).reshape(-1, 3)
    bottom, top = np.array([[0.0, 0.0, profile[0, 1]]]), np.array([[0.0, 0.0, profile[-1, 1]]])
    points = np.concatenate([bottom, ring_points, top])
    k = np.arange(sections)
    nxt = (k + 1) % sections
    n_rings, top_index = len(rings), len(points) - 1
    tris = [np.column_stack([np.zeros(sections, dtype=np.int64), 1 + nxt, 1 + k])]
    for i in range(n_rings - 1):
        a, b = 1 + i * sections, 1 + (i + 1) * sections
        tris.append(np.column_stack([a + k, a + nxt, b + nxt]))
        tris.append(np.column_stack([a + k, b + nxt, b + k]))
    last = 1 + (n_rings - 1) * sections
    tris.append(np.column_stack([last + k, last + nxt, np.full(sections, top_index)]))
    return points, np.concatenate(tris).astype(np.int64)


def _segments(skeleton: Skeleton, leaf_length: float):
    """The bones as segments in skeleton space.

    Returns ``start``, ``end`` (S, 3); the driving joint ``owner``; the joint across the far end (``after``)
    and across the near end (``before``), -1 where there is none; and the number of joints below each bone.
    """
    pos = skeleton.rest_positions(space="skeleton")
    parents = skeleton.parents
    subtree = np.ones(skeleton.num_joints, dtype=np.int64)
    for j in range(skeleton.num_joints - 1, 0, -1):
        if parents[j] >= 0:
            subtree[parents[j]] += subtree[j]
    bones = np.flatnonzero((parents >= 0) & (skeleton.bone_lengths > _EPS))
    leaves = np.array([j for j in range(skeleton.num_joints) if not skeleton.children[j]], dtype=np.int64)

    leaf_dir = np.array([_leaf_direction(skeleton, pos, j) for j in leaves]).reshape(-1, 3)
    parent_len = np.array([_parent_bone_length(skeleton, j) for j in leaves])
    leaf_end = pos[leaves] + leaf_dir * (leaf_length * parent_len)[:, None]
    leaf_is_ball = leaf_length * parent_len <= _EPS

    start = np.concatenate([pos[parents[bones]], pos[leaves]])
    end = np.concatenate([pos[bones], leaf_end])
    owner = np.concatenate([parents[bones], leaves])
    after = np.concatenate([bones, np.full(len(leaves), -1)])
    before = np.concatenate([parents[parents[bones]], np.where(leaf_is_ball, -1, parents[leaves])])
    below = np.concatenate([subtree[bones], np.zeros(len(leaves), dtype=np.int64)])
    return start, end, owner, after, before, below


def _leaf_direction(skeleton: Skeleton, pos: np.ndarray, joint: int) -> np.ndarray:
    """The direction of the nearest non-zero bone above ``joint``, else the world's up in skeleton space."""
    j = joint
    while skeleton.parents[j] >= 0:
        j = skeleton.parents[j]
        d = pos[joint] - pos[j]
        if np.linalg.norm(d) > _EPS:
            return d / np.linalg.norm(d)
    up = skeleton.skeleton_to_world[:3, :3].T @ np.array([0.0, 1.0, 0.0])
    return up / np.linalg.norm(up)


def _parent_bone_length(skeleton: Skeleton, joint: int) -> float:
    """Length of the nearest non-zero bone at or above ``joint``; 0 for a lone root."""
    j = joint
    while skeleton.parents[j] >= 0:
        if skeleton.bone_lengths[j] > _EPS:
            return float(skeleton.bone_lengths[j])
        j = skeleton.parents[j]
    return 0.0


def _size(skeleton: Skeleton) -> float:
    """The skeleton's height in the world, or its largest extent when it lies flat, metres."""
    height = skeleton.height()
    if height > _EPS:
        return height
    pos = skeleton.rest_positions()
    extent = float(np.max(pos.max(axis=0) - pos.min(axis=0)))
    return extent if extent > _EPS else 1.0


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)
