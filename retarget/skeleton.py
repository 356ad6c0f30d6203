"""The skeleton: joint names and paths, parents, rest pose, and forward kinematics for many frames.

Inside the library every length is in metres and the world is Y-up. A skeleton read from a file keeps what is
needed to go back: its ``meters_per_unit``, its ``up_axis`` and ``skeleton_to_world``, the transform from the
skeleton prim's space (in metres) to the library's world (prim transforms above the skeleton, then the up-axis
change).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from retarget.errors import SkeletonError
from retarget.rotations import matrix_to_quat, quat_identity, transform_from_parts, transform_points

POSE_CHUNK = 8192
"""Frames whose ``(J, 4, 4)`` transforms :func:`pose_in_chunks` holds at once: 8192 frames of 64 joints are 64 MB."""


def pose_in_chunks(num_frames: int, num_joints: int, transforms, chunk: int | None = None):
    """``(positions, rotations)``: ``(F, J, 3)`` joint positions and ``(F, J, 4)`` xyzw joint rotations from
    ``transforms(frames)`` (a slice of frames -> their ``(n, J, 4, 4)`` transforms), called ``chunk`` (default
    :data:`POSE_CHUNK`) frames at a time: a long clip's ``(F, J, 4, 4)`` are never all held (the same values, frame
    by frame)."""
    chunk = chunk or POSE_CHUNK
    positions, rotations = np.empty((num_frames, num_joints, 3)), np.empty((num_frames, num_joints, 4))
    for start in range(0, num_frames, chunk):
        part = slice(start, start + chunk)
        found = transforms(part)
        positions[part], rotations[part] = found[..., :3, 3], matrix_to_quat(found[..., :3, :3])
    return positions, rotations


Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
"""Rotation taking a Z-up frame into the library's Y-up frame: (x, y, z) -> (x, z, -y)."""


