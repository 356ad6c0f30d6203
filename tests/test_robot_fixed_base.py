"""Robots bolted to the world (no free joint): a URDF with only revolute joints, an MJCF without a freejoint.

The root stays where the model puts it, the qpos has no root part, the body follows the source's motion about its
hips, and the trajectory plays in MuJoCo (loaded the ordinary way, ``MjModel.from_xml_path``).
"""

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import SAMPLE_DATA
from conftest import test_robot_xml as robot_xml
from test_robot_trajectory import play

from retarget import load
from retarget.goals import build_goals
from retarget.io.mjcf import read_robot
from retarget.pipeline import retarget_file
from retarget.rig import build_rig
from retarget.robot_map import robot_config
from retarget.rotations import quat_angle_between
from retarget_cli.main import cli

mujoco = pytest.importorskip("mujoco")

SOURCE = SAMPLE_DATA / "source_walk.usda"
_INERTIA = '<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'


def _link(name: str, geometry: str = "", z: float = 0.0) -> str:
    shape = f'<collision><origin xyz="0 0 {z}"/><geometry>{geometry}</geometry></collision>' if geometry else ""
    return f'<link name="{name}">{_INERTIA}{shape}</link>'


def _joint(name, parent, child, xyz, axis="0 1 0", lo=-1.0, hi=1.0, kind="revolute") -> str:
    limit = f'<limit lower="{lo}" upper="{hi}" effort="10" velocity="5"/>' if kind == "revolute" else ""
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}"/><axis xyz="{axis}"/>{limit}</joint>')  # fmt: skip


def humanoid_urdf(floating: bool = False) -> str:
    """A humanoid URDF (Z up, facing +x): a pelvis link, two legs of hip pitch and roll, knee and ankle, a waist,
    a head on a fixed joint, two arms of shoulder, elbow and wrist; revolute joints with limits and, unless
    ``floating``, no joint to the world."""
    parts = [_link("base_link", '<box size="0.2 0.25 0.1"/>')]
    for side, y, sign in (("left", 0.09, 1), ("right", -0.09, -1)):
        parts += [_link(f"{side}_hip_pitch_link"),
                  _link(f"{side}_thigh_link", '<cylinder radius="0.04" length="0.3"/>', -0.2),
                  _link(f"{side}_shin_link", '<cylinder radius="0.035" length="0.3"/>', -0.2),
                  _link(f"{side}_foot_link", '<box size="0.2 0.08 0.04"/>', -0.04)]  # fmt: skip
        parts += [_joint(f"{side}_hip_pitch", "base_link", f"{side}_hip_pitch_link", f"0 {y} -0.06", lo=-2.0, hi=1.0),
                  _joint(f"{side}_hip_roll", f"{side}_hip_pitch_link", f"{side}_thigh_link", "0 0 -0.02", "1 0 0",
                         -0.5 if sign > 0 else -0.3, 0.3 if sign > 0 else 0.5),
                  _joint(f"{side}_knee", f"{side}_thigh_link", f"{side}_shin_link", "0 0 -0.4", lo=0.0, hi=2.5),
                  _joint(f"{side}_ankle", f"{side}_shin_link", f"{side}_foot_link", "0 0 -0.4", lo=-0.8,
                         hi=0.5)]  # fmt: skip
    parts += [_link("chest_link", '<box size="0.15 0.25 0.3"/>', 0.25), _link("head_link", '<sphere radius="0.09"/>')]
    parts += [_joint("waist", "base_link", "chest_link", "0 0 0.1", lo=-0.3, hi=0.6),
              _joint("neck", "chest_link", "head_link", "0 0 0.5", kind="fixed")]  # fmt: skip
    for side, y in (("left", 0.2), ("right", -0.2)):
        parts += [_link(f"{side}_upper_arm_link"), _link(f"{side}_elbow_link"), _link(f"{side}_hand_link")]
        parts += [_joint(f"{side}_shoulder", "chest_link", f"{side}_upper_arm_link", f"0 {y} 0.4", lo=-3.0, hi=3.0),
                  _joint(f"{side}_elbow", f"{side}_upper_arm_link", f"{side}_elbow_link", "0 0 -0.28", lo=-2.5, hi=0.1),
                  _joint(f"{side}_wrist", f"{side}_elbow_link", f"{side}_hand_link", "0 0 -0.25", "1 0 0")]  # fmt: skip
    if floating:
        parts = ['<link name="world"/>', _joint("float", "world", "base_link", "0 0 0.9", kind="floating"), *parts]
    return '<robot name="bolted">' + "".join(parts) + "</robot>"


@pytest.fixture(params=["urdf", "mjcf"])
def fixed_robot(request, tmp_path):
    if request.param == "urdf":
        path = tmp_path / "bolted.urdf"
        path.write_text(humanoid_urdf())
    else:
        path = tmp_path / "bolted.xml"
        text = robot_xml()
        assert '<freejoint name="root"/>' in text
        path.write_text(text.replace('<freejoint name="root"/>', ""))
    return path


