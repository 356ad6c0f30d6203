"""DMIK solver: reach, accuracy, stretch, weighted compromise, descent, constraints, warm start, box sweep,
normalisation, and the compiled pass against an explicit numpy version of the seven point pairs."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from retarget.constraints.compiled import KIND_CONE, PARAM_WIDTH, pack_cone, violation_deg
from retarget.errors import SolverError
from retarget.rotations import (
    matrix_to_quat,
    quat_angle_between,
    quat_conjugate,
    quat_from_rotvec,
    quat_multiply,
    quat_normalize,
    quat_to_matrix,
)
from retarget.skeleton import Skeleton
from retarget.solver import DmikSolver, Effector, SolverSettings
from retarget.solver.dmik import _traversal
from retarget.solver.qcp import rotation_eigh

FIXED = SolverSettings(translate_root=False)


def chain(n: int, length: float = 0.25) -> Skeleton:
    """``n`` bones of ``length`` metres along +Y: joints j0 (root) .. jn (tip)."""
    offsets = np.zeros((n + 1, 3))
    offsets[1:, 1] = length
    return Skeleton.from_offsets([f"j{i}" for i in range(n + 1)], [-1, *range(n)], offsets)


def branched() -> Skeleton:
    """A root, a trunk, and two arms of two bones each going off to -X and +X from the trunk's top."""
    names = ["root", "trunk", "l1", "l2", "l3", "r1", "r2", "r3"]
    parents = [-1, 0, 1, 2, 3, 1, 5, 6]
    offsets = np.array(
        [[0, 0, 0], [0, 0.4, 0], [-0.1, 0.1, 0], [-0.3, 0, 0], [-0.3, 0, 0], [0.1, 0.1, 0], [0.3, 0, 0], [0.3, 0, 0]]
    )
    return Skeleton.from_offsets(names, parents, offsets.astype(float))


def frames(skeleton: Skeleton, rotations: np.ndarray, translations: np.ndarray | None = None) -> np.ndarray:
    t = skeleton.rest_translations if translations is None else translations
    return skeleton.forward_kinematics(t, rotations, space="skeleton")


def angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Radians between rotations, accurate near zero (unlike an arccos)."""
    r = quat_multiply(quat_conjugate(a), b)
    return 2.0 * np.arctan2(np.linalg.norm(r[..., :3], axis=-1), np.abs(r[..., 3]))


def random_pose(skeleton: Skeleton, rng: np.random.Generator, scale: float = 0.6) -> np.ndarray:
    return quat_from_rotvec(rng.normal(size=(skeleton.num_joints, 3)) * scale)


def goals_of(skeleton: Skeleton, rotations: np.ndarray, joints: list[str]) -> tuple[np.ndarray, np.ndarray]:
    x = frames(skeleton, rotations)[[skeleton.index(j) for j in joints]]
    return x[:, :3, 3].copy(), matrix_to_quat(x[:, :3, :3])


def cones(skeleton: Skeleton, angle_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """A reach cone on every joint with a child: the bone may swing ``angle_deg`` from straight."""
    kinds = np.zeros(skeleton.num_joints, dtype=np.int64)
    params = np.zeros((skeleton.num_joints, PARAM_WIDTH))
    for j, kids in enumerate(skeleton.children):
        if kids:
            axis = skeleton.rest_translations[kids[0]]
            kinds[j] = KIND_CONE
            params[j] = pack_cone(skeleton.rest_rotations[j], axis, axis, np.radians(angle_deg))
    return kinds, params


# --- reaching ------------------------------------------------------------------------------------------


def test_two_bone_chain_reaches_any_reachable_point():
    sk = chain(2, 0.3)
    solver = DmikSolver(sk, [Effector("j2", orientation_weight=0.0)], settings=FIXED)
    rng = np.random.default_rng(0)
    for _ in range(30):
        d = rng.normal(size=3)
        goal = d / np.linalg.norm(d) * rng.uniform(0.05, 0.59)
        result = solver.solve(None, None, goal[None], iterations=400, tolerance=0.0)
        assert result.position_error[0] < 1e-6
        tip = frames(sk, result.rotations)[2, :3, 3]
        assert np.linalg.norm(tip - goal) < 1e-6


def test_five_bone_chain_reaches_position_and_orientation():
    sk = chain(5, 0.2)
    rng = np.random.default_rng(1)
    solver = DmikSolver(sk, [Effector("j5")], settings=FIXED)
    for _ in range(10):
        pos, rot = goals_of(sk, random_pose(sk, rng, 0.5), ["j5"])
        result = solver.solve(None, None, pos, rot, iterations=1000, tolerance=0.0)
        assert result.position_error[0] < 1e-4
        assert result.orientation_error[0] < 0.01


def test_unreachable_goal_ends_at_full_stretch_toward_it():
    sk = chain(4, 0.25)
    solver = DmikSolver(sk, [Effector("j4", orientation_weight=0.0)], settings=FIXED)
    rng = np.random.default_rng(2)
    for _ in range(10):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        result = solver.solve(None, None, (10.0 * d)[None], iterations=300, tolerance=0.0)
        pos = frames(sk, result.rotations)[:, :3, 3]
        assert np.all(np.isfinite(result.rotations)) and np.all(np.isfinite(result.position_error))
        # every joint on the ray from the root toward the goal, the tip a full chain length out
        assert np.allclose(pos, np.outer(np.arange(5) * 0.25, d), atol=1e-4)
        assert result.position_error[0] == pytest.approx(10.0 - 1.0, abs=1e-4)
    # a goal far out with an orientation, and absurd values: never NaN
    far = DmikSolver(sk, [Effector("j4"), Effector("j2", orientation_weight=0.0)], settings=FIXED)
    result = far.solve(None, None, np.array([[1e6, -1e6, 3e5], [0.0, 0.0, 0.0]]), np.tile([0.0, 0.0, 1.0, 0.0], (2, 1)))
    assert np.all(np.isfinite(result.rotations))


def test_offset_point_reaches_its_goal():
    sk = chain(3, 0.25)
    offset = (0.05, 0.1, 0.0)
    solver = DmikSolver(sk, [Effector("j3", orientation_weight=0.0, offset=offset)], settings=FIXED)
    goal = np.array([[0.3, 0.5, 0.2]])
    result = solver.solve(None, None, goal, iterations=500, tolerance=0.0)
    x = frames(sk, result.rotations)[3]
    assert np.linalg.norm(x[:3, :3] @ offset + x[:3, 3] - goal[0]) < 1e-6
    assert result.position_error[0] < 1e-6


def test_free_root_moves_rigidly_onto_moved_goals():
    sk = branched()
    q = quat_from_rotvec(np.array([0.3, -0.5, 0.8]))
    t = np.array([1.0, -2.0, 0.5])
    # points fixed to the root only: one undamped rigid step t = c_target - R c_moved puts them in place
    offsets = np.array([[0.1, 0.0, 0.0], [0.0, 0.3, 0.1], [-0.2, 0.0, 0.4]])
    solver = DmikSolver(sk, [Effector("root", 1.0, 0.0, offset=o) for o in offsets])
    assert list(solver._order) == [0]
    result = solver.solve(None, None, offsets @ quat_to_matrix(q).T + t, iterations=1)
    assert result.position_error.max() < 1e-12
    assert np.allclose(result.root_translation, t, atol=1e-12)
    assert np.degrees(quat_angle_between(result.rotations[0], q)) < 1e-6
    # a bare point at the root: nothing turns it, the root's translation moves it
    solver = DmikSolver(sk, [Effector("root", orientation_weight=0.0)])
    assert solver.solve(None, None, t[None], iterations=1).position_error[0] < 1e-12
    # the whole skeleton's rest pose moved rigidly: reached exactly, by the root
    names = ["l3", "r3", "trunk"]
    solver = DmikSolver(sk, [Effector(n) for n in names])
    rest = frames(sk, sk.rest_rotations)[[sk.index(n) for n in names]]
    pos = rest[:, :3, 3] @ quat_to_matrix(q).T + t
    rot = quat_multiply(q, matrix_to_quat(rest[:, :3, :3]))
    result = solver.solve(None, None, pos, rot, iterations=300, tolerance=0.0)
    assert result.position_error.max() < 1e-6 and result.orientation_error.max() < 1e-4


# --- several effectors -----------------------------------------------------------------------------------


def test_traversal_counts_each_effector_once_and_skips_idle_bones():
    sk = branched()
    effectors = [Effector("l3", orientation_weight=0), Effector("l2", orientation_weight=0, depth_falloff=0.5),
                 Effector("trunk")]  # fmt: skip
    solver = DmikSolver(sk, effectors)
    order, start = solver._order, solver._start
    assert list(order) == sorted(order, reverse=True)  # children before parents
    assert not {5, 6, 7} & set(order)  # the right arm carries no effector
    assert 4 not in order  # l3 only holds a point at its own origin with no orientation: turning it moves nothing
    seen = {int(b): dict(zip(solver._list_eff[start[i] : start[i + 1]].tolist(),
                             solver._list_factor[start[i] : start[i + 1]].tolist(), strict=True))
            for i, b in enumerate(order)}  # fmt: skip
    for b, entries in seen.items():
        below = {e for e, j in enumerate(solver.joints) if b in sk.chain(int(j))}
        assert set(entries) == below  # every effector of the subtree, once
    assert seen[3] == {0: 1.0, 1: 1.0}
    assert seen[2] == {0: 0.5, 1: 1.0}  # l1 sees the hand through the elbow's falloff
    assert seen[0] == {0: 0.5, 1: 1.0, 2: 1.0}


def test_zero_falloff_shields_the_bones_above_an_intermediary():
    # with falloff 0 on the elbow the upper arm points at the elbow goal whatever the hand goal is
    sk = chain(2, 0.3)
    elbow_goal = np.array([0.3, 0.0, 0.0])
    effectors = [Effector("j2", orientation_weight=0), Effector("j1", orientation_weight=0, depth_falloff=0)]
    solver = DmikSolver(sk, effectors, settings=FIXED)
    for hand in ([0.3, 0.3, 0.0], [0.6, 0.1, 0.3], [-1.0, 0.0, 0.0]):
        result = solver.solve(None, None, np.array([hand, elbow_goal]), iterations=200, tolerance=0.0)
        assert result.position_error[1] < 1e-9


def test_conflicting_effectors_settle_on_a_weighted_compromise():
    sk = branched()
    # both hands pulled far to the left: they cannot both get there
    goals = np.array([[-1.2, 0.5, 0.3], [-1.0, 0.6, -0.3]])
    errors = []
    for w in (0.25, 1.0, 4.0, 16.0):
        effectors = [Effector("l3", position_weight=w, orientation_weight=0), Effector("r3", orientation_weight=0)]
        solver = DmikSolver(sk, effectors, settings=FIXED)
        result = solver.solve(None, None, goals, iterations=600, tolerance=0.0)
        errors.append(result.position_error)
        # a minimum of the weighted objective: no small change of the pose lowers it
        best = solver.objective(result.rotations, result.translations, goals)
        rng = np.random.default_rng(3)
        for _ in range(20):
            nudged = quat_multiply(result.rotations, quat_from_rotvec(rng.normal(size=(sk.num_joints, 3)) * 1e-3))
            assert solver.objective(nudged, result.translations, goals) >= best - 1e-12
    errors = np.array(errors)
    assert np.all(np.diff(errors[:, 0]) < 0)  # the heavier the left hand, the closer it gets
    assert np.all(np.diff(errors[:, 1]) > 0)  # at the right hand's expense
    alone = DmikSolver(sk, [Effector("l3", orientation_weight=0)], settings=FIXED)
    best = alone.solve(None, None, goals[:1], iterations=600, tolerance=0.0).position_error[0]
    assert errors[-1, 0] - best < 0.1 * (errors[0, 0] - best)  # towards the best the left hand can do alone


# --- descent, constraints, warm start --------------------------------------------------------------------


@pytest.mark.parametrize("constrained", [False, True])
def test_error_never_rises_above_the_warm_start(constrained):
    sk = branched()
    rng = np.random.default_rng(4)
    limits = cones(sk, 35.0) if constrained else None
    effectors = [Effector("l3"), Effector("r3"), Effector("l2", 0.5, 0.0), Effector("trunk", 1.0, 0.5)]
    for acceleration in (0, 3):
        solver = DmikSolver(sk, effectors, limits, SolverSettings(acceleration=acceleration, tolerance=0.0))
        for _ in range(12):
            start = random_pose(sk, rng, 0.3)
            if constrained:
                start = DmikSolver(sk, effectors, limits).solve(start, None, np.zeros((4, 3)), iterations=0).rotations
            pos = rng.normal(size=(4, 3)) * 0.6
            rot = quat_from_rotvec(rng.normal(size=(4, 3)))
            before = solver.objective(start, sk.rest_translations, pos, rot)
            previous = before
            for budget in (1, 2, 3, 5, 8, 13):
                result = solver.solve(start, None, pos, rot, iterations=budget)
                now = solver.objective(result.rotations, result.translations, pos, rot)
                assert now <= previous + 1e-12 * before  # more passes never make it worse
                previous = now


def test_cone_constraints_hold_for_every_result():
    sk = chain(5, 0.2)
    kinds, params = cones(sk, 25.0)
    rng = np.random.default_rng(5)
    for effectors in ([Effector("j5")], [Effector("j5"), Effector("j3", orientation_weight=0)]):
        solver = DmikSolver(sk, effectors, (kinds, params), FIXED)
        for _ in range(15):
            pos = rng.normal(size=(len(effectors), 3)) * 0.8
            rot = quat_from_rotvec(rng.normal(size=(len(effectors), 3)) * 2)
            start = random_pose(sk, rng, 1.0)  # far outside: brought inside first
            for budget in (0, 1, 7, 60):
                result = solver.solve(start, None, pos, rot, iterations=budget)
                assert violation_deg(kinds, params, result.rotations).max() < 1e-7
    # a sequence stays inside on every frame too
    solver = DmikSolver(sk, [Effector("j5")], (kinds, params), SolverSettings(translate_root=False, iterations=5))
    path = np.array([[0.3 * np.cos(a), 0.9, 0.3 * np.sin(a)] for a in np.linspace(0, 6, 40)])
    result = solver.solve_sequence(path[:, None])
    assert violation_deg(kinds, params, result.rotations).max() < 1e-7


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    angle=st.floats(2.0, 120.0),
    budget=st.integers(0, 40),
    acceleration=st.sampled_from([0, 3]),
    polish=st.sampled_from([0, 2]),
)
def test_a_solve_never_leaves_a_constraint_nor_worsens_the_start(seed, angle, budget, acceleration, polish):
    rng = np.random.default_rng(seed)
    sk = branched()
    kinds, params = cones(sk, angle)
    effectors = [Effector("l3"), Effector("r3", 1.0, (1.0, 0.0, 1.0)), Effector("l2", 0.5, 0.0)]
    solver = DmikSolver(sk, effectors, (kinds, params), SolverSettings(acceleration=acceleration, polish=polish))
    start = random_pose(sk, rng, 1.0)
    pos, rot = rng.normal(size=(3, 3)), quat_from_rotvec(rng.normal(size=(3, 3)) * 2)
    inside = solver.solve(start, None, pos, rot, iterations=0)
    result = solver.solve(start, None, pos, rot, iterations=budget)
    assert violation_deg(kinds, params, result.rotations).max() < 1e-7
    before = solver.objective(inside.rotations, inside.translations, pos, rot)
    assert solver.objective(result.rotations, result.translations, pos, rot) <= before * (1 + 1e-12)


def test_warm_start_from_its_own_solution_converges_within_two_passes():
    sk = branched()
    rng = np.random.default_rng(6)
    effectors = [Effector("l3"), Effector("r3", 1.0, 0.5), Effector("r2", 0.5, 0.0)]
    solver = DmikSolver(sk, effectors)
    for reachable in (True, False):
        for _ in range(5):
            if reachable:
                pos, rot = goals_of(sk, random_pose(sk, rng, 0.4), ["l3", "r3", "r2"])
            else:
                pos, rot = rng.normal(size=(3, 3)), quat_from_rotvec(rng.normal(size=(3, 3)))
            first = solver.solve(None, None, pos, rot, iterations=3000, tolerance=0.0)
            again = solver.solve(first.rotations, first.translations, pos, rot, iterations=50)
            assert int(again.passes) <= 2
            assert np.allclose(again.position_error, first.position_error, atol=1e-6)


def test_box_sweep_has_no_jumps():
    # dmik-notes section 8: the goal travels round the 8 corners of a box; the pose must follow smoothly
    sk = chain(5, 0.2)
    corners = np.array([[x, y, z] for x in (-0.25, 0.25) for y in (0.45, 0.75) for z in (-0.25, 0.25)])
    tour = corners[[0, 1, 3, 2, 6, 7, 5, 4, 0]]
    steps = np.linspace(0.0, 1.0, 40, endpoint=False)
    path = np.concatenate([a + (b - a) * steps[:, None] for a, b in zip(tour[:-1], tour[1:], strict=True)])
    goal_rot = np.tile(matrix_to_quat(np.eye(3)), (len(path), 1, 1))
    solver = DmikSolver(sk, [Effector("j5", orientation_weight=0.3)],
                        settings=SolverSettings(translate_root=False, iterations=30))  # fmt: skip
    result = solver.solve_sequence(path[:, None], goal_rot)
    step = np.linalg.norm(np.diff(path, axis=0), axis=-1).max()  # 1.5 cm between neighbouring goals
    turn = np.degrees(quat_angle_between(result.rotations[1:], result.rotations[:-1])).max(axis=-1)
    tip = frames(sk, result.rotations)[:, 5, :3, 3]
    assert turn[1:].max() < 8.0  # no joint flips between neighbouring goals
    assert np.linalg.norm(np.diff(tip, axis=0), axis=-1)[1:].max() < 2 * step
    assert np.all(result.position_error[1:] < 0.005)


def test_sequence_is_frame_by_frame_warm_start():
    sk = branched()
    rng = np.random.default_rng(7)
    effectors = [Effector("l3"), Effector("r3")]
    settings = SolverSettings(iterations=4, first_frame_iterations=30, extrapolate=0.0)
    solver = DmikSolver(sk, effectors, settings=settings)
    poses = [random_pose(sk, rng, 0.3)]
    for _ in range(5):
        poses.append(quat_normalize(quat_multiply(poses[-1], quat_from_rotvec(rng.normal(size=(8, 3)) * 0.05))))
    goals = [goals_of(sk, p, ["l3", "r3"]) for p in poses]
    pos = np.array([g[0] for g in goals])
    rot = np.array([g[1] for g in goals])
    seq = solver.solve_sequence(pos, rot)
    r, t = sk.rest_rotations, sk.rest_translations
    for f in range(len(poses)):
        one = solver.solve(r, t, pos[f], rot[f], iterations=30 if f == 0 else 4)
        assert np.allclose(one.rotations, seq.rotations[f]) and np.allclose(one.translations, seq.translations[f])
        assert int(one.passes) == seq.passes[f]
        r, t = one.rotations, one.translations


def circling_goals(sk: Skeleton, frames: int) -> np.ndarray:
    """``(frames, 1, 3)`` goals of the tip of ``chain(5, 0.2)``: once round a circle above the root, smoothly."""
    a = np.linspace(0.0, 2.0 * np.pi, frames)
    return np.stack([0.35 * np.cos(a), 0.75 + 0.1 * np.sin(2 * a), 0.35 * np.sin(a)], axis=-1)[:, None]


def test_an_extrapolated_warm_start_tracks_smooth_motion_closer():
    sk = chain(5, 0.2)
    path = circling_goals(sk, 120)
    errors = {}
    for fraction in (0.0, 0.7):
        settings = SolverSettings(translate_root=False, iterations=2, tolerance=0.0, extrapolate=fraction)
        result = DmikSolver(sk, [Effector("j5", orientation_weight=0.0)], settings=settings).solve_sequence(path)
        errors[fraction] = result.position_error[10:].mean()
    assert errors[0.7] < 0.6 * errors[0.0], errors


@pytest.mark.parametrize("constrained", [False, True])
def test_a_frame_starts_from_the_better_of_the_last_pose_and_its_extrapolation(constrained):
    # each frame of a sequence is the one-frame solve from whichever start fits its goals better: the previous
    # frame's pose, or that pose carried on by the change from the frame before (goals that turn back, where
    # carrying the motion on overshoots, and goals that go on, where it pays: both starts get picked)
    sk = branched()
    rng = np.random.default_rng(11)
    limits = cones(sk, 40.0) if constrained else None
    effectors = [Effector("l3"), Effector("r3", 1.0, 0.5), Effector("trunk", 0.5, 0.0)]
    # every frame the same budget (else a frame left far behind gets the first frame's: kernels.LAG_FLOOR)
    settings = SolverSettings(iterations=2, first_frame_iterations=2, tolerance=0.0, extrapolate=1.0)
    solver = DmikSolver(sk, effectors, limits, settings)
    poses = [random_pose(sk, rng, 0.3)]
    for f in range(30):
        turn = 0.15 if f % 6 < 3 else -0.3  # steady, then turning back
        poses.append(quat_normalize(quat_multiply(poses[-1], quat_from_rotvec(np.full((8, 3), turn / 3)))))
    goals = [goals_of(sk, p, ["l3", "r3", "trunk"]) for p in poses]
    pos, rot = np.array([g[0] for g in goals]), np.array([g[1] for g in goals])
    seq = solver.solve_sequence(pos, rot)
    picked = set()
    for f in range(2, len(pos)):
        r0, r1 = seq.rotations[f - 2], seq.rotations[f - 1]
        t0, t1 = seq.translations[f - 2], seq.translations[f - 1]
        moved = quat_multiply(r1, quat_multiply(quat_conjugate(r0), r1))
        starts = [(r1, t1), (moved, 2 * t1 - t0)]
        inside = [solver.solve(r, t, pos[f], rot[f], iterations=0) for r, t in starts]
        fits = [solver.objective(s.rotations, s.translations, pos[f], rot[f]) for s in inside]
        best = int(np.argmin(fits))
        picked.add(best)
        one = solver.solve(*starts[best], pos[f], rot[f])
        np.testing.assert_allclose(one.rotations, seq.rotations[f], atol=1e-9)
        np.testing.assert_allclose(one.translations, seq.translations[f], atol=1e-9)
    assert picked == {0, 1}


@pytest.mark.parametrize("translate", [False, True])
def test_the_gauss_newton_polish_converges_where_the_passes_crawl(translate):
    # from a start near reachable goals, three passes each ended by a Gauss-Newton step come orders of magnitude
    # closer than the passes alone (the step is exact for the objective's full Hessian, so it converges fast)
    sk = branched()
    rng = np.random.default_rng(3)
    effectors = [Effector("l3"), Effector("r3", 1.0, 0.5), Effector("trunk", 0.5, 0.0)]
    for _ in range(4):
        pose = random_pose(sk, rng, 0.3)
        pos, rot = goals_of(sk, pose, ["l3", "r3", "trunk"])
        start = quat_normalize(quat_multiply(pose, quat_from_rotvec(rng.normal(size=(8, 3)) * 0.05)))
        fits = {}
        for polish in (0, 3):
            settings = SolverSettings(iterations=3, tolerance=0.0, polish=polish, translate_root=translate)
            solver = DmikSolver(sk, effectors, settings=settings)
            result = solver.solve(start, None, pos, rot)
            fits[polish] = solver.objective(result.rotations, result.translations, pos, rot)
        assert fits[3] < 1e-3 * fits[0], fits


def test_the_polish_turns_a_hinge_about_its_axis_only():
    from retarget.constraints.hinge import pack_hinge
    from retarget.constraints.layout import KIND_HINGE

    sk = chain(3, 0.3)
    kinds = np.zeros(sk.num_joints, dtype=np.int64)
    params = np.zeros((sk.num_joints, PARAM_WIDTH))
    for j in (1, 2):  # two knees bending about x, from straight to 150 degrees
        kinds[j] = KIND_HINGE
        params[j] = pack_hinge(sk.rest_rotations[j], (0.0, 1.0, 0.0), (1.0, 0.0, 0.0), 0.0, np.radians(150.0))
    solver = DmikSolver(sk, [Effector("j3", orientation_weight=0.0)], (kinds, params),
                        SolverSettings(translate_root=False, polish=3, iterations=3))  # fmt: skip
    rng = np.random.default_rng(8)
    for _ in range(10):
        goal = rng.normal(size=(1, 3)) * 0.4 + (0.0, 0.4, 0.0)
        result = solver.solve(None, None, goal)
        assert violation_deg(kinds, params, result.rotations).max() < 1e-7
        for j in (1, 2):  # the knees turned about x alone
            assert np.abs(result.rotations[j, 1:3]).max() < 1e-9


def test_rectify_brings_every_frame_of_a_clip_inside_at_once():
    from retarget.constraints.compiled import rectify_all

    sk = branched()
    kinds, params = cones(sk, 20.0)
    solver = DmikSolver(sk, [Effector("l3")], (kinds, params))
    q = np.random.default_rng(12).normal(size=(25, sk.num_joints, 4))
    out = solver.rectify(q)
    assert out.shape == q.shape and np.all(q != out)  # the input is left as it was
    unit = q / np.linalg.norm(q, axis=-1, keepdims=True)
    expected = rectify_all(kinds, params, unit)
    same_hemisphere = np.sign(np.sum(out * expected, axis=-1, keepdims=True))
    np.testing.assert_allclose(out, expected * same_hemisphere, atol=1e-12)
    assert violation_deg(kinds, params, out).max() < 1e-7 and violation_deg(kinds, params, q).max() > 10.0
    with pytest.raises(SolverError):
        solver.rectify(q[0])


def test_a_missing_goal_rests_and_reports_nan():
    sk = branched()
    solver = DmikSolver(sk, [Effector("l3", orientation_weight=0), Effector("r3", orientation_weight=0)])
    goal = np.array([[-0.5, 0.7, 0.2], [np.nan, np.nan, np.nan]])
    alone = DmikSolver(sk, [Effector("l3", orientation_weight=0)]).solve(None, None, goal[:1], iterations=50)
    both = solver.solve(None, None, goal, iterations=50)
    assert np.isnan(both.position_error[1]) and both.position_error[0] == pytest.approx(alone.position_error[0])
    assert np.allclose(both.rotations, alone.rotations)
    # no goal rotations at all: position goals only, orientation errors unknown
    oriented = DmikSolver(sk, [Effector("l3")]).solve(None, None, goal[:1], None, iterations=50)
    assert np.isnan(oriented.orientation_error[0]) and oriented.position_error[0] < 1e-3


# --- normalisation of the point pairs --------------------------------------------------------------------


def _numpy_pass(sk, effectors, rotations, goal_pos, goal_rot, basis, dampening):
    """One rootward pass written out with the explicit seven point pairs per effector and numpy's eigh.

    ``basis(o, t)`` gives the basis length for a bone at ``o`` and a goal at ``t``."""
    rot = rotations.copy()
    joints = [sk.index(e.joint) for e in effectors]
    for b in range(sk.num_joints - 1, -1, -1):
        x = frames(sk, rot)
        o = x[b, :3, 3]
        moved, target, weights = [], [], []
        for e, j in zip(effectors, joints, strict=True):
            if b not in sk.chain(j):
                continue
            t = goal_pos[joints.index(j)]
            g = quat_to_matrix(goal_rot[joints.index(j)])
            moved.append(x[j, :3, 3] - o)
            target.append(t - o)
            weights.append(e.position_weight)
            s = basis(o, t)
            for a in range(3):
                for sign in (1.0, -1.0):
                    moved.append(sign * s * x[j, :3, a])
                    target.append(sign * s * g[:, a])
                    weights.append(e.orientation_weight[a] / 2)
        if not moved:
            continue
        q = rotation_eigh(np.array(moved), np.array(target), np.array(weights))
        angle = 2 * np.arctan2(np.linalg.norm(q[:3]), q[3])
        if angle > dampening:
            q = np.array([*(q[:3] / np.linalg.norm(q[:3]) * np.sin(dampening / 2)), np.cos(dampening / 2)])
        parent = matrix_to_quat(x[sk.parents[b], :3, :3]) if sk.parents[b] >= 0 else np.array([0, 0, 0, 1.0])
        rot[b] = quat_normalize(quat_multiply(quat_conjugate(parent), quat_multiply(q, quat_multiply(parent, rot[b]))))
    return rot


def test_compiled_pass_is_the_seven_point_pairs():
    sk = chain(4)
    rng = np.random.default_rng(8)
    effectors = [Effector("j4", 1.0, (1.0, 0.5, 0.0)), Effector("j2", 0.7, 1.0)]
    solver = DmikSolver(
        sk, effectors, settings=SolverSettings(translate_root=False, stabilize=False, acceleration=0, polish=0)
    )
    for _ in range(5):
        start = random_pose(sk, rng, 0.4)
        pos, rot = rng.normal(size=(2, 3)) * 0.5, quat_from_rotvec(rng.normal(size=(2, 3)))
        expected = _numpy_pass(sk, effectors, start, pos, rot, lambda o, t: solver.basis_length, np.radians(5))
        got = solver.solve(start, None, pos, rot, iterations=1, tolerance=0.0).rotations
        assert angle(got, expected).max() < 1e-9


def test_uniform_basis_length_descends():
    # the same basis length for every bone: every step lowers one objective and the passes settle; lengths that
    # grow with the bone-to-goal distance (the reference implementations) give each bone its own objective and
    # the passes keep undoing each other
    sk = chain(4)
    effectors = [Effector("j4"), Effector("j2")]
    pos = np.array([[0.6, 0.3, 0.2], [0.1, 0.4, -0.3]])
    rot = quat_from_rotvec(np.random.default_rng(1).normal(size=(2, 3)))
    solver = DmikSolver(sk, effectors, settings=FIXED)
    lengths = {"uniform": lambda o, t: solver.basis_length, "distance": lambda o, t: max(np.linalg.norm(t - o), 0.1)}
    history = {}
    for name, basis in lengths.items():
        r, values = sk.rest_rotations, []
        for _ in range(150):
            r = _numpy_pass(sk, effectors, r, pos, rot, basis, np.radians(5))
            values.append(solver.objective(r, sk.rest_translations, pos, rot))
        history[name] = np.array(values)
    uniform, distance = history["uniform"], history["distance"]
    assert np.all(np.diff(uniform) <= 1e-12)
    assert np.sum(np.diff(distance) > 1e-6) > 20  # it goes up again and again
    assert abs(uniform[-1] - uniform[-2]) < 1e-6 < abs(distance[-1] - distance[-2])
    assert uniform[-1] < 0.8 * distance[-20:].min()


def test_default_basis_length_makes_the_solve_independent_of_units():
    # a point beyond the tip, pulled out of reach while its frame is asked to turn away: position and orientation
    # conflict, and the basis length sets the trade. The same rig and goals in metres and in centimetres give the
    # same pose with the skeleton's own basis length; with the seed's unit basis vectors ("no normalisation")
    # the orientation goal weighs 10^4 times less in centimetres and the poses part.
    pos = np.array([[3.0, 0.5, 0.0]])
    rot = quat_from_rotvec(np.array([[np.pi / 2, 0.0, 0.0]]))
    results = {}
    for scale in (1.0, 100.0):
        sk = chain(4, 0.25 * scale)
        for name, length in (("auto", None), ("unit", 1.0)):
            settings = SolverSettings(translate_root=False, basis_length=length)
            solver = DmikSolver(sk, [Effector("j4", offset=(0.0, 0.25 * scale, 0.0))], settings=settings)
            results[name, scale] = solver.solve(None, None, pos * scale, rot, iterations=500, tolerance=0.0)
    auto = angle(results["auto", 1.0].rotations, results["auto", 100.0].rotations)
    unit = angle(results["unit", 1.0].rotations, results["unit", 100.0].rotations)
    assert np.degrees(auto).max() < 1e-5
    assert np.degrees(unit).max() > 5.0
    assert results["unit", 100.0].orientation_error[0] > 2 * results["unit", 1.0].orientation_error[0]


# --- the Python API --------------------------------------------------------------------------------------


def test_bad_input_is_refused_with_the_expected_shape():
    sk = chain(2)
    solver = DmikSolver(sk, [Effector("j2")])
    with pytest.raises(ValueError, match=r"goal_positions should be \(1, 3\)"):
        solver.solve(None, None, np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"goal_rotations should be"):
        solver.solve(None, None, np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="depth_falloff"):
        Effector("j2", depth_falloff=2.0)
    with pytest.raises(ValueError, match="orientation_weight"):
        Effector("j2", orientation_weight=(1.0, -1.0, 0.0))
    with pytest.raises(ValueError, match="constraints should be"):
        DmikSolver(sk, [Effector("j2")], (np.zeros(2, dtype=np.int64), np.zeros((2, PARAM_WIDTH))))
    no_turn = (np.array([2]), np.ones(1), np.zeros((1, 3)), np.zeros((1, 3)))
    assert _traversal(sk.parents, *no_turn, True)[0].tolist() == [1, 0]


# --- the aggregated pass ------------------------------------------------------------------------------------


def random_tree(rng: np.random.Generator, n: int) -> Skeleton:
    """``n`` joints, each hanging from a random earlier one, bones of about 0.2 m, the root off the origin."""
    parents = [-1] + [int(rng.integers(0, j)) for j in range(1, n)]
    offsets = rng.normal(size=(n, 3)) * 0.2
    offsets[0] = rng.normal(size=3) * 2.0
    return Skeleton.from_offsets([f"j{i}" for i in range(n)], parents, offsets)


@pytest.mark.parametrize("seed", range(12))
def test_aggregated_pass_takes_the_per_effector_steps(seed):
    # the subtree moments give each bone the same QCP sums as looping over its effectors: the same pose after
    # one pass and after several, with and without a free root, limits and the stabilize test
    rng = np.random.default_rng(seed)
    sk = random_tree(rng, int(rng.integers(4, 30)))
    n = sk.num_joints
    joints = rng.choice(n, size=min(n, int(rng.integers(1, 7))), replace=False)
    effectors = [
        Effector(
            int(j),
            float(rng.uniform(0.2, 1.0)),
            tuple(rng.uniform(0.0, 1.0, 3) * (rng.random() < 0.7)),
            offset=tuple(rng.normal(size=3) * 0.05 * (rng.random() < 0.5)),
        )
        for j in joints
    ]
    start = random_pose(sk, rng, 0.5)
    pos, rot = rng.normal(size=(len(effectors), 3)) * 0.5, quat_from_rotvec(rng.normal(size=(len(effectors), 3)))
    pos[rng.random(len(effectors)) < 0.15] = np.nan  # a missing goal rests
    constraints = cones(sk, float(rng.uniform(5.0, 90.0))) if seed % 2 else None
    for translate in (False, True):
        poses = []
        for aggregate in (False, True):
            settings = SolverSettings(
                translate_root=translate, acceleration=0, tolerance=0.0, aggregate=aggregate, polish=0
            )
            solver = DmikSolver(sk, effectors, constraints, settings)
            poses.append([solver.solve(start, None, pos, rot, iterations=it) for it in (1, 6)])
        for per_effector, aggregated in zip(*poses, strict=True):
            assert angle(per_effector.rotations, aggregated.rotations).max() < 1e-9
            assert np.abs(per_effector.translations - aggregated.translations).max() < 1e-9
            assert np.allclose(per_effector.position_error, aggregated.position_error, atol=1e-9, equal_nan=True)


def test_aggregated_pass_is_only_for_the_single_objective():
    # a shielding falloff gives each bone its own weights: the moments cannot be shared, the per-effector pass runs
    sk = chain(4)
    effectors = [Effector("j4"), Effector("j2", 0.5, 0.0, depth_falloff=0.3)]
    solver = DmikSolver(sk, effectors, settings=SolverSettings(aggregate=True))
    assert not solver.global_objective and not solver.aggregate
    plain = DmikSolver(sk, effectors, settings=SolverSettings(aggregate=False))
    pos = np.array([[0.3, 0.7, 0.2], [0.1, 0.4, 0.1]])
    a, b = solver.solve(None, None, pos), plain.solve(None, None, pos)
    assert np.array_equal(a.rotations, b.rotations)


def test_the_faster_pass_is_picked_by_the_effectors_per_joint():
    # a short chain sees few effector entries per joint (the per-effector pass is as fast); a long chain with a
    # leaf on every joint sees many (the aggregated pass is faster), unless the setting says otherwise
    assert not DmikSolver(chain(4), [Effector("j4")]).aggregate
    n = 40
    parents = [-1, *range(n - 1)] + list(range(n))
    offsets = np.tile([0.0, 0.1, 0.0], (2 * n, 1))
    sk = Skeleton.from_offsets([f"j{i}" for i in range(2 * n)], parents, offsets)
    leaves = [Effector(j) for j in range(n, 2 * n)]
    assert DmikSolver(sk, leaves).aggregate
    assert not DmikSolver(sk, leaves, settings=SolverSettings(aggregate=False)).aggregate


@pytest.mark.parametrize("polish", [0, 1])
def test_a_frame_whose_goals_jumped_gets_the_first_frames_budget(polish):
    # smooth motion is tracked on the ordinary budget; a frame whose goals jump (a cut, a capture glitch) is still
    # far off when its budget is spent, and gets the first frame's: it ends as close as the first frame does
    sk = branched()
    effectors = [Effector("l3"), Effector("r3", 1.0, 0.5), Effector("trunk", 0.5, 0.0)]
    rng = np.random.default_rng(5)
    start, other = random_pose(sk, rng, 0.3), random_pose(sk, rng, 0.5)
    steps = [quat_normalize(quat_multiply(start, quat_from_rotvec(np.full((8, 3), 0.01 * f)))) for f in range(6)]
    poses = steps[:3] + [other] + [quat_normalize(quat_multiply(other, quat_from_rotvec(np.full((8, 3), 0.01))))]
    goals = [goals_of(sk, p, ["l3", "r3", "trunk"]) for p in poses]
    pos, rot = np.array([g[0] for g in goals]), np.array([g[1] for g in goals])
    budget = SolverSettings(iterations=3, first_frame_iterations=200, polish=polish, extrapolate=0.0)
    seq = DmikSolver(sk, effectors, settings=budget).solve_sequence(pos, rot)
    assert seq.passes[1] <= 3 and seq.passes[2] <= 3 and seq.passes[4] <= 3  # tracking: the ordinary budget
    assert seq.passes[3] > 3  # the jump: more
    assert seq.position_error[3].max() < 1e-4
    same = DmikSolver(sk, effectors, settings=replace(budget, first_frame_iterations=3)).solve_sequence(pos, rot)
    assert same.passes[3] <= 3 and same.position_error[3].max() > 1e-3  # without it the jump is not caught up


def test_the_polished_default_stops_tracking_frames_early_and_the_first_frame_late():
    # with the polish a frame of smooth motion stops at POLISHED_TOLERANCE; a frame with the first frame's budget
    # (the first, from the rest pose) converges to PLAIN_TOLERANCE, as a solver with the tight tolerance set does
    from retarget.solver.dmik import PLAIN_TOLERANCE, POLISHED_TOLERANCE

    sk = branched()
    rng = np.random.default_rng(0)
    a, b = random_pose(sk, rng, 0.8), random_pose(sk, rng, 0.5)
    names = ["l3", "r3", "trunk", "l2", "r2"]
    clip = [goals_of(sk, quat_normalize(a + (b - a) * s), names) for s in np.linspace(0.0, 1.0, 40)]
    pos, rot = np.array([c[0] for c in clip]), np.array([c[1] for c in clip])
    pos[:, 0] *= 1.1  # the left hand a little out of reach: residuals stay, as when retargeting
    effectors = [Effector("l3"), Effector("r3", 1.0, 0.5), Effector("trunk", 0.5, 0.0), Effector("l2", 0.3, 0.0),
                 Effector("r2", 0.3, 0.0)]  # fmt: skip
    default = DmikSolver(sk, effectors)
    assert default.polish == 1
    assert (default.tolerance, default.long_tolerance) == (POLISHED_TOLERANCE, PLAIN_TOLERANCE)
    tight = DmikSolver(sk, effectors, settings=SolverSettings(tolerance=PLAIN_TOLERANCE))
    loose = DmikSolver(sk, effectors, settings=SolverSettings(tolerance=POLISHED_TOLERANCE))
    assert (tight.tolerance, tight.long_tolerance) == (PLAIN_TOLERANCE, PLAIN_TOLERANCE)
    got = {name: s.solve_sequence(pos, rot) for name, s in [("default", default), ("tight", tight), ("loose", loose)]}
    # the first frame: the tight tolerance's passes and pose, more passes than the loose tolerance's
    assert got["default"].passes[0] == got["tight"].passes[0] > got["loose"].passes[0]
    np.testing.assert_array_equal(got["default"].rotations[0], got["tight"].rotations[0])
    # the frames tracking motion: fewer passes than the tight tolerance's, some before the budget is spent
    assert got["default"].passes[1:].sum() < got["tight"].passes[1:].sum()
    assert got["default"].passes[1:].min() < default.iterations
    hinged = DmikSolver(sk, effectors, settings=SolverSettings(polish=0))
    assert (hinged.tolerance, hinged.long_tolerance) == (PLAIN_TOLERANCE, PLAIN_TOLERANCE)
