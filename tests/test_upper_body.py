"""The upper body's goals, measured from the written files as ``benchmarks/bench_quality.py`` does: a trunk with
fewer joints than the source's follows the source trunk's shape, hinged elbows follow the source's arms, hands stay
no farther from the source's than the benchmark's rotation copy on variants, and no variant's map puts a limb on
another limb (onto the character, the robot and, when present, the Unitree G1)."""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np
import pytest
import variants as V

from retarget.animation import Animation
from retarget.automap import DEFAULT_WEIGHTS, HINGE_ARM_WEIGHTS, auto_map, default_config
from retarget.humanoid import label_skeleton, reference_pose, role_kind
from retarget.io import load
from retarget.pipeline import make_retargeter, retarget_file
from retarget.rotations import quat_from_axis_angle, quat_multiply
from retarget.samples import sample_paths

sys.path.insert(0, str(V.ROOT / "benchmarks"))
import bench_quality as B  # noqa: E402

FRAMES = 60
G1 = V.ROOT.parent / "shared" / "data" / "robots" / "unitree_g1" / "g1.xml"


@pytest.fixture(scope="module")
def targets() -> dict[str, B.Clip]:
    return {t.name: t for t in B.targets()}


@pytest.fixture(scope="module")
def sources() -> dict[str, V.Variant]:
    return V.all_by_name(FRAMES)


def _run(v: V.Variant, target: B.Clip, folder) -> tuple[B.Motion, B.Motion, B.Motion]:
    """``v`` written to USD, retargeted onto ``target`` with the default config, both read back with usd-core."""
    src = V.write_usd(v, folder / f"{v.name.replace('+', '_')}.usda")
    out = folder / f"{v.name.replace('+', '_')}.on_{target.name}.usda"
    retarget_file(src, target.path, out)
    return B.read_usd(src), B.read_usd(out), B.read_usd(target.path)


def _bone(src: B.Motion, s_roles, out: B.Motion, t_roles, a: str, b: str) -> float:
    """Mean degrees between the source's and the output's ``a -> b`` directions (after the benchmark's heading)."""
    s = {r: src.positions[:, src.index(n)] for r, n in s_roles.items()}
    o = {r: out.positions[:, out.index(n)] for r, n in t_roles.items()}
    turn = B._yaw(B.heading_offset(s["left_thigh"] - s["right_thigh"], o["left_thigh"] - o["right_thigh"]))
    return float(B._angle((s[b] - s[a]) @ turn.T, o[b] - o[a]).mean())


def _bent_spine(base: V.Variant, degrees: float) -> V.Variant:
    """``base`` with its lowest spine joint bent ``degrees`` more about the body's left axis on every frame: a
    trunk that bends between the hips and the chest, as CMU's lower back does."""
    a = base.animation
    skel = a.skeleton
    spine = skel.children[skel.index(base.roles["hips"])]
    spine = [j for j in spine if V.limb_of(base.labels[j]) == "trunk"][0]
    rot = a.rotations.copy()
    rot[:, spine] = quat_multiply(quat_from_axis_angle(np.array([1.0, 0.0, 0.0]), np.radians(degrees)), rot[:, spine])
    bent = Animation(skel, a.translations, rot, a.time_codes, a.time_codes_per_second)
    return replace(base, name=f"{base.name}+bent", animation=bent)


@pytest.mark.parametrize("target", ["robot", "character"])
def test_a_trunk_with_fewer_joints_follows_the_source_trunk(tmp_path, sources, targets, target):
    # the robot's pelvis-to-torso is one rigid piece: only the pelvis's turn can lay it along a source trunk that
    # bends above the hips (before: the pelvis took the source hips' turn, the trunk 25 degrees off)
    v = _bent_spine(sources["walk"], 25.0)
    src, out, _ = _run(v, targets[target], tmp_path)
    s_roles, t_roles = V.usd_roles(v), targets[target].roles
    assert _bone(src, s_roles, out, t_roles, "hips", "chest") < 3.0
    row = B.measure(src, s_roles, out, t_roles, B.read_usd(targets[target].path))
    assert row["bone_mean"] < 3.0


def test_hinged_elbows_are_held_by_their_place_not_by_the_arm_turns():
    paths = sample_paths()
    walk = load(paths["source_walk"]).animation.skeleton
    for name, hinged in (("target_robot", True), ("target_character", False)):
        target = load(paths[name]).skeleton
        ref = reference_pose(target, None, "auto").skeleton
        mapping = auto_map(walk, ref, (label_skeleton(walk), label_skeleton(ref)))
        assert mapping.target_hinged is hinged
        for e in default_config(mapping, walk, target).effectors:
            kind = role_kind(e.name)
            want = HINGE_ARM_WEIGHTS.get(kind, DEFAULT_WEIGHTS[kind]) if hinged else DEFAULT_WEIGHTS[kind]
            assert (e.position_weight, e.orientation_weight) == want, (name, e.name)


@pytest.mark.skipif(not V.CMU_BVH.exists(), reason="needs ../shared/data/cmu_01_01.bvh")
@pytest.mark.parametrize("name", ["cmu", "cmu+x_rest+root+opaque"])
def test_cmu_onto_the_robot_keeps_its_arms_and_trunk(tmp_path, sources, targets, name):
    # the robot's hinged elbows took the copied arm turns' twist: arms 8 to 10 degrees off; its one-piece trunk
    # 26 degrees off (benchmarks/bench_quality.py before this)
    v = sources[name]
    src, out, rest = _run(v, targets["robot"], tmp_path)
    s_roles, t_roles = V.usd_roles(v), targets["robot"].roles
    for side in ("left", "right"):
        assert _bone(src, s_roles, out, t_roles, f"{side}_upper_arm", f"{side}_forearm") < 3.0
        assert _bone(src, s_roles, out, t_roles, f"{side}_forearm", f"{side}_hand") < 3.0
    assert _bone(src, s_roles, out, t_roles, "hips", "chest") < 5.0
    assert B.measure(src, s_roles, out, t_roles, rest)["bone_mean"] < 5.0


