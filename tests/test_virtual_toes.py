"""A source without toe joints gives the output the original source gives (issue 14 point 6): its ankles get
virtual toes (:mod:`retarget.virtual_toes`) where the target has toes. Measured on the written USD read back with
usd-core, as the quality benchmark's ``orig mm/deg`` column does."""

from __future__ import annotations

import sys
import warnings

import numpy as np
import pytest
import variants as V
from click.testing import CliRunner

sys.path.insert(0, str(V.ROOT / "benchmarks"))
import bench_quality as B  # noqa: E402

from retarget.io import load  # noqa: E402
from retarget.pipeline import make_retargeter, retarget_file  # noqa: E402
from retarget.samples import sample_paths  # noqa: E402
from retarget.virtual_toes import virtual_toes, with_toes  # noqa: E402
from retarget_cli.main import cli  # noqa: E402

FRAMES = 300


@pytest.fixture(scope="module")
def bases() -> dict:
    return {b.name: b for b in V.load_sources(FRAMES)}


def _target(name: str):
    return sample_paths()[f"target_{name}"]


def _outputs(base: V.Variant, variant: V.Variant, target: str, folder) -> tuple[B.Motion, B.Motion]:
    """The original's and the variant's outputs on ``target``, read back from the written USD."""
    out = []
    for v in (base, variant):
        src = V.write_usd(v, folder / f"{v.name.replace('+', '_')}.usda")
        path = folder / f"{v.name.replace('+', '_')}.on_{target}.usda"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            retarget_file(src, _target(target), path, frames=(0, FRAMES))
        out.append(B.read_usd(path))
    return out[0], out[1]


def _difference(a: B.Motion, b: B.Motion) -> tuple[float, float]:
    joints = [(j, j) for j in range(len(a.names))]
    return B.output_difference(b, a, joints, B._bones(a, list(range(len(a.names)))))


@pytest.mark.parametrize(
    ("clip", "target", "mm", "deg"),
    # measured 0.27/0.07, 0.22/0.04, 0.12/0.02, 0.23/0.05 (the target's foot scaled back as the toe: 0.68/0.14,
    # 0.17/0.04, 1.10/0.16, 0.70/0.14; without virtual toes 2.3/0.37, 1.3/0.28, 3.0/0.64, 2.2/0.52); the rest is
    # the source's own foot length and pitch, which its file no longer holds (the same clips with their toes' bend
    # frozen to rest come out within 0.005 mm of the originals': the bend is not it)
    [("walk", "character", 0.5, 0.2), ("walk", "robot", 0.5, 0.2), ("cmu", "character", 0.5, 0.2),
     ("cmu", "robot", 0.5, 0.2)],
)  # fmt: skip
def test_a_source_without_toes_gives_the_originals_output(bases, clip, target, mm, deg, tmp_path):
    if clip not in bases:
        pytest.skip("the CMU clip is not beside the project")
    base = bases[clip]
    orig, toeless = _outputs(base, V.remove_parts(base, ("toe",), "no_toes"), target, tmp_path)
    got_mm, got_deg = _difference(orig, toeless)
    assert got_mm <= mm and got_deg <= deg, (got_mm, got_deg)


def test_a_lying_toeless_rest_with_other_names_too(bases, tmp_path):
    """The x-lying zero-rotation rest whose standing pose is in the motion, without toes, Mixamo names."""
    base = bases["walk"]
    v = V.rename(V.remove_parts(V.x_rest(base), ("toe",), "no_toes"), "mixamo")
    orig, toeless = _outputs(base, v, "character", tmp_path)
    got_mm, got_deg = _difference(orig, toeless)
    assert got_mm <= 0.5 and got_deg <= 0.2, (got_mm, got_deg)  # measured 0.27 / 0.07


def test_virtual_toes_are_mapped_as_toes_and_only_where_missing(bases):
    base = bases["walk"]
    character = load(_target("character")).skeleton
    toeless = V.remove_parts(base, ("toe",), "no_toes")
    found = make_retargeter(toeless.animation, character, None)
    assert len(found.virtual_toes) == 2
    names = {t.name for t in found.virtual_toes}
    effs = found.rig.effectors
    pairs = zip(effs.source_joints, effs.target_joints, strict=True)
    mapped = {found.rig.source.names[s]: character.names[t] for s, t in pairs}
    assert {mapped[n] for n in names} == {"ball_l", "ball_r"}
    # each lies ahead of and below its ankle in the source's standing reference, as the target's toe does
    clip = with_toes(toeless.animation, found.virtual_toes)
    pos = clip.skeleton.rest_positions()
    for t in found.virtual_toes:
        d = pos[clip.skeleton.names.index(t.name)] - pos[t.ankle]
        assert d[1] < 0 and d[2] > 0.05
    # the world motion of every other joint is unchanged
    a, b = toeless.animation.world_pose()[0], clip.world_pose()[0][:, : toeless.skeleton.num_joints]
    assert np.allclose(a, b)
    # a source with toes gets none; nor does a toeless target
    assert make_retargeter(base.animation, character, None).virtual_toes == ()
    assert virtual_toes(make_retargeter(toeless.animation, toeless.skeleton, None).rig) == ()


