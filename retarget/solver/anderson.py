"""Anderson acceleration (type II) of a fixed-point iteration, as a numba kernel that allocates nothing.

The DMIK solver (:mod:`retarget.solver.kernels`) uses it to extrapolate its passes: a pass is a fixed-point map
``x -> g(x)`` of the pose written in local coordinates, and the last few passes' changes give the least-squares
extrapolation of the fixed point.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def anderson_mix(x, g, f_prev, g_prev, d_f, d_g, count, gram, coef, out):
    """Anderson mixing (type II) of the pass map ``x -> g`` (coordinates of :func:`_chart`).

    The residual of a pass is ``f = g - x``. The changes of ``f`` and ``g`` between passes are kept in the rows
    of ``d_f`` and ``d_g`` (a ring buffer as deep as they have rows); ``coef`` minimises ``|f - d_f^T coef|``
    and the candidate is ``out = g - d_g^T coef``, or ``g`` itself without history. ``count`` is the number of
    changes recorded since the last restart, -1 right after one (no previous pass). Returns the new count.
    """
    depth, dim = d_f.shape
    if count >= 0:
        slot = count % depth
        for i in range(dim):
            d_f[slot, i] = (g[i] - x[i]) - f_prev[i]
            d_g[slot, i] = g[i] - g_prev[i]
        count += 1
    else:
        count = 0
    for i in range(dim):
        f_prev[i] = g[i] - x[i]
        g_prev[i] = g[i]
        out[i] = g[i]
    k = min(count, depth)
    if k == 0:
        return count
    trace = 0.0
    for a in range(k):
        s = 0.0
        for i in range(dim):
            s += d_f[a, i] * f_prev[i]
        coef[a] = s
        for c in range(a, k):
            s = 0.0
            for i in range(dim):
                s += d_f[a, i] * d_f[c, i]
            gram[a, c] = s
            gram[c, a] = s
        trace += gram[a, a]
    if not (trace > 0.0):
        return count
    for a in range(k):
        gram[a, a] += 1e-10 * trace  # ridge: the changes become collinear as the passes converge
    # Cholesky solve of the small positive definite system
    for c in range(k):
        s = gram[c, c]
        for j in range(c):
            s -= gram[c, j] * gram[c, j]
        if not (s > 0.0):
            return count
        d = np.sqrt(s)
        gram[c, c] = d
        for r in range(c + 1, k):
            s = gram[r, c]
            for j in range(c):
                s -= gram[r, j] * gram[c, j]
            gram[r, c] = s / d
    for r in range(k):
        s = coef[r]
        for j in range(r):
            s -= gram[r, j] * coef[j]
        coef[r] = s / gram[r, r]
    for r in range(k - 1, -1, -1):
        s = coef[r]
        for j in range(r + 1, k):
            s -= gram[j, r] * coef[j]
        coef[r] = s / gram[r, r]
    for a in range(k):
        for i in range(dim):
            out[i] -= coef[a] * d_g[a, i]
    return count
