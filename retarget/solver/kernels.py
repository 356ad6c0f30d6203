"""The compiled DMIK solver: numba kernels on the flat model arrays that :class:`retarget.solver.dmik.DmikSolver`
builds (the algorithm is described in :mod:`retarget.solver.dmik`).

Entry points: :func:`solve_frames` (a clip, each frame warm-started from the one before; one frame is a clip of
one) and :func:`evaluate` (the objective of a pose). The model is passed as arrays:

* ``parents (J,)``; ``order (T,)`` the visited bones, children first; ``start (T + 1,)``, ``list_eff (L,)``,
  ``list_factor (L,)`` the effectors each visited bone sees (CSR) with their falloff factors;
* ``eff_joint (E,)``, ``eff_offset (E, 3)`` metres in the joint frame, ``eff_wpos (E,)``, ``eff_wori (E, 3)``;
* ``kinds (J,)``, ``params (J, PARAM_WIDTH)`` the packed joint constraints (:mod:`retarget.constraints.compiled`);
* ``cfg (CFG_WIDTH,)`` the settings, indexed by the ``_BASIS ... _TOL_LONG`` constants below.

Per-frame state is packed into rows whose offsets are the named constants below (``GOAL_WIDTH``,
``EFF_WIDTH``, ``GLOB_WIDTH``).
"""

from __future__ import annotations

import numba.experimental.function_type  # noqa: F401 - types a PolishStep argument (WrapperAddressProtocol)
import numpy as np
from numba import njit, types
from numba.core.types import WrapperAddressProtocol

from retarget.constraints.compiled import KIND_NONE, rectify_quat
from retarget.constraints.layout import HINGE_AXIS, KIND_HINGE
from retarget.quat_kernels import get4, put4, qclamp_angle, qconj, qmatrix, qmul, qnormalize, qrot
from retarget.solver.anderson import anderson_mix
from retarget.solver.qcp import rotation_from_entries

# Numba reference-counts every array passed to a compiled function, with an atomic operation that does not go
# away when the function is inlined. The hot code therefore keeps the state in a few packed arrays and makes
# one call per pass (``_pass``), not one per bone; below a pass only scalar and tuple helpers are called.

# cfg (CFG_WIDTH,): basis length s (metres), dampening (radians), tolerance (metres), translate the root (0/1),
# stabilize (0/1), Anderson history depth, one global objective (0/1), aggregated pass (0/1), warm-start
# extrapolation (the fraction of the previous frame's change carried on), Gauss-Newton steps ending the passes,
# the tolerance (metres) of a frame with the first frame's budget (the first, and one whose goals jumped)
_BASIS, _DAMP, _TOL, _TRANSLATE, _STABILIZE, _ACCEL, _GLOBAL, _AGGREGATE, _EXTRAPOLATE, _POLISH, _TOL_LONG = range(11)
CFG_WIDTH = 11
# glob (J, GLOB_WIDTH): a joint's skeleton-space rotation (xyzw, at 0) and position (at _GPOS)
_GPOS = 4
GLOB_WIDTH = 7
# goal (E, GOAL_WIDTH): position weight (_WP), summed orientation weight (_WSUM), goal point (3, at _T),
# diag(w) G^T (row-major 3x3, at _WG)
_WP, _WSUM, _T, _WG = 0, 1, 2, 5
GOAL_WIDTH = 14
LAG_RATIO = 10.0
LAG_FLOOR = 25e-6
"""A frame of a clip whose objective is still above ``LAG_RATIO`` times the frame before's plus ``LAG_FLOOR``
(square metres, an RMS error of 5 mm) per unit of goal weight when its pass budget is spent gets the first
frame's budget: its goals jumped (a cut, a capture glitch: CMU's frame 0 is 0.64 m from frame 1) and 7 passes
with the polish, made to track motion, are far from enough (the frame after CMU's glitch stayed 177 mm off)."""
POLISH_MAX_COORDINATES = 600
"""The Gauss-Newton polish is skipped on skeletons with more coordinates than this (its normal equations are a
dense (D, D) array: 2.9 MB at 600; about 200 visited bones)."""
# eff (E, EFF_WIDTH): the effector point (3, at _P) and its orientation covariance R diag(w) G^T (row-major 3x3,
# at _N)
_P, _N = 0, 3
EFF_WIDTH = 12
# mom (J, MOM_WIDTH): the moments of the effectors of a joint's subtree about the joint's origin, u = p - o the
# effector point, v = t - o its goal: S_w = sum w (_MW), S_u = sum w u (3, _MU), S_v = sum w v (3, _MV),
# S_uv = sum w u v^T (row-major 3x3, _MUV), sum w |u|^2 (_MUU), sum w |v|^2 (_MVV), N = sum R diag(w) G^T
# (row-major 3x3, _MN) and the summed orientation weights (_MO); w the position weights
_MW, _MU, _MV, _MUV, _MUU, _MVV, _MN, _MO = 0, 1, 4, 7, 16, 17, 18, 27
MOM_WIDTH = 28


@njit(cache=True, error_model="numpy")
def _copy1(src, dst):
    """``dst[:] = src`` for (N,) arrays of one shape. Written as a loop: numba's slice assignment compiles its
    broadcasting and error-message machinery into every kernel that uses it (seconds of first-run compile)."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


@njit(cache=True, error_model="numpy")
def _copy2(src, dst):
    """``dst[:, :] = src`` for (N, M) arrays of one shape, as a loop (see :func:`_copy1`)."""
    for i in range(src.shape[0]):
        for k in range(src.shape[1]):
            dst[i, k] = src[i, k]


@njit(cache=True, error_model="numpy")
def _forward(parents, rot, trans, glob):
    """Skeleton-space rotation and position of every joint (``glob``) from local ``rot``, ``trans``."""
    for j in range(parents.shape[0]):
        p = parents[j]
        q = get4(rot, j)
        if p < 0:
            put4(glob, j, q)
            glob[j, _GPOS], glob[j, _GPOS + 1], glob[j, _GPOS + 2] = trans[j, 0], trans[j, 1], trans[j, 2]
        else:
            qp = get4(glob, p)
            put4(glob, j, qmul(qp, q))
            d = qrot(qp, (trans[j, 0], trans[j, 1], trans[j, 2]))
            for k in range(3):
                glob[j, _GPOS + k] = glob[p, _GPOS + k] + d[k]


@njit(cache=True, error_model="numpy")
def _place_effectors(eff_joint, eff_offset, goal, glob, eff):
    """Effector points and orientation covariances ``R_joint diag(w) G^T`` from the joint frames."""
    for e in range(eff_joint.shape[0]):
        j = eff_joint[e]
        q = get4(glob, j)
        d = qrot(q, (eff_offset[e, 0], eff_offset[e, 1], eff_offset[e, 2]))
        for k in range(3):
            eff[e, _P + k] = glob[j, _GPOS + k] + d[k]
        r = qmatrix(q)
        for i in range(3):
            for k in range(3):
                eff[e, _N + 3 * i + k] = (
                    r[3 * i] * goal[e, _WG + k]
                    + r[3 * i + 1] * goal[e, _WG + 3 + k]
                    + r[3 * i + 2] * goal[e, _WG + 6 + k]
                )


@njit(cache=True, error_model="numpy")
def _prepare_goals(eff_wpos, eff_wori, goal_pos, goal_rot, ok, goal):
    """Per-frame weights, goal points and ``diag(w) G^T`` (``goal``). A goal position or orientation that is not
    finite switches that part of the effector off for the frame (``ok[e] = (position, orientation)``)."""
    for e in range(eff_wpos.shape[0]):
        ok[e, 0] = np.isfinite(goal_pos[e, 0]) and np.isfinite(goal_pos[e, 1]) and np.isfinite(goal_pos[e, 2])
        ok[e, 1] = True
        for a in range(4):
            ok[e, 1] = ok[e, 1] and np.isfinite(goal_rot[e, a])
        for a in range(3):
            goal[e, _T + a] = goal_pos[e, a] if ok[e, 0] else 0.0
        goal[e, _WP] = eff_wpos[e] if ok[e, 0] else 0.0
        g = qmatrix(qnormalize(get4(goal_rot, e)) if ok[e, 1] else (0.0, 0.0, 0.0, 1.0))
        goal[e, _WSUM] = 0.0
        for a in range(3):
            w = eff_wori[e, a] if ok[e, 1] else 0.0
            goal[e, _WSUM] += w
            for k in range(3):
                goal[e, _WG + 3 * a + k] = w * g[3 * k + a]


@njit(cache=True, error_model="numpy")
def _effector_errors(goal, eff, s2, err):
    """The objective F and each effector's error: the weighted RMS distance of its point pairs (metres)."""
    total = 0.0
    for e in range(goal.shape[0]):
        dx, dy, dz = eff[e, _P] - goal[e, _T], eff[e, _P + 1] - goal[e, _T + 1], eff[e, _P + 2] - goal[e, _T + 2]
        fe = goal[e, _WP] * (dx * dx + dy * dy + dz * dz)
        if goal[e, _WSUM] > 0.0:
            fe += 2.0 * s2 * max(0.0, goal[e, _WSUM] - (eff[e, _N] + eff[e, _N + 4] + eff[e, _N + 8]))
        total += fe
        w = goal[e, _WP] + goal[e, _WSUM]
        err[e] = np.sqrt(fe / w) if w > 0.0 else 0.0
    return total


