"""Scalar quaternion and vector helpers for the compiled kernels (numba), on tuples so that nothing is allocated.

The one home of these operations in compiled code, used by the constraint kernels (:mod:`retarget.constraints`)
and the solver kernels (:mod:`retarget.solver.kernels`). Same conventions as :mod:`retarget.rotations` (the
numpy home, for batches): ``(x, y, z, w)`` Hamilton quaternions, active rotations, vectors as 3-tuples,
column-vector 3x3 matrices as row-major 9-tuples.

Two normalisations, for two jobs: :func:`qunit` keeps the sign (the constraint kernels compare hemispheres);
:func:`qnormalize` also makes ``w >= 0`` and turns a zero or non-finite quaternion into the identity (the
solver's safe form for poses).
"""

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
def qunit(q):
    """``q`` scaled to unit length, its sign kept (``q`` must not be zero; see :func:`qnormalize`)."""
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
    return qunit(arc_scaled(u, v))


@njit(cache=True, inline="always", error_model="numpy")
def vec(row, i):
    """``row[i:i + 3]`` as a tuple. Inlined (one line): a kernel of its own is compiled again for every literal
    ``i`` a caller passes (``vec(row, 4)``, ``vec(row, TWIST_AXIS)``)."""
    return (row[i], row[i + 1], row[i + 2])


@njit(cache=True, inline="always", error_model="numpy")
def quat(row, i):
    """``row[i:i + 4]`` as a tuple, inlined like :func:`vec`."""
    return (row[i], row[i + 1], row[i + 2], row[i + 3])


@njit(cache=True, error_model="numpy")
def angle_between(a, b):
    """Angle in radians of the rotation taking unit quaternion ``a`` to ``b``, accurate for small angles."""
    d = qmul(qconj(a), b)
    s = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    return 2.0 * np.arctan2(s, abs(d[3]))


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
