"""Human roles onto robot bodies: by topology on any robot, by name where names say more; `retarget map` prints it."""

import pytest
from click.testing import CliRunner
from conftest import SAMPLE_DATA

from retarget.config import load_config
from retarget.io import load
from retarget.robot_map import name_side, robot_config, robot_map
from retarget_cli.main import cli

mujoco = pytest.importorskip("mujoco")

SOURCE = SAMPLE_DATA / "source_walk.usda"


def targets(mapping) -> dict[str, str]:
    return {m.role: m.target for m in mapping.matches}


def test_human_roles_on_g1(g1_xml, cmu_bvh):
    got = targets(robot_map(load(cmu_bvh).skeleton, load(g1_xml).skeleton))
    for side in ("left", "right"):
        assert got[f"{side}_thigh"] == f"{side}_hip_yaw_link"  # the last of the hip's three bodies
        assert got[f"{side}_shin"] == f"{side}_knee_link"
        assert got[f"{side}_foot"] == f"{side}_ankle_roll_link"
        assert got[f"{side}_upper_arm"] == f"{side}_shoulder_yaw_link"
        assert got[f"{side}_forearm"] == f"{side}_elbow_link"
        assert got[f"{side}_hand"] == f"{side}_wrist_yaw_link"
    assert got["hips"] == "pelvis" and got["chest"] == "torso_link"


def test_human_roles_on_a_robot_with_other_names(test_robot):
    # the knee is called l_hip_2 and the elbow l_arm_2: topology finds them, names only give the sides
    got = targets(robot_map(load(SOURCE).skeleton, load(test_robot).skeleton))
    for s, side in (("l", "left"), ("r", "right")):
        assert got[f"{side}_thigh"] == f"{s}_hip_1" and got[f"{side}_shin"] == f"{s}_hip_2"
        assert got[f"{side}_foot"] == f"{s}_hip_3"
        assert got[f"{side}_upper_arm"] == f"{s}_arm_1" and got[f"{side}_forearm"] == f"{s}_arm_2"
        assert got[f"{side}_hand"] == f"{s}_arm_3"
    assert got["hips"] == "base" and got["chest"] == "upper" and got["head"] == "cam"


def test_sides_without_names_come_from_the_model_axes(test_robot, tmp_path):
    # rename the sides away: MuJoCo's +y is the robot's left
    text = test_robot.read_text().replace('"l_', '"p_').replace('"r_', '"q_')
    anon = tmp_path / "anon.xml"
    anon.write_text(text)
    got = targets(robot_map(load(SOURCE).skeleton, load(anon).skeleton))
    assert got["left_shin"] == "p_hip_2" and got["right_hand"] == "q_arm_3"


def test_name_sides():
    assert name_side("left_knee_link") == "left" and name_side("l_hip_1") == "left" and name_side("KneeR") == "right"
    assert name_side("pelvis") is None and name_side("torso_link") is None


def test_map_prints_robot_parts_and_the_config_overrides_each(tmp_path, test_robot):
    out = tmp_path / "robot.toml"
    result = CliRunner().invoke(cli, ["map", str(SOURCE), str(test_robot), "-o", str(out)])
    assert result.exit_code == 0, result.output
    line = next(x for x in result.output.splitlines() if x.startswith("left_shin "))
    assert "l_hip_2" in line and "(left knee)" in line
    assert "the robot's own joint ranges" in result.output
    config = load_config(out)
    assert config.preset is None
    assert {e.name: e.target for e in config.effectors}["left_hand"] == "l_arm_3"
    # an edited effector is used as written
    out.write_text(out.read_text().replace('target = "l_arm_3"', 'target = "l_arm_2"'))
    edited = load_config(out).resolve(load(SOURCE).skeleton, load(test_robot).skeleton)
    assert {e.name: e.target.rsplit("/", 1)[-1] for e in edited.effectors}["left_hand"] == "l_arm_2"


def test_auto_config_for_a_robot_uses_its_limits(test_robot):
    config = robot_config(load(SOURCE).skeleton, load(test_robot).skeleton)
    assert config.preset is None and config.retarget.root_joint == "base"
