"""The evaluator's variants (``tests/variants.py``, :func:`variants.make_more_variants`): kinds real files have that
the first catalogue lacked (A-pose, palms forward, bent knees and elbows, twist bones in and beside the limbs,
Biped and Daz names, 1 and 5 spine joints, three necks, a head end, fifteen fingers, a skeleton facing +x or -z,
names whose sides lie, other joint orders, BVH with other rotation orders, position channels and millimetres),
and skeletons that are not humanoids.

Each is checked as the benchmark (``benchmarks/bench_quality.py``) checks it: the generator is exact, the
labeller and the map put every role on the joint the construction says (never a limb on another limb), the
variant as a source gives the original's output, and as a target (rest only) it receives the clip as the
original skeleton does, to 1 mm and 0.5 degrees."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import variants as V
from click.testing import CliRunner
from test_real_skeletons import _limb

from retarget.automap import auto_map
from retarget.humanoid import label_skeleton, reference_pose
from retarget.io.bvh import read_bvh_units
from retarget.pipeline import references, retarget
from retarget.rotations import quat_from_axis_angle, quat_rotate
from retarget_cli.main import cli

FRAMES = 60

KINDS = ["a_pose", "fingers15+palms_forward", "bent_limbs", "chain_twists+daz", "leaf_twists+ue5",
         "root+leaf_twists+biped", "root+legs_from_spine+biped", "arms_from_neck+biped", "spine1", "spine5", "necks3",
         "head_end", "fingers15", "facing_x", "facing_neg_z",
         "leftright_mirror_names", "order_bfs", "order_reversed", "bvh_xyz_positions", "bvh_zxy_mm",
         "a_pose+bent_limbs+facing_x+daz_mirror_names", "spine5+chain_twists+head_end+fingers15"]  # fmt: skip
"""Every kind of :func:`variants.make_more_variants`, as the suffix of its name."""


@pytest.fixture(scope="module")
def more() -> dict[str, V.Variant]:
    return V.all_by_name(FRAMES, V.make_more_variants)


def _variant(more: dict, name: str) -> V.Variant:
    if name not in more:
        pytest.skip(f"{name} not made (no {name.split('+', 1)[0]} clip, or a kind it cannot have)")
    return more[name]


def _unturned(points: np.ndarray, deg: float) -> np.ndarray:
    """``points`` (..., 3) turned back by ``deg`` degrees about +y."""
    return quat_rotate(quat_from_axis_angle(np.array([0, 1.0, 0]), np.radians(-deg)), points) if deg else points


def test_the_catalogue_has_every_kind(more):
    """Every variant is one of :data:`KINDS`, and each base has every kind (CMU's spine starts at its hips and its
    neck at its chest, so only it has Biped's legs hung from the spine and arms from the neck)."""
    for base in ("walk", "cmu"):
        if base not in more:
            continue
        made = {n.split("+", 1)[1] for n in more if n.startswith(base + "+")}
        expect = set(KINDS) - ({"root+legs_from_spine+biped", "arms_from_neck+biped"} if base == "walk" else set())
        assert made == expect, (base, made ^ expect)


def test_every_more_variant_keeps_the_world_motion(more):
    """Exact variants move every original joint as the original does (to 1e-9 m; a skeleton facing elsewhere
    once turned back); lossy ones (merged spine joints) near it."""
    for name, v in more.items():
        base = more[name.split("+", 1)[0]]
        if v is base:
            continue
        ref = base.animation.world_positions()
        pos = _unturned(v.animation.world_positions(), v.turn_deg)
        cols = [(i, base.skeleton.names.index(o)) for i, o in enumerate(v.origin) if o]
        err = max(float(np.abs(pos[:, i] - ref[:, k]).max()) for i, k in cols)
        assert err < (1e-9 if v.exact else 0.1), (name, err)
        for role, joint in v.roles.items():
            if role != "root":
                assert v.origin[v.skeleton.names.index(joint)] == base.roles[role], (name, role)


def _rest(v: V.Variant, role: str) -> np.ndarray:
    return v.skeleton.rest_positions()[v.skeleton.index(v.roles[role])]


def test_each_kind_changed_what_it_says(more, tmp_path):
    w = more["walk"]
    arm = _rest(more["walk+a_pose"], "left_forearm") - _rest(more["walk+a_pose"], "left_upper_arm")
    assert np.degrees(np.arcsin(-arm[1] / np.linalg.norm(arm))) == pytest.approx(45.0, abs=0.5)
    pf = more["walk+fingers15+palms_forward"]
    s = pf.skeleton
    thumb = s.rest_positions()[s.index("LeftHandThumb3")] - _rest(pf, "left_hand")
    thumb[0] = 0.0  # across the arm (which lies along x)
    assert thumb[1] > 0.99 * np.linalg.norm(thumb)  # the thumb up: palms forward
    bent = more["walk+bent_limbs"]
    thigh, shin = (
        _rest(bent, "left_shin") - _rest(bent, "left_thigh"),
        _rest(bent, "left_foot") - _rest(bent, "left_shin"),
    )
    knee = np.degrees(np.arccos(np.dot(thigh, shin) / np.linalg.norm(thigh) / np.linalg.norm(shin)))
    assert knee == pytest.approx(25.0, abs=0.5)
    foot = [_rest(x, "left_toe") - _rest(x, "left_foot") for x in (w, bent)]
    assert np.allclose(foot[0], foot[1], atol=1e-9)  # the feet flat as they stood
    daz = more["walk+chain_twists+daz"].skeleton
    assert daz.names[daz.parents[daz.index("lForearmBend")]] == "lShldrTwist"
    assert daz.names[daz.parents[daz.index("lShldrTwist")]] == "lShldrBend"
    twist = more["walk+chain_twists+daz"].animation.rotations[:, daz.index("lShldrTwist")]
    assert np.abs(twist[:, :3]).max() > 0.1  # the twist bone carries the upper arm's twist
    ue = more["walk+leaf_twists+ue5"].skeleton
    assert not ue.children[ue.index("upperarm_twist_01_l")] and ue.names[ue.parents[ue.index("lowerarm_l")]] == (
        "upperarm_l")  # fmt: skip
    biped = more["walk+root+leaf_twists+biped"].skeleton
    assert {"Bip01", "Bip01 Pelvis", "Bip01 Spine1", "Bip01 L UpperArm", "Bip01 L Forearm", "Bip01 R Calf",
            "Bip01 L UpperArmTwist", "Bip01 L ForeArmRoll", "Bip01 R ThighTwist"} <= set(biped.names)  # fmt: skip
    counts = {n: sum(1 for p, _, _ in more[f"walk+{n}"].labels if p == part)
              for n, part in (("spine1", "spine"), ("spine5", "spine"), ("necks3", "neck"))}  # fmt: skip
    assert counts == {"spine1": 1, "spine5": 5, "necks3": 3}
    assert "HeadTop_End" in more["walk+head_end"].skeleton.names
    fingers = more["walk+fingers15"].labels
    assert sum(1 for p, s, _ in fingers if p in ("finger", "thumb") and s == "left") == 15
    for name, direction in (("walk+facing_x", [1.0, 0, 0]), ("walk+facing_neg_z", [0, 0, -1.0])):
        toe = _rest(more[name], "left_toe") - _rest(more[name], "left_foot")
        assert np.dot(toe / np.linalg.norm(toe), direction) > 0.9, name
    lying = more["walk+leftright_mirror_names"]
    assert lying.roles["left_upper_arm"] == "RightUpperArm" and _rest(lying, "left_upper_arm")[0] > 0.1
    for how in ("bfs", "reversed"):
        s = more[f"walk+order_{how}"].skeleton
        assert s.names != w.skeleton.names and all(p < j for j, p in enumerate(s.parents))
    # BVH: the rotation order and the channels are written as asked, and read back to the same motion
    cases = (("bvh_xyz_positions", "CHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation", 0.01),
             ("bvh_zxy_mm", "Zrotation Xrotation Yrotation", 0.001))  # fmt: skip
    for kind, channels, unit in cases:
        for base in ("walk", "cmu"):
            if base not in more:
                continue
            v = more[f"{base}+{kind}"]
            path = V.write_bvh(v, tmp_path / f"{base}.bvh", **v.bvh)
            text = path.read_text()
            assert text.count(channels) >= (v.skeleton.num_joints if "positions" in kind else 1)
            anim, mpu = read_bvh_units(path)  # the unit guessed from the skeleton's height
            assert mpu == pytest.approx(unit)
            order = [v.skeleton.names.index(n) for n in anim.skeleton.names]  # BVH lists joints depth first
            assert np.abs(anim.world_positions() - v.animation.world_positions()[:, order]).max() < 1e-4


def test_every_more_variant_is_labelled_right(more):
    """The labeller finds every role where the construction put it (a lying name, a twist bone inside the arm,
    Biped's Bip01, a joint order with the legs last change nothing), never a limb on another limb."""
    for name, v in more.items():
        ref = reference_pose(v.skeleton, v.animation)
        labels = label_skeleton(ref.skeleton)
        names = v.skeleton.names
        got = {r: names[j] for r, j in labels.roles.items()}
        assert labels.humanoid, name
        for role, joint in v.roles.items():
            if role in ("chest", "neck"):
                continue
            if role == "root":
                assert labels.ground_root is not None and names[labels.ground_root] == joint, name
                continue
            assert got.get(role) == joint, (name, role, got.get(role), joint)
        for role, j in labels.roles.items():
            assert V.limb_of(v.labels[j]) == _limb(role), (name, role, names[j])
        # the chest tops the spine (Biped's arms hang from its neck: the chest is still the spine's top)
        assert labels.spine and names[labels.spine[-1]] == v.roles["chest"], (name, [names[j] for j in labels.spine])


def _map_problems(source: V.Variant, target: V.Variant) -> list[str]:
    """What is wrong with the product's map of ``source`` onto ``target`` by the two ground truths."""
    s, t = references(source.animation, target.skeleton, None)
    mapping = auto_map(s.skeleton, t.skeleton)
    s_lab = dict(zip(source.skeleton.names, source.labels, strict=True))
    t_lab = dict(zip(target.skeleton.names, target.labels, strict=True))
    bad = []
    for m in mapping.matches:
        ls, lt = s_lab[m.source.rsplit("/", 1)[-1]], t_lab[m.target.rsplit("/", 1)[-1]]
        if V.limb_of(ls) != V.limb_of(lt) or (ls[0] in V.LIMB_PARTS and ls[0] != lt[0]):
            bad.append(f"{m.source} ({ls}) -> {m.target} ({lt})")
    for role in ("hips", "head", "left_hand", "right_hand", "left_foot", "right_foot"):
        if m := mapping.get(role):
            if (m.source.rsplit("/", 1)[-1], m.target.rsplit("/", 1)[-1]) != (source.roles[role], target.roles[role]):
                bad.append(f"{role}: {m.source} -> {m.target}")
        else:
            bad.append(f"{role} unmapped")
    return bad


@pytest.mark.parametrize("kind", KINDS)
def test_the_map_puts_every_limb_on_its_limb(more, kind):
    """Each variant onto the original skeleton and the original onto the variant: every matched source joint and
    its target joint are the same limb and the same part, and the hands, feet, hips and head are matched."""
    for base in ("walk", "cmu"):
        if base not in more:
            continue
        if f"{base}+{kind}" not in more:
            continue
        v, b = more[f"{base}+{kind}"], more[base]
        assert _map_problems(v, b) == [], (v.name, "as source")
        assert _map_problems(b, v) == [], (v.name, "as target")


def _output(cache: dict, source: V.Variant, target_name: str, target) -> np.ndarray:
    """World joint positions ``(F, J, 3)`` of ``source`` retargeted onto the skeleton ``target`` (default config),
    computed once per pair."""
    key = (source.name, target_name)
    if key not in cache:
        cache[key] = retarget(source.animation, target).animation.world_transforms()[..., :3, 3]
    return cache[key]


@pytest.fixture(scope="module")
def outputs() -> dict:
    return {}


def _difference(a: np.ndarray, b: np.ndarray, parents: np.ndarray) -> tuple[float, float]:
    """Mean joint position (mm) and bone direction (deg) difference of two motions of one skeleton."""
    mm = 1000 * float(np.linalg.norm(a - b, axis=-1).mean())
    kids = np.flatnonzero(parents >= 0)
    u, w = a[:, kids] - a[:, parents[kids]], b[:, kids] - b[:, parents[kids]]
    ok = np.linalg.norm(u, axis=-1).min(axis=0) > 1e-4
    u, w = u[:, ok], w[:, ok]
    cos = np.sum(u * w, -1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(w, axis=-1))
    return mm, float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).mean())


