"""Forward kinematics on quaternions, compiled (numba): every frame's joint positions and rotations at once.

The one compiled home of a skeleton's pose composition (:meth:`retarget.skeleton.Skeleton.compose_pose` calls
it): a loop over frames and joints (parents before children) with the scalar helpers of
:mod:`retarget.quat_kernels`, so that nothing is allocated per joint. Conventions as :mod:`retarget.rotations`:
``(x, y, z, w)`` Hamilton quaternions, metres.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from retarget.quat_kernels import qmul, qrot


@njit(cache=True, error_model="numpy")
def compose(parents, translations, rotations, base_rotation, base_translation, positions, out_rotations):
    """Fill ``positions`` ``(F, J, 3)`` and ``out_rotations`` ``(F, J, 4)`` (unit, ``w >= 0``) with the joints'
    places from ``(F, J, 3)`` local translations and ``(F, J, 4)`` local rotations; ``parents`` ``(J,)`` with
    ``parents[j] < j``, roots (``-1``) placed by ``base_rotation`` ``(4,)`` and ``base_translation`` ``(3,)``."""
    f, j = rotations.shape[0], rotations.shape[1]
    base_q = (base_rotation[0], base_rotation[1], base_rotation[2], base_rotation[3])
    base_t = (base_translation[0], base_translation[1], base_translation[2])
    for t in range(f):
        for k in range(j):
            p = parents[k]
            if p < 0:
                up_q, up_t = base_q, base_t
            else:
                r, x = out_rotations[t, p], positions[t, p]
                up_q, up_t = (r[0], r[1], r[2], r[3]), (x[0], x[1], x[2])
            lt = translations[t, k]
            lq = rotations[t, k]
            v = qrot(up_q, (lt[0], lt[1], lt[2]))
            q = qmul(up_q, (lq[0], lq[1], lq[2], lq[3]))
            positions[t, k, 0] = up_t[0] + v[0]
            positions[t, k, 1] = up_t[1] + v[1]
            positions[t, k, 2] = up_t[2] + v[2]
            for i in range(4):
                out_rotations[t, k, i] = q[i]
        for k in range(j):  # unit length, w >= 0 (after the children used the composed ones)
            q = out_rotations[t, k]
            s = 1.0 / np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
            if q[3] < 0:
                s = -s
            for i in range(4):
                q[i] *= s
