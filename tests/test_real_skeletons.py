"""Real skeletons from elsewhere: every variant of the real clips maps right (never a limb onto another limb), the
preset sits on the roles the map found, the reference pose stands, ground root bones stay on the ground, and a map
that is not whole is refused."""

from __future__ import annotations

import numpy as np
import pytest
import variants as V
from click.testing import CliRunner

from retarget.automap import auto_map
from retarget.constraints.presets import humanoid_preset
from retarget.errors import MappingError
from retarget.humanoid import label_skeleton, reference_pose, role_side
from retarget.pipeline import retarget
from retarget.skeleton import Skeleton
from retarget_cli.main import cli


@pytest.fixture(scope="module")
def all_variants() -> list[V.Variant]:
    out = []
    for base in V.load_sources(frames=60):
        out += [base, *V.make_variants(base)]
    return out


def _limb(role: str) -> str:
    kind = role.split("_", 1)[-1] if role_side(role) else role
    side = role_side(role)
    if kind in V.ARM_PARTS:
        return f"{side} arm"
    if kind in V.LEG_PARTS:
        return f"{side} leg"
    return "trunk"


def test_every_variant_is_labelled_right(all_variants):
    for v in all_variants:
        ref = reference_pose(v.skeleton, v.animation)
        labels = label_skeleton(ref.skeleton)
        names = v.skeleton.names
        got = {r: names[j] for r, j in labels.roles.items()}
        for role, joint in v.roles.items():
            if role in ("chest", "neck"):
                continue
            if role == "root":
                assert labels.ground_root is not None and names[labels.ground_root] == joint, v.name
                continue
            assert got.get(role) == joint, (v.name, role, got.get(role), joint)
        # never a limb onto another limb: every labelled joint is in the limb its role says
        for role, j in labels.roles.items():
            assert V.limb_of(v.labels[j]) == _limb(role), (v.name, role, names[j])


def test_map_and_preset_agree_on_every_role(all_variants):
    from test_automap import cmu, mixamo, robot, sideless, unreal

    from retarget.samples import target_character, target_robot

    skeletons = [v.skeleton for v in all_variants]
    skeletons += [cmu(), mixamo(), robot(), sideless(90.0), unreal(), target_character()[0], target_robot()]
    for skel in skeletons:
        labels = label_skeleton(skel)
        preset = humanoid_preset(skel, labels)
        mapped = {skel.index(m.target): m.role for m in auto_map(skel, skel).matches}
        roles = labels.joint_roles()
        segments = {j for chain in labels.segments.values() for j in chain}  # held, continuing their bone
        for j in preset:
            assert j in roles or j in segments
            if j in roles and j in mapped and role_side(mapped[j]):
                assert roles[j] == mapped[j], (skel.names[j], roles[j], mapped[j])


def _sitting(v: V.Variant) -> V.Variant:
    """``v`` with a rest sitting on air (thighs flexed 90 degrees): it does not stand, upright or not. Local
    rotations are absolute, so the motion is unchanged."""
    from dataclasses import replace

    from retarget.humanoid import reposed
    from retarget.rotations import quat_from_axis_angle, quat_multiply

    skel = v.skeleton
    rest = skel.rest_rotations.copy()
    for name in (v.roles["left_thigh"], v.roles["right_thigh"]):
        j = skel.index(name)
        rest[j] = quat_multiply(quat_from_axis_angle(np.array([1.0, 0, 0]), -np.pi / 2), rest[j])
    sk = reposed(skel, skel.rest_translations, rest)
    a = v.animation
    return replace(v, name=v.name + "+sitting", animation=replace(a, skeleton=sk))


def test_a_rest_that_does_not_stand_gets_a_standing_reference(all_variants):
    lying = next(x for x in all_variants if x.name == "walk+x_rest")
    assert reference_pose(lying.skeleton, lying.animation).kind == "built"  # the lying rest, turned upright
    sitting = _sitting(next(x for x in all_variants if x.name == "walk"))
    assert not label_skeleton(sitting.skeleton).up[1] < 0.9  # upright, but the legs are not below the hips
    v = sitting
    ref = reference_pose(v.skeleton, v.animation)
    assert ref.kind == "frame"
    built = reference_pose(v.skeleton)
    assert built.kind == "built"
    for pose in (ref.skeleton, reference_pose(lying.skeleton).skeleton):
        labels = label_skeleton(pose)
        assert labels.up[1] > 0.9
        pos = pose.rest_positions()
        assert pos[labels.roles["left_foot"], 1] < pos[labels.roles["hips"], 1] - 0.3
    assert reference_pose(v.skeleton, v.animation, "rest").kind == "rest"
    assert reference_pose(v.skeleton, v.animation, 7).frame == 7


