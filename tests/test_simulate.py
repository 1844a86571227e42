"""The simulator: straight lines (u = 0), circles (constant u), exact stop events, sampling."""

from __future__ import annotations

import importlib
import math

import numpy as np
import pytest
from shapely.geometry import LineString, Point, Polygon

from uavcert.geometry import distance_to_polygon
from uavcert.simulate import (
    Outcome,
    SimulateOptions,
    closed_loop_field,
    estimate_safe_fraction,
    in_any_obstacle,
    simulate,
    wilson_interval,
)

# The module itself (the package re-exports a function of the same name).
simulate_module = importlib.import_module("uavcert.simulate")

Z95 = 1.959963984540054
SQUARE_OBSTACLE = [[-1.0, 4.0], [1.0, 4.0], [1.0, 6.0], [-1.0, 6.0]]
OFF = {"kind": "reactive", "c1": 0.0, "c2": 0.0, "c3": 12.0, "goal_heading": 0.0}  # u = 0


def straight_exit(s, start):
    """Closed-form exit time and point of a straight flight (u = 0) from start."""
    x0, y0, psi = start
    v = s.aircraft.speed
    hx, hy = -math.sin(psi), math.cos(psi)
    times = []
    for lo, hi, p, h in ((*s.domain.x, x0, hx), (*s.domain.y, y0, hy)):
        if h > 0:
            times.append((hi - p) / (v * h))
        elif h < 0:
            times.append((lo - p) / (v * h))
    t = min(times)
    return t, np.array([x0 + v * t * hx, y0 + v * t * hy, psi])


def constant_u(monkeypatch, u: float) -> None:
    """Make the controller command a constant yaw rate u [rad/s]."""
    monkeypatch.setattr(
        simulate_module, "yaw_rate", lambda states, ranges, params, sensor, speed: np.full(len(states), u)
    )


# ------------------------------------------------------------------ straight lines


def test_straight_lines_exit_at_the_closed_form(make_scenario, rng):
    # Obstacles far off to the side do not matter; u = 0 because c1 = c2 = 0.
    s = make_scenario([[[-11.9, 25.0], [-11.0, 25.0], [-11.0, 26.0]]], controller=OFF)
    starts = np.column_stack(
        [rng.uniform(-3, 3, size=30), rng.uniform(-10, 10, size=30), rng.uniform(-1.2, 1.2, size=30)]
    )
    res = simulate(s, starts, SimulateOptions(dt=0.01, exit_through_heading=True))
    for i, st in enumerate(starts):
        t, end = straight_exit(s, st)
        if LineString([st[:2], end[:2]]).distance(Polygon(s.obstacles[0].vertices)) < 1e-6:
            continue  # this line would clip the obstacle: not a pure exit
        assert res.outcome[i] == Outcome.EXITED
        assert res.end_time[i] == pytest.approx(t, abs=1e-9)
        np.testing.assert_allclose(res.end_state[i], end, atol=1e-9)
        assert res.end_state[i, 2] == st[2]  # u = 0: the heading never changes
        assert res.obstacle[i] == -1 and np.all(np.isnan(res.hit_point[i]))


def test_straight_line_horizon(make_scenario):
    s = make_scenario([], controller=OFF)
    st = np.array([[0.0, 0.0, 0.3], [1.0, -5.0, -0.2]])
    res = simulate(s, st, SimulateOptions(dt=0.01, horizon=0.5))
    assert np.all(res.outcome == Outcome.HORIZON)
    np.testing.assert_allclose(res.end_time, 0.5, rtol=1e-12)
    want = st + 0.5 * 10.0 * np.column_stack([-np.sin(st[:, 2]), np.cos(st[:, 2]), np.zeros(2)])
    np.testing.assert_allclose(res.end_state, want, atol=1e-12)
    assert res.counts == {"exited": 0, "collided": 0, "horizon": 2}


