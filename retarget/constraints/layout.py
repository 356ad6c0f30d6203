"""Kind codes and the packed row layout shared by the compiled kernels and the packers.

Every joint is one row of ``PARAM_WIDTH`` float64 values, laid out so that a call reads few cache lines (the
kinds read the start of the row, and cones and bands only as far as they have them). Common to every kind:

* ``[0:4]`` ``R0``, the joint's rest local rotation (xyzw): a local rotation ``q`` is judged as
  ``r = R0^-1 q``, the rotation away from rest expressed in the joint's rest frame;
* ``[4:7]`` ``b``, the unit bone axis in the joint's local frame (towards its children at rest);
* ``[7]`` the layout version.

Swing-twist kinds (``KIND_CONE``, ``KIND_KUSUDAMA``, ``KIND_TWIST``), all vectors in the rest frame:

* ``[8]`` number of cones ``n`` (0 for twist-only), ``[9]`` 1 when the twist is limited, ``[10:14]`` cos and
  sin of half the twist min, then of half the twist max;
* ``[14:17]`` ``k``, the twist reference axis, and ``[17:21]`` the shortest arc from ``b`` to ``k``: the twist
  of a bone pointing along ``d`` is measured against the rest frame swung from ``b`` to ``k`` and then from
  ``k`` to ``d`` (EWBIK's twist frame, docs/dmik.md section 3), which moves the twist singularity to ``-k``, far
  from the allowed swing; ``[21]`` / ``[22]`` twist min / max (rad), for reading back;
* cone ``i`` at ``CONES + i * CONE_STRIDE``: direction (3), cos and sin of the half-angle;
* the pair of cones ``i, i + 1`` at ``PAIRS + i * PAIR_STRIDE``: ``[0]`` 1 when a band joins them,
  ``[1:3]`` cos and sin of the tangent radius, ``[3:6]`` ``A x B``, then for each side (``A x B`` negative,
  positive) the tangent-cone centre ``T`` (3) and the inward normals of the triangle's edges ``A-T`` and
  ``T-B`` (3 + 3).

``KIND_HINGE``: ``[8:11]`` the unit hinge axis (rest frame), ``[11:15]`` cos and sin of half the min, then of
half the max, ``[15]`` / ``[16]`` min / max angle (rad).

Half-angle cosines and sines let the kernels test and clamp angles without trigonometry: a rotation
``(p a, w)`` about ``a`` with ``w >= 0`` has the half-angle ``atan2(p, w)`` in ``[-pi/2, pi/2]``.
"""

from __future__ import annotations

import numpy as np

KIND_NONE = 0
"""A free joint."""
KIND_CONE = 1
"""A reach cone: a swing-twist row with one cone, optionally a twist limit."""
KIND_KUSUDAMA = 2
"""Cones joined by tangent cones, optionally a twist limit."""
KIND_TWIST = 3
"""A twist limit about the bone axis, free swing."""
KIND_HINGE = 4
"""One rotation axis with a min and max angle."""

KIND_NAMES = {KIND_NONE: "none", KIND_CONE: "cone", KIND_KUSUDAMA: "kusudama", KIND_TWIST: "twist",
              KIND_HINGE: "hinge"}  # fmt: skip

MAX_CONES = 8

VERSION = 7
"""Slot of the layout version: the kernels refuse rows of another layout, which is what a stale numba cache
(compiled code from before a layout change, kept by a caller in another file) would otherwise misread."""
LAYOUT_VERSION = 3.0

N_CONES = 8
TWIST_ON = 9
TWIST_HALVES = 10
TWIST_AXIS = 14
TWIST_ARC = 17
TWIST_MIN = 21
TWIST_MAX = 22
CONES = 23
CONE_STRIDE = 5
PAIRS = CONES + MAX_CONES * CONE_STRIDE
PAIR_STRIDE = 24
SIDE = 6
SIDE_STRIDE = 9

HINGE_AXIS = 8
HINGE_HALVES = 11
HINGE_MIN = 15
HINGE_MAX = 16

PARAM_WIDTH = PAIRS + (MAX_CONES - 1) * PAIR_STRIDE + 1
"""Floats per packed row (rows of a C-contiguous ``(J, PARAM_WIDTH)`` array stay 64-byte aligned)."""


def new_row() -> np.ndarray:
    """A zeroed row of the current layout."""
    row = np.zeros(PARAM_WIDTH)
    row[VERSION] = LAYOUT_VERSION
    return row
