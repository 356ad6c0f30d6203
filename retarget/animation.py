"""An animation: a skeleton plus per-frame local poses and their time codes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from retarget.errors import InputError
from retarget.skeleton import Skeleton


@dataclass(frozen=True, eq=False)
class Animation:
    """Local joint poses over frames.

    Attributes:
        skeleton: the joints being animated.
        translations: ``(F, J, 3)`` local translations, metres.
        rotations: ``(F, J, 4)`` local rotations, xyzw, unit.
        time_codes: ``(F,)`` USD time codes of the frames.
        time_codes_per_second: how many time codes make a second.
        scales: ``(F, J, 3)`` local scales, or ``None`` for unit scale.
    """

    skeleton: Skeleton
    translations: np.ndarray
    rotations: np.ndarray
    time_codes: np.ndarray
    time_codes_per_second: float = 24.0
    scales: np.ndarray | None = None

    def __post_init__(self) -> None:
        j = self.skeleton.num_joints
        t = np.asarray(self.translations, dtype=np.float64)
        r = np.asarray(self.rotations, dtype=np.float64)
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
        if np.abs(norms, out=norms).max() > 1e-12:  # not unit already (a unit clip is not copied)
            r = r / np.sqrt(np.einsum("...i,...i->...", r, r))[..., None]
        if not self.time_codes_per_second > 0:
            raise InputError(f"timeCodesPerSecond must be positive, got {self.time_codes_per_second}")
        object.__setattr__(self, "translations", t)
        object.__setattr__(self, "rotations", r)
        object.__setattr__(self, "time_codes", tc)
        object.__setattr__(self, "time_codes_per_second", float(self.time_codes_per_second))
        if self.scales is not None:
            object.__setattr__(self, "scales", np.asarray(self.scales, dtype=np.float64).reshape(t.shape))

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
        """``(F, J, 4, 4)`` joint transforms (see :meth:`Skeleton.forward_kinematics`)."""
        return self.skeleton.forward_kinematics(self.translations, self.rotations, space)

    def world_positions(self, space: str = "world") -> np.ndarray:
        """``(F, J, 3)`` joint positions, metres."""
        return self.world_transforms(space)[..., :3, 3]

    def frames(self, start: int | None = None, stop: int | None = None) -> Animation:
        """The frames ``start:stop`` (Python slice semantics)."""
        s = slice(start, stop)
        if len(range(*s.indices(self.num_frames))) == 0:
            raise InputError(f"frame range {start}:{stop} is empty for a {self.num_frames}-frame clip")
        return Animation(self.skeleton, self.translations[s], self.rotations[s], self.time_codes[s],
                         self.time_codes_per_second, None if self.scales is None else self.scales[s])  # fmt: skip

    @staticmethod
    def rest(skeleton: Skeleton, num_frames: int = 1, time_codes_per_second: float = 24.0) -> Animation:
        """The rest pose held for ``num_frames`` frames."""
        t = np.broadcast_to(skeleton.rest_translations, (num_frames, skeleton.num_joints, 3))
        r = np.broadcast_to(skeleton.rest_rotations, (num_frames, skeleton.num_joints, 4))
        return Animation(skeleton, t, r, np.arange(num_frames, dtype=np.float64), time_codes_per_second)
