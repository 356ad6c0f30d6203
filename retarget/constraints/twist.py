r"""Twist limits: how far a bone may turn about its own axis.

A rotation away from rest ``r`` (in the joint's rest frame) with bone axis ``b`` splits into
``r = Ref(d) * twist(b, tau)``, where ``d = r b`` is where the bone points and ``Ref(d)`` is the rotation
without twist that carries the rest frame to ``d``: the shortest arc from ``b`` to the reference axis ``k``,
then from ``k`` to ``d``. With ``k = b`` this is the plain swing-twist decomposition; a Kusudama sets ``k`` to
the middle of its allowed swing, so the singular direction ``-k`` is far away (docs/dmik.md, section 3).

The twist ``tau`` is kept in :math:`[\tau_{min}, \tau_{max}]`; a twist outside goes to the nearer end going
round the circle, so any range up to the full turn works, also one that straddles 180 degrees.

Example::

    Twist(min_deg=-90, max_deg=90)      # a forearm-like joint, free to swing
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from retarget.constraints.base import Constraint
from retarget.constraints.frames import JointFrame
from retarget.constraints.layout import (
    KIND_TWIST,
    TWIST_ARC,
    TWIST_AXIS,
    TWIST_HALVES,
    TWIST_MAX,
    TWIST_MIN,
    TWIST_ON,
)
from retarget.errors import ConstraintError
from retarget.quat_kernels import arc, arc_scaled, qconj, qmul, quat, qunit, vec
from retarget.rotations import quat_between

_SLACK = 1e-12
"""How far (sine of the half-angle) an angle on a limit may stray and still count as inside, so that rectify
is idempotent."""


@njit(cache=True, inline="always", error_model="numpy")
def limit_half_angle(p, w, row, at):
    """``(inside, s, c)`` for a rotation ``(p a, w)`` about a unit axis ``a`` (``p``, ``w`` need not be
    normalised): whether its angle is within the limits whose half-angle cosines and sines are at
    ``row[at:at + 4]`` (min, then max); outside, ``s``, ``c`` are the half-angle sine and cosine of the nearer
    limit, inside they are ``p``, ``w`` (with ``w >= 0``). No square root, no division."""
    if w < 0.0:
        p, w = -p, -w
    m2 = p * p + w * w
    if m2 < 1e-24:  # (almost) no part about the axis (a half turn off it): the angle is undefined, read 0
        p, w, m2 = 0.0, 1.0, 1.0
    c_lo, s_lo, c_hi, s_hi = row[at], row[at + 1], row[at + 2], row[at + 3]
    # sin(half - half_min) >= 0 and sin(half_max - half) >= 0 (times the length m of (p, w)), with half-angles
    # in [-pi/2, pi/2]; a value v counts as >= 0 when v >= -_SLACK m, tested squared
    above = p * c_lo - w * s_lo
    below = w * s_hi - p * c_hi
    slack2 = _SLACK * _SLACK * m2
    if (above >= 0.0 or above * above <= slack2) and (below >= 0.0 or below * below <= slack2):
        return True, p, w
    # a half turn is both half-angles pi/2 and -pi/2: near one, try (-p, -w), the other way of writing it
    if w * w <= slack2 and (above <= 0.0 or above * above <= slack2) and (below <= 0.0 or below * below <= slack2):
        return True, -p, -w
    # the nearer limit as a rotation: the larger |cos| of the half-angle difference
    if abs(w * c_lo + p * s_lo) >= abs(w * c_hi + p * s_hi):
        return False, s_lo, c_lo
    return False, s_hi, c_hi


@njit(cache=True, error_model="numpy")
def twist_frame(row, d):
    """The rotation-from-rest without twist that points the bone along ``d``: the arc from ``b`` to ``k``,
    then from ``k`` to ``d``."""
    return qmul(arc(vec(row, TWIST_AXIS), d), quat(row, TWIST_ARC))


@njit(cache=True, error_model="numpy")
def twist_of(row, r, d):
    """The twist in radians, in ``(-pi, pi]``, of rotation-from-rest ``r`` whose bone points along ``d``."""
    b = vec(row, 4)
    tw = qmul(qconj(twist_frame(row, d)), r)
    p = tw[0] * b[0] + tw[1] * b[1] + tw[2] * b[2]
    w = tw[3]
    if w < 0.0:
        p, w = -p, -w
    return 2.0 * np.arctan2(p, w)


@njit(cache=True, inline="always", error_model="numpy")
def twist_clamp(row, r, d):
    """``(r', changed)``: ``r`` with its twist brought into the row's limits; ``d = r b``, unchanged by it."""
    if row[TWIST_ON] == 0.0:
        return r, False
    # the twist frame times a positive number: the limit test does not need it normalised
    ref = qmul(arc_scaled(vec(row, TWIST_AXIS), d), quat(row, TWIST_ARC))
    tw = qmul(qconj(ref), r)
    b = vec(row, 4)
    inside, s, c = limit_half_angle(tw[0] * b[0] + tw[1] * b[1] + tw[2] * b[2], tw[3], row, TWIST_HALVES)
    if inside:
        return r, False
    return qmul(qunit(ref), (b[0] * s, b[1] * s, b[2] * s, c)), True


def write_halves(row: np.ndarray, at: int, lo_rad: float, hi_rad: float) -> None:
    """The half-angle cosines and sines of limits ``lo_rad``, ``hi_rad`` at ``row[at:at + 4]``."""
    row[at : at + 4] = np.cos(0.5 * lo_rad), np.sin(0.5 * lo_rad), np.cos(0.5 * hi_rad), np.sin(0.5 * hi_rad)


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
    write_halves(row, TWIST_HALVES, row[TWIST_MIN], row[TWIST_MAX])


def check_range(lo: float, hi: float, what: str) -> tuple[float, float]:
    """``(lo, hi)`` as floats, or ``ConstraintError`` naming ``what`` unless ``-180 <= lo < hi <= 180``."""
    lo, hi = float(lo), float(hi)
    for name, v in (("min", lo), ("max", hi)):
        if not np.isfinite(v) or not -180.0 <= v <= 180.0:
            raise ConstraintError(f"{what} {name} {v:g} is outside -180..180 degrees")
    if lo > hi:
        raise ConstraintError(f"{what} range is inverted: min {lo:g} is above max {hi:g}")
    if lo == hi:
        raise ConstraintError(f"{what} range is empty: min and max are both {lo:g}")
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

    def to_table(self) -> dict:
        return {"type": "twist-only", "min": self.min_deg, "max": self.max_deg}

    def pack_frame(self, frame: JointFrame) -> tuple[int, np.ndarray]:
        from retarget.constraints.kusudama import pack_swing_twist

        twist = (self.min_deg, self.max_deg)
        return KIND_TWIST, pack_swing_twist(frame.rest_rotation, frame.bone_axis, [], [], twist)