def test_a_fixed_base_robot_keeps_every_body_and_has_no_root_in_qpos(fixed_robot):
    skel = read_robot(fixed_robot)
    robot = skel.robot
    model = mujoco.MjModel.from_xml_path(str(fixed_robot))
    assert robot.free_root is None and robot.nq == model.nq == sum(j.width for j in robot.joints)
    assert {j.kind for j in robot.joints} <= {"hinge", "ball"}  # no free joint: no root position or quaternion
    rest = robot.qpos(skel, skel.rest_translations[None], skel.rest_rotations[None])
    np.testing.assert_allclose(rest[0], model.qpos0, atol=1e-12)
    # the whole robot, not one of the trees MuJoCo's URDF reader leaves when it welds the base link to the world
    named = {skel.names[j] for j in range(skel.num_joints) if robot.body_ids[j] >= 0}
    for body in range(1, model.nbody):
        assert model.body(body).name in named
    assert len(skel.children[0]) >= 3  # two legs and the waist from the base


def test_inspect_lists_a_fixed_base_robot(fixed_robot):
    result = CliRunner().invoke(cli, ["inspect", str(fixed_robot)])
    assert result.exit_code == 0, result.output
    assert "free" not in result.output.split("joints (")[1] and "hinge" in result.output


def test_fixed_base_run_holds_the_root_and_plays_in_mujoco(fixed_robot, tmp_path):
    out = tmp_path / "motion.npz"
    result = CliRunner().invoke(cli, ["run", str(SOURCE), str(fixed_robot), "-o", str(out)])
    assert result.exit_code == 0, result.output
    qpos = np.load(out)["qpos"]
    skel = read_robot(fixed_robot)
    assert qpos.shape[1] == skel.robot.nq and len(qpos) > 100
    # played in mujoco, every body is where the library's own pose of that qpos puts it
    trans, rots = skel.robot.pose(skel, qpos)
    world = skel.forward_kinematics(trans, rots, space="skeleton")
    keep = skel.robot.body_ids >= 0
    solved = dict(zip(np.array(skel.names)[keep], skel.robot.body_positions(skel, world).transpose(1, 0, 2),
                      strict=True))  # fmt: skip
    model = mujoco.MjModel.from_xml_path(str(fixed_robot))
    xpos = play(fixed_robot, qpos)  # the ordinary loader: a URDF's base link welded into the world
    played = {model.body(b).name: xpos[:, b] for b in range(1, model.nbody)}
    assert len(played) >= 10
    for name, where in played.items():
        np.testing.assert_allclose(where, solved[name], atol=1e-6, err_msg=name)
    # the root never moves; the limbs do
    root = skel.names[0]
    np.testing.assert_allclose(solved[root], np.broadcast_to(solved[root][0], solved[root].shape), atol=1e-12)
    assert np.ptp(qpos, axis=0).max() > 0.3


def test_fixed_base_follows_the_motion_about_the_hips(fixed_robot, tmp_path):
    res = retarget_file(SOURCE, fixed_robot, tmp_path / "m.npz")
    rep = res.report
    # the walk is carried by the hips; a fixed robot's hands and feet follow the body about them (a root that
    # stayed while the goals walked away left the effectors metres from them)
    assert rep["position_error_mm"]["mean"] < 40.0, rep["position_error_mm"]
    feet = [e["position_error_mm"]["mean"] for e in rep["effectors"] if e["name"].endswith("_foot")]
    assert len(feet) == 2 and max(feet) < 15.0, feet
    assert rep["feet"] == []  # nothing is planted: the robot's hips cannot follow a floor
    assert rep["robot"]["range_violation_rad"]["frames"] == 0 and rep["robot"]["fixed_base"] is True


def test_a_fixed_base_rig_has_no_feet_and_its_goals_hold_the_root(fixed_robot):
    # the parts on their own (retarget.rig, retarget.goals): the source's hips walk, the root goal stays put
    clip = load(SOURCE).animation
    robot = read_robot(fixed_robot)
    rig = build_rig(clip.skeleton, robot, robot_config(clip.skeleton, robot))
    assert rig.fixed_base and rig.effectors.feet == () and len(rig.feet.effectors) == 0
    goals = build_goals(rig, clip)
    hips = clip.world_positions()[:, rig.effectors.source_joints[rig.effectors.root]]
    assert np.ptp(hips[:, [0, 2]], axis=0).max() > 0.3  # the source walks
    root = goals.root_positions
    np.testing.assert_allclose(root, np.broadcast_to(root[0], root.shape), atol=1e-9)
    assert not goals.contact.any()
    # the effectors follow the motion about the hips: the root effector's goal never turns (the walk's hips do)
    turn = goals.rotations[:, rig.effectors.root]
    assert quat_angle_between(turn, np.broadcast_to(turn[0], turn.shape)).max() < 1e-6


def test_a_floating_urdf_joint_moves_the_root(tmp_path):
    # what a user who wants the root to move does: a floating joint from a `world` link (MuJoCo's free joint)
    path = tmp_path / "floating.urdf"
    path.write_text(humanoid_urdf(floating=True))
    skel = read_robot(path)
    assert skel.robot.free_root is not None and skel.robot.qpos_names[:3] == ("float_x", "float_y", "float_z")
    res = retarget_file(SOURCE, path, tmp_path / "m.npz")
    assert np.ptp(res.qpos[:, 0]) > 0.3 and res.report["robot"]["fixed_base"] is False  # it walks
