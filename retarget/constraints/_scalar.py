"""Scalar quaternion and vector helpers for the compiled kernels (numba cannot call the batched numpy helpers
of :mod:`retarget.rotations` without allocating). Quaternions are xyzw 4-tuples, vectors 3-tuples."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def qmul(a, b):
    """Hamilton product ``a * b``."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)  # fmt: skip


@njit(cache=True, error_model="numpy")
def qconj(a):
    return (-a[0], -a[1], -a[2], a[3])


@njit(cache=True, error_model="numpy")
def qrot(q, v):
    """Rotate vector ``v`` by unit quaternion ``q``."""
    x, y, z, w = q
    tx = 2.0 * (y * v[2] - z * v[1])
    ty = 2.0 * (z * v[0] - x * v[2])
    tz = 2.0 * (x * v[1] - y * v[0])
    return (v[0] + w * tx + (y * tz - z * ty),
            v[1] + w * ty + (z * tx - x * tz),
            v[2] + w * tz + (x * ty - y * tx))  # fmt: skip


@njit(cache=True, error_model="numpy")
def qnormalize(q):
    k = 1.0 / np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] * k, q[1] * k, q[2] * k, q[3] * k)


@njit(cache=True, error_model="numpy")
def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, error_model="numpy")
def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True, error_model="numpy")
def any_perpendicular(v):
    """A unit vector orthogonal to unit ``v`` (a fixed choice, for degenerate cases)."""
    if abs(v[0]) < 0.6:
        p = (0.0, v[2], -v[1])
    else:
        p = (-v[2], 0.0, v[0])
    k = 1.0 / np.sqrt(dot(p, p))
    return (p[0] * k, p[1] * k, p[2] * k)


@njit(cache=True, error_model="numpy")
def arc_scaled(u, v):
    """The shortest-arc rotation taking unit ``u`` to unit ``v``, times a positive number (not normalised);
    opposite vectors turn about a fixed perpendicular axis."""
    c = cross(u, v)
    w = 1.0 + dot(u, v)
    if w < 1e-12:
        p = any_perpendicular(u)
        return (p[0], p[1], p[2], 0.0)
    return (c[0], c[1], c[2], w)


@njit(cache=True, error_model="numpy")
def arc(u, v):
    """Shortest-arc rotation taking unit ``u`` to unit ``v``; opposite vectors turn about a fixed
    perpendicular axis."""
    return qnormalize(arc_scaled(u, v))


@njit(cache=True, error_model="numpy")
def vec(row, i):
    return (row[i], row[i + 1], row[i + 2])


@njit(cache=True, error_model="numpy")
def quat(row, i):
    return (row[i], row[i + 1], row[i + 2], row[i + 3])


@njit(cache=True, error_model="numpy")
def angle_between(a, b):
    """Angle in radians of the rotation taking unit quaternion ``a`` to ``b``, accurate for small angles."""
    d = qmul(qconj(a), b)
    s = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    return 2.0 * np.arctan2(s, abs(d[3]))
