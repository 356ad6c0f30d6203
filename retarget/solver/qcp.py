r"""Weighted QCP: the rotation that best superposes one weighted point set on another.

The problem (weighted Wahba / absolute orientation). Given moved points :math:`u_i`, target points
:math:`v_i` (3-vectors about a common centre) and weights :math:`w_i \ge 0`, find the rotation :math:`R`
minimising

.. math::  E(R) = \sum_i w_i \lVert R u_i - v_i \rVert^2 = 2\,(E_0 - \operatorname{tr}(R M)),
           \qquad M = \sum_i w_i u_i v_i^\top, \qquad E_0 = \tfrac12 \sum_i w_i (\lVert u_i\rVert^2 +
           \lVert v_i\rVert^2).

Writing :math:`R` as a unit quaternion :math:`q = (w, x, y, z)`, :math:`\operatorname{tr}(R M) = q^\top K q`
for the symmetric, traceless 4x4 key matrix :math:`K` of Horn and Davenport, so the best :math:`q` is the
eigenvector of the largest eigenvalue :math:`\lambda_{max}` of :math:`K` and :math:`E_{min} = 2(E_0 -
\lambda_{max})`.

How it is computed (Theobald's quaternion characteristic polynomial, made scale-free and exact):

1. Everything is divided by :math:`\lVert M \rVert_F` first, so every threshold below is relative and the
   result does not depend on the units of the points (the reference implementations use absolute thresholds,
   which fail on small rigs: the adjugate scales with the sixth power of the lengths).
2. :math:`\lambda_{max}` by Newton's method on :math:`P(\lambda) = \det(\lambda I - K) = \lambda^4 + c_2
   \lambda^2 + c_1 \lambda + c_0` (:math:`c_2 = -2 \sum M_{ab}^2`, :math:`c_1 = -8 \det M`, :math:`c_0 =
   \det K`), started at :math:`E_0` (or at :math:`\sqrt3 \lVert M \rVert_F` when that is smaller). Both
   bound :math:`\lambda_{max}` from above, and to the right of its largest root the quartic is increasing and
   convex, so Newton descends monotonically onto it; it stops where :math:`P` is down to rounding error.
3. The eigenvector as the longest column of :math:`\operatorname{adj}(K - \lambda I)`, taken as it is when
   it is long (:data:`ADJUGATE_TOLERANCE`).
4. Refinement where the column is short: the adjugate loses accuracy as the cube of the eigenvalue gap, so
   the column is refined by inverse iteration, :math:`q \leftarrow (K - \rho I)^{-1} q` with Gaussian
   elimination with partial pivoting, starting at :math:`\rho = \lambda` and continuing with the Rayleigh
   quotient (which also fixes a rough :math:`\lambda` near a repeated root). The result agrees with
   ``numpy.linalg.eigh`` and with an SVD (Kabsch) to about 1e-11 wherever the rotation is well defined.

Degenerate input. When the largest eigenvalue is repeated (the second root of the deflated cubic is within
1e-6 of it), the best rotation is not unique: one point pair, collinear or coincident points, a point set that
is its own reflection. Inverse iteration with a small shift is then started from the identity quaternion: it
returns the projection of the identity onto the whole optimal set, the *smallest* optimal rotation (for one
pair or collinear points, the shortest arc). If the identity is orthogonal to that set (antiparallel vectors:
every optimum turns by 180 degrees) the basis quaternions are tried next. Empty input, zero total weight,
coincident points and non-finite values give the identity.

All kernels are ``numba.njit(cache=True)``; quaternions are returned as ``(x, y, z, w)`` tuples or ``xyzw``
arrays, ``w >= 0``. :func:`rotation_eigh` is a plain numpy reference (``eigh`` of the same key matrix) used by
the tests as an independent check.
"""

from __future__ import annotations

import numpy as np
from numba import njit

ADJUGATE_TOLERANCE = 1e-6
"""An adjugate column at least this long (with ``M`` scaled to unit Frobenius norm) is taken as the eigenvector
without looking further; a shorter one may come from a repeated largest eigenvalue."""

