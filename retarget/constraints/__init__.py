"""Joint constraints for the DMIK solver's rectification step.

Constraints are small frozen values written the way a user sees the character in its rest pose (Y-up world
directions and axes, degrees, 0 = rest): :class:`Kusudama` (cones joined by tangent cones, one cone being a
reach cone), :class:`Hinge` and :class:`Twist`. :func:`pack_constraints` turns ``{joint: constraint}`` into
the ``(kinds, params)`` arrays of the compiled interface (:mod:`retarget.constraints.compiled`), expressed in
each joint's rest frame; :func:`constraint_from_table` reads a ``[constraints.JOINT]`` config table and
:func:`humanoid_preset` gives anatomical limits to the joints of any humanoid.
"""

from retarget.constraints.base import Constraint, pack_constraints
from retarget.constraints.compiled import rectify, rectify_all, violation, violation_deg
from retarget.constraints.hinge import Hinge
from retarget.constraints.kusudama import Cone, Kusudama
from retarget.constraints.presets import humanoid_preset
from retarget.constraints.tables import constraint_from_table
from retarget.constraints.twist import Twist

__all__ = [
    "Cone",
    "Constraint",
    "Hinge",
    "Kusudama",
    "Twist",
    "constraint_from_table",
    "humanoid_preset",
    "pack_constraints",
    "rectify",
    "rectify_all",
    "violation",
    "violation_deg",
]
