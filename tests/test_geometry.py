"""Convex polygons: validation, membership, segment entry and distance, against shapely."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, Polygon, box
from shapely.geometry.polygon import orient

from uavcert.geometry import (
    ConvexPolygon,
    box_problem,
    distance_to_polygon,
    points_in_polygon,
    polygon_intersects_box,
    polygon_problem,
    polygons_overlap,
    segment_polygon_entry,
)

UNIT = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]


def random_convex(rng: np.random.Generator, center=(0.0, 0.0), scale=3.0, n_points=8) -> np.ndarray:
    """CCW vertices of the convex hull of random points (shapely does the hull)."""
    pts = rng.normal(size=(n_points, 2)) * scale + np.asarray(center)
    hull = orient(shapely.MultiPoint(pts).convex_hull, sign=1.0)
    return np.array(hull.exterior.coords[:-1])


# ------------------------------------------------------------------ polygon_problem


@pytest.mark.parametrize(
    "vertices,fragment",
    [
        ([], "at least 3 vertices"),
        ([[0, 0]], "at least 3 vertices"),
        ([[0, 0], [1, 0]], "at least 3 vertices"),
        ([[0, 0], [1, 0], [1, 0], [0, 1]], "repeats"),
        ([[0, 0], [1, 0], [1, 1], [0, 0]], "repeats"),
        ([[0, 0], [1, 0], [2, 0]], "collinear"),
        ([[0, 0], [2, 2], [1, 1], [3, 3]], "collinear"),
        ([[0, 0], [0, 1], [1, 1], [1, 0]], "clockwise"),
        ([[0, 0], [0, 1], [1, 0]], "clockwise"),
        ([[0, 0], [2, 0], [1, 0.5], [2, 2], [0, 2]], "not convex"),  # a dent
        ([[0, 0], [1, 0], [0, 1], [1, 1]], "not convex"),  # a bow tie
        ([[0, 0], [1, 0], [2, 0], [2, 2], [0, 2]], "collinear with its neighbours"),
        ([[0, 0], [1, 0], [float("nan"), 1.0]], "finite"),
        ([[0, 0], [1, 0], [float("inf"), 1.0]], "finite"),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], "pairs"),
        ([["a", "b"], [1, 0], [0, 1]], "pairs"),
        ("square", "pairs"),
    ],
)
def test_polygon_problem_bad(vertices, fragment):
    problem = polygon_problem(vertices)
    assert problem is not None and fragment in problem
    with pytest.raises(ValueError):
        ConvexPolygon.from_vertices(vertices)


def test_polygon_problem_star_winds_twice():
    # A pentagram turns left at every vertex but winds around twice: not convex.
    pent = [[math.cos(2 * math.pi * k / 5), math.sin(2 * math.pi * k / 5)] for k in range(5)]
    star = [pent[(2 * k) % 5] for k in range(5)]
    assert polygon_problem(pent) is None
    problem = polygon_problem(star)
    assert problem is not None and "not convex" in problem


@pytest.mark.parametrize(
    "vertices",
    [
        [[0, 0], [1, 0], [0, 1]],
        UNIT,
        [[1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]],  # the same square from another start
        [[-8.0, -100.0], [-5.0, -100.0], [-5.0, 100.0], [-8.0, 100.0]],  # a long wall
        [[4.0, 17.0], [6.5, 16.5], [7.5, 19.0], [5.5, 21.0], [3.5, 19.5]],
        [[1e6, 1e6], [1e6 + 1, 1e6], [1e6, 1e6 + 1]],  # far from the origin
    ],
)
def test_polygon_problem_good(vertices):
    assert polygon_problem(vertices) is None
    poly = ConvexPolygon.from_vertices(vertices)
    assert poly.area == pytest.approx(Polygon(vertices).area, rel=1e-9)


def test_polygon_problem_random_hulls_are_valid(rng):
    for _ in range(50):
        v = random_convex(rng)
        assert polygon_problem(v) is None
        assert polygon_problem(v[::-1]) is not None  # clockwise


def test_polygon_problem_is_translation_invariant(rng):
    # Validity depends on the shape, not on where it is.
    for offset in (1e3, 1e5):
        for _ in range(10):
            v = random_convex(rng, scale=0.5)
            assert polygon_problem(v + offset) is None
            assert "clockwise" in polygon_problem((v + offset)[::-1])


def test_half_plane_form_hand():
    sq = ConvexPolygon.from_vertices([[0, 0], [2, 0], [2, 2], [0, 2]])
    np.testing.assert_allclose(sq.normals, [[0, -1], [1, 0], [0, 1], [-1, 0]], atol=0)
    np.testing.assert_allclose(sq.offsets, [0, 2, 2, 0], atol=0)
    assert sq.area == 4.0
    moved = sq.translated(1.0, -3.0)
    np.testing.assert_allclose(moved.vertices, [[1, -3], [3, -3], [3, -1], [1, -1]])


@pytest.mark.parametrize(
    "interval,fragment",
    [([1.0, 1.0], "empty"), ([2.0, 1.0], "inverted"), ([1.0], "interval"), ([0.0, float("nan")], "finite"),
     ([0.0, float("inf")], "finite"), ([0.0, "1"], "interval"), ([True, 2.0], "interval"), (3.0, "interval")],
)
def test_box_problem_bad(interval, fragment):
    problem = box_problem(interval)
    assert problem is not None and fragment in problem


def test_box_problem_good():
    assert box_problem([0.0, 1.0]) is None
    assert box_problem([-3, 2]) is None


# ------------------------------------------------------------------ against shapely


def test_points_in_polygon_against_shapely(rng):
    for _ in range(30):
        v = random_convex(rng)
        poly = ConvexPolygon.from_vertices(v)
        ref = Polygon(v)
        pts = rng.uniform(-8, 8, size=(300, 2))
        got = points_in_polygon(pts, poly)
        want = np.array([ref.covers(Point(p)) for p in pts])
        # Points within 1e-9 of the boundary may go either way by rounding.
        clear = np.array([ref.exterior.distance(Point(p)) > 1e-9 for p in pts])
        assert np.array_equal(got[clear], want[clear])
        assert got.any() and not got.all()
        # Grown by tol: inside iff within tol of the polygon along every edge normal, which
        # contains the tol-buffer; points farther than tol * sqrt(2)-ish stay out near corners.
        grown = points_in_polygon(pts, poly, tol=0.5)
        assert np.all(grown[got])
        near = np.array([ref.distance(Point(p)) for p in pts])
        assert np.all(grown[near < 0.5 - 1e-9])


def test_points_in_polygon_boundary_is_closed():
    sq = ConvexPolygon.from_vertices(UNIT)
    pts = np.array([[0.0, 0.0], [1.0, 1.0], [0.5, 0.0], [1.0, 0.25], [0.5, 1.0], [0.0, 0.75]])
    assert points_in_polygon(pts, sq).all()
    assert not points_in_polygon(np.array([[1.0 + 1e-12, 0.5], [0.5, -1e-12]]), sq).any()


def test_points_in_polygon_random_boundary_points_with_tolerance(rng):
    # Vertices and edge points of a general polygon are in it up to rounding.
    for _ in range(20):
        v = random_convex(rng)
        poly = ConvexPolygon.from_vertices(v)
        w = np.roll(v, -1, axis=0)
        s = rng.uniform(0, 1, size=(len(v), 1))
        pts = np.concatenate([v, v + s * (w - v)])
        assert points_in_polygon(pts, poly, tol=1e-12).all()


def _shapely_entry(p0, p1, ref: Polygon) -> float:
    line = LineString([p0, p1])
    inter = line.intersection(ref)
    if inter.is_empty:
        return math.inf
    coords = []
    for g in getattr(inter, "geoms", [inter]):
        coords.extend(g.coords)
    return min(line.project(Point(c), normalized=True) for c in coords)


def test_segment_polygon_entry_against_shapely(rng):
    n_hit = 0
    for _ in range(30):
        v = random_convex(rng)
        poly = ConvexPolygon.from_vertices(v)
        ref = Polygon(v)
        p0 = rng.uniform(-10, 10, size=(100, 2))
        p1 = p0 + rng.normal(size=(100, 2)) * 6
        got = segment_polygon_entry(p0, p1, poly)
        want = np.array([_shapely_entry(a, b, ref) for a, b in zip(p0, p1)])
        # Skip segments that pass within 1e-9 of a vertex (grazing is decided by rounding).
        clear = np.array([LineString([a, b]).distance(shapely.MultiPoint(v)) > 1e-9 for a, b in zip(p0, p1)])
        assert np.array_equal(np.isinf(got[clear]), np.isinf(want[clear]))
        fin = clear & np.isfinite(want)
        np.testing.assert_allclose(got[fin], want[fin], atol=1e-9)
        n_hit += int(fin.sum())
    assert n_hit > 100


def test_segment_polygon_entry_hand_cases():
    sq = ConvexPolygon.from_vertices(UNIT)
    cases = [
        # straight through the middle: enters at x = 0, half way
        (([-1.0, 0.5], [1.0, 0.5]), 0.5),
        # through a vertex only (grazing the corner (1, 1) on a diagonal)
        (([2.0, 0.0], [0.0, 2.0]), 0.5),
        # through two opposite vertices
        (([-1.0, -1.0], [3.0, 3.0]), 0.25),
        # along the bottom edge, from outside: touches at (0, 0)
        (([-1.0, 0.0], [2.0, 0.0]), 1.0 / 3.0),
        # along the right edge, parallel, starting on its line below the square
        (([1.0, -2.0], [1.0, 2.0]), 0.5),
        # parallel to an edge, just outside
        (([1.0 + 1e-9, -2.0], [1.0 + 1e-9, 2.0]), math.inf),
        # starts inside
        (([0.5, 0.5], [5.0, 5.0]), 0.0),
        # ends exactly on the boundary
        (([0.5, -1.0], [0.5, 0.0]), 1.0),
        # stops short
        (([0.5, -1.0], [0.5, -0.1]), math.inf),
        # points away
        (([0.5, -1.0], [0.5, -3.0]), math.inf),
        # a degenerate segment (a point) inside and outside
        (([0.5, 0.5], [0.5, 0.5]), 0.0),
        (([1.5, 0.5], [1.5, 0.5]), math.inf),
    ]
    p0 = np.array([c[0][0] for c in cases])
    p1 = np.array([c[0][1] for c in cases])
    want = np.array([c[1] for c in cases])
    got = segment_polygon_entry(p0, p1, sq)
    np.testing.assert_allclose(got, want, atol=1e-15)
    # shapely agrees on the true segments (it cannot intersect the zero-length ones).
    ref = Polygon(UNIT)
    ref_t = [_shapely_entry(a, b, ref) for a, b in zip(p0[:-2], p1[:-2])]
    np.testing.assert_allclose(ref_t, want[:-2], atol=1e-15)


def test_segment_entry_through_vertex_of_random_polygons(rng):
    # Segments aimed exactly at a vertex from outside, along the outward bisector.
    for _ in range(20):
        v = random_convex(rng)
        poly = ConvexPolygon.from_vertices(v)
        c = v.mean(axis=0)
        k = int(rng.integers(len(v)))
        out = v[k] + 3.0 * (v[k] - c) / np.linalg.norm(v[k] - c)
        t = segment_polygon_entry(out[None], (2 * v[k] - out)[None], poly)[0]
        assert t == pytest.approx(0.5, abs=1e-9)


def test_distance_to_polygon_against_shapely(rng):
    for _ in range(30):
        v = random_convex(rng)
        poly = ConvexPolygon.from_vertices(v)
        ref = Polygon(v)
        pts = rng.uniform(-10, 10, size=(200, 2))
        got = distance_to_polygon(pts, poly)
        want = np.array([ref.distance(Point(p)) for p in pts])
        np.testing.assert_allclose(got, want, atol=1e-12)


def test_distance_to_polygon_hand():
    sq = ConvexPolygon.from_vertices(UNIT)
    pts = np.array([[0.5, 0.5], [4.0, 5.0], [0.5, -2.0], [1.0, 1.0], [-3.0, 0.5]])
    np.testing.assert_allclose(distance_to_polygon(pts, sq), [0.0, 5.0, 2.0, 0.0, 3.0])


def test_polygons_overlap_against_shapely(rng):
    seen = {True: 0, False: 0}
    for _ in range(200):
        a = random_convex(rng, scale=1.5)
        b = random_convex(rng, center=rng.uniform(-6, 6, size=2), scale=1.5)
        pa, pb = Polygon(a), Polygon(b)
        dist = pa.distance(pb)
        if 0 < dist < 1e-9:
            continue
        got = polygons_overlap(ConvexPolygon.from_vertices(a), ConvexPolygon.from_vertices(b))
        assert got == pa.intersects(pb)
        seen[got] += 1
        # With a clearance: True when closer than gap; False when farther than gap * sqrt(2)
        # would need the corner bound, so only the sure direction is checked.
        if dist < 0.5:
            assert polygons_overlap(ConvexPolygon.from_vertices(a), ConvexPolygon.from_vertices(b), gap=0.5)
    assert seen[True] > 10 and seen[False] > 10


def test_polygon_intersects_box():
    sq = ConvexPolygon.from_vertices(UNIT)
    assert polygon_intersects_box(sq, (1.0, 2.0), (0.0, 1.0))  # shares an edge
    assert polygon_intersects_box(sq, (1.0, 2.0), (1.0, 2.0))  # shares a corner
    assert polygon_intersects_box(sq, (0.2, 0.4), (0.2, 0.4))  # inside
    assert polygon_intersects_box(sq, (-5.0, 5.0), (-5.0, 5.0))  # contains it
    assert not polygon_intersects_box(sq, (1.1, 2.0), (0.0, 1.0))
    tri = ConvexPolygon.from_vertices([[0, 0], [2, 0], [0, 2]])
    # The box corner (1.2, 1.2) is beyond the hypotenuse x + y = 2: only its edge normal separates.
    assert not polygon_intersects_box(tri, (1.2, 3.0), (1.2, 3.0))
    assert polygon_intersects_box(tri, (0.9, 3.0), (0.9, 3.0))


def test_polygon_intersects_box_against_shapely(rng):
    for _ in range(100):
        v = random_convex(rng, center=rng.uniform(-3, 3, size=2), scale=1.0)
        x0, y0 = rng.uniform(-4, 2, size=2)
        x = (float(x0), float(x0 + rng.uniform(0.1, 2)))
        y = (float(y0), float(y0 + rng.uniform(0.1, 2)))
        ref = Polygon(v)
        rect = box(x[0], y[0], x[1], y[1])
        if 0 < ref.distance(rect) < 1e-9:
            continue
        assert polygon_intersects_box(ConvexPolygon.from_vertices(v), x, y) == ref.intersects(rect)


def test_polygon_problem_repeats_found_by_sorting_name_the_pair():
    # Vertex 3 repeats vertex 0 without being its neighbour in the cycle.
    assert polygon_problem([[0, 0], [2, 0], [2, 2], [0, 0], [0, 2]]) == "vertex 3 repeats vertex 0"
    assert polygon_problem([[0, 0], [2, 0], [2, 2], [2, 0], [0, 2]]) == "vertex 3 repeats vertex 1"


def test_polygon_problem_limits():
    tri = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]
    assert polygon_problem(tri, coordinate_limit=1.0, max_vertices=3) is None
    assert "vertex 1 exceeds the coordinate limit" in polygon_problem([[0, 0], [1.5, 0], [0, 1]], coordinate_limit=1.0)
    # A Python integer beyond the float range is a coordinate fault, not a crash.
    assert "exceeds the coordinate limit" in polygon_problem([[0, 0], [10**400, 0], [0, 1]], coordinate_limit=1e6)
    assert "finite" in polygon_problem([[0, 0], [10**400, 0], [0, 1]])
    assert polygon_problem(tri + [[-1.0, 0.5]], max_vertices=3) == "too many vertices: 4 (the limit is 3 per polygon)"


def test_polygon_problem_many_short_edges_are_not_collinear():
    # Each turn of a 5,000-gon is below 1e-9 of the extent squared, but far above rounding.
    n = 5000
    ring = [[math.cos(2 * math.pi * k / n), math.sin(2 * math.pi * k / n)] for k in range(n)]
    assert polygon_problem(ring) is None
    flat = ring[:10] + [[0.5 * (ring[9][0] + ring[10][0]), 0.5 * (ring[9][1] + ring[10][1])]] + ring[10:]
    assert "collinear with its neighbours" in polygon_problem(flat)


def test_box_problem_limits():
    assert box_problem([-1e6, 1e6], limit=1e6) is None
    assert "within +-1000000" in box_problem([-1e6 - 1, 0.0], limit=1e6)
    assert "finite" in box_problem([0, 10**400], limit=1e6)
    assert "narrower than 1e-06" in box_problem([0.0, 1e-9], min_width=1e-6)