def test_default_horizon(make_scenario, monkeypatch):
    s = make_scenario([], controller=OFF, aircraft={"speed": 1.0})
    # Flying +Y from the bottom of a 42 m tall domain at 1 m/s would take 42 s; the default
    # horizon is 4 * hypot(24, 42) / 1 = 193.5 s, so the trajectory exits first.
    res = simulate(s, np.array([[0.0, -12.0, 0.0]]), SimulateOptions(dt=0.5))
    assert res.outcome[0] == Outcome.EXITED and res.end_time[0] == pytest.approx(42.0, abs=1e-9)
    # Turning in circles forever (exit_through_heading off) stops at the default horizon,
    # rounded up to whole steps.
    s2 = make_scenario([], controller=OFF)
    constant_u(monkeypatch, 2.0)
    res2 = simulate(s2, np.array([[0.0, 0.0, 0.0]]), SimulateOptions(dt=0.25, exit_through_heading=False))
    horizon = 4 * math.hypot(24.0, 42.0) / 10.0
    assert res2.outcome[0] == Outcome.HORIZON
    assert res2.end_time[0] == pytest.approx(math.ceil(horizon / 0.25) * 0.25, abs=1e-12)


# ------------------------------------------------------------------ circles


def _circle(start, u, v, t):
    x0, y0, p0 = start
    p = p0 + u * t
    r = v / u
    return np.column_stack([x0 + r * (np.cos(p) - math.cos(p0)), y0 + r * (np.sin(p) - math.sin(p0)), p])


def test_constant_u_flies_a_circle_with_rk4_accuracy(make_scenario, monkeypatch):
    u = 0.8
    s = make_scenario(
        [], controller=OFF, domain={"x": [-50.0, 50.0], "y": [-50.0, 50.0], "psi": [-1.3, 1.3]}
    )
    constant_u(monkeypatch, u)
    start = np.array([1.0, -2.0, 0.2])
    errors = {}
    for dt in (0.2, 0.1, 0.01):
        res = simulate(s, start[None], SimulateOptions(dt=dt, horizon=4.0, exit_through_heading=False, record=True))
        assert res.outcome[0] == Outcome.HORIZON
        traj = res.trajectories[0]
        t = dt * np.arange(traj.shape[0])
        want = _circle(start, u, 10.0, t)
        np.testing.assert_allclose(traj[:, 2], want[:, 2], atol=1e-12)  # psi' = u is integrated exactly
        errors[dt] = float(np.max(np.linalg.norm(traj[:, :2] - want[:, :2], axis=1)))
        # Every recorded point is on the circle of radius v / u around the centre.
        centre = start[:2] + 12.5 * np.array([-math.cos(0.2), -math.sin(0.2)])
        np.testing.assert_allclose(np.linalg.norm(traj[:, :2] - centre, axis=1), 12.5, atol=10 * errors[dt] + 1e-12)
    # Fourth order: halving dt divides the error by about 16.
    assert 12.0 < errors[0.2] / errors[0.1] < 20.0
    assert errors[0.01] < 1e-8
    # The error scale of RK4 (Simpson's rule here): v u^4 dt^4 T / 2880.
    assert errors[0.1] < 10.0 * 0.8**4 * 0.1**4 * 4.0 / 2880 * 2


def test_exit_through_heading(make_scenario, monkeypatch):
    # u = 2 rad/s from psi = 0: psi reaches the domain's 1.3 at t = 0.65 s, while the circle
    # (radius 5 m, centre (-5, 0)) stays inside the x-y box.
    s = make_scenario([], controller=OFF)
    constant_u(monkeypatch, 2.0)
    start = np.array([[0.0, 0.0, 0.0]])
    res = simulate(s, start, SimulateOptions(dt=0.01, horizon=5.0, exit_through_heading=True))
    assert res.outcome[0] == Outcome.EXITED
    assert res.end_time[0] == pytest.approx(0.65, abs=1e-9)
    assert res.end_state[0, 2] == pytest.approx(1.3, abs=1e-12)
    np.testing.assert_allclose(res.end_state[0, :2], _circle(start[0], 2.0, 10.0, np.array([0.65]))[0, :2], atol=1e-4)

    res2 = simulate(s, start, SimulateOptions(dt=0.01, horizon=5.0, exit_through_heading=False))
    assert res2.outcome[0] == Outcome.HORIZON
    assert res2.end_state[0, 2] == pytest.approx(10.0, abs=1e-9)
    np.testing.assert_allclose(res2.end_state[0, :2], _circle(start[0], 2.0, 10.0, np.array([5.0]))[0, :2], atol=1e-6)


