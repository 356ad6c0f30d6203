"""Motion quality as a user would look at it: every source onto every target, from the files.

    python benchmarks/bench_quality.py [--frames 300] [--pairs PATTERN] [--keep DIR] [--planting MODE]

Sources: the sample walk, the CMU clip (``../shared/data/cmu_01_01.bvh``, when present) and every variant of both
made by ``tests/variants.py`` (the same world motion re-expressed: other names, rests, root bones, axes, units).
Each variant is written to a file (USD; BVH when its names hold characters USD joint names cannot, so the
product sees ``mixamorig:``/``DEF-``/``.L`` as a BVH user would), retargeted with the default config exactly as
``retarget run SOURCE TARGET -o OUT.usda`` does, and the written USD is READ BACK with usd-core
(``UsdSkel.SkeletonQuery.ComputeJointWorldTransforms``); every figure comes from the files, computed the same way
for every pair, with joints found by the variant generator's own ground-truth role tables (never the product's
automap). Figures (leg = rest thigh->knee + knee->ankle of each skeleton, mean of both sides):

* bone: angle between source and output world directions of upper arm, forearm, thigh, shin (both sides),
  hips->chest and neck->head, degrees, mean and p95 (the output turned about the vertical by the one constant
  heading that best lines up the two hips, shown as ``head°``);
* hands, head, feet: ``|(p - p_hips)/leg|`` source vs output, mean, % of a leg; ``copy``: the same for a rest-aware
  rotation copy the benchmark makes itself (each target bone turned by its source joint's world rotation delta
  from the source's reference pose, the target's own bone lengths, no IK);
* build: how far issue 15's own rules put the feet from where ``feet`` wants them, by the two builds alone
  (:func:`build_floor`): with the hips' height above the feet scaled by the ratio of the standing heights and a
  foot in contact at its standing height, its hips-relative position differs from the source's by this much
  whatever the legs do, % of a leg (0.7-1.4 between the human rigs, 9-11 onto the sample robot);
* fmid: the feet the same way from the midpoint of the two hip (thigh) joints instead of the hips joint: what the
  legs hang from. The hips joint sits at a different place over the hip joints on different skeletons (the sample
  robot's pelvis origin 18% of a leg above them, the walk's Hips 8%, CMU's 12% and 6% behind), so ``feet%`` also
  holds that difference of build, which only legs posed otherwise than the source's remove (the hips lowered
  over the feet, :func:`retarget.goals.hips_over_feet`); ``fmid%`` shows what that costs under the hip joints;
* reach/mid: the best an exact two-bone leg (the target's thigh and shin) could do, % of a leg, with the output's
  hip joints where they are, aiming at the source's foot from the hips joint / from the hip joints' midpoint,
  scaled onto the target's leg: how far that goal lies beyond the leg's reach (near 0: the legs can reach);
* slide: output foot (ankle) horizontal speed on source contact frames, leg/s, beside the source's (source contact:
  foot within 3% leg of its clip minimum height and moving < 0.25 leg/s horizontally);
* toe piv / heel piv: the pivots, output/source, leg/s (:func:`pivots`): the toe joint's horizontal speed where the
  source's toe is in contact and its ankle is not (a heel lift pivots on the toe), the heel point's (the ankle's
  point on the ground in the foot's rest frame) where its ankle is and its toe is not (a toe lift pivots on the
  heel); targets: no more than the source's and 0.01 leg/s;
* float: mean output ankle height above its standing rest height on those frames, % leg; pen: how far the lowest
  output ankle goes below its standing height, % leg (targets whose rest stands on y = 0);
* jit: mean |second difference| of hips, hands, feet and head / dt^2 / leg, output over source;
* map: each product effector's source joint and target joint must be the same limb and the same part (a hand on a
  hand, never a limb on another limb nor an upper arm on a ``.001`` segment), and hips, head, each arm and each leg
  must be driven: otherwise ``MAP WRONG``.

A row that breaks a quality target (bone mean <= 5 deg, hands and head no farther than the copy with 0.1% leg of
slack, feet from the hips joint ``feet`` <= 3% leg (issue 15's figure), the map right) is marked ``!`` with the
reasons (B bone, H hands, D head, F feet, M map, E error, O: a variant's output differs from the original clip's
by more than 1 mm or 0.5 deg). Issue 15 asks for the feet "on every pair where the legs can reach": where the
builds alone put them more than 3% off (``build`` > 3) and they are no farther than the rotation copy's (the
baseline hands and head are held to), the row shows ``f`` instead of ``F``, printed and counted apart, not a
failure: meeting 3% there means bending the target's knees under a lowered pelvis, against the issue's pelvis
rule and the bone figure (the hips lowered fully over the walk's feet: 3.7% and 5.5 deg onto the sample robot).

Then the identity check: each clip onto its own skeleton (the same variant written rest-only to
USD) with the default config: mean joint position error (mm) and mean bone direction error (deg) over all joints
and frames, from the files, no heading alignment; ``!`` above 1 mm or 0.5 deg.

Exits 0 always (a measuring tool); an exception in a pair is printed in its row.
"""

from __future__ import annotations

import argparse
import fnmatch
import os
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

import numpy as np  # noqa: E402
import variants as V  # noqa: E402

