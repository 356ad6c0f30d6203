"""Scalar quaternion helpers for compiled code (numba), on tuples so that nothing is allocated.

Same conventions as :mod:`retarget.rotations` (which is the numpy home of these operations): ``(x, y, z, w)``
Hamilton quaternions, active rotations, column-vector 3x3 matrices given as row-major 9-tuples.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# the products and rotations are shared with the constraint kernels, which define them once
from retarget.constraints._scalar import qconj, qmul, qrot

__all__ = ["get4", "put4", "qangle", "qclamp_angle", "qconj", "qmatrix", "qmul", "qnormalize", "qrot"]


@njit(cache=True, error_model="numpy")
def get4(a, i):
    """Row ``i`` of an ``(N, 4)`` array as an ``(x, y, z, w)`` tuple (no array view, so no reference count)."""
    return a[i, 0], a[i, 1], a[i, 2], a[i, 3]


@njit(cache=True, error_model="numpy")
def put4(a, i, q):
    """Write the 4-tuple ``q`` into row ``i`` of an ``(N, 4)`` array."""
    a[i, 0], a[i, 1], a[i, 2], a[i, 3] = q[0], q[1], q[2], q[3]


@njit(cache=True, error_model="numpy")
def qnormalize(a):
    """Unit quaternion with ``w >= 0``; a zero or non-finite quaternion becomes the identity."""
    n = np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2] + a[3] * a[3])
    if not (n > 1e-300 and n < np.inf):
        return 0.0, 0.0, 0.0, 1.0
    if a[3] < 0.0:
        n = -n
    return a[0] / n, a[1] / n, a[2] / n, a[3] / n


@njit(cache=True, error_model="numpy")
def qmatrix(q):
    """The rotation matrix of unit quaternion ``q``, row-major 9-tuple."""
    x, y, z, w = q
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return (
        1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy),
        2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx),
        2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy),
    )  # fmt: skip


@njit(cache=True, error_model="numpy")
def qangle(q):
    """Rotation angle of ``q`` in radians, in ``[0, pi]``."""
    s = np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2])
    return 2.0 * np.arctan2(s, abs(q[3]))


@njit(cache=True, error_model="numpy")
def qclamp_angle(q, max_angle):
    """``q`` (any sign) as the rotation about the same axis by at most ``max_angle`` radians, ``w >= 0``."""
    x, y, z, w = q
    if w < 0.0:
        x, y, z, w = -x, -y, -z, -w
    h = 0.5 * max_angle
    if w >= np.cos(h):
        return x, y, z, w
    s = np.sqrt(x * x + y * y + z * z)
    r = np.sin(h) / s
    return x * r, y * r, z * r, np.cos(h)