SOURCE_KNOWN: dict[str, str] = {}
"""Variants as a source whose output still differs from the original's, with the reason (strict xfails)."""
TARGET_KNOWN: dict[str, str] = {}
"""Variants as a target that do not yet receive the clip as the original does, with the reason (strict xfails)."""


def _cases(known: dict[str, str]) -> list:
    """``(base, kind)`` for every exact kind (``spine1`` merges joints: it loses information), a known failure
    marked a strict xfail with its reason."""
    out = []
    for base in ("walk", "cmu"):
        for kind in (k for k in KINDS if k != "spine1"):
            why = known.get(f"{base}+{kind}")
            marks = [pytest.mark.xfail(strict=True, reason=why)] if why else []
            out.append(pytest.param(base, kind, marks=marks, id=f"{base}+{kind}"))
    return out


@pytest.mark.parametrize(("base", "kind"), _cases(SOURCE_KNOWN))
def test_a_more_variant_as_source_gives_the_original_output(more, outputs, base, kind):
    """The same motion from another kind of file gives the original's output on the sample character, to 1 mm and
    0.5 degrees (the lossy fifteen-finger CMU included: its own fingers lay at the wrist)."""
    from retarget.samples import target_character

    name = f"{base}+{kind}"
    v = _variant(more, name)
    character = target_character()[0]
    a, b = _output(outputs, more[base], "character", character), _output(outputs, v, "character", character)
    mm, deg = _difference(a, b, character.parents)
    assert mm < 1.0 and deg < 0.5, (name, mm, deg)


