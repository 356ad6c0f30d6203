"""The compiled constraint interface used by the DMIK solver's rectification step.

Every constrained joint is one row of two flat arrays, so the solver can stay in numba:

* ``kinds``: ``(J,)`` int64, one of the ``KIND_*`` codes below (``KIND_NONE`` for a free joint);
* ``params``: ``(J, PARAM_WIDTH)`` float64, the packed constraint of each joint.

Common layout of a row (every kind):

* ``[0:4]`` the joint's reference rotation ``R0`` (xyzw), its local rest rotation: limits are expressed in the
  frame the joint has at rest, so they fit any bone-axis convention;
* ``[4:7]`` the bone axis ``b``: the unit direction of the bone in the joint's own local frame (towards its
  child at rest).

A local rotation ``q`` (relative to the parent) is measured as ``r = R0^-1 * q``; the bone direction it gives,
in the rest frame, is ``r b``.

``rectify(kind, row, q)`` returns the nearest allowed local rotation; ``violation(kind, row, q)`` returns how
far outside the limits ``q`` is, in radians (0 inside).
"""

from __future__ import annotations

import numpy as np
from numba import njit

KIND_NONE = 0
KIND_CONE = 1
"""A single reach cone: ``[7:10]`` cone direction (rest frame), ``[10]`` half-angle (rad)."""

PARAM_WIDTH = 64


@njit(cache=True)
def _qmul(a, b):
    out = np.empty(4)
    out[0] = a[3] * b[0] + a[0] * b[3] + a[1] * b[2] - a[2] * b[1]
    out[1] = a[3] * b[1] - a[0] * b[2] + a[1] * b[3] + a[2] * b[0]
    out[2] = a[3] * b[2] + a[0] * b[1] - a[1] * b[0] + a[2] * b[3]
    out[3] = a[3] * b[3] - a[0] * b[0] - a[1] * b[1] - a[2] * b[2]
    return out


@njit(cache=True)
def _qconj(a):
    return np.array([-a[0], -a[1], -a[2], a[3]])


@njit(cache=True)
def _qrot(q, v):
    tx = 2.0 * (q[1] * v[2] - q[2] * v[1])
    ty = 2.0 * (q[2] * v[0] - q[0] * v[2])
    tz = 2.0 * (q[0] * v[1] - q[1] * v[0])
    out = np.empty(3)
    out[0] = v[0] + q[3] * tx + (q[1] * tz - q[2] * ty)
    out[1] = v[1] + q[3] * ty + (q[2] * tx - q[0] * tz)
    out[2] = v[2] + q[3] * tz + (q[0] * ty - q[1] * tx)
    return out


@njit(cache=True)
def _cone_direction(row, q):
    r = _qmul(_qconj(row[0:4]), q)
    return r, _qrot(r, row[4:7])


@njit(cache=True)
def violation(kind, row, q):
    """Angle in radians by which local rotation ``q`` lies outside the joint's limits (0 inside)."""
    if kind == KIND_CONE:
        _, d = _cone_direction(row, q)
        c = d[0] * row[7] + d[1] * row[8] + d[2] * row[9]
        ang = np.arccos(min(1.0, max(-1.0, c)))
        return max(0.0, ang - row[10])
    return 0.0


@njit(cache=True)
def rectify(kind, row, q):
    """The allowed local rotation nearest to ``q`` (xyzw, relative to the parent)."""
    if kind == KIND_CONE:
        r, d = _cone_direction(row, q)
        c = row[7:10]
        cosang = d[0] * c[0] + d[1] * c[1] + d[2] * c[2]
        if cosang >= np.cos(row[10]):
            return q.copy()
        # rotate d onto the cone boundary, in the plane of d and the cone axis
        ax = np.array([c[1] * d[2] - c[2] * d[1], c[2] * d[0] - c[0] * d[2], c[0] * d[1] - c[1] * d[0]])
        n = np.sqrt(ax[0] ** 2 + ax[1] ** 2 + ax[2] ** 2)
        if n < 1e-12:
            ax = np.array([1.0, 0.0, 0.0]) if abs(c[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
            ax = ax - c * (ax[0] * c[0] + ax[1] * c[1] + ax[2] * c[2])
            n = np.sqrt(ax[0] ** 2 + ax[1] ** 2 + ax[2] ** 2)
        ax = ax / n
        ang = np.arccos(min(1.0, max(-1.0, cosang)))
        corr = ang - row[10]  # rotate back towards the axis by this much, about -ax
        h = -0.5 * corr
        dq = np.array([ax[0] * np.sin(h), ax[1] * np.sin(h), ax[2] * np.sin(h), np.cos(h)])
        r = _qmul(dq, r)
        out = _qmul(row[0:4], r)
        return out / np.sqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2 + out[3] ** 2)
    return q.copy()


def pack_cone(rest_rotation, bone_axis, direction, angle_rad) -> np.ndarray:
    """A packed ``KIND_CONE`` row: the bone may swing up to ``angle_rad`` from ``direction`` (rest frame)."""
    row = np.zeros(PARAM_WIDTH)
    row[0:4] = rest_rotation
    row[4:7] = np.asarray(bone_axis, float) / np.linalg.norm(bone_axis)
    row[7:10] = np.asarray(direction, float) / np.linalg.norm(direction)
    row[10] = angle_rad
    return row
