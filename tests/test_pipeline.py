"""The whole retarget on the sample data and the CMU clip, judged independently of the report.

Figures computed here from the output animation itself (not from the report): foot, hand and head positions
relative to the hips as a fraction of leg length against the scaled source's, limb directions against the
source's, joint limits, and the speed and ground figures.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SAMPLE_DATA

import retarget
from retarget.alignment import leg_length
from retarget.automap import auto_map
from retarget.constraints.compiled import violation_deg
from retarget.contacts import source_floor
from retarget.io import load
from retarget.pipeline import joint_constraints
from retarget.rotations import quat_rotate

SOURCE = SAMPLE_DATA / "source_walk.usda"
TARGETS = {"character": SAMPLE_DATA / "target_character.usda", "robot": SAMPLE_DATA / "target_robot.usda"}


@pytest.fixture(scope="module")
def runs():
    return {name: retarget.retarget(SOURCE, path) for name, path in TARGETS.items()}


def _role_joints(result, roles):
    mapping = auto_map(result.source.skeleton, result.animation.skeleton)
    src, tgt = result.source.skeleton, result.animation.skeleton
    out = {}
    for role in roles:
        m = mapping.get(role)
        if m is not None:
            out[role] = (src.index(m.source), tgt.index(m.target))
    return out


def chain_length(skeleton, end: int, base: int) -> float:
    return float(skeleton.bone_lengths[skeleton.chain(end, base)[:-1]].sum())


def relative_errors(result, pairs):
    """Per (end role, base role): |target (end - base) / target chain - H source (end - base) / source chain|.

    The chain is the rest length from base to end, except from the hips, where it is the leg length (the
    quality benchmark's measure for feet, benchmarks/bench_quality.py), and where the base point is the midpoint
    of the two thigh joints, what the legs hang from (the benchmark's ``fmid``: the hips joint sits elsewhere
    over the hip joints on each skeleton, the robot's 18% of a leg above them, the walk's 8%).
    """
    joints = _role_joints(result, sorted({r for p in pairs for r in p} | {"left_thigh", "right_thigh"}))
    src_skel, tgt_skel = result.source.skeleton, result.animation.skeleton
    src_pos = quat_rotate(result.alignment.heading, result.source.world_positions())
    tgt_pos = result.animation.world_positions()
    out = {}
    for end, base in pairs:
        (se, te), (sb, tb) = joints[end], joints[base]
        if base == "hips":
            ls, lt = leg_length(src_skel, sb), leg_length(tgt_skel, tb)
        else:
            ls, lt = chain_length(src_skel, se, sb), chain_length(tgt_skel, te, tb)
        if base == "hips":
            thighs = [joints[f"{side}_thigh"] for side in ("left", "right")]
            s_base = src_pos[:, [j for j, _ in thighs]].mean(axis=1)
            t_base = tgt_pos[:, [j for _, j in thighs]].mean(axis=1)
        else:
            s_base, t_base = src_pos[:, sb], tgt_pos[:, tb]
        rel_s = (src_pos[:, se] - s_base) / ls
        rel_t = (tgt_pos[:, te] - t_base) / lt
        if base == "hips":
            # feet stand on the ground: their height is measured from it, above the joint's own rest clearance
            # (an ankle 6 cm up on the target and 5.5 cm on the source both stand flat), not from the hips
            rel_s[:, 1] = (src_pos[:, se, 1] - source_floor(src_pos) - _clearance(src_skel, se)) / ls
            rel_t[:, 1] = (tgt_pos[:, te, 1] - result.ground - _clearance(tgt_skel, te)) / lt
        out[end] = np.linalg.norm(rel_t - rel_s, axis=-1)
    return out


def _clearance(skeleton, joint: int) -> float:
    pos = skeleton.rest_positions()
    return float(pos[joint, 1] - pos[:, 1].min())


def reach(result, end, base):
    """Frames where the source chain from base to end is bent to less than 97% of its length."""
    joints = _role_joints(result, [end, base])
    (se, _), (sb, _) = joints[end], joints[base]
    src = result.source
    dist = np.linalg.norm(src.world_positions()[:, se] - src.world_positions()[:, sb], axis=-1)
    return dist < 0.97 * chain_length(src.skeleton, se, sb)


@pytest.mark.parametrize("name", list(TARGETS))
def test_feet_hands_head_follow_the_source(runs, name):
    """Feet relative to the hip joints (heights: above the ground) within 2.5% of the leg length where the source leg
    is not at full stretch (the 95th percentile within three times that: planted feet stand still and the hips
    come down where the legs cannot reach); hands relative to the shoulder within 5% of
    the arm's length, the head relative to the chest within 5% of the neck's (mean; the 95th percentile within
    twice that)."""
    result = runs[name]
    pairs = [("left_foot", "hips"), ("right_foot", "hips"), ("left_hand", "left_upper_arm"),
             ("right_hand", "right_upper_arm"), ("head", "chest")]  # fmt: skip
    errors = relative_errors(result, pairs)
    for end, _ in pairs:
        if end.endswith("foot"):
            # the legs follow the source's shape scaled by the leg ratio: judged where the leg is not straight
            limit, ok = 0.025, reach(result, end, end.replace("foot", "thigh"))
            assert ok.mean() > 0.3, (name, end)
        else:
            # the upper body follows the target's own proportions: reachable on every frame
            limit, ok = 0.05, np.ones(result.animation.num_frames, bool)
        assert errors[end][ok].mean() < limit, (name, end, errors[end][ok].mean())
        # a planted foot stands still where the source's own foot creeps and wobbles: its 95th
        # percentile, on the frames around a contact, is allowed three times the mean's limit
        spread = 3 if end.endswith("foot") else 2
        assert np.percentile(errors[end][ok], 95) < spread * limit, (name, end)


@pytest.mark.parametrize("name", list(TARGETS))
def test_limb_segments_point_like_the_source(runs, name):
    result = runs[name]
    pairs = [("left_thigh", "left_shin"), ("left_shin", "left_foot"), ("right_thigh", "right_shin"),
             ("right_shin", "right_foot"), ("left_upper_arm", "left_forearm"), ("left_forearm", "left_hand"),
             ("right_upper_arm", "right_forearm"), ("right_forearm", "right_hand")]  # fmt: skip
    joints = _role_joints(result, sorted({r for p in pairs for r in p}))
    src_pos = quat_rotate(result.alignment.heading, result.source.world_positions())
    tgt_pos = result.animation.world_positions()
    angles = []
    for a, b in pairs:
        if a not in joints or b not in joints:
            continue
        u = src_pos[:, joints[b][0]] - src_pos[:, joints[a][0]]
        v = tgt_pos[:, joints[b][1]] - tgt_pos[:, joints[a][1]]
        cos = np.sum(u * v, -1) / np.linalg.norm(u, axis=-1) / np.linalg.norm(v, axis=-1)
        angles.append(np.degrees(np.arccos(np.clip(cos, -1, 1))).mean())
    assert len(angles) == len(pairs)
    assert np.mean(angles) < 15, angles


@pytest.mark.parametrize("name", list(TARGETS))
def test_no_constraint_violations(runs, name):
    result = runs[name]
    tgt = result.animation.skeleton
    from retarget.automap import auto_map as _map  # noqa: F401  (the config is the auto-mapped one)

    kinds, params = joint_constraints(tgt, _config(result))
    assert (kinds > 0).sum() >= 8  # the humanoid preset is on
    assert violation_deg(kinds, params, result.animation.rotations).max() < 0.01


def _config(result):
    from retarget.automap import default_config

    return default_config(auto_map(result.source.skeleton, result.animation.skeleton), result.source.skeleton,
                          result.animation.skeleton)  # fmt: skip


def test_output_keeps_source_timing(runs):
    result = runs["character"]
    np.testing.assert_array_equal(result.animation.time_codes, result.source.time_codes)
    assert result.animation.time_codes_per_second == result.source.time_codes_per_second


def test_frames_option_and_python_objects():
    clip = load(SOURCE).animation
    tgt = load(TARGETS["robot"]).skeleton
    result = retarget.retarget(clip, tgt, frames=(10, 40))
    assert result.animation.num_frames == 30
    assert result.animation.time_codes[0] == clip.time_codes[10]


def test_a_frame_that_jumps_is_solved_again():
    """A flipped joint on one frame (as a solver stuck in another basin would leave it) is solved again from the
    frame before and replaced; frames that follow the source are left alone."""
    from retarget.automap import default_config
    from retarget.pipeline import Retargeter
    from retarget.rotations import quat_angle_between, quat_from_axis_angle, quat_multiply

    clip = load(SOURCE).animation.frames(0, 30)
    tgt = load(TARGETS["robot"]).skeleton
    retargeter = Retargeter(clip.skeleton, tgt, default_config(auto_map(clip.skeleton, tgt), clip.skeleton, tgt))
    result = retargeter.run(clip)
    assert result.report["jumps_solved_again"] == 0
    rot, trans = result.animation.rotations.copy(), result.animation.translations.copy()
    knee = tgt.index("left_knee")
    rot[12, knee] = quat_multiply(quat_from_axis_angle(np.array([1.0, 0, 0]), 2.0), rot[12, knee])
    pos_skel, rot_skel = retargeter.skeleton_space(result.goals)
    err, ori, passes = result.position_error.copy(), result.orientation_error.copy(), result.passes.copy()
    replaced = retargeter.resolve_jumps(clip, pos_skel, rot_skel, rot, trans, err, ori, passes)
    assert replaced == 1
    step = np.degrees(quat_angle_between(rot[12], rot[11]).max())
    assert step < np.degrees(quat_angle_between(clip.rotations[12], clip.rotations[11]).max()) + 20
    np.testing.assert_array_equal(rot[:12], result.animation.rotations[:12])
