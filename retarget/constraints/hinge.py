r"""Hinge: one rotation axis with a min and max angle (knees, elbows).

The allowed rotations away from rest are :math:`\{\mathrm{rot}(a, \theta) : \theta_{min} \le \theta \le
\theta_{max}\}`. Split a rotation ``r = s * rot(a, theta)`` into a swing ``s`` off the axis and a twist about
it. Since ``s`` has no part along ``a``, the quaternion dot product is
:math:`\langle r, \mathrm{rot}(a, \phi)\rangle = s_w \cos((\theta - \phi) / 2)`, so the nearest allowed
rotation drops the swing and moves ``theta`` to the nearer end of the range round the circle: the exact
projection, including ranges that wrap past 180 degrees.

The axis is given in the world at rest; a positive angle turns right-handedly about it. Example::

    Hinge(axis=(1, 0, 0), min_deg=0, max_deg=150)   # a knee of a character facing +Z
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from retarget.constraints.base import Constraint
from retarget.constraints.frames import JointFrame
from retarget.constraints.layout import HINGE_AXIS, HINGE_HALVES, HINGE_MAX, HINGE_MIN, KIND_HINGE, new_row
from retarget.constraints.twist import check_range, limit_half_angle, write_halves


@njit(cache=True, inline="always", error_model="numpy")
def hinge_project(row, r):
    """``(r', changed)``: the allowed rotation-from-rest nearest to ``r``."""
    ax, ay, az = row[HINGE_AXIS], row[HINGE_AXIS + 1], row[HINGE_AXIS + 2]
    x, y, z, w = r
    p = x * ax + y * ay + z * az
    inside, s, c = limit_half_angle(p, w, row, HINGE_HALVES)
    if inside:
        sx, sy, sz = x - p * ax, y - p * ay, z - p * az
        if sx * sx + sy * sy + sz * sz < 1e-24:
            return r, False
        # drop the swing off the axis: what is left, made unit, is the nearest rotation about it
        k = 1.0 / np.sqrt(s * s + c * c)
        s, c = s * k, c * k
    return (ax * s, ay * s, az * s, c), True


def pack_hinge(rest_rotation, bone_axis, axis, min_rad: float, max_rad: float) -> np.ndarray:
    """A ``KIND_HINGE`` row; ``axis`` in the joint's rest frame."""
    row = new_row()
    row[0:4] = rest_rotation
    row[4:7] = np.asarray(bone_axis, float) / np.linalg.norm(bone_axis)
    row[HINGE_AXIS : HINGE_AXIS + 3] = np.asarray(axis, float) / np.linalg.norm(axis)
    row[HINGE_MIN], row[HINGE_MAX] = min_rad, max_rad
    write_halves(row, HINGE_HALVES, min_rad, max_rad)
    return row


def check_axis(v, what: str) -> tuple[float, float, float]:
    """A finite, non-zero 3-vector as a tuple, or ``ValueError`` naming ``what``."""
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,):
        raise ValueError(f"{what} must have 3 components, got {list(np.ravel(a))}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be finite, got {a.tolist()}")
    if np.linalg.norm(a) < 1e-9:
        raise ValueError(f"{what} has zero length")
    return float(a[0]), float(a[1]), float(a[2])


@dataclass(frozen=True)
class Hinge(Constraint):
    """Rotation only about ``axis`` (world, rest pose), by ``min_deg .. max_deg`` (0 = rest)."""

    axis: tuple[float, float, float]
    min_deg: float
    max_deg: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "axis", check_axis(self.axis, "hinge axis"))
        lo, hi = check_range(self.min_deg, self.max_deg, "hinge")
        object.__setattr__(self, "min_deg", lo)
        object.__setattr__(self, "max_deg", hi)

    def to_table(self) -> dict:
        return {"type": "hinge", "axis": list(self.axis), "min": self.min_deg, "max": self.max_deg}

    def pack_frame(self, frame: JointFrame) -> tuple[int, np.ndarray]:
        lo, hi = np.radians([self.min_deg, self.max_deg])
        return KIND_HINGE, pack_hinge(frame.rest_rotation, frame.bone_axis, frame.to_rest(self.axis), lo, hi)
