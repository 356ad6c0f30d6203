"""Auto-mapping across naming conventions, with structure found from the rest pose where names do not help."""

from __future__ import annotations

import numpy as np
import pytest

from retarget.automap import DEFAULT_WEIGHTS, auto_map, default_config
from retarget.config import dump_config, load_config
from retarget.humanoid import label_skeleton, parse_name, role_kind
from retarget.skeleton import Skeleton

Row = tuple[str, str | None, tuple[float, float, float]]


def build(rows: list[Row], yaw_deg: float = 0.0) -> Skeleton:
    """A skeleton from (name, parent name, offset) rows written facing +Z with its left at +X, then turned
    about the vertical by ``yaw_deg``."""
    names = [r[0] for r in rows]
    parents = [-1 if r[1] is None else names.index(r[1]) for r in rows]
    a = np.radians(yaw_deg)
    turn = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    offsets = np.array([r[2] for r in rows], dtype=float) @ turn.T
    return Skeleton.from_offsets(names, parents, offsets)


def mirrored(rows: list[Row], *swaps: tuple[str, str]) -> list[Row]:
    """The rows plus their mirror image (x negated), each (left, right) pair of ``swaps`` replaced in the names."""

    def swap(name: str | None) -> str | None:
        for left, right in swaps:
            name = None if name is None else name.replace(left, right)
        return name

    return rows + [(swap(n), swap(p), (-o[0], o[1], o[2])) for n, p, o in rows]


def arm(length: float, down_deg: float) -> tuple[float, float, float]:
    """An arm bone of the left side, ``down_deg`` below horizontal (0: T-pose, 45: A-pose)."""
    a = np.radians(down_deg)
    return (length * np.cos(a), -length * np.sin(a), 0.0)


def mixamo() -> Skeleton:
    return build(mixamo_rows())


def mixamo_rows() -> list[Row]:
    p = "mixamorig:"
    trunk = [
        (f"{p}Hips", None, (0, 1.0, 0)), (f"{p}Spine", f"{p}Hips", (0, 0.1, 0)),
        (f"{p}Spine1", f"{p}Spine", (0, 0.12, 0)), (f"{p}Spine2", f"{p}Spine1", (0, 0.12, 0)),
        (f"{p}Neck", f"{p}Spine2", (0, 0.15, 0)), (f"{p}Head", f"{p}Neck", (0, 0.1, 0.02)),
        (f"{p}HeadTop_End", f"{p}Head", (0, 0.18, 0)),
    ]  # fmt: skip
    side = [
        (f"{p}LeftShoulder", f"{p}Spine2", (0.06, 0.1, 0)), (f"{p}LeftArm", f"{p}LeftShoulder", (0.12, 0, 0)),
        (f"{p}LeftForeArm", f"{p}LeftArm", (0.27, 0, 0)), (f"{p}LeftHand", f"{p}LeftForeArm", (0.25, 0, 0)),
        (f"{p}LeftHandIndex1", f"{p}LeftHand", (0.09, 0, 0.02)),
        (f"{p}LeftHandIndex2", f"{p}LeftHandIndex1", (0.03, 0, 0)),
        (f"{p}LeftHandThumb1", f"{p}LeftHand", (0.03, 0, 0.04)),
        (f"{p}LeftUpLeg", f"{p}Hips", (0.09, -0.06, 0)), (f"{p}LeftLeg", f"{p}LeftUpLeg", (0, -0.43, 0)),
        (f"{p}LeftFoot", f"{p}LeftLeg", (0, -0.42, 0)), (f"{p}LeftToeBase", f"{p}LeftFoot", (0, -0.06, 0.12)),
        (f"{p}LeftToe_End", f"{p}LeftToeBase", (0, 0, 0.06)),
    ]  # fmt: skip
    return trunk + mirrored(side, ("Left", "Right"))