_NEWTON_STEPS = 60
# The adjugate column is accurate to about 1e-16 / |column| (relative): a long column needs no refinement.
_REFINE_BELOW = 1e-3
_PIVOT_FLOOR = 1e-14  # relative: replaces the vanishing last pivot of the (singular) shifted key matrix
_NOISE = 1e-15  # relative rounding error of a polynomial value
_REPEATED = 1e-6  # the top eigenvalue counts as repeated when the next one is this close (relative)
_DEGENERATE_SHIFT = 1e-6  # relative shift of the inverse iteration when the top eigenvalue is repeated
_SQRT3 = np.sqrt(3.0)


@njit(cache=True, error_model="numpy")
def _key_matrix(s):
    """Upper triangle (k00, k01, k02, k03, k11, k12, k13, k22, k23, k33) of the key matrix of the covariance
    ``s`` (row-major 9-tuple), in (w, x, y, z) order."""
    sxx, sxy, sxz, syx, syy, syz, szx, szy, szz = s
    return (
        sxx + syy + szz, syz - szy, szx - sxz, sxy - syx,
        sxx - syy - szz, sxy + syx, szx + sxz,
        -sxx + syy - szz, syz + szy,
        -sxx - syy + szz,
    )  # fmt: skip


@njit(cache=True, error_model="numpy")
def _minors(k, lam):
    """The 2x2 minors of rows (0, 1) and of rows (2, 3) of the symmetric matrix K - lam I."""
    a00, a01, a02, a03, a11, a12, a13, a22, a23, a33 = k
    a00 -= lam
    a11 -= lam
    a22 -= lam
    a33 -= lam
    s = (
        a00 * a11 - a01 * a01, a00 * a12 - a01 * a02, a00 * a13 - a01 * a03,
        a01 * a12 - a11 * a02, a01 * a13 - a11 * a03, a02 * a13 - a12 * a03,
    )  # fmt: skip
    c = (
        a02 * a13 - a03 * a12, a02 * a23 - a03 * a22, a02 * a33 - a03 * a23,
        a12 * a23 - a13 * a22, a12 * a33 - a13 * a23, a22 * a33 - a23 * a23,
    )  # fmt: skip
    return (a00, a01, a02, a03, a11, a12, a13, a22, a23, a33), s, c


@njit(cache=True, error_model="numpy")
def _det(k, lam):
    """det(K - lam I) by Laplace expansion in 2x2 minors."""
    _, s, c = _minors(k, lam)
    return s[0] * c[5] - s[1] * c[4] + s[2] * c[3] + s[3] * c[2] - s[4] * c[1] + s[5] * c[0]


@njit(cache=True, error_model="numpy")
def _adjugate_column(k, lam):
    """The longest column of adj(K - lam I) (K symmetric) and its squared length."""
    a, s, c = _minors(k, lam)
    a00, a01, a02, a03, a11, a12, a13, a22, a23, a33 = a
    s0, s1, s2, s3, s4, s5 = s
    c0, c1, c2, c3, c4, c5 = c
    b00 = a11 * c5 - a12 * c4 + a13 * c3
    b01 = -a01 * c5 + a02 * c4 - a03 * c3
    b02 = a13 * s5 - a23 * s4 + a33 * s3
    b03 = -a12 * s5 + a22 * s4 - a23 * s3
    b11 = a00 * c5 - a02 * c2 + a03 * c1
    b12 = -a03 * s5 + a23 * s2 - a33 * s1
    b13 = a02 * s5 - a22 * s2 + a23 * s1
    b22 = a03 * s4 - a13 * s2 + a33 * s0
    b23 = -a02 * s4 + a12 * s2 - a23 * s0
    b33 = a02 * s3 - a12 * s1 + a22 * s0
    n0 = b00 * b00 + b01 * b01 + b02 * b02 + b03 * b03
    n1 = b01 * b01 + b11 * b11 + b12 * b12 + b13 * b13
    n2 = b02 * b02 + b12 * b12 + b22 * b22 + b23 * b23
    n3 = b03 * b03 + b13 * b13 + b23 * b23 + b33 * b33
    if n0 >= n1 and n0 >= n2 and n0 >= n3:
        return b00, b01, b02, b03, n0
    if n1 >= n2 and n1 >= n3:
        return b01, b11, b12, b13, n1
    if n2 >= n3:
        return b02, b12, b22, b23, n2
    return b03, b13, b23, b33, n3