def up_axis_matrix(up_axis: str) -> np.ndarray:
    """4x4 rotation from a file's up axis ("Y" or "Z") into the library's Y-up world."""
    if up_axis.upper() == "Z":
        return Z_UP_TO_Y_UP.copy()
    if up_axis.upper() == "Y":
        return np.eye(4)
    raise SkeletonError(f"unsupported up axis {up_axis!r}: expected 'Y' or 'Z'")


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A joint hierarchy with its rest pose.

    Attributes:
        joint_paths: USD-style joint paths (``"Hips/Spine/Chest"``), parents before children.
        parents: ``(J,)`` int, the parent index of each joint, ``-1`` for roots; ``parents[j] < j``.
        rest_translations: ``(J, 3)`` rest local translations, metres.
        rest_rotations: ``(J, 4)`` rest local rotations, xyzw.
        skeleton_to_world: ``(4, 4)`` transform from skeleton space (metres) to the Y-up world (at the first time
            code; when the prims above are animated, :attr:`Animation.skeleton_to_world` holds it per frame).
        meters_per_unit: metres per unit of the skeleton's own values in its file, for writing back: the
            stage's ``metersPerUnit`` times any uniform scale of the prims above the skeleton (which
            ``skeleton_to_world`` then does not hold: it is a rotation and a translation).
        up_axis: the source file's up axis, ``"Y"`` or ``"Z"``.
        prim_path: the Skeleton prim's path in its file, if it came from one.
        joint_names: the joints' own names when they differ from the last components of their paths (a BVH
            name like ``mixamorig:Hips`` that is not a valid USD path element; UsdSkel's ``jointNames``).
    """

    joint_paths: tuple[str, ...]
    parents: np.ndarray
    rest_translations: np.ndarray
    rest_rotations: np.ndarray
    skeleton_to_world: np.ndarray = field(default_factory=lambda: np.eye(4))
    meters_per_unit: float = 1.0
    up_axis: str = "Y"
    prim_path: str = ""
    joint_names: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        paths = tuple(str(p) for p in self.joint_paths)
        object.__setattr__(self, "joint_paths", paths)
        parents = np.asarray(self.parents, dtype=np.int64).reshape(-1)
        n = len(paths)
        if n == 0:
            raise SkeletonError("a skeleton needs at least one joint")
        if len(parents) != n:
            raise SkeletonError(f"{n} joints but {len(parents)} parent indices")
        if np.any(parents >= np.arange(n)) or np.any(parents < -1):
            raise SkeletonError("parent indices must come before their children (topological order)")
        if len(set(paths)) != n:
            raise SkeletonError("joint paths must be unique")
        rt = np.asarray(self.rest_translations, dtype=np.float64).reshape(n, 3)
        rr = np.asarray(self.rest_rotations, dtype=np.float64).reshape(n, 4)
        if not (np.all(np.isfinite(rt)) and np.all(np.isfinite(rr))):
            raise SkeletonError("the rest pose holds NaN or infinite values")
        norms = np.linalg.norm(rr, axis=-1)
        if np.any(norms < 1e-6):
            raise SkeletonError("the rest pose holds a zero quaternion")
        rr = rr / norms[:, None]
        for name, arr in (("parents", parents), ("rest_translations", rt), ("rest_rotations", rr)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        m = np.asarray(self.skeleton_to_world, dtype=np.float64).reshape(4, 4).copy()
        m.setflags(write=False)
        object.__setattr__(self, "skeleton_to_world", m)
        object.__setattr__(self, "up_axis", self.up_axis.upper())
        if self.joint_names is not None:
            names = tuple(str(x) for x in self.joint_names)
            if len(names) != n:
                raise SkeletonError(f"{n} joints but {len(names)} joint names")
            object.__setattr__(self, "joint_names", None if names == self._path_names() else names)

    def _path_names(self) -> tuple[str, ...]:
        return tuple(p.rsplit("/", 1)[-1] for p in self.joint_paths)

    # --- names -------------------------------------------------------------------------------------------
    @property
    def num_joints(self) -> int:
        return len(self.joint_paths)

    @cached_property
    def names(self) -> tuple[str, ...]:
        """Each joint's name: ``joint_names`` when given, else the last component of its path."""
        return self.joint_names if self.joint_names is not None else self._path_names()

    def index(self, joint: str) -> int:
        """Index of a joint given by full path or by name (the name must be unique)."""
        if joint in self._path_index:
            return self._path_index[joint]
        hits = [i for i, n in enumerate(self.names) if n == joint]
        if len(hits) == 1:
            return hits[0]
        if len(hits) > 1:
            raise SkeletonError(f"joint name {joint!r} is ambiguous; use its path, one of "
                                f"{[self.joint_paths[i] for i in hits]}")  # fmt: skip
        raise SkeletonError(f"no joint {joint!r} in skeleton {self.prim_path or '(unnamed)'}")

    def has_joint(self, joint: str) -> bool:
        return joint in self._path_index or self.names.count(joint) == 1

    @cached_property
    def _path_index(self) -> dict[str, int]:
        return {p: i for i, p in enumerate(self.joint_paths)}

    @cached_property
    def children(self) -> tuple[tuple[int, ...], ...]:
        """Child indices of each joint."""
        kids: list[list[int]] = [[] for _ in range(self.num_joints)]
        for j, p in enumerate(self.parents):
            if p >= 0:
                kids[p].append(j)
        return tuple(tuple(k) for k in kids)

    @cached_property
    def depth(self) -> np.ndarray:
        """Number of ancestors of each joint."""
        d = np.zeros(self.num_joints, dtype=np.int64)
        for j, p in enumerate(self.parents):
            if p >= 0:
                d[j] = d[p] + 1
        return d

    @cached_property
    def _levels(self) -> tuple[np.ndarray, ...]:
        return tuple(np.flatnonzero(self.depth == k) for k in range(int(self.depth.max()) + 1))

    @cached_property
    def descendants(self) -> tuple[frozenset[int], ...]:
        """The joints below each joint (children, their children, ...)."""
        below: list[set[int]] = [set() for _ in range(self.num_joints)]
        for j in range(self.num_joints - 1, -1, -1):  # children come after their parents
            p = self.parents[j]
            if p >= 0:
                below[p] |= below[j] | {j}
        return tuple(frozenset(b) for b in below)

    def chain(self, joint: int, ancestor: int = -1) -> list[int]:
        """Joint indices from ``joint`` up to (and including) ``ancestor``, or to the root."""
        out = [joint]
        while out[-1] != ancestor and self.parents[out[-1]] >= 0:
            out.append(int(self.parents[out[-1]]))
        return out

    # --- kinematics --------------------------------------------------------------------------------------
    def forward_kinematics(self, translations: np.ndarray, rotations: np.ndarray, space: str = "world") -> np.ndarray:
        """Joint transforms from local poses.

        Args:
            translations: ``(..., J, 3)`` local translations, metres.
            rotations: ``(..., J, 4)`` local rotations, xyzw.
            space: ``"world"`` (the library's Y-up world) or ``"skeleton"`` (the skeleton prim's space).

        Returns:
            ``(..., J, 4, 4)`` column-vector transforms.
        """
        local = transform_from_parts(translations, rotations)
        out = np.empty_like(local)
        root = self._levels[0]
        if space == "world":
            out[..., root, :, :] = self.skeleton_to_world @ local[..., root, :, :]
        elif space == "skeleton":
            out[..., root, :, :] = local[..., root, :, :]
        else:
            raise ValueError(f"space must be 'world' or 'skeleton', got {space!r}")
        for level in self._levels[1:]:
            out[..., level, :, :] = out[..., self.parents[level], :, :] @ local[..., level, :, :]
        return out

    def world_pose(
        self, translations: np.ndarray, rotations: np.ndarray, space: str = "world", chunk: int | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`forward_kinematics` of ``(F, J, 3)`` (or ``(J, 3)``, every frame's) local translations and
        ``(F, J, 4)`` local rotations as ``(F, J, 3)`` joint positions, metres, and ``(F, J, 4)`` joint rotations,
        xyzw, computed ``chunk`` frames at a time (:func:`pose_in_chunks`)."""
        trans = np.asarray(translations)
        base = self._rigid_base(space)
        if base is not None:  # composed as quaternions: no (F, J, 4, 4) at all, so nothing to chunk
            return self.compose_pose(trans, np.asarray(rotations, dtype=np.float64), *base)

        def transforms(part: slice) -> np.ndarray:
            return self.forward_kinematics(trans[part] if trans.ndim == 3 else trans, rotations[part], space)

        return pose_in_chunks(len(rotations), self.num_joints, transforms, chunk)

    def _rigid_base(self, space: str) -> tuple[np.ndarray, np.ndarray] | None:
        """``(rotation (4,) xyzw, translation (3,))`` the roots are placed by in ``space`` when that is a rotation
        and a translation (always in skeleton space; in the world unless the prims above scale or shear), else
        ``None``."""
        if space == "skeleton":
            return np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3)
        if space != "world":
            raise ValueError(f"space must be 'world' or 'skeleton', got {space!r}")
        m = np.asarray(self.skeleton_to_world, dtype=np.float64)
        r = m[:3, :3]
        if not (np.allclose(r.T @ r, np.eye(3), rtol=0.0, atol=1e-12) and np.linalg.det(r) > 0
                and np.array_equal(m[3], [0.0, 0.0, 0.0, 1.0])):  # fmt: skip
            return None
        return matrix_to_quat(r), m[:3, 3].copy()

    def compose_pose(
        self, translations: np.ndarray, rotations: np.ndarray, base_rotation: np.ndarray, base_translation: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics on quaternions (compiled: :mod:`retarget.fk_kernel`), every frame at once:
        ``(F, J, 3)`` joint positions (metres) and ``(F, J, 4)`` unit xyzw rotations (``w >= 0``, as
        :func:`matrix_to_quat` gives them) from ``(F, J, 3)`` (or ``(J, 3)``) local translations and ``(F, J, 4)``
        unit local rotations, the roots placed by the rigid ``base_rotation`` (4,) and ``base_translation`` (3,).
        The same values as :meth:`forward_kinematics` to rounding (about 1e-15)."""
        from retarget.fk_kernel import compose

        f = len(rotations)
        trans = np.ascontiguousarray(np.broadcast_to(translations, (f, self.num_joints, 3)), dtype=np.float64)
        rots = np.ascontiguousarray(rotations, dtype=np.float64)
        pos, rot = np.empty((f, self.num_joints, 3)), np.empty((f, self.num_joints, 4))
        compose(self.parents.astype(np.int64), trans, rots, np.asarray(base_rotation, dtype=np.float64),
                np.asarray(base_translation, dtype=np.float64), pos, rot)  # fmt: skip
        return pos, rot

    def rest_transforms(self, space: str = "world") -> np.ndarray:
        """``(J, 4, 4)`` rest-pose joint transforms."""
        return self.forward_kinematics(self.rest_translations, self.rest_rotations, space)

    def rest_positions(self, space: str = "world") -> np.ndarray:
        """``(J, 3)`` rest-pose joint positions, metres."""
        return self.rest_transforms(space)[:, :3, 3]

    def to_world(self, points: np.ndarray) -> np.ndarray:
        """Points in skeleton space to the world."""
        return transform_points(self.skeleton_to_world, points)

    @cached_property
    def bone_lengths(self) -> np.ndarray:
        """``(J,)`` distance of each joint from its parent in the rest pose (0 for roots), metres."""
        return np.linalg.norm(np.where(self.parents[:, None] >= 0, self.rest_translations, 0.0), axis=-1)

    def height(self) -> float:
        """Vertical extent of the rest pose in the world, metres."""
        y = self.rest_positions()[:, 1]
        return float(y.max() - y.min())

    @staticmethod
    def from_offsets(
        names: list[str], parents: list[int], offsets: np.ndarray, rotations: np.ndarray | None = None
    ) -> Skeleton:
        """A skeleton from joint names, parent indices and local offsets (metres), paths built from names."""
        paths: list[str] = []
        for name, p in zip(names, parents, strict=True):
            paths.append(name if p < 0 else f"{paths[p]}/{name}")
        rot = quat_identity((len(names),)) if rotations is None else rotations
        return Skeleton(tuple(paths), np.asarray(parents), np.asarray(offsets, dtype=np.float64), rot)
