"""The humanoid preset: joints recognised across naming conventions, rest poses allowed, real motion capture
inside, bend signs from the rest geometry, and no jumps near the ball joints' limits."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import CMU_BVH, SAMPLE_DATA

from retarget.constraints import Hinge, Kusudama, pack_constraints, violation_deg
from retarget.constraints.compiled import KIND_HINGE
from retarget.constraints.frames import joint_frames
from retarget.constraints.kusudama import pack_swing_twist, swing_nearest
from retarget.constraints.layout import HINGE_AXIS
from retarget.constraints.presets import _HIP, _SHOULDER, humanoid_preset, humanoid_roles
from retarget.io import usd
from retarget.io.bvh import read_bvh
from retarget.rotations import (
    quat_conjugate,
    quat_from_axis_angle,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    swing_twist,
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
_ROLES = ["", "spine", "spine", "neck", "head", "clavicle", "shoulder", "elbow", "wrist", "clavicle", "shoulder",
          "elbow", "wrist", "hip", "knee", "ankle", "toe", "hip", "knee", "ankle", "toe"]  # fmt: skip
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
    roles = humanoid_roles(skel)
    got = [roles.get(j, ("",))[0] for j in range(skel.num_joints)]
    assert got == _ROLES
    sides = [roles[j][1] for j in range(skel.num_joints) if j in roles and _ROLES[j] not in ("spine", "neck", "head")]
    assert sides == ["L"] * 4 + ["R"] * 4 + ["L"] * 4 + ["R"] * 4


def test_helpers_and_zero_length_joints_stay_free():
    names = ["Hips", "LHipJoint", "LeftUpLeg", "LeftLeg", "upperarm_twist_01_l", "LeftHand", "LeftHandIndex1"]
    skel = Skeleton.from_offsets(names, [-1, 0, 1, 2, 0, 0, 5], np.array([[0, 1, 0], [0, 0, 0], [0.1, -0.1, 0],
                                 [0, -0.4, 0], [0.1, 0.3, 0], [0.5, 0.3, 0], [0.1, 0, 0]], float))  # fmt: skip
    roles = humanoid_roles(skel)
    assert {skel.names[j]: r[0] for j, r in roles.items()} == {"LeftUpLeg": "hip", "LeftLeg": "knee",
                                                               "LeftHand": "wrist"}  # fmt: skip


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
    skel = tpose(CONVENTIONS["cmu"])
    preset = humanoid_preset(skel)
    kinds, params = pack_constraints(skel, preset)
    for name, towards in (("LeftLeg", -1.0), ("RightLeg", -1.0), ("LeftForeArm", 1.0), ("RightForeArm", 1.0)):
        j = skel.index(name)
        hinge = preset[j]
        assert kinds[j] == KIND_HINGE and hinge.min_deg < 0 < hinge.max_deg >= 145
        rest_dir = [0, -1, 0] if "Leg" in name else [np.sign(skel.rest_translations[j, 0]), 0, 0]
        bent = quat_rotate(rot(hinge.axis, 90), rest_dir)
        assert np.isclose(bent[2], towards)  # +Z is forward
        assert violation_deg(kinds[j], params[j], rot(hinge.axis, 90)) == 0.0
        assert np.isclose(violation_deg(kinds[j], params[j], rot(hinge.axis, -40)), 30.0)


def test_a_bent_rest_pose_shifts_the_hinge_range():
    skel, _ = target_character()
    preset = humanoid_preset(skel)
    calf = preset[skel.index("calf_l")]
    # the character's knees are bent about 4 degrees at rest, so straight is 4 degrees below rest
    assert -16 < calf.min_deg < -12 and 144 < calf.max_deg < 148


@pytest.fixture(scope="module")
def cmu_clip():
    if not CMU_BVH.exists():
        pytest.skip("the CMU clip is not beside the project")
    return read_bvh(CMU_BVH)


def test_cmu_motion_capture_stays_inside(cmu_clip):
    """Jumping and turning (2752 frames at 120 Hz): every ball and cone joint inside at every frame; every
    hinge's angle about its axis inside its range (a hinge allows no rotation off its axis, which the real
    elbows and toes have: the solver puts that into the parent's twist)."""
    skel = cmu_clip.skeleton
    preset = humanoid_preset(skel)
    kinds, params = pack_constraints(skel, preset)
    v = violation_deg(kinds, params, cmu_clip.rotations)
    frames = joint_frames(skel)
    for j, c in preset.items():
        if isinstance(c, Hinge):
            r = quat_multiply(quat_conjugate(frames[j].rest_rotation), cmu_clip.rotations[:, j])
            _, twist = swing_twist(r, params[j, HINGE_AXIS : HINGE_AXIS + 3])
            angle = np.degrees(2 * np.arctan2(twist[:, :3] @ params[j, HINGE_AXIS : HINGE_AXIS + 3], twist[:, 3]))
            angle = (angle + 180) % 360 - 180
            assert c.min_deg <= angle.min() and angle.max() <= c.max_deg, skel.names[j]
        else:
            assert v[:, j].max() < 1e-9, (skel.names[j], v[:, j].max())
    knee = skel.index("LeftLeg")
    assert v[:, knee].max() < 1.0  # CMU's knee is a hinge too, about the axis the preset finds (to a degree)


def test_the_sample_walk_stays_inside():
    clip = usd.read_animation(SAMPLE_DATA / "source_walk.usda")
    preset = humanoid_preset(clip.skeleton)
    kinds, params = pack_constraints(clip.skeleton, preset)
    v = violation_deg(kinds, params, clip.rotations)
    assert np.all(v < 1e-9)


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
