"""A skinned mesh: geometry bound to a skeleton's joints, and linear blend skinning for many frames.

:class:`SkinnedMesh` holds the geometry and its weights; :func:`skinned_vertices` and :func:`skinned_normals`
pose it over a whole clip in bounded memory, :func:`rest_normals` gives its rest vertex normals and
:func:`rigid_parts` cuts a rigidly bound mesh into one piece per joint (the viewer sends such a mesh as one
transform per joint and frame, :func:`retarget.viz.log.log_mesh`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from retarget.animation import Animation
    from retarget.skeleton import Skeleton

SKIN_CHUNK_BYTES = 64 * 2**20
"""Memory budget of one batch of frames while skinning a mesh."""


@dataclass(frozen=True, eq=False)
class SkinnedMesh:
    """A polygon mesh with per-vertex joint influences.

    Attributes:
        name: prim name (``"Body"``).
        points: ``(V, 3)`` rest positions in the skeleton's space, metres (the geomBindTransform applied).
        face_vertex_counts: ``(P,)`` vertices per face.
        face_vertex_indices: ``(sum(counts),)`` vertex indices of each face.
        joint_indices: ``(V, K)`` indices into the skeleton's joint order.
        joint_weights: ``(V, K)`` weights, each row summing to 1.
    """

    name: str
    points: np.ndarray
    face_vertex_counts: np.ndarray
    face_vertex_indices: np.ndarray
    joint_indices: np.ndarray
    joint_weights: np.ndarray

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=np.float64).reshape(-1, 3)
        ji = np.asarray(self.joint_indices, dtype=np.int64)
        jw = np.asarray(self.joint_weights, dtype=np.float64)
        if ji.ndim == 1:
            ji, jw = ji[:, None], jw[:, None]
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "face_vertex_counts", np.asarray(self.face_vertex_counts, dtype=np.int64))
        object.__setattr__(self, "face_vertex_indices", np.asarray(self.face_vertex_indices, dtype=np.int64))
        object.__setattr__(self, "joint_indices", ji.reshape(len(pts), -1))
        object.__setattr__(self, "joint_weights", jw.reshape(len(pts), -1))

    @property
    def triangles(self) -> np.ndarray:
        """``(T, 3)`` vertex indices, polygons fan-triangulated."""
        counts = self.face_vertex_counts
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        n_tri = np.maximum(counts - 2, 0)
        first = np.repeat(starts, n_tri)
        k = np.arange(n_tri.sum()) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri)
        idx = self.face_vertex_indices
        return np.stack([idx[first], idx[first + k + 1], idx[first + k + 2]], axis=-1)

    def skin(self, bind_transforms: np.ndarray, joint_transforms: np.ndarray) -> np.ndarray:
        """Linear blend skinning.

        Args:
            bind_transforms: ``(J, 4, 4)`` joint transforms the mesh was bound at (skeleton space).
            joint_transforms: ``(..., J, 4, 4)`` posed joint transforms in the space wanted for the output.

        Returns:
            ``(..., V, 3)`` skinned vertex positions.
        """
        skinning = joint_transforms @ np.linalg.inv(bind_transforms)  # (..., J, 4, 4)
        j = skinning.shape[-3]
        # blend the 3x4 matrices with a dense (V, J) weight matrix: one matmul instead of a (V, K) gather
        dense = np.zeros((len(self.points), j))
        np.add.at(dense, (np.arange(len(self.points))[:, None], self.joint_indices), self.joint_weights)
        m = (dense @ skinning[..., :3, :].reshape(*skinning.shape[:-2], 12)).reshape(*skinning.shape[:-3], -1, 3, 4)
        return np.einsum("...vij,vj->...vi", m[..., :3], self.points) + m[..., 3]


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
