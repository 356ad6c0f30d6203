"""Identity (issue 14 point 4): a clip retargeted onto its own skeleton with the default config reproduces it, as a
user tries it first: the source file, its skeleton written rest-only to USD as the target, ``retarget run``'s
pipeline, the written USD read back with usd-core, every joint (the root placement included) within 1 mm and every
bone within 0.5 degrees, on average. Each of the contributions that once broke it has a case here: the hips' height
over a ground found from the clip's contacts (CMU's rest is rooted at the hips, its floor is not at 0), a ground
root bone that stays still in the source, legs that end at the ankle, a clip whose floor lies 3 cm above its
rest's, and the foot contacts (``planting =
"auto"`` keeps the source's own foot path on its own legs; ``"still"`` removes its creep, and the clip is then
no longer reproduced). The CMU cases skip when ``../shared/data`` is absent; the walk's always run.
"""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np
import pytest
import variants as V

sys.path.insert(0, str(V.ROOT / "benchmarks"))
import bench_quality as B  # noqa: E402

from retarget.animation import Animation  # noqa: E402
from retarget.automap import auto_map, default_config  # noqa: E402
from retarget.goals import same_legs  # noqa: E402
from retarget.io import load  # noqa: E402
from retarget.pipeline import make_retargeter, references, retarget_file  # noqa: E402

FRAMES = 200
CASES = ["walk", "walk+static_root+suffix", "walk+no_toes", "walk+root+ue5+z_up_cm", "walk+raised", "cmu",
         "cmu+static_root+suffix", "cmu+no_toes", "cmu+root+ue5", "cmu+raised"]  # fmt: skip


def _raised(v: V.Variant, by: float) -> V.Variant:
    """``v`` with its whole motion ``by`` metres higher than its rest stands (a clip whose floor is not its rest's:
    another stage, a calibration offset)."""
    a = v.animation
    up = np.linalg.inv(a.skeleton.skeleton_to_world[:3, :3]) @ np.array([0.0, by, 0.0])
    t = a.translations.copy()
    t[:, a.skeleton.parents < 0] += up
    return replace(v, name=f"{v.name}+raised", animation=Animation(a.skeleton, t, a.rotations, a.time_codes,
                                                                    a.time_codes_per_second))  # fmt: skip


@pytest.fixture(scope="module")
def variants() -> dict[str, V.Variant]:
    out = {}
    for base in V.load_sources(FRAMES):
        for v in [base, *V.make_variants(base)]:
            out[v.name] = v
        raised = _raised(base, 0.03)
        out[raised.name] = raised
    return out


def _files(v: V.Variant, folder):
    """The source file (the original's own file; a variant written to USD) and its skeleton rest-only."""
    tag = v.name.replace("+", "_")
    if v.name == "cmu":
        source = V.CMU_BVH
    elif v.name == "walk":
        source = V.SAMPLE_DATA / "source_walk.usda"
    else:
        source = V.write_usd(v, folder / f"{tag}.usda")
    return source, V.write_usd(v, folder / f"{tag}.rest.usda", rest_only=True)


def _identity(variants, name, tmp_path, config=None) -> tuple[float, float, float]:
    if name not in variants:
        pytest.skip("the CMU clip is not beside the project")
    v = variants[name]
    source, own = _files(v, tmp_path)
    out = tmp_path / "out.usda"
    retarget_file(source, own, out, config, frames=(0, FRAMES))
    roles = v.roles if source.suffix == ".bvh" else V.usd_roles(v)
    return B.identity_errors(B.read_source(source, FRAMES), B.read_usd(out), roles["hips"])


@pytest.mark.parametrize("name", CASES)
def test_a_clip_onto_its_own_skeleton_is_the_clip(variants, name, tmp_path):
    pos, _, bone = _identity(variants, name, tmp_path)
    assert pos <= 1.0, pos  # mm, every joint, the root placement included
    assert bone <= 0.5, bone  # degrees


def test_still_planting_removes_the_sources_creep_and_so_is_no_identity(variants, tmp_path):
    """``planting = "still"`` holds each planted foot still, where the walk's own feet creep: the clip comes back
    changed at the feet (a few mm over all joints), which is why ``auto`` keeps the source's path on its own legs."""
    v = variants["walk"]
    source, own = _files(v, tmp_path)
    clip, target = load(source).animation, load(own).skeleton
    src_ref, tgt_ref = references(clip, target, None)
    config = default_config(auto_map(src_ref.skeleton, tgt_ref.skeleton), clip.skeleton, target)
    assert config.retarget.planting == "auto"
    assert same_legs(make_retargeter(clip, target, config).rig)
    still = replace(config, retarget=replace(config.retarget, planting="still"))
    pos, _, _ = _identity(variants, "walk", tmp_path, still)
    assert pos > 2.0, pos


def test_other_legs_are_not_the_sources_own(variants):
    """Onto the character (other legs) ``auto`` holds planted feet still (tests/test_feet.py measures it)."""
    clip = variants["walk"].animation
    character = load(V.SAMPLE_DATA / "target_character.usda").skeleton
    assert not same_legs(make_retargeter(clip, character, None).rig)


def test_a_hips_rooted_clip_onto_its_own_skeleton_stands_where_it_stood(variants, tmp_path):
    """The walk written as BVH (its rest rooted at the hips, the ground only its file's convention y = 0, while its
    feet stand 2.5 cm higher) onto that skeleton written rest-only: the target's ground is the source's, found from
    the clip's contacts, not y = 0 (25 mm off before)."""
    v = variants["walk"]
    bvh = V.write_bvh(v, tmp_path / "walk.bvh")
    clip = load(bvh).animation
    own = V.write_usd(replace(v, name="walk_bvh", animation=clip), tmp_path / "walk_bvh.rest.usda", rest_only=True)
    rig = make_retargeter(clip, load(own).skeleton, None).rig
    assert rig.shared_ground and rig.ground == 0.0
    out = tmp_path / "out.usda"
    retarget_file(bvh, own, out, frames=(0, FRAMES))
    pos, _, bone = B.identity_errors(B.read_source(bvh, FRAMES), B.read_usd(out), v.roles["hips"])
    assert pos <= 1.0 and bone <= 0.5, (pos, bone)
