"""Robot models in: MJCF (and URDF) compiled by mujoco become target skeletons with the model's joint limits."""

import json
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import ROOT

from retarget.constraints import Hinge
from retarget.constraints.kusudama import Kusudama
from retarget.io import load
from retarget.io.mjcf import Locked, compile_model, read_robot
from retarget.skeleton import Skeleton
from retarget_cli.main import cli

mujoco = pytest.importorskip("mujoco")


def random_qpos(model, robot, seed=0):
    """A qpos with every hinge somewhere in its range, a random ball turn and a random free root."""
    rng = np.random.default_rng(seed)
    q = model.qpos0.copy()
    for j in robot.joints:
        a = j.qpos_address
        if j.kind == "free":
            q[a : a + 3] = rng.normal(size=3)
            q[a + 3 : a + 7] = rng.normal(size=4)
            q[a + 3 : a + 7] /= np.linalg.norm(q[a + 3 : a + 7])
        elif j.kind == "hinge":
            q[a] = rng.uniform(*(j.range or (-3.0, 3.0)))
        elif j.kind == "ball":
            v = rng.normal(size=4) * [3, 0.3, 0.3, 0.3]
            q[a : a + 4] = np.sign(v[0]) * v / np.linalg.norm(v)
    return q


def assert_bodies_match(path, seeds=3):
    """Skeleton poses made from random qpos put every body where mujoco's forward kinematics does (of the model
    as the library compiles it: a URDF's links without joints kept as bodies, see tests/test_robot_fixed_base.py
    for the model MuJoCo's ordinary loader gives)."""
    model = compile_model(path)
    data = mujoco.MjData(model)
    skel = read_robot(path)
    robot = skel.robot
    bodies = robot.body_ids[robot.body_ids >= 0]
    for seed in range(seeds):
        q = random_qpos(model, robot, seed)
        trans, rots = robot.pose(skel, q)
        np.testing.assert_allclose(robot.qpos(skel, trans, rots)[0], q, atol=1e-12)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        world = skel.forward_kinematics(trans, rots, space="skeleton")
        np.testing.assert_allclose(robot.body_positions(skel, world)[0], data.xpos[bodies], atol=1e-12)
    return skel


def test_g1_bodies_become_the_skeleton(g1_xml):
    skel = assert_bodies_match(g1_xml)
    assert skel.num_joints == 30 and skel.names[0] == "pelvis" and skel.up_axis == "Z"
    robot = skel.robot
    assert robot.nq == 36 and [j.kind for j in robot.joints].count("hinge") == 29
    # the hip's pitch, roll and yaw are three bodies in a row, each with its own hinge
    chain = [skel.names[j] for j in skel.chain(skel.index("left_hip_yaw_link"))]
    assert chain == ["left_hip_yaw_link", "left_hip_roll_link", "left_hip_pitch_link", "pelvis"]
    knee = robot.limits[skel.index("left_knee_link")]
    assert isinstance(knee, Hinge)
    assert np.radians([knee.min_deg, knee.max_deg]) == pytest.approx([-0.087267, 2.8798])
    # Z-up model, Y-up library world: the pelvis stands 0.793 m up
    assert skel.rest_positions()[0] == pytest.approx([0, 0.793, 0])


def test_several_hinges_in_one_body_ball_joints_and_welded_bodies(test_robot):
    skel = assert_bodies_match(test_robot)
    robot = skel.robot
    # the hip's three hinges: two inner joints at the anchors, the body's own name on the last
    assert [skel.names[j] for j in skel.chain(skel.index("l_hip_1"), 0)] == ["l_hip_1", "l_hip_y", "l_hip_x", "base"]
    assert isinstance(robot.limits[skel.index("l_hip_x")], Hinge)
    assert isinstance(robot.limits[skel.index("l_arm_1")], Kusudama)
    assert isinstance(robot.limits[skel.index("cam")], Locked)
    assert robot.joint_names[0] == "root" and robot.qpos_names[:4] == ("root_x", "root_y", "root_z", "root_qw")
    assert [j.qpos_address for j in robot.joints] == sorted(j.qpos_address for j in robot.joints)