def unreal(yaw_deg: float = 180.0) -> Skeleton:
    """UE-mannequin names in an A-pose, with twist and IK helper bones; the IK feet lie lower than the balls."""
    trunk = [
        ("root", None, (0, 0, 0)), ("pelvis", "root", (0, 0.97, 0)), ("spine_01", "pelvis", (0, 0.08, 0)),
        ("spine_02", "spine_01", (0, 0.12, 0)), ("spine_03", "spine_02", (0, 0.14, 0)),
        ("neck_01", "spine_03", (0, 0.16, 0)), ("head", "neck_01", (0, 0.09, 0.02)),
        ("ik_foot_root", "root", (0, 0, 0)), ("ik_hand_root", "root", (0, 0, 0)),
        ("ik_hand_gun", "ik_hand_root", (-0.6, 1.1, 0.2)),
    ]  # fmt: skip
    side = [
        ("clavicle_l", "spine_03", (0.04, 0.12, 0)), ("upperarm_l", "clavicle_l", (0.14, 0, 0)),
        ("lowerarm_l", "upperarm_l", arm(0.28, 45)), ("hand_l", "lowerarm_l", arm(0.25, 45)),
        ("index_01_l", "hand_l", arm(0.1, 45)), ("thumb_01_l", "hand_l", (0.02, -0.02, 0.04)),
        ("upperarm_twist_01_l", "upperarm_l", arm(0.12, 45)), ("lowerarm_twist_01_l", "lowerarm_l", arm(0.12, 45)),
        ("thigh_l", "pelvis", (0.1, -0.05, 0)), ("calf_l", "thigh_l", (0, -0.44, 0)),
        ("calf_twist_01_l", "calf_l", (0, -0.2, 0)), ("foot_l", "calf_l", (0, -0.41, 0)),
        ("ball_l", "foot_l", (0, -0.05, 0.13)), ("ik_foot_l", "ik_foot_root", (0.1, 0.0, 0)),
        ("ik_hand_l", "ik_hand_root", (0.7, 1.2, 0)),
    ]  # fmt: skip
    return build(trunk + mirrored(side, ("_l", "_r")), yaw_deg)


def cmu() -> Skeleton:
    """CMU's layout: zero-length LHipJoint, LowerBack, Neck and LeftShoulder joints, splayed legs, finger joints."""
    trunk = [
        ("Hips", None, (0, 0.95, 0)), ("LowerBack", "Hips", (0, 0, 0)), ("Spine", "LowerBack", (0, 0.115, -0.01)),
        ("Spine1", "Spine", (0, 0.116, 0)), ("Neck", "Spine1", (0, 0, 0)), ("Neck1", "Neck", (0, 0.1, 0.01)),
        ("Head", "Neck1", (0, 0.1, 0)),
    ]  # fmt: skip
    left = [
        ("LHipJoint", "Hips", (0, 0, 0)), ("LeftUpLeg", "LHipJoint", (0.08, -0.1, 0.05)),
        ("LeftLeg", "LeftUpLeg", (0.14, -0.38, 0)), ("LeftFoot", "LeftLeg", (0.14, -0.39, 0)),
        ("LeftToeBase", "LeftFoot", (0.01, -0.02, 0.13)), ("LeftShoulder", "Spine1", (0, 0, 0)),
        ("LeftArm", "LeftShoulder", (0.19, 0.07, -0.02)), ("LeftForeArm", "LeftArm", (0.28, 0, 0)),
        ("LeftHand", "LeftForeArm", (0.196, 0, 0)), ("LeftFingerBase", "LeftHand", (0, 0, 0)),
        ("LFingers", "LeftFingerBase", (0.04, 0, 0)), ("LThumb", "LeftHand", (0, 0, 0)),
    ]  # fmt: skip
    swaps = ("Left", "Right"), ("LHip", "RHip"), ("LFingers", "RFingers"), ("LThumb", "RThumb")
    return build(trunk + mirrored(left, *swaps))


def robot() -> Skeleton:
    trunk = [("pelvis", None, (0, 0.9, 0)), ("torso", "pelvis", (0, 0.35, 0)), ("head", "torso", (0, 0.25, 0))]
    side = [
        ("left_hip", "pelvis", (0.1, -0.05, 0)), ("left_knee", "left_hip", (0, -0.4, 0)),
        ("left_ankle", "left_knee", (0, -0.4, 0)), ("left_shoulder", "torso", (0.18, 0.1, 0)),
        ("left_elbow", "left_shoulder", arm(0.26, 30)), ("left_wrist", "left_elbow", arm(0.24, 30)),
    ]  # fmt: skip
    return build(trunk + mirrored(side, ("left", "right")))