def _cli(*args, code: int = 0) -> str:
    result = CliRunner().invoke(cli, [str(a) for a in args])
    assert result.exit_code == code, result.output
    return result.output


@pytest.mark.parametrize("target", ["character", "robot"])
def test_map_then_run_with_its_config_keeps_the_virtual_toes(bases, target, tmp_path):
    """`retarget map` of a toeless source writes `[source] virtual_toes = true` and effectors on the virtual toes;
    `retarget run -c` with that config gives the plain `run`'s output (without the key the toes were lost:
    2.3 mm from it onto the character)."""
    from retarget.config import load_config

    src = V.write_usd(V.remove_parts(bases["walk"], ("toe",), "no_toes"), tmp_path / "toeless.usda")
    cfg, plain, mapped = tmp_path / "cfg.toml", tmp_path / "plain.usda", tmp_path / "mapped.usda"
    _cli("map", src, _target(target), "-o", cfg)
    config = load_config(cfg)
    assert config.source.virtual_toes
    assert {e.source for e in config.effectors} >= {"LeftFoot_toe", "RightFoot_toe"}
    _cli("run", src, _target(target), "-o", plain, "--frames", "0:60", "-q")
    _cli("run", src, _target(target), "-c", cfg, "-o", mapped, "--frames", "0:60", "-q")
    a, b = B.read_usd(plain), B.read_usd(mapped)
    assert a.names == b.names
    assert np.abs(a.world - b.world).max() < 1e-6
    # the key off: the effectors name joints the source does not have, refused in one line
    off = tmp_path / "off.toml"
    off.write_text(cfg.read_text().replace("virtual_toes = true", "virtual_toes = false"))
    out = _cli("run", src, _target(target), "-c", off, "-o", tmp_path / "off.usda", code=1)
    assert "Foot_toe" in out and len(out.strip().splitlines()) == 1, out


def test_map_then_run_onto_a_robot_model_without_virtual_toes(bases, g1_xml, tmp_path):
    """Onto an MJCF robot no virtual toes are made: `map` writes none, and `run -c` with its config gives the plain
    `run`'s joint trajectory."""
    from retarget.config import load_config

    src = V.write_usd(V.remove_parts(bases["walk"], ("toe",), "no_toes"), tmp_path / "toeless.usda")
    cfg = tmp_path / "g1.toml"
    _cli("map", src, g1_xml, "-o", cfg)
    assert not load_config(cfg).source.virtual_toes
    _cli("run", src, g1_xml, "-o", tmp_path / "plain.npz", "--frames", "0:30", "-q")
    _cli("run", src, g1_xml, "-c", cfg, "-o", tmp_path / "mapped.npz", "--frames", "0:30", "-q")
    a, b = np.load(tmp_path / "plain.npz"), np.load(tmp_path / "mapped.npz")
    assert set(a.files) == set(b.files)
    for key in a.files:
        if a[key].dtype.kind == "f":
            assert np.allclose(a[key], b[key], atol=1e-6), key


def test_virtual_toes_lie_where_a_human_foot_s_ball_does_on_every_variant(bases):
    """Each virtual toe lies :data:`~retarget.virtual_toes.FOOT_LENGTH` of the source's leg from its ankle and
    :data:`~retarget.virtual_toes.FOOT_DROP` of it below, in the source's standing reference; the same world motion
    in another rest, units, up axis, bone axes or names gets its toes at the same world places on every frame."""
    from retarget.goals import chain_length
    from retarget.virtual_toes import FOOT_DROP, FOOT_LENGTH

    character = load(_target("character")).skeleton
    plain = V.remove_parts(bases["walk"], ("toe",), "no_toes")
    places = []
    for v in (plain, V.z_up_cm(plain), V.rename(V.x_rest(plain), "mixamo"), V.bone_axes(plain, "x")):
        found = make_retargeter(v.animation, character, None)
        rig, toes = found.rig, found.virtual_toes
        assert len(toes) == 2, v.name
        ref = rig.source.rest_positions()  # the source's standing reference, Y-up world, metres
        for t in toes:
            side = "left" if rig.source_labels.roles["left_foot"] == t.ankle else "right"
            leg = chain_length(rig.source, t.ankle, rig.source_labels.roles[f"{side}_thigh"])
            d = ref[rig.source.names.index(t.name)] - ref[t.ankle]
            assert np.linalg.norm(d) == pytest.approx(FOOT_LENGTH * leg, rel=1e-6), v.name
            assert -d[1] == pytest.approx(FOOT_DROP * leg, rel=1e-6), v.name
        pos = with_toes(v.animation, toes).world_pose()[0]
        places.append(pos[:, [rig.source.names.index(t.name) for t in toes]])
    for other in places[1:]:
        assert np.abs(other - places[0]).max() < 1e-6
