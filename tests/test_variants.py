"""The variant generator (tests/variants.py) is exact: every variant moves every original joint as the original does,
and its names, rest and topology really changed as intended; written files read back to the same motion."""

from __future__ import annotations

import numpy as np
import pytest
import variants as V

from retarget.io import load
from retarget.io.bvh import read_bvh


@pytest.fixture(scope="module")
def bases() -> list[V.Variant]:
    return V.load_sources(frames=120)


def _positions_match(base: V.Variant, variant: V.Variant, atol: float) -> float:
    """Largest world-position difference of the original joints, metres (asserted below ``atol``)."""
    ref = base.animation.world_positions()
    pos = variant.animation.world_positions()
    names = base.skeleton.names
    cols = [(i, names.index(o)) for i, o in enumerate(variant.origin) if o]
    assert len(cols) >= 15
    err = max(float(np.abs(pos[:, i] - ref[:, k]).max()) for i, k in cols)
    assert err < atol, f"{variant.name}: world positions differ by {err:.3g} m"
    return err


def test_sources_are_labelled(bases):
    names = {b.name for b in bases}
    assert "walk" in names
    for b in bases:
        assert set(V.ROLES) <= set(b.roles), b.name
        assert b.roles["left_hand"] in b.skeleton.names


def test_every_variant_keeps_the_world_motion(bases):
    for base in bases:
        variants = V.make_variants(base)
        assert len({v.name for v in variants}) == len(variants) >= 20
        for v in variants:
            _positions_match(base, v, 1e-6)
            # the role table points at the joints that are the original's joints of the same role
            for role, name in v.roles.items():
                if role != "root":
                    assert v.origin[v.skeleton.names.index(name)] == base.roles[role], (v.name, role)


def test_x_rest_lies_along_x_with_zero_rotations(bases):
    for base in bases:
        v = V.x_rest(base)
        assert np.allclose(v.skeleton.rest_rotations, [0, 0, 0, 1])
        pos = v.skeleton.rest_positions()
        r = v.roles
        spine = pos[v.skeleton.index(r["head"])] - pos[v.skeleton.index(r["hips"])]
        assert spine[0] > 0.9 * np.linalg.norm(spine)  # the body lies along +x: the rest does not stand
        assert not np.allclose(v.animation.rotations, base.animation.rotations, atol=1e-3)


def test_names_change_in_each_style(bases):
    base = bases[0]
    expect = {
        "suffix": ["Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L", "UpperLeg_R", "LowerLeg_R", "Foot_R", "Toes_R"],
        "dot": ["upper_arm.L", "thigh.R"],
        "prefix": ["l_upperarm", "r_thigh"],
        "leftright": ["LeftUpperArm", "RightUpperLeg"],
        "mixamo": ["mixamorig:Hips", "mixamorig:LeftArm", "mixamorig:RightUpLeg"],
        "ue5": ["pelvis", "spine_01", "thigh_l", "calf_l", "upperarm_l", "lowerarm_l", "clavicle_l"],
        "opaque": ["torso_joint_1", "arm_joint_L_3", "leg_joint_L_3"],
    }
    for style, names in expect.items():
        v = V.rename(base, style)
        assert set(names) <= set(v.skeleton.names), (style, v.skeleton.names)
        assert not set(v.skeleton.names) & (set(base.skeleton.names) - {"Hips", "Head", "Neck", "Spine"}) or style in (
            "leftright", "suffix")  # fmt: skip
        assert np.array_equal(v.skeleton.parents, base.skeleton.parents)
    rig = V.rename(V.rigify_segments(base), "rigify")
    assert {"DEF-upper_arm.L", "DEF-upper_arm.L.001", "DEF-forearm.L", "DEF-thigh.R.001", "DEF-shin.R.001"} <= set(
        rig.skeleton.names
    )
    assert rig.skeleton.num_joints == base.skeleton.num_joints + 8
    s = rig.skeleton
    assert s.names[s.parents[s.index("DEF-forearm.L")]] == "DEF-upper_arm.L.001"
    assert rig.roles["left_upper_arm"] == "DEF-upper_arm.L"


def test_opaque_leg_numbering_on_cmu(bases):
    cmu = [b for b in bases if b.name == "cmu"]
    if not cmu:
        pytest.skip("no CMU clip beside the project")
    v = V.rename(cmu[0], "opaque")
    assert v.roles["left_toe"] == "leg_joint_L_5" and v.roles["left_forearm"] == "arm_joint_L_3"


