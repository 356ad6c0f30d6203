"""The compiled constraint interface used by the DMIK solver's rectification step.

Every joint is one row of two flat arrays, so the solver can stay in numba:

* ``kinds``: ``(J,)`` int64, one of the ``KIND_*`` codes (``KIND_NONE`` for a free joint);
* ``params``: ``(J, PARAM_WIDTH)`` float64, the packed constraint of each joint
  (:func:`retarget.constraints.pack_constraints` builds both).

Common layout of a row (every kind):

* ``[0:4]`` the joint's reference rotation ``R0`` (xyzw), its local rest rotation: limits are expressed in the
  frame the joint has at rest, so they fit any bone-axis convention;
* ``[4:7]`` the bone axis ``b``: the unit direction of the bone in the joint's own local frame (towards its
  child at rest).

A local rotation ``q`` (relative to the parent) is judged as ``r = R0^-1 * q``; the bone direction it gives, in
the rest frame, is ``r b``. The rest of the layout is in :mod:`retarget.constraints.layout`.

``rectify(kind, row, q)`` returns the nearest allowed local rotation: the swing first (the bone direction
moved by the shortest arc to the nearest allowed direction), then the twist; a hinge is projected exactly.
``violation(kind, row, q)`` is the angle in radians between ``q`` and ``rectify(q)`` (0 inside).

For compiled callers, ``rectify_quat(kind, row, (x, y, z, w)) -> ((x, y, z, w), changed)`` allocates nothing
and is the fastest form (about 50 ns a call, see ``benchmarks/bench_constraints.py``); ``rectify_into`` writes
into a buffer. A row packed for another layout raises ``ValueError``: numba's cache does not notice when a
cached caller in another file (the solver) holds an older copy of these kernels.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from retarget.constraints.hinge import hinge_project
from retarget.constraints.kusudama import pack_swing_twist, swing_nearest
from retarget.constraints.layout import (
    KIND_CONE,
    KIND_HINGE,
    KIND_KUSUDAMA,
    KIND_NONE,
    KIND_TWIST,
    LAYOUT_VERSION,
    N_CONES,
    PARAM_WIDTH,
    VERSION,
)
from retarget.constraints.twist import twist_clamp
from retarget.errors import ConstraintError
from retarget.quat_kernels import angle_between, arc, qconj, qmul, qrot, quat, qunit, vec

__all__ = [
    "KIND_CONE",
    "KIND_HINGE",
    "KIND_KUSUDAMA",
    "KIND_NONE",
    "KIND_TWIST",
    "PARAM_WIDTH",
    "pack_cone",
    "rectify",
    "rectify_into",
    "rectify_pose",
    "rectify_quat",
    "violation",
    "violation_deg",
    "violations",
]


@njit(cache=True, error_model="numpy")
def rectify_quat(kind, row, q):
    """``(q', changed)`` for a local rotation given as an xyzw 4-tuple: the nearest allowed one, as a unit
    4-tuple in the hemisphere of ``q``, and whether it differs from ``q``. Allocates nothing: the fastest form
    for compiled callers. The dispatch is written out here, not inlined from smaller kernels: numba copies the
    whole body of an inlined kernel at every inlining, and nested inlinings cost 0.6 s of a first compile."""
    if kind == KIND_NONE:
        return q, False
    if row[VERSION] != LAYOUT_VERSION:
        raise ValueError("constraint row of another layout: repack it, or clear a stale numba cache")
    r0 = quat(row, 0)
    r = qunit(qmul(qconj(r0), q))
    # the allowed rotation-from-rest nearest to r
    changed = False
    if kind == KIND_HINGE:
        r, changed = hinge_project(row, r)
    elif kind == KIND_CONE or kind == KIND_KUSUDAMA or kind == KIND_TWIST:
        x = qrot(r, vec(row, 4))
        if row[N_CONES] > 0.0:
            inside, y = swing_nearest(row, x)
            if not inside:
                r = qmul(arc(x, y), r)
                x = y
                changed = True
        r, twisted = twist_clamp(row, r, x)
        changed = changed or twisted
    if not changed:
        return q, False
    o = qunit(qmul(r0, r))
    if o[0] * q[0] + o[1] * q[1] + o[2] * q[2] + o[3] * q[3] < 0.0:
        o = (-o[0], -o[1], -o[2], -o[3])
    return o, True


@njit(cache=True, inline="always", error_model="numpy")
def rectify_into(kind, row, q, out):
    """Write the allowed local rotation nearest to ``q`` into ``out`` (both ``(4,)`` xyzw); ``True`` when it
    differs from ``q``. ``out`` keeps the hemisphere of ``q``; ``out`` may be ``q``. Inlined into compiled
    callers."""
    o, changed = rectify_quat(kind, row, (q[0], q[1], q[2], q[3]))
    out[0], out[1], out[2], out[3] = o
    return changed


@njit(cache=True, error_model="numpy")
def rectify(kind, row, q):
    """The allowed local rotation nearest to ``q`` (xyzw, relative to the parent)."""
    o, _ = rectify_quat(kind, row, (q[0], q[1], q[2], q[3]))
    out = np.empty(4)
    out[0], out[1], out[2], out[3] = o
    return out


@njit(cache=True, error_model="numpy")
def violation(kind, row, q):
    """Angle in radians by which local rotation ``q`` lies outside the joint's limits (0 inside): the angle of
    the rotation from ``q`` to ``rectify(q)``."""
    qt = qunit((q[0], q[1], q[2], q[3]))
    o, changed = rectify_quat(kind, row, qt)
    return angle_between(qt, o) if changed else 0.0


@njit(cache=True, error_model="numpy")
def rectify_pose(kinds, params, rotations):
    """``(N, J, 4)`` local rotations, each rectified by its joint's row."""
    out = np.empty_like(rotations)
    for f in range(rotations.shape[0]):
        for j in range(rotations.shape[1]):
            q = rotations[f, j]
            o, _ = rectify_quat(kinds[j], params[j], (q[0], q[1], q[2], q[3]))
            out[f, j, 0], out[f, j, 1], out[f, j, 2], out[f, j, 3] = o
    return out


@njit(cache=True, error_model="numpy")
def violations(kinds, params, rotations):
    """``(N, J)`` violation in radians of ``(N, J, 4)`` local rotations."""
    out = np.empty(rotations.shape[:2])
    for f in range(rotations.shape[0]):
        for j in range(rotations.shape[1]):
            out[f, j] = violation(kinds[j], params[j], rotations[f, j])
    return out


def _batch(rotations: np.ndarray, joints: int) -> np.ndarray:
    q = np.ascontiguousarray(rotations, dtype=np.float64)
    if q.shape[-2:] != (joints, 4):
        raise ConstraintError(f"rotations must be (..., {joints}, 4), got {q.shape}")
    return q.reshape(-1, joints, 4)


def rectify_all(kinds, params, rotations) -> np.ndarray:
    """Local rotations ``(..., J, 4)`` rectified joint by joint (for tests and post-processing)."""
    kinds = np.asarray(kinds, dtype=np.int64)
    q = _batch(rotations, len(kinds))
    return rectify_pose(kinds, np.ascontiguousarray(params, dtype=np.float64), q).reshape(np.shape(rotations))


def violation_deg(kinds, params, rotations) -> np.ndarray:
    """Violation in degrees of local rotations ``(..., J, 4)``, shape ``(...,  J)``, for tests, reports and
    plots. With a single ``kind`` and ``(PARAM_WIDTH,)`` row, ``rotations`` is ``(..., 4)``."""
    if np.ndim(kinds) == 0:
        q = np.asarray(rotations, dtype=np.float64)
        out = violation_deg(np.array([kinds]), np.asarray(params)[None], q[..., None, :])
        return out[..., 0]
    kinds = np.asarray(kinds, dtype=np.int64)
    q = _batch(rotations, len(kinds))
    rad = violations(kinds, np.ascontiguousarray(params, dtype=np.float64), q)
    return np.degrees(rad).reshape(np.shape(rotations)[:-1])


def pack_cone(rest_rotation, bone_axis, direction, angle_rad, twist_deg=None) -> np.ndarray:
    """A packed ``KIND_CONE`` row: the bone may swing up to ``angle_rad`` from ``direction`` (rest frame), and
    twist within ``twist_deg = (min, max)`` degrees if given."""
    return pack_swing_twist(rest_rotation, bone_axis, [direction], [angle_rad], twist_deg)
