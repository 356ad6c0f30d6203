"""Where things stand in the viewer: the figures side by side, the camera, and the blueprint's views.

A scene is a list of :class:`Figure` (one character: its animation, meshes, colour and placement).
:func:`place_side_by_side` lays them out along the first one's left (:func:`lateral_axis`) so that none
overlaps another on any frame; :func:`spatial_view` frames them all in a three-quarter front view above the
ground (:func:`ground_height`). The blueprints put the 3D view on the left, the solver's plots of a result on
the right (:func:`result_blueprint`), the foot contact phases in a strip under the 3D view
(:func:`contact_strip`), and the time panel on the ``frame`` timeline, looping (:func:`time_panel`).

World vectors are Y-up, metres. rerun is imported inside the functions that use it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from retarget.animation import Animation
from retarget.mesh import SkinnedMesh
from retarget.skeleton import Skeleton
from retarget.viz.log import FRAME, UP

LEGEND_SERIES = 8
"""Plots with more series than this hide their legend."""


def lateral_axis(skeleton: Skeleton) -> np.ndarray:
    """``(3,)`` horizontal unit vector toward the skeleton's left in its rest pose (world).

    The body frame's left (:func:`retarget.humanoid.label_skeleton`) for a humanoid, else from the joints whose
    names say left or right, else along the widest horizontal spread of the rest joints, else +X.
    """
    from retarget.humanoid import label_skeleton, parse_name

    pos = skeleton.rest_positions()
    labels = label_skeleton(skeleton)
    across = labels.left.copy() if labels.humanoid else np.zeros(3)
    if np.linalg.norm(across[[0, 2]]) < 1e-6:
        sides = np.array([parse_name(n).side for n in skeleton.names])
        if np.any(sides == "left") and np.any(sides == "right"):
            across = pos[sides == "left"].mean(axis=0) - pos[sides == "right"].mean(axis=0)
    across[1] = 0.0
    if np.linalg.norm(across) < 1e-6 and len(pos) > 1:
        flat = pos[:, [0, 2]] - pos[:, [0, 2]].mean(axis=0)
        _, s, vt = np.linalg.svd(flat, full_matrices=False)
        if s[0] > 1e-6:
            across = np.array([vt[0, 0], 0.0, vt[0, 1]])
    if np.linalg.norm(across) < 1e-6:
        across = np.array([1.0, 0.0, 0.0])
    return across / np.linalg.norm(across)


def _rotate(rotation: Sequence[float] | None, points: np.ndarray) -> np.ndarray:
    if rotation is None:
        return points
    from retarget.rotations import quat_rotate

    return quat_rotate(np.asarray(rotation, dtype=np.float64), points)


@dataclass
class Figure:
    """One character in the scene: what is drawn and where it goes."""

    name: str
    animation: Animation
    meshes: tuple[SkinnedMesh, ...]
    color: tuple[int, ...]
    rotation: np.ndarray | None = None
    offset: np.ndarray | None = None
    skeleton: bool = True

    def points(self) -> np.ndarray:
        """``(F, J, 3)`` joint positions after the figure's rotation (before its offset)."""
        return _rotate(self.rotation, self.animation.world_positions())


def place_side_by_side(figures: list[Figure], left: np.ndarray, anchor: int = 0) -> None:
    """Offsets laying the figures out along ``left`` (the first one on the viewer's left when seen from the
    front), so that no two overlap on any frame; figure ``anchor`` keeps offset 0."""
    extents, heights = [], []
    for fig in figures:
        across = fig.points() @ left
        extents.append((float(across.min()), float(across.max())))
        heights.append(max(fig.animation.skeleton.height(), 0.1))
    gap = 0.4 * max(heights)
    shift, where = 0.0, []
    for k, (lo, _) in enumerate(extents):
        if k:
            shift += extents[k - 1][1] - lo + gap
        where.append(shift)
    for fig, w in zip(figures, where, strict=True):
        fig.offset = (w - where[anchor]) * left


def scene_bounds(figures: list[Figure]) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for fig in figures:
        p = fig.points() + fig.offset
        lo, hi = np.minimum(lo, p.reshape(-1, 3).min(axis=0)), np.maximum(hi, p.reshape(-1, 3).max(axis=0))
    return lo, hi


def camera(lo: np.ndarray, hi: np.ndarray, left: np.ndarray, ground: float) -> tuple[np.ndarray, np.ndarray]:
    """Eye and look-at point of a three-quarter front view that frames the box ``lo``..``hi``."""
    forward = np.cross(left, UP)
    center = 0.5 * (lo + hi)
    look = center.copy()
    look[1] = ground + 0.3 * (hi[1] - ground)
    width = float(abs((hi - lo) @ left))
    depth = float(abs((hi - lo) @ forward))
    # far enough that the figures still fit across the view when they reach the near end of their path
    distance = 0.5 * depth + 0.95 * max(width, 1.5 * (hi[1] - ground))
    view = forward * np.cos(np.radians(15)) + left * np.sin(np.radians(15))
    eye = look + distance * view + UP * (0.18 * distance)
    return eye, look