@njit(cache=True, error_model="numpy")
def _top_eigenvalue(k, s, start):
    """Largest eigenvalue of the key matrix of the covariance ``s`` (9-tuple, unit Frobenius norm): Newton on
    the characteristic polynomial from ``start``. Returns it and the coefficients ``c2, c1`` of the
    polynomial."""
    sxx, sxy, sxz, syx, syy, syz, szx, szy, szz = s
    c2 = -2.0  # -2 |s|_F^2
    c1 = -8.0 * (sxx * (syy * szz - syz * szy) - sxy * (syx * szz - syz * szx) + sxz * (syx * szy - syy * szx))
    c0 = _det(k, 0.0)
    # every Rayleigh quotient is a lower bound: a step past the largest diagonal entry is rounding noise (at a
    # repeated root P and P' both vanish)
    lower = max(max(k[0], k[4]), max(k[7], k[9]))
    lam = start
    for _ in range(_NEWTON_STEPS):
        lam2 = lam * lam
        p = (lam2 + c2) * lam2 + c1 * lam + c0
        dp = (4.0 * lam2 + 2.0 * c2) * lam + c1
        # stop where P is down to its own rounding error: beyond that the step is noise
        if not (dp > 0.0 and p > _NOISE * (lam2 * lam2 - c2 * lam2 + abs(c1 * lam) + abs(c0))):
            break
        step = p / dp
        if lam - step < lower:
            break
        lam -= step
        if step <= 1e-15:
            break
    return lam, c2, c1


@njit(cache=True, error_model="numpy")
def _second_eigenvalue(lam, c2, c1):
    """Largest root of the characteristic polynomial divided by (x - lam): the second eigenvalue."""
    # synthetic division of x^4 + c2 x^2 + c1 x + c0 by (x - lam); Newton from lam, an upper bound
    b1 = c2 + lam * lam
    b0 = c1 + lam * b1
    x = lam
    for _ in range(_NEWTON_STEPS):
        q = ((x + lam) * x + b1) * x + b0
        dq = (3.0 * x + 2.0 * lam) * x + b1
        if not (dq > 0.0 and q > _NOISE * (abs(x * x * x) + abs(lam * x * x) + abs(b1 * x) + abs(b0))):
            break
        step = q / dq
        if x - step < -_SQRT3:
            break
        x -= step
        if step <= 1e-15:
            break
    return x


@njit(cache=True, error_model="numpy")
def _floor(p):
    if abs(p) < _PIVOT_FLOOR:
        return _PIVOT_FLOOR if p >= 0.0 else -_PIVOT_FLOOR
    return p


@njit(cache=True, error_model="numpy")
def _solve_shifted(k, shift, x0, x1, x2, x3):
    """(K - shift I)^-1 x, normalised, by Gaussian elimination with partial pivoting on scalars.

    A pivot that vanishes (the matrix is singular when ``shift`` is an exact eigenvalue) is replaced by a tiny
    one, which leaves the solution along the null direction: the eigenvector sought. Returns the solution and
    whether it is finite and non-zero.
    """
    k00, k01, k02, k03, k11, k12, k13, k22, k23, k33 = k
    # rows as tuples (a_i0, a_i1, a_i2, a_i3, rhs_i); each elimination drops the leading column
    r0 = (k00 - shift, k01, k02, k03, x0)
    r1 = (k01, k11 - shift, k12, k13, x1)
    r2 = (k02, k12, k22 - shift, k23, x2)
    r3 = (k03, k13, k23, k33 - shift, x3)
    if abs(r1[0]) > abs(r0[0]):
        r0, r1 = r1, r0
    if abs(r2[0]) > abs(r0[0]):
        r0, r2 = r2, r0
    if abs(r3[0]) > abs(r0[0]):
        r0, r3 = r3, r0
    p0 = _floor(r0[0])
    f1, f2, f3 = r1[0] / p0, r2[0] / p0, r3[0] / p0
    s1 = (r1[1] - f1 * r0[1], r1[2] - f1 * r0[2], r1[3] - f1 * r0[3], r1[4] - f1 * r0[4])
    s2 = (r2[1] - f2 * r0[1], r2[2] - f2 * r0[2], r2[3] - f2 * r0[3], r2[4] - f2 * r0[4])
    s3 = (r3[1] - f3 * r0[1], r3[2] - f3 * r0[2], r3[3] - f3 * r0[3], r3[4] - f3 * r0[4])
    if abs(s2[0]) > abs(s1[0]):
        s1, s2 = s2, s1
    if abs(s3[0]) > abs(s1[0]):
        s1, s3 = s3, s1
    p1 = _floor(s1[0])
    f2, f3 = s2[0] / p1, s3[0] / p1
    t2 = (s2[1] - f2 * s1[1], s2[2] - f2 * s1[2], s2[3] - f2 * s1[3])
    t3 = (s3[1] - f3 * s1[1], s3[2] - f3 * s1[2], s3[3] - f3 * s1[3])
    if abs(t3[0]) > abs(t2[0]):
        t2, t3 = t3, t2
    p2 = _floor(t2[0])
    f3 = t3[0] / p2
    y3 = (t3[2] - f3 * t2[2]) / _floor(t3[1] - f3 * t2[1])
    y2 = (t2[2] - t2[1] * y3) / p2
    y1 = (s1[3] - s1[1] * y2 - s1[2] * y3) / p1
    y0 = (r0[4] - r0[1] * y1 - r0[2] * y2 - r0[3] * y3) / p0
    n = np.sqrt(y0 * y0 + y1 * y1 + y2 * y2 + y3 * y3)
    if not (n > 0.0 and n < np.inf):
        return 0.0, 0.0, 0.0, 0.0, False
    return y0 / n, y1 / n, y2 / n, y3 / n, True