SAME_AS_ORIGINAL = ["x_rest", "opaque", "segments+rigify", "root+ue5", "static_root+suffix", "axes_x", "arms_down",
                    "z_up_cm", "root+x_rest+axes_x+suffix", "x_rest+root+opaque"]  # fmt: skip


@pytest.mark.parametrize("target", ["character", "robot"])
def test_a_variant_moves_the_targets_as_the_original_does(all_variants, target):
    """Re-expressed sources (lying rest, other names, ground roots, bone axes, units) give the original's output
    on the sample targets, to 1 mm (2 mm from an arms-down rest) and half a degree."""
    from retarget.samples import target_character, target_robot

    skel = target_character()[0] if target == "character" else target_robot()
    for base in (v for v in all_variants if "+" not in v.name):
        a = retarget(base.animation, skel).animation.world_transforms()[..., :3, 3]
        for suffix in SAME_AS_ORIGINAL:
            v = next(x for x in all_variants if x.name == f"{base.name}+{suffix}")
            b = retarget(v.animation, skel).animation.world_transforms()[..., :3, 3]
            # an arms-down rest turns the robot's reference arms down, a little other twist for its hinged arms
            assert np.linalg.norm(a - b, axis=-1).mean() < (2e-3 if "arms_down" in v.name else 1e-3), v.name
            kids = np.flatnonzero(skel.parents >= 0)
            u, w = a[:, kids] - a[:, skel.parents[kids]], b[:, kids] - b[:, skel.parents[kids]]
            ok = np.linalg.norm(u, axis=-1) > 1e-4
            cos = np.sum(u * w, -1)[ok] / (np.linalg.norm(u, axis=-1) * np.linalg.norm(w, axis=-1))[ok]
            assert np.degrees(np.arccos(np.clip(cos, -1, 1))).mean() < 0.5, v.name


def test_a_lying_target_receives_the_clip_as_its_original_does(all_variants):
    base = next(x for x in all_variants if x.name == "walk")
    lying = next(x for x in all_variants if x.name == "walk+root+x_rest+axes_x+suffix")
    a = retarget(base.animation, base.skeleton).animation.world_transforms()[..., :3, 3]
    b = retarget(base.animation, lying.skeleton).animation.world_transforms()[..., :3, 3]
    cols = [i for i, n in enumerate(lying.origin) if n]
    orig = [base.skeleton.index(lying.origin[i]) for i in cols]
    assert np.linalg.norm(a[:, orig] - b[:, cols], axis=-1).mean() < 1e-3


def test_a_ground_root_on_the_target_stays_on_the_ground(all_variants):
    base = next(x for x in all_variants if x.name == "walk")
    rooted = next(x for x in all_variants if x.name == "walk+root+ue5")
    target = rooted.skeleton
    result = retarget(base.animation, target)
    world = result.animation.world_transforms()[..., :3, 3]
    root, hips = target.index(rooted.roles["root"]), target.index(rooted.roles["hips"])
    assert np.allclose(world[:, root, 1], result.ground, atol=1e-6)
    assert np.allclose(world[:, root, [0, 2]], world[:, hips, [0, 2]], atol=0.05)
    assert np.ptp(world[:, root, [0, 2]], axis=0).max() > 0.3  # it carries the walk
    assert world[:, hips, 1].min() > result.ground + 0.5


