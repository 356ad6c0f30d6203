"""The quality benchmark's own figures: zero on a clip measured against itself, the heading it removes, a wrong map
caught, and the USD it reads back matching the project's reader."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import variants as V

from retarget.io import load

sys.path.insert(0, str(V.ROOT / "benchmarks"))
import bench_quality as B  # noqa: E402


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    base = V.load_sources(frames=60)[0]
    path = V.write_usd(base, tmp_path_factory.mktemp("bq") / "walk.usda")
    return base, path, B.read_usd(path)


def _turned(m: B.Motion, deg: float) -> B.Motion:
    r = np.eye(4)
    r[:3, :3] = B._yaw(deg)
    return B.Motion(m.names, m.parents, r @ m.world, r @ m.rest, m.fps)


def test_read_usd_matches_the_project_reader(walk):
    _, path, motion = walk
    anim = load(path).animation
    assert motion.names == anim.skeleton.names
    assert np.abs(motion.positions - anim.world_positions()).max() < 1e-5
    assert np.abs(motion.rest - anim.skeleton.rest_transforms()).max() < 1e-5


def test_a_clip_against_itself_scores_zero(walk):
    base, _, motion = walk
    roles = V.usd_roles(base)
    for deg in (0.0, 90.0, -135.0):
        row = B.measure(motion, roles, _turned(motion, deg), roles, motion)
        assert abs(row["heading"] - deg) < 1e-6
        assert row["bone_mean"] < 1e-3 and row["hands"] < 1e-6 and row["head"] < 1e-6 and row["feet"] < 1e-6
        assert row["slide"] == pytest.approx(row["src_slide"], abs=1e-9) and row["slide"] < 0.25
        assert row["jitter"] == pytest.approx(1.0)
    # the rotation copy of a clip onto its own skeleton is exact for the limbs
    copy = B.rotation_copy(motion, roles, motion, roles)
    leg = B.leg_length(motion, roles)
    hips = motion.positions[:, motion.index(roles["hips"])]
    for r in ("left_hand", "right_foot"):
        assert np.abs(copy[r] - (motion.positions[:, motion.index(roles[r])] - hips) / leg).max() < 0.05


def test_the_bone_error_sees_a_bent_arm(walk):
    base, _, motion = walk
    roles = V.usd_roles(base)
    bent = B.Motion(motion.names, motion.parents, motion.world.copy(), motion.rest, motion.fps)
    hand = motion.index(roles["left_hand"])
    bent.world[:, hand, 1, 3] += 0.1  # the left hand 10 cm higher: the forearm turns
    row = B.measure(motion, roles, bent, roles, motion)
    assert row["bone_mean"] > 0.5 and row["hands"] > 1.0


def test_a_limb_on_another_limb_is_a_wrong_map():
    s_labels = V.WALK_LABELS
    t_labels = V.CHARACTER_LABELS
    s_roles = V.roles_from_labels(tuple(s_labels), tuple(s_labels.values()))
    t_roles = V.roles_from_labels(tuple(t_labels), tuple(t_labels.values()))
    right = [{"source": s_roles[r], "target": t_roles[r]} for r in B.REQUIRED]
    assert B.map_problems(right, s_labels, t_labels, s_roles, t_roles) == []
    swapped = [dict(e) for e in right]
    for e in swapped:
        if e["source"] == "RightArm":
            e["target"] = "thigh_r"
    problems = B.map_problems(swapped, s_labels, t_labels, s_roles, t_roles)
    assert any("right arm" in p and "right leg" in p for p in problems)
    assert "right_upper_arm unmapped" in problems
    segment = right + [{"source": "Hips/LeftUpLeg", "target": "pelvis/spine_01"}]
    assert any("LeftUpLeg(left leg)->spine_01(trunk)" in p for p in B.map_problems(segment, s_labels, t_labels,
                                                                                    s_roles, t_roles))  # fmt: skip


def test_feet_from_the_hip_joints_see_the_legs_not_the_pelvis(walk):
    """``feet%`` measures from the hips joint, ``fmid%`` from the hip joints' midpoint: a pelvis joint placed
    elsewhere over the hip joints (a robot's pelvis origin, 18% of a leg above them) moves only the first; feet
    moved off their place under the hip joints move both; the reach baseline stays zero where the legs reach."""
    base, _, motion = walk
    roles = V.usd_roles(base)
    leg = B.leg_length(motion, roles)
    high = B.Motion(motion.names, motion.parents, motion.world.copy(), motion.rest, motion.fps)
    high.world[:, motion.index(roles["hips"]), 1, 3] += 0.1 * leg
    row = B.measure(motion, roles, high, roles, motion)
    assert row["feet"] == pytest.approx(10.0, abs=0.01) and row["feet_mid"] < 1e-6
    assert row["reach_mid"] < 0.5
    lifted = B.Motion(motion.names, motion.parents, motion.world.copy(), motion.rest, motion.fps)
    for side in ("left", "right"):
        lifted.world[:, motion.index(roles[f"{side}_foot"]), 1, 3] += 0.05 * leg
    row = B.measure(motion, roles, lifted, roles, motion)
    assert row["feet_mid"] == pytest.approx(5.0, abs=0.01) and row["feet"] == pytest.approx(5.0, abs=0.01)


def test_an_exact_two_bone_leg_reaches_its_shell():
    hip = np.zeros((3, 3))
    goal = np.array([[0.0, -0.5, 0.2], [0.0, -2.0, 0.0], [0.0, -0.05, 0.0]])
    best = B.two_bone_reach(hip, goal, 0.45, 0.4)
    assert np.allclose(best[0], goal[0])  # within reach: the goal itself
    assert np.allclose(best[1], [0.0, -0.85, 0.0])  # beyond: the straight leg towards it
    assert np.allclose(best[2], [0.0, -0.05, 0.0])  # |thigh - shin| = 0.05: folded exactly that close
    assert np.allclose(B.two_bone_reach(hip, goal, 0.5, 0.3)[2], [0.0, -0.2, 0.0])  # closer than a fold allows


def test_the_build_floor_sees_a_pelvis_set_higher_over_the_feet(walk):
    """``build``: zero onto the same skeleton; a target whose rest hips stand 10% of a leg higher above its ankles
    (a robot's pelvis over its hip joints) puts a grounded foot about ``d_s / leg * 0.1 / 1.08`` off the source's
    hips-relative one whatever the legs do; the flag is then ``f`` (out of reach by build), not ``F``, only while
    the feet are no farther than the rotation copy's."""
    base, _, motion = walk
    roles = V.usd_roles(base)
    assert B.measure(motion, roles, motion, roles, motion)["build"] < 1e-9
    leg = B.leg_length(motion, roles)
    tall = B.Motion(motion.names, motion.parents, motion.world, motion.rest.copy(), motion.fps)
    tall.rest[motion.index(roles["hips"]), 1, 3] += 0.1 * leg  # only the hips joint moves: the legs keep their length
    row = B.measure(motion, roles, motion, roles, tall)
    h = B.hips_above_feet(motion, roles, motion.rest[:, :3, 3]) / leg
    assert row["build"] == pytest.approx(100 * 0.1 / h, rel=0.15)
    flags = {"bone_mean": 1.0, "hands": 0.0, "copy_hands": 0.0, "head": 0.0, "copy_head": 0.0}
    assert B._flags({**flags, "feet": 8.0, "build": 9.0, "copy_feet": 9.0}, []) == ["f"]
    assert B._flags({**flags, "feet": 8.0, "build": 9.0, "copy_feet": 6.0}, []) == ["F"]  # worse than the copy
    assert B._flags({**flags, "feet": 8.0, "build": 2.0, "copy_feet": 9.0}, []) == ["F"]  # the legs can reach
