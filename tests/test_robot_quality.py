"""Robot quality: hinge chains that converge, soles on the floor during contacts, goals tracked."""

import numpy as np
import pytest
from conftest import SAMPLE_DATA

from retarget.constraints import pack_constraints
from retarget.io import load
from retarget.pipeline import Retargeter, retarget
from retarget.robot_feet import contact_weight
from retarget.rotations import matrix_to_quat, quat_multiply
from retarget.solver import DmikSolver, Effector, SolverSettings

mujoco = pytest.importorskip("mujoco")


def sole_heights(model_path, qpos, bodies):
    """``(F, len(bodies))`` MuJoCo world z of the lowest bounding-box corner of each body's collision geoms."""
    model = mujoco.MjModel.from_xml_path(str(model_path))
    data = mujoco.MjData(model)
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in bodies]
    geoms = [[g for g in range(model.ngeom) if model.geom_bodyid[g] == b and model.geom_contype[g]] for b in ids]
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64)
    out = np.empty((len(qpos), len(bodies)))
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for k, gs in enumerate(geoms):
            aabb = model.geom_aabb[gs]
            local = aabb[:, None, :3] + corners[None] * aabb[:, None, 3:]
            world = data.geom_xpos[gs, None] + np.einsum("gij,gkj->gki", data.geom_xmat[gs].reshape(-1, 3, 3), local)
            out[t, k] = world[..., 2].min()
    return out


def test_hinge_chains_reach_a_reachable_pose(test_robot):
    """Every leg joint of the test robot is a single-axis hinge (three in the hip body, two in the ankle): from
    rest, the solve reaches a pose the robot can take. The best free turn with its swing dropped (the solver's
    step before hinges got their own) stalled centimetres away on such chains."""
    skel = load(test_robot).skeleton
    robot = skel.robot
    qpos = robot.qpos0.copy()
    for j in robot.joints:
        if j.kind == "hinge" and j.range is not None:
            lo, hi = j.range
            qpos[j.qpos_address] = 0.3 * hi if hi > 0 else 0.3 * lo
    trans, rots = robot.pose(skel, qpos[None])
    world = skel.forward_kinematics(trans, rots, space="skeleton")[0]
    feet = [skel.index("l_hip_3"), skel.index("r_hip_3")]
    joints = [skel.index("base"), *feet]
    effectors = [Effector(j, position_weight=10.0, orientation_weight=1.0) for j in joints]
    kinds, params = pack_constraints(skel, robot.limits)
    solver = DmikSolver(skel, effectors, constraints=(kinds, params), settings=SolverSettings(tolerance=0.0))
    goal_pos = world[joints, :3, 3]
    goal_rot = matrix_to_quat(world[joints, :3, :3])
    res = solver.solve(None, None, goal_pos, goal_rot, iterations=300)
    assert res.position_error.max() < 2e-4, res.position_error
    assert res.orientation_error.max() < 0.5, res.orientation_error


def test_contact_weight_holds_contacts_and_ramps_around_them():
    contact = np.zeros(30, dtype=bool)
    contact[10:20] = True
    w = contact_weight(contact, 4)
    assert np.all(w[10:20] == 1.0) and np.all(w[:5] == 0.0) and np.all(w[25:] == 0.0)
    assert np.all(np.diff(w[5:11]) > 0) and np.all(np.diff(w[19:25]) < 0)
    assert np.all(contact_weight(np.zeros(5, dtype=bool), 3) == 0.0)


def test_test_robot_soles_stand_on_the_floor_during_contacts(test_robot):
    result = retarget(SAMPLE_DATA / "source_walk.usda", test_robot)
    rt_feet = [k for k, n in enumerate(result.effector_names) if n.endswith("_foot")]
    contact = result.goals.source_contact[:, rt_feet]
    soles = sole_heights(test_robot, result.qpos, ["l_hip_3", "r_hip_3"])
    assert contact.sum() > 50
    assert soles.min() > -1e-6  # never through the floor
    assert np.abs(soles[contact]).mean() < 3e-3  # grounded, not floating, while planted


