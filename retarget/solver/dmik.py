r"""DMIK: weighted multi-effector inverse kinematics by per-bone optimal rotations (see ``seed/DMIK.md``).

The objective. Each effector ``e`` pins a point on a joint (the joint origin plus an ``offset`` in the joint's
frame) and the joint's frame to a goal position :math:`t_e` and goal orientation :math:`G_e`. As the seed
describes, a goal is a set of up to seven point pairs: the origin pair :math:`p_e \leftrightarrow t_e`, and
for each basis axis :math:`A` with a non-zero weight the pairs :math:`\pm s X_A \leftrightarrow \pm s Y_A`
(:math:`X_A` the effector's axis, :math:`Y_A = G_e \hat A` the goal's). The basis pairs are free vectors:
they turn with the bones but are not translated, so a position weight and an orientation weight mean exactly
what they say (the seed's pairs :math:`p \pm sX \leftrightarrow t \pm sY` would add the orientation weight to
the position term as well), and the ``+/-`` keeps them out of the centroid that moves the root. The solver
minimises one objective for the whole skeleton,

.. math:: F = \sum_e \Big( w^{pos}_e \lVert p_e - t_e \rVert^2
          + s^2 \sum_A w^{ori}_{e,A} \lVert X_{e,A} - Y_{e,A} \rVert^2 \Big)

(each ``+/-`` basis pair carries half the axis weight).

Normalisation of the basis length (the seed's footnote 2). :math:`s` is the same for every bone and every
effector (``SolverSettings.basis_length``, by default the skeleton's mean bone length, so the result does
not depend on the file's units). Because the pairs of every bone are then the pairs of :math:`F`, each bone's
optimal rotation is an exact block-coordinate step on :math:`F`: a pass can never raise it. Scaling pairs by
the distance from the bone, as the reference implementations do, gives each bone a different objective;
proximal bones then undo distal ones and the solve does not settle (``dmik-notes.md`` section 11; the test
``test_uniform_basis_length_descends`` shows it). Leverage is not normalised away either: that a nearby
effector pulls a bone less than a distant one is the true gradient of :math:`F`, not an artefact.

Depth falloff. An intermediary effector (one with effectors below it) may shield them from the bones above
it: a bone sees an effector with its weights times the product of the ``depth_falloff`` of the intermediary
effectors on the joints strictly between the two. The default 1 shields nothing and keeps the single
objective :math:`F`. A falloff below 1 converges a little faster on exactly reachable goals, but when goals
conflict or cannot all be reached (the normal case when retargeting between different proportions) its fixed
point is no minimum of anything: on the CMU benchmark with other proportions falloff 0.5 leaves the hands,
feet and head about 50% further from their goals than falloff 1 (``benchmarks/bench_solver.py``). With a
shielding falloff the passes simply run to their fixed point: no acceleration, and the last pass is returned.

A pass. Bones that have effectors at or below them are visited children first (reverse topological order),
each exactly once, and each sees every effector of its subtree exactly once; bones with no effector below
are left alone. A bone's step is the weighted QCP rotation about its origin (:mod:`retarget.solver.qcp`),
built from the effectors' current and goal frames, clamped to the dampening angle, applied, and rectified
by the joint's constraint (:mod:`retarget.constraints.compiled`). Effector frames are updated as each bone
turns, so no bone ever sees stale ones. With ``stabilize`` a step that raises the bone's weighted deviation
(only a constraint can make it do so) is undone, which keeps the descent monotone. A free root
(``translate_root``) is solved last, undamped, as the rigid motion :math:`t = c_{target} - R c_{moved}` of
the position pairs' weighted centroids.

Acceleration. Block-coordinate descent converges linearly, slowly along the coupled torso and spine modes
(``dmik-notes.md`` section 11). A pass is a fixed-point map of the pose, so passes are accelerated by
Anderson mixing (``SolverSettings.acceleration``, the history depth): the pose is written in local
coordinates (the vector part of each visited bone's rotation relative to a base pose, and the root's
translation), the last few passes' changes give the least-squares extrapolation of the fixed point, and the
extrapolated pose, rectified, is kept only if it lowers :math:`F`; otherwise the plain pass is kept and the
history restarts from it. On the CMU benchmark this cuts the tracking error at 20 passes about fivefold.

Iterations. Passes repeat until no effector's error changes by more than ``tolerance`` between two passes, or
the budget is spent; the pose with the lowest :math:`F` is returned, so the result is never worse than the
warm start (brought inside the constraints first) whatever the constraints do.

Everything per frame is one compiled call on flat arrays (:func:`solve_frame`), and a clip is one compiled
loop over frames (:func:`solve_frames`) that warm-starts each frame from the previous solution.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from retarget.constraints.compiled import KIND_NONE, PARAM_WIDTH, rectify_into
from retarget.errors import SolverError
from retarget.skeleton import Skeleton
from retarget.solver._quat import get4, put4, qclamp_angle, qconj, qmatrix, qmul, qnormalize, qrot
from retarget.solver.qcp import rotation_from_entries

# --- the Python API --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Effector:
    """A goal for one joint: where its point should be and how its frame should be turned.

    Attributes:
        joint: the target joint, by index or by name/path.
        position_weight: weight of the position pair, per square metre of error.
        orientation_weight: weight of each basis axis (x, y, z of the joint's frame), or one number for all
            three; 0 turns an axis off. One radian of orientation error weighs about as much as
            ``basis_length`` metres of position error.
        depth_falloff: in ``[0, 1]``, how much the effectors *below* this one still pull the bones *above*
            it (1: fully, 0: not at all). Only matters for intermediary effectors.
        offset: the effector point in the joint's frame, metres (the goal position is for this point).
    """

    joint: int | str
    position_weight: float = 1.0
    orientation_weight: float | tuple[float, float, float] = 1.0
    depth_falloff: float = 1.0
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        ow = self.orientation_weight
        ow = (float(ow),) * 3 if np.isscalar(ow) else tuple(float(v) for v in ow)  # type: ignore[arg-type]
        if len(ow) != 3 or not all(np.isfinite(v) and v >= 0 for v in ow):
            raise SolverError(
                f"orientation_weight should be a number or 3 numbers >= 0, got {self.orientation_weight!r}"
            )
        object.__setattr__(self, "orientation_weight", ow)
        if not (np.isfinite(self.position_weight) and self.position_weight >= 0):
            raise SolverError(f"position_weight should be a number >= 0, got {self.position_weight!r}")
        if not 0.0 <= self.depth_falloff <= 1.0:
            raise SolverError(f"depth_falloff should be in [0, 1], got {self.depth_falloff!r}")
        off = tuple(float(v) for v in self.offset)
        if len(off) != 3 or not all(np.isfinite(off)):
            raise SolverError(f"offset should be 3 finite numbers (metres), got {self.offset!r}")
        object.__setattr__(self, "offset", off)


@dataclass(frozen=True)
class SolverSettings:
    """How hard and how carefully to solve.

    Attributes:
        iterations: pass budget per frame (and of :meth:`DmikSolver.solve`).
        first_frame_iterations: pass budget of the first frame of :meth:`DmikSolver.solve_sequence`.
        tolerance: metres; stop when no effector's error (the weighted RMS distance of its point pairs)
            changes by more than this between two passes.
        dampening: degrees, the largest rotation of one bone in one pass (not for a free root).
        stabilize: undo a bone's step when it raises the bone's weighted deviation (after rectification).
        translate_root: move the root(s) rigidly as well as turning them.
        basis_length: metres, the length ``s`` of the basis vectors of orientation goals, the same for every
            bone; ``None``: the skeleton's mean bone length.
        acceleration: history depth of the Anderson acceleration of passes (0 turns it off); see the module.
    """

    iterations: int = 20
    first_frame_iterations: int = 200
    tolerance: float = 1e-5
    dampening: float = 5.0
    stabilize: bool = True
    translate_root: bool = True
    basis_length: float | None = None
    acceleration: int = 3

    def __post_init__(self) -> None:
        if self.iterations < 0 or self.first_frame_iterations < 0:
            raise SolverError(f"iteration budgets should be >= 0, got {self.iterations}, {self.first_frame_iterations}")
        if not (self.tolerance >= 0):
            raise SolverError(f"tolerance should be >= 0 metres, got {self.tolerance!r}")
        if not (0 < self.dampening <= 180):
            raise SolverError(f"dampening should be in (0, 180] degrees, got {self.dampening!r}")
        if self.basis_length is not None and not (self.basis_length > 0):
            raise SolverError(f"basis_length should be > 0 metres or None, got {self.basis_length!r}")
        if not 0 <= self.acceleration <= 8:
            raise SolverError(f"acceleration should be a history depth in [0, 8], got {self.acceleration!r}")


@dataclass(frozen=True)
class SolveResult:
    """A solved pose, or one per frame (leading ``F`` axis) from :meth:`DmikSolver.solve_sequence`.

    Attributes:
        rotations: ``(..., J, 4)`` local rotations, xyzw.
        translations: ``(..., J, 3)`` local translations, metres (only roots change).
        position_error: ``(..., E)`` distance of each effector point from its goal, metres; NaN where the
            goal was not finite.
        orientation_error: ``(..., E)`` degrees between the joint's frame and its goal orientation (between the
            one weighted axis when only one is weighted; 0 when none is).
        passes: ``(...)`` passes used.
    """

    rotations: np.ndarray
    translations: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    passes: np.ndarray = field(default_factory=lambda: np.zeros((), dtype=np.int64))

    @property
    def root_translation(self) -> np.ndarray:
        """``(..., 3)`` local translation of the first joint (the root), metres."""
        return self.translations[..., 0, :]


class DmikSolver:
    """Solves a skeleton's pose for weighted position and orientation goals of several effectors.

    Example::

        solver = DmikSolver(skeleton, [Effector("LeftHand"), Effector("LeftForeArm", orientation_weight=0)])
        result = solver.solve(rotations, translations, goal_positions, goal_rotations)

    Args:
        skeleton: the skeleton to pose.
        effectors: the effectors; goals are passed to :meth:`solve` in this order.
        constraints: ``(kinds (J,) int64, params (J, PARAM_WIDTH) float64)`` from
            :mod:`retarget.constraints`, or ``None`` for free joints.
        settings: see :class:`SolverSettings`.

    Goals are in skeleton space, the space the root joint's local transform is relative to.
    """

    def __init__(
        self,
        skeleton: Skeleton,
        effectors: Sequence[Effector],
        constraints: tuple[np.ndarray, np.ndarray] | None = None,
        settings: SolverSettings | None = None,
    ) -> None:
        self.skeleton = skeleton
        self.effectors = tuple(effectors)
        self.settings = settings or SolverSettings()
        if not self.effectors:
            raise SolverError("a solver needs at least one effector")
        n = skeleton.num_joints
        if constraints is None:
            kinds = np.full(n, KIND_NONE, dtype=np.int64)
            params = np.zeros((n, PARAM_WIDTH))
        else:
            kinds = np.ascontiguousarray(constraints[0], dtype=np.int64)
            params = np.ascontiguousarray(constraints[1], dtype=np.float64)
            if kinds.shape != (n,) or params.shape != (n, PARAM_WIDTH):
                raise SolverError(
                    f"constraints should be kinds ({n},) and params ({n}, {PARAM_WIDTH}), "
                    f"got {kinds.shape} and {params.shape}"
                )
        self._kinds, self._params = kinds, params
        joints = np.array(
            [e.joint if isinstance(e.joint, int | np.integer) else skeleton.index(e.joint) for e in self.effectors],
            dtype=np.int64,
        )
        if np.any((joints < 0) | (joints >= n)):
            raise SolverError(f"effector joint indices should be in [0, {n}), got {joints.tolist()}")
        self.joints = joints
        self._offset = np.array([e.offset for e in self.effectors], dtype=np.float64)
        self._wpos = np.array([e.position_weight for e in self.effectors], dtype=np.float64)
        self._wori = np.array([e.orientation_weight for e in self.effectors], dtype=np.float64)
        falloff = np.array([e.depth_falloff for e in self.effectors], dtype=np.float64)
        self._order, self._start, self._list_eff, self._list_factor = _traversal(
            np.asarray(skeleton.parents), joints, falloff, self._offset, self._wori, self.settings.translate_root
        )
        # with every falloff factor 1 all bones descend on the one objective F; a shielding falloff gives each
        # bone its own, and then F is no merit function for the acceleration or for picking the best pass
        self.global_objective = bool(np.all(self._list_factor == 1.0))
        lengths = skeleton.bone_lengths[skeleton.bone_lengths > 1e-9]
        s = self.settings.basis_length
        self.basis_length = float(s if s is not None else (lengths.mean() if len(lengths) else 1.0))

    @property
    def num_effectors(self) -> int:
        return len(self.effectors)

    def _config(self, tolerance: float | None = None) -> np.ndarray:
        st = self.settings
        return np.array(
            [
                self.basis_length,
                np.radians(st.dampening),
                st.tolerance if tolerance is None else tolerance,
                float(st.translate_root),
                float(st.stabilize),
                float(st.acceleration if self.global_objective else 0),
                float(self.global_objective),
            ]
        )

    def _model(self):
        return (
            np.asarray(self.skeleton.parents, dtype=np.int64),
            self._order,
            self._start,
            self._list_eff,
            self._list_factor,
            self.joints,
            self._offset,
            self._wpos,
            self._wori,
            self._kinds,
            self._params,
        )

    def _pose(self, rotations, translations):
        n = self.skeleton.num_joints
        r = self.skeleton.rest_rotations if rotations is None else rotations
        t = self.skeleton.rest_translations if translations is None else translations
        r = np.array(r, dtype=np.float64, order="C")
        t = np.array(t, dtype=np.float64, order="C")
        if r.shape != (n, 4) or t.shape != (n, 3):
            raise SolverError(
                f"pose should be rotations ({n}, 4) and translations ({n}, 3), got {r.shape} and {t.shape}"
            )
        return r, t

    def _goals(self, goal_positions, goal_rotations, frames: bool):
        lead = "(F, " if frames else "("
        m = self.num_effectors
        gp = np.ascontiguousarray(goal_positions, dtype=np.float64)
        if gp.shape[-2:] != (m, 3) or gp.ndim != 2 + frames:
            raise SolverError(f"goal_positions should be {lead}{m}, 3), got {gp.shape}")
        if goal_rotations is None:
            return gp, np.full((*gp.shape[:-1], 4), np.nan)
        gr = np.ascontiguousarray(goal_rotations, dtype=np.float64)
        if gr.shape != (*gp.shape[:-1], 4):
            raise SolverError(f"goal_rotations should be {lead}{m}, 4) like the positions, got {gr.shape}")
        return gp, gr

    def solve(
        self,
        rotations: np.ndarray | None,
        translations: np.ndarray | None,
        goal_positions: np.ndarray,
        goal_rotations: np.ndarray | None = None,
        iterations: int | None = None,
        tolerance: float | None = None,
    ) -> SolveResult:
        """Solve one frame, warm-started from the given pose.

        Args:
            rotations: ``(J, 4)`` local rotations (xyzw) to start from; ``None``: the rest pose.
            translations: ``(J, 3)`` local translations, metres; ``None``: the rest pose.
            goal_positions: ``(E, 3)`` goal of each effector point, skeleton space, metres.
            goal_rotations: ``(E, 4)`` goal orientation of each effector's joint frame, skeleton space, xyzw;
                ``None``: no orientation goals.
            iterations: pass budget; ``None``: ``settings.iterations``.
            tolerance: metres; ``None``: ``settings.tolerance``.

        Returns:
            The pose and residuals. A starting pose outside the constraints is first brought inside them. A goal
            position or orientation that is not finite (NaN) is no goal: that part of the effector rests.
        """
        r, t = self._pose(rotations, translations)
        gp, gr = self._goals(goal_positions, goal_rotations, frames=False)
        m = self.num_effectors
        pos_err, ori_err = np.empty(m), np.empty(m)
        budget = self.settings.iterations if iterations is None else int(iterations)
        passes = solve_frame(*self._model(), self._config(tolerance), gp, gr, r, t, budget, pos_err, ori_err)
        return SolveResult(r, t, pos_err, ori_err, np.asarray(passes, dtype=np.int64))

    def solve_sequence(
        self,
        goal_positions: np.ndarray,
        goal_rotations: np.ndarray | None = None,
        rotations: np.ndarray | None = None,
        translations: np.ndarray | None = None,
    ) -> SolveResult:
        """Solve every frame of a clip, each warm-started from the previous frame's solution.

        Args:
            goal_positions: ``(F, E, 3)`` goals, skeleton space, metres.
            goal_rotations: ``(F, E, 4)`` xyzw goal orientations, or ``None`` for none.
            rotations, translations: ``(J, 4)``, ``(J, 3)`` pose the first frame starts from; ``None``: rest.

        Returns:
            A :class:`SolveResult` with a leading frame axis. The first frame has ``first_frame_iterations``
            passes, the others ``iterations``.
        """
        r0, t0 = self._pose(rotations, translations)
        gp, gr = self._goals(goal_positions, goal_rotations, frames=True)
        f, m = gp.shape[0], self.num_effectors
        n = self.skeleton.num_joints
        rot, trans = np.empty((f, n, 4)), np.empty((f, n, 3))
        pos_err, ori_err = np.empty((f, m)), np.empty((f, m))
        passes = np.zeros(f, dtype=np.int64)
        st = self.settings
        solve_frames(*self._model(), self._config(), gp, gr, r0, t0, st.first_frame_iterations, st.iterations,
                     rot, trans, pos_err, ori_err, passes)  # fmt: skip
        return SolveResult(rot, trans, pos_err, ori_err, passes)

    def objective(
        self,
        rotations: np.ndarray,
        translations: np.ndarray,
        goal_positions: np.ndarray,
        goal_rotations: np.ndarray | None = None,
    ) -> float:
        """The weighted objective ``F`` the solver minimises (square metres) for a pose and goals."""
        r, t = self._pose(rotations, translations)
        gp, gr = self._goals(goal_positions, goal_rotations, frames=False)
        return float(evaluate(*self._model(), self._config(), gp, gr, r, t))


def _traversal(parents, joints, falloff, offset, wori, translate_root):
    """Bones to visit (children first) and, per bone, the effectors of its subtree with their falloff factor.

    Returns ``order (T,)``, ``start (T + 1,)`` and the flattened lists ``effector (L,)``, ``factor (L,)``
    (CSR layout: bone ``order[i]`` sees ``effector[start[i]:start[i + 1]]``).
    """
    n = len(parents)
    on_joint: list[list[int]] = [[] for _ in range(n)]
    for e, j in enumerate(joints):
        on_joint[int(j)].append(e)
    lists: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    for e, j in enumerate(joints):
        factor, a = 1.0, int(j)
        while a >= 0:
            lists[a].append((e, factor))
            # effectors on ``a`` (other than on e's own joint) shield e from the bones above ``a``
            if a != j:
                for other in on_joint[a]:
                    factor *= falloff[other]
            a = int(parents[a])
    order, start, eff, fac = [], [0], [], []
    for b in range(n - 1, -1, -1):
        entries = lists[b]
        # a bone turning about its own origin moves nothing that is only a point at that origin (a free root
        # moves it all the same)
        moves = (parents[b] < 0 and translate_root) or any(
            joints[e] != b or wori[e].any() or np.any(offset[e] != 0) for e, _ in entries
        )
        if not entries or not moves or not any(f > 0 for _, f in entries):
            continue
        order.append(b)
        eff += [e for e, _ in entries]
        fac += [f for _, f in entries]
        start.append(len(eff))
    return (np.array(order, dtype=np.int64), np.array(start, dtype=np.int64), np.array(eff, dtype=np.int64),
            np.array(fac, dtype=np.float64))  # fmt: skip


# --- the compiled solver ---------------------------------------------------------------------------------
# Numba reference-counts every array passed to a compiled function, with an atomic operation that does not go
# away when the function is inlined. The hot code therefore keeps the state in a few packed arrays and makes
# one call per pass (``_pass``), not one per bone; below a pass only scalar and tuple helpers are called.

_BASIS, _DAMP, _TOL, _TRANSLATE, _STABILIZE, _ACCEL, _GLOBAL = range(7)  # cfg entries
# glob (J, 7): a joint's skeleton-space rotation (xyzw) and position
# goal (E, 14): position weight, summed orientation weight, goal point (3), diag(w) G^T (row-major 3x3)
# eff (E, 12): the effector point (3) and its orientation covariance R diag(w) G^T (row-major 3x3)
_WP, _WSUM, _T, _WG = 0, 1, 2, 5
_P, _N = 0, 3


@njit(cache=True, error_model="numpy")
def _forward(parents, rot, trans, glob):
    """Skeleton-space rotation and position of every joint (``glob``) from local ``rot``, ``trans``."""
    for j in range(parents.shape[0]):
        p = parents[j]
        q = get4(rot, j)
        if p < 0:
            put4(glob, j, q)
            glob[j, 4], glob[j, 5], glob[j, 6] = trans[j, 0], trans[j, 1], trans[j, 2]
        else:
            qp = get4(glob, p)
            put4(glob, j, qmul(qp, q))
            d = qrot(qp, (trans[j, 0], trans[j, 1], trans[j, 2]))
            glob[j, 4], glob[j, 5], glob[j, 6] = glob[p, 4] + d[0], glob[p, 5] + d[1], glob[p, 6] + d[2]


@njit(cache=True, error_model="numpy")
def _place_effectors(eff_joint, eff_offset, goal, glob, eff):
    """Effector points and orientation covariances ``R_joint diag(w) G^T`` from the joint frames."""
    for e in range(eff_joint.shape[0]):
        j = eff_joint[e]
        q = get4(glob, j)
        d = qrot(q, (eff_offset[e, 0], eff_offset[e, 1], eff_offset[e, 2]))
        eff[e, _P], eff[e, _P + 1], eff[e, _P + 2] = glob[j, 4] + d[0], glob[j, 5] + d[1], glob[j, 6] + d[2]
        r = qmatrix(q)
        for i in range(3):
            for k in range(3):
                eff[e, _N + 3 * i + k] = (
                    r[3 * i] * goal[e, _WG + k]
                    + r[3 * i + 1] * goal[e, _WG + 3 + k]
                    + r[3 * i + 2] * goal[e, _WG + 6 + k]
                )


@njit(cache=True, error_model="numpy")
def _prepare_goals(eff_wpos, eff_wori, goal_pos, goal_rot, ok, goal):
    """Per-frame weights, goal points and ``diag(w) G^T`` (``goal``). A goal position or orientation that is not
    finite switches that part of the effector off for the frame (``ok[e] = (position, orientation)``)."""
    for e in range(eff_wpos.shape[0]):
        ok[e, 0] = np.isfinite(goal_pos[e, 0]) and np.isfinite(goal_pos[e, 1]) and np.isfinite(goal_pos[e, 2])
        ok[e, 1] = True
        for a in range(4):
            ok[e, 1] = ok[e, 1] and np.isfinite(goal_rot[e, a])
        for a in range(3):
            goal[e, _T + a] = goal_pos[e, a] if ok[e, 0] else 0.0
        goal[e, _WP] = eff_wpos[e] if ok[e, 0] else 0.0
        g = qmatrix(qnormalize(get4(goal_rot, e)) if ok[e, 1] else (0.0, 0.0, 0.0, 1.0))
        goal[e, _WSUM] = 0.0
        for a in range(3):
            w = eff_wori[e, a] if ok[e, 1] else 0.0
            goal[e, _WSUM] += w
            for k in range(3):
                goal[e, _WG + 3 * a + k] = w * g[3 * k + a]


@njit(cache=True, error_model="numpy")
def _effector_errors(goal, eff, s2, err):
    """The objective F and each effector's error: the weighted RMS distance of its point pairs (metres)."""
    total = 0.0
    for e in range(goal.shape[0]):
        dx, dy, dz = eff[e, _P] - goal[e, _T], eff[e, _P + 1] - goal[e, _T + 1], eff[e, _P + 2] - goal[e, _T + 2]
        fe = goal[e, _WP] * (dx * dx + dy * dy + dz * dz)
        if goal[e, _WSUM] > 0.0:
            fe += 2.0 * s2 * max(0.0, goal[e, _WSUM] - (eff[e, _N] + eff[e, _N + 4] + eff[e, _N + 8]))
        total += fe
        w = goal[e, _WP] + goal[e, _WSUM]
        err[e] = np.sqrt(fe / w) if w > 0.0 else 0.0
    return total