def sideless(yaw_deg: float) -> Skeleton:
    """Descriptive names with no side ("thighA", "thighB"): which chain is left must come from the rest pose."""
    trunk = [("pelvis", None, (0, 1.0, 0)), ("spine", "pelvis", (0, 0.2, 0)), ("chest", "spine", (0, 0.2, 0)),
             ("neck", "chest", (0, 0.15, 0)), ("head", "neck", (0, 0.1, 0))]  # fmt: skip
    side = [
        ("thighA", "pelvis", (0.1, -0.05, 0)), ("shinA", "thighA", (0, -0.45, 0)), ("footA", "shinA", (0, -0.42, 0)),
        ("toeA", "footA", (0, -0.06, 0.12)), ("clavicleA", "chest", (0.05, 0.1, 0)),
        ("upperarmA", "clavicleA", (0.12, 0, 0)), ("forearmA", "upperarmA", (0.27, 0, 0)),
        ("handA", "forearmA", (0.25, 0, 0)),
    ]  # fmt: skip
    return build(trunk + mirrored(side, ("A", "B")), yaw_deg)


def anonymous() -> Skeleton:
    """The Mixamo layout with every name replaced by ``jointN``: labels from topology and bone lengths only."""
    m = mixamo()
    names = [f"joint{k}" for k in range(m.num_joints)]
    return Skeleton.from_offsets(names, list(m.parents), m.rest_translations)


def pairs(mapping) -> dict[str, tuple[str, str]]:
    return {m.role: (m.source, m.target) for m in mapping.matches}


LIMBS = ("thigh", "shin", "foot", "toe", "clavicle", "upper_arm", "forearm", "hand")


def test_names_split_across_conventions():
    assert parse_name("mixamorig:LeftUpLeg").side == "left" and parse_name("mixamorig:LeftUpLeg").words == ("upleg",)
    assert parse_name("mixamorig1_RightForeArm").words == ("forearm",)
    assert parse_name("thigh_l").side == "left" and parse_name("calf_r").side == "right"
    assert parse_name("LHipJoint").side == "left" and parse_name("LHipJoint").words == ("hipjoint",)
    assert parse_name("LowerBack").side is None
    assert parse_name("UpperArm.R").side == "right" and parse_name("UpperArm.R").words == ("upperarm",)
    assert parse_name("L_Wrist").side == "left" and parse_name("Bip01 R Calf").side == "right"
    assert parse_name("DEF-thigh.L").words == ("def", "thigh")
    assert parse_name("lefthand").side == "left"
    assert parse_name("upperarm_twist_01_l").ignored and parse_name("ik_foot_l").ignored
    assert parse_name("LeftHandIndex1").ignored and parse_name("HeadTop_End").ignored


def test_mixamo_onto_unreal():
    got = pairs(auto_map(mixamo(), unreal()))
    p = "mixamorig:"
    expected = {
        "hips": (f"{p}Hips", "pelvis"), "spine": (f"{p}Spine", "spine_01"), "spine_2": (f"{p}Spine1", "spine_02"),
        "chest": (f"{p}Spine2", "spine_03"), "neck": (f"{p}Neck", "neck_01"), "head": (f"{p}Head", "head"),
    }  # fmt: skip
    ue = {"thigh": "thigh", "shin": "calf", "foot": "foot", "toe": "ball", "clavicle": "clavicle",
          "upper_arm": "upperarm", "forearm": "lowerarm", "hand": "hand"}  # fmt: skip
    mx = {"thigh": "UpLeg", "shin": "Leg", "foot": "Foot", "toe": "ToeBase", "clavicle": "Shoulder",
          "upper_arm": "Arm", "forearm": "ForeArm", "hand": "Hand"}  # fmt: skip
    for side, s, t in (("left", "Left", "l"), ("right", "Right", "r")):
        expected.update({f"{side}_{k}": (f"{p}{s}{mx[k]}", f"{ue[k]}_{t}") for k in LIMBS})
    assert got == expected
    assert list(got)[:7] == ["hips", "spine", "spine_2", "chest", "neck", "head", "left_thigh"]


def test_unreal_helpers_and_ik_bones_are_left_unmatched():
    mapping = auto_map(unreal(), mixamo())
    for helper in ("root", "ik_foot_l", "ik_foot_root", "ik_hand_gun", "upperarm_twist_01_l", "calf_twist_01_r"):
        assert helper in mapping.unmatched_source
    assert "mixamorig:HeadTop_End" in mapping.unmatched_target
    assert "mixamorig:LeftHandIndex1" in mapping.unmatched_target