def test_g1_soles_grounded_and_goals_tracked(g1_xml, cmu_bvh):
    """CMU onto G1: while the source foot is planted the soles stand on the floor (the benchmark's float), and the
    solver puts the hands and feet on their goals (further off before hinge steps were exact)."""
    clip = load(cmu_bvh).animation.frames(0, 600)
    result = retarget(clip, load(g1_xml).skeleton)
    names = result.effector_names
    ends = [k for k, n in enumerate(names) if n.endswith(("_hand", "_foot"))]
    feet = [k for k, n in enumerate(names) if n.endswith("_foot")]
    # 2.5 mm before exact hinge steps; 1.0 mm with the arm links' orientation goals, 1.4 with the elbow's place
    assert np.nanmean(result.position_error[:, ends]) < 1.6e-3
    # the hips give way first: 10 mm since their height follows the standing-hip ratio, 5.7 mm before hinges
    assert np.nanmean(result.position_error[:, names.index("hips")]) < 12e-3
    soles = sole_heights(g1_xml, result.qpos, ["left_ankle_roll_link", "right_ankle_roll_link"])
    contact = result.goals.source_contact[:, feet]
    assert contact.sum() > 300
    assert soles.min() > -1e-6
    assert np.maximum(soles[contact], 0).mean() < 2e-3  # 1.5 mm with the feet work merged; 2.4 mm before soles
    assert result.report["robot"]["self_collision_frames"] == 0
    assert result.report["solve_cpu_seconds"] > 0  # bench_robot.py's frames/s cpu


def test_a_robot_reference_is_its_model_pose(g1_xml):
    """G1 has no spine the humanoid labels find, so the automatic reference would be an upright copy of its rest
    without the robot model; a robot's reference is the model's own pose."""
    robot = load(g1_xml).skeleton
    clip = load(SAMPLE_DATA / "source_walk.usda").animation
    from retarget.robot_map import robot_config

    rt = Retargeter(clip.skeleton, robot, robot_config(clip.skeleton, robot))
    assert rt.target_reference.kind == "rest" and rt.target is robot


def test_limits_moved_counts_a_hinge_range_not_the_turns_a_hinge_cannot_take(test_robot, g1_xml, cmu_bvh):
    """A hinge takes only the turn about its axis: the report's "limits moved" counts how far that turn is outside
    its range. A chain of hinges carrying one copied turn (G1's waist: yaw, roll and pitch bodies under
    torso_link) is left out: it moved 100% of the frames before."""
    from retarget.robot_motion import limit_moves
    from retarget.rotations import quat_from_axis_angle

    skel = load(test_robot).skeleton
    knee = skel.index("l_hip_2")  # one hinge (l_j4, about y, 0 .. 150 degrees) below the mapped thigh
    hip = skel.index("l_hip_1")  # the last of three hinges in one body
    rots = np.broadcast_to(skel.rest_rotations, (4, skel.num_joints, 4)).copy()
    turns = [((0, 1, 0), -20.0), ((0, 1, 0), 40.0), ((1, 0, 0), 30.0), ((0, 1, 0), 170.0)]
    for f, (axis, deg) in enumerate(turns):  # the rest frames are the model's own: axes as the model's
        rots[f, knee] = quat_multiply(skel.rest_rotations[knee], quat_from_axis_angle(np.array(axis, float),
                                                                                     np.radians(deg)))  # fmt: skip
        rots[f, hip] = rots[f, knee]
    moved = limit_moves(skel, rots, [0, hip, knee], np.full((4, skel.num_joints), 99.0))
    assert moved[:, knee] == pytest.approx([20.0, 0.0, 0.0, 20.0])
    assert not moved[:, hip].any() and not moved[:, 0].any()
    report = retarget(load(cmu_bvh).animation.frames(0, 300), load(g1_xml).skeleton).report["limits"]
    assert report["max_joint"] != "torso_link" and report["frames_percent"] < 50.0, report


def test_g1_does_not_depend_on_the_source_rest(g1_xml, cmu_bvh):
    """The same CMU motion from its T-pose rest and from an arms-down rest (tests/variants.py) puts G1's bodies in
    nearly the same places (36 mm apart on average, its left arm on another branch, when the arm links copied
    the source's turns, whose twist about the bone comes from the rest)."""
    import variants as V

    cmu = next(v for v in V.load_sources(frames=None) if v.name == "cmu")
    g1 = load(g1_xml).skeleton
    robot = g1.robot
    places = []
    for v in (cmu, V.arms_down(cmu)):
        result = retarget(v.animation, g1)
        places.append(robot.body_positions(g1, result.animation.world_transforms("skeleton")))
    apart = np.linalg.norm(places[1] - places[0], axis=-1)
    assert apart.mean() < 0.012, apart.mean()


def test_a_robots_head_does_not_lift_its_planted_feet_off_their_goals(test_robot, cmu_bvh):
    # the test robot's head held as hard as its hands and feet pulled its whole body up: the planted feet 20 mm
    # above their goals on CMU's first 600 frames; with the head at its default weight, 3 mm
    found = retarget(load(cmu_bvh).animation.frames(0, 600), load(test_robot).skeleton)
    names, contact = found.effector_names, found.goals.source_contact
    for foot in (names.index("left_foot"), names.index("right_foot")):
        assert contact[:, foot].sum() > 100
        assert found.position_error[contact[:, foot], foot].mean() < 0.008