@njit(cache=True, error_model="numpy")
def _pass(order, start, parents, list_eff, list_factor, kinds, params, cfg, goal, rot, trans, glob, eff, qbuf):
    """One pass: each visited bone, children first, takes its step (best rotation and, for a free root,
    translation; clamp; rectify; keep unless it makes the bone's deviation worse); effectors follow each step."""
    s2 = cfg[_BASIS] * cfg[_BASIS]
    half_damp_cos = np.cos(0.5 * cfg[_DAMP])
    for bi in range(order.shape[0]):
        b = order[bi]
        lo, hi = start[bi], start[bi + 1]
        ox, oy, oz = glob[b, 4], glob[b, 5], glob[b, 6]
        # covariance M = sum w u v^T of the bone-centred pairs, E0, and the position pairs' centroid sums
        m00 = m01 = m02 = m10 = m11 = m12 = m20 = m21 = m22 = 0.0
        e0 = wtot = 0.0
        cux = cuy = cuz = cvx = cvy = cvz = 0.0
        for li in range(lo, hi):
            f = list_factor[li]
            if f <= 0.0:
                continue
            e = list_eff[li]
            w = f * goal[e, _WP]
            if w > 0.0:
                ax, ay, az = eff[e, _P] - ox, eff[e, _P + 1] - oy, eff[e, _P + 2] - oz
                bx, by, bz = goal[e, _T] - ox, goal[e, _T + 1] - oy, goal[e, _T + 2] - oz
                wax, way, waz = w * ax, w * ay, w * az
                m00 += wax * bx
                m01 += wax * by
                m02 += wax * bz
                m10 += way * bx
                m11 += way * by
                m12 += way * bz
                m20 += waz * bx
                m21 += waz * by
                m22 += waz * bz
                e0 += 0.5 * w * (ax * ax + ay * ay + az * az + bx * bx + by * by + bz * bz)
                wtot += w
                cux += wax
                cuy += way
                cuz += waz
                cvx += w * bx
                cvy += w * by
                cvz += w * bz
            if goal[e, _WSUM] > 0.0:
                fs = f * s2
                m00 += fs * eff[e, _N]
                m01 += fs * eff[e, _N + 1]
                m02 += fs * eff[e, _N + 2]
                m10 += fs * eff[e, _N + 3]
                m11 += fs * eff[e, _N + 4]
                m12 += fs * eff[e, _N + 5]
                m20 += fs * eff[e, _N + 6]
                m21 += fs * eff[e, _N + 7]
                m22 += fs * eff[e, _N + 8]
                e0 += fs * goal[e, _WSUM]
        is_root = parents[b] < 0
        free_root = is_root and cfg[_TRANSLATE] > 0.0
        translate = free_root and wtot > 0.0
        gap = 0.0
        if translate:
            # centre both point sets on their weighted centroids: the rotation is then about the centroid
            cux, cuy, cuz = cux / wtot, cuy / wtot, cuz / wtot
            cvx, cvy, cvz = cvx / wtot, cvy / wtot, cvz / wtot
            m00 -= wtot * cux * cvx
            m01 -= wtot * cux * cvy
            m02 -= wtot * cux * cvz
            m10 -= wtot * cuy * cvx
            m11 -= wtot * cuy * cvy
            m12 -= wtot * cuy * cvz
            m20 -= wtot * cuz * cvx
            m21 -= wtot * cuz * cvy
            m22 -= wtot * cuz * cvz
            e0 -= 0.5 * wtot * (cux * cux + cuy * cuy + cuz * cuz + cvx * cvx + cvy * cvy + cvz * cvz)
            gap = wtot * ((cux - cvx) ** 2 + (cuy - cvy) ** 2 + (cuz - cvz) ** 2)
        q = rotation_from_entries((m00, m01, m02, m10, m11, m12, m20, m21, m22), e0)
        if not free_root and q[3] < half_damp_cos:
            q = qclamp_angle(q, cfg[_DAMP])
        qb = get4(glob, b)
        qp = (0.0, 0.0, 0.0, 1.0) if is_root else get4(glob, parents[b])
        local = qnormalize(qmul(qconj(qp), qmul(q, qb)))
        if kinds[b] != KIND_NONE:
            local = _rectified(kinds[b], params[b], local, qbuf)
        new = qmul(qp, local)
        d0, d1, d2, d3, d4, d5, d6, d7, d8 = qmatrix(qmul(new, qconj(qb)))
        # tr(D M) - tr(M): half the decrease of the bone's weighted deviation (plus the centroid term for a root)
        gain = d0 * m00 + d1 * m10 + d2 * m20 + d3 * m01 + d4 * m11 + d5 * m21 + d6 * m02 + d7 * m12 + d8 * m22
        gain -= m00 + m11 + m22
        if cfg[_STABILIZE] > 0.0 and 2.0 * gain + gap < -1e-12 * (e0 + gap):
            continue
        tx = ty = tz = 0.0
        if translate:
            tx = cvx - (d0 * cux + d1 * cuy + d2 * cuz)
            ty = cvy - (d3 * cux + d4 * cuy + d5 * cuz)
            tz = cvz - (d6 * cux + d7 * cuy + d8 * cuz)
            trans[b, 0] += tx
            trans[b, 1] += ty
            trans[b, 2] += tz
            glob[b, 4] += tx
            glob[b, 5] += ty
            glob[b, 6] += tz
        put4(rot, b, local)
        put4(glob, b, new)
        for li in range(lo, hi):
            e = list_eff[li]
            ax, ay, az = eff[e, _P] - ox, eff[e, _P + 1] - oy, eff[e, _P + 2] - oz
            eff[e, _P] = ox + tx + d0 * ax + d1 * ay + d2 * az
            eff[e, _P + 1] = oy + ty + d3 * ax + d4 * ay + d5 * az
            eff[e, _P + 2] = oz + tz + d6 * ax + d7 * ay + d8 * az
            if goal[e, _WSUM] > 0.0:
                for k in range(3):
                    n0, n1, n2 = eff[e, _N + k], eff[e, _N + 3 + k], eff[e, _N + 6 + k]
                    eff[e, _N + k] = d0 * n0 + d1 * n1 + d2 * n2
                    eff[e, _N + 3 + k] = d3 * n0 + d4 * n1 + d5 * n2
                    eff[e, _N + 6 + k] = d6 * n0 + d7 * n1 + d8 * n2