def test_ground_root(bases):
    for base in bases:
        hips = base.animation.world_positions()[:, base.skeleton.index(base.roles["hips"])]
        moving = V.ground_root(base, animated=True)
        static = V.ground_root(base, animated=False)
        for v in (moving, static):
            assert v.skeleton.names[0] == "root" and v.skeleton.parents[1] == 0
            assert np.allclose(v.skeleton.rest_positions()[0], 0.0)
            _positions_match(base, v, 1e-6)
        root = moving.animation.world_transforms()[:, 0]
        assert np.allclose(root[:, 1, 3], 0.0)  # on the ground
        assert np.allclose(root[:, [0, 2], 3], hips[:, [0, 2]])  # carrying the horizontal motion
        assert np.allclose(root[:, 1, :3] @ [0, 1, 0], 1.0)  # yaw only
        assert np.allclose(static.animation.world_transforms()[:, 0], np.eye(4))
        ue = V.rename(moving, "ue5")
        assert ue.skeleton.names[:2] == ("root", "pelvis") and ue.roles["root"] == "root"
        assert V.rename(moving, "suffix").roles["root"] == "joint_Root"


def test_bone_axes(bases):
    for base in bases:
        for axis, vec in (("x", [1.0, 0, 0]), ("-y", [0, -1.0, 0])):
            v = V.bone_axes(base, axis)
            s = v.skeleton
            for role in ("left_upper_arm", "right_thigh", "left_shin"):
                j = s.index(v.roles[role])
                k = next(c for c in s.children[j])
                d = s.rest_translations[k] / np.linalg.norm(s.rest_translations[k])
                assert np.allclose(d, vec, atol=1e-9), (axis, role, d)


def test_arms_down_and_no_toes(bases):
    for base in bases:
        for v in (V.arms_down(base), V.arms_down_zero(base)):
            s = v.skeleton
            pos = s.rest_positions()
            d = pos[s.index(v.roles["left_forearm"])] - pos[s.index(v.roles["left_upper_arm"])]
            assert d[1] < -0.8 * np.linalg.norm(d), v.name  # the rest arm points down
            _positions_match(base, v, 1e-6)
        assert np.allclose(V.arms_down_zero(base).skeleton.rest_rotations, [0, 0, 0, 1])
        nt = V.remove_parts(base, ("toe",), "no_toes")
        assert "left_toe" not in nt.roles and not nt.skeleton.children[nt.skeleton.index(nt.roles["left_foot"])]


def test_z_up_cm(bases, tmp_path):
    base = bases[0]
    v = V.z_up_cm(base)
    assert v.skeleton.up_axis == "Z" and v.skeleton.meters_per_unit == 0.01
    out = V.write_usd(v, tmp_path / "z.usda")
    text = out.read_text()
    assert 'upAxis = "Z"' in text and "metersPerUnit = 0.01" in text
    back = load(out).animation
    assert back.skeleton.up_axis == "Z"
    err = np.abs(back.world_positions() - base.animation.world_positions()).max()
    assert err < 1e-4  # float32 in the file


def test_written_usd_and_bvh_read_back(bases, tmp_path):
    base = bases[-1]
    for v in (V.rename(V.ground_root(V.x_rest(base)), "opaque"), V.rename(V.rigify_segments(base), "rigify"),
              V.rename(base, "mixamo")):  # fmt: skip
        ref = v.animation.world_positions()
        usd = load(V.write_usd(v, tmp_path / "v.usda")).animation
        assert usd.skeleton.names == tuple(V.usd_name(n) for n in v.skeleton.names)
        assert set(V.usd_roles(v).values()) <= set(usd.skeleton.names)
        assert np.abs(usd.world_positions() - ref).max() < 1e-4
        rest = load(V.write_usd(v, tmp_path / "r.usda", rest_only=True))
        assert rest.animation is None
        bvh = read_bvh(V.write_bvh(v, tmp_path / "v.bvh"), meters_per_unit=0.01)
        assert bvh.skeleton.names == v.skeleton.names  # BVH keeps ':' '-' '.'
        order = [v.skeleton.names.index(n) for n in bvh.skeleton.names]
        assert np.abs(bvh.world_positions() - ref[:, order]).max() < 1e-4