# ------------------------------------------------------------------ collisions


THIN_WALL = [[-10.0, 5.0], [10.0, 5.0], [10.0, 5.1], [-10.0, 5.1]]


@pytest.mark.parametrize("psi", [0.0, 0.3, -0.6])
def test_large_step_does_not_jump_over_a_thin_wall(make_scenario, psi):
    s = make_scenario([THIN_WALL], controller=OFF)
    x0, y0 = 0.5, 0.3
    dt = 0.5  # 5 m per step: from y = 0.3 the first step ends beyond y = 5.1
    res = simulate(s, np.array([[x0, y0, psi]]), SimulateOptions(dt=dt))
    v = 10.0
    y1 = y0 + v * dt * math.cos(psi)
    assert y1 > 5.1 or psi != 0.0  # the step end is past the wall (for psi = 0 by design)
    assert res.outcome[0] == Outcome.COLLIDED and res.obstacle[0] == 0
    hit = np.array([x0 - math.tan(psi) * (5.0 - y0), 5.0])  # the line meets the edge y = 5
    np.testing.assert_allclose(res.hit_point[0], hit, atol=1e-12)
    np.testing.assert_allclose(res.end_state[0], [*hit, psi], atol=1e-12)
    assert res.end_time[0] == pytest.approx((5.0 - y0) / (v * math.cos(psi)), abs=1e-12)
    assert distance_to_polygon(res.hit_point[:1], s.polygons[0])[0] == 0.0
    assert Polygon(THIN_WALL).exterior.distance(Point(res.hit_point[0])) < 1e-12


def test_large_step_clipping_a_corner(make_scenario):
    # The line through (0.49, 2.4) at psi = -0.5 cuts 1 cm off the corner (0.5, 2.4) of a thin
    # plate and leaves through its right side; neither step end is anywhere near it.
    plate = [[-0.5, 2.4], [0.5, 2.4], [0.5, 2.6], [-0.5, 2.6]]
    s = make_scenario([plate], controller=OFF)
    psi = -0.5
    h = np.array([-math.sin(psi), math.cos(psi)])
    start = np.array([0.49, 2.4]) - 2.1 * h
    res = simulate(s, np.array([[*start, psi]]), SimulateOptions(dt=0.5))
    assert res.outcome[0] == Outcome.COLLIDED
    np.testing.assert_allclose(res.hit_point[0], [0.49, 2.4], atol=1e-12)
    assert res.end_time[0] == pytest.approx(0.21, abs=1e-12)


def test_collision_before_exit_in_the_same_step(make_scenario):
    # Both the wall (at y = 29.5) and the domain edge (y = 30) are crossed in the first step.
    s = make_scenario([[[-5.0, 29.5], [5.0, 29.5], [5.0, 40.0], [-5.0, 40.0]]], controller=OFF)
    res = simulate(s, np.array([[0.0, 28.0, 0.0]]), SimulateOptions(dt=0.5))
    assert res.outcome[0] == Outcome.COLLIDED and res.end_time[0] == pytest.approx(0.15, abs=1e-12)
    # A wall beyond the domain edge is never reached: the flight exits at y = 30.
    s2 = make_scenario([[[-5.0, 30.5], [5.0, 30.5], [5.0, 40.0], [-5.0, 40.0]]], controller=OFF)
    res2 = simulate(s2, np.array([[0.0, 28.0, 0.0]]), SimulateOptions(dt=0.5))
    assert res2.outcome[0] == Outcome.EXITED and res2.end_time[0] == pytest.approx(0.2, abs=1e-12)
    np.testing.assert_allclose(res2.end_state[0], [0.0, 30.0, 0.0], atol=1e-12)