@njit(cache=True, error_model="numpy")
def _rectified(kind, row, q, qbuf):
    """The allowed local rotation nearest to the 4-tuple ``q`` (``qbuf``: a (4,) scratch array)."""
    qbuf[0], qbuf[1], qbuf[2], qbuf[3] = q
    rectify_into(kind, row, qbuf, qbuf)
    return qnormalize((qbuf[0], qbuf[1], qbuf[2], qbuf[3]))


@njit(cache=True, error_model="numpy")
def _rectify_pose(kinds, params, rot, qbuf):
    """Normalise every local rotation and bring it inside its joint's constraint."""
    for j in range(kinds.shape[0]):
        q = qnormalize(get4(rot, j))
        if kinds[j] != KIND_NONE:
            q = _rectified(kinds[j], params[j], q, qbuf)
        put4(rot, j, q)


@njit(cache=True, error_model="numpy")
def _final_errors(eff_joint, eff_wori, goal_rot, ok, goal, eff, glob, pos_err, ori_err):
    """Distance (metres) and angle (degrees) of each effector from its goal; NaN for a goal that was not
    finite, 0 degrees for an effector with no orientation weight."""
    for e in range(eff_joint.shape[0]):
        dx, dy, dz = eff[e, _P] - goal[e, _T], eff[e, _P + 1] - goal[e, _T + 1], eff[e, _P + 2] - goal[e, _T + 2]
        pos_err[e] = np.sqrt(dx * dx + dy * dy + dz * dz) if ok[e, 0] else np.nan
        axes = 0
        one = 0
        for a in range(3):
            if eff_wori[e, a] > 0.0:
                axes += 1
                one = a
        if axes == 0:
            ori_err[e] = 0.0
        elif not ok[e, 1]:
            ori_err[e] = np.nan
        else:
            r = qmul(qconj(qnormalize(get4(goal_rot, e))), get4(glob, eff_joint[e]))
            if axes >= 2:
                s = np.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
                ori_err[e] = np.degrees(2.0 * np.arctan2(s, abs(r[3])))
            else:
                v = qrot(r, (1.0 if one == 0 else 0.0, 1.0 if one == 1 else 0.0, 1.0 if one == 2 else 0.0))
                ori_err[e] = np.degrees(np.arccos(min(1.0, max(-1.0, v[one]))))


