"""What every constraint offers, and packing a whole skeleton's constraints for the solver."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping

import numpy as np

from retarget.constraints.frames import JointFrame, joint_frames
from retarget.constraints.layout import KIND_NONE, PARAM_WIDTH
from retarget.errors import ConfigError
from retarget.skeleton import Skeleton


class Constraint(ABC):
    """A joint limit, written in the world frame with the skeleton at rest (angles in degrees, 0 = rest).

    A constraint packs itself into one row of the compiled interface
    (:mod:`retarget.constraints.compiled`), expressed in the joint's rest frame.
    """

    @abstractmethod
    def pack_frame(self, frame: JointFrame) -> tuple[int, np.ndarray]:
        """``(kind, row)`` for a joint with the given rest frame."""

    def to_table(self) -> dict:
        """The ``[constraints.JOINT]`` config table of this constraint, which
        :func:`retarget.constraints.tables.constraint_from_table` reads back to an equal constraint."""
        raise NotImplementedError(f"a {type(self).__name__} constraint has no config table")

    def pack(self, skeleton: Skeleton, joint: int) -> tuple[int, np.ndarray]:
        """``(kind, row)``: the kind code and the ``(PARAM_WIDTH,)`` packed row for ``joint`` of ``skeleton``."""
        return self.pack_frame(joint_frames(skeleton)[joint])


def pack_constraints(skeleton: Skeleton, constraints: Mapping[int | str, Constraint]) -> tuple[np.ndarray, np.ndarray]:
    """The solver's arrays for a skeleton: ``kinds`` ``(J,)`` int64 and ``params`` ``(J, PARAM_WIDTH)`` float64.

    ``constraints`` maps joint indices (or names or paths) to constraints; other joints are free
    (``KIND_NONE``). A constraint that cannot be set on its joint (a twist axis against the bone) raises
    :class:`~retarget.errors.ConfigError` naming the joint.
    """
    n = skeleton.num_joints
    kinds = np.full(n, KIND_NONE, dtype=np.int64)
    params = np.zeros((n, PARAM_WIDTH))
    frames = joint_frames(skeleton)
    for joint, constraint in constraints.items():
        j = skeleton.index(joint) if isinstance(joint, str) else int(joint)
        if not 0 <= j < n:
            raise IndexError(f"joint index {j} is outside the skeleton's {n} joints")
        try:
            kinds[j], params[j] = constraint.pack_frame(frames[j])
        except ValueError as err:
            raise ConfigError("", f"constraints.{skeleton.names[j]}", str(err)) from None
    return kinds, params