def test_cmu_onto_unreal():
    mapping = auto_map(cmu(), unreal())
    got = pairs(mapping)
    expected = {
        "hips": ("Hips", "pelvis"), "spine": ("LowerBack", "spine_01"), "spine_2": ("Spine", "spine_02"),
        "chest": ("Spine1", "spine_03"), "neck": ("Neck", "neck_01"), "head": ("Head", "head"),
    }  # fmt: skip
    ue = {"thigh": "thigh", "shin": "calf", "foot": "foot", "toe": "ball", "clavicle": "clavicle",
          "upper_arm": "upperarm", "forearm": "lowerarm", "hand": "hand"}  # fmt: skip
    cm = {"thigh": "UpLeg", "shin": "Leg", "foot": "Foot", "toe": "ToeBase", "clavicle": "Shoulder",
          "upper_arm": "Arm", "forearm": "ForeArm", "hand": "Hand"}  # fmt: skip
    for side, s, t in (("left", "Left", "l"), ("right", "Right", "r")):
        expected.update({f"{side}_{k}": (f"{s}{cm[k]}", f"{ue[k]}_{t}") for k in LIMBS})
    assert got == expected
    for extra in ("LHipJoint", "RHipJoint", "Neck1", "LeftFingerBase", "LFingers", "RThumb"):
        assert extra in mapping.unmatched_source


def test_mixamo_onto_robot_shoulder_is_the_upper_arm():
    got = pairs(auto_map(mixamo(), robot()))
    p = "mixamorig:"
    expected = {"hips": (f"{p}Hips", "pelvis"), "chest": (f"{p}Spine2", "torso"), "head": (f"{p}Head", "head")}
    rb = {"thigh": "hip", "shin": "knee", "foot": "ankle", "upper_arm": "shoulder", "forearm": "elbow", "hand": "wrist"}
    mx = {"thigh": "UpLeg", "shin": "Leg", "foot": "Foot", "upper_arm": "Arm", "forearm": "ForeArm", "hand": "Hand"}
    for side, s in (("left", "Left"), ("right", "Right")):
        expected.update({f"{side}_{k}": (f"{p}{s}{mx[k]}", f"{side}_{rb[k]}") for k in rb})
    assert got == expected


def test_cmu_onto_robot():
    got = pairs(auto_map(cmu(), robot()))
    assert got["chest"] == ("Spine1", "torso") and "spine" not in got and "neck" not in got
    assert got["left_upper_arm"] == ("LeftArm", "left_shoulder") and got["right_thigh"] == ("RightUpLeg", "right_hip")
    assert got["left_hand"] == ("LeftHand", "left_wrist") and got["right_foot"] == ("RightFoot", "right_ankle")


@pytest.mark.parametrize("yaw", [0.0, 90.0, 180.0, -90.0])
def test_sides_from_the_rest_pose_when_names_have_none(yaw):
    # built facing +Z with the A chain at +X, i.e. on its left; turning it keeps A on its left
    got = pairs(auto_map(mixamo(), sideless(yaw)))
    assert got["left_thigh"] == ("mixamorig:LeftUpLeg", "thighA")
    assert got["right_hand"] == ("mixamorig:RightHand", "handB")
    assert got["left_toe"] == ("mixamorig:LeftToeBase", "toeA")
    assert got["chest"] == ("mixamorig:Spine2", "chest") and got["spine"] == ("mixamorig:Spine", "spine")


def test_anonymous_names_labelled_from_topology():
    labels = label_skeleton(anonymous())
    m = mixamo()
    by_name = {role: m.names[j].removeprefix("mixamorig:") for role, j in labels.roles.items()}
    assert by_name == {
        "hips": "Hips", "head": "Head",
        "left_thigh": "LeftUpLeg", "left_shin": "LeftLeg", "left_foot": "LeftFoot", "left_toe": "LeftToeBase",
        "right_thigh": "RightUpLeg", "right_shin": "RightLeg", "right_foot": "RightFoot", "right_toe": "RightToeBase",
        "left_clavicle": "LeftShoulder", "left_upper_arm": "LeftArm", "left_forearm": "LeftForeArm",
        "left_hand": "LeftHand", "right_clavicle": "RightShoulder", "right_upper_arm": "RightArm",
        "right_forearm": "RightForeArm", "right_hand": "RightHand",
    }  # fmt: skip
    assert [m.names[j] for j in labels.spine] == ["mixamorig:Spine", "mixamorig:Spine1", "mixamorig:Spine2"]