@njit(cache=True, error_model="numpy")
def _rayleigh(k, x0, x1, x2, x3):
    k00, k01, k02, k03, k11, k12, k13, k22, k23, k33 = k
    return (
        k00 * x0 * x0 + k11 * x1 * x1 + k22 * x2 * x2 + k33 * x3 * x3
        + 2.0 * (k01 * x0 * x1 + k02 * x0 * x2 + k03 * x0 * x3)
        + 2.0 * (k12 * x1 * x2 + k13 * x1 * x3 + k23 * x2 * x3)
    )  # fmt: skip


@njit(cache=True, error_model="numpy")
def rotation_from_covariance(m, e0):
    """The rotation ``q`` maximising ``tr(R(q) m)``: the best superposition of a weighted point set.

    Args:
        m: ``(3, 3)`` covariance ``sum_i w_i u_i v_i^T`` of moved points ``u`` and target points ``v``.
        e0: ``0.5 * sum_i w_i (|u_i|^2 + |v_i|^2)``, an upper bound on the largest eigenvalue (0 if unknown).

    Returns:
        ``(x, y, z, w)``, a unit quaternion with ``w >= 0`` rotating ``u`` onto ``v``.
    """
    return rotation_from_entries((m[0, 0], m[0, 1], m[0, 2], m[1, 0], m[1, 1], m[1, 2], m[2, 0], m[2, 1], m[2, 2]), e0)