@njit(cache=True, error_model="numpy")
def _pass(order, start, parents, list_eff, list_factor, eff_joint, kinds, params, cfg, goal, rot, trans, glob, eff,
          mom):  # fmt: skip
    """One pass: each visited bone, children first, takes its step (best rotation and, for a free root,
    translation; clamp; rectify; keep unless it makes the bone's deviation worse).

    Two ways to get a bone's QCP sums, the same steps up to rounding. Per effector (``cfg[_AGGREGATE] == 0``,
    needed with a shielding falloff): the bone loops over the effectors of its subtree, which follow each step,
    O(effectors x depth). Aggregated (every falloff factor 1): ``mom`` (J, MOM_WIDTH) holds each joint's subtree
    moments about its origin, built from its own effectors plus its children's after their steps and turned with
    the joint's own step, O(joints + effectors); ``eff`` is then left stale (the caller places the effectors).
    """
    s2 = cfg[_BASIS] * cfg[_BASIS]
    half_damp_cos = np.cos(0.5 * cfg[_DAMP])
    aggregate = cfg[_AGGREGATE] > 0.0
    n = parents.shape[0]
    if aggregate:
        for j in range(n):
            for k in range(MOM_WIDTH):
                mom[j, k] = 0.0
        for e in range(eff_joint.shape[0]):
            j = eff_joint[e]
            w = goal[e, _WP]
            if w > 0.0:
                a = (
                    eff[e, _P] - glob[j, _GPOS],
                    eff[e, _P + 1] - glob[j, _GPOS + 1],
                    eff[e, _P + 2] - glob[j, _GPOS + 2],
                )
                v = (goal[e, _T] - glob[j, _GPOS], goal[e, _T + 1] - glob[j, _GPOS + 1],
                     goal[e, _T + 2] - glob[j, _GPOS + 2])  # fmt: skip
                mom[j, _MW] += w
                for i in range(3):
                    mom[j, _MU + i] += w * a[i]
                    mom[j, _MV + i] += w * v[i]
                    for k in range(3):
                        mom[j, _MUV + 3 * i + k] += w * a[i] * v[k]
                mom[j, _MUU] += w * (a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
                mom[j, _MVV] += w * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
            if goal[e, _WSUM] > 0.0:
                for k in range(9):
                    mom[j, _MN + k] += eff[e, _N + k]
                mom[j, _MO] += goal[e, _WSUM]
    bi = 0
    for b in range(n - 1, -1, -1):
        visited = bi < order.shape[0] and order[bi] == b
        if not visited and not aggregate:
            continue
        lo = hi = 0
        if visited:
            lo, hi = start[bi], start[bi + 1]
            bi += 1
        p = parents[b]
        ox, oy, oz = glob[b, _GPOS], glob[b, _GPOS + 1], glob[b, _GPOS + 2]
        if visited:
            if aggregate:
                # covariance M = sum w u v^T of the bone-centred pairs, E0, and the position pairs' centroid sums
                m00, m01, m02 = (
                    mom[b, _MUV] + s2 * mom[b, _MN],
                    mom[b, _MUV + 1] + s2 * mom[b, _MN + 1],
                    mom[b, _MUV + 2] + s2 * mom[b, _MN + 2],
                )
                m10, m11, m12 = (
                    mom[b, _MUV + 3] + s2 * mom[b, _MN + 3],
                    mom[b, _MUV + 4] + s2 * mom[b, _MN + 4],
                    mom[b, _MUV + 5] + s2 * mom[b, _MN + 5],
                )
                m20, m21, m22 = (
                    mom[b, _MUV + 6] + s2 * mom[b, _MN + 6],
                    mom[b, _MUV + 7] + s2 * mom[b, _MN + 7],
                    mom[b, _MUV + 8] + s2 * mom[b, _MN + 8],
                )
                e0 = 0.5 * (mom[b, _MUU] + mom[b, _MVV]) + s2 * mom[b, _MO]
                wtot = mom[b, _MW]
                cux, cuy, cuz = mom[b, _MU], mom[b, _MU + 1], mom[b, _MU + 2]
                cvx, cvy, cvz = mom[b, _MV], mom[b, _MV + 1], mom[b, _MV + 2]
            else:
                m00 = m01 = m02 = m10 = m11 = m12 = m20 = m21 = m22 = 0.0
                e0 = wtot = 0.0
                cux = cuy = cuz = cvx = cvy = cvz = 0.0
                for li in range(lo, hi):
                    f = list_factor[li]
                    if f <= 0.0:
                        continue
                    e = list_eff[li]
                    w = f * goal[e, _WP]
                    if w > 0.0:
                        ax, ay, az = eff[e, _P] - ox, eff[e, _P + 1] - oy, eff[e, _P + 2] - oz
                        bx, by, bz = goal[e, _T] - ox, goal[e, _T + 1] - oy, goal[e, _T + 2] - oz
                        wax, way, waz = w * ax, w * ay, w * az
                        m00 += wax * bx
                        m01 += wax * by
                        m02 += wax * bz
                        m10 += way * bx
                        m11 += way * by
                        m12 += way * bz
                        m20 += waz * bx
                        m21 += waz * by
                        m22 += waz * bz
                        e0 += 0.5 * w * (ax * ax + ay * ay + az * az + bx * bx + by * by + bz * bz)
                        wtot += w
                        cux += wax
                        cuy += way
                        cuz += waz
                        cvx += w * bx
                        cvy += w * by
                        cvz += w * bz
                    if goal[e, _WSUM] > 0.0:
                        fs = f * s2
                        m00 += fs * eff[e, _N]
                        m01 += fs * eff[e, _N + 1]
                        m02 += fs * eff[e, _N + 2]
                        m10 += fs * eff[e, _N + 3]
                        m11 += fs * eff[e, _N + 4]
                        m12 += fs * eff[e, _N + 5]
                        m20 += fs * eff[e, _N + 6]
                        m21 += fs * eff[e, _N + 7]
                        m22 += fs * eff[e, _N + 8]
                        e0 += fs * goal[e, _WSUM]
            is_root = p < 0
            free_root = is_root and cfg[_TRANSLATE] > 0.0
            translate = free_root and wtot > 0.0
            gap = 0.0
            if translate:
                # centre both point sets on their weighted centroids: the rotation is then about the centroid
                noise = 1e-12 * e0  # below this the centred covariance is rounding (one point turns about itself)
                cux, cuy, cuz = cux / wtot, cuy / wtot, cuz / wtot
                cvx, cvy, cvz = cvx / wtot, cvy / wtot, cvz / wtot
                m00 -= wtot * cux * cvx
                m01 -= wtot * cux * cvy
                m02 -= wtot * cux * cvz
                m10 -= wtot * cuy * cvx
                m11 -= wtot * cuy * cvy
                m12 -= wtot * cuy * cvz
                m20 -= wtot * cuz * cvx
                m21 -= wtot * cuz * cvy
                m22 -= wtot * cuz * cvz
                e0 -= 0.5 * wtot * (cux * cux + cuy * cuy + cuz * cuz + cvx * cvx + cvy * cvy + cvz * cvz)
                gap = wtot * ((cux - cvx) ** 2 + (cuy - cvy) ** 2 + (cuz - cvz) ** 2)
                size = m00 * m00 + m01 * m01 + m02 * m02 + m10 * m10 + m11 * m11 + m12 * m12
                if size + m20 * m20 + m21 * m21 + m22 * m22 <= noise * noise:
                    m00 = m01 = m02 = m10 = m11 = m12 = m20 = m21 = m22 = 0.0
            qb = get4(glob, b)
            if kinds[b] == KIND_HINGE and not is_root:
                # one axis: the exact best turn about it, not the best free turn with its swing dropped
                a = qrot(qb, (params[b, HINGE_AXIS], params[b, HINGE_AXIS + 1], params[b, HINGE_AXIS + 2]))
                q = _hinge_turn(a, (m00, m01, m02, m10, m11, m12, m20, m21, m22), cfg[_DAMP])
            else:
                q = rotation_from_entries((m00, m01, m02, m10, m11, m12, m20, m21, m22), e0)
                if not free_root and q[3] < half_damp_cos:
                    q = qclamp_angle(q, cfg[_DAMP])
            qp = (0.0, 0.0, 0.0, 1.0) if is_root else get4(glob, p)
            local = qnormalize(qmul(qconj(qp), qmul(q, qb)))
            if kinds[b] != KIND_NONE:
                local = _rectified(kinds[b], params[b], local)
            new = qmul(qp, local)
            d0, d1, d2, d3, d4, d5, d6, d7, d8 = qmatrix(qmul(new, qconj(qb)))
            # tr(D M) - tr(M): half the decrease of the bone's weighted deviation (plus the centroid term for a root)
            gain = d0 * m00 + d1 * m10 + d2 * m20 + d3 * m01 + d4 * m11 + d5 * m21 + d6 * m02 + d7 * m12 + d8 * m22
            gain -= m00 + m11 + m22
            if not (cfg[_STABILIZE] > 0.0 and 2.0 * gain + gap < -1e-12 * (e0 + gap)):
                tx = ty = tz = 0.0
                if translate:
                    tx = cvx - (d0 * cux + d1 * cuy + d2 * cuz)
                    ty = cvy - (d3 * cux + d4 * cuy + d5 * cuz)
                    tz = cvz - (d6 * cux + d7 * cuy + d8 * cuz)
                    trans[b, 0] += tx
                    trans[b, 1] += ty
                    trans[b, 2] += tz
                    glob[b, _GPOS] += tx
                    glob[b, _GPOS + 1] += ty
                    glob[b, _GPOS + 2] += tz
                put4(rot, b, local)
                put4(glob, b, new)
                if aggregate:
                    if not is_root:  # a root's moments are not used after its step
                        # turn the moments that carry a moved vector: S_u, the columns of S_uv and of N
                        for c in range(7):
                            r = _MU if c == 0 else (_MUV + c - 1 if c < 4 else _MN + c - 4)
                            st = 1 if c == 0 else 3
                            n0, n1, n2 = mom[b, r], mom[b, r + st], mom[b, r + 2 * st]
                            mom[b, r] = d0 * n0 + d1 * n1 + d2 * n2
                            mom[b, r + st] = d3 * n0 + d4 * n1 + d5 * n2
                            mom[b, r + 2 * st] = d6 * n0 + d7 * n1 + d8 * n2
                else:
                    for li in range(lo, hi):
                        e = list_eff[li]
                        ax, ay, az = eff[e, _P] - ox, eff[e, _P + 1] - oy, eff[e, _P + 2] - oz
                        eff[e, _P] = ox + tx + d0 * ax + d1 * ay + d2 * az
                        eff[e, _P + 1] = oy + ty + d3 * ax + d4 * ay + d5 * az
                        eff[e, _P + 2] = oz + tz + d6 * ax + d7 * ay + d8 * az
                        if goal[e, _WSUM] > 0.0:
                            for k in range(3):
                                n0, n1, n2 = eff[e, _N + k], eff[e, _N + 3 + k], eff[e, _N + 6 + k]
                                eff[e, _N + k] = d0 * n0 + d1 * n1 + d2 * n2
                                eff[e, _N + 3 + k] = d3 * n0 + d4 * n1 + d5 * n2
                                eff[e, _N + 6 + k] = d6 * n0 + d7 * n1 + d8 * n2
        if aggregate and p >= 0 and (mom[b, _MW] > 0.0 or mom[b, _MO] > 0.0):
            # add the subtree's moments to the parent's, moved from this origin to the parent's (by dl)
            dl = (ox - glob[p, _GPOS], oy - glob[p, _GPOS + 1], oz - glob[p, _GPOS + 2])
            sw = mom[b, _MW]
            mom[p, _MW] += sw
            for i in range(3):
                for k in range(3):
                    mom[p, _MUV + 3 * i + k] += (
                        mom[b, _MUV + 3 * i + k]
                        + mom[b, _MU + i] * dl[k]
                        + dl[i] * mom[b, _MV + k]
                        + sw * dl[i] * dl[k]
                    )
            for i in range(3):
                mom[p, _MUU] += dl[i] * (2.0 * mom[b, _MU + i] + sw * dl[i])
                mom[p, _MVV] += dl[i] * (2.0 * mom[b, _MV + i] + sw * dl[i])
                mom[p, _MU + i] += mom[b, _MU + i] + sw * dl[i]
                mom[p, _MV + i] += mom[b, _MV + i] + sw * dl[i]
            mom[p, _MUU] += mom[b, _MUU]
            mom[p, _MVV] += mom[b, _MVV]
            for k in range(9):
                mom[p, _MN + k] += mom[b, _MN + k]
            mom[p, _MO] += mom[b, _MO]


@njit(cache=True, inline="always", error_model="numpy")
def _hinge_turn(a, m, max_angle):
    r"""The turn about the unit axis ``a`` (3-tuple) by at most ``max_angle`` radians that maximises
    :math:`\mathrm{tr}(D M)` for the covariance ``m`` (row-major 9-tuple): with
    :math:`D = \cos\delta\, I + \sin\delta\, [a]_\times + (1 - \cos\delta)\, a a^T`,
    :math:`\mathrm{tr}(D M) = \cos\delta\,(\mathrm{tr} M - a^T M a) + \sin\delta\, S + a^T M a` with
    :math:`S = a \cdot (M_{12} - M_{21}, M_{20} - M_{02}, M_{01} - M_{10})`, largest at
    :math:`\delta = \mathrm{atan2}(S, \mathrm{tr} M - a^T M a)`, and unimodal round the circle, so the clamp
    keeps the best turn within the dampening."""
    ax, ay, az = a
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m
    ama = (ax * (m00 * ax + m01 * ay + m02 * az) + ay * (m10 * ax + m11 * ay + m12 * az)
           + az * (m20 * ax + m21 * ay + m22 * az))  # fmt: skip
    c = m00 + m11 + m22 - ama
    s = ax * (m12 - m21) + ay * (m20 - m02) + az * (m01 - m10)
    delta = np.arctan2(s, c)
    delta = min(max(delta, -max_angle), max_angle)
    h = np.sin(0.5 * delta)
    return ax * h, ay * h, az * h, np.cos(0.5 * delta)


@njit(cache=True, error_model="numpy")
def _rectified(kind, row, q):
    """The allowed local rotation nearest to the 4-tuple ``q``, unit with ``w >= 0``. The constraint kernel is a
    call, not inlined here: compiled once, it serves the solver and the reports' violations alike."""
    o, _ = rectify_quat(kind, row, q)
    return qnormalize(o)


@njit(cache=True, error_model="numpy")
def _rectify_pose(kinds, params, rot):
    """Normalise every local rotation and bring it inside its joint's constraint: ``rot`` (J, 4) one pose, or
    (F * J, 4) the poses of F frames one after another (joint ``j`` of frame ``f`` in row ``f * J + j``), so that
    a clip is one call of this kernel, not one per frame."""
    n = kinds.shape[0]
    j = 0
    for i in range(rot.shape[0]):
        q = qnormalize(get4(rot, i))
        if kinds[j] != KIND_NONE:
            q = _rectified(kinds[j], params[j], q)
        put4(rot, i, q)
        j = j + 1 if j + 1 < n else 0


@njit(cache=True, error_model="numpy")
def _final_errors(eff_joint, eff_wori, goal_rot, ok, goal, eff, glob, pos_err, ori_err):
    """Distance (metres) and angle (degrees) of each effector from its goal; NaN for a goal that was not
    finite, 0 degrees for an effector with no orientation weight."""
    for e in range(eff_joint.shape[0]):
        dx, dy, dz = eff[e, _P] - goal[e, _T], eff[e, _P + 1] - goal[e, _T + 1], eff[e, _P + 2] - goal[e, _T + 2]
        pos_err[e] = np.sqrt(dx * dx + dy * dy + dz * dz) if ok[e, 0] else np.nan
        axes = 0
        one = 0
        for a in range(3):
            if eff_wori[e, a] > 0.0:
                axes += 1
                one = a
        if axes == 0:
            ori_err[e] = 0.0
        elif not ok[e, 1]:
            ori_err[e] = np.nan
        else:
            r = qmul(qconj(qnormalize(get4(goal_rot, e))), get4(glob, eff_joint[e]))
            if axes >= 2:
                s = np.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
                ori_err[e] = np.degrees(2.0 * np.arctan2(s, abs(r[3])))
            else:
                v = qrot(r, (1.0 if one == 0 else 0.0, 1.0 if one == 1 else 0.0, 1.0 if one == 2 else 0.0))
                ori_err[e] = np.degrees(np.arccos(min(1.0, max(-1.0, v[one]))))


@njit(cache=True, error_model="numpy")
def _chart(order, parents, rot0, rot, trans, x):
    """Coordinates of a pose near ``rot0``: the vector part of ``rot0^-1 rot`` of each visited bone (``w >= 0``),
    then the translation of each visited root."""
    k = 0
    for i in range(order.shape[0]):
        b = order[i]
        r = qmul(qconj(get4(rot0, b)), get4(rot, b))
        sign = 1.0 if r[3] >= 0.0 else -1.0
        x[k], x[k + 1], x[k + 2] = sign * r[0], sign * r[1], sign * r[2]
        k += 3
        if parents[b] < 0:
            x[k], x[k + 1], x[k + 2] = trans[b, 0], trans[b, 1], trans[b, 2]
            k += 3


@njit(cache=True, error_model="numpy")
def _unchart(order, parents, rot0, x, rot, trans):
    """The pose of coordinates ``x`` (inverse of :func:`_chart`; a vector part longer than 1 is a half turn)."""
    k = 0
    for i in range(order.shape[0]):
        b = order[i]
        vx, vy, vz = x[k], x[k + 1], x[k + 2]
        k += 3
        s = vx * vx + vy * vy + vz * vz
        if s > 1.0:
            r = np.sqrt(s)
            vx, vy, vz, s = vx / r, vy / r, vz / r, 1.0
        put4(rot, b, qnormalize(qmul(get4(rot0, b), (vx, vy, vz, np.sqrt(1.0 - s)))))
        if parents[b] < 0:
            trans[b, 0], trans[b, 1], trans[b, 2] = x[k], x[k + 1], x[k + 2]
            k += 3


def _effector_bones(order, start, list_eff, n_eff):
    """Invert the traversal's CSR lists (the effectors each visited bone sees) into, per effector, the visited
    bones that see it: ``(anc_start (E + 1,), anc_bone (L,))``, ``anc_bone[anc_start[e]:anc_start[e + 1]]``
    indices into ``order``, ascending. Numpy, run once per solver: no kernel to compile on a first run."""
    bone = np.repeat(np.arange(order.shape[0], dtype=np.int64), np.diff(start))
    by_effector = np.lexsort((bone, list_eff))
    anc_start = np.concatenate(([0], np.cumsum(np.bincount(list_eff, minlength=n_eff)))).astype(np.int64)
    return anc_start, np.ascontiguousarray(bone[by_effector], dtype=np.int64)


def _coupled_coordinates(order, parents, coord, dim):
    """For each of the ``dim`` coordinates of :func:`_chart`'s layout (0: none), the later coordinates of its bone
    and of the visited bones above it, and the earlier ones of its bone and of the visited bones below it, ascending:
    CSR lists ``(above_start (D + 1,), above, below_start (D + 1,), below)``. Numpy, run once per solver."""
    visited = np.full(parents.shape[0], -1, dtype=np.int64)
    visited[order] = np.arange(order.shape[0])
    width = np.where(parents[order] < 0, 6, 3)
    lows, highs = [np.empty(0, dtype=np.int64)], [np.empty(0, dtype=np.int64)]
    for i in range(order.shape[0]):
        mine = np.arange(coord[i], coord[i] + width[i])
        a = int(order[i])
        while a >= 0:
            ia = visited[a]
            if ia >= 0:
                low, high = np.meshgrid(mine, np.arange(coord[ia], coord[ia] + width[ia]), indexing="ij")
                keep = high > low
                lows.append(low[keep])
                highs.append(high[keep])
            a = int(parents[a])
    low, high = np.concatenate(lows), np.concatenate(highs)
    up = np.lexsort((high, low))
    down = np.lexsort((low, high))
    above_start = np.concatenate(([0], np.cumsum(np.bincount(low, minlength=dim)))).astype(np.int64)
    below_start = np.concatenate(([0], np.cumsum(np.bincount(high, minlength=dim)))).astype(np.int64)
    return (above_start, np.ascontiguousarray(high[up], dtype=np.int64), below_start,
            np.ascontiguousarray(low[down], dtype=np.int64))  # fmt: skip


@njit(cache=True, error_model="numpy")
def _normal_equations(order, parents, coord, eff_joint, anc_start, anc_bone, kinds, params, goal, glob, eff, s2,
                      translate, exact, above_start, above, below_start, below, hess, grad):  # fmt: skip
    """The Gauss-Newton system of :func:`_gauss_newton` into ``hess`` (its Cholesky factor, lower triangle, in
    place) and ``grad``; ``exact`` adds the residuals' own curvature (the full Hessian of :math:`F`: the
    goals a retarget cannot reach leave large residuals, and without it the steps fall short). False when the
    damped system is not positive definite. A hinge (not a root) turns about its axis only: its turn across the
    axis is held by a stiffness far above the system's."""
    dim = grad.shape[0]
    for a in range(dim):
        grad[a] = 0.0
        for c in range(dim):
            hess[a, c] = 0.0
    for e in range(eff_joint.shape[0]):
        lo, hi = anc_start[e], anc_start[e + 1]
        if hi == lo:
            continue
        w = goal[e, _WP]
        px, py, pz = eff[e, _P], eff[e, _P + 1], eff[e, _P + 2]
        rx, ry, rz = px - goal[e, _T], py - goal[e, _T + 1], pz - goal[e, _T + 2]
        # orientation: Q = s^2 sum_A w_A (I - X_A X_A^T) and the gradient -s^2 sum_A X_A x (w_A Y_A)
        q00 = q01 = q02 = q11 = q12 = q22 = 0.0
        c00 = c01 = c02 = c10 = c11 = c12 = c20 = c21 = c22 = 0.0
        ox = oy = oz = 0.0
        if goal[e, _WSUM] > 0.0:
            m = qmatrix(get4(glob, eff_joint[e]))
            for ax in range(3):
                wy0, wy1, wy2 = goal[e, _WG + 3 * ax], goal[e, _WG + 3 * ax + 1], goal[e, _WG + 3 * ax + 2]
                wa = np.sqrt(wy0 * wy0 + wy1 * wy1 + wy2 * wy2)
                if wa <= 0.0:
                    continue
                x0, x1, x2 = m[ax], m[3 + ax], m[6 + ax]
                q00 += s2 * wa * (1.0 - x0 * x0)
                q01 -= s2 * wa * x0 * x1
                q02 -= s2 * wa * x0 * x2
                q11 += s2 * wa * (1.0 - x1 * x1)
                q12 -= s2 * wa * x1 * x2
                q22 += s2 * wa * (1.0 - x2 * x2)
                ox -= s2 * (x1 * wy2 - x2 * wy1)
                oy -= s2 * (x2 * wy0 - x0 * wy2)
                oz -= s2 * (x0 * wy1 - x1 * wy0)
                if exact:
                    # s^2 w_A (X d^T - (d.X) I), d = X - Y: the axis's curvature under nested turns
                    d0, d1, d2 = wa * x0 - wy0, wa * x1 - wy1, wa * x2 - wy2
                    dx = d0 * x0 + d1 * x1 + d2 * x2
                    c00 += s2 * (x0 * d0 - dx)
                    c01 += s2 * x0 * d1
                    c02 += s2 * x0 * d2
                    c10 += s2 * x1 * d0
                    c11 += s2 * (x1 * d1 - dx)
                    c12 += s2 * x1 * d2
                    c20 += s2 * x2 * d0
                    c21 += s2 * x2 * d1
                    c22 += s2 * (x2 * d2 - dx)
        for ia in range(lo, hi):
            i = anc_bone[ia]
            b = order[i]
            ca = coord[i]
            ux, uy, uz = px - glob[b, _GPOS], py - glob[b, _GPOS + 1], pz - glob[b, _GPOS + 2]
            grad[ca] += w * (uy * rz - uz * ry) + ox
            grad[ca + 1] += w * (uz * rx - ux * rz) + oy
            grad[ca + 2] += w * (ux * ry - uy * rx) + oz
            if translate and parents[b] < 0 and w > 0.0:
                ct = ca + 3
                grad[ct] += w * rx
                grad[ct + 1] += w * ry
                grad[ct + 2] += w * rz
                for k in range(3):
                    hess[ct + k, ct + k] += w
            for ib in range(lo, hi):
                i2 = anc_bone[ib]
                b2 = order[i2]
                cb = coord[i2]
                vx, vy, vz = px - glob[b2, _GPOS], py - glob[b2, _GPOS + 1], pz - glob[b2, _GPOS + 2]
                uv = ux * vx + uy * vy + uz * vz
                # w ((u.v) I - v u^T) + Q, block (a, b)
                hess[ca, cb] += w * (uv - vx * ux) + q00
                hess[ca, cb + 1] += -w * vx * uy + q01
                hess[ca, cb + 2] += -w * vx * uz + q02
                hess[ca + 1, cb] += -w * vy * ux + q01
                hess[ca + 1, cb + 1] += w * (uv - vy * uy) + q11
                hess[ca + 1, cb + 2] += -w * vy * uz + q12
                hess[ca + 2, cb] += -w * vz * ux + q02
                hess[ca + 2, cb + 1] += -w * vz * uy + q12
                hess[ca + 2, cb + 2] += w * (uv - vz * uz) + q22
                if exact:
                    # the residual times the second derivative of the point under the turns of a over b:
                    # w (l r^T - (r.l) I) with l = p - o of the lower bone, transposed when a is the lower one;
                    # for a = b its symmetric part; plus the orientation's C alike
                    if b == b2:
                        lx, ly, lz = ux, uy, uz
                    elif b < b2:
                        lx, ly, lz = vx, vy, vz
                    else:
                        lx, ly, lz = ux, uy, uz
                    rl = rx * lx + ry * ly + rz * lz
                    m00, m01, m02 = w * (lx * rx - rl) + c00, w * lx * ry + c01, w * lx * rz + c02
                    m10, m11, m12 = w * ly * rx + c10, w * (ly * ry - rl) + c11, w * ly * rz + c12
                    m20, m21, m22 = w * lz * rx + c20, w * lz * ry + c21, w * (lz * rz - rl) + c22
                    if b == b2:
                        m01 = m10 = 0.5 * (m01 + m10)
                        m02 = m20 = 0.5 * (m02 + m20)
                        m12 = m21 = 0.5 * (m12 + m21)
                    elif b > b2:
                        m01, m10 = m10, m01
                        m02, m20 = m20, m02
                        m12, m21 = m21, m12
                    hess[ca, cb] += m00
                    hess[ca, cb + 1] += m01
                    hess[ca, cb + 2] += m02
                    hess[ca + 1, cb] += m10
                    hess[ca + 1, cb + 1] += m11
                    hess[ca + 1, cb + 2] += m12
                    hess[ca + 2, cb] += m20
                    hess[ca + 2, cb + 1] += m21
                    hess[ca + 2, cb + 2] += m22
                if translate and parents[b2] < 0 and w > 0.0:
                    # H_{a tau} = J_a^T J_tau = w [u_a]x (and its transpose below, in the pair (b2, b))
                    ct = cb + 3
                    hess[ca, ct + 1] -= w * uz
                    hess[ca, ct + 2] += w * uy
                    hess[ca + 1, ct] += w * uz
                    hess[ca + 1, ct + 2] -= w * ux
                    hess[ca + 2, ct] -= w * uy
                    hess[ca + 2, ct + 1] += w * ux
                    hess[ct + 1, ca] -= w * uz
                    hess[ct + 2, ca] += w * uy
                    hess[ct, ca + 1] += w * uz
                    hess[ct + 2, ca + 1] -= w * ux
                    hess[ct, ca + 2] -= w * uy
                    hess[ct + 1, ca + 2] += w * ux
    trace = 0.0
    for a in range(dim):
        trace += hess[a, a]
    stiff = 1e6 * trace / max(dim, 1)
    for i in range(order.shape[0]):
        b = order[i]
        if kinds[b] == KIND_HINGE and parents[b] >= 0:
            ax = qrot(get4(glob, b), (params[b, HINGE_AXIS], params[b, HINGE_AXIS + 1], params[b, HINGE_AXIS + 2]))
            c = coord[i]
            for k in range(3):
                for k2 in range(3):
                    hess[c + k, c + k2] += stiff * ((1.0 if k == k2 else 0.0) - ax[k] * ax[k2])
    # Marquardt damping (hinges' stiffness apart), then Cholesky in place (lower triangle)
    if not (trace > 0.0):
        return False
    for a in range(dim):
        hess[a, a] += 1e-3 * hess[a, a] + 1e-9 * trace / dim
    # the coordinates are ordered children first and two bones are coupled only when one is above the other, so
    # the factor has no fill-in: column c has entries in the rows of its bone and the bones above (``above``), and
    # row c in the columns of its bone and the bones below (``below``), CSR lists of coordinates
    for c in range(dim):
        v = hess[c, c]
        for kk in range(below_start[c], below_start[c + 1]):
            k = below[kk]
            v -= hess[c, k] * hess[c, k]
        if not (v > 0.0):
            return False
        d = np.sqrt(v)
        hess[c, c] = d
        for rr in range(above_start[c], above_start[c + 1]):
            r = above[rr]
            v = hess[r, c]
            for kk in range(below_start[c], below_start[c + 1]):
                k = below[kk]
                v -= hess[r, k] * hess[c, k]
            hess[r, c] = v / d
    return True


def _read(dtype, ndim: int):
    """The numba type of a C-contiguous array that a kernel only reads (mutable arrays convert to it)."""
    return types.Array(dtype, ndim, "C", readonly=True)


POLISH_SIGNATURE = types.boolean(*(_read(types.int64, 1),) * 11, _read(types.float64, 2), _read(types.float64, 1),
                                 *(_read(types.float64, 2),) * 3, types.float64[:, ::1], types.float64[::1],
                                 types.float64[:, ::1], types.float64[:, ::1])  # fmt: skip
"""The one signature :func:`_gauss_newton` is compiled for and :func:`solve_frames` calls it with (through a
:class:`PolishStep`): the arrays it only reads typed read-only, so that any caller's arrays convert to them."""


@njit(cache=True, error_model="numpy")
def _gauss_newton(order, parents, coord, eff_joint, anc_start, anc_bone, above_start, above, below_start, below, kinds,
                  params, cfg, goal, glob, eff, hess, grad, rot, trans):  # fmt: skip
    r"""One damped Gauss-Newton step on :math:`F` for every visited bone at once, applied to ``rot`` (J, 4),
    ``trans`` (J, 3) in place (unrectified; ``glob`` and ``eff`` must hold the current frames).

    The unknowns are a turn :math:`\omega_b` (radians, skeleton space) of each visited bone's subtree about its
    origin :math:`o_b` and, for a free root, a move :math:`\tau` (metres). To first order an effector point moves by
    :math:`\sum_b \omega_b \times (p - o_b) + \tau` and an effector axis :math:`X_A` by
    :math:`(\sum_b \omega_b) \times X_A`, so with :math:`u_b = p - o_b` the normal equations have the blocks
    :math:`H_{ab} = \sum_e w_e ((u_a \cdot u_b) I - u_b u_a^\top) + s^2 \sum_A w_A (I - X_A X_A^\top)`, the gradient
    :math:`g_b = \sum_e w_e\, u_b \times (p - t) - s^2 \sum_A w_A X_A \times Y_A`, and for :math:`\tau`:
    :math:`H_{\tau\tau} = \sum w_e I`, :math:`H_{\tau b} = -\sum w_e [u_b]_\times`, :math:`g_\tau = \sum w_e (p - t)`.
    ``coord (T,)`` is the first coordinate of each visited bone's turn in :func:`_chart`'s layout (a root's move
    follows it), ``hess`` (D, D) and ``grad`` (D,) are work arrays, D those coordinates. Returns False when
    the system is singular (nothing is changed then)."""
    dim = grad.shape[0]
    s2 = cfg[_BASIS] * cfg[_BASIS]
    translate = cfg[_TRANSLATE] > 0.0
    for attempt in range(2):
        if _normal_equations(order, parents, coord, eff_joint, anc_start, anc_bone, kinds, params, goal, glob, eff, s2,
                             translate, attempt == 0, above_start, above, below_start, below, hess, grad):  # fmt: skip
            break
    else:
        return False
    for r in range(dim):
        v = -grad[r]
        for kk in range(below_start[r], below_start[r + 1]):
            k = below[kk]
            v -= hess[r, k] * grad[k]
        grad[r] = v / hess[r, r]
    for r in range(dim - 1, -1, -1):
        v = grad[r]
        for kk in range(above_start[r], above_start[r + 1]):
            k = above[kk]
            v -= hess[k, r] * grad[k]
        grad[r] = v / hess[r, r]
    # apply: a bone's turn in its parent's frame, before its local rotation; a root's move to its translation
    k = 0
    for i in range(order.shape[0]):
        b = order[i]
        p = parents[b]
        wx, wy, wz = grad[k], grad[k + 1], grad[k + 2]
        k += 3
        if p >= 0:
            wx, wy, wz = qrot(qconj(get4(glob, p)), (wx, wy, wz))
        ang = np.sqrt(wx * wx + wy * wy + wz * wz)
        if ang > 1e-15:
            h = np.sin(0.5 * ang) / ang
            put4(rot, b, qnormalize(qmul((wx * h, wy * h, wz * h, np.cos(0.5 * ang)), get4(rot, b))))
        if p < 0:
            if translate:
                # the root turned about its origin: its translation is the origin, moved by tau alone
                trans[b, 0] += grad[k]
                trans[b, 1] += grad[k + 1]
                trans[b, 2] += grad[k + 2]
            k += 3
    return True


@njit(cache=True, error_model="numpy")
def _fit(order, parents, kinds, params, eff_joint, eff_offset, goal, s2, rot, trans, glob, eff, err):
    """Bring the visited bones of a pose (``rot`` (J, 4), ``trans`` (J, 3)) inside their constraints, place the
    joints (``glob``) and effectors (``eff``) and return the objective F, each effector's error in ``err``."""
    for b in order:
        if kinds[b] != KIND_NONE:
            put4(rot, b, _rectified(kinds[b], params[b], get4(rot, b)))
    _forward(parents, rot, trans, glob)
    _place_effectors(eff_joint, eff_offset, goal, glob, eff)
    return _effector_errors(goal, eff, s2, err)


@njit(cache=True, error_model="numpy")
def _extrapolate(rot0, rot1, trans0, trans1, fraction, rot, trans):
    """The pose one frame on from ``rot1`` (J, 4), ``trans1`` (J, 3) (the frame before), carrying on
    ``fraction`` of each joint's change from ``rot0``, ``trans0`` (two frames before): the local rotation
    ``q1 (q0^-1 q1)^fraction`` (the shorter way round) and the translation ``t1 + fraction (t1 - t0)``, metres."""
    for j in range(rot1.shape[0]):
        q1 = get4(rot1, j)
        d = qmul(qconj(get4(rot0, j)), q1)
        if d[3] < 0.0:
            d = (-d[0], -d[1], -d[2], -d[3])
        if fraction != 1.0:
            s = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            half = fraction * np.arctan2(s, d[3])
            c = np.sin(half) / s if s > 1e-12 else fraction
            d = (d[0] * c, d[1] * c, d[2] * c, np.cos(half))
        put4(rot, j, qnormalize(qmul(q1, d)))
        for k in range(3):
            trans[j, k] = trans1[j, k] + fraction * (trans1[j, k] - trans0[j, k])


@njit(cache=True, error_model="numpy")
def evaluate(parents, order, start, list_eff, list_factor, eff_joint, eff_offset, eff_wpos, eff_wori, kinds,
             params, cfg, goal_pos, goal_rot, rot, trans):  # fmt: skip
    """The objective F (square metres) of a pose (``rot`` (J, 4), ``trans`` (J, 3)) for the goals."""
    ne = eff_joint.shape[0]
    ok = np.empty((ne, 2), dtype=np.bool_)
    goal = np.empty((ne, GOAL_WIDTH))
    _prepare_goals(eff_wpos, eff_wori, goal_pos, goal_rot, ok, goal)
    glob = np.empty((parents.shape[0], GLOB_WIDTH))
    eff = np.empty((ne, EFF_WIDTH))
    _forward(parents, rot, trans, glob)
    _place_effectors(eff_joint, eff_offset, goal, glob, eff)
    return _effector_errors(goal, eff, cfg[_BASIS] * cfg[_BASIS], np.empty(ne))


def polish_coordinates(parents, order) -> int:
    """D, the polish's coordinates (those of :func:`_chart`'s layout: 3 per visited bone, 6 per visited root)."""
    return int(np.where(parents[order] < 0, 6, 3).sum())


def no_polish_work():
    """The polish's work arrays of a solve without the polish: empty, of the same types as :func:`polish_work`'s
    (one compiled :func:`solve_frames` for both)."""
    start, empty = np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return start, empty, start, empty, start, empty, np.empty((0, 0)), np.empty(0)


class PolishStep(WrapperAddressProtocol):
    """The polish's Gauss-Newton step (:func:`_gauss_newton`) as an argument of :func:`solve_frames`, which calls it
    through its address (numba's first-class functions) rather than linking it.

    Why: numba links the code of every kernel a kernel calls into that kernel and optimises and generates the
    machine code of the whole again. Linked, the step (the normal equations are the largest code of the solver)
    added 2.5-3 s of compile to the solve kernel in the first run's own process. Called through its address it
    is compiled once, by itself, in the first-compile helper process while this process compiles the solve
    (:mod:`retarget.solver.precompile`), and the solve kernel stays as small as without the polish.

    ``enabled`` False (a solve without the polish): no address (-1, which numba allows for a function never
    called), so nothing is compiled or loaded for it. A call is once per frame at most, not per pass of a bone,
    so the indirect call costs nothing measurable."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = bool(enabled)

    def signature(self):
        return POLISH_SIGNATURE

    def __wrapper_address__(self) -> int:
        if not self.enabled:
            return -1
        from retarget.solver.precompile import wait_for_helper

        wait_for_helper("_gauss_newton")  # a first run: the helper process compiles it into numba's cache
        # with its return type, as the helper compiles it (numba's cache key; older numba's get_compile_result
        # would compile for the argument types alone, another key): loads it from the cache, or compiles
        _gauss_newton.compile(POLISH_SIGNATURE)
        result = _gauss_newton.get_compile_result(POLISH_SIGNATURE)
        return result.library.get_pointer_to_function(result.fndesc.llvm_cfunc_wrapper_name)


def polish_work(parents, order, start, list_eff, n_eff):
    """The Gauss-Newton polish's work arrays for :func:`solve_frames` (``polish_work``; a solve without the
    polish passes :func:`no_polish_work`). A tuple
    ``(anc_start, anc_bone, above_start, above, below_start, below, hess (D, D),
    grad (D,))``: the visited bones each effector sees (:func:`_effector_bones`), the coupled coordinates
    (:func:`_coupled_coordinates`) and the normal equations' arrays, D :func:`polish_coordinates`. Called from
    Python (numpy), once per solver."""
    width = np.where(parents[order] < 0, 6, 3).astype(np.int64)
    dim = int(width.sum())
    coord = np.concatenate(([0], np.cumsum(width)[:-1])).astype(np.int64)
    anc_start, anc_bone = _effector_bones(order, start, list_eff, n_eff)
    above_start, above, below_start, below = _coupled_coordinates(order, parents, coord, dim)
    return anc_start, anc_bone, above_start, above, below_start, below, np.empty((dim, dim)), np.empty(dim)


@njit(cache=True, error_model="numpy")
def solve_frames(parents, order, start, list_eff, list_factor, eff_joint, eff_offset, eff_wpos, eff_wori, kinds,
                 params, cfg, goal_pos, goal_rot, rot0, trans0, first_iterations, iterations, rot, trans, pos_err,
                 ori_err, passes, polish_work, polish_step):  # fmt: skip
    """Solve frames ``goal_pos`` (F, E, 3), ``goal_rot`` (F, E, 4) in order, each warm-started from the one
    before (the first from ``rot0`` (J, 4), ``trans0`` (J, 3)); results go to ``rot`` (F, J, 4), ``trans``
    (F, J, 3), ``pos_err`` (metres), ``ori_err`` (degrees) (F, E) and ``passes`` (F,). The first frame has
    ``first_iterations`` passes at most, the others ``iterations`` (``first_iterations`` when a frame's goals
    jumped, see :data:`LAG_FLOOR`); one frame is solved as a clip of one.

    A frame: its goals (in skeleton space) are prepared and the warm start is brought inside the constraints;
    then passes (:func:`_pass`, Anderson-accelerated) until no effector's error changes by more than the
    tolerance, keeping the pose of the lowest objective. The frame's body is written here, not in a kernel of
    its own: every compiled kernel re-optimises the machine code of all the kernels it calls, so one level
    fewer is about a second less of first-run compile.
    """
    n = parents.shape[0]
    ne = eff_joint.shape[0]
    s2 = cfg[_BASIS] * cfg[_BASIS]
    aggregate = cfg[_AGGREGATE] > 0.0
    # working arrays, shared by the frames
    ok = np.empty((ne, 2), dtype=np.bool_)
    goal = np.empty((ne, GOAL_WIDTH))
    glob = np.empty((n, GLOB_WIDTH))
    eff = np.empty((ne, EFF_WIDTH))
    err = np.empty(ne)
    prev = np.empty(ne)
    cand_err = np.empty(ne)
    best_rot = np.empty((n, 4))
    best_trans = np.empty((n, 3))
    moved_rot = np.empty((n, 4))
    moved_trans = np.empty((n, 3))
    plain_rot = np.empty((n, 4))
    plain_trans = np.empty((n, 3))
    plain_eff = np.empty((ne, EFF_WIDTH))
    base = np.empty((n, 4))
    mom = np.empty((n if aggregate else 0, MOM_WIDTH))
    # Anderson acceleration state, in coordinates about ``base`` (re-based at every restart and every frame)
    depth = int(cfg[_ACCEL])
    coord = np.empty(order.shape[0], dtype=np.int64)
    dim = 0
    for i in range(order.shape[0]):
        coord[i] = dim
        dim += 6 if parents[order[i]] < 0 else 3
    # the Gauss-Newton polish of the last passes (cfg's polish steps; its work arrays empty without it): one
    # compiled solve for the solves with and without the polish, so that a first run that does both (the demo's
    # character and robot) compiles it once
    polish = int(cfg[_POLISH])
    x = np.empty(dim)
    g = np.empty(dim)
    cand = np.empty(dim)
    f_prev = np.empty(dim)
    g_prev = np.empty(dim)
    rows = max(depth, 1)
    d_f = np.empty((rows, dim))
    d_g = np.empty((rows, dim))
    gram = np.empty((rows, rows))
    coef = np.empty(rows)
    last = 0.0  # the objective the frame before ended at
    for f in range(goal_pos.shape[0]):
        # one frame, in place in rot[f], trans[f] (warm start: the frame before, or rot0, trans0), residuals in
        # pos_err[f] (metres), ori_err[f] (degrees), the passes used in passes[f]
        gp, gr, r, t, pe, oe = goal_pos[f], goal_rot[f], rot[f], trans[f], pos_err[f], ori_err[f]
        if f == 0:
            _copy2(rot0, r)
            _copy2(trans0, t)
        else:
            _copy2(rot[f - 1], r)
            _copy2(trans[f - 1], t)
        budget = first_iterations if f == 0 else iterations
        _prepare_goals(eff_wpos, eff_wori, gp, gr, ok, goal)
        _rectify_pose(kinds, params, r)
        _forward(parents, r, t, glob)
        _place_effectors(eff_joint, eff_offset, goal, glob, eff)
        best = _effector_errors(goal, eff, s2, prev)
        if f >= 2 and cfg[_EXTRAPOLATE] > 0.0:
            # the warm start carried on by the change between the two frames before, kept if it fits better
            _extrapolate(rot[f - 2], rot[f - 1], trans[f - 2], trans[f - 1], cfg[_EXTRAPOLATE], moved_rot,
                         moved_trans)  # fmt: skip
            moved = _fit(order, parents, kinds, params, eff_joint, eff_offset, goal, s2, moved_rot, moved_trans, glob,
                         eff, err)  # fmt: skip
            if moved < best:
                best = moved
                _copy2(moved_rot, r)
                _copy2(moved_trans, t)
                _copy1(err, prev)
            else:
                _forward(parents, r, t, glob)
                _place_effectors(eff_joint, eff_offset, goal, glob, eff)
        _copy2(r, best_rot)
        _copy2(t, best_trans)
        _copy2(r, base)
        _chart(order, parents, base, r, t, x)
        count = np.int64(-1)  # not a literal: one compiled anderson_mix, not two
        used = 0
        current = True  # whether glob holds the frames of r/t (a pass leaves its descendants' frames stale)
        while used < budget:
            if not current:
                _forward(parents, r, t, glob)
            _pass(order, start, parents, list_eff, list_factor, eff_joint, kinds, params, cfg, goal, r, t, glob,
                  eff, mom)  # fmt: skip
            current = False
            if aggregate:  # the aggregated pass moved no effector: place them
                _forward(parents, r, t, glob)
                _place_effectors(eff_joint, eff_offset, goal, glob, eff)
                current = True
            used += 1
            total = _effector_errors(goal, eff, s2, err)  # the effectors followed every step
            if depth > 0:
                _chart(order, parents, base, r, t, g)
                count = anderson_mix(x, g, f_prev, g_prev, d_f, d_g, count, gram, coef, cand)
                if count == 0:
                    _copy1(g, x)
                else:
                    _copy2(r, plain_rot)
                    _copy2(t, plain_trans)
                    _copy2(eff, plain_eff)
                    _unchart(order, parents, base, cand, r, t)
                    cand_total = _fit(order, parents, kinds, params, eff_joint, eff_offset, goal, s2, r, t, glob, eff,
                                      cand_err)  # fmt: skip
                    if cand_total < total:
                        total = cand_total
                        _copy1(cand_err, err)
                        current = True
                    else:
                        # the extrapolation did not pay: keep the plain pass and restart the history about it
                        _copy2(plain_rot, r)
                        _copy2(plain_trans, t)
                        _copy2(plain_eff, eff)
                        _copy2(r, base)
                        current = False  # glob holds the candidate's frames
                        count = np.int64(-1)  # not a literal: one compiled anderson_mix, not two
                    _chart(order, parents, base, r, t, x)
            change = 0.0
            for e in range(ne):
                change = max(change, abs(err[e] - prev[e]))
                prev[e] = err[e]
            # a frame with the first frame's budget (the first, or one whose goals jumped) converges further
            settled = change <= (cfg[_TOL] if budget < first_iterations else cfg[_TOL_LONG])
            # the polish: the last passes' Gauss-Newton steps, or one once the passes settle earlier
            if polish > 0 and (used > budget - polish or (settled and used <= budget - polish)):
                anc_start, anc_bone, above_start, above, below_start, below, hess, grad = polish_work
                if not current:
                    _forward(parents, r, t, glob)
                    _place_effectors(eff_joint, eff_offset, goal, glob, eff)
                _copy2(r, plain_rot)
                _copy2(t, plain_trans)
                _copy2(eff, plain_eff)
                current = False
                if polish_step(order, parents, coord, eff_joint, anc_start, anc_bone, above_start, above,
                               below_start, below, kinds, params, cfg, goal, glob, eff, hess, grad, r, t):  # fmt: skip
                    cand_total = _fit(order, parents, kinds, params, eff_joint, eff_offset, goal, s2, r, t, glob, eff,
                                      cand_err)  # fmt: skip
                    current = True
                    if cand_total < total:
                        total = cand_total
                        _copy1(cand_err, err)
                        if depth > 0:  # restart the acceleration about the polished pose
                            _copy2(r, base)
                            count = np.int64(-1)  # not a literal: one compiled anderson_mix, not two
                            _chart(order, parents, base, r, t, x)
                    else:
                        _copy2(plain_rot, r)
                        _copy2(plain_trans, t)
                        _copy2(plain_eff, eff)
                        current = False
                else:
                    current = True
            if total < best or cfg[_GLOBAL] == 0.0:
                best = total
                _copy2(r, best_rot)
                _copy2(t, best_trans)
            if settled:
                break
            if used == budget and f > 0 and budget < first_iterations:
                # a frame still far behind the frame before once its budget is spent (its goals jumped: a cut, a
                # capture glitch) gets the first frame's budget, once; a frame tracking smooth motion never does
                weight = 0.0
                for e in range(ne):
                    weight += goal[e, _WP] + goal[e, _WSUM]
                if best > LAG_RATIO * last + LAG_FLOOR * weight:
                    budget = first_iterations
        last = best
        _copy2(best_rot, r)
        _copy2(best_trans, t)
        _forward(parents, r, t, glob)
        _place_effectors(eff_joint, eff_offset, goal, glob, eff)
        _final_errors(eff_joint, eff_wori, gr, ok, goal, eff, glob, pe, oe)
        passes[f] = used