def test_a_still_source_root_onto_other_legs_leaves_the_motion_to_the_targets_ground_root(all_variants):
    """A source whose ground root bone stays at the origin (the hips carry everything) onto a ground-root target
    with other legs (20% longer bones): the target's root still carries the walk on the ground (issue 14 point 5);
    only on the source's own legs does it follow the source's still root (tests/test_identity.py)."""
    from dataclasses import replace

    still = next(x for x in all_variants if x.name == "walk+static_root+suffix")
    rooted = next(x for x in all_variants if x.name == "walk+root+ue5")
    target = replace(rooted.skeleton, rest_translations=1.2 * rooted.skeleton.rest_translations)
    result = retarget(still.animation, target)
    world = result.animation.world_transforms()[..., :3, 3]
    root, hips = target.index(rooted.roles["root"]), target.index(rooted.roles["hips"])
    assert np.allclose(world[:, root, 1], result.ground, atol=1e-6)
    assert np.allclose(world[:, root, [0, 2]], world[:, hips, [0, 2]], atol=0.06)
    assert np.ptp(world[:, root, [0, 2]], axis=0).max() > 0.3
    own = retarget(still.animation, still.skeleton).animation.world_transforms()[..., :3, 3]
    assert np.abs(own[:, still.skeleton.index(still.roles["root"])]).max() < 1e-6  # on its own legs: still


def _two_bones() -> Skeleton:
    return Skeleton.from_offsets(["base", "mid", "tip"], [-1, 0, 1], np.array([[0, 0, 0], [0, 1.0, 0], [0, 1.0, 0]]))


def _no_arms(v: V.Variant) -> Skeleton:
    skel = v.skeleton
    arm = {j for j, label in enumerate(v.labels) if V.limb_of(label).endswith("arm")}
    keep = [j for j in range(skel.num_joints) if j not in arm]
    index = {j: k for k, j in enumerate(keep)}
    parents = [index[int(skel.parents[j])] if skel.parents[j] >= 0 else -1 for j in keep]
    return Skeleton.from_offsets([skel.names[j] for j in keep], parents, skel.rest_translations[keep],
                                 skel.rest_rotations[keep])  # fmt: skip


def test_a_map_that_is_not_whole_is_refused(all_variants):
    base = next(x for x in all_variants if x.name == "walk")
    with pytest.raises(MappingError, match="not a humanoid"):
        retarget(base.animation, _two_bones())
    with pytest.raises(MappingError, match="left arm.*right arm.*allow-partial"):
        retarget(base.animation, _no_arms(base))
    result = retarget(base.animation, _no_arms(base), allow_partial=True)
    assert "left_hand" not in result.effector_names and "left_foot" in result.effector_names


def test_cli_map_and_run_say_which_reference_and_limits(tmp_path, all_variants):
    lying = next(x for x in all_variants if x.name == "walk+x_rest")
    src = V.write_usd(lying, tmp_path / "lying.usda")
    runner = CliRunner()
    res = runner.invoke(cli, ["map", str(src), "sample_data/target_character.usda", "-o", str(tmp_path / "m.toml")])
    assert res.exit_code == 0, res.output
    assert "reference pose: source its rest turned upright" in res.output and "target its rest pose" in res.output
    assert "calf_l left_shin kusudama" in res.output
    res = runner.invoke(cli, ["map", str(src), "sample_data/target_character.usda", "-o", str(tmp_path / "f.toml"),
                              "--reference-frame", "3"])  # fmt: skip
    assert res.exit_code == 0 and "source frame 3 of its motion" in res.output, res.output
    assert "reference = 3" in (tmp_path / "f.toml").read_text()
    res = runner.invoke(cli, ["run", str(src), "sample_data/target_character.usda", "-o", str(tmp_path / "c.usda"),
                              "-c", str(tmp_path / "f.toml")])  # fmt: skip
    assert res.exit_code == 0 and "source frame 3 of its motion" in res.output, res.output
    out = tmp_path / "o.usda"
    res = runner.invoke(cli, ["run", str(src), "sample_data/target_character.usda", "-o", str(out),
                              "--reference-frame", "5"])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "reference pose: source frame 5 of its motion" in res.output and "limits moved" in res.output
    flat = V.write_usd(V.Variant("flat", _two_bones_animation(), (("hips", "", 0),) * 3, ("a", "b", "c")),
                       tmp_path / "flat.usda", rest_only=True)  # fmt: skip
    res = runner.invoke(cli, ["run", str(src), str(flat), "-o", str(tmp_path / "x.usda")])
    assert res.exit_code == 1 and "not a humanoid" in res.output and "Traceback" not in res.output


def _two_bones_animation():
    from retarget.animation import Animation

    return Animation.rest(_two_bones(), 2)


