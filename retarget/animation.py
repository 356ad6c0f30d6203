"""An animation: a skeleton plus per-frame local poses and their time codes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from retarget.errors import InputError
from retarget.rotations import matrix_to_quat, quat_slerp, quat_to_matrix
from retarget.skeleton import Skeleton, pose_in_chunks

MAX_FPS = 10_000.0
"""The highest frame rate :meth:`Animation.resample` makes (mocap runs at 30 to 1,000 frames per second)."""
MAX_FRAMES = 10_000_000
"""The most frames :meth:`Animation.resample` makes (a day at 120 frames per second)."""
KEEP_WORLD_BYTES = 256 * 2**20
""":meth:`Animation.world_transforms` keeps its result (for the next call) up to this size, bytes: a long clip's
transforms are computed on each call instead, as they are not kept beside the clip."""


def _is_float32(a) -> bool:
    return isinstance(a, np.ndarray) and a.dtype == np.float32


@dataclass(frozen=True, eq=False)
class Animation:
    """Local joint poses over frames.

    Attributes:
        skeleton: the joints being animated.
        translations: ``(F, J, 3)`` local translations, metres.
        rotations: ``(F, J, 4)`` local rotations, xyzw, unit.

        Both are float64, or float32 when given so (a long clip's output, :mod:`retarget.pipeline`, held in the
        precision USD stores it in); unit to float32's precision, they are not normalised again.
        time_codes: ``(F,)`` USD time codes of the frames.
        time_codes_per_second: how many time codes make a second.
        scales: ``(F, J, 3)`` local scales, or ``None`` for unit scale.
        skeleton_to_world: ``(F, 4, 4)`` column-vector transform from skeleton space (metres) to the Y-up world
            at each frame, when the prims above the skeleton (or the skeleton prim itself) are animated; ``None``
            when it is the skeleton's fixed :attr:`Skeleton.skeleton_to_world`. :meth:`world_transforms` applies
            it; the skeleton's rest pose stays in its fixed placement.
    """

    skeleton: Skeleton
    translations: np.ndarray
    rotations: np.ndarray
    time_codes: np.ndarray
    time_codes_per_second: float = 24.0
    scales: np.ndarray | None = None
    skeleton_to_world: np.ndarray | None = None

    def __post_init__(self) -> None:
        j = self.skeleton.num_joints
        single = _is_float32(self.translations) and _is_float32(self.rotations)
        t = np.asarray(self.translations, dtype=np.float32 if single else np.float64)
        r = np.asarray(self.rotations, dtype=t.dtype)
        if t.ndim != 3 or t.shape[1:] != (j, 3):
            raise InputError(f"translations must be (F, {j}, 3), got {t.shape}")
        if r.shape != (*t.shape[:2], 4):
            raise InputError(f"rotations must be {(*t.shape[:2], 4)}, got {r.shape}")
        if len(t) == 0:
            raise InputError("an animation needs at least one frame")
        tc = np.asarray(self.time_codes, dtype=np.float64).reshape(-1)
        if len(tc) != len(t):
            raise InputError(f"{len(t)} frames but {len(tc)} time codes")
        finite = np.isfinite(t.sum()) and np.isfinite(r.sum())  # cheap; a huge sum falls back to the exact test
        if not finite and not (np.all(np.isfinite(t)) and np.all(np.isfinite(r))):
            bad = np.flatnonzero(~(np.isfinite(t).all(axis=(1, 2)) & np.isfinite(r).all(axis=(1, 2))))
            raise InputError(f"the animation holds NaN or infinite values (first at frame {bad[0]})")
        norms = np.einsum("...i,...i->...", r, r)  # no (F, J, 4) temporary
        np.sqrt(norms, out=norms)
        if np.any(norms < 1e-6):
            f, k = np.argwhere(norms < 1e-6)[0]
            raise InputError(f"zero quaternion at frame {f}, joint {self.skeleton.joint_paths[k]!r}")
        norms -= 1.0
        if np.abs(norms, out=norms).max() > (1e-6 if single else 1e-12):  # not unit already (a unit clip is not copied)
            r = r / np.sqrt(np.einsum("...i,...i->...", r, r))[..., None]
        if not self.time_codes_per_second > 0:
            raise InputError(f"timeCodesPerSecond must be positive, got {self.time_codes_per_second}")
        object.__setattr__(self, "translations", t)
        object.__setattr__(self, "rotations", r)
        object.__setattr__(self, "time_codes", tc)
        object.__setattr__(self, "time_codes_per_second", float(self.time_codes_per_second))
        if self.scales is not None:
            object.__setattr__(self, "scales", np.asarray(self.scales, dtype=np.float64).reshape(t.shape))
        if self.skeleton_to_world is not None:
            m = np.asarray(self.skeleton_to_world, dtype=np.float64)
            if m.shape != (len(t), 4, 4):
                raise InputError(f"skeleton_to_world must be ({len(t)}, 4, 4), got {m.shape}")
            if not np.all(np.isfinite(m)):
                raise InputError("the transforms above the skeleton hold NaN or infinite values")
            object.__setattr__(self, "skeleton_to_world", m)

    @property
    def num_frames(self) -> int:
        return len(self.translations)

    @property
    def fps(self) -> float:
        """Frames per second, from the spacing of the time codes."""
        if self.num_frames < 2:
            return self.time_codes_per_second
        step = float(np.median(np.diff(self.time_codes)))
        return self.time_codes_per_second / step if step > 0 else self.time_codes_per_second

    @property
    def seconds(self) -> np.ndarray:
        """``(F,)`` time of each frame in seconds from the first."""
        return (self.time_codes - self.time_codes[0]) / self.time_codes_per_second

    def world_transforms(self, space: str = "world") -> np.ndarray:
        """``(F, J, 4, 4)`` joint transforms (see :meth:`Skeleton.forward_kinematics`); in ``"world"`` space
        through the per-frame :attr:`skeleton_to_world` when there is one. Computed once per space (the reference
        pose, the goals and the report all ask for the source's) up to :data:`KEEP_WORLD_BYTES`; each call
        returns its own copy."""
        found, kept = self._world(space)
        return found.copy() if kept else found

    def world_positions(self, space: str = "world") -> np.ndarray:
        """``(F, J, 3)`` joint positions, metres (a long clip's computed in chunks, :meth:`world_pose`)."""
        if self._chunked(space) or self._composed(space):
            return self.world_pose(space)[0]
        found, kept = self._world(space)
        return found[..., :3, 3].copy() if kept else found[..., :3, 3]

    def world_pose(self, space: str = "world", chunk: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(positions, rotations)``: ``(F, J, 3)`` joint positions, metres, and ``(F, J, 4)`` joint rotations,
        xyzw, in ``space`` (see :meth:`world_transforms`). A clip whose transforms :meth:`world_transforms` keeps
        (or would keep) gets them from there; a longer one is computed ``chunk`` frames at a time
        (:func:`retarget.skeleton.pose_in_chunks`), never holding all of its ``(F, J, 4, 4)`` transforms."""
        if self._composed(space):
            return self.skeleton.world_pose(self.translations, self.rotations, space)
        if not self._chunked(space):
            found, _ = self._world(space)
            return found[..., :3, 3].copy(), matrix_to_quat(found[..., :3, :3])
        # each chunk's transforms kept, if at all, by its own short-lived Animation
        return pose_in_chunks(self.num_frames, self.skeleton.num_joints, lambda part: self.at(part)._world(space)[0],
                              chunk)  # fmt: skip

    def _composed(self, space: str) -> bool:
        """Whether this clip's pose in ``space`` is composed as quaternions (:meth:`Skeleton.world_pose`): no
        transforms kept and no per-frame :attr:`skeleton_to_world`."""
        return space not in self.__dict__.get("_kept_world", {}) and (
            space != "world" or self.skeleton_to_world is None
        )

    def _chunked(self, space: str) -> bool:
        """Whether this clip's transforms in ``space`` are too many to keep (and none are kept)."""
        kept = self.__dict__.get("_kept_world", {})
        return space not in kept and self.num_frames * self.skeleton.num_joints * 128 > KEEP_WORLD_BYTES

    def _world(self, space: str) -> tuple[np.ndarray, bool]:
        """The ``(F, J, 4, 4)`` transforms and whether they are the kept ones (never to be changed in place)."""
        kept = self.__dict__.setdefault("_kept_world", {})
        if space in kept:
            return kept[space], True
        if space != "world" or self.skeleton_to_world is None:
            found = self.skeleton.forward_kinematics(self.translations, self.rotations, space)
        else:
            local = self.skeleton.forward_kinematics(self.translations, self.rotations, "skeleton")
            found = self.skeleton_to_world[:, None] @ local
        if found.nbytes > KEEP_WORLD_BYTES:
            return found, False
        kept[space] = found
        return found, True

    def in_memory(self) -> Animation:
        """This clip with its poses held (itself; a long BVH held as its motion table,
        :class:`retarget.io.bvh.MotionTable`, decodes them)."""
        return self

    def frames(self, start: int | None = None, stop: int | None = None) -> Animation:
        """The frames ``start:stop`` (Python slice semantics)."""
        s = slice(start, stop)
        if len(range(*s.indices(self.num_frames))) == 0:
            raise InputError(f"--frames {start}:{stop} is empty for a {self.num_frames}-frame clip")
        return self.at(s)

    def at(self, frames: slice | np.ndarray) -> Animation:
        """The frames picked by a slice or an index array (every per-frame array, time codes included)."""
        return self._with(
            self.time_codes[frames],
            self.translations[frames],
            self.rotations[frames],
            *(None if a is None else a[frames] for a in (self.scales, self.skeleton_to_world)),
        )

    def _with(self, time_codes, translations, rotations, scales, to_world, time_codes_per_second=None) -> Animation:
        return Animation(self.skeleton, translations, rotations, time_codes,
                         time_codes_per_second or self.time_codes_per_second, scales, to_world)  # fmt: skip

    def resample(self, fps: float) -> Animation:
        """The clip at ``fps`` frames per second over the same span of seconds, as UsdSkel interpolates
        between samples: translations and scales linearly, rotations by slerp (the shorter arc), held past the
        ends. The result has ``time_codes_per_second = fps`` and one time code per frame, starting at the
        first frame's time in seconds times ``fps``. A per-frame :attr:`skeleton_to_world` is interpolated as
        a translation (linearly), a rotation (slerp) and a uniform scale (linearly); a shear or non-uniform
        scale above the skeleton is not kept between samples."""
        if not 0 < fps <= MAX_FPS:
            raise InputError(f"the frame rate must be above 0 and at most {MAX_FPS:g} frames per second, got {fps}")
        start = self.time_codes[0] / self.time_codes_per_second
        span = (self.time_codes[-1] - self.time_codes[0]) / self.time_codes_per_second
        if span * fps > MAX_FRAMES:
            raise InputError(f"{fps:g} frames per second over the clip's {span:g} s is over {MAX_FRAMES:,} frames")
        new_codes = start * fps + np.arange(int(np.floor(span * fps + 1e-6)) + 1)
        where = new_codes / fps * self.time_codes_per_second
        k = np.clip(np.searchsorted(self.time_codes, where, side="right") - 1, 0, self.num_frames - 1)
        k1 = np.minimum(k + 1, self.num_frames - 1)
        gap = self.time_codes[k1] - self.time_codes[k]
        w = np.clip(np.where(gap > 0, (where - self.time_codes[k]) / np.where(gap > 0, gap, 1.0), 0.0), 0.0, 1.0)

        def lerp(a):
            return None if a is None else a[k] + w.reshape(-1, *([1] * (a.ndim - 1))) * (a[k1] - a[k])

        rots = quat_slerp(self.rotations[k], self.rotations[k1], w[:, None])
        to_world = lerp(self.skeleton_to_world)
        if to_world is not None:
            m = self.skeleton_to_world[:, :3, :3]
            size = np.cbrt(np.linalg.det(m))
            turn = quat_slerp(*(matrix_to_quat(m[i] / size[i, None, None]) for i in (k, k1)), w)
            to_world[:, :3, :3] = quat_to_matrix(turn) * lerp(size)[:, None, None]
        return self._with(new_codes, lerp(self.translations), rots, lerp(self.scales), to_world, fps)

    def starting_at(self, time_code: float = 0.0) -> Animation:
        """The same frames with every time code moved so that the first is ``time_code``."""
        return self._with(self.time_codes - self.time_codes[0] + time_code, self.translations, self.rotations,
                          self.scales, self.skeleton_to_world)  # fmt: skip

    @staticmethod
    def rest(skeleton: Skeleton, num_frames: int = 1, time_codes_per_second: float = 24.0) -> Animation:
        """The rest pose held for ``num_frames`` frames."""
        t = np.broadcast_to(skeleton.rest_translations, (num_frames, skeleton.num_joints, 3))
        r = np.broadcast_to(skeleton.rest_rotations, (num_frames, skeleton.num_joints, 4))
        return Animation(skeleton, t, r, np.arange(num_frames, dtype=np.float64), time_codes_per_second)
