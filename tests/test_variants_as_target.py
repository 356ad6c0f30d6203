"""Variants used as targets: the original clip retargeted onto a variant's skeleton (rest only,
no motion) moves every joint the variant shares with the original as it moves on the original skeleton, to 1 mm
mean joint position and 0.5 degrees mean bone direction (the benchmark's "as target" table,
``benchmarks/bench_quality.py``)."""

from __future__ import annotations

import numpy as np
import pytest
import variants as V

from retarget.pipeline import retarget

FRAMES = 90


@pytest.fixture(scope="module")
def variants_by_name() -> dict[str, V.Variant]:
    return V.all_by_name(FRAMES)


@pytest.fixture(scope="module")
def outputs() -> dict:
    """Output world positions ``(F, J, 3)`` of each (source, target skeleton) pair, computed once."""
    return {}


def _output(outputs: dict, src: V.Variant, tgt: V.Variant) -> np.ndarray:
    if (src.name, tgt.name) not in outputs:
        anim = retarget(src.animation, tgt.skeleton).animation
        outputs[src.name, tgt.name] = anim.world_transforms()[..., :3, 3]
    return outputs[src.name, tgt.name]


def as_target_difference(variants_by_name: dict, outputs: dict, name: str) -> tuple[float, float]:
    """Mean joint position (mm) and bone direction (deg) difference between the base clip onto the variant
    ``name`` and onto the base's own skeleton, over the joints the variant shares with the base."""
    base_name = name.split("+", 1)[0]
    if base_name not in variants_by_name:
        pytest.skip(f"{base_name} clip not available")
    base, v = variants_by_name[base_name], variants_by_name[name]
    a, b = _output(outputs, base, base), _output(outputs, base, v)
    cols = [i for i, o in enumerate(v.origin) if o]
    orig = [base.skeleton.index(v.origin[i]) for i in cols]
    pa, pb = a[:, orig], b[:, cols]
    mm = 1000 * float(np.linalg.norm(pa - pb, axis=-1).mean())
    # bones between shared joints (a joint's nearest shared ancestor), of non-zero length in the original
    where = {j: k for k, j in enumerate(orig)}
    bones = []
    for k, j in enumerate(orig):
        p = int(base.skeleton.parents[j])
        while p >= 0 and p not in where:
            p = int(base.skeleton.parents[p])
        if p >= 0 and np.linalg.norm(base.skeleton.rest_positions()[j] - base.skeleton.rest_positions()[p]) > 1e-4:
            bones.append((k, where[p]))
    kid, par = np.array(bones).T
    u, w = pa[:, kid] - pa[:, par], pb[:, kid] - pb[:, par]
    cos = np.sum(u * w, -1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(w, axis=-1))
    return mm, float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).mean())


RENAMED = ["leftright", "mixamo", "ue5", "opaque", "root+ue5", "x_rest+root+opaque", "root+ue5+z_up_cm"]
"""Pure renamings (with structure changes that were already exact): the fingers must pair as on the original
(they were paired by name: ``LeftFingerBase`` did not find ``LeftIndex1``, 1.36 mm and 3.2 degrees on CMU)."""


@pytest.mark.parametrize("name", [f"{b}+{s}" for b in ("cmu", "walk") for s in RENAMED])
def test_a_renamed_target_receives_the_clip_as_the_original(variants_by_name, outputs, name):
    mm, deg = as_target_difference(variants_by_name, outputs, name)
    assert mm < 1.0 and deg < 0.5, (name, mm, deg)


@pytest.mark.parametrize("name", ["cmu+segments+rigify", "walk+segments+rigify"])
def test_a_target_with_segment_bones_receives_the_clip_as_the_original(variants_by_name, outputs, name):
    """Rigify's ``.001`` segments split each long bone: the preset holds them, the clavicles stay sure of their
    role, and the legs still get their exact two-bone reach through them (7.9 mm / 1.4 degrees before on CMU)."""
    mm, deg = as_target_difference(variants_by_name, outputs, name)
    assert mm < 1.0 and deg < 0.5, (name, mm, deg)


