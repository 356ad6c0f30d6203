r"""Twist limits: how far a bone may turn about its own axis.

A rotation away from rest ``r`` (in the joint's rest frame) with bone axis ``b`` splits into
``r = Ref(d) * twist(b, tau)``, where ``d = r b`` is where the bone points and ``Ref(d)`` is the rotation
without twist that carries the rest frame to ``d``: the shortest arc from ``b`` to the reference axis ``k``,
then from ``k`` to ``d``. With ``k = b`` this is the plain swing-twist decomposition; a Kusudama sets ``k`` to
the middle of its allowed swing, so the singular direction ``-k`` is far away (dmik-notes 6.1, 6.6).

The twist ``tau`` is kept in :math:`[\tau_{min}, \tau_{max}]`; a twist outside goes to the nearer end going
round the circle, so any range up to the full turn works, also one that straddles 180 degrees.

Example::

    Twist(min_deg=-90, max_deg=90)      # a forearm-like joint, free to swing
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from retarget.constraints._scalar import arc, qconj, qmul, quat, vec
from retarget.constraints.base import Constraint
from retarget.constraints.frames import JointFrame
from retarget.constraints.layout import (
    KIND_TWIST,
    PARAM_WIDTH,
    TWIST_ARC,
    TWIST_AXIS,
    TWIST_MAX,
    TWIST_MIN,
    TWIST_ON,
)
from retarget.rotations import quat_between

_TWO_PI = 2.0 * np.pi
_SLACK = 1e-12
"""Radians by which an angle on a limit may stray and still count as inside, so rectify is idempotent."""


@njit(cache=True)
def clamp_angle(a, lo, hi):
    """``a`` (rad, in ``(-pi, pi]``) moved to the nearer end of ``[lo, hi]`` round the circle if outside."""
    if lo <= a <= hi:
        return a
    below = lo - a if a < lo else lo - a + _TWO_PI
    above = a - hi if a > hi else a - hi + _TWO_PI
    return lo if below < above else hi


@njit(cache=True)
def in_range(a, lo, hi):
    """Whether angle ``a`` lies in ``[lo, hi]`` round the circle, with a slack of ``_SLACK``."""
    for shift in (0.0, _TWO_PI, -_TWO_PI):
        if lo - _SLACK <= a + shift <= hi + _SLACK:
            return True
    return False


@njit(cache=True)
def twist_angle(q, axis):
    """Angle in ``(-pi, pi]`` of the twist of ``q`` about unit ``axis`` (swing-twist decomposition)."""
    p = q[0] * axis[0] + q[1] * axis[1] + q[2] * axis[2]
    w = q[3]
    if w < 0.0:
        p, w = -p, -w
    return 2.0 * np.arctan2(p, w)


@njit(cache=True)
def twist_of(row, r, d):
    """The twist (rad) of rotation-from-rest ``r`` whose bone points along ``d``, measured as above."""
    b = vec(row, 4)
    ref = qmul(arc(vec(row, TWIST_AXIS), d), quat(row, TWIST_ARC))
    return twist_angle(qmul(qconj(ref), r), b)


@njit(cache=True)
def twist_clamp(row, r, d):
    """``(r', changed)``: ``r`` with its twist brought into the row's limits; ``d = r b``, unchanged by it."""
    if row[TWIST_ON] == 0.0:
        return r, False
    tau = twist_of(row, r, d)
    lo, hi = row[TWIST_MIN], row[TWIST_MAX]
    if in_range(tau, lo, hi):
        return r, False
    h = 0.5 * (clamp_angle(tau, lo, hi) - tau)
    s = np.sin(h)
    b = vec(row, 4)
    return qmul(r, (b[0] * s, b[1] * s, b[2] * s, np.cos(h))), True


def write_twist(row: np.ndarray, reference_axis, limits_deg: tuple[float, float] | None) -> None:
    """Fill the twist fields of a swing-twist row whose bone axis is already at ``row[4:7]``."""
    b = row[4:7]
    k = np.asarray(reference_axis, dtype=np.float64)
    k = k / np.linalg.norm(k)
    row[TWIST_AXIS : TWIST_AXIS + 3] = k
    row[TWIST_ARC : TWIST_ARC + 4] = quat_between(b, k)
    if limits_deg is None or (limits_deg[0] <= -180.0 and limits_deg[1] >= 180.0):
        row[TWIST_ON] = 0.0
        return
    row[TWIST_ON] = 1.0
    row[TWIST_MIN], row[TWIST_MAX] = np.radians(limits_deg)


def check_range(lo: float, hi: float, what: str) -> tuple[float, float]:
    """``(lo, hi)`` as floats, or ``ValueError`` naming ``what`` unless ``-180 <= lo < hi <= 180``."""
    lo, hi = float(lo), float(hi)
    for name, v in (("min", lo), ("max", hi)):
        if not np.isfinite(v) or not -180.0 <= v <= 180.0:
            raise ValueError(f"{what} {name} {v:g} is outside -180..180 degrees")
    if lo > hi:
        raise ValueError(f"{what} range is inverted: min {lo:g} is above max {hi:g}")
    if lo == hi:
        raise ValueError(f"{what} range is empty: min and max are both {lo:g}")
    return lo, hi


@dataclass(frozen=True)
class Twist(Constraint):
    """Twist about the bone's own axis kept in ``[min_deg, max_deg]`` (0 = rest); the swing is free."""

    min_deg: float
    max_deg: float

    def __post_init__(self) -> None:
        lo, hi = check_range(self.min_deg, self.max_deg, "twist")
        object.__setattr__(self, "min_deg", lo)
        object.__setattr__(self, "max_deg", hi)

    def pack_frame(self, frame: JointFrame) -> tuple[int, np.ndarray]:
        row = np.zeros(PARAM_WIDTH)
        row[0:4] = frame.rest_rotation
        row[4:7] = frame.bone_axis
        write_twist(row, frame.bone_axis, (self.min_deg, self.max_deg))
        return KIND_TWIST, row