BONES = [
    (f"{s}_{a}", f"{s}_{b}")
    for s in ("left", "right")
    for a, b in (("upper_arm", "forearm"), ("forearm", "hand"), ("thigh", "shin"), ("shin", "foot"))
]
BONES += [("hips", "chest"), ("neck", "head")]  # fmt: skip
ENDS = {"hands": ("left_hand", "right_hand"), "head": ("head",), "feet": ("left_foot", "right_foot")}
REQUIRED = ("hips", "head") + tuple(f"{s}_{p}" for s in ("left", "right")
                                    for p in ("upper_arm", "forearm", "hand", "thigh", "shin", "foot"))  # fmt: skip
CONTACT_HEIGHT, CONTACT_SPEED = 0.03, 0.25
"""Source contact: within this fraction of a leg of the foot's clip minimum, moving slower (leg/s)."""
COPY_SLACK = 0.1
"""% of a leg: hands or head farther than the rotation copy's by more than this break the target."""


# --- reading files back -----------------------------------------------------------------------------------------


@dataclass
class Motion:
    """A skeleton's world motion read from a file: names, parents, ``world`` ``(F, J, 4, 4)`` and ``rest``
    ``(J, 4, 4)`` column-vector transforms in the Y-up world, metres; ``fps`` frames per second."""

    names: tuple[str, ...]
    parents: np.ndarray
    world: np.ndarray
    rest: np.ndarray
    fps: float

    @property
    def positions(self) -> np.ndarray:
        return self.world[..., :3, 3]

    def index(self, name: str) -> int:
        return self.names.index(name)


def _to_world(rows, mpu: float, up: np.ndarray) -> np.ndarray:
    m = np.swapaxes(np.array(rows, dtype=np.float64).reshape(-1, 4, 4), -1, -2)
    m[..., :3, 3] *= mpu
    return up @ m


def read_usd(path: Path) -> Motion:
    """World joint transforms of the file's (only) skeleton at every time sample, by usd-core's SkeletonQuery."""
    from pxr import Usd, UsdGeom, UsdSkel

    from retarget.skeleton import up_axis_matrix

    stage = Usd.Stage.Open(str(path))
    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    up = up_axis_matrix(str(UsdGeom.GetStageUpAxis(stage)))
    prim = next(p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton))
    query = UsdSkel.Cache().GetSkelQuery(UsdSkel.Skeleton(prim))
    topo = query.GetTopology()
    parents = np.array([topo.GetParent(i) for i in range(topo.GetNumJoints())])
    names = tuple(str(j).rsplit("/", 1)[-1] for j in query.GetJointOrder())
    anim = query.GetAnimQuery()
    times = list(anim.GetJointTransformTimeSamples()) if anim else []
    xfc = UsdGeom.XformCache()
    rest = _to_world(query.ComputeJointWorldTransforms(xfc, True), mpu, up)
    frames = []
    for t in times:
        xfc.SetTime(Usd.TimeCode(t))
        frames.append(_to_world(query.ComputeJointWorldTransforms(xfc, False), mpu, up))
    world = np.stack(frames) if frames else rest[None]
    return Motion(names, parents, world, rest, float(stage.GetTimeCodesPerSecond()))


def read_source(path: Path, frames: int) -> Motion:
    """A source file's motion: USD through usd-core, BVH through the project's reader (usd-core reads no BVH)."""
    if path.suffix.lower() == ".bvh":
        from retarget.io.bvh import read_bvh

        a = read_bvh(path, max_frames=frames)
        rest = a.skeleton.rest_transforms()
        return Motion(a.skeleton.names, a.skeleton.parents, a.world_transforms(), rest, a.fps)
    m = read_usd(path)
    return Motion(m.names, m.parents, m.world[:frames], m.rest, m.fps)


# --- figures ----------------------------------------------------------------------------------------------------


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.sum(_unit(a) * _unit(b), axis=-1), -1.0, 1.0)))


def leg_length(m: Motion, roles: dict[str, str]) -> float:
    """Rest thigh->knee + knee->ankle, mean of both sides, metres."""
    p = m.rest[:, :3, 3]
    legs = [np.linalg.norm(p[m.index(roles[f"{s}_shin"])] - p[m.index(roles[f"{s}_thigh"])])
            + np.linalg.norm(p[m.index(roles[f"{s}_foot"])] - p[m.index(roles[f"{s}_shin"])])
            for s in ("left", "right")]  # fmt: skip
    return float(np.mean(legs))