@njit(cache=True, error_model="numpy")
def _chart(order, parents, rot0, rot, trans, x):
    """Coordinates of a pose near ``rot0``: the vector part of ``rot0^-1 rot`` of each visited bone (``w >= 0``),
    then the translation of each visited root."""
    k = 0
    for i in range(order.shape[0]):
        b = order[i]
        r = qmul(qconj(get4(rot0, b)), get4(rot, b))
        sign = 1.0 if r[3] >= 0.0 else -1.0
        x[k], x[k + 1], x[k + 2] = sign * r[0], sign * r[1], sign * r[2]
        k += 3
        if parents[b] < 0:
            x[k], x[k + 1], x[k + 2] = trans[b, 0], trans[b, 1], trans[b, 2]
            k += 3


@njit(cache=True, error_model="numpy")
def _unchart(order, parents, rot0, x, rot, trans):
    """The pose of coordinates ``x`` (inverse of :func:`_chart`; a vector part longer than 1 is a half turn)."""
    k = 0
    for i in range(order.shape[0]):
        b = order[i]
        vx, vy, vz = x[k], x[k + 1], x[k + 2]
        k += 3
        s = vx * vx + vy * vy + vz * vz
        if s > 1.0:
            r = np.sqrt(s)
            vx, vy, vz, s = vx / r, vy / r, vz / r, 1.0
        put4(rot, b, qnormalize(qmul(get4(rot0, b), (vx, vy, vz, np.sqrt(1.0 - s)))))
        if parents[b] < 0:
            trans[b, 0], trans[b, 1], trans[b, 2] = x[k], x[k + 1], x[k + 2]
            k += 3


