"""Batched quaternion and matrix helpers.

Conventions used everywhere in ``retarget``:

* quaternions are ``(..., 4)`` arrays in **xyzw** order (the numpy layout of USD's ``quatf[]`` and rerun's),
  Hamilton product, unit length, active rotations (``q`` rotates a vector ``v`` to ``q v q*``);
* matrices are column-vector: ``p' = M @ p``; a 4x4 transform holds its translation in ``M[:3, 3]``.

Every function broadcasts over leading dimensions; none loops in Python.
"""

from __future__ import annotations

import numpy as np

_EPS = 1e-12


def cross3(a, b) -> np.ndarray:
    """The cross product of two single 3-vectors (``(3,)`` each), the very values ``np.cross`` gives, without its
    broadcasting set-up (15 times faster on one pair: for the Python loops that build joint limits)."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return np.array((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))


def quat_identity(shape: tuple[int, ...] = ()) -> np.ndarray:
    """Identity quaternions of the given leading shape, ``shape + (4,)``."""
    q = np.zeros((*shape, 4))
    q[..., 3] = 1.0
    return q


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternions; a zero quaternion becomes the identity."""
    q = np.asarray(q, dtype=np.float64)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    out = np.where(n > _EPS, q / np.where(n > _EPS, n, 1.0), 0.0)
    out[..., 3] = np.where(n[..., 0] > _EPS, out[..., 3], 1.0)
    return out


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate, the inverse of a unit quaternion."""
    q = np.asarray(q, dtype=np.float64)
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


quat_inverse = quat_conjugate


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` (..., 3) by unit quaternions ``q`` (..., 4)."""
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    u = q[..., :3]
    w = q[..., 3:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4)."""
    q = np.asarray(q, dtype=np.float64)
    x, y, z, w = np.moveaxis(q, -1, 0)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    m = np.stack(
        [
            1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
            2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
            2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy),
        ],
        axis=-1,
    )  # fmt: skip
    return m.reshape(*q.shape[:-1], 3, 3)


def quat_up_row(q: np.ndarray) -> np.ndarray:
    """The middle row ``(..., 3)`` of the rotation matrices of unit quaternions ``q`` (..., 4): ``row @ v`` is the
    height (Y, the library's up) of the rotated vector ``v``, without building the whole matrices."""
    x, y, z, w = np.moveaxis(np.asarray(q, dtype=np.float64), -1, 0)
    return np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1)


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) of rotation matrices (..., 3, 3), w >= 0.

    Shepperd's method: pick the largest of the four diagonal combinations, so it is stable for any angle.
    Matrices with scale are accepted; the columns are normalised first.
    """
    m = np.asarray(m, dtype=np.float64)[..., :3, :3]
    # each column's length, summed row by row as np.linalg.norm sums them (the same bits, without its slow
    # strided reduction)
    norms = np.sqrt(m[..., 0:1, :] * m[..., 0:1, :] + m[..., 1:2, :] * m[..., 1:2, :] + m[..., 2:3, :] * m[..., 2:3, :])
    m = m / np.maximum(norms, _EPS)
    shape = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    m00, m11, m22 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    trace = m00 + m11 + m22
    best = np.argmax(np.stack([trace, m00, m11, m22], axis=-1), axis=-1)
    q = np.empty((len(m), 4))
    # each matrix through its own branch only (the same arithmetic as computing all four and picking one)
    for branch in range(4):
        at = np.flatnonzero(best == branch)
        if not len(at):
            continue
        b = m[at]
        d0, d1, d2 = m00[at], m11[at], m22[at]
        if branch == 0:  # w largest
            s = np.sqrt(np.maximum(1.0 + trace[at], _EPS)) * 2
            q[at] = np.stack([(b[:, 2, 1] - b[:, 1, 2]) / s, (b[:, 0, 2] - b[:, 2, 0]) / s,
                              (b[:, 1, 0] - b[:, 0, 1]) / s, 0.25 * s], axis=-1)  # fmt: skip
        elif branch == 1:
            s = np.sqrt(np.maximum(1.0 + d0 - d1 - d2, _EPS)) * 2
            q[at] = np.stack([0.25 * s, (b[:, 0, 1] + b[:, 1, 0]) / s,
                              (b[:, 0, 2] + b[:, 2, 0]) / s, (b[:, 2, 1] - b[:, 1, 2]) / s], axis=-1)  # fmt: skip
        elif branch == 2:
            s = np.sqrt(np.maximum(1.0 - d0 + d1 - d2, _EPS)) * 2
            q[at] = np.stack([(b[:, 0, 1] + b[:, 1, 0]) / s, 0.25 * s,
                              (b[:, 1, 2] + b[:, 2, 1]) / s, (b[:, 0, 2] - b[:, 2, 0]) / s], axis=-1)  # fmt: skip
        else:
            s = np.sqrt(np.maximum(1.0 - d0 - d1 + d2, _EPS)) * 2
            q[at] = np.stack([(b[:, 0, 2] + b[:, 2, 0]) / s, (b[:, 1, 2] + b[:, 2, 1]) / s,
                              0.25 * s, (b[:, 1, 0] - b[:, 0, 1]) / s], axis=-1)  # fmt: skip
    q = q.reshape(*shape, 4)
    q = quat_normalize(q)
    return np.where(q[..., 3:] < 0, -q, q)


def quat_from_axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Quaternions for rotations of ``angle`` radians about ``axis`` (..., 3), which need not be unit."""
    axis = np.asarray(axis, dtype=np.float64)
    angle = np.asarray(angle, dtype=np.float64)
    n = np.linalg.norm(axis, axis=-1, keepdims=True)
    unit = axis / np.maximum(n, _EPS)
    half = 0.5 * angle[..., None]
    return np.concatenate([unit * np.sin(half), np.cos(half)], axis=-1)