def spatial_view(lo: np.ndarray, hi: np.ndarray, left: np.ndarray, ground: float, name: str):
    import rerun.blueprint as rrb

    eye, look = camera(lo, hi, left, ground)
    return rrb.Spatial3DView(
        origin="/world",
        name=name,
        background=rrb.Background(color=(34, 36, 40)),
        line_grid=rrb.LineGrid3D(visible=False),
        eye_controls=rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=eye, look_target=look, eye_up=UP),
    )


def time_panel(fps: float):
    """The time panel on the frame timeline, looping the whole clip.

    rerun-sdk 0.45 removed ``play_state`` (the viewer starts playback by itself); older versions need it to play.
    """
    import inspect

    import rerun.blueprint as rrb

    options = {"timeline": FRAME, "fps": fps, "state": "collapsed", "loop_mode": "all"}
    if "play_state" in inspect.signature(rrb.TimePanel.__init__).parameters:
        options["play_state"] = "playing"
    return rrb.TimePanel(**options)


def ground_height(figures: list[Figure]) -> float:
    """The lowest rest-pose joint of any figure: where the ground is drawn."""
    return min(float(fig.animation.skeleton.rest_positions()[:, 1].min()) for fig in figures)


def result_blueprint(spatial, fps: float, effectors: int, passes: np.ndarray, robot: bool = False, feet: int = 0):
    """The blueprint of a retarget result: ``spatial`` (with the contact strip of ``feet`` feet under it,
    :func:`contact_strip`) beside the solver's plots; a robot's joint angles in a second tab."""
    import rerun.blueprint as rrb

    # with many effectors a legend would hide the lines; hovering a line names it
    legend = rrb.PlotLegend(corner="RightTop", visible=effectors <= LEGEND_SERIES)
    # the first frame may spend many more passes than the warm-started ones; keep those readable
    later = passes[1:] if len(passes) > 1 else passes
    passes_axis = rrb.ScalarAxis(range=(0.0, 1.15 * float(max(later.max(initial=1), 1))))
    plots = rrb.Vertical(
        rrb.Tabs(
            rrb.TimeSeriesView(
                origin="/plots/position_error_mm", name="Effector position error (mm)", plot_legend=legend
            ),
            rrb.TimeSeriesView(
                origin="/plots/orientation_error_deg", name="Effector orientation error (°)", plot_legend=legend
            ),
        ),
        rrb.TimeSeriesView(
            origin="/plots/passes", name="Solver passes", axis_y=passes_axis, plot_legend=rrb.PlotLegend(visible=False)
        ),
        rrb.TimeSeriesView(origin="/plots/violation_deg", name="Joint-limit violation (°)"),
        row_shares=[2, 1, 1],
    )
    if robot:  # the joint angles against their limits beside the solver's figures
        joints = rrb.Vertical(
            rrb.TimeSeriesView(origin="/plots/joint_range_fraction", plot_legend=rrb.PlotLegend(visible=False),
                               name="Joint angles in their ranges (0 = min, 1 = max)"),
            rrb.TimeSeriesView(origin="/plots/joint_angles_rad", name="Joint angles (rad)",
                               plot_legend=rrb.PlotLegend(visible=False)),
            name="Joints",
        )  # fmt: skip
        plots = rrb.Tabs(plots, joints, active_tab=0)
    return rrb.Blueprint(
        rrb.Horizontal(with_contacts(spatial, feet), plots, column_shares=[3, 2]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        time_panel(fps),
    )


def files_blueprint(spatial, fps: float, feet: int = 0):
    """The blueprint of :func:`retarget.viz.record.record_files`: ``spatial`` alone, or over the contact strip
    of ``feet`` feet."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        with_contacts(spatial, feet),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        time_panel(fps),
    )


def with_contacts(spatial, feet: int):
    """``spatial`` over the contact strip of ``feet`` feet (:func:`contact_strip`), or alone when there are none."""
    import rerun.blueprint as rrb

    if not feet:
        return spatial
    return rrb.Vertical(spatial, contact_strip(feet), row_shares=[4, min(0.6 + 0.2 * feet, 2.0)])


def contact_strip(feet: int):
    """The foot contact phases under the 3D view: one plot of the ``feet`` traces logged under ``/contacts``
    (:func:`retarget.viz.log.log_contacts`: one lane per foot, stepping up while it is planted), beside the list of
    their down/up events."""
    import rerun.blueprint as rrb

    from retarget.viz.log import PLANTED_STEP

    axis = rrb.ScalarAxis(range=(-0.2, feet - 1 + PLANTED_STEP + 0.2), zoom_lock=True)
    legend = rrb.PlotLegend(corner="LeftTop", visible=feet <= LEGEND_SERIES)
    plots = rrb.TimeSeriesView(origin="/contacts", name="Foot contacts (up: planted)", axis_y=axis, plot_legend=legend)
    events = rrb.TextLogView(origin="/contacts", name="Contact events")
    return rrb.Horizontal(plots, events, column_shares=[3, 1], name="Foot contacts")