def test_start_inside_or_on_an_obstacle(square_scene):
    starts = np.array([[0.0, 5.0, 0.0], [1.0, 5.0, 0.3], [1.0, 4.0, -1.0], [0.0, 0.0, 0.0], [20.0, 0.0, 0.0]])
    res = simulate(square_scene, starts, SimulateOptions(dt=0.01, horizon=0.05))
    assert res.outcome[:3].tolist() == [Outcome.COLLIDED] * 3
    assert np.all(res.end_time[:3] == 0.0) and res.obstacle[:3].tolist() == [0, 0, 0]
    np.testing.assert_array_equal(res.hit_point[:3], starts[:3, :2])
    assert res.outcome[3] == Outcome.HORIZON
    assert res.outcome[4] == Outcome.EXITED and res.end_time[4] == 0.0  # starts outside the domain
    assert res.collided.tolist() == [True, True, True, False, False]


def test_closed_loop_collisions_hit_the_boundary(forest_scene, rng):
    s = forest_scene
    starts = s.domain.sample(rng, 60)
    res = simulate(s, starts, SimulateOptions(dt=0.05, record=True))
    polys = [Polygon(o.vertices) for o in s.obstacles]
    inside0 = np.array([any(p.covers(Point(st[:2])) for p in polys) for st in starts])
    assert np.array_equal(res.outcome[inside0], np.full(inside0.sum(), Outcome.COLLIDED))
    moving_hits = np.flatnonzero((res.outcome == Outcome.COLLIDED) & ~inside0)
    assert moving_hits.size > 0
    for i in moving_hits:
        j = res.obstacle[i]
        assert polys[j].exterior.distance(Point(res.hit_point[i])) < 1e-9
        assert res.end_time[i] > 0
    for i in range(len(starts)):
        traj = res.trajectories[i]
        valid = traj[~np.isnan(traj[:, 0])]
        np.testing.assert_array_equal(valid[-1], res.end_state[i])
        if inside0[i]:
            continue
        # No recorded state before the stop is in an obstacle, and all are in the domain.
        assert not in_any_obstacle(s, valid[:-1]).any()
        assert s.domain.contains(valid[:-1]).all() or not s.domain.contains(valid[:1]).all()
        if res.outcome[i] == Outcome.EXITED:
            e = res.end_state[i]
            gap = np.minimum(np.abs(e - s.domain.lower), np.abs(e - s.domain.upper))
            assert gap.min() < 1e-9  # on the boundary of the box
        n_steps = len(valid) - 1
        assert res.end_time[i] == pytest.approx(n_steps * 0.05, abs=0.05 + 1e-9)


def test_batched_equals_single(forest_scene, rng):
    s = forest_scene
    starts = np.concatenate([s.initial_set.sample(rng, 6), s.domain.sample(rng, 6)])
    opts = SimulateOptions(dt=0.02)
    res = simulate(s, starts, opts)
    res_chunked = simulate(s, starts, SimulateOptions(dt=0.02, chunk=5))
    for i, st in enumerate(starts):
        one = simulate(s, st[None], opts)
        assert one.outcome[0] == res.outcome[i] == res_chunked.outcome[i]
        assert one.obstacle[0] == res.obstacle[i]
        assert one.end_time[0] == pytest.approx(res.end_time[i], abs=1e-9)
        np.testing.assert_allclose(one.end_state[0], res.end_state[i], atol=1e-9)
        np.testing.assert_allclose(res_chunked.end_state[i], res.end_state[i], atol=1e-9)


