"""The humanoid preset: joints recognised across naming conventions, rest poses allowed, real motion capture
inside, bend signs from the rest geometry, and no jumps near the ball joints' limits."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import CMU_BVH, SAMPLE_DATA

from retarget.constraints import Hinge, Kusudama, pack_constraints, violation_deg
from retarget.constraints.kusudama import pack_swing_twist, swing_nearest
from retarget.constraints.presets import _HIP, _SHOULDER, humanoid_preset
from retarget.humanoid import label_skeleton
from retarget.io import usd
from retarget.io.bvh import read_bvh
from retarget.rotations import (
    quat_conjugate,
    quat_from_axis_angle,
    quat_multiply,
    quat_normalize,
    quat_rotate,
)
from retarget.samples import target_character, target_robot
from retarget.skeleton import Skeleton

# a T-pose humanoid facing +Z, left = +X; the names are filled in per convention
_ROWS = [
    ("hips", -1, (0, 1.0, 0)),
    ("spine", 0, (0, 0.1, 0)),
    ("chest", 1, (0, 0.25, 0)),
    ("neck", 2, (0, 0.25, 0)),
    ("head", 3, (0, 0.1, 0)),
    ("l_clav", 2, (0.05, 0.2, 0)),
    ("l_upper", 5, (0.12, 0, 0)),
    ("l_fore", 6, (0.28, 0, 0)),
    ("l_hand", 7, (0.25, 0, 0)),
    ("r_clav", 2, (-0.05, 0.2, 0)),
    ("r_upper", 9, (-0.12, 0, 0)),
    ("r_fore", 10, (-0.28, 0, 0)),
    ("r_hand", 11, (-0.25, 0, 0)),
    ("l_thigh", 0, (0.1, -0.05, 0)),
    ("l_shin", 13, (0, -0.45, 0)),
    ("l_foot", 14, (0, -0.45, 0)),
    ("l_toe", 15, (0, -0.05, 0.12)),
    ("r_thigh", 0, (-0.1, -0.05, 0)),
    ("r_shin", 17, (0, -0.45, 0)),
    ("r_foot", 18, (0, -0.45, 0)),
    ("r_toe", 19, (0, -0.05, 0.12)),
]
_ARM, _LEG = ("clavicle", "upper_arm", "forearm", "hand"), ("thigh", "shin", "foot", "toe")
_ROLES = ["", "spine", "spine", "neck", "head"] + [
    f"{side}_{part}"
    for side, parts in (("left", _ARM), ("right", _ARM), ("left", _LEG), ("right", _LEG))
    for part in parts
]
CONVENTIONS = {
    "cmu": ["Hips", "Spine", "Spine1", "Neck", "Head", "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand",
            "RightShoulder", "RightArm", "RightForeArm", "RightHand", "LeftUpLeg", "LeftLeg", "LeftFoot",
            "LeftToeBase", "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase"],
    "unreal": ["pelvis", "spine_01", "spine_02", "neck_01", "head", "clavicle_l", "upperarm_l", "lowerarm_l",
               "hand_l", "clavicle_r", "upperarm_r", "lowerarm_r", "hand_r", "thigh_l", "calf_l", "foot_l",
               "ball_l", "thigh_r", "calf_r", "foot_r", "ball_r"],
    "blender": ["hips", "spine", "chest", "neck", "head", "shoulder.L", "upper_arm.L", "forearm.L", "hand.L",
                "shoulder.R", "upper_arm.R", "forearm.R", "hand.R", "thigh.L", "shin.L", "foot.L", "toe.L",
                "thigh.R", "shin.R", "foot.R", "toe.R"],
    "smpl": ["Pelvis", "Spine1", "Spine2", "Neck", "Head", "L_Collar", "L_Shoulder", "L_Elbow", "L_Wrist",
             "R_Collar", "R_Shoulder", "R_Elbow", "R_Wrist", "L_Hip", "L_Knee", "L_Ankle", "L_Foot", "R_Hip",
             "R_Knee", "R_Ankle", "R_Foot"],
    "3dsmax": ["Bip01 Pelvis", "Bip01 Spine", "Bip01 Spine1", "Bip01 Neck", "Bip01 Head", "Bip01 L Clavicle",
               "Bip01 L UpperArm", "Bip01 L Forearm", "Bip01 L Hand", "Bip01 R Clavicle", "Bip01 R UpperArm",
               "Bip01 R Forearm", "Bip01 R Hand", "Bip01 L Thigh", "Bip01 L Calf", "Bip01 L Foot",
               "Bip01 L Toe0", "Bip01 R Thigh", "Bip01 R Calf", "Bip01 R Foot", "Bip01 R Toe0"],
}  # fmt: skip
CONVENTIONS["mixamo"] = ["mixamorig:" + n for n in CONVENTIONS["cmu"]]


def tpose(names, rest_rotations=None) -> Skeleton:
    return Skeleton.from_offsets(list(names), [r[1] for r in _ROWS], np.array([r[2] for r in _ROWS], float),
                                 rest_rotations)  # fmt: skip


def rot(axis, degrees):
    return quat_from_axis_angle(np.asarray(axis, float), np.radians(degrees))


@pytest.mark.parametrize("convention", list(CONVENTIONS))
def test_joints_are_recognised_in_every_naming_convention(convention):
    skel = tpose(CONVENTIONS[convention])
    roles = label_skeleton(skel).joint_roles()
    assert [roles.get(j, "") for j in range(skel.num_joints)] == _ROLES
    assert set(humanoid_preset(skel)) == set(roles)


def test_helpers_and_zero_length_joints_stay_free():
    from test_automap import cmu, unreal

    cases = (
        (cmu(), ("LHipJoint", "RHipJoint", "LeftFingerBase", "LFingers", "LThumb")),
        (unreal(), ("root", "upperarm_twist_01_l", "calf_twist_01_r", "ik_foot_l", "index_01_l")),
    )
    for skel, free in cases:
        preset = humanoid_preset(skel)
        limited = {skel.names[j] for j in preset}
        assert not limited & set(free)
        assert len(limited) >= 20


def test_a_robots_split_hips_get_a_hinge_per_axis():
    skel = target_robot()
    preset = humanoid_preset(skel)
    by_name = {skel.names[j]: c for j, c in preset.items()}
    for side, sign in (("left", 1.0), ("right", -1.0)):
        yaw, roll, pitch = (by_name[f"{side}_hip_{a}"] for a in ("yaw", "roll", "pitch"))
        assert all(isinstance(c, Hinge) for c in (yaw, roll, pitch))
        assert np.allclose(yaw.axis, (0, sign, 0)) and np.allclose(roll.axis, (0, 0, sign))
        assert np.allclose(pitch.axis, (-1, 0, 0))
        assert isinstance(by_name[f"{side}_shoulder"], Kusudama)  # its child is the elbow: the upper arm
        assert isinstance(by_name[f"{side}_elbow"], Hinge) and isinstance(by_name[f"{side}_knee"], Hinge)
    assert "pelvis" not in by_name and {"torso", "head"} <= set(by_name)


def _skeletons():
    cmu = read_bvh(CMU_BVH, max_frames=1).skeleton if CMU_BVH.exists() else None
    rng = np.random.default_rng(8)
    skels = {"robot": target_robot(), "character": target_character()[0],
             "tpose random axes": _reaxed(tpose(CONVENTIONS["unreal"]), rng)}  # fmt: skip
    if cmu is not None:
        skels["cmu"] = cmu
    return skels


def _reaxed(skel: Skeleton, rng) -> Skeleton:
    """The same joints in the same places with random rest rotations: another bone-axis convention."""
    pos = skel.rest_positions()
    rest = quat_normalize(rng.normal(size=(skel.num_joints, 4)))
    world = np.zeros_like(rest)
    offsets = np.zeros((skel.num_joints, 3))
    for j, p in enumerate(skel.parents):
        world[j] = rest[j] if p < 0 else quat_multiply(world[p], rest[j])
        offsets[j] = pos[j] if p < 0 else quat_rotate(quat_conjugate(world[p]), pos[j] - pos[p])
    return Skeleton(skel.joint_paths, skel.parents, offsets, rest)


@pytest.mark.parametrize("name", ["robot", "character", "tpose random axes", "cmu"])
def test_the_rest_pose_is_allowed(name):
    skels = _skeletons()
    if name not in skels:
        pytest.skip("the CMU clip is not beside the project")
    skel = skels[name]
    preset = humanoid_preset(skel)
    assert len(preset) >= 15
    kinds, params = pack_constraints(skel, preset)
    assert np.all(violation_deg(kinds, params, skel.rest_rotations) == 0.0)


@pytest.mark.parametrize("pose", ["arms folded", "arms up"])
def test_a_rest_pose_at_a_limit_is_still_allowed(pose):
    # arms folded across the chest: outside the shoulder's cones, so a cone is added round rest; arms up:
    # opposite the shoulder's twist axis, so the twist is measured from the middle of the cones instead
    rows = [list(r) for r in _ROWS]
    if pose == "arms folded":
        rows[6][2], rows[10][2] = (0.0, 0.0, 0.12), (0.0, 0.0, 0.12)
        rows[7][2], rows[11][2] = (-0.28, 0.0, 0.0), (0.28, 0.0, 0.0)
        rows[8][2], rows[12][2] = (-0.25, 0.0, 0.0), (0.25, 0.0, 0.0)
    else:
        rows[7][2], rows[11][2] = (0.0, 0.28, 0.0), (0.0, 0.28, 0.0)
        rows[8][2], rows[12][2] = (0.0, 0.25, 0.0), (0.0, 0.25, 0.0)
    skel = Skeleton.from_offsets(CONVENTIONS["cmu"], [r[1] for r in rows], np.array([r[2] for r in rows], float))
    preset = humanoid_preset(skel)
    kinds, params = pack_constraints(skel, preset)
    assert np.all(violation_deg(kinds, params, skel.rest_rotations) == 0.0)
    arm = preset[skel.index("LeftArm")]
    if pose == "arms folded":
        assert len(arm.cones) == len(_SHOULDER) + 1
    else:
        assert arm.twist_axis is None


def test_knees_bend_back_and_elbows_forward():
    """A human knee or elbow bends one way (160 degrees and more) and barely the other; a little twist and a
    little off the bend plane are allowed, as real motion capture has them."""
    skel = tpose(CONVENTIONS["cmu"])
    preset = humanoid_preset(skel)
    kinds, params = pack_constraints(skel, preset)
    for name, bend in (("LeftLeg", (0, 0, -1)), ("RightLeg", (0, 0, -1)), ("LeftForeArm", (0, 0, 1)),
                       ("RightForeArm", (0, 0, 1))):  # fmt: skip
        j = skel.index(name)
        assert isinstance(preset[j], Kusudama)
        rest_dir = [0, -1, 0] if "Leg" in name else [np.sign(skel.rest_translations[j, 0]), 0, 0]
        axis = np.cross(rest_dir, bend)
        assert violation_deg(kinds[j], params[j], rot(axis, 90)) == 0.0
        assert violation_deg(kinds[j], params[j], rot(axis, 145)) == 0.0
        assert violation_deg(kinds[j], params[j], quat_multiply(rot(axis, 90), rot(rest_dir, 40))) == 0.0
        assert violation_deg(kinds[j], params[j], rot(axis, -60)) > 25.0
        assert violation_deg(kinds[j], params[j], rot(bend, 80)) > 40.0


@pytest.fixture(scope="module")
def cmu_clip():
    if not CMU_BVH.exists():
        pytest.skip("the CMU clip is not beside the project")
    return read_bvh(CMU_BVH)


def _violations(clip):
    preset = humanoid_preset(clip.skeleton)
    kinds, params = pack_constraints(clip.skeleton, preset)
    return preset, violation_deg(kinds, params, clip.rotations)


def test_cmu_motion_capture_stays_inside(cmu_clip):
    """Jumping and turning (2752 frames at 120 Hz) on its own skeleton: at most 1% of frames outside, by at
    most 2 degrees (the human range-of-motion norms plus their margin hold what a real actor does)."""
    preset, v = _violations(cmu_clip)
    assert len(preset) >= 20
    assert np.mean(v.max(axis=1) > 0.0) <= 0.01 and v.max() <= 2.0


def test_the_sample_walk_stays_inside():
    clip = usd.read_animation(SAMPLE_DATA / "source_walk.usda")
    _, v = _violations(clip)
    assert np.mean(v.max(axis=1) > 0.0) <= 0.01 and v.max() <= 2.0


def test_a_tighter_limit_would_be_violated(cmu_clip):
    """The figure above can fail: the elbow's width of the anatomical norm alone (25 degrees, no margin for
    the forearm's turn) is left by CMU's forearms in many frames."""
    from retarget.constraints import presets

    saved = dict(presets.ROM["forearm"])
    presets.ROM["forearm"]["width"] = 25.0
    try:
        _, v = _violations(cmu_clip)
    finally:
        presets.ROM["forearm"].update(saved)
    assert np.mean(v.max(axis=1) > 0.0) > 0.05


@pytest.mark.parametrize("cones", [_SHOULDER, _HIP], ids=["shoulder", "hip"])
def test_no_jumps_near_the_ball_joints_limits(cones):
    """Directions moving in 0.1 degree steps along great circles: within 25 degrees of the allowed region,
    the nearest allowed direction moves smoothly (no concave corner in the preset's cones)."""
    dirs = [np.asarray(w, float) / np.linalg.norm(w) for w, _ in cones]
    row = pack_swing_twist((0, 0, 0, 1.0), (1, 0, 0), dirs, np.radians([a for _, a in cones]))
    rng = np.random.default_rng(2)
    s = np.radians(np.arange(0.0, 360.0, 0.1))[:, None]
    for _ in range(30):
        start = rng.normal(size=3)
        start /= np.linalg.norm(start)
        side = np.cross(start, rng.normal(size=3))
        side /= np.linalg.norm(side)
        path = np.cos(s) * start + np.sin(s) * side
        ys = np.array([swing_nearest(row, tuple(x))[1] for x in path])
        dist = np.degrees(np.arccos(np.clip(np.sum(path * ys, axis=1), -1, 1)))
        near = (dist[1:] < 25) & (dist[:-1] < 25)
        step = np.degrees(np.arccos(np.clip(np.sum(ys[1:] * ys[:-1], axis=1), -1, 1)))
        assert np.all(step[near] < 0.4)


def test_a_joint_the_labeller_is_unsure_of_gets_no_limit():
    """Chains with no side in their names and no toes to say which way the body faces: the sides are a guess,
    so the limbs get no limits (the trunk still does)."""
    from test_automap import sideless

    skel = sideless(0.0)
    toes = {skel.index("toeA"), skel.index("toeB")}
    keep = [j for j in range(skel.num_joints) if j not in toes]
    index = {j: k for k, j in enumerate(keep)}
    parents = [index[int(skel.parents[j])] if skel.parents[j] >= 0 else -1 for j in keep]
    no_toes = Skeleton.from_offsets([skel.names[j] for j in keep], parents, skel.rest_translations[keep])
    labels = label_skeleton(no_toes)
    assert {"left_thigh", "right_hand"} <= labels.unsure
    limited = {no_toes.names[j] for j in humanoid_preset(no_toes)}
    assert not any(n.startswith(("thigh", "shin", "upperarm", "forearm", "hand", "foot")) for n in limited)
    assert {"spine", "neck", "head"} <= limited
    assert {"thighA", "shinA"} <= {skel.names[j] for j in humanoid_preset(skel)}  # with toes: sure