def test_spine_chains_of_different_lengths():
    # three spine joints onto two: bottom and top pair, the middle one is left over
    got = pairs(auto_map(unreal(), sideless(0.0)))
    assert got["spine"] == ("spine_01", "spine") and got["chest"] == ("spine_03", "chest")
    assert "spine_02" in auto_map(unreal(), sideless(0.0)).unmatched_source
    got = pairs(auto_map(sideless(0.0), unreal()))
    assert got["spine"] == ("spine", "spine_01") and got["chest"] == ("chest", "spine_03") and "spine_2" not in got


def test_a_spine_joint_that_never_turns_leaves_its_place_to_one_that_does():
    """A bone split in two by a joint that never bends in the source's motion: that joint repeats its parent's
    turn, so the target joint near its place along the chain goes to the source joint that bends there, and it
    pairs only with a target joint at its very place (its own, onto its own skeleton); a rest alone, one frame,
    says nothing of what turns."""
    from retarget.animation import Animation
    from retarget.rotations import quat_from_rotvec

    # the spine: Spine at 0.29 of the chain, Spine1 at 0.41, the split joint at 0.71, the chest; unreal's at 0.59
    rows = mixamo_rows()
    assert [r[0] for r in rows[1:4]] == ["mixamorig:Spine", "mixamorig:Spine1", "mixamorig:Spine2"]
    rows[2:4] = [("mixamorig:Spine1", "mixamorig:Spine", (0, 0.04, 0)), ("mixamorig:Split", "mixamorig:Spine1",
                 (0, 0.1, 0)), ("mixamorig:Spine2", "mixamorig:Split", (0, 0.1, 0))]  # fmt: skip
    source, target = build(rows), unreal()
    assert pairs(auto_map(source, target))["spine_2"] == ("mixamorig:Split", "spine_02")
    frames, still = 20, source.index("mixamorig:Split")
    turns = quat_from_rotvec(np.random.default_rng(3).normal(0.0, 0.1, (frames, source.num_joints, 3)))
    turns[:, still] = source.rest_rotations[still]
    translations = np.broadcast_to(source.rest_translations, (frames, source.num_joints, 3))
    motion = Animation(source, translations, turns, np.arange(frames, dtype=float))
    mapping = auto_map(source, target, None, motion)
    assert (
        pairs(mapping)["spine_2"] == ("mixamorig:Spine1", "spine_02") and "mixamorig:Split" in mapping.unmatched_source
    )
    assert pairs(mapping)["spine"] == ("mixamorig:Spine", "spine_01")
    assert pairs(mapping)["chest"] == ("mixamorig:Spine2", "spine_03")
    assert pairs(auto_map(source, target, None, motion.at(slice(0, 1))))["spine_2"][0] == "mixamorig:Split"
    itself = pairs(auto_map(source, source, None, motion))  # onto its own skeleton, every joint onto itself
    assert all(s == t for s, t in itself.values()) and ("mixamorig:Split", "mixamorig:Split") in itself.values()
    turns[:, source.index("mixamorig:Spine1")] = source.rest_rotations[source.index("mixamorig:Spine1")]
    rigid = Animation(source, translations, turns.copy(), np.arange(frames, dtype=float))
    assert "spine_2" not in pairs(auto_map(source, target, None, rigid))  # no joint that bends, none at its place
    assert all(s == t for s, t in pairs(auto_map(source, source, None, rigid)).values())
    turns[1:, still] = quat_from_rotvec(np.array([0.0, 0.0, 0.01]))  # it turns: it takes its place again
    moving = Animation(source, translations, turns, np.arange(frames, dtype=float))
    assert pairs(auto_map(source, target, None, moving))["spine_2"] == ("mixamorig:Split", "spine_02")


