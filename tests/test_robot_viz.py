"""The rerun recording of a robot target: its own visual meshes moving, and its joint angles against the limits."""

import numpy as np
import pytest
from conftest import SAMPLE_DATA
from test_viz import Rrd

from retarget.io import load
from retarget.pipeline import retarget
from retarget.rotations import quat_rotate
from retarget.viz.record import record_result

mujoco = pytest.importorskip("mujoco")


def test_robot_meshes_move_with_the_bodies_and_joint_angles_are_plotted(tmp_path, test_robot):
    result = retarget(SAMPLE_DATA / "source_walk.usda", test_robot, frames=(0, 40))
    assert len(result.target_meshes) == 1
    rrd = Rrd(record_result(result, tmp_path / "robot.rrd", target_meshes=result.target_meshes))
    skel = result.animation.skeleton
    robot = skel.robot
    model = mujoco.MjModel.from_xml_path(str(test_robot))
    data = mujoco.MjData(model)
    hand = model.body("l_arm_3").id
    geom = int(np.flatnonzero(model.geom_bodyid == hand)[0])
    entity = "world/target/mesh/robot/l_arm_3"
    local = rrd.static(entity, "Mesh3D:vertex_positions").reshape(-1, 3)
    _, translation = rrd.temporal(entity, "Transform3D:translation")
    _, quaternion = rrd.temporal(entity, "Transform3D:quaternion")
    for k in (0, 39):
        data.qpos[:] = result.qpos[k]
        mujoco.mj_kinematics(model, data)
        posed = quat_rotate(quaternion[k], local) + translation[k]  # the library's Y-up world
        centre = data.geom_xpos[geom]  # MuJoCo's Z-up world: the sphere's centre
        np.testing.assert_allclose(posed.mean(axis=0), [centre[0], centre[2], -centre[1]], atol=1e-5)
        np.testing.assert_allclose(np.linalg.norm(posed - posed.mean(axis=0), axis=1), model.geom_size[geom, 0],
                                   atol=1e-5)  # fmt: skip
    cols, hinges = robot.hinge_columns()
    _, angles = rrd.temporal("plots/joint_angles_rad", "Scalars:scalars")
    np.testing.assert_allclose(np.array(angles).reshape(40, -1), result.qpos[:, cols], atol=1e-6)
    _, fraction = rrd.temporal("plots/joint_range_fraction", "Scalars:scalars")
    fraction = np.array(fraction).reshape(40, -1)
    assert fraction.min() >= 0.0 and fraction.max() <= 1.0  # inside the limits, drawn as 0 and 1
    np.testing.assert_array_equal(fraction[:, -2:], np.broadcast_to([0.0, 1.0], (40, 2)))


def test_g1_meshes_come_from_its_stl_files(g1_xml):
    asset = load(g1_xml)
    (mesh,) = asset.meshes
    # every visual geom of G1 is a mesh: 35 of them, all vertices bound to a body with weight 1
    assert len(mesh.points) > 100_000 and np.all(mesh.joint_weights == 1.0)
    assert set(np.unique(mesh.joint_indices)) <= set(range(asset.skeleton.num_joints))


def test_view_shows_a_robot_model_with_its_meshes(tmp_path, test_robot):
    from click.testing import CliRunner

    from retarget_cli.main import cli

    out = tmp_path / "robot.rrd"
    result = CliRunner().invoke(cli, ["view", str(test_robot), "--rrd", str(out)])
    assert result.exit_code == 0, result.output
    rrd = Rrd(out)
    assert "world/testbot/mesh/robot/l_arm_3" in rrd.entities and "world/testbot/skeleton" in rrd.entities