@njit(cache=True, error_model="numpy")
def _anderson(x, g, f_prev, g_prev, d_f, d_g, count, gram, coef, out):
    """Anderson mixing (type II) of the pass map ``x -> g`` (coordinates of :func:`_chart`).

    The residual of a pass is ``f = g - x``. The changes of ``f`` and ``g`` between passes are kept in the rows
    of ``d_f`` and ``d_g`` (a ring buffer as deep as they have rows); ``coef`` minimises ``|f - d_f^T coef|``
    and the candidate is ``out = g - d_g^T coef``, or ``g`` itself without history. ``count`` is the number of
    changes recorded since the last restart, -1 right after one (no previous pass). Returns the new count.
    """
    depth, dim = d_f.shape
    if count >= 0:
        slot = count % depth
        for i in range(dim):
            d_f[slot, i] = (g[i] - x[i]) - f_prev[i]
            d_g[slot, i] = g[i] - g_prev[i]
        count += 1
    else:
        count = 0
    for i in range(dim):
        f_prev[i] = g[i] - x[i]
        g_prev[i] = g[i]
        out[i] = g[i]
    k = min(count, depth)
    if k == 0:
        return count
    trace = 0.0
    for a in range(k):
        s = 0.0
        for i in range(dim):
            s += d_f[a, i] * f_prev[i]
        coef[a] = s
        for c in range(a, k):
            s = 0.0
            for i in range(dim):
                s += d_f[a, i] * d_f[c, i]
            gram[a, c] = s
            gram[c, a] = s
        trace += gram[a, a]
    if not (trace > 0.0):
        return count
    for a in range(k):
        gram[a, a] += 1e-10 * trace  # ridge: the changes become collinear as the passes converge
    # Cholesky solve of the small positive definite system
    for c in range(k):
        s = gram[c, c]
        for j in range(c):
            s -= gram[c, j] * gram[c, j]
        if not (s > 0.0):
            return count
        d = np.sqrt(s)
        gram[c, c] = d
        for r in range(c + 1, k):
            s = gram[r, c]
            for j in range(c):
                s -= gram[r, j] * gram[c, j]
            gram[r, c] = s / d
    for r in range(k):
        s = coef[r]
        for j in range(r):
            s -= gram[r, j] * coef[j]
        coef[r] = s / gram[r, r]
    for r in range(k - 1, -1, -1):
        s = coef[r]
        for j in range(r + 1, k):
            s -= gram[j, r] * coef[j]
        coef[r] = s / gram[r, r]
    for a in range(k):
        for i in range(dim):
            out[i] -= coef[a] * d_g[a, i]
    return count