@njit(cache=True, error_model="numpy")
def rotation_from_entries(m, e0):
    """:func:`rotation_from_covariance` with the covariance as a row-major 9-tuple (for compiled callers)."""
    scale = 0.0
    for v in m:
        scale += v * v
    scale = np.sqrt(scale)
    if not (np.isfinite(scale) and np.isfinite(e0)) or scale <= 1e-300:
        return 0.0, 0.0, 0.0, 1.0
    r = 1.0 / scale
    s = (m[0] * r, m[1] * r, m[2] * r, m[3] * r, m[4] * r, m[5] * r, m[6] * r, m[7] * r, m[8] * r)
    k = _key_matrix(s)
    start = _SQRT3
    if e0 > 0.0 and e0 * r < start:
        start = e0 * r
    lam, c2, c1 = _top_eigenvalue(k, s, start)
    b0, b1, b2, b3, n = _adjugate_column(k, lam)
    ok = False
    x0, x1, x2, x3 = 1.0, 0.0, 0.0, 0.0
    # A long column is the eigenvector. A short one means a small gap below the top eigenvalue, or none: at a
    # repeated root Newton only gets to about 1e-8 and the column is that long; the second root decides.
    if n > ADJUGATE_TOLERANCE * ADJUGATE_TOLERANCE or lam - _second_eigenvalue(lam, c2, c1) > _REPEATED:
        if n > 0.0:
            r = 1.0 / np.sqrt(n)
            x0, x1, x2, x3 = b0 * r, b1 * r, b2 * r, b3 * r
        ok = True
        if n < _REFINE_BELOW * _REFINE_BELOW:
            # inverse iteration; near a repeated root the eigenvalue is rough as well, so the shift becomes the
            # Rayleigh quotient (Rayleigh quotient iteration, cubic) until the vector stops changing
            shift = lam
            for _ in range(4):
                y0, y1, y2, y3, ok = _solve_shifted(k, shift, x0, x1, x2, x3)
                if not ok:
                    break
                if y0 * x0 + y1 * x1 + y2 * x2 + y3 * x3 < 0.0:
                    y0, y1, y2, y3 = -y0, -y1, -y2, -y3
                change = abs(y0 - x0) + abs(y1 - x1) + abs(y2 - x2) + abs(y3 - x3)
                x0, x1, x2, x3 = y0, y1, y2, y3
                if change < 1e-14:
                    break
                shift = _rayleigh(k, x0, x1, x2, x3)
    if not ok:
        # repeated top eigenvalue: the optimal set is a subspace; take the rotation in it nearest the identity
        best = -np.inf
        x0, x1, x2, x3 = 1.0, 0.0, 0.0, 0.0
        shift = lam + _DEGENERATE_SHIFT
        for axis in range(4):
            y0 = 1.0 if axis == 0 else 0.0
            y1 = 1.0 if axis == 1 else 0.0
            y2 = 1.0 if axis == 2 else 0.0
            y3 = 1.0 if axis == 3 else 0.0
            good = True
            for _ in range(3):
                y0, y1, y2, y3, step_ok = _solve_shifted(k, shift, y0, y1, y2, y3)
                good = good and step_ok
            if not good:
                continue
            rq = _rayleigh(k, y0, y1, y2, y3)
            if rq > best:
                best = rq
                x0, x1, x2, x3 = y0, y1, y2, y3
            if rq >= lam - _REPEATED:
                break
    if x0 < 0.0:
        return -x1, -x2, -x3, -x0
    return x1, x2, x3, x0


@njit(cache=True, error_model="numpy")
def _weighted_sums(moved, target, weights, centre):
    """Covariance, E0 and total weight of the usable pairs (finite, weight > 0), optionally centred."""
    n = moved.shape[0]
    wsum = 0.0
    cu = np.zeros(3)
    cv = np.zeros(3)
    for i in range(n):
        w = weights[i]
        if w > 0.0:
            wsum += w
            for a in range(3):
                cu[a] += w * moved[i, a]
                cv[a] += w * target[i, a]
    if not (wsum > 0.0) or not np.isfinite(wsum):
        return np.zeros((3, 3)), 0.0, 0.0, cu, cv
    if centre:
        cu /= wsum
        cv /= wsum
    else:
        cu[:] = 0.0
        cv[:] = 0.0
    m = np.zeros((3, 3))
    e0 = 0.0
    for i in range(n):
        w = weights[i]
        if w > 0.0:
            for a in range(3):
                ua = moved[i, a] - cu[a]
                e0 += w * (ua * ua + (target[i, a] - cv[a]) ** 2)
                for b in range(3):
                    m[a, b] += w * ua * (target[i, b] - cv[b])
    return m, 0.5 * e0, wsum, cu, cv


@njit(cache=True, error_model="numpy")
def _all_finite(a):
    for v in a.ravel():
        if not np.isfinite(v):
            return False
    return True


@njit(cache=True, error_model="numpy")
def _shortest_arc(u, v):
    """Shortest-arc rotation taking direction ``u`` to ``v``; antiparallel turns about an orthogonal axis."""
    nu = np.sqrt(u[0] ** 2 + u[1] ** 2 + u[2] ** 2)
    nv = np.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
    if nu <= 1e-300 or nv <= 1e-300:
        return 0.0, 0.0, 0.0, 1.0
    cx = u[1] * v[2] - u[2] * v[1]
    cy = u[2] * v[0] - u[0] * v[2]
    cz = u[0] * v[1] - u[1] * v[0]
    w = nu * nv + (u[0] * v[0] + u[1] * v[1] + u[2] * v[2])
    if w <= 1e-12 * nu * nv:
        # antiparallel: 180 degrees about the axis orthogonal to u nearest a coordinate axis
        i = 0
        if abs(u[1]) < abs(u[i]):
            i = 1
        if abs(u[2]) < abs(u[i]):
            i = 2
        e = np.zeros(3)
        e[i] = 1.0
        cx = u[1] * e[2] - u[2] * e[1]
        cy = u[2] * e[0] - u[0] * e[2]
        cz = u[0] * e[1] - u[1] * e[0]
        w = 0.0
    n = np.sqrt(cx * cx + cy * cy + cz * cz + w * w)
    return cx / n, cy / n, cz / n, w / n