@pytest.mark.parametrize("name", ["walk+x_rest+root+opaque", "walk+segments+arms_down+axes_neg_y+rigify+z_up_cm",
                                  "walk+arms_down", "walk+no_toes"])  # fmt: skip
def test_hands_are_no_farther_than_the_rotation_copy_on_variants(tmp_path, sources, targets, name):
    v = sources[name]
    src, out, rest = _run(v, targets["character"], tmp_path)
    row = B.measure(src, V.usd_roles(v), out, targets["character"].roles, rest)
    assert row["hands"] <= row["copy_hands"] + B.COPY_SLACK, row
    assert row["bone_mean"] < 5.0


@pytest.mark.skipif(not V.CMU_BVH.exists(), reason="needs ../shared/data/cmu_01_01.bvh")
def test_a_trunk_with_as_many_joints_keeps_the_hands_by_the_copy(tmp_path, sources, targets):
    # CMU's lower back onto the character's four trunk joints: turning them further to follow the source's bend
    # carried the hands past the rotation copy's (45.4 against 42.1% of a leg; bench_quality --pairs "cmu ->")
    v = sources["cmu"]
    src, out, rest = _run(v, targets["character"], tmp_path)
    row = B.measure(src, V.usd_roles(v), out, targets["character"].roles, rest)
    assert row["hands"] <= row["copy_hands"] + B.COPY_SLACK, row
    assert row["bone_mean"] < 5.0


def test_no_variant_maps_a_limb_onto_another_limb(sources, targets):
    from retarget.io.mjcf import read_robot

    onto = [(t.path, t.labels) for t in targets.values()]
    for v in sources.values():
        s_labels = dict(zip(v.skeleton.names, v.labels, strict=True))
        for path, t_labels in onto:
            target = load(path).skeleton
            rig = make_retargeter(v.animation, target, None).rig
            effectors = [{"source": s, "target": t} for s, t in zip(rig.effectors.sources, rig.effectors.targets,
                                                                     strict=True)]  # fmt: skip
            assert B.map_problems(effectors, s_labels, t_labels, v.roles, B.V.roles_from_labels(
                tuple(t_labels), tuple(t_labels.values()))) == [], (v.name, path.name)  # fmt: skip
        if G1.exists():  # the robot map: no limb of the source on another limb of G1 (its sides by name)
            robot = read_robot(G1)
            rig = make_retargeter(v.animation, robot, None).rig
            for s, t in zip(rig.effectors.sources, rig.effectors.targets, strict=True):
                limb = V.limb_of(s_labels[s.rsplit("/", 1)[-1]])
                side = "left" if "left" in t else "right" if "right" in t else ""
                if limb != "trunk":
                    assert limb.startswith(side) and side, (v.name, s, t)
                    assert ("leg" in limb) == any(w in t for w in ("hip", "knee", "ankle")), (v.name, s, t)


def test_a_split_spine_bone_bends_as_one_bone():
    """A trunk joint that never turns (a bone split in two, as the 5-joint spine variants make CMU's and the
    walk's) does not count as a joint that bends: the walk's trunk has 3, its 5-spine variant too, so onto the
    character (4) neither is turned further; a joint that does turn counts."""
    from retarget.goals import bending_joints, trunk_sections

    more = V.all_by_name(FRAMES, V.make_more_variants)
    counts = {}
    for name in ("walk", "walk+spine5"):
        v = more[name]
        ref = reference_pose(v.skeleton, v.animation)
        spine = trunk_sections(label_skeleton(ref.skeleton))[0]
        counts[name] = (len(spine), bending_joints(v.animation.rotations, v.skeleton.rest_rotations, spine))
    assert counts == {"walk": (3, 3), "walk+spine5": (6, 3)}
    v = more["walk+spine5"]
    spine = trunk_sections(label_skeleton(reference_pose(v.skeleton, v.animation).skeleton))[0]
    rotations = v.animation.rotations.copy()
    inert = [j for j in spine[1:] if np.allclose(rotations[:, j], v.skeleton.rest_rotations[j])]
    assert len(inert) == 3
    rotations[:, inert[0]] = quat_from_axis_angle(np.array([1.0, 0.0, 0.0]), 0.01)
    assert bending_joints(rotations, v.skeleton.rest_rotations, spine) == 4
    assert bending_joints(rotations[:0], v.skeleton.rest_rotations, spine) == 6  # no frames: every joint counts


def test_the_head_is_no_farther_than_the_rotation_copy(tmp_path, sources, targets):
    """The walk's head on the character, from the written files: its goal moved part of the way onto the source's
    neck directions (``retarget.goals.lay_head``) brings it within the benchmark's slack of the rotation copy's
    (31.67% of a leg against the copy's 31.55 over 300 frames without; 31.64 with), the bones still near."""
    v = sources["walk"]
    src, out, rest = _run(v, targets["character"], tmp_path)
    row = B.measure(src, V.usd_roles(v), out, targets["character"].roles, rest)
    assert row["head"] <= row["copy_head"] + B.COPY_SLACK, row
    assert row["bone_mean"] < 2.0, row