@njit(cache=True, error_model="numpy")
def solve_frame(parents, order, start, list_eff, list_factor, eff_joint, eff_offset, eff_wpos, eff_wori, kinds,
                params, cfg, goal_pos, goal_rot, rot, trans, iterations, pos_err, ori_err):  # fmt: skip
    """Solve one frame in place: ``rot`` (J, 4) and ``trans`` (J, 3) hold the warm start and get the result.

    ``goal_pos`` (E, 3) and ``goal_rot`` (E, 4) are the goals in skeleton space; ``pos_err``, ``ori_err`` (E,)
    receive the residuals (metres, degrees). The model arrays come from :class:`DmikSolver`. Returns the
    number of passes used.
    """
    n = parents.shape[0]
    ne = eff_joint.shape[0]
    ok = np.empty((ne, 2), dtype=np.bool_)
    goal = np.empty((ne, 14))
    _prepare_goals(eff_wpos, eff_wori, goal_pos, goal_rot, ok, goal)
    glob = np.empty((n, 7))
    eff = np.empty((ne, 12))
    err = np.empty(ne)
    prev = np.empty(ne)
    s2 = cfg[_BASIS] * cfg[_BASIS]
    qbuf = np.empty(4)
    _rectify_pose(kinds, params, rot, qbuf)
    _forward(parents, rot, trans, glob)
    _place_effectors(eff_joint, eff_offset, goal, glob, eff)
    best = _effector_errors(goal, eff, s2, prev)
    best_rot = rot.copy()
    best_trans = trans.copy()
    # Anderson acceleration state, in coordinates about ``base`` (re-based at every restart)
    depth = int(cfg[_ACCEL])
    dim = 3 * order.shape[0]
    for i in range(order.shape[0]):
        if parents[order[i]] < 0:
            dim += 3
    base = rot.copy()
    x = np.empty(dim)
    _chart(order, parents, base, rot, trans, x)
    g = np.empty(dim)
    cand = np.empty(dim)
    f_prev = np.empty(dim)
    g_prev = np.empty(dim)
    rows = max(depth, 1)
    d_f = np.empty((rows, dim))
    d_g = np.empty((rows, dim))
    gram = np.empty((rows, rows))
    coef = np.empty(rows)
    plain_rot = rot.copy()
    plain_trans = trans.copy()
    plain_eff = eff.copy()
    cand_err = np.empty(ne)
    count = -1
    passes = 0
    current = True  # whether glob holds the frames of rot/trans (a pass leaves its descendants' frames stale)
    for _ in range(iterations):
        if not current:
            _forward(parents, rot, trans, glob)
        _pass(order, start, parents, list_eff, list_factor, kinds, params, cfg, goal, rot, trans, glob, eff, qbuf)
        current = False
        passes += 1
        total = _effector_errors(goal, eff, s2, err)  # the effectors followed every step
        if depth > 0:
            _chart(order, parents, base, rot, trans, g)
            count = _anderson(x, g, f_prev, g_prev, d_f, d_g, count, gram, coef, cand)
            if count == 0:
                x[:] = g
            else:
                plain_rot[:, :] = rot
                plain_trans[:, :] = trans
                plain_eff[:, :] = eff
                _unchart(order, parents, base, cand, rot, trans)
                for b in order:
                    if kinds[b] != KIND_NONE:
                        put4(rot, b, _rectified(kinds[b], params[b], get4(rot, b), qbuf))
                _forward(parents, rot, trans, glob)
                _place_effectors(eff_joint, eff_offset, goal, glob, eff)
                cand_total = _effector_errors(goal, eff, s2, cand_err)
                if cand_total < total:
                    total = cand_total
                    err[:] = cand_err
                    current = True
                else:
                    # the extrapolation did not pay: keep the plain pass and restart the history about it
                    rot[:, :] = plain_rot
                    trans[:, :] = plain_trans
                    eff[:, :] = plain_eff
                    base[:, :] = rot
                    count = -1
                _chart(order, parents, base, rot, trans, x)
        if total < best or cfg[_GLOBAL] == 0.0:
            best = total
            best_rot[:, :] = rot
            best_trans[:, :] = trans
        change = 0.0
        for e in range(ne):
            change = max(change, abs(err[e] - prev[e]))
            prev[e] = err[e]
        if change <= cfg[_TOL]:
            break
    rot[:, :] = best_rot
    trans[:, :] = best_trans
    _forward(parents, rot, trans, glob)
    _place_effectors(eff_joint, eff_offset, goal, glob, eff)
    _final_errors(eff_joint, eff_wori, goal_rot, ok, goal, eff, glob, pos_err, ori_err)
    return passes