@pytest.mark.parametrize(("base", "kind"), _cases(TARGET_KNOWN))
def test_a_more_variant_as_target_receives_the_clip_as_the_original(more, outputs, base, kind):
    """The original clip onto the variant's skeleton (rest only) moves every joint it shares with the original as
    on the original skeleton (a target facing +x receives it turned so), to 1 mm and 0.5 degrees."""
    name = f"{base}+{kind}"
    v = _variant(more, name)
    b_ = more[base]
    a, b = _output(outputs, b_, base, b_.skeleton), _output(outputs, b_, name, v.skeleton)
    cols = [i for i, o in enumerate(v.origin) if o]
    orig = [b_.skeleton.index(v.origin[i]) for i in cols]
    parents = np.array([orig.index(p) if p in orig else -1 for p in b_.skeleton.parents[orig]])
    mm, deg = _difference(a[:, orig], _unturned(b[:, cols], v.turn_deg), parents)
    assert mm < 1.0 and deg < 0.5, (name, mm, deg)


@pytest.mark.parametrize("name", ["quadruped", "snake", "cylinder"])
def test_a_non_humanoid_target_is_refused_in_one_line(tmp_path, name):
    from retarget.io.usd import write_asset

    skel = V.non_humanoids()[name]
    target = write_asset(tmp_path / f"{name}.usda", replace(skel, prim_path="/Root/Skeleton"), None)
    source = str(V.SAMPLE_DATA / "source_walk.usda")
    runner = CliRunner()
    for args in (["map", source, str(target), "-o", str(tmp_path / "m.toml")],
                 ["run", source, str(target), "-o", str(tmp_path / "o.usda"), "--frames", "0:5"]):  # fmt: skip
        res = runner.invoke(cli, args)
        assert res.exit_code == 1, (name, args[0], res.output)
        lines = [x for x in res.output.splitlines() if x.strip()]
        assert len(lines) == 1 and "not a humanoid" in lines[0] and f"{name}.usda" in lines[0], res.output
        assert "Traceback" not in res.output
    assert not (tmp_path / "o.usda").exists()


def test_a_quadruped_is_not_a_humanoid_but_a_sitting_rest_is():
    """A quadruped's two leg pairs are found, but its legs hang across its spine: not a humanoid. A humanoid whose
    rest sits with the legs forward still has legs (its reference pose then comes from its motion)."""
    q = label_skeleton(V.non_humanoids()["quadruped"])
    assert q.has_legs and not q.humanoid
    walk = label_skeleton(V.load_sources(5)[0].skeleton)
    assert walk.has_legs and walk.humanoid
