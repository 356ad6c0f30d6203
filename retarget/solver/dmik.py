r"""DMIK: weighted multi-effector inverse kinematics by per-bone optimal rotations (see ``docs/dmik.md``).

The objective. Each effector ``e`` pins a point on a joint (the joint origin plus an ``offset`` in the joint's
frame) and the joint's frame to a goal position :math:`t_e` and goal orientation :math:`G_e`. As in DMIK
(``docs/dmik.md`` section 1), a goal is a set of up to seven point pairs: the origin pair
:math:`p_e \leftrightarrow t_e`, and for each basis axis :math:`A` with a non-zero weight the pairs
:math:`\pm s X_A \leftrightarrow \pm s Y_A` (:math:`X_A` the effector's axis, :math:`Y_A = G_e \hat A` the
goal's). The basis pairs are free vectors: they turn with the bones but are not translated, so a position
weight and an orientation weight mean exactly what they say (the reference implementations' pairs
:math:`p \pm sX \leftrightarrow t \pm sY` would add the orientation weight to the position term as well),
and the ``+/-`` keeps them out of the centroid that moves the root. The solver
minimises one objective for the whole skeleton,

.. math:: F = \sum_e \Big( w^{pos}_e \lVert p_e - t_e \rVert^2
          + s^2 \sum_A w^{ori}_{e,A} \lVert X_{e,A} - Y_{e,A} \rVert^2 \Big)

(each ``+/-`` basis pair carries half the axis weight).

Normalisation of the basis length (``docs/dmik.md`` section 2). :math:`s` is the same for every bone and every
effector (``SolverSettings.basis_length``, by default the skeleton's mean bone length, so the result does
not depend on the file's units). Because the pairs of every bone are then the pairs of :math:`F`, each bone's
optimal rotation is an exact block-coordinate step on :math:`F`: a pass can never raise it. Scaling pairs by
the distance from the bone, as the reference implementations do, gives each bone a different objective;
proximal bones then undo distal ones and the solve does not settle (``docs/dmik.md`` section 2; the test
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
by the joint's constraint (:mod:`retarget.constraints.compiled`). A hinge joint's step is instead the exact best
turn about its axis (a closed form from the same covariance), then held to its range: the free turn with its
swing dropped is not the best turn about the axis, and on chains of single-axis hinges (a robot's hip, three
hinges in a row) it stalls far from goals the chain can reach. Effector frames are updated as each bone
turns, so no bone ever sees stale ones. With ``stabilize`` a step that raises the bone's weighted deviation
(only a constraint can make it do so) is undone, which keeps the descent monotone. A free root
(``translate_root``) is solved last, undamped, as the rigid motion :math:`t = c_{target} - R c_{moved}` of
the position pairs' weighted centroids (when the centred covariance is down to rounding, e.g. one point, the
root only moves: the turn about a single point is undefined).

The cost of a pass. Looping over every effector of each bone's subtree costs O(effectors x depth). With the
single objective the sums a bone needs (the QCP covariance :math:`M = \sum w u v^\top`, :math:`E_0` and the
centroid sums, :math:`u = p - o`, :math:`v = t - o` about the bone's origin :math:`o`) are moments of its
subtree's effectors, and moments compose: a bone's are its own effectors' plus its children's after their steps,
moved to its origin (:math:`u \to u + \delta` expands each moment in lower ones), and its own step turns them
(:math:`S_u \to D S_u`, :math:`S_{uv} \to D S_{uv}`, :math:`N \to D N`; the norms do not change). One sweep
over the joints, children first, thus takes the same steps in O(joints + effectors)
(``SolverSettings.aggregate``); the effectors are placed once after the pass.

Acceleration. Block-coordinate descent converges linearly, slowly along the coupled torso and spine modes
(``docs/dmik.md`` section 2). A pass is a fixed-point map of the pose, so passes are accelerated by
Anderson mixing (``SolverSettings.acceleration``, the history depth): the pose is written in local
coordinates (the vector part of each visited bone's rotation relative to a base pose, and the root's
translation), the last few passes' changes give the least-squares extrapolation of the fixed point, and the
extrapolated pose, rectified, is kept only if it lowers :math:`F`; otherwise the plain pass is kept and the
history restarts from it. On the CMU benchmark this cuts the tracking error at 20 passes about fivefold.

Iterations. Passes repeat until no effector's error changes by more than ``tolerance`` between two passes, or
the budget is spent; the pose with the lowest :math:`F` is returned, so the result is never worse than the
warm start (brought inside the constraints first) whatever the constraints do. The warm start of a frame is the
previous frame's pose or, when it fits better, that pose carried on by part of the change from the frame before
(``SolverSettings.extrapolate``); the passes may end in Gauss-Newton steps on every bone at once
(``SolverSettings.polish``); ``docs/dmik.md`` section 2b has both, with their figures.

A clip is one compiled loop over frames on flat arrays (:func:`retarget.solver.kernels.solve_frames`) that
warm-starts each frame from the previous solution; one frame is solved as a clip of one. This module is the
Python face of the solver: the goals, settings and model arrays; the kernels live in
:mod:`retarget.solver.kernels` and the accelerator in :mod:`retarget.solver.anderson`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from retarget.constraints.compiled import KIND_NONE, PARAM_WIDTH
from retarget.constraints.layout import KIND_HINGE
from retarget.errors import SolverError
from retarget.skeleton import Skeleton
from retarget.solver.kernels import (
    CFG_WIDTH,
    POLISH_MAX_COORDINATES,
    PolishStep,
    evaluate,
    no_polish_work,
    polish_coordinates,
    polish_work,
    solve_frames,
)

AGGREGATE_ABOVE = 3.0
"""Effector entries per joint (the sum over the visited bones of the effectors they see, over the joints) above
which the aggregated pass is the faster (it costs about as much as the per-effector pass at 2.5 to 3 per joint:
``benchmarks/bench_scaling.py``; the CMU humanoid of ``bench_solver.py`` has 2.6)."""
PLAIN_ITERATIONS = 20
"""The pass budget per frame when ``SolverSettings.iterations`` is unset and the frame ends without the polish."""
POLISHED_ITERATIONS = 8
"""The pass budget per frame when ``SolverSettings.iterations`` is unset and the passes end in the polish: on the
CMU benchmark with the humanoid limits up to 8 passes (stopped at :data:`POLISHED_TOLERANCE`, 6.3 on average)
and the polish come closer to the converged solve than 20 passes without (0.14 against 0.19 mm) in a third of
the time (``benchmarks/bench_solver.py``)."""
PLAIN_TOLERANCE = 1e-5
"""Metres: the early stop when ``SolverSettings.tolerance`` is unset and the frame ends without the polish."""
POLISHED_TOLERANCE = 5e-5
"""The same with the polish, which takes the rest of the way from a frame whose passes have slowed down: on the
CMU benchmark 8 passes at most stopped at 5e-5 m are 0.14 mm from the converged solve with 6.3 passes a frame,
7 passes at 1e-5 m (all 7 every frame) 0.17 mm (``benchmarks/bench_solver.py``)."""
PLAIN_EXTRAPOLATE = 0.7
"""The warm start's extrapolated fraction when ``SolverSettings.extrapolate`` is unset, without the polish."""
POLISHED_EXTRAPOLATE = 0.85
"""The same with the polish: at 7 passes and the polish, 0.85 is 0.17 mm from the converged solve on the CMU
benchmark, 0.7 is 0.27 mm (``benchmarks/bench_solver.py``)."""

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