@njit(cache=True, error_model="numpy")
def evaluate(parents, order, start, list_eff, list_factor, eff_joint, eff_offset, eff_wpos, eff_wori, kinds,
             params, cfg, goal_pos, goal_rot, rot, trans):  # fmt: skip
    """The objective F (square metres) of a pose (``rot`` (J, 4), ``trans`` (J, 3)) for the goals."""
    ne = eff_joint.shape[0]
    ok = np.empty((ne, 2), dtype=np.bool_)
    goal = np.empty((ne, 14))
    _prepare_goals(eff_wpos, eff_wori, goal_pos, goal_rot, ok, goal)
    glob = np.empty((parents.shape[0], 7))
    eff = np.empty((ne, 12))
    _forward(parents, rot, trans, glob)
    _place_effectors(eff_joint, eff_offset, goal, glob, eff)
    return _effector_errors(goal, eff, cfg[_BASIS] * cfg[_BASIS], np.empty(ne))


@njit(cache=True, error_model="numpy")
def solve_frames(parents, order, start, list_eff, list_factor, eff_joint, eff_offset, eff_wpos, eff_wori, kinds,
                 params, cfg, goal_pos, goal_rot, rot0, trans0, first_iterations, iterations, rot, trans, pos_err,
                 ori_err, passes):  # fmt: skip
    """Solve frames ``goal_pos`` (F, E, 3), ``goal_rot`` (F, E, 4) in order, each warm-started from the one
    before (the first from ``rot0`` (J, 4), ``trans0`` (J, 3)); results go to ``rot`` (F, J, 4), ``trans``
    (F, J, 3), ``pos_err``, ``ori_err`` (F, E) and ``passes`` (F,)."""
    for f in range(goal_pos.shape[0]):
        if f == 0:
            rot[0, :, :] = rot0
            trans[0, :, :] = trans0
        else:
            rot[f, :, :] = rot[f - 1]
            trans[f, :, :] = trans[f - 1]
        budget = first_iterations if f == 0 else iterations
        passes[f] = solve_frame(parents, order, start, list_eff, list_factor, eff_joint, eff_offset, eff_wpos,
                                eff_wori, kinds, params, cfg, goal_pos[f], goal_rot[f], rot[f], trans[f], budget,
                                pos_err[f], ori_err[f])  # fmt: skip
