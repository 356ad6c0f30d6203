"""Human roles onto robot bodies: by topology on any robot, by name where names say more; `retarget map` prints it."""

import re

import pytest
from click.testing import CliRunner
from conftest import SAMPLE_DATA

from retarget.config import load_config
from retarget.humanoid import parse_name
from retarget.io import load
from retarget.robot_map import robot_config, robot_map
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


def test_robot_names_read_with_the_humanoid_vocabulary():
    side = lambda name: parse_name(name).side  # noqa: E731
    assert side("left_knee_link") == "left" and side("l_hip_1") == "left" and side("KneeR") == "right"
    assert side("LeftElbow") == "left" and side("r_ankle") == "right" and side("hip_R_2") == "right"
    assert side("pelvis") is None and side("torso_link") is None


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


def _limb_of(role: str | None) -> tuple[str | None, str]:
    """``(side, limb)`` of a role: ``left_shin`` -> ``("left", "leg")``, ``spine`` -> ``(None, "trunk")``."""
    from retarget.humanoid import ARM_PARTS, LEG_PARTS, role_kind, role_side

    if role is None:
        return None, "none"
    kind = role_kind(role)
    return role_side(role), "leg" if kind in LEG_PARTS else "arm" if kind in ARM_PARTS else "trunk"


def robot_skeletons(tmp_path, test_robot, g1_path):
    """Robots with differing names and sides: the test robot (``l_``/``r_``), the same with CamelCase glued sides
    (``Lefthip_1``), with ``_L``/``_R`` suffixes, without side words, bolted to the world, and G1 when present."""
    text = test_robot.read_text()
    out = {"testbot": test_robot}
    for name, left, right in (("glued", '"Left', '"Right'), ("anon", '"p_', '"q_')):
        path = tmp_path / f"{name}.xml"
        path.write_text(text.replace('"l_', left).replace('"r_', right))
        out[name] = path
    suffixed = tmp_path / "suffixed.xml"

    suffixed.write_text(re.sub(r'"([lr])_([a-z0-9_]+)"', lambda m: f'"{m.group(2)}_{m.group(1).upper()}"', text))
    out["suffixed"] = suffixed
    bolted = tmp_path / "bolted.xml"
    bolted.write_text(text.replace('<freejoint name="root"/>', ""))
    out["bolted"] = bolted
    if g1_path.exists():
        out["g1"] = g1_path
    return out


def test_robot_map_and_humanoid_labels_agree_on_every_role(tmp_path, test_robot):
    """The twin of tests/test_real_skeletons.py's map-and-preset check for robots: the robot map
    (:func:`retarget.robot_map.label_robot`) and the one humanoid labeller (:func:`retarget.humanoid.label_skeleton`,
    which the solve's legs and limit reports read) put every role on the same side and limb."""
    from conftest import G1_XML

    from retarget.humanoid import label_skeleton
    from retarget.robot_map import label_robot

    for name, path in robot_skeletons(tmp_path, test_robot, G1_XML).items():
        skel = load(path).skeleton
        robot_roles = label_robot(skel)
        labels = label_skeleton(skel)
        roles = labels.joint_roles()
        assert {"left_foot", "right_foot", "left_hand", "right_hand", "hips"} <= set(robot_roles), name
        assert labels.roles["hips"] == robot_roles["hips"], name
        for role, j in robot_roles.items():
            if role == "hips":
                continue
            # the humanoid labeller's role for the body (an inner joint of a body with several hinges counts)
            body = next(k for k in [j, *skel.chain(j)] if k in roles or k == labels.roles["hips"])
            assert _limb_of(roles.get(body)) == _limb_of(role), (name, role, skel.names[j], roles.get(body))
        # and the map pairs each human role with a body of that side and limb
        got = targets(robot_map(load(SOURCE).skeleton, skel))
        for side in ("left", "right"):
            assert parse_name(got[f"{side}_hand"]).side in (side, None), (name, got[f"{side}_hand"])