def _setting(default, kind: str, note: str, low: float | None = None, high: float | None = None, unit: str = "",
             low_open: bool = False):  # fmt: skip
    """A :class:`SolverSettings` field and its key in the config's ``[solver]`` table, which
    :mod:`retarget.config` reads and writes from this alone: ``kind`` (``"integer"``, ``"number"`` or
    ``"boolean"``), the allowed range ``low``..``high`` (``low`` excluded with ``low_open``) in ``unit``, and
    ``note``, the comment written beside the key. A ``None`` default is written as an unset key."""
    meta = {"kind": kind, "note": note, "low": low, "high": high, "unit": unit, "low_open": low_open}
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class SolverSettings:
    """How hard and how carefully to solve; the config's ``[solver]`` table holds one (every field is a key there).

    Attributes:
        iterations: pass budget per frame (and of :meth:`DmikSolver.solve`); ``None``: :data:`POLISHED_ITERATIONS`
            when the frame ends in the polish, else :data:`PLAIN_ITERATIONS` (the solver's ``iterations``).
        first_frame_iterations: pass budget of the first frame of :meth:`DmikSolver.solve_sequence`.
        tolerance: metres; stop when no effector's error (the weighted RMS distance of its point pairs)
            changes by more than this between two passes; ``None``: :data:`POLISHED_TOLERANCE` when the frame
            ends in the polish, else :data:`PLAIN_TOLERANCE` (the solver's ``tolerance``).
        dampening: degrees, the largest rotation of one bone in one pass (not for a free root).
        stabilize: undo a bone's step when it raises the bone's weighted deviation (after rectification).
        translate_root: move the root(s) rigidly as well as turning them.
        basis_length: metres, the length ``s`` of the basis vectors of orientation goals, the same for every
            bone; ``None``: the skeleton's mean bone length.
        acceleration: history depth of the Anderson acceleration of passes (0 turns it off); see the module.
        aggregate: build each bone's step from per-subtree moments of the effectors, a pass in O(joints +
            effectors), rather than from each effector of the bone's subtree, O(effectors x depth); the same
            steps up to rounding. Only with the single objective (every ``depth_falloff`` 1); ignored otherwise.
            ``None``: whichever is faster, the aggregated pass when the bones see more than
            :data:`AGGREGATE_ABOVE` effectors per joint (``benchmarks/bench_scaling.py``).
        extrapolate: a fraction in ``[0, 1]``. From the third frame of a clip on, the warm start is also tried
            carried on by this fraction of the change between the two frames before (each local rotation by that
            fraction of its relative turn, root translations linearly), and the frame starts from whichever of the
            two has the lower objective. 0: the previous frame's pose only. Full extrapolation (1) overshoots into
            other minima on the CMU benchmark (a knee turns the other way); 0.7 halves the gap to the converged
            solve at 10 passes (``benchmarks/bench_solver.py``). ``None``: :data:`POLISHED_EXTRAPOLATE` with the
            polish, else :data:`PLAIN_EXTRAPOLATE`.
        polish: Gauss-Newton steps ending a frame's passes (after each of the last ``polish`` passes, or one once
            the passes settle), on the single objective only: one step on every visited bone at once from the
            full Hessian of :math:`F` (see :func:`retarget.solver.kernels._gauss_newton`), rectified, kept only if
            it lowers :math:`F`. On the CMU benchmark with the humanoid limits 7 passes and one step come closer
            to the converged solve than 20 passes without, in a third of the time. ``None`` (the default): 1,
            unless a visited bone other than a root is a hinge: on the sample robot (hinge knees and elbows held
            at their ranges) the polish makes the motion less smooth (``benchmarks/bench_quality.py``: jitter
            1.73 against 1.33), so a hinged target is solved by passes alone. Skipped on skeletons of more than
            :data:`retarget.solver.kernels.POLISH_MAX_COORDINATES` coordinates.
    """

    iterations: int | None = _setting(
        None,
        "integer",
        f"DMIK passes per frame, warm-started from the previous; unset: {POLISHED_ITERATIONS} with the polish, "
        f"{PLAIN_ITERATIONS} without",
        1,
        100_000,
    )
    first_frame_iterations: int = _setting(
        200, "integer", "passes for the first frame (from the rest pose)", 1, 1_000_000
    )
    tolerance: float | None = _setting(
        None,
        "number",
        f"stop a frame once a pass changes no effector error by more; unset: {POLISHED_TOLERANCE:g} with the "
        f"polish, {PLAIN_TOLERANCE:g} without",
        0.0,
        1.0,
        "metres",
    )
    dampening: float = _setting(
        5.0, "number", "largest rotation of one bone in one pass", 0.0, 180.0, "degrees", low_open=True
    )
    stabilize: bool = _setting(True, "boolean", "undo a bone step that makes its effectors worse")
    translate_root: bool = _setting(True, "boolean", "move the root as well as turn it (never a fixed-base robot)")
    basis_length: float | None = _setting(
        None,
        "number",
        "length of orientation goals' basis vectors; unset: the mean bone length",
        0.0,
        1e6,
        "metres",
        low_open=True,
    )
    acceleration: int = _setting(3, "integer", "Anderson history depth of the passes; 0: off", 0, 8)
    aggregate: bool | None = _setting(None, "boolean", "per-subtree moments for a pass; unset: whichever is faster")
    extrapolate: float | None = _setting(
        None,
        "number",
        f"warm start carried on by this fraction of the previous frame's change; 0: off; unset: "
        f"{POLISHED_EXTRAPOLATE} with the polish, {PLAIN_EXTRAPOLATE} without",
        0.0,
        1.0,
    )

    polish: int | None = _setting(
        None, "integer", "Gauss-Newton steps ending the passes of a frame; 0: none; unset: 1 unless hinges", 0, 100
    )

    def __post_init__(self) -> None:
        if (self.iterations is not None and self.iterations < 0) or self.first_frame_iterations < 0:
            raise SolverError(f"iteration budgets should be >= 0, got {self.iterations}, {self.first_frame_iterations}")
        if self.tolerance is not None and not (self.tolerance >= 0):
            raise SolverError(f"tolerance should be >= 0 metres, got {self.tolerance!r}")
        if not (0 < self.dampening <= 180):
            raise SolverError(f"dampening should be in (0, 180] degrees, got {self.dampening!r}")
        if self.basis_length is not None and not (self.basis_length > 0):
            raise SolverError(f"basis_length should be > 0 metres or None, got {self.basis_length!r}")
        if self.extrapolate is not None and not 0.0 <= self.extrapolate <= 1.0:
            raise SolverError(f"extrapolate should be a fraction in [0, 1], got {self.extrapolate!r}")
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
        aggregate = self.settings.aggregate
        if aggregate is None:
            aggregate = len(self._list_eff) > AGGREGATE_ABOVE * n
        self.aggregate = bool(aggregate and self.global_objective)
        lengths = skeleton.bone_lengths[skeleton.bone_lengths > 1e-9]
        s = self.settings.basis_length
        self.basis_length = float(s if s is not None else (lengths.mean() if len(lengths) else 1.0))
        st = self.settings
        polish = st.polish
        if polish is None:
            # the polish roughens motion on hinges held at their ranges (a robot's knees and elbows): not there
            hinged = np.any((kinds[self._order] == KIND_HINGE) & (np.asarray(skeleton.parents)[self._order] >= 0))
            polish = 0 if hinged else 1
        parents = np.asarray(skeleton.parents, dtype=np.int64)
        if not self.global_objective or polish_coordinates(parents, self._order) > POLISH_MAX_COORDINATES:
            polish = 0
        self.polish = int(polish)
        """Gauss-Newton steps ending a frame's passes: ``settings.polish``, or when unset 1 unless a visited bone
        other than a root is a hinge; 0 when the solve cannot polish (a shielding falloff, or more than
        :data:`retarget.solver.kernels.POLISH_MAX_COORDINATES` coordinates)."""
        self._polish_arrays = None  # built by the first solve that polishes (see _polish_work)
        self.iterations = int(self._unless_set(st.iterations, POLISHED_ITERATIONS, PLAIN_ITERATIONS))
        """Pass budget per frame: ``settings.iterations``, or when unset :data:`POLISHED_ITERATIONS` with the
        polish and :data:`PLAIN_ITERATIONS` without."""
        self.extrapolate = float(self._unless_set(st.extrapolate, POLISHED_EXTRAPOLATE, PLAIN_EXTRAPOLATE))
        """The warm start's extrapolated fraction: ``settings.extrapolate``, or when unset
        :data:`POLISHED_EXTRAPOLATE` with the polish and :data:`PLAIN_EXTRAPOLATE` without."""
        self.tolerance = float(self._unless_set(st.tolerance, POLISHED_TOLERANCE, PLAIN_TOLERANCE))
        """Metres, the early stop of a frame's passes: ``settings.tolerance``, or when unset
        :data:`POLISHED_TOLERANCE` with the polish and :data:`PLAIN_TOLERANCE` without."""
        self.long_tolerance = float(st.tolerance if st.tolerance is not None else PLAIN_TOLERANCE)
        """Metres, the early stop of a frame with the first frame's budget (the first of a clip, one whose goals
        jumped, a :meth:`solve` of one frame): ``settings.tolerance``, or when unset :data:`PLAIN_TOLERANCE`
        (a frame from far away converges fully; only the frames tracking motion stop at the looser one)."""

    def _unless_set(self, value, polished, plain):
        """``value`` (a setting), or when it is unset ``polished`` if this solver's frames end in the polish,
        else ``plain``."""
        return value if value is not None else polished if self.polish else plain

    @property
    def num_effectors(self) -> int:
        return len(self.effectors)

    def _config(self, tolerance: float | None = None) -> np.ndarray:
        """The kernels' ``cfg`` array, in the order of :mod:`retarget.solver.kernels`' ``_BASIS .. _TOL_LONG``;
        ``tolerance`` (metres) replaces both tolerances."""
        st = self.settings
        cfg = np.array(
            [
                self.basis_length,
                np.radians(st.dampening),
                self.tolerance if tolerance is None else tolerance,
                float(st.translate_root),
                float(st.stabilize),
                float(st.acceleration if self.global_objective else 0),
                float(self.global_objective),
                float(self.aggregate),
                self.extrapolate,
                float(self.polish),
                self.long_tolerance if tolerance is None else tolerance,
            ]
        )
        assert len(cfg) == CFG_WIDTH
        return cfg

    def _polish_work(self):
        """The solve kernel's last two arguments: the polish's work arrays, built once (empty ones without the
        polish), and its step (:class:`~retarget.solver.kernels.PolishStep`, called through its address)."""
        if self._polish_arrays is None:
            self._polish_arrays = (
                polish_work(np.asarray(self.skeleton.parents, dtype=np.int64), self._order, self._start,
                            self._list_eff, self.num_effectors) if self.polish else no_polish_work(),
                PolishStep(self.polish > 0),
            )  # fmt: skip
        return self._polish_arrays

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
            iterations: pass budget; ``None``: the solver's :attr:`iterations`.
            tolerance: metres; ``None``: the solver's :attr:`long_tolerance` (a frame solved by itself has the
                first frame's budget).

        Returns:
            The pose and residuals. A starting pose outside the constraints is first brought inside them. A goal
            position or orientation that is not finite (NaN) is no goal: that part of the effector rests.
        """
        r, t = self._pose(rotations, translations)
        gp, gr = self._goals(goal_positions, goal_rotations, frames=False)
        m, n = self.num_effectors, self.skeleton.num_joints
        rot, trans = np.empty((1, n, 4)), np.empty((1, n, 3))
        pos_err, ori_err = np.empty((1, m)), np.empty((1, m))
        passes = np.zeros(1, dtype=np.int64)
        budget = self.iterations if iterations is None else int(iterations)
        # a clip of one frame: the same compiled kernel as solve_sequence, none other to compile on a first run
        cfg = self._config(tolerance)
        solve_frames(*self._model(), cfg, gp[None], gr[None], r, t, budget, budget, rot, trans, pos_err, ori_err,
                     passes, *self._polish_work())  # fmt: skip
        return SolveResult(rot[0], trans[0], pos_err[0], ori_err[0], np.asarray(passes[0]))

    def solve_sequence(
        self,
        goal_positions: np.ndarray,
        goal_rotations: np.ndarray | None = None,
        rotations: np.ndarray | None = None,
        translations: np.ndarray | None = None,
    ) -> SolveResult:
        """Solve every frame of a clip, each warm-started from the previous frame's solution (or from it carried on
        by ``settings.extrapolate`` of the change from the frame before, when that fits the frame's goals better).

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
        cfg = self._config()
        solve_frames(*self._model(), cfg, gp, gr, r0, t0, st.first_frame_iterations, self.iterations, rot, trans,
                     pos_err, ori_err, passes, *self._polish_work())  # fmt: skip
        return SolveResult(rot, trans, pos_err, ori_err, passes)

    def rectify(self, rotations: np.ndarray) -> np.ndarray:
        """``(F, J, 4)`` local rotations, each frame normalised (``w >= 0``) and brought inside the joint limits
        by the solve's own compiled kernel (no other kernel to compile on a first run), in one call for the clip."""
        from retarget.solver.kernels import _rectify_pose

        out = np.array(rotations, dtype=np.float64, order="C", copy=True)
        if out.ndim != 3 or out.shape[1:] != (self.skeleton.num_joints, 4):
            raise SolverError(f"rotations should be (F, {self.skeleton.num_joints}, 4), got {out.shape}")
        _rectify_pose(self._kinds, self._params, out.reshape(-1, 4))
        return out

    def violation_deg(self, rotations: np.ndarray) -> np.ndarray:
        """``(..., J)`` degrees by which local rotations ``(..., J, 4)`` lie outside the joint limits (0 inside):
        the angle to the nearest allowed rotation, found by the solve's own kernel (:meth:`rectify`)."""
        q = np.asarray(rotations, dtype=np.float64)
        unit = q / np.linalg.norm(q, axis=-1, keepdims=True)
        flat = unit.reshape(-1, *q.shape[-2:])
        d = np.abs(np.sum(flat * self.rectify(flat), axis=-1))
        # a rotation left as it was comes back equal to rounding (|dot| within 1e-15 of 1): exactly 0
        angle = np.where(d >= 1.0 - 1e-15, 0.0, np.degrees(2.0 * np.arccos(np.clip(d, 0.0, 1.0))))
        return angle.reshape(q.shape[:-1])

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