def _identity(v: V.Variant, contacts: bool = True) -> tuple[float, float]:
    """Root-free mean joint position error (mm) and mean bone direction error (deg) of ``v`` onto its own
    skeleton with the default config (``contacts`` off: the solve alone)."""
    from dataclasses import replace

    from retarget.automap import auto_map, default_config
    from retarget.pipeline import references

    clip, skel = v.animation, v.skeleton
    src_ref, tgt_ref = references(clip, skel, None)
    config = default_config(auto_map(src_ref.skeleton, tgt_ref.skeleton), skel, skel)
    if not contacts:
        config = replace(config, retarget=replace(config.retarget, contacts=False))
    out = retarget(clip, skel, config).animation
    a, b = clip.world_transforms()[..., :3, 3], out.world_transforms()[..., :3, 3]
    h = skel.index(v.roles["hips"])
    pos = 1000 * np.linalg.norm((a - a[:, h : h + 1]) - (b - b[:, h : h + 1]), axis=-1).mean()
    kids = [j for j in range(skel.num_joints) if skel.parents[j] >= 0 and skel.bone_lengths[j] > 1e-4]
    u, w = a[:, kids] - a[:, skel.parents[kids]], b[:, kids] - b[:, skel.parents[kids]]
    cos = np.sum(u * w, -1) / np.linalg.norm(u, axis=-1) / np.linalg.norm(w, axis=-1)
    return float(pos), float(np.degrees(np.arccos(np.clip(cos, -1, 1))).mean())


@pytest.mark.parametrize("name", ["walk", "cmu", "cmu+opaque", "walk+segments+rigify", "walk+x_rest", "cmu+x_rest"])
def test_a_clip_onto_its_own_skeleton_reproduces_it(all_variants, name):
    """Identity: within 1 mm and half a degree with the default config (fingers, Rigify segments and a lying rest
    included): on its own legs a planted foot keeps the source's own path (``planting = "auto"``), and the solve
    alone does the same (tests/test_identity.py measures it from the files, the root placement included)."""
    v = next((x for x in all_variants if x.name == name), None)
    if v is None:
        pytest.skip("the CMU clip is not beside the project")
    pos, bone = _identity(v)
    assert pos <= 1.0 and bone <= 0.5, (pos, bone)
    pos, bone = _identity(v, contacts=False)
    # CMU's unmapped LHipJoint/RHipJoint keep the lying rest's frame: the thigh's root is a little off
    assert pos <= 1.0 and bone <= (0.5 if name != "cmu+x_rest" else 1.0)


def test_variants_written_to_usd_are_labelled_right(tmp_path, all_variants):
    """USD spells ``DEF-thigh.L.001`` as ``DEF_thigh_L_001``: still a segment bone, not a second thigh."""
    from retarget.io import load

    for v in all_variants:
        if "rigify" not in v.name and "opaque" not in v.name:
            continue
        clip = load(V.write_usd(v, tmp_path / f"{v.name.replace('+', '_')}.usda")).animation
        labels = label_skeleton(reference_pose(clip.skeleton, clip).skeleton)
        got = {r: clip.skeleton.names[j] for r, j in labels.roles.items()}
        for role, joint in V.usd_roles(v).items():
            if role not in ("chest", "neck", "root"):
                assert got.get(role) == joint, (v.name, role)


def test_mixamo_names_from_a_bvh_map_and_run(tmp_path):
    """``mixamorig:`` names (not valid USD path elements) keep their own names through the reference pose, so the
    automatic map names joints that the run then finds (the map once wrote ``mixamorig_Spine``)."""
    from click.testing import CliRunner
    from conftest import SAMPLE_DATA
    from variants import load_sources, rename, write_bvh, x_rest

    from retarget_cli.main import cli

    walk = next(v for v in load_sources(60) if v.name == "walk")
    bvh = write_bvh(rename(x_rest(walk), "mixamo"), tmp_path / "mixamo.bvh")  # a rest that does not stand
    target = SAMPLE_DATA / "target_character.usda"
    result = CliRunner().invoke(cli, ["run", str(bvh), str(target), "-o", str(tmp_path / "o.usda"), "-q"])
    assert result.exit_code == 0, result.output
    cfg = tmp_path / "m.toml"
    assert CliRunner().invoke(cli, ["map", str(bvh), str(target), "-o", str(cfg)]).exit_code == 0
    assert 'source = "mixamorig:Spine' in cfg.read_text()
    result = CliRunner().invoke(
        cli, ["run", str(bvh), str(target), "-o", str(tmp_path / "c.usda"), "-c", str(cfg), "-q"]
    )
    assert result.exit_code == 0, result.output
