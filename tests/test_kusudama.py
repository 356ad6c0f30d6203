"""Kusudama swing limits against an independent reference: the region's boundary sampled as a polygon.

The reference finds the tangent cones with the spherical law of cosines (not the plane intersection of the
packer), walks the boundary (outer arcs of the two cones, the tangent arcs between), and classifies
directions with a crossing-number test in a stereographic projection from a tangent-cone centre.
"""

from __future__ import annotations

import numpy as np
import pytest

from retarget.constraints import Cone, Kusudama
from retarget.constraints.kusudama import pack_swing_twist, swing_nearest
from retarget.constraints.layout import PAIRS

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def fibonacci_sphere(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    theta = np.pi * (1 + 5**0.5) * i
    return np.stack([np.cos(theta) * np.sin(phi), np.cos(phi), np.sin(theta) * np.sin(phi)], axis=-1)


def angle(a, b):
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def circle_arc(centre, radius, start, end, away_from=None, n=2000):
    """Points on the circle of ``radius`` about ``centre``, from the point towards ``start`` to the point towards
    ``end`` (both given as directions), along the side away from ``away_from``, else along the shorter side."""
    e1 = unit(start - np.dot(start, centre) * centre)
    e2 = np.cross(centre, e1)
    d = end - np.dot(end, centre) * centre
    span = np.arctan2(np.dot(d, e2), np.dot(d, e1)) % (2 * np.pi)
    options = []
    for s in (np.linspace(0.0, span, n), np.linspace(0.0, span - 2 * np.pi, n)):
        s = s[:, None]
        options.append(np.cos(radius) * centre + np.sin(radius) * (np.cos(s) * e1 + np.sin(s) * e2))
    if away_from is None:
        return options[0] if span <= np.pi else options[1]
    mids = [angle(o[n // 2], away_from) for o in options]
    return options[int(np.argmax(mids))]


class Region:
    """One pair of cones (or one cone) as a boundary polygon."""

    def __init__(self, a, ra, b=None, rb=None):
        self.a, self.ra = unit(a), ra
        if b is None:
            self.single = True
            return
        b = unit(b)
        theta = angle(self.a, b)
        if theta <= abs(ra - rb):  # one cone holds the other
            self.single = True
            self.a, self.ra = (self.a, ra) if ra >= rb else (b, rb)
            return
        self.single = False
        t = 0.5 * (np.pi - ra - rb)
        e1 = unit(b - np.dot(b, self.a) * self.a)
        e2 = np.cross(self.a, e1)
        alpha = ra + t
        cos_phi = (np.cos(rb + t) - np.cos(alpha) * np.cos(theta)) / (np.sin(alpha) * np.sin(theta))
        phi = np.arccos(np.clip(cos_phi, -1, 1))
        tp = np.cos(alpha) * self.a + np.sin(alpha) * (np.cos(phi) * e1 + np.sin(phi) * e2)
        tm = np.cos(alpha) * self.a + np.sin(alpha) * (np.cos(phi) * e1 - np.sin(phi) * e2)
        arcs = [circle_arc(self.a, ra, tp, tm, away_from=b), circle_arc(tm, t, self.a, b),
                circle_arc(b, rb, tm, tp, away_from=self.a), circle_arc(tp, t, b, self.a)]  # fmt: skip
        joins = [angle(arcs[i][-1], arcs[(i + 1) % 4][0]) for i in range(4)]
        assert max(joins) < 1e-6, joins
        self.boundary = np.concatenate(arcs)
        self.pole = tp

    def contains(self, x):
        if self.single:
            return angle(x, self.a) <= self.ra
        p = self.pole
        u = unit(np.cross(p, [0.3, 0.5, 0.7]))
        v = np.cross(p, u)

        def project(q):
            d = 1.0 - q @ p
            return np.stack([(q @ u) / d, (q @ v) / d], axis=-1)

        poly = project(self.boundary)
        pts = project(x)
        inside = np.zeros(len(x), dtype=bool)
        x0, y0 = poly[:, 0], poly[:, 1]
        x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
        for k in range(0, len(pts), 2000):
            px, py = pts[k : k + 2000, 0:1], pts[k : k + 2000, 1:2]
            cross = ((y0 > py) != (y1 > py)) & (px < (x1 - x0) * (py - y0) / (y1 - y0 + 1e-300) + x0)
            inside[k : k + 2000] = np.count_nonzero(cross, axis=1) % 2 == 1
        return inside

    def distance_to_boundary(self, x):
        if self.single:
            return np.abs(angle(x, self.a) - self.ra)
        best = np.concatenate([np.max(x[k : k + 500] @ self.boundary.T, axis=1) for k in range(0, len(x), 500)])
        return np.arccos(np.clip(best, -1, 1))


def reference(dirs, radii):
    if len(dirs) == 1:
        return [Region(dirs[0], radii[0])]
    return [Region(dirs[i], radii[i], dirs[i + 1], radii[i + 1]) for i in range(len(dirs) - 1)]


CONFIGS = {
    "reach cone": ([(0, 1, 0)], [35]),
    "equal pair": ([(0, 1, 0), (1, 0.2, 0)], [30, 30]),
    "unequal pair": ([(0, 0, 1), (1, 0, 0)], [50, 15]),
    "overlapping": ([(0, 0, 1), (1, 0, 1.2)], [40, 25]),
    "nested": ([(0, 0, 1), (0.3, 0, 1)], [60, 20]),
    "parallel": ([(0, 1, 0), (0, 1, 0)], [20, 40]),
    "near opposite": ([(0, 1, 0), (0.05, -1, 0.1)], [20, 20]),
    "large": ([(0, -1, 0), (1, 0.3, 0.2)], [80, 70]),
    "hinge-like arc": ([(0, 1, 0), (0, 0, -1), (0, -1, 0.01)], [2.5, 2.5, 2.5]),
    "chain": ([(0, -1, 0), (0, -0.2, 1), (0.5, 1, 0.6), (1, 0.1, 0)], [45, 35, 25, 50]),
    "gentle chain": ([(0, -1, 0), (0, -0.3, 1), (0.6, 0.5, 1)], [40, 30, 25]),
}


def nearest_all(row, xs):
    inside = np.empty(len(xs), dtype=bool)
    ys = np.empty_like(xs)
    for i, x in enumerate(xs):
        inside[i], y = swing_nearest(row, (x[0], x[1], x[2]))
        ys[i] = y
    return inside, ys


@pytest.fixture(scope="module", params=list(CONFIGS), ids=list(CONFIGS))
def config(request):
    dirs, degrees = CONFIGS[request.param]
    radii = np.radians(degrees)
    row = pack_swing_twist(IDENTITY, (0, 1, 0), [unit(d) for d in dirs], radii)
    regions = reference(dirs, radii)
    grid = fibonacci_sphere(6000)
    inside_ref = np.any([r.contains(grid) for r in regions], axis=0)
    margin = np.min([r.distance_to_boundary(grid) for r in regions], axis=0)
    inside, nearest = nearest_all(row, grid)
    return regions, grid, inside_ref, margin, inside, nearest, row


def test_classification_matches_reference(config):
    regions, grid, inside_ref, margin, inside, _, _ = config
    clear = margin > np.radians(0.05)
    assert np.count_nonzero(clear) > 0.9 * len(grid)
    wrong = clear & (inside != inside_ref)
    assert not np.any(wrong), grid[wrong][:5]
    assert np.any(inside) and not np.all(inside)


def test_nearest_is_exact_and_no_farther_than_any_allowed_sample(config):
    regions, grid, inside_ref, margin, inside, nearest, row = config
    out = ~inside
    assert np.all(np.abs(np.linalg.norm(nearest, axis=-1) - 1) < 1e-12)
    moved = angle(grid[out], nearest[out])
    allowed = grid[inside_ref & (margin > np.radians(0.05))]
    to_allowed = np.min(np.arccos(np.clip(grid[out] @ allowed.T, -1, 1)), axis=1)
    assert np.all(moved <= to_allowed + 1e-9)
    # and it lies on the boundary: as far as the sampled boundary, to the sampling error
    assert np.allclose(moved, margin[out], atol=np.radians(0.05))
    again, _ = nearest_all(row, nearest[out])
    assert np.all(again)


def test_inside_directions_are_returned_unchanged(config):
    _, grid, _, _, inside, nearest, _ = config
    assert np.array_equal(nearest[inside], grid[inside])


@pytest.mark.parametrize("name", ["reach cone", "equal pair", "unequal pair", "large", "gentle chain",
                                  "hinge-like arc"])  # fmt: skip
def test_nearest_direction_is_continuous(name):
    """Directions moving in 0.1 degree steps along great circles, through cones, bands and their edges: the
    nearest allowed direction never jumps (away from the far side, where nearest points are not unique).

    ("chain" is left out on purpose: its first and last cones overlap without a band, a concave corner where
    the nearest direction does jump, as it must.)"""
    dirs, degrees = CONFIGS[name]
    radii = np.radians(degrees)
    row = pack_swing_twist(IDENTITY, (0, 1, 0), [unit(d) for d in dirs], radii)
    reach = 0.5 * min([0.5 * (np.pi - radii[i] - radii[i + 1]) for i in range(len(radii) - 1)] + [radii[0]])
    rng = np.random.default_rng(5)
    s = np.radians(np.arange(0.0, 360.0, 0.1))[:, None]
    checked = 0
    for _ in range(30):
        start = unit(unit(dirs[rng.integers(len(dirs))]) + 0.5 * rng.normal(size=3))
        side = unit(np.cross(start, rng.normal(size=3)))
        path = np.cos(s) * start + np.sin(s) * side
        inside, ys = nearest_all(row, path)
        near = angle(path, ys) < reach
        pair = near[1:] & near[:-1]
        step_out = angle(ys[1:], ys[:-1])[pair]
        assert np.all(step_out <= 3.0 * np.radians(0.1) + 1e-12), np.degrees(step_out.max())
        checked += np.count_nonzero(pair & ~(inside[1:] & inside[:-1]))
    assert checked > 1000


def test_nested_and_parallel_cones_need_no_band():
    row = pack_swing_twist(IDENTITY, (0, 1, 0), [unit((0, 0, 1)), unit((0.3, 0, 1))], np.radians([60, 20]))
    assert row[PAIRS] == 0.0  # no band
    row = pack_swing_twist(IDENTITY, (0, 1, 0), [unit((0, 1, 0))] * 2, np.radians([30, 30]))
    inside, y = swing_nearest(row, (1.0, 0.0, 0.0))
    assert not inside and np.isclose(angle(np.array(y), np.array([0, 1, 0])), np.radians(30))


@pytest.mark.parametrize(
    ("cones", "message"),
    [
        ([Cone((0, 1, 0), 20), Cone((0, -1, 0), 20)], "opposite"),
        ([Cone((0, 1, 0), 100), Cone((1, 0, 0), 90)], "adding up to"),
        ([Cone((0, 0, 1), 40), Cone((np.sin(np.radians(28)), 0, np.cos(np.radians(28))), 13)], "sticks out"),
    ],
)
def test_degenerate_pairs_are_refused(cones, message):
    with pytest.raises(ValueError, match=message):
        Kusudama(tuple(cones))


def test_cone_values_are_checked():
    with pytest.raises(ValueError, match="zero length"):
        Cone((0, 0, 0), 10)
    with pytest.raises(ValueError, match="outside 0..180"):
        Cone((0, 1, 0), 0)
    with pytest.raises(ValueError, match="1 to 8 cones"):
        Kusudama(())