def test_segment_bones_are_held_and_the_trunk_is_not_a_segment(variants_by_name):
    from retarget.constraints.hinge import Hinge
    from retarget.constraints.presets import humanoid_preset
    from retarget.humanoid import label_skeleton

    v = variants_by_name["walk+segments+rigify"]
    labels = label_skeleton(v.skeleton)
    segs = {v.skeleton.names[j] for chain in labels.segments.values() for j in chain}
    assert segs == {n for n, (part, _, _) in zip(v.skeleton.names, v.labels, strict=True) if part.endswith("_seg")}
    assert not labels.unsure
    preset = humanoid_preset(v.skeleton, labels)
    for chain in labels.segments.values():
        for j in chain:
            assert isinstance(preset[j], Hinge) and preset[j].max_deg - preset[j].min_deg < 0.1


@pytest.mark.parametrize(("name", "limit_mm"), [("cmu+no_toes", 2.5), ("walk+no_toes", 1.5),
                                                ("cmu+x_rest+no_toes+mixamo", 2.5)])  # fmt: skip
def test_a_target_without_toes_stands_its_ankles_as_the_original(variants_by_name, outputs, name, limit_mm):
    """A toeless target does not say how high its ankles stand: they stand as high as the source's (scaled), and
    the source's ground comes from its ankles whether or not the target has toes to map its toes onto (31 mm
    before on CMU, the whole body sunk by the ankles' height). What is left is the toe effectors' missing pull
    on the legs (about 1.8 mm on CMU, 1.1 mm on the walk)."""
    mm, deg = as_target_difference(variants_by_name, outputs, name)
    assert mm < limit_mm and deg < 0.5, (name, mm, deg)


@pytest.mark.parametrize("name", ["cmu+arms_down", "cmu+arms_down_zero", "walk+arms_down",
                                  "cmu+segments+arms_down+axes_neg_y+rigify+z_up_cm"])  # fmt: skip
def test_an_arms_down_target_receives_the_clip_as_the_original(variants_by_name, outputs, name):
    """The fingers turn from the aligned reference (mapped bones pointing like the source's), not from the
    arms-down rest (40 mm off), and the facing is measured without the arms (a 0.1 degree turn of the whole clip):
    3.85 mm / 6.0 degrees before on CMU."""
    mm, deg = as_target_difference(variants_by_name, outputs, name)
    assert mm < 1.0 and deg < 0.5, (name, mm, deg)


@pytest.mark.parametrize("name", ["cmu+no_toes", "walk+no_toes"])
def test_a_target_without_toes_is_the_original_without_its_toe_effectors(variants_by_name, name):
    """What a toeless target lacks is only the toe effectors' pull on the legs: the original skeleton driven
    without them gives the toeless target's output, to 0.2 mm (ground, sole and heading all agree)."""
    from dataclasses import replace

    from retarget.automap import auto_map, default_config
    from retarget.pipeline import references

    base_name = name.split("+", 1)[0]
    if base_name not in variants_by_name:
        pytest.skip(f"{base_name} clip not available")
    base, v = variants_by_name[base_name], variants_by_name[name]
    s, t = references(base.animation, base.skeleton, None)
    config = default_config(auto_map(s.skeleton, t.skeleton), base.skeleton, base.skeleton)
    config = replace(config, effectors=tuple(e for e in config.effectors if "toe" not in e.label))
    a = retarget(base.animation, base.skeleton, config).animation.world_transforms()[..., :3, 3]
    b = retarget(base.animation, v.skeleton).animation.world_transforms()[..., :3, 3]
    cols = [i for i, o in enumerate(v.origin) if o]
    orig = [base.skeleton.index(v.origin[i]) for i in cols]
    assert 1000 * np.linalg.norm(b[:, cols] - a[:, orig], axis=-1).mean() < 0.2


def test_map_names_the_held_segments(tmp_path, variants_by_name):
    from click.testing import CliRunner

    from retarget_cli.main import cli

    v = variants_by_name["walk+segments+rigify"]
    target = V.write_usd(v, tmp_path / "rigify.usda", rest_only=True)
    out = tmp_path / "map.toml"
    result = CliRunner().invoke(cli, ["map", str(V.SAMPLE_DATA / "source_walk.usda"), str(target), "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert "DEF_thigh_L_001 left_thigh segment hinge" in " ".join(result.output.split())  # the list wraps
