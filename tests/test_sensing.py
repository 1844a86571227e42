"""Ray casting: hand-computed scenes, and shapely as a brute-force reference on random ones."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from uavcert.scenario import Scenario
from uavcert.sensing import cast_rays, pack_obstacles, ray_directions

SQUARE = [[-1.0, 4.0], [1.0, 4.0], [1.0, 6.0], [-1.0, 6.0]]
FAR_INITIAL = {"x": [-100.0, -99.0], "y": [-100.0, -99.0], "psi": [-0.1, 0.1]}
BIG_DOMAIN = {"x": [-100.0, 100.0], "y": [-100.0, 100.0], "psi": [-1.3, 1.3]}


def scene(make_scenario, obstacles, rays=101, fov=100.0, max_range=25.0) -> Scenario:
    return make_scenario(
        obstacles,
        sensor={"rays": rays, "fov_deg": fov, "max_range": max_range},
        domain=BIG_DOMAIN,
        initial_set=FAR_INITIAL,
    )


def shapely_ranges(s: Scenario, states: np.ndarray) -> np.ndarray:
    """For every ray: distance from the origin to the first point of the ray segment
    (length max_range) that lies in some closed polygon, via LineString.intersection."""
    states = np.asarray(states, dtype=float).reshape(-1, 3)
    theta = s.sensor.ray_angles
    n, k = states.shape[0], theta.shape[0]
    phi = states[:, 2:3] + theta[None, :]
    o = np.repeat(states[:, None, :2], k, axis=1)
    end = o + s.sensor.max_range * np.stack([-np.sin(phi), np.cos(phi)], axis=-1)
    lines = shapely.linestrings(np.stack([o, end], axis=2).reshape(-1, 2, 2))
    origins = shapely.points(o.reshape(-1, 2))
    best = np.full(n * k, np.inf)
    for ob in s.obstacles:
        inter = shapely.intersection(lines, Polygon(ob.vertices))
        d = shapely.distance(origins, inter)  # NaN where the intersection is empty
        d = np.where(shapely.is_empty(inter), np.inf, d)
        best = np.minimum(best, d)
    return best.reshape(n, k)


def random_convex(rng, center, scale) -> list[list[float]]:
    pts = rng.normal(size=(7, 2)) * scale + np.asarray(center)
    hull = orient(shapely.MultiPoint(pts).convex_hull, sign=1.0)
    return [list(c) for c in hull.exterior.coords[:-1]]


# ------------------------------------------------------------------ hand-computed scenes


def test_square_straight_ahead(make_scenario):
    s = scene(make_scenario, [SQUARE])
    r = cast_rays(s, np.array([[0.0, 0.0, 0.0]]))
    assert r.shape == (1, 101)
    assert r[0, 50] == pytest.approx(4.0, abs=1e-12)
    # Rays hit the bottom edge y = 4 while |4 tan theta| <= 1, at 4 / cos theta; beyond that
    # they pass the square (the side edges are not visible from below).
    theta = s.sensor.ray_angles
    on_bottom = np.abs(4.0 * np.tan(theta)) <= 1.0 - 1e-9
    np.testing.assert_allclose(r[0, on_bottom], 4.0 / np.cos(theta[on_bottom]), rtol=1e-13)
    off = np.abs(4.0 * np.tan(theta)) > 1.0 + 1e-9
    assert np.all(np.isinf(r[0, off]))
    assert on_bottom.sum() == 29  # |theta| <= atan(1/4) = 14.04 deg: rays 36..64


@pytest.mark.parametrize("psi", [0.0, 0.3, -0.45])
def test_wall_at_an_angle(make_scenario, psi):
    # A long wall y in [d, d + 1]: the ray at angle phi = psi + theta from +Y meets it at d / cos(phi).
    d = 8.0
    s = scene(make_scenario, [[[-100.0, d], [100.0, d], [100.0, d + 1], [-100.0, d + 1]]])
    r = cast_rays(s, np.array([[0.0, 0.0, psi]]))[0]
    phi = psi + s.sensor.ray_angles
    want = d / np.cos(phi)
    want[want > 25.0] = np.inf  # beyond max_range
    np.testing.assert_allclose(r, want, rtol=1e-13)
    assert np.isinf(want).any() == (abs(psi) > 0.4)  # 8 / cos(phi) > 25 for |phi| > 71 deg


def test_wall_seen_from_offset_point(make_scenario):
    s = scene(make_scenario, [[[-100.0, 3.0], [100.0, 3.0], [100.0, 4.0], [-100.0, 4.0]]], rays=5, fov=80.0)
    r = cast_rays(s, np.array([[7.0, -2.0, 0.2]]))[0]
    phi = 0.2 + np.radians([-40.0, -20.0, 0.0, 20.0, 40.0])
    np.testing.assert_allclose(r, 5.0 / np.cos(phi), rtol=1e-13)


def test_single_ray(make_scenario):
    s = scene(make_scenario, [SQUARE], rays=1, fov=30.0)
    r = cast_rays(s, np.array([[0.0, 0.0, 0.0], [0.5, 1.0, 0.0], [0.0, 0.0, 0.5], [0.0, 0.0, 0.2]]))
    assert r.shape == (4, 1)
    assert r[0, 0] == 4.0 and r[1, 0] == 3.0
    assert np.isinf(r[2, 0])  # 4 tan(0.5) > 1: misses the square
    assert r[3, 0] == pytest.approx(4.0 / math.cos(0.2), rel=1e-14)


def test_ray_grazing_a_vertex_counts(make_scenario):
    # The triangle touches the line x = 0 only at its vertex (0, 5): the centre ray grazes it.
    s = scene(make_scenario, [[[0.0, 5.0], [2.0, 4.0], [2.0, 6.0]]], rays=3, fov=90.0)
    r = cast_rays(s, np.array([[0.0, 0.0, 0.0]]))[0]
    assert r[1] == 5.0
    assert np.isinf(r[0]) and np.isinf(r[2])


def test_ray_along_an_edge(make_scenario):
    # From (1, 0) heading +Y the centre ray runs along the right edge x = 1: first contact (1, 4).
    s = scene(make_scenario, [SQUARE], rays=3, fov=90.0)
    r = cast_rays(s, np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [1.0 + 1e-6, 0.0, 0.0]]))
    assert r[0, 1] == 4.0 and r[1, 1] == 4.0
    assert np.isinf(r[2, 1])  # parallel to the edge, a micrometre outside: no hit
    # The ray at +45 deg from (1, 0) enters through the bottom edge at (-3, 4)? No: x = 1 - 4 = -3 < -1.
    assert np.isinf(r[0, 2])
    # Heading -X along the line y = 4 (the bottom edge) from (3, 4): first contact (1, 4), 2 m.
    r2 = cast_rays(s, np.array([[3.0, 4.0, math.pi / 2], [3.0, 6.0, math.pi / 2], [3.0, 5.0, math.pi / 2]]))
    np.testing.assert_allclose(r2[:, 1], [2.0, 2.0, 2.0], rtol=1e-14)


@pytest.mark.parametrize(
    "state",
    [
        [0.0, 5.0, 0.0],  # centre
        [0.3, 4.2, 2.0],  # inside, facing anywhere
        [1.0, 5.0, 0.0],  # on the right edge, facing along it
        [1.0, 5.0, -math.pi / 2],  # on the right edge, facing away
        [0.0, 4.0, math.pi],  # on the bottom edge, facing away
        [1.0, 4.0, -2.5],  # on a vertex, facing away
        [-1.0, 6.0, 0.7],  # on another vertex
    ],
)
def test_inside_or_on_boundary_reads_zero(make_scenario, state):
    s = scene(make_scenario, [SQUARE, [[-20.0, 30.0], [20.0, 30.0], [0.0, 40.0]]])
    r = cast_rays(s, np.array([state]))
    assert np.all(r == 0.0)
    assert np.all(shapely_ranges(s, np.array([state])) == 0.0)


def test_obstacles_behind_or_out_of_range_are_not_seen(make_scenario):
    s = scene(make_scenario, [SQUARE])
    states = np.array([
        [0.0, 10.0, 0.0],  # square behind
        [0.0, 0.0, math.pi],  # facing away
        [0.0, -30.0, 0.0],  # 34 m ahead, range 25
        [0.0, -21.5, 0.0],  # 25.5 m ahead
        [30.0, 5.0, 0.0],  # beside it, parallel
    ])
    assert np.all(np.isinf(cast_rays(s, states)))
    # Just in range: 24.5 m.
    assert cast_rays(s, np.array([[0.0, -20.5, 0.0]]))[0, 50] == pytest.approx(24.5, abs=1e-12)


def test_wide_fov_with_few_rays_sees_behind(make_scenario):
    # fov 359 deg, 3 rays: theta = -179.5, 0, +179.5 deg. From (0, 10) heading +Y the square is
    # behind; the two outer rays meet its top edge y = 6 at 4 / cos(0.5 deg).
    s = scene(make_scenario, [SQUARE], rays=3, fov=359.0)
    r = cast_rays(s, np.array([[0.0, 10.0, 0.0]]))[0]
    want = 4.0 / math.cos(math.radians(0.5))
    assert r[0] == pytest.approx(want, rel=1e-13) and r[2] == pytest.approx(want, rel=1e-13)
    assert np.isinf(r[1])
    # Two rays, 359.9 deg: both point (almost) backwards.
    s2 = scene(make_scenario, [SQUARE], rays=2, fov=359.9)
    r2 = cast_rays(s2, np.array([[0.0, 10.0, 0.0]]))[0]
    np.testing.assert_allclose(r2, 4.0 / math.cos(math.radians(0.05)), rtol=1e-13)


def test_nearest_of_two_obstacles(make_scenario):
    s = scene(make_scenario, [[[-1.0, 10.0], [1.0, 10.0], [1.0, 11.0], [-1.0, 11.0]], SQUARE])
    r = cast_rays(s, np.array([[0.0, 0.0, 0.0]]))[0]
    assert r[50] == pytest.approx(4.0, abs=1e-12)


def test_no_obstacles(make_scenario):
    s = scene(make_scenario, [])
    r = cast_rays(s, np.zeros((4, 3)))
    assert r.shape == (4, 101) and np.all(np.isinf(r))
    normals, offsets, vertices, starts = pack_obstacles(s)
    assert normals.shape == (0, 2) and starts.tolist() == [0]


def test_single_state_shape(make_scenario):
    s = scene(make_scenario, [SQUARE])
    np.testing.assert_array_equal(cast_rays(s, [0.0, 0.0, 0.0]), cast_rays(s, np.zeros((1, 3))))


def test_ray_directions(make_scenario, rng):
    s = scene(make_scenario, [SQUARE], rays=7, fov=120.0)
    states = rng.uniform(-5, 5, size=(6, 3))
    d = ray_directions(s, states)
    assert d.shape == (6, 7, 2)
    phi = states[:, 2:3] + np.radians(np.linspace(-60, 60, 7))[None]
    np.testing.assert_allclose(d[..., 0], -np.sin(phi), atol=1e-14)
    np.testing.assert_allclose(d[..., 1], np.cos(phi), atol=1e-14)


# ------------------------------------------------------------------ against shapely


def random_scene(make_scenario, rng, rays, fov, n_obs=5):
    obstacles = [random_convex(rng, rng.uniform(-12, 12, size=2), rng.uniform(0.5, 3.0)) for _ in range(n_obs)]
    return scene(make_scenario, obstacles, rays=rays, fov=fov, max_range=float(rng.uniform(8, 25)))


@pytest.mark.parametrize(
    "rays,fov",
    [(101, 100.0), (31, 100.0), (1, 100.0), (2, 60.0), (3, 359.0), (7, 359.99), (16, 300.0), (5, 1.0), (40, 180.0)],
)
def test_against_shapely_random_scenes(make_scenario, rng, rays, fov):
    n_hits = 0
    for _ in range(4):
        s = random_scene(make_scenario, rng, rays, fov)
        states = np.column_stack([rng.uniform(-15, 15, size=(40, 2)), rng.uniform(-7, 7, size=40)])
        got = cast_rays(s, states)
        want = shapely_ranges(s, states)
        assert np.array_equal(np.isinf(got), np.isinf(want))
        fin = np.isfinite(want)
        np.testing.assert_allclose(got[fin], want[fin], rtol=0, atol=1e-9)
        n_hits += int(fin.sum())
    assert n_hits > 0


def test_against_shapely_states_inside_obstacles(make_scenario, rng):
    s = random_scene(make_scenario, rng, 21, 120.0)
    # Points inside the obstacles (convex combinations of vertices).
    states = []
    for ob in s.obstacles:
        v = np.asarray(ob.vertices)
        w = rng.dirichlet(np.ones(len(v)), size=5)
        states.append(np.column_stack([w @ v, rng.uniform(-4, 4, size=5)]))
    states = np.concatenate(states)
    got = cast_rays(s, states)
    assert np.all(got == 0.0)
    assert np.all(shapely_ranges(s, states) == 0.0)


def _aimed_reference(s, states, k, targets):
    """Reference for ray k aimed at a target point that lies in a polygon: the exact answer is
    at most |target - origin|; shapely's entry decides otherwise (rounding of the ray direction
    can make shapely miss a vertex or edge that the exact ray grazes)."""
    want = shapely_ranges(s, states)[:, k]
    return np.minimum(want, np.linalg.norm(targets - states[:, :2], axis=1))


def test_rays_through_vertices(make_scenario, rng):
    # The centre ray (exactly theta = 0 with 3 rays) is aimed at a vertex of a polygon.
    s = random_scene(make_scenario, rng, 3, 90.0, n_obs=4)
    states, targets = [], []
    for _ in range(200):
        ob = s.obstacles[int(rng.integers(len(s.obstacles)))]
        v = np.asarray(ob.vertices[int(rng.integers(len(ob.vertices)))])
        o = rng.uniform(-15, 15, size=2)
        dist = np.linalg.norm(v - o)
        if dist > s.sensor.max_range - 1e-6 or dist < 1e-3:
            continue
        psi = math.atan2(-(v[0] - o[0]), v[1] - o[1])
        states.append([o[0], o[1], psi])
        targets.append(v)
    states, targets = np.array(states), np.array(targets)
    got = cast_rays(s, states)[:, 1]
    want = _aimed_reference(s, states, 1, targets)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    # Every aimed ray hits (its target vertex or something nearer).
    assert np.all(np.isfinite(got))


@pytest.mark.parametrize("scene_seed", range(4))
def test_rays_parallel_to_edges(make_scenario, scene_seed):
    # The centre ray starts on the line of an edge, outside the polygon, and runs along the
    # edge (towards it from before its first vertex, or back towards it from beyond its last).
    rng = np.random.default_rng(1000 + scene_seed)
    s = random_scene(make_scenario, rng, 3, 90.0, n_obs=4)
    states, targets = [], []
    for _ in range(300):
        ob = s.obstacles[int(rng.integers(len(s.obstacles)))]
        v = np.asarray(ob.vertices)
        j = int(rng.integers(len(v)))
        a, b = v[j], v[(j + 1) % len(v)]
        if rng.uniform() < 0.5:
            a, b = b, a
        u = (b - a) / np.linalg.norm(b - a)
        o = a - rng.uniform(0.5, 10.0) * u
        psi = math.atan2(-u[0], u[1])
        states.append([o[0], o[1], psi])
        targets.append(a)
    states, targets = np.array(states), np.array(targets)
    got = cast_rays(s, states)
    want = _aimed_reference(s, states, 1, targets)
    fin = np.isfinite(want) & (want < s.sensor.max_range - 1e-6)
    np.testing.assert_allclose(got[fin, 1], want[fin], rtol=0, atol=1e-9)
    assert fin.sum() > 100
    # The other two rays are not aimed at anything: plain shapely.
    ref = shapely_ranges(s, states)
    for k in (0, 2):
        assert np.array_equal(np.isfinite(got[:, k]), np.isfinite(ref[:, k]))
        fk = np.isfinite(ref[:, k])
        np.testing.assert_allclose(got[fk, k], ref[fk, k], rtol=0, atol=1e-9)


def test_heading_is_periodic(make_scenario, rng):
    s = random_scene(make_scenario, rng, 31, 100.0)
    states = np.column_stack([rng.uniform(-15, 15, size=(50, 2)), rng.uniform(-3, 3, size=50)])
    shifted = states + [0.0, 0.0, 4 * math.pi]
    a, b = cast_rays(s, states), cast_rays(s, shifted)
    assert np.array_equal(np.isinf(a), np.isinf(b))
    fin = np.isfinite(a)
    np.testing.assert_allclose(a[fin], b[fin], atol=1e-9)


def test_batched_equals_loop(make_scenario, rng):
    s = random_scene(make_scenario, rng, 101, 100.0)
    states = np.column_stack([rng.uniform(-15, 15, size=(60, 2)), rng.uniform(-4, 4, size=60)])
    batched = cast_rays(s, states)
    looped = np.stack([cast_rays(s, st)[0] for st in states])
    np.testing.assert_array_equal(batched, looped)


@pytest.mark.parametrize("chunk", [1, 7, 59, 60, 1000])
def test_chunked_equals_unchunked(make_scenario, rng, chunk):
    s = random_scene(make_scenario, rng, 101, 100.0)
    # Some states inside obstacles (all-zero rows) among free ones.
    states = np.column_stack([rng.uniform(-15, 15, size=(60, 2)), rng.uniform(-4, 4, size=60)])
    whole = cast_rays(s, states, chunk=len(states))
    np.testing.assert_array_equal(cast_rays(s, states, chunk=chunk), whole)
    np.testing.assert_array_equal(cast_rays(s, states), whole)


def test_kernel_memory_is_bounded_by_chunks(make_scenario, rng, monkeypatch):
    """The kernel never sees more than CHUNK_READINGS readings at once, and the result is unchanged."""
    import uavcert.sensing as sensing

    s = random_scene(make_scenario, rng, 101, 100.0)
    states = np.column_stack([rng.uniform(-15, 15, size=(500, 2)), rng.uniform(-4, 4, size=500)])
    whole = cast_rays(s, states, chunk=len(states))
    kernel, seen = sensing._cast_kernel, []

    def spy(st, *rest):
        seen.append(rest[-1].size)
        return kernel(st, *rest)

    monkeypatch.setattr(sensing, "_cast_kernel", spy)
    monkeypatch.setattr(sensing, "CHUNK_READINGS", 101 * 64)
    np.testing.assert_array_equal(cast_rays(s, states), whole)
    assert max(seen) <= 101 * 64 and sum(seen) == whole.size and len(seen) == 8
    with pytest.raises(ValueError):
        cast_rays(s, states, chunk=0)