def test_recorded_steps_are_rk4_of_the_field_bit_for_bit(forest_scene, rng):
    # One trajectory at a time, so that the field is evaluated on the same batches as here.
    s, dt = forest_scene, 0.05
    stops = set()
    for start in np.concatenate([[[0.0, 3.0, 0.0]], s.initial_set.sample(rng, 3), s.domain.sample(rng, 5)]):
        res = simulate(s, start[None], SimulateOptions(dt=dt, record=True))
        traj = res.trajectories[0]
        valid = traj[~np.isnan(traj[:, 0])]
        stops.add(Outcome(res.outcome[0]))
        for k in range(len(valid) - 2):  # the last recorded state is the stop point on the chord
            cur = valid[k : k + 1]
            k1 = closed_loop_field(s, cur)
            k2 = closed_loop_field(s, cur + 0.5 * dt * k1)
            k3 = closed_loop_field(s, cur + 0.5 * dt * k2)
            k4 = closed_loop_field(s, cur + dt * k3)
            np.testing.assert_array_equal(valid[k + 1], (cur + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4))[0])
        np.testing.assert_array_equal(valid[-1], res.end_state[0])
    assert stops >= {Outcome.COLLIDED, Outcome.EXITED}


def test_progress_counts_every_trajectory(square_scene, rng):
    seen = []
    starts = np.concatenate([[[0.0, 5.0, 0.0]], square_scene.domain.sample(rng, 9)])
    simulate(square_scene, starts, SimulateOptions(dt=0.1, horizon=1.0, chunk=4), progress=seen.append)
    assert sum(seen) == 10


def test_field_matches_its_definition(forest_scene, rng):
    from uavcert.controller import reactive_yaw_rate
    from uavcert.sensing import cast_rays

    s = forest_scene
    states = s.domain.sample(rng, 20)
    f = closed_loop_field(s, states)
    np.testing.assert_allclose(f[:, 0], -10.0 * np.sin(states[:, 2]), rtol=1e-15)
    np.testing.assert_allclose(f[:, 1], 10.0 * np.cos(states[:, 2]), rtol=1e-15)
    u = reactive_yaw_rate(states, cast_rays(s, states), s.controller, s.sensor)
    np.testing.assert_array_equal(f[:, 2], u)


def test_options_are_checked():
    for bad in ({"dt": 0.0}, {"dt": -1.0}, {"dt": math.inf}, {"dt": math.nan}, {"horizon": 0.0}, {"chunk": 0}):
        with pytest.raises(ValueError):
            SimulateOptions(**bad)


# ------------------------------------------------------------------ sampling


def test_wilson_interval_hand_values():
    # p = 0: [0, z^2 / (n + z^2)]; p = 1: [n / (n + z^2), 1] (the score interval's closed forms).
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(Z95**2 / (10 + Z95**2), rel=1e-12)
    lo, hi = wilson_interval(10, 10)
    assert hi == 1.0 and lo == pytest.approx(10 / (10 + Z95**2), rel=1e-12)
    # Published values: 8/10 -> (0.4902, 0.9433); 50/100 -> (0.4038, 0.5962).
    lo, hi = wilson_interval(8, 10)
    assert (round(lo, 4), round(hi, 4)) == (0.4902, 0.9433)
    lo, hi = wilson_interval(50, 100)
    assert (round(lo, 4), round(hi, 4)) == (0.4038, 0.5962)
    # Symmetric under successes <-> failures.
    a, b = wilson_interval(3, 17)
    c, d = wilson_interval(14, 17)
    assert a == pytest.approx(1 - d, abs=1e-15) and b == pytest.approx(1 - c, abs=1e-15)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    # The score interval's ends solve |p - p_hat| = z sqrt(p (1 - p) / n).
    for k, n in ((3, 17), (40, 90)):
        for p in wilson_interval(k, n):
            assert abs(p - k / n) == pytest.approx(Z95 * math.sqrt(p * (1 - p) / n), rel=1e-12)


