r"""Kusudama: the directions a bone may point, as cones joined by tangent cones (docs/dmik.md, section 3).

The bone's swing is limited to a region of the unit sphere built from an ordered list of cones (a unit
direction and a half-angle each). Two consecutive cones ``A`` (half-angle :math:`r_A`) and ``B``
(:math:`r_B`) are joined by a band: on each side of the great circle through ``A`` and ``B`` sits a tangent
cone of radius :math:`t = (\pi - r_A - r_B) / 2` touching both, centred at the unit ``T`` with
:math:`T \cdot A = \cos(r_A + t)`, :math:`T \cdot B = \cos(r_B + t)`. A direction ``x`` is allowed when it is
inside a cone, or inside the spherical triangle ``(A, T, B)`` of either side and outside that side's tangent
cone. For equal radii the band is the strip of half-width ``r`` along the arc from ``A`` to ``B``; in general it
is a tapered strip whose edges are arcs of the tangent circles, tangent to both cones, so the boundary of a
pair has no corners. One cone is a plain reach cone.

The nearest allowed direction to an outside ``x`` is exact: the boundary is made of arcs of the cone circles
and of the tangent circles, so the nearest point is ``x`` pulled radially onto a cone circle, or pushed radially
out of a tangent cone when ``x`` is in that cone and in its triangle; the candidate nearest to ``x`` wins. The
rotation that fixes the swing is the shortest arc from ``x`` to it.

Two cones give a boundary without corners. A longer chain has a concave corner where the tangent cones of
two consecutive bands cross: on the inside of a sharp bend, and on both sides of a cone narrower than its two
neighbours; near such a corner the nearest allowed direction jumps from one band's edge to the other's.

Degenerate pairs: a cone inside the other (also equal directions) needs no band; opposite directions leave
the band's side undefined and are refused, and so is a cone that barely sticks out of the other, where the
tangent cones would cut into the band.

Directions are given in the world with the skeleton at rest; the twist limit, if any, is the one of
:mod:`retarget.constraints.twist`. Example::

    Kusudama(cones=(Cone((0, -1, 0), 60), Cone((0, 0, 1), 40)), twist=(-60, 60))
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from retarget.constraints.base import Constraint
from retarget.constraints.frames import JointFrame
from retarget.constraints.hinge import check_axis
from retarget.constraints.layout import (
    CONE_STRIDE,
    CONES,
    KIND_CONE,
    KIND_KUSUDAMA,
    MAX_CONES,
    N_CONES,
    PAIR_STRIDE,
    PAIRS,
    SIDE,
    SIDE_STRIDE,
    new_row,
)
from retarget.constraints.twist import check_range, write_twist
from retarget.errors import ConstraintError
from retarget.quat_kernels import any_perpendicular, dot, vec
from retarget.rotations import cross3

_EPS = 1e-12
"""Slack in cosine space that counts a direction on the boundary as inside, so rectify is idempotent."""


@njit(cache=True, error_model="numpy")
def swing_nearest(row, x):
    """``(inside, y)`` for unit bone direction ``x`` (rest frame): whether the row's cones allow it, and the
    nearest allowed direction (``x`` itself when inside)."""
    n = int(row[N_CONES])
    best = -2.0
    which = -1
    for i in range(n):
        o = CONES + i * CONE_STRIDE
        c = x[0] * row[o] + x[1] * row[o + 1] + x[2] * row[o + 2]
        if c >= row[o + 3] - _EPS:
            return True, x
        # cos of the distance to the cone, cos(theta - r), without an arccos
        cd = c * row[o + 3] + np.sqrt(max(0.0, 1.0 - c * c)) * row[o + 4]
        if cd > best:
            best = cd
            which = o
    tangent = False
    for p in range(n - 1):
        o = PAIRS + p * PAIR_STRIDE
        if row[o] == 0.0:
            continue
        s = o + SIDE
        if x[0] * row[o + 3] + x[1] * row[o + 4] + x[2] * row[o + 5] >= 0.0:
            s += SIDE_STRIDE
        if dot(x, vec(row, s + 3)) < 0.0 or dot(x, vec(row, s + 6)) < 0.0:
            continue
        ct = dot(x, vec(row, s))
        if ct <= row[o + 1] + _EPS:
            return True, x
        cd = row[o + 1] * ct + row[o + 2] * np.sqrt(max(0.0, 1.0 - ct * ct))
        if cd > best:
            best = cd
            which = s
            tangent = True
    if which < 0:
        return True, x
    centre = vec(row, which)
    pair = (which - PAIRS) // PAIR_STRIDE
    if tangent:
        cos_r, sin_r = row[PAIRS + pair * PAIR_STRIDE + 1], row[PAIRS + pair * PAIR_STRIDE + 2]
    else:
        cos_r, sin_r = row[which + 3], row[which + 4]
    c = dot(x, centre)
    u = (x[0] - c * centre[0], x[1] - c * centre[1], x[2] - c * centre[2])
    nu = np.sqrt(dot(u, u))
    if nu < 1e-12:
        # x on a centre: any way out is as near; towards the pair's first cone for a tangent cone
        u = any_perpendicular(centre)
        if tangent:
            a = vec(row, CONES + pair * CONE_STRIDE)
            ca = dot(a, centre)
            u = (a[0] - ca * centre[0], a[1] - ca * centre[1], a[2] - ca * centre[2])
            nu = np.sqrt(dot(u, u))
            u = (u[0] / nu, u[1] / nu, u[2] / nu)
        u = (u[0] * sin_r, u[1] * sin_r, u[2] * sin_r)
    else:
        k = sin_r / nu
        u = (u[0] * k, u[1] * k, u[2] * k)
    # unit to rounding: u is orthogonal to the unit centre
    return False, (centre[0] * cos_r + u[0], centre[1] * cos_r + u[1], centre[2] * cos_r + u[2])


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _angle(u, v) -> float:
    return float(np.arctan2(np.linalg.norm(cross3(u, v)), np.dot(u, v)))


def _distance_to_arc(p, a, b) -> float:
    """Angular distance from unit ``p`` to the minor great-circle arc from ``a`` to ``b``."""
    n = cross3(a, b)
    n /= np.linalg.norm(n)
    foot = p - np.dot(p, n) * n
    if np.linalg.norm(foot) > 1e-12:
        foot /= np.linalg.norm(foot)
        if np.dot(cross3(a, foot), n) >= 0.0 and np.dot(cross3(foot, b), n) >= 0.0:
            return float(np.arcsin(min(1.0, abs(np.dot(p, n)))))
    return min(_angle(p, a), _angle(p, b))


@dataclass(frozen=True)
class _Band:
    """The tangent cones joining two cones: radius ``t``, centres ``T[side]`` and each triangle's inward edge
    normals (``A-T``, ``T-B``); side 0 is where ``x . (A x B) < 0``."""

    t: float
    axb: np.ndarray
    centres: tuple[np.ndarray, np.ndarray]
    normals: tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


def _band(a, ra: float, b, rb: float, names: tuple[str, str]) -> _Band | None:
    """The band joining cones ``(a, ra)`` and ``(b, rb)`` (unit directions, radians); ``None`` when one cone
    holds the other. ``ValueError`` for pairs whose band is undefined."""
    g = float(np.clip(np.dot(a, b), -1.0, 1.0))
    between = _angle(a, b)
    if between <= abs(ra - rb) + 1e-9:
        return None
    if ra + rb >= np.pi - 1e-9:
        raise ConstraintError(f"{names[0]} and {names[1]} have half-angles adding up to "
                         f"{np.degrees(ra + rb):.6g} degrees; consecutive cones need less than 180")  # fmt: skip
    t = 0.5 * (np.pi - ra - rb)
    ca, cb = np.cos(ra + t), np.cos(rb + t)
    axb = cross3(a, b)
    n = axb / np.linalg.norm(axb)
    m = ((ca - cb * g) * a + (cb - ca * g) * b) / (1.0 - g * g)
    gamma = np.sqrt(max(0.0, 1.0 - float(np.dot(m, m))))
    centres = (_unit(m - gamma * n), _unit(m + gamma * n))
    normals = []
    for c in centres:
        n_at = cross3(a, c)
        n_tb = cross3(c, b)
        n_at *= np.sign(np.dot(n_at, b)) or 1.0
        n_tb *= np.sign(np.dot(n_tb, a)) or 1.0
        normals.append((_unit(n_at), _unit(n_tb)))
    for side in (0, 1):
        other = centres[1 - side]
        gap = min(_distance_to_arc(other, a, centres[side]), _distance_to_arc(other, centres[side], b),
                  _distance_to_arc(other, a, b))  # fmt: skip
        if gap < t - 1e-9:
            small, large = (names[1], names[0]) if rb < ra else names
            out = between + min(ra, rb) - max(ra, rb)
            raise ConstraintError(f"{small} sticks out of {large} by only {np.degrees(out):.3g} degrees, so the "
                             f"tangent cones joining them would cut into the band; merge the two cones or "
                             f"move them apart")  # fmt: skip
    return _Band(t, axb, centres, (normals[0], normals[1]))


def check_cones(directions, angles_rad) -> list[_Band | None]:
    """The bands joining consecutive cones (unit directions, radians), or ``ValueError`` for a degenerate
    pair. Frame-independent, so it validates world-frame cones too."""
    bands = []
    for i in range(len(directions) - 1):
        a, b = _unit(directions[i]), _unit(directions[i + 1])
        if np.dot(a, b) < np.cos(np.radians(179.5)):
            raise ConstraintError(f"cones[{i}] and cones[{i + 1}] point (almost) opposite ways, so the band joining "
                             f"them could go round either side; put a cone between them")  # fmt: skip
        bands.append(_band(a, angles_rad[i], b, angles_rad[i + 1], (f"cones[{i}]", f"cones[{i + 1}]")))
    return bands


def twist_reference(directions, angles_rad, bone_axis) -> np.ndarray:
    """The middle of the allowed swing (docs/dmik.md, section 3): cone directions weighted by their radii, plus the
    midpoint of each pair weighted by its mean radius plus the angle between; the bone axis if that middle is
    undefined or far from the bone axis."""
    b = _unit(bone_axis)
    total = np.zeros(3)
    dirs = [_unit(d) for d in directions]
    for d, r in zip(dirs, angles_rad, strict=True):
        total += r * d
    for i in range(len(dirs) - 1):
        mid = dirs[i] + dirs[i + 1]
        if np.linalg.norm(mid) > 1e-9:
            weight = 0.5 * (angles_rad[i] + angles_rad[i + 1]) + _angle(dirs[i], dirs[i + 1])
            total += weight * _unit(mid)
    if np.linalg.norm(total) < 1e-6:
        return b
    k = _unit(total)
    return k if np.dot(k, b) > -0.5 else b


def pack_swing_twist(rest_rotation, bone_axis, directions, angles_rad, twist_deg=None, twist_axis=None) -> np.ndarray:
    """A swing-twist row: cones in the joint's rest frame (unit directions, half-angles in radians), an
    optional twist range in degrees and the twist's reference axis (rest frame; default
    :func:`twist_reference`, or the bone axis without cones). No cones gives a twist-only row."""
    n = len(directions)
    if n > MAX_CONES:
        raise ConstraintError(f"at most {MAX_CONES} cones, got {n}")
    row = new_row()
    row[0:4] = rest_rotation
    row[4:7] = _unit(bone_axis)
    row[N_CONES] = n
    dirs = [_unit(d) for d in directions]
    for i, (d, r) in enumerate(zip(dirs, angles_rad, strict=True)):
        o = CONES + i * CONE_STRIDE
        row[o : o + 3] = d
        row[o + 3 : o + 5] = np.cos(r), np.sin(r)
    for i, band in enumerate(check_cones(dirs, angles_rad)):
        if band is None:
            continue
        o = PAIRS + i * PAIR_STRIDE
        row[o : o + 6] = 1.0, np.cos(band.t), np.sin(band.t), *band.axb
        for side in (0, 1):
            s = o + SIDE + side * SIDE_STRIDE
            row[s : s + 3] = band.centres[side]
            row[s + 3 : s + 6], row[s + 6 : s + 9] = band.normals[side]
    if twist_axis is not None:
        k = _unit(twist_axis)
        if np.dot(k, row[4:7]) < np.cos(np.radians(150.0)):
            raise ConstraintError("the twist axis points (almost) against the bone, where twist is undefined")
    else:
        k = twist_reference(dirs, angles_rad, row[4:7]) if n else row[4:7]
    write_twist(row, k, twist_deg)
    return row


@dataclass(frozen=True)
class Cone:
    """A direction (world, rest pose) and the half-angle in degrees the bone may swing away from it."""

    direction: tuple[float, float, float]
    angle_deg: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "direction", check_axis(self.direction, "cone direction"))
        a = float(self.angle_deg)
        if not (np.isfinite(a) and 0.0 < a <= 180.0):
            raise ConstraintError(f"cone angle {a:g} is outside 0..180 degrees (0 excluded)")
        object.__setattr__(self, "angle_deg", a)


@dataclass(frozen=True)
class Kusudama(Constraint):
    """The bone's direction kept inside ``cones`` joined in order by tangent cones; the twist about the bone
    kept in ``twist = (min_deg, max_deg)`` if given (0 = rest)."""

    cones: tuple[Cone, ...]
    twist: tuple[float, float] | None = None
    twist_axis: tuple[float, float, float] | None = None
    """The direction (world, rest) the twist is measured from, singular opposite it; default the middle of
    the allowed swing."""

    def __post_init__(self) -> None:
        cones = tuple(c if isinstance(c, Cone) else Cone(*c) for c in self.cones)
        if not 1 <= len(cones) <= MAX_CONES:
            raise ConstraintError(f"a kusudama needs 1 to {MAX_CONES} cones, got {len(cones)}")
        object.__setattr__(self, "cones", cones)
        if self.twist is not None:
            object.__setattr__(self, "twist", check_range(*self.twist, "twist"))
        if self.twist_axis is not None:
            object.__setattr__(self, "twist_axis", check_axis(self.twist_axis, "twist axis"))
        check_cones([c.direction for c in cones], np.radians([c.angle_deg for c in cones]))

    def to_table(self) -> dict:
        """A lone cone as ``type = "cone"``, several as ``type = "kusudama"`` with its ``cones``."""
        cones = [{"direction": list(c.direction), "angle": c.angle_deg} for c in self.cones]
        table = {"type": "cone", **cones[0]} if len(cones) == 1 else {"type": "kusudama", "cones": cones}
        if self.twist is not None:
            table["twist"] = list(self.twist)
        if self.twist_axis is not None:
            table["twist_axis"] = list(self.twist_axis)
        return table

    def pack_frame(self, frame: JointFrame) -> tuple[int, np.ndarray]:
        dirs = [frame.to_rest(c.direction) for c in self.cones]
        angles = np.radians([c.angle_deg for c in self.cones])
        kind = KIND_CONE if len(self.cones) == 1 else KIND_KUSUDAMA
        k = None if self.twist_axis is None else frame.to_rest(self.twist_axis)
        return kind, pack_swing_twist(frame.rest_rotation, frame.bone_axis, dirs, angles, self.twist, k)