def quat_from_rotvec(rotvec: np.ndarray) -> np.ndarray:
    """Quaternions from rotation vectors (axis times angle in radians), (..., 3) -> (..., 4)."""
    rotvec = np.asarray(rotvec, dtype=np.float64)
    return quat_from_axis_angle(rotvec, np.linalg.norm(rotvec, axis=-1))


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) of unit quaternions, angle in [0, pi]."""
    q = quat_normalize(q)
    q = np.where(q[..., 3:] < 0, -q, q)
    s = np.linalg.norm(q[..., :3], axis=-1)
    angle = 2.0 * np.arctan2(s, q[..., 3])
    scale = np.where(s > _EPS, angle / np.where(s > _EPS, s, 1.0), 2.0)
    return q[..., :3] * scale[..., None]


def quat_angle(q: np.ndarray) -> np.ndarray:
    """Rotation angle in radians, in [0, pi], of each quaternion."""
    q = np.asarray(q, dtype=np.float64)
    s = np.linalg.norm(q[..., :3], axis=-1)
    return 2.0 * np.arctan2(s, np.abs(q[..., 3]))


def quat_angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle in radians of the rotation taking ``a`` to ``b``."""
    d = np.abs(np.sum(np.asarray(a) * np.asarray(b), axis=-1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))


def yaw_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``(...)`` radians: the signed angle about the vertical (+Y, right-handed) from the horizontal part of ``u``
    ``(..., 3)`` to that of ``v`` ``(..., 3)``; 0 where either is vertical."""
    a, b = u[..., [0, 2]], v[..., [0, 2]]
    return np.arctan2(a[..., 1] * b[..., 0] - a[..., 0] * b[..., 1], np.sum(a * b, axis=-1))


def quat_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Shortest-arc rotation taking directions ``u`` to ``v`` (..., 3); antiparallel pairs turn about any
    axis orthogonal to ``u``."""
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    u = u / np.maximum(np.linalg.norm(u, axis=-1, keepdims=True), _EPS)
    v = v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), _EPS)
    q = _arc(u, v)
    # near a half turn the half-way vector (u x v, 1 + u.v) loses its digits: go through a direction
    # orthogonal to u instead, two well-conditioned quarter turns
    anti = np.sum(u * v, axis=-1) < -1.0 + 1e-6
    if np.any(anti):
        ortho = np.cross(u, np.array([1.0, 0.0, 0.0]))
        small = np.linalg.norm(ortho, axis=-1) < 1e-3
        ortho = np.where(small[..., None], np.cross(u, np.array([0.0, 1.0, 0.0])), ortho)
        ortho = ortho / np.linalg.norm(ortho, axis=-1, keepdims=True)
        q = np.where(anti[..., None], quat_multiply(_arc(ortho, v), _arc(u, ortho)), q)
    return q