def test_default_config_weights_and_round_trip(tmp_path):
    source, target = mixamo(), unreal()
    mapping = auto_map(source, target)
    config = default_config(mapping, source, target)
    assert config.preset == "humanoid" and config.retarget.root_joint == "pelvis"
    by_role = {e.name: e for e in config.effectors}
    assert len(by_role) == len(mapping.matches) == 22
    for role, e in by_role.items():
        assert (e.position_weight, e.orientation_weight) == DEFAULT_WEIGHTS[role_kind(role)]
        assert e.depth_falloff == 1.0
    for end in ("left_hand", "right_foot", "head", "hips"):
        assert by_role[end].position_weight == 1.0 and by_role[end].orientation_weight == 1.0
    for middle in ("left_forearm", "right_shin", "chest", "spine"):
        assert by_role[middle].position_weight < by_role[middle].orientation_weight < 1.0
    path = tmp_path / "auto.toml"
    path.write_text(dump_config(config, "made in a test"))
    loaded = load_config(path)
    assert loaded == config
    assert loaded.resolve(source, target).effectors[0].target == "root/pelvis"


def test_cmu_file_onto_itself_and_onto_small_targets(cmu_bvh):
    from retarget.io import load

    cmu_skeleton = load(cmu_bvh).skeleton
    got = pairs(auto_map(cmu_skeleton, unreal()))
    assert got["hips"] == ("Hips", "pelvis") and got["left_thigh"] == ("LeftUpLeg", "thigh_l")
    assert got["right_clavicle"] == ("RightShoulder", "clavicle_r") and got["left_toe"] == ("LeftToeBase", "ball_l")
    assert got["spine"] == ("LowerBack", "spine_01") and got["chest"] == ("Spine1", "spine_03")
    got = pairs(auto_map(cmu_skeleton, robot()))
    assert got["left_upper_arm"] == ("LeftArm", "left_shoulder") and got["right_shin"] == ("RightLeg", "right_knee")
    itself = auto_map(cmu_skeleton, cmu_skeleton)
    assert all(m.source == m.target for m in itself.matches) and len(itself.matches) == 23


def test_sample_skeletons():
    samples = pytest.importorskip("retarget.samples")
    source, character, robot_ = samples.source_skeleton(), samples.target_character()[0], samples.target_robot()
    mapping = auto_map(source, character)
    expected = {"hips": ("Hips", "pelvis"), "spine": ("Spine", "spine_01"), "chest": ("Chest", "spine_03"),
                "neck": ("Neck", "neck_01"), "head": ("Head", "head")}  # fmt: skip
    ue = {"thigh": "thigh", "shin": "calf", "foot": "foot", "toe": "ball", "clavicle": "clavicle",
          "upper_arm": "upperarm", "forearm": "lowerarm", "hand": "hand"}  # fmt: skip
    src = {"thigh": "UpLeg", "shin": "Leg", "foot": "Foot", "toe": "Toe", "clavicle": "Shoulder",
           "upper_arm": "Arm", "forearm": "ForeArm", "hand": "Hand"}  # fmt: skip
    for side, s, t in (("left", "Left", "l"), ("right", "Right", "r")):
        expected.update({f"{side}_{k}": (f"{s}{src[k]}", f"{ue[k]}_{t}") for k in LIMBS})
    assert pairs(mapping) == expected
    assert mapping.unmatched_source == () and mapping.unmatched_target == ("spine_02",)

    got = pairs(auto_map(source, robot_))
    robot_parts = {"thigh": "hip_pitch", "shin": "knee", "foot": "ankle", "toe": "toe", "upper_arm": "shoulder",
                   "forearm": "elbow", "hand": "wrist"}  # fmt: skip
    expected = {"hips": ("Hips", "pelvis"), "chest": ("Chest", "torso"), "head": ("Head", "head")}
    for side, s in (("left", "Left"), ("right", "Right")):
        expected.update({f"{side}_{k}": (f"{s}{src[k]}", f"{side}_{v}") for k, v in robot_parts.items()})
    assert got == expected


def test_sample_character_sides_from_its_rest_pose():
    # the Z-up, A-posed character with its side suffixes replaced by letters: the rest pose alone tells left
    samples = pytest.importorskip("retarget.samples")
    character = samples.target_character()[0]
    paths = tuple(p.replace("_l", "A").replace("_r", "B") for p in character.joint_paths)
    renamed = Skeleton(paths, character.parents, character.rest_translations, character.rest_rotations,
                       character.skeleton_to_world, character.meters_per_unit, character.up_axis)  # fmt: skip
    got = pairs(auto_map(samples.source_skeleton(), renamed))
    assert got["left_thigh"] == ("LeftUpLeg", "thighA") and got["right_hand"] == ("RightHand", "handB")
    assert got["left_clavicle"] == ("LeftShoulder", "clavicleA") and got["right_toe"] == ("RightToe", "ballB")