def test_hinge_reference_angles_and_unlimited_hinges(tmp_path, test_robot):
    # a knee whose zero is not the model's pose (ref), an elbow without limits
    text = test_robot.read_text().replace(
        'name="l_j4" axis="0 1 0" range="0 150"', 'name="l_j4" axis="0 1 0" range="0 150" ref="20"'
    )
    text = text.replace('name="l_j7" axis="0 1 0" range="-10 140"', 'name="l_j7" axis="0 1 0" limited="false"')
    path = tmp_path / "ref.xml"
    path.write_text(text)
    skel = assert_bodies_match(path)
    knee = next(j for j in skel.robot.joints if j.name == "l_j4")
    assert knee.qpos0 == pytest.approx((np.radians(20),)) and knee.range == pytest.approx((0, np.radians(150)))
    assert next(j for j in skel.robot.joints if j.name == "l_j7").range is None


def test_urdf_compiles_to_a_robot(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text("""<robot name="arm">
  <link name="base"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>
  </inertial><visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual></link>
  <link name="upper"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>
  </inertial></link>
  <link name="lower"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/>
  </inertial></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 1 0"/><limit lower="-1" upper="1.5" effort="1" velocity="1"/></joint>
  <joint name="elbow" type="revolute"><parent link="upper"/><child link="lower"/><origin xyz="0 0 0.3"/>
    <axis xyz="0 1 0"/><limit lower="0" upper="2" effort="1" velocity="1"/></joint>
</robot>""")
    skel = assert_bodies_match(urdf)
    assert {"upper", "lower"} <= set(skel.names)
    assert [j.range for j in skel.robot.joints if j.kind == "hinge"] == [(-1.0, 1.5), (0.0, 2.0)]


def test_inspect_lists_bodies_joints_axes_and_ranges(test_robot):
    runner = CliRunner()
    result = runner.invoke(cli, ["inspect", str(test_robot)])
    assert result.exit_code == 0, result.output
    text = result.output
    assert "[mjcf]" in text and "l_hip_1" in text and "l_shoulder" in text
    line = next(x for x in text.splitlines() if " l_j4 " in x)
    assert "hinge" in line and "[0, 1, 0]" in line and "0 .. 2.618" in line and "(0.0 .. 150.0)" in line
    info = json.loads(runner.invoke(cli, ["inspect", str(test_robot), "--json"]).output)
    assert info["nq"] == 32 and {"name": "l_hip_1", "parent": "base"} in info["bodies"]
    knee = next(j for j in info["joints"] if j["name"] == "l_j4")
    assert knee["range_rad"] == pytest.approx(np.radians([0, 150]))


def test_load_returns_a_target_without_animation(test_robot):
    asset = load(test_robot)
    assert asset.animation is None and asset.info.up_axis == "Z" and asset.skeleton.robot.path == str(test_robot)


@pytest.mark.parametrize(
    "text, reason",
    [("<mujoco><worldbody><body><joint/></body>", "MuJoCo cannot compile"), ("<mujoco/>", "no bodies")],
)
def test_bad_robot_file_is_one_line(tmp_path, text, reason):
    bad = tmp_path / "bad.xml"
    bad.write_text(text)
    result = CliRunner().invoke(cli, ["inspect", str(bad)])
    assert result.exit_code == 1
    assert reason in result.output and str(bad) in result.output and len(result.output.strip().splitlines()) == 1


def test_without_mujoco_a_robot_file_says_what_to_install(test_robot):
    blocked = "import sys; sys.modules['mujoco'] = None; from retarget_cli.main import cli; cli()"
    proc = subprocess.run([sys.executable, "-c", blocked, "inspect", str(test_robot)], cwd=ROOT,
                          capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 1
    lines = (proc.stdout + proc.stderr).strip().splitlines()
    assert len(lines) == 1 and "pip install -e '.[robot]'" in lines[0] and str(test_robot) in lines[0]


def test_a_robot_is_as_tall_as_its_geoms_from_the_soles_to_the_head(g1_xml, test_robot):
    # G1's head is a mesh on its torso body: the body origins stop at the torso (1.05 m); G1 is 1.32 m tall
    g1 = read_robot(g1_xml)
    assert g1.height() == pytest.approx(1.32, abs=0.01)
    assert g1.height() > Skeleton.height(g1) + 0.2
    # the test robot: soles at z = 0.01 (box corners), the camera sphere's top at 0.93 + 0.08 + 0.12 + 0.42 + 0.08
    bot = read_robot(test_robot)
    assert bot.height() == pytest.approx(1.63 - 0.01, abs=1e-9)
    info = json.loads(CliRunner().invoke(cli, ["inspect", str(g1_xml), "--json"]).output)
    assert info["skeleton"]["height_m"] == pytest.approx(g1.height(), abs=1e-4)


def _same_contacts(a, b):
    return len(a) == len(b) and all(
        len(x) == len(y)
        and all(p[:2] == q[:2] and np.array_equal(p[2], q[2]) and p[3] == q[3] for p, q in zip(x, y, strict=True))
        for x, y in zip(a, b, strict=True)
    )


def test_self_contacts_memo_gives_what_a_fresh_check_finds(test_robot, tmp_path):
    from conftest import test_robot_xml

    from retarget.io.mjcf import self_contacts

    model, robot = compile_model(test_robot), read_robot(test_robot).robot
    qpos = np.array([random_qpos(model, robot, seed) for seed in range(40)])  # random poses: a third touch
    fresh = self_contacts(model, qpos)
    assert 0 < sum(map(bool, fresh)) < len(qpos)
    memo: dict = {}
    assert _same_contacts(self_contacts(model, qpos[:25], memo), fresh[:25])
    flipped = qpos.copy()
    free = robot.free_root.qpos_address
    flipped[:, free + 3 : free + 7] *= -1.0  # the same rotations
    assert _same_contacts(self_contacts(model, flipped, memo), fresh)
    assert len([k for k in memo if k != "model"]) == len(qpos)  # the first 25 were not checked again
    # another model (the file edited: thicker thighs) forgets the memo's contacts
    other = tmp_path / "thick.xml"
    other.write_text(test_robot_xml().replace('size="0.04"', 'size="0.09"'))
    thick = compile_model(other)
    assert _same_contacts(self_contacts(thick, qpos, memo), self_contacts(thick, qpos))
    assert not _same_contacts(self_contacts(thick, qpos), fresh)


def _close_contacts(a, b):
    return len(a) == len(b) and all(
        len(x) == len(y)
        and all(
            p[:2] == q[:2] and np.allclose(p[2], q[2], atol=1e-9) and abs(p[3] - q[3]) < 1e-9
            for p, q in zip(x, y, strict=True)
        )  # fmt: skip
        for x, y in zip(a, b, strict=True)
    )


def test_self_contacts_memo_ignores_where_the_whole_robot_stands(test_robot):
    # the floor pass lifts the robot after the solve's checks: its contacts between bodies stay what they were
    from retarget.io.mjcf import self_contacts

    model, robot = compile_model(test_robot), read_robot(test_robot).robot
    qpos = np.array([random_qpos(model, robot, seed) for seed in range(40)])
    memo: dict = {}
    fresh = self_contacts(model, qpos, memo)
    assert 0 < sum(map(bool, fresh)) < len(qpos)
    moved = qpos.copy()
    free = robot.free_root.qpos_address
    moved[:, free : free + 3] += [0.3, -0.2, 0.05]
    assert _close_contacts(self_contacts(model, moved, memo), self_contacts(model, moved))
    assert len([k for k in memo if k != "model"]) == len(qpos)  # none checked again


def test_self_contacts_memo_keeps_the_robots_place_beside_a_prop():
    # a body beside the robot: moving the robot moves it against the prop, so its place is part of the key
    import mujoco

    from retarget.io.mjcf import self_contacts

    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body name="bot"><freejoint/><geom size=".1"/><body name="arm" pos="0 0 .3"><joint/>'
        '<geom size=".02"/></body></body><body name="prop" pos=".5 0 0"><geom size=".1"/></body></worldbody>'
        "</mujoco>"
    )  # fmt: skip
    qpos = np.array([[0.0, 0, 0, 1, 0, 0, 0, 0], [0.35, 0, 0, 1, 0, 0, 0, 0]])
    memo: dict = {}
    assert [bool(c) for c in self_contacts(model, qpos[:1], memo)] == [False]
    assert [bool(c) for c in self_contacts(model, qpos, memo)] == [False, True]  # the robot against the prop
