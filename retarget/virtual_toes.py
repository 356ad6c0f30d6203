"""Virtual toes for a source whose legs end at the ankle, when the target has toes.

A source foot without a toe joint still turns (its ankle's world rotation is known on every frame), but the
target's toe then has no effector: nothing places it, no toe contact holds it, and the whole leg is solved
without the toe's pull, so the same motion with and without toe joints came out 1.3-4.1 mm apart. Here each such
ankle gets a child joint, the virtual toe, that never turns from its rest (a toe with its bend frozen: the same
clip with its toes frozen to rest came out within 0.005 mm of the original's output, so the bend itself carries
nothing the output keeps). The source's foot length and pitch are not in its file: the toe is placed as a human
foot's ball lies below and ahead of its ankle (:data:`FOOT_LENGTH`, :data:`FOOT_DROP`, fractions of the source's
own leg), in the horizontal direction of the target's own ankle-to-toe vector in its aligned reference pose (its
toe-out) turned into the source's heading. (The target's foot scaled back onto the source, length and pitch as
well, was the guess before: the sample character's feet are 0.21 of its leg long, CMU's 0.16, and the CMU clip
without its toes came out 1.10 mm from the original's output onto the character, 0.05 mm now; the sample walk's
feet, 0.18 of a leg with the toe on the floor, 0.68 -> 0.34 mm.) The automatic map then labels and maps it as any
toe (contacts, goals, the post-solve's toe pitch).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from retarget.animation import Animation
from retarget.goals import chain_length
from retarget.rig import Rig, build_rig
from retarget.rotations import quat_conjugate, quat_rotate

SIDES = ("left", "right")

FOOT_LENGTH = 0.163
"""A human foot's ankle-to-ball distance (the ankle joint to the first metatarsophalangeal joint, where a rig's toe
joint sits) over its leg (hip joint to ankle joint along the thigh and shin). From the segment lengths as fractions
of standing height H of Drillis, Contini and Bluestein (1964), as tabulated in D. A. Winter, *Biomechanics and
Motor Control of Human Movement* (4th ed., 2009, fig. 4.1): foot length 0.152 H, ankle height 0.039 H, hip height
0.530 H (the leg: 0.491 H); the ball at 0.73 of the foot's length from the heel and the ankle above 0.22 of it
put the ball 0.078 H ahead of the ankle and (:data:`FOOT_DROP`) 0.019 H below it: 0.080 H, 0.163 of the leg.
(CMU's subject 01: 0.162; the sample walk's rig 0.181.)"""
FOOT_DROP = 0.039
"""How far a human foot's ball lies below its ankle, standing, over its leg: the ankle 0.039 H above the floor, the
metatarsal heads' joint centres about 0.020 H (:data:`FOOT_LENGTH`): 0.019 H, 0.039 of the leg (CMU's: 0.030)."""


@dataclass(frozen=True)
class VirtualToe:
    """A toe joint to add to a source skeleton.

    Attributes:
        ankle: the source ankle's joint index, its parent.
        name: the new joint's name (the ankle's own, ``_toe`` added).
        offset: ``(3,)`` its rest local translation in the ankle's frame (skeleton space, metres); its local
            rotation is the identity, at rest and on every frame.
    """

    ankle: int
    name: str
    offset: np.ndarray


def toeless_ankles(source, source_labels, target_labels) -> list[tuple[str, int, int, int]]:
    """``(side, source ankle, target ankle, target toe)`` (``"left"``/``"right"``, joint indices) of each side whose
    source ankle (the ``foot`` role of ``source_labels``, on the skeleton ``source``) has no joint below it while the
    target has both an ankle and a toe: the sides :func:`virtual_toes` may give a toe (cheap: the labels alone,
    before any rig is built)."""
    s_roles, t_roles = source_labels.roles, target_labels.roles
    out = []
    for side in SIDES:
        ankle, t_ankle, t_toe = s_roles.get(f"{side}_foot"), t_roles.get(f"{side}_foot"), t_roles.get(f"{side}_toe")
        if ankle is None or t_ankle is None or t_toe is None or source.children[ankle] or f"{side}_toe" in s_roles:
            continue
        out.append((side, ankle, t_ankle, t_toe))
    return out


def automatic_toes(skeleton, target, config, source_reference, target_reference, labels) -> tuple[VirtualToe, ...]:
    """The toes :func:`virtual_toes` gives the source ``skeleton`` onto ``target`` (both
    :class:`retarget.skeleton.Skeleton`) with ``config`` (a :class:`retarget.config.Config` whose effectors name
    only the source's own joints), in the reference poses ``source_reference`` and ``target_reference``
    (:class:`retarget.humanoid.Reference`), labelled ``labels`` (their :class:`retarget.humanoid.Labels`, source
    first); ``()`` without building a rig when no side may get one (:func:`toeless_ankles`)."""
    if not toeless_ankles(source_reference.skeleton, *labels):
        return ()
    return virtual_toes(build_rig(skeleton, target, config, source_reference, target_reference))


def virtual_toes(rig: Rig) -> tuple[VirtualToe, ...]:
    """The toes to add to ``rig``'s source: one per side whose source ankle (the ``foot`` role) has no joint below
    it while the target's ankle has a toe (the ``toe`` role) ahead of it; none onto a robot model (MJCF, URDF:
    its toe is a link whose frame need not lie ahead of the ankle, and a toe pointing elsewhere would turn the
    source's body frame, which the feet's heel-to-toe direction gives, :mod:`retarget.humanoid`)."""
    if rig.fixed_base or rig.robot is not None:
        return ()
    src, tgt, a = rig.source, rig.target, rig.alignment
    ref = tgt.forward_kinematics(tgt.rest_translations, a.reference_rotations)[:, :3, 3]  # aligned reference, world
    s_world = src.rest_transforms()  # the source in its reference pose, world
    names = set(src.names)
    out = []
    for side, ankle, t_ankle, t_toe in toeless_ankles(src, rig.source_labels, rig.target_labels):
        v = quat_rotate(quat_conjugate(a.heading), ref[t_toe] - ref[t_ankle]) / a.scale  # source world, metres
        if float(np.dot(v, rig.source_labels.forward)) < 0.5 * float(np.linalg.norm(v)):
            continue  # not ahead of the ankle in the source's body frame: no toe to guess
        thigh = rig.source_labels.roles.get(f"{side}_thigh")
        v = human_toe(v, chain_length(src, ankle, thigh) if thigh is not None else 0.0)
        offset = np.linalg.solve(s_world[ankle, :3, :3], v)  # into the ankle's frame
        name = f"{src.names[ankle]}_toe"
        while name in names:
            name += "_"
        names.add(name)
        out.append(VirtualToe(int(ankle), name, offset))
    return tuple(out)


def human_toe(guide: np.ndarray, leg: float) -> np.ndarray:
    """``(3,)`` a virtual toe's rest offset from its ankle (source world, Y up, metres): :data:`FOOT_LENGTH`
    ``leg`` long, :data:`FOOT_DROP` ``leg`` below the ankle, ahead of it in the horizontal direction of ``guide``
    ``(3,)`` (the target's ankle-to-toe vector in the source's world). ``guide`` itself when ``leg`` (the source
    leg's hip-to-ankle length, metres) is not positive or ``guide`` has no horizontal part."""
    flat = np.array([guide[0], 0.0, guide[2]])
    size = float(np.linalg.norm(flat))
    if leg <= 0.0 or size < 1e-9:
        return guide
    ahead = np.sqrt(FOOT_LENGTH**2 - FOOT_DROP**2) * leg
    return flat / size * ahead - np.array([0.0, FOOT_DROP * leg, 0.0])


def with_toes(clip: Animation, toes: tuple[VirtualToe, ...]) -> Animation:
    """``clip`` on its skeleton with the ``toes`` appended as joints (after every other, so parents still come
    first): rest translation their offset, identity rotation, on every frame. ``clip`` itself when ``toes`` is
    empty or its skeleton has them already. A clip that holds no poses (a long BVH's motion table,
    :class:`retarget.io.bvh.MotionTable`) stays so: the frames asked of it are decoded, then given the toes."""
    skel = clip.skeleton
    if not toes or skel.names[-1] == toes[-1].name:
        return clip
    if type(clip) is not Animation and not isinstance(clip, _Toed):
        return _Toed(clip, toes, _toed_skeleton(skel, toes))
    return _appended(clip, toes, _toed_skeleton(skel, toes))


def _toe_rest(toes: tuple[VirtualToe, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The ``toes``' local translations ``(T, 3)`` (their offsets) and rotations ``(T, 4)`` (identity), the same at
    rest and on every frame."""
    return np.array([t.offset for t in toes]), np.tile([0.0, 0.0, 0.0, 1.0], (len(toes), 1))


def _toed_skeleton(skel, toes: tuple[VirtualToe, ...]):
    """``skel`` with the ``toes`` appended as joints."""
    offsets, ident = _toe_rest(toes)
    return replace(
        skel,
        joint_paths=skel.joint_paths + tuple(f"{skel.joint_paths[t.ankle]}/{t.name}" for t in toes),
        parents=np.concatenate([skel.parents, [t.ankle for t in toes]]),
        rest_translations=np.concatenate([skel.rest_translations, offsets]),
        rest_rotations=np.concatenate([skel.rest_rotations, ident]),
        joint_names=None if skel.joint_names is None else skel.joint_names + tuple(t.name for t in toes),
    )


def _appended(clip: Animation, toes: tuple[VirtualToe, ...], new) -> Animation:
    """``clip``'s poses with the ``toes``' appended, on the skeleton ``new`` (:func:`_toed_skeleton`)."""
    f, dtype = clip.num_frames, clip.translations.dtype
    offsets, ident = _toe_rest(toes)
    trans = np.concatenate([clip.translations, np.broadcast_to(offsets, (f, *offsets.shape)).astype(dtype)], axis=1)
    rots = np.concatenate([clip.rotations, np.broadcast_to(ident, (f, *ident.shape)).astype(dtype)], axis=1)
    scales = clip.scales
    if scales is not None:
        scales = np.concatenate([scales, np.ones((f, len(toes), 3), dtype=scales.dtype)], axis=1)
    return Animation(new, trans, rots, clip.time_codes, clip.time_codes_per_second, scales, clip.skeleton_to_world)


class _Toed(Animation):
    """A clip that holds no poses (:class:`retarget.io.bvh.MotionTable`) with virtual toes: :meth:`at` (a piece of
    it) and :meth:`in_memory` (all of it) decode the frames asked for and append the toes' poses; world poses are
    computed piece by piece, as the clip's own."""

    def __init__(self, base: Animation, toes: tuple[VirtualToe, ...], skeleton) -> None:
        for name, value in (("skeleton", skeleton), ("_base", base), ("_toes", toes), ("time_codes", base.time_codes),
                            ("time_codes_per_second", base.time_codes_per_second)):  # fmt: skip
            object.__setattr__(self, name, value)

    def __repr__(self) -> str:
        return f"{self._base!r} with {len(self._toes)} virtual toes"

    translations = property(lambda self: self.in_memory().translations, doc="``(F, J, 3)`` metres, decoded.")
    rotations = property(lambda self: self.in_memory().rotations, doc="``(F, J, 4)`` xyzw, decoded.")
    num_frames = property(lambda self: self._base.num_frames)
    scales = property(lambda self: None)
    skeleton_to_world = property(lambda self: None)

    def at(self, frames) -> Animation:
        return _appended(self._base.at(frames), self._toes, self.skeleton)

    def in_memory(self) -> Animation:
        return self.at(slice(None))

    def _composed(self, space: str) -> bool:
        return False

    def _chunked(self, space: str) -> bool:
        return True

    def _world(self, space: str) -> tuple[np.ndarray, bool]:
        return self.in_memory()._world(space)[0], False
