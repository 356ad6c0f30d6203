"""A whole constrained solve: the DMIK solver with the humanoid preset on the sample robot keeps every joint
inside its limits at every frame, even when the goals ask for poses the limits forbid."""

from __future__ import annotations

import numpy as np
import pytest

from retarget.constraints import pack_constraints, violation_deg
from retarget.constraints.presets import humanoid_preset
from retarget.rotations import matrix_to_quat, quat_from_axis_angle, quat_multiply
from retarget.samples import target_robot

solver = pytest.importorskip("retarget.solver")

EFFECTORS = ["pelvis", "head", "left_wrist", "right_wrist", "left_toe", "right_toe", "left_elbow", "left_knee"]


def _goals(skel, frames: int, amplitude: float):
    """Goals from a wildly waving copy of the robot: every joint turning up to ``amplitude`` radians about a
    changing axis, far past the preset's limits."""
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 2.0 * np.pi, frames)[:, None]
    axes = rng.normal(size=(skel.num_joints, 3))
    angles = amplitude * np.sin(t + rng.uniform(0, 2 * np.pi, skel.num_joints))
    rot = quat_multiply(skel.rest_rotations[None], quat_from_axis_angle(axes[None], angles))
    trans = np.broadcast_to(skel.rest_translations, (frames, skel.num_joints, 3)).copy()
    world = skel.forward_kinematics(trans, rot, space="skeleton")
    idx = [skel.index(n) for n in EFFECTORS]
    picked = world[:, idx]
    return picked[..., :3, 3], matrix_to_quat(picked[..., :3, :3])


@pytest.mark.parametrize("amplitude", [0.6, 2.0])
def test_every_joint_stays_within_its_limits(amplitude):
    skel = target_robot()
    kinds, params = pack_constraints(skel, humanoid_preset(skel))
    effectors = [solver.Effector(n, orientation_weight=0.5) for n in EFFECTORS]
    settings = solver.SolverSettings(iterations=15, first_frame_iterations=60)
    dmik = solver.DmikSolver(skel, effectors, constraints=(kinds, params), settings=settings)
    goal_pos, goal_rot = _goals(skel, 60, amplitude)
    result = dmik.solve_sequence(goal_pos, goal_rot)
    v = violation_deg(kinds, params, result.rotations)
    assert v.shape == (60, skel.num_joints)
    assert np.max(v) <= 0.01, (skel.names[int(np.argmax(v.max(axis=0)))], np.max(v))
    # the goals were not all allowed, and the solver still got close where it could
    free = solver.DmikSolver(skel, effectors, settings=settings).solve_sequence(goal_pos, goal_rot)
    assert np.max(violation_deg(kinds, params, free.rotations)) > 5.0
    assert np.all(np.isfinite(result.position_error))


def test_the_solvers_violation_is_the_constraint_kernels():
    """The reports measure violations with the solve's own rectification (no extra kernel to compile): the same
    angles as the constraint module's own measure, 0 inside."""
    from retarget.solver import DmikSolver, Effector

    skel = target_robot()
    kinds, params = pack_constraints(skel, humanoid_preset(skel))
    solver = DmikSolver(skel, [Effector(skel.names[-1])], (kinds, params))
    rng = np.random.default_rng(5)
    q = rng.normal(size=(40, skel.num_joints, 4))
    q[:5] = skel.rest_rotations  # inside everywhere
    np.testing.assert_allclose(solver.violation_deg(q), violation_deg(kinds, params, q), atol=1e-6)
    assert np.all(solver.violation_deg(q[:5]) == 0.0) and solver.violation_deg(q).max() > 10.0