@njit(cache=True, error_model="numpy")
def qcp_rotation(moved, target, weights):
    """Best rotation about the origin taking weighted ``moved`` points onto ``target`` points.

    Args:
        moved: ``(N, 3)`` points ``u``.
        target: ``(N, 3)`` points ``v``.
        weights: ``(N,)`` non-negative weights; pairs with weight ``<= 0`` are ignored.

    Returns:
        ``(4,)`` xyzw unit quaternion, ``w >= 0``, minimising ``sum w |R u - v|^2``. One usable pair gives the
        shortest arc; no usable pair, or any non-finite input, gives the identity.
    """
    out = np.zeros(4)
    out[3] = 1.0
    if not (_all_finite(moved) and _all_finite(target) and _all_finite(weights)):
        return out
    usable = 0
    last = 0
    for i in range(weights.shape[0]):
        if weights[i] > 0.0:
            usable += 1
            last = i
    if usable == 0:
        return out
    if usable == 1:
        out[0], out[1], out[2], out[3] = _shortest_arc(moved[last], target[last])
        return out
    m, e0, _, _, _ = _weighted_sums(moved, target, weights, False)
    out[0], out[1], out[2], out[3] = rotation_from_covariance(m, e0)
    return out


@njit(cache=True, error_model="numpy")
def qcp_superpose(moved, target, weights):
    """Best rigid motion ``x -> R x + t`` taking weighted ``moved`` points onto ``target`` points.

    The rotation superposes the points about their weighted centroids ``c_u``, ``c_v``; the translation is
    ``t = c_v - R c_u``. Shapes and weights as :func:`qcp_rotation`.

    Returns:
        ``((4,) xyzw rotation, (3,) translation)``; identity and zero on unusable input.
    """
    q = np.zeros(4)
    q[3] = 1.0
    t = np.zeros(3)
    if not (_all_finite(moved) and _all_finite(target) and _all_finite(weights)):
        return q, t
    m, e0, wsum, cu, cv = _weighted_sums(moved, target, weights, True)
    if not (wsum > 0.0):
        return q, t
    q[0], q[1], q[2], q[3] = rotation_from_covariance(m, e0)
    x, y, z, w = q[0], q[1], q[2], q[3]
    # t = c_v - R c_u
    tx = 2.0 * (y * cu[2] - z * cu[1])
    ty = 2.0 * (z * cu[0] - x * cu[2])
    tz = 2.0 * (x * cu[1] - y * cu[0])
    t[0] = cv[0] - (cu[0] + w * tx + (y * tz - z * ty))
    t[1] = cv[1] - (cu[1] + w * ty + (z * tx - x * tz))
    t[2] = cv[2] - (cu[2] + w * tz + (x * ty - y * tx))
    return q, t


def key_matrix(moved: np.ndarray, target: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The 4x4 key matrix (w, x, y, z order) of a weighted point set, in plain numpy (reference)."""
    m = np.einsum("i,ia,ib->ab", np.asarray(weights, float), np.asarray(moved, float), np.asarray(target, float))
    (sxx, sxy, sxz), (syx, syy, syz), (szx, szy, szz) = m
    return np.array(
        [
            [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
            [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
            [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
            [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
        ]
    )


def rotation_eigh(moved: np.ndarray, target: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Reference for the tests: ``(4,)`` xyzw quaternion, ``w >= 0``, from ``numpy.linalg.eigh`` of the key
    matrix (:func:`key_matrix`). Arguments as :func:`qcp_rotation`."""
    _, vecs = np.linalg.eigh(key_matrix(moved, target, np.clip(weights, 0.0, None)))
    w, x, y, z = vecs[:, -1]
    q = np.array([x, y, z, w])
    return -q if w < 0 else q