def _arc(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The shortest arc from unit ``u`` to unit ``v`` by the half-way formula; NaN-free, but inaccurate within
    about 1e-3 rad of a half turn (:func:`quat_between` handles that)."""
    q = np.concatenate([np.cross(u, v), (1.0 + np.sum(u * v, axis=-1))[..., None]], axis=-1)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(n > 1e-12, q / np.maximum(n, 1e-300), np.array([0.0, 0.0, 0.0, 1.0]))


_AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2}


def euler_to_quat(angles: np.ndarray, order: str = "ZYX") -> np.ndarray:
    """Quaternions from intrinsic Euler angles in radians.

    ``order`` names the axes as they are applied in sequence to the parent frame, the way BVH lists its
    channels: ``"ZYX"`` with angles ``(a, b, c)`` is ``Rz(a) @ Ry(b) @ Rx(c)``. ``angles`` is ``(..., 3)``
    in the same order as ``order``.
    """
    angles = np.asarray(angles, dtype=np.float64)
    order = order.upper()
    if len(order) != 3 or set(order) - set("XYZ"):
        raise ValueError(f"Euler order must be three letters of X, Y, Z, got {order!r}")
    q = quat_identity(angles.shape[:-1])
    for i, name in enumerate(order):
        axis = np.zeros(3)
        axis[_AXIS_INDEX[name]] = 1.0
        q = quat_multiply(q, quat_from_axis_angle(axis, angles[..., i]))
    return q


def quat_slerp(a: np.ndarray, b: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Spherical interpolation from ``a`` (t=0) to ``b`` (t=1) along the shorter arc."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[..., None]
    d = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(d < 0, -b, b)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    s = np.sin(theta)
    near = s < 1e-6
    wa = np.where(near, 1.0 - t, np.sin((1.0 - t) * theta) / np.where(near, 1.0, s))
    wb = np.where(near, t, np.sin(t * theta) / np.where(near, 1.0, s))
    return quat_normalize(wa * a + wb * b)


def quat_continuous(q: np.ndarray, axis: int = 0) -> np.ndarray:
    """Flip signs along ``axis`` (frames) so consecutive quaternions lie in the same hemisphere."""
    q = np.array(q, dtype=np.float64)
    q = np.moveaxis(q, axis, 0)
    if len(q) > 1:
        dots = np.sum(q[1:] * q[:-1], axis=-1)
        flips = np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)
        q[1:] *= flips[..., None]
    return np.moveaxis(q, 0, axis)


def transform_from_parts(translation: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """4x4 column-vector transforms (..., 4, 4) from translations (..., 3) and xyzw rotations (..., 4)."""
    translation = np.asarray(translation, dtype=np.float64)
    rotation = np.asarray(rotation, dtype=np.float64)
    shape = np.broadcast_shapes(translation.shape[:-1], rotation.shape[:-1])
    m = np.zeros((*shape, 4, 4))
    m[..., :3, :3] = quat_to_matrix(rotation)
    m[..., :3, 3] = translation
    m[..., 3, 3] = 1.0
    return m


def transform_points(m: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Apply 4x4 column-vector transforms (..., 4, 4) to points (..., 3)."""
    m = np.asarray(m, dtype=np.float64)
    return np.einsum("...ij,...j->...i", m[..., :3, :3], p) + m[..., :3, 3]


def swing_twist(q: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split rotations into ``swing * twist`` where ``twist`` turns about ``axis`` (unit, (..., 3))."""
    q = np.asarray(q, dtype=np.float64)
    axis = np.asarray(axis, dtype=np.float64)
    proj = np.sum(q[..., :3] * axis, axis=-1, keepdims=True) * axis
    twist = np.concatenate([proj, q[..., 3:]], axis=-1)
    degenerate = np.linalg.norm(twist, axis=-1) < 1e-9
    twist = np.where(degenerate[..., None], quat_identity(q.shape[:-1]), quat_normalize(twist))
    swing = quat_multiply(q, quat_conjugate(twist))
    return swing, twist