def test_estimate_safe_fraction(corridor_scene):
    opts = SimulateOptions(dt=0.05)
    e = estimate_safe_fraction(corridor_scene, n=40, seed=3, options=opts)
    again = estimate_safe_fraction(corridor_scene, n=40, seed=3, options=opts)
    assert (e.fraction, e.n_safe, e.n_in_obstacles, e.n_horizon) == (
        again.fraction, again.n_safe, again.n_in_obstacles, again.n_horizon)
    np.testing.assert_array_equal(e.result.outcome, again.result.outcome)
    # The sample is default_rng(seed).uniform over the domain box.
    d = corridor_scene.domain
    starts = np.random.default_rng(3).uniform(d.lower, d.upper, size=(40, 3))
    np.testing.assert_array_equal(e.result.starts, starts)
    other = estimate_safe_fraction(corridor_scene, n=40, seed=4, options=opts)
    assert not np.array_equal(other.result.starts, starts)
    # Counts against an independent tally.
    walls = [Polygon(o.vertices) for o in corridor_scene.obstacles]
    in_obs = np.array([any(w.covers(Point(p[:2])) for w in walls) for p in starts])
    assert e.n_in_obstacles == int(in_obs.sum()) == int(np.sum(np.abs(starts[:, 0]) >= 5.0))
    safe = e.result.outcome != Outcome.COLLIDED
    assert e.n == 40 and e.n_safe == int(safe.sum()) and e.seed == 3
    assert e.fraction == e.n_safe / 40
    assert e.fraction_of_free == e.n_safe / (40 - e.n_in_obstacles)
    assert not np.any(safe & in_obs)
    assert e.interval == wilson_interval(e.n_safe, 40)
    assert e.interval[0] <= e.fraction <= e.interval[1]
    with pytest.raises(ValueError):
        estimate_safe_fraction(corridor_scene, n=0)


# ------------------------------------------------------------------ clearance


def test_clearance_of_straight_flights_against_shapely(make_scenario, rng):
    """u = 0: each run is a segment from its start to its exit (or hit) point, so its clearance
    is shapely's segment-polygon distance, sampled at the steps: never below it, and at most
    half a step (v dt / 2) above it."""
    s = make_scenario([SQUARE_OBSTACLE], controller=OFF)
    starts = np.column_stack(
        [rng.uniform(-5, 5, size=60), rng.uniform(-10, 3, size=60), rng.uniform(-1.2, 1.2, size=60)]
    )
    starts = starts[~in_any_obstacle(s, starts)]
    opts = SimulateOptions(dt=0.01, exit_through_heading=False, track_clearance=True)
    res = simulate(s, starts, opts)
    square = Polygon(SQUARE_OBSTACLE)
    for start, end, outcome, c in zip(starts, res.end_state, res.outcome, res.clearance, strict=True):
        if outcome == Outcome.COLLIDED:
            assert c == 0.0
            continue
        exact = LineString([start[:2], end[:2]]).distance(square)
        assert exact - 1e-9 <= c <= exact + 10.0 * opts.dt / 2
    assert np.any(res.outcome == Outcome.COLLIDED) and np.any(res.outcome == Outcome.EXITED)
    # By hand: flying up the line x = 3 passes the square's edge x = 1 at 2 m.
    hand = simulate(s, [[3.0, -5.0, 0.0], [2.5, -5.0, 0.0]], opts)
    np.testing.assert_allclose(hand.clearance, [2.0, 1.5], atol=1e-12)
    assert simulate(s, starts[:3]).clearance is None  # off unless asked for


def test_fraction_with_clearance(corridor_scene):
    e = estimate_safe_fraction(corridor_scene, n=60, seed=2,
                               options=SimulateOptions(dt=0.05, track_clearance=True))
    r = e.result
    assert e.fraction_with_clearance(0.0) == e.fraction
    for d in (0.5, 1.5, 3.0):
        assert e.fraction_with_clearance(d) == np.sum((r.outcome != Outcome.COLLIDED) & (r.clearance >= d)) / 60
    values = [e.fraction_with_clearance(d) for d in (0.0, 0.5, 1.0, 2.0, 4.0, 7.0)]
    assert values == sorted(values, reverse=True) and values[-1] == 0.0  # no state of |x| <= 6 is 7 m from both walls
    with pytest.raises(ValueError, match="track_clearance"):
        estimate_safe_fraction(corridor_scene, n=5, seed=0).fraction_with_clearance(1.0)
