"""Kind codes and the packed row layout shared by the compiled kernels and the packers.

Every joint is one row of ``PARAM_WIDTH`` float64 values. Common to every kind:

* ``[0:4]`` ``R0``, the joint's rest local rotation (xyzw): a local rotation ``q`` is judged as
  ``r = R0^-1 q``, the rotation away from rest expressed in the joint's rest frame;
* ``[4:7]`` ``b``, the unit bone axis in the joint's local frame (towards its children at rest).

Swing-twist kinds (``KIND_CONE``, ``KIND_KUSUDAMA``, ``KIND_TWIST``), all vectors in the rest frame:

* ``[7]`` number of cones ``n`` (0 for twist-only), ``[8]`` 1 when the twist is limited,
  ``[9]`` / ``[10]`` twist min / max (rad);
* ``[11:14]`` ``k``, the twist reference axis, and ``[14:18]`` the shortest arc from ``b`` to ``k``: the twist
  of a bone pointing along ``d`` is measured against the rest frame swung from ``b`` to ``k`` and then from
  ``k`` to ``d`` (EWBIK's twist frame, dmik-notes 6.1), which moves the twist singularity to ``-k``, far
  from the allowed swing; ``[18:22]`` cos and sin of half the twist min, then of half the twist max;
* cone ``i`` at ``CONES + i * CONE_STRIDE``: direction (3), cos and sin of the half-angle, the half-angle;
* the pair of cones ``i, i + 1`` at ``PAIRS + i * PAIR_STRIDE``: ``[0]`` 1 when a band joins them,
  ``[1:3]`` cos and sin of the tangent radius, ``[3:6]`` ``A x B``, then for each side (``A x B`` negative,
  positive) the tangent-cone centre ``T`` (3) and the inward normals of the triangle's edges ``A-T`` and
  ``T-B`` (3 + 3).

``KIND_HINGE``: ``[7:10]`` the unit hinge axis (rest frame), ``[10]`` / ``[11]`` min / max angle (rad),
``[12:16]`` cos and sin of half the min, then of half the max.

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

N_CONES = 7
TWIST_ON = 8
TWIST_MIN = 9
TWIST_MAX = 10
TWIST_AXIS = 11
TWIST_ARC = 14
TWIST_HALVES = 18
CONES = 22
CONE_STRIDE = 6
PAIRS = CONES + MAX_CONES * CONE_STRIDE
PAIR_STRIDE = 24
SIDE = 6
SIDE_STRIDE = 9

HINGE_AXIS = 7
HINGE_MIN = 10
HINGE_MAX = 11
HINGE_HALVES = 12

VERSION = PAIRS + (MAX_CONES - 1) * PAIR_STRIDE
"""Slot of the layout version: the kernels refuse rows of another layout, which is what a stale numba cache
(compiled code from before a layout change, kept by a caller in another file) would otherwise misread."""
LAYOUT_VERSION = 2.0

PARAM_WIDTH = VERSION + 1
"""Floats per packed row."""


def new_row() -> np.ndarray:
    """A zeroed row of the current layout."""
    row = np.zeros(PARAM_WIDTH)
    row[VERSION] = LAYOUT_VERSION
    return row
