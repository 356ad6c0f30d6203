"""A skinned mesh: geometry bound to a skeleton's joints, and linear blend skinning for many frames."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