def _yaw(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def heading_offset(src: np.ndarray, out: np.ndarray) -> float:
    """Degrees about +y that best turn the source's left-hip direction onto the output's (circular mean)."""
    a = np.arctan2(-src[:, 2], src[:, 0])
    b = np.arctan2(-out[:, 2], out[:, 0])
    d = b - a
    return float(np.degrees(np.arctan2(np.sin(d).mean(), np.cos(d).mean())))


def stands(m: Motion, roles: dict[str, str], pose: np.ndarray) -> bool:
    """Whether a pose (``(J, 3)`` positions) stands: spine up, feet below the hips."""
    p = pose
    spine = _unit(p[m.index(roles["head"])] - p[m.index(roles["hips"])])
    feet = [p[m.index(roles[f"{s}_foot"])][1] < p[m.index(roles["hips"])][1] for s in ("left", "right")]
    return bool(spine[1] > 0.8 and all(feet))


def rotation_copy(src: Motion, s_roles: dict[str, str], tgt_rest: Motion, t_roles: dict[str, str]) -> dict:
    """A rest-aware rotation copy: ``{role: (F, 3)}`` positions relative to the hips, in target leg lengths.

    Each role bone ``a -> b`` of the target is laid along ``D_a(t) v_ab``: ``v_ab`` the source's bone from ``a`` to
    ``b`` in its reference pose (its rest when that stands, else its first frame), ``D_a(t)`` the source joint
    ``a``'s world rotation from that reference to frame ``t``; its length is the target's rest length. Where the
    source has no such bone (CMU's clavicles and neck start where its chest joint is), or where the target's bone
    is one rigid piece that the source bends in the middle (a target without clavicles: its chest-to-shoulder
    offset, where the source has a clavicle joint between), the target's own rest bone, turned to the source's
    facing, takes ``v_ab``'s place: the copy is a pose the target can take. (Laid along the source's
    chest-to-shoulder direction instead, the sample robot's shoulders sat lower and farther in than its body
    allows: hands 11.6% of a leg from the walk's, against 12.8% for a copy the robot can take.)"""
    sp = src.positions
    ref_world = src.rest if stands(src, s_roles, src.rest[:, :3, 3]) else src.world[0]
    ref_p = ref_world[:, :3, 3]
    tp = tgt_rest.rest[:, :3, 3]
    clav = all(f"{s}_clavicle" in r for s in ("left", "right") for r in (s_roles, t_roles))
    edges = [("hips", "chest"), ("chest", "neck"), ("neck", "head")]
    for s in ("left", "right"):
        arm = [("chest", f"{s}_clavicle"), (f"{s}_clavicle", f"{s}_upper_arm")] if clav else [
            ("chest", f"{s}_upper_arm")]  # fmt: skip
        edges += arm + [(f"{s}_upper_arm", f"{s}_forearm"), (f"{s}_forearm", f"{s}_hand"), ("hips", f"{s}_thigh"),
                        (f"{s}_thigh", f"{s}_shin"), (f"{s}_shin", f"{s}_foot")]  # fmt: skip
    leg = leg_length(tgt_rest, t_roles)

    def left(p, roles, index):
        return (p[index(roles["left_thigh"])] - p[index(roles["right_thigh"])])[None]

    facing = _yaw(heading_offset(left(tp, t_roles, tgt_rest.index), left(ref_p, s_roles, src.index)))
    out = {"hips": np.zeros((len(sp), 3))}
    for a, b in edges:
        ja, jb = src.index(s_roles[a]), src.index(s_roles[b])
        delta = src.world[:, ja, :3, :3] @ ref_world[ja, :3, :3].T  # (F, 3, 3)
        t_bone = tp[tgt_rest.index(t_roles[b])] - tp[tgt_rest.index(t_roles[a])]
        s_bone = ref_p[jb] - ref_p[ja]
        rigid = not clav and b.endswith("upper_arm") and any(f"{s}_clavicle" in s_roles for s in ("left", "right"))
        if rigid or np.linalg.norm(s_bone) < 1e-4 * leg:
            s_bone = facing @ t_bone
        v = delta @ s_bone
        length = np.linalg.norm(t_bone)
        out[b] = out[a] + _unit(v) * length / leg
    return out


def map_problems(effectors: list[dict], s_labels: dict, t_labels: dict, s_roles: dict, t_roles: dict) -> list[str]:
    """What is wrong with the product's map: effectors joining different limbs or parts, required roles undriven."""
    bad = []
    pairs = [(e["source"].rsplit("/", 1)[-1], e["target"].rsplit("/", 1)[-1]) for e in effectors]  # paths or names
    # effectors name joints by path, and a path holds each name as USD writes it (``mixamorig:Hips`` ->
    # ``mixamorig_Hips``): look the labels up under both
    s_any = {**{V.usd_name(k): v for k, v in s_labels.items()}, **s_labels}
    t_any = {**{V.usd_name(k): v for k, v in t_labels.items()}, **t_labels}
    for s, t in pairs:
        ls, lt = s_any.get(s), t_any.get(t)
        if ls is None and s.endswith("_toe") and (s_any.get(s[:-4]) or ("",))[0] == "foot":
            ls = ("toe", *s_any[s[:-4]][1:])  # a virtual toe the product adds below an ankle (retarget.virtual_toes)
        if ls is None or lt is None:
            bad.append(f"{s}->{t} unknown joint")
        elif V.limb_of(ls) != V.limb_of(lt):
            bad.append(f"{s}({V.limb_of(ls)})->{t}({V.limb_of(lt)})")
        elif (ls[0] in V.LIMB_PARTS + ("hips", "head") or lt[0] in V.LIMB_PARTS + ("hips", "head")) and ls[0] != lt[0]:
            bad.append(f"{s}({ls[0]})->{t}({lt[0]})")
    driven = {(V.usd_name(s), V.usd_name(t)) for s, t in pairs}
    for role in REQUIRED:
        if role in s_roles and role in t_roles and (V.usd_name(s_roles[role]), V.usd_name(t_roles[role])) not in driven:
            bad.append(f"{role} unmapped")
    return bad


def measure(src: Motion, s_roles, out: Motion, t_roles, tgt_rest: Motion) -> dict:
    """Every figure of one pair (see the module doc). ``out`` and ``src`` have the same frames."""
    f = min(len(src.world), len(out.world))
    sp, op = src.positions[:f], out.positions[:f]
    s = {r: sp[:, src.index(n)] for r, n in s_roles.items()}
    o = {r: op[:, out.index(n)] for r, n in t_roles.items()}
    s_leg, t_leg = leg_length(src, s_roles), leg_length(tgt_rest, t_roles)
    head = heading_offset(s["left_thigh"] - s["right_thigh"], o["left_thigh"] - o["right_thigh"])
    turn = _yaw(head)
    bone = np.concatenate([_angle((s[b] - s[a]) @ turn.T, o[b] - o[a]) for a, b in BONES if a in o and b in o])
    rel_s = {r: ((s[r] - s["hips"]) / s_leg) for r in s}
    rel_o = {r: (o[r] - o["hips"]) / t_leg for r in o}
    copy = rotation_copy(_cut(src, f), s_roles, tgt_rest, t_roles)
    row = {"frames": f, "bone_mean": float(bone.mean()), "bone_p95": float(np.percentile(bone, 95)), "heading": head}
    for key, roles in ENDS.items():
        row[key] = 100 * float(np.mean([np.linalg.norm(rel_s[r] @ turn.T - rel_o[r], axis=-1) for r in roles]))
        row[f"copy_{key}"] = 100 * float(np.mean([np.linalg.norm(rel_s[r] - copy[r], axis=-1) for r in roles]))
    row.update(feet_from_hip_joints(s, s_leg, o, t_leg, turn, tgt_rest, t_roles))
    # feet on the ground
    dt = 1.0 / src.fps
    slide_o, slide_s, floats, pens, contacts = [], [], [], [], {}
    rest_stands = stands(tgt_rest, t_roles, tgt_rest.rest[:, :3, 3])
    for side in ("left", "right"):
        foot = f"{side}_foot"
        ys = s[foot][:, 1]
        vs = np.linalg.norm(np.gradient(s[foot][:, [0, 2]], dt, axis=0), axis=-1) / s_leg
        vo = np.linalg.norm(np.gradient(o[foot][:, [0, 2]], dt, axis=0), axis=-1) / t_leg
        contact = (ys - ys.min() < CONTACT_HEIGHT * s_leg) & (vs < CONTACT_SPEED)
        contacts[foot] = contact
        if contact.any():
            slide_o.append(vo[contact].mean())
            slide_s.append(vs[contact].mean())
        if rest_stands:
            stand = tgt_rest.rest[tgt_rest.index(t_roles[foot]), 1, 3]
            if contact.any():
                floats.append((o[foot][contact, 1] - stand).mean() / t_leg)
            pens.append(max(0.0, stand - o[foot][:, 1].min()) / t_leg)
    row.update(pivots(src, s_roles, out, t_roles, f, s_leg, t_leg))
    row["build"] = build_floor(src, s_roles, s, s_leg, tgt_rest, t_roles, t_leg, contacts)
    row["slide"] = float(np.mean(slide_o)) if slide_o else float("nan")
    row["src_slide"] = float(np.mean(slide_s)) if slide_s else float("nan")
    row["float"] = 100 * float(np.mean(floats)) if floats else float("nan")
    row["pen"] = 100 * float(np.max(pens)) if pens else float("nan")
    joints = ["hips", "head", "left_hand", "right_hand", "left_foot", "right_foot"]
    jit_s = np.mean([np.linalg.norm(np.diff(s[r], 2, axis=0), axis=-1).mean() for r in joints]) / dt**2 / s_leg
    jit_o = np.mean([np.linalg.norm(np.diff(o[r], 2, axis=0), axis=-1).mean() for r in joints]) / dt**2 / t_leg
    row["jitter"] = float(jit_o / jit_s) if jit_s > 0 else float("nan")
    return row


def heel_points(m: Motion, roles: dict[str, str], side: str, f: int) -> np.ndarray:
    """``(F, 3)`` the heel point of one foot: its ankle's point projected to the ground in the foot's rest frame,
    the ground being its toe's rest height (the ankle itself without a toe, or when the rest does not stand)."""
    a = m.index(roles[f"{side}_foot"])
    toe = roles.get(f"{side}_toe")
    if toe is None or not stands(m, roles, m.rest[:, :3, 3]):
        return m.positions[:f, a]
    drop = np.array([0.0, m.rest[m.index(toe), 1, 3] - m.rest[a, 1, 3], 0.0])  # world, in the rest
    local = m.rest[a, :3, :3].T @ drop  # in the foot's frame
    return m.positions[:f, a] + m.world[:f, a, :3, :3] @ local


def pivots(src: Motion, s_roles, out: Motion, t_roles, f: int, s_leg: float, t_leg: float) -> dict:
    """The pivot figures (leg/s), output and source, over both feet: ``pivot_toe`` the toe joint's horizontal speed on
    the frames where the source's toe is in contact and its ankle is not (a heel lift: the foot pivots on its
    toe), ``pivot_heel`` the heel point's (:func:`heel_points`) where the ankle is in contact and the toe is not
    (a toe lift, a heel strike: it pivots on its heel). Contacts are the benchmark's (within ``CONTACT_HEIGHT``
    of the joint's clip minimum, slower than ``CONTACT_SPEED``), on each source joint; ``nan`` without such
    frames (a source without toes has no toe contacts, nor heel lifts to see)."""
    dt = 1.0 / src.fps

    def speed(p, leg):
        return np.linalg.norm(np.gradient(p[:, [0, 2]], dt, axis=0), axis=-1) / leg

    def contact(p, leg):
        return (p[:, 1] - p[:, 1].min() < CONTACT_HEIGHT * leg) & (speed(p, leg) < CONTACT_SPEED)

    got = {k: [] for k in ("pivot_toe", "src_pivot_toe", "pivot_heel", "src_pivot_heel")}
    for side in ("left", "right"):
        toe_s, toe_o = s_roles.get(f"{side}_toe"), t_roles.get(f"{side}_toe")
        if toe_s is None:
            continue
        ankle = src.positions[:f, src.index(s_roles[f"{side}_foot"])]
        c_ankle, c_toe = contact(ankle, s_leg), contact(src.positions[:f, src.index(toe_s)], s_leg)
        heel_lift, toe_lift = c_toe & ~c_ankle, c_ankle & ~c_toe
        if heel_lift.any() and toe_o is not None:
            got["pivot_toe"].append(speed(out.positions[:f, out.index(toe_o)], t_leg)[heel_lift])
            got["src_pivot_toe"].append(speed(src.positions[:f, src.index(toe_s)], s_leg)[heel_lift])
        if toe_lift.any():
            got["pivot_heel"].append(speed(heel_points(out, t_roles, side, f), t_leg)[toe_lift])
            got["src_pivot_heel"].append(speed(heel_points(src, s_roles, side, f), s_leg)[toe_lift])
    return {k: float(np.concatenate(v).mean()) if v else float("nan") for k, v in got.items()}


def two_bone_reach(hip: np.ndarray, goal: np.ndarray, thigh: float, shin: float) -> np.ndarray:
    """The nearest point ``(F, 3)`` to ``goal`` ``(F, 3)`` an exact two-bone leg (bone lengths ``thigh`` and
    ``shin``, metres) rooted at ``hip`` ``(F, 3)`` can put its ankle on: the goal itself when its distance from the
    hip lies in ``[|thigh - shin|, thigh + shin]``, else the point of that shell on the hip-to-goal line."""
    d = goal - hip
    dist = np.linalg.norm(d, axis=-1, keepdims=True)
    return hip + _unit(d) * np.clip(dist, abs(thigh - shin), thigh + shin)


def feet_from_hip_joints(s: dict, s_leg: float, o: dict, t_leg: float, turn: np.ndarray, tgt_rest: Motion,
                         t_roles: dict) -> dict:  # fmt: skip
    """The feet figures that tell the retarget from the skeletons' build, % of a leg (mean over frames and feet).

    ``s``/``o``: role -> ``(F, 3)`` world positions of source and output, metres; ``turn`` ``(3, 3)`` the heading
    that lines up the two hips; ``s_leg``/``t_leg`` the legs, metres.

    * ``feet_mid``: ``|(p_foot - m) / leg|`` source vs output, ``m`` the midpoint of the two thigh joints (the hip
      joints, where a leg hangs from) on each skeleton, instead of the hips (pelvis) joint, which sits at a
      different height above the hip joints on different skeletons (the sample robot's pelvis origin 18% of a leg
      above its hip pitch joints, a human's Hips near their level);
    * ``reach`` / ``reach_mid``: the best an exact two-bone leg (the target's rest thigh and shin lengths) could
      do with the output's hip joints where they are, aiming at the source's hips-relative foot (from the hips
      joint, from the hip joints' midpoint) scaled onto the target's leg: how far that goal lies outside what the
      leg can reach. Near zero: the legs can reach, and ``feet``/``feet_mid`` above it are the retarget's."""
    tp = tgt_rest.rest[:, :3, 3]
    mid_s = 0.5 * (s["left_thigh"] + s["right_thigh"])
    mid_o = 0.5 * (o["left_thigh"] + o["right_thigh"])
    out = {"feet_mid": [], "reach": [], "reach_mid": []}
    for side in ("left", "right"):
        foot, knee, hip = (t_roles[f"{side}_{p}"] for p in ("foot", "shin", "thigh"))
        thigh = float(np.linalg.norm(tp[tgt_rest.index(knee)] - tp[tgt_rest.index(hip)]))
        shin = float(np.linalg.norm(tp[tgt_rest.index(foot)] - tp[tgt_rest.index(knee)]))
        f = f"{side}_foot"
        rel_s_mid = (s[f] - mid_s) / s_leg @ turn.T
        out["feet_mid"].append(np.linalg.norm(rel_s_mid - (o[f] - mid_o) / t_leg, axis=-1))
        for key, base_s, base_o in (("reach", s["hips"], o["hips"]), ("reach_mid", mid_s, mid_o)):
            goal = base_o + (s[f] - base_s) / s_leg @ turn.T * t_leg
            best = two_bone_reach(o[f"{side}_thigh"], goal, thigh, shin)
            out[key].append(np.linalg.norm(goal - best, axis=-1) / t_leg)
    return {k: 100 * float(np.mean(v)) for k, v in out.items()}


def hips_above_feet(m: Motion, roles: dict[str, str], pose: np.ndarray) -> float:
    """The hips joint's height above the mean of the two ankles in a pose (``(J, 3)`` world positions), metres."""
    ankles = np.mean([pose[m.index(roles[f"{s}_foot"])][1] for s in ("left", "right")])
    return float(pose[m.index(roles["hips"])][1] - ankles)


def build_floor(src: Motion, s_roles: dict, s: dict, s_leg: float, tgt_rest: Motion, t_roles: dict, t_leg: float,
                contacts: dict[str, np.ndarray]) -> float:  # fmt: skip
    """% of a leg: how far issue 15's own rules put the feet from where ``feet`` wants them, by the builds alone.

    The rules: the hips' height above the feet follows the source's scaled by the ratio of the two skeletons'
    standing heights (hips above ankles in the standing reference, ``H``), and a foot in contact stands at its
    own standing height. On a source contact frame the output's hips then sit ``d_s * H_t / H_s`` above that
    ankle (``d_s`` the source's hips above its ankle, metres), so the hips-relative foot differs from the
    source's, in leg lengths, by ``|d_s / leg_s| * |k - 1|``, ``k = (H_t / leg_t) / (H_s / leg_s)``, whatever
    the legs do: near zero for two skeletons of one build (a human rig onto another), about a tenth of a leg for
    a human onto the sample robot, whose pelvis sits 18% of a leg above its hip joints (a human's hips joint 8-12%).
    The legs can reach the source's hips-relative feet only by lowering the hips below the rule (bending the
    knees: bones turn), so where this floor is above 3% the ``feet`` figure is the builds' (flag ``f``), not
    a wrong retarget; ``contacts``: foot role -> ``(F,)`` bool, the source's contact frames."""
    ref = src.rest[:, :3, 3] if stands(src, s_roles, src.rest[:, :3, 3]) else src.positions[0]
    h_s = hips_above_feet(src, s_roles, ref) / s_leg
    h_t = hips_above_feet(tgt_rest, t_roles, tgt_rest.rest[:, :3, 3]) / t_leg
    k = h_t / h_s
    gaps = [np.abs(s["hips"][c, 1] - s[foot][c, 1]) / s_leg * abs(k - 1) for foot, c in contacts.items() if c.any()]
    return 100 * float(np.mean(np.concatenate(gaps))) if gaps else float("nan")


def _cut(m: Motion, f: int) -> Motion:
    return Motion(m.names, m.parents, m.world[:f], m.rest, m.fps)


def identity_errors(src: Motion, out: Motion, hips: str) -> tuple[float, float, float]:
    """Mean joint position error (mm), the same with each frame's hips offset removed (mm: the pose without the
    root placement), and mean bone direction error (deg) of a clip onto its own skeleton (``hips``: its hips)."""
    f = min(len(src.world), len(out.world))
    cols = [out.index(V.usd_name(n)) for n in src.names]
    sp, op = src.positions[:f], out.positions[:f][:, cols]
    pos = 1000 * float(np.linalg.norm(sp - op, axis=-1).mean())
    d = sp - op
    h = src.index(hips)
    rel = 1000 * float(np.linalg.norm(d - d[:, h : h + 1], axis=-1).mean())
    kids = [j for j, p in enumerate(src.parents) if p >= 0 and np.linalg.norm(src.rest[j, :3, 3] - src.rest[p, :3, 3])
            > 1e-4]  # fmt: skip
    par = src.parents[kids]
    return pos, rel, float(_angle(sp[:, kids] - sp[:, par], op[:, kids] - op[:, par]).mean())


def output_difference(a: Motion, b: Motion, joints: list[tuple[int, int]], bones: list[tuple[int, int]]):
    """Mean position difference (mm) of joints ``(index in a, index in b)`` and mean direction difference (deg)
    of bones ``(joint, parent)`` given as indices into ``joints``, over the frames both have."""
    f = min(len(a.world), len(b.world))
    ia, ib = np.array(joints).T
    pa, pb = a.positions[:f, ia], b.positions[:f, ib]
    mm = 1000 * float(np.linalg.norm(pa - pb, axis=-1).mean())
    if not bones:
        return mm, float("nan")
    j, p = np.array(bones).T
    return mm, float(_angle(pa[:, j] - pa[:, p], pb[:, j] - pb[:, p]).mean())


def _turned(m: Motion, deg: float) -> Motion:
    """``m`` turned ``deg`` degrees about +y through the origin (what a target facing elsewhere receives)."""
    if not deg:
        return m
    turn = np.eye(4)
    turn[:3, :3] = _yaw(deg)
    return Motion(m.names, m.parents, turn @ m.world, turn @ m.rest, m.fps)


def _bones(m: Motion, keep: list[int]) -> list[tuple[int, int]]:
    """Bones (child, parent) of ``m`` among the joints ``keep`` (as positions in ``keep``), non-zero length."""
    where = {j: k for k, j in enumerate(keep)}
    out = []
    for j in keep:
        p = int(m.parents[j])
        while p >= 0 and p not in where:
            p = int(m.parents[p])
        if p >= 0 and np.linalg.norm(m.rest[j, :3, 3] - m.rest[p, :3, 3]) > 1e-4:
            out.append((where[j], where[p]))
    return out


# --- the pairs --------------------------------------------------------------------------------------------------


@dataclass
class Clip:
    """A source as a file, with its ground truth: joint name -> label, role -> joint name (names as in the file)."""

    name: str
    path: Path
    labels: dict
    roles: dict
    own_target: Path | None = None  # the same skeleton written rest-only to USD, for the identity check
    base: str = ""  # the original clip this is a variant of (itself for an original)
    origin: dict | None = None  # joint name in ``own_target`` -> the original joint's name there ("" if added)
    variant: V.Variant | None = None  # the variant it was written from (its turn and whether it is exact)


def _needs_bvh(v: V.Variant) -> bool:
    names = v.skeleton.names
    return any(V.usd_name(n) != n for n in names) and np.allclose(v.skeleton.skeleton_to_world, np.eye(4))


def make_clips(frames: int, folder: Path) -> list[Clip]:
    """The sources and their variants, written to ``folder``; the originals keep their own files."""
    clips = []
    for base in V.load_sources(frames):
        for v in [base, *V.make_variants(base), *V.make_more_variants(base)]:
            tag = v.name.replace("+", "_")
            own = V.write_usd(v, folder / f"{tag}.rest.usda", rest_only=True)
            if v is base:
                path = V.CMU_BVH if base.name == "cmu" else V.SAMPLE_DATA / "source_walk.usda"
            elif _needs_bvh(v) or v.bvh is not None:
                path = V.write_bvh(v, folder / f"{tag}.bvh", **(v.bvh or {}))
            else:
                path = V.write_usd(v, folder / f"{tag}.usda")
            rename = (lambda n: n) if path.suffix == ".bvh" else V.usd_name
            labels = {rename(n): lab for n, lab in zip(v.skeleton.names, v.labels, strict=True)}
            roles = {r: rename(n) for r, n in v.roles.items()}
            origin = {
                V.usd_name(n): V.usd_name(o) if o else "" for n, o in zip(v.skeleton.names, v.origin, strict=True)
            }
            clips.append(Clip(v.name, path, labels, roles, own, base.name, origin, v))
    return clips


def targets() -> list[Clip]:
    from retarget.samples import sample_paths

    paths = sample_paths()
    out = []
    for name, labels in (("character", V.CHARACTER_LABELS), ("robot", V.ROBOT_LABELS)):
        roles = V.roles_from_labels(tuple(labels), tuple(labels.values()))
        out.append(Clip(name, paths[f"target_{name}"], labels, roles))
    return out


def _selected(name: str, pattern: str | None) -> bool:
    if not pattern:
        return True
    return fnmatch.fnmatch(name, pattern) if any(c in pattern for c in "*?[") else pattern in name


def run_pair(src: Clip, tgt_path: Path, out: Path, frames: int) -> tuple[Motion, Motion, dict, float]:
    """Retarget as ``retarget run`` does (default config, written USD); the source and output motion read back."""
    from retarget.pipeline import retarget_file

    started = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = retarget_file(src.path, tgt_path, out, frames=(0, frames))
    wall = time.perf_counter() - started
    return read_source(src.path, frames), read_usd(out), result.report, wall


def _fmt(x: float, spec: str) -> str:
    return format(x, spec) if np.isfinite(x) else format("-", spec.split(".")[0].rstrip("f") + "s")


def _error_row(name: str, exc: Exception) -> str:
    return f"{name:52s} ERROR {type(exc).__name__}: {str(exc).splitlines()[0][:150]}  ! E"


def _flags(row: dict, problems: list[str]) -> list[str]:
    flags = []
    if row["bone_mean"] > 5:
        flags.append("B")
    if row["hands"] > row["copy_hands"] + COPY_SLACK:
        flags.append("H")
    if row["head"] > row["copy_head"] + COPY_SLACK:
        flags.append("D")
    if row["feet"] > 3:  # issue 15's figure, from the hips joint (fmid% beside it, module doc)
        out_of_reach = row["build"] > 3 and row["feet"] <= row["copy_feet"] + COPY_SLACK  # build_floor
        flags.append("f" if out_of_reach else "F")
    if problems:
        flags.append("M")
    return flags


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300, help="frames of each clip (default 300)")
    parser.add_argument("--pairs", default=None, help="only pairs 'SOURCE -> TARGET' matching (glob or substring)")
    parser.add_argument("--keep", type=Path, default=None, help="write the variants and outputs here")
    parser.add_argument("--no-identity", action="store_true", help="skip the identity and as-target checks")
    parser.add_argument("--planting", choices=("auto", "source", "still"), default=None,
                        help="[retarget] planting of the default config (default: its own, auto)")  # fmt: skip
    args = parser.parse_args()
    if args.planting:
        from bench_identity_parts import switch_off

        switch_off({args.planting} - {"auto"})

    import retarget

    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        clips = make_clips(args.frames, folder)
        by_name = {c.name: c for c in clips}
        tgts = targets()
        tgt_rest = {t.name: read_usd(t.path) for t in tgts}
        retarget.retarget(V.SAMPLE_DATA / "source_walk.usda", tgts[0].path, frames=(0, 5))  # compile once
        outputs: dict[tuple[str, str], Motion] = {}

        def output(src: Clip, tgt_name: str, tgt_path: Path):
            """Retarget once per pair; the figures' inputs, remembered for the comparisons."""
            out = folder / f"{src.name.replace('+', '_')}.on_{tgt_name.replace('+', '_')}.usda"
            s_motion, o_motion, report, wall = run_pair(src, tgt_path, out, args.frames)
            outputs[src.name, tgt_name] = o_motion
            return s_motion, o_motion, report, wall

        def original_output(src: Clip, tgt_name: str, tgt_path: Path) -> Motion:
            if (src.base, tgt_name) not in outputs:
                output(by_name[src.base], tgt_name, tgt_path)
            return outputs[src.base, tgt_name]

        head = (f"{'pair':52s} {'bone°':>5s} {'p95':>5s} {'hand%':>5s} {'head%':>5s} {'feet%':>5s} "
                f"{'build':>5s} {'fmid%':>5s} {'reach/mid%':>10s} "
                f"{'copy h/d/f %':>14s} {'slide/src leg/s':>15s} {'toe piv/src':>13s} {'heel piv/src':>13s} "
                f"{'float%':>6s} {'pen%':>5s} {'jit':>5s} "
                f"{'head°':>6s} {'orig mm/°':>12s} {'s':>5s}  flags")  # fmt: skip
        print(head)
        print("-" * len(head))
        broken = builds = 0
        for src in clips:
            for tgt in tgts:
                name = f"{src.name} -> {tgt.name}"
                if not _selected(name, args.pairs):
                    continue
                try:
                    s_motion, o_motion, report, wall = output(src, tgt.name, tgt.path)
                    row = measure(s_motion, src.roles, o_motion, tgt.roles, tgt_rest[tgt.name])
                    problems = map_problems(report["effectors"], src.labels, tgt.labels, src.roles, tgt.roles)
                    orig = "-"
                    if src.base != src.name:  # the same motion: the output should be the original's
                        joints = [(j, j) for j in range(len(o_motion.names))]
                        mm, deg = output_difference(o_motion, original_output(src, tgt.name, tgt.path), joints,
                                                    _bones(o_motion, list(range(len(o_motion.names)))))  # fmt: skip
                        orig = f"{mm:6.1f}/{deg:5.2f}"
                except Exception as exc:  # noqa: BLE001 - a measuring tool reports every failure in its row
                    broken += 1
                    print(_error_row(name, exc))
                    continue
                flags = _flags(row, problems)
                if src.base != src.name and src.variant.exact and (mm > 1.0 or deg > 0.5):  # lossy: no O
                    flags.append("O")
                builds += flags == ["f"]
                broken += bool(set(flags) - {"f"})
                copy = f"{row['copy_hands']:4.1f}/{row['copy_head']:4.1f}/{row['copy_feet']:4.1f}"
                reach = f"{row['reach']:4.1f}/{row['reach_mid']:4.1f}"
                slide = f"{_fmt(row['slide'], '6.3f')}/{_fmt(row['src_slide'], '6.3f')}"
                piv = " ".join(f"{_fmt(row[f'pivot_{k}'], '6.3f')}/{_fmt(row[f'src_pivot_{k}'], '6.3f')}"
                               for k in ("toe", "heel"))  # fmt: skip
                print(f"{name:52s} {row['bone_mean']:5.1f} {row['bone_p95']:5.1f} {row['hands']:5.1f} "
                      f"{row['head']:5.1f} {row['feet']:5.1f} {_fmt(row['build'], '5.1f')} {row['feet_mid']:5.1f} "
                      f"{reach:>10s} {copy:>14s} "
                      f"{slide:>15s} {piv:>27s} {_fmt(row['float'], '6.1f')} "
                      f"{_fmt(row['pen'], '5.1f')} {_fmt(row['jitter'], '5.2f')} {row['heading']:6.1f} {orig:>12s} "
                      f"{wall:5.2f}"
                      + ("  ! " + "".join(flags) if flags else "")
                      + (f"  MAP WRONG: {'; '.join(problems[:3])}" if problems else ""))  # fmt: skip
        print(f"\n{broken} pair(s) outside the quality targets (! B bone mean > 5 deg, H hands / D head farther than "
              "the rotation copy, F feet from the hips joint > 3% leg, M map wrong, E error, O output differs "
              f"from the original clip's); {builds} more only f (feet > 3% where the builds put them out of reach, "
              "build > 3%, and no farther than the rotation copy's);\n"
              "orig: mean joint position (mm) and bone direction (deg) difference from the original clip's output on "
              "the same target (target: <= 1 mm, 0.5 deg)")  # fmt: skip
        if args.no_identity:
            return

        print("\nas target: the original clip onto each variant's skeleton (rest only) vs onto the original's, over")
        print("the original joints (target: <= 1 mm and 0.5 deg)")
        print(f"{'pair':52s} {'pos mm':>8s} {'bone deg':>8s}  flags")
        for tgt in clips:
            src = by_name[tgt.base]
            name = f"{src.name} -> {tgt.name} (as target)"
            if tgt is src or not _selected(name, args.pairs):
                continue
            try:
                _, o_motion, _, _ = output(src, tgt.name, tgt.own_target)
                ref = _turned(original_output(src, "self", src.own_target), tgt.variant.turn_deg)  # facing +x
                keep = [(o_motion.index(n), ref.index(o)) for n, o in tgt.origin.items() if o]
                mm, deg = output_difference(o_motion, ref, keep, _bones(ref, [k for _, k in keep]))
            except Exception as exc:  # noqa: BLE001
                print(_error_row(name, exc))
                continue
            print(f"{name:52s} {mm:8.2f} {deg:8.3f}" + ("  !" if mm > 1.0 or deg > 0.5 else ""))

        print("\nidentity: each clip onto its own skeleton (written rest-only to USD), default config; 'root-free':")
        print("the position error with each frame's hips offset removed (target: <= 1 mm, 0.5 deg)")
        print(f"{'clip':52s} {'pos mm':>8s} {'root-free':>9s} {'bone deg':>8s}  flags")
        for src in clips:
            name = f"{src.name} -> self"
            if not _selected(name, args.pairs):
                continue
            try:
                s_motion, o_motion, _, _ = output(src, "self", src.own_target)
                pos, rel, ang = identity_errors(s_motion, o_motion, src.roles["hips"])
            except Exception as exc:  # noqa: BLE001
                print(_error_row(src.name, exc))
                continue
            flag = "  !" if pos > 1.0 or ang > 0.5 else ""
            print(f"{src.name:52s} {pos:8.2f} {rel:9.2f} {ang:8.3f}{flag}")


if __name__ == "__main__":
    main()
