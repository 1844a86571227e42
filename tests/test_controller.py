"""The control laws (reactive, nearest, optical_flow): hand-computed values, signs, the x-mirror symmetry,
saturation, batched equals a loop, gains in the scenario file."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uavcert.controller import (
    CONTROL_LAWS,
    nearest_yaw_rate,
    optical_flow_yaw_rate,
    range_weight,
    reactive_yaw_rate,
    yaw_rate,
)
from uavcert.errors import ScenarioError
from uavcert.scenario import (
    CONTROLLER_GAINS,
    ControllerParams,
    Sensor,
    dump_scenario_toml,
    load_scenario,
    scenario_from_dict,
)
from uavcert.sensing import cast_rays
from uavcert.simulate import closed_loop_field

INF = math.inf


def g_hand(r: float, c3: float) -> float:
    return (1 - r / c3) ** 2 / (1 + (r / c3) ** 3)


def test_range_weight_values():
    c3 = 6.0
    r = np.array([0.0, 3.0, 6.0, 12.0, 18.0, INF])
    # g(0) = 1; g(c3/2) = (1/4) / (9/8) = 2/9; g(c3) = 0; g(2 c3) = 1 / 9; g(3 c3) = 4 / 28.
    np.testing.assert_allclose(range_weight(r, c3), [1.0, 2.0 / 9.0, 0.0, 1.0 / 9.0, 4.0 / 28.0, 0.0], rtol=1e-15)
    rr = np.linspace(0, 30, 61)
    np.testing.assert_allclose(range_weight(rr, 12.0), [g_hand(x, 12.0) for x in rr], rtol=1e-14)
    # Bit for bit the dense formula it replaced, also for 0-d input, NaN and -inf (both read as misses).
    odd = np.array([0.5, np.nan, -INF, INF, 7.25, 1e-300])
    rho = np.where(np.isfinite(odd), odd, 0.0) / c3
    dense = np.where(np.isfinite(odd), (1.0 - rho) ** 2 / (1.0 + rho**3), 0.0)
    assert np.array_equal(range_weight(odd, c3), dense)
    assert range_weight(np.float64(3.0), c3).shape == () and float(range_weight(np.float64(3.0), c3)) == 2.0 / 9.0
    # A batch of readings (states x rays) with misses among the hits keeps its shape.
    grid = np.array([[3.0, INF, 6.0], [INF, INF, 12.0]])
    np.testing.assert_allclose(range_weight(grid, c3), [[2.0 / 9.0, 0.0, 0.0], [0.0, 0.0, 1.0 / 9.0]], rtol=1e-15)


def test_one_ray_hand_value():
    # Three rays at -45, 0, +45 degrees; only the left one (+45) sees something, at 3 m.
    p = ControllerParams(c1=1.5, c2=0.5, c3=6.0, goal_heading=0.1)
    sensor = Sensor(rays=3, fov_deg=90.0, max_range=10.0)
    u = reactive_yaw_rate(np.array([[0.0, 0.0, 0.2]]), np.array([[INF, INF, 3.0]]), p, sensor)
    want = -0.5 * math.sin(0.2 - 0.1) - 1.5 * math.sin(math.pi / 4) * (2.0 / 9.0)
    assert u.shape == (1,)
    assert u[0] == pytest.approx(want, rel=1e-14)
    # The same obstacle on the right (-45 deg) pushes the other way.
    u_r = reactive_yaw_rate(np.array([[0.0, 0.0, 0.2]]), np.array([[3.0, INF, INF]]), p, sensor)
    assert u_r[0] == pytest.approx(-0.5 * math.sin(0.1) + 1.5 * math.sin(math.pi / 4) * (2.0 / 9.0), rel=1e-14)


def test_several_rays_hand_sum():
    p = ControllerParams(c1=2.0, c2=0.0, c3=10.0)
    sensor = Sensor(rays=5, fov_deg=120.0, max_range=20.0)  # -60, -30, 0, 30, 60 deg
    ranges = np.array([[2.0, INF, 7.0, 5.0, 15.0]])
    want = -2.0 * (
        math.sin(math.radians(-60)) * g_hand(2.0, 10.0)
        + math.sin(0.0) * g_hand(7.0, 10.0)
        + math.sin(math.radians(30)) * g_hand(5.0, 10.0)
        + math.sin(math.radians(60)) * g_hand(15.0, 10.0)
    )
    u = reactive_yaw_rate(np.zeros((1, 3)), ranges, p, sensor)
    assert u[0] == pytest.approx(want, rel=1e-13)


def test_straight_ahead_ray_pushes_nothing():
    p = ControllerParams(c1=5.0, c2=0.0, c3=6.0)
    u = reactive_yaw_rate(np.zeros((1, 3)), np.array([[0.5]]), p, Sensor(rays=1, fov_deg=30.0))
    assert u[0] == 0.0


@pytest.mark.parametrize("goal", [0.0, 0.4, -1.0])
def test_no_obstacles_goal_term_only(rng, goal):
    p = ControllerParams(c1=3.0, c2=1.7, c3=12.0, goal_heading=goal)
    sensor = Sensor(rays=11, fov_deg=100.0)
    states = np.column_stack([rng.uniform(-5, 5, size=(20, 2)), rng.uniform(-3, 3, size=20)])
    u = reactive_yaw_rate(states, np.full((20, 11), INF), p, sensor)
    np.testing.assert_allclose(u, -1.7 * np.sin(states[:, 2] - goal), rtol=1e-15, atol=1e-16)
    # Heading left of the goal (psi > goal, small) gives u < 0.
    left = (states[:, 2] > goal) & (states[:, 2] - goal < math.pi)
    assert np.all(u[left] < 0)


def test_no_obstacles_in_the_scene(empty_scene, rng):
    s = empty_scene
    states = np.column_stack([rng.uniform(-5, 5, size=(15, 2)), rng.uniform(-1.3, 1.3, size=15)])
    f = closed_loop_field(s, states)
    np.testing.assert_allclose(f[:, 2], -s.controller.c2 * np.sin(states[:, 2] - s.controller.goal_heading))
    np.testing.assert_allclose(f[:, 0], -10.0 * np.sin(states[:, 2]))
    np.testing.assert_allclose(f[:, 1], 10.0 * np.cos(states[:, 2]))


def test_inf_ranges_contribute_nothing(rng):
    p = ControllerParams(c1=1.3, c2=0.6, c3=8.0, goal_heading=0.2)
    sensor = Sensor(rays=21, fov_deg=100.0)
    states = np.column_stack([np.zeros((30, 2)), rng.uniform(-1, 1, size=30)])
    ranges = rng.uniform(0, 25, size=(30, 21))
    ranges[rng.uniform(size=ranges.shape) < 0.5] = INF
    u = reactive_yaw_rate(states, ranges, p, sensor)
    theta = sensor.ray_angles
    for i in range(30):
        push = sum(math.sin(theta[k]) * g_hand(ranges[i, k], 8.0) for k in range(21) if math.isfinite(ranges[i, k]))
        want = -0.6 * math.sin(states[i, 2] - 0.2) - 1.3 * push
        assert u[i] == pytest.approx(want, rel=1e-12, abs=1e-14)
    assert np.all(np.isfinite(u))


def test_saturation_clips():
    sensor = Sensor(rays=3, fov_deg=90.0)
    ranges = np.array([[INF, INF, 0.0], [0.0, INF, INF], [INF, INF, INF]])
    states = np.array([[0, 0, 0.0], [0, 0, 0.0], [0, 0, 0.01]])
    raw = reactive_yaw_rate(states, ranges, ControllerParams(c1=10.0, c2=1.0, c3=6.0), sensor)
    # raw: -10 sin(45 deg) g(0) = -7.07, +7.07, and -sin(0.01) (inside the limit)
    np.testing.assert_allclose(raw, [-10 * math.sqrt(0.5), 10 * math.sqrt(0.5), -math.sin(0.01)], rtol=1e-14)
    sat = reactive_yaw_rate(states, ranges, ControllerParams(c1=10.0, c2=1.0, c3=6.0, u_max=3.0), sensor)
    np.testing.assert_allclose(sat, [-3.0, 3.0, -math.sin(0.01)], rtol=1e-14)


def test_saturation_in_closed_loop(make_scenario):
    s = make_scenario(
        [[[-6.0, 2.0], [-2.0, 2.0], [-2.0, 6.0], [-6.0, 6.0]]],
        controller={"kind": "reactive", "c1": 50.0, "c2": 0.0, "c3": 12.0, "goal_heading": 0.0, "u_max": 0.75},
    )
    f = closed_loop_field(s, np.array([[0.0, 0.0, 0.0]]))
    assert f[0, 2] == -0.75


@pytest.mark.parametrize("side", [+1.0, -1.0])
def test_obstacle_on_the_left_turns_right(make_scenario, side):
    # A square ahead-left (side = +1, x < 0) or ahead-right (side = -1); no goal term.
    sq = [[-6.0, 3.0], [-3.0, 3.0], [-3.0, 6.0], [-6.0, 6.0]]
    if side < 0:
        sq = [[-x, y] for x, y in reversed(sq)]
    s = make_scenario([sq], controller={"kind": "reactive", "c1": 1.0, "c2": 0.0, "c3": 12.0, "goal_heading": 0.0})
    state = np.array([[0.0, 0.0, 0.0]])
    r = cast_rays(s, state)[0]
    theta = s.sensor.ray_angles
    hit = np.isfinite(r)
    assert hit.any() and np.all(np.sign(theta[hit]) == side)
    u = closed_loop_field(s, state)[0, 2]
    assert np.sign(u) == -side
    # ... and equals the hand sum over the rays that hit.
    want = -sum(math.sin(t) * g_hand(d, 12.0) for t, d in zip(theta[hit], r[hit]))
    assert u == pytest.approx(want, rel=1e-12)


def test_goal_term_sign():
    p = ControllerParams(c1=0.0, c2=1.0, c3=6.0, goal_heading=0.0)
    sensor = Sensor(rays=3, fov_deg=90.0)
    u = reactive_yaw_rate(np.array([[0, 0, 0.3], [0, 0, -0.3]]), np.full((2, 3), INF), p, sensor)
    assert u[0] < 0 < u[1]  # heading left of the goal: turn right, and vice versa


@pytest.mark.parametrize("goal", [0.0, 0.35])
def test_mirror_flips_the_sign_of_u(forest_scene, mirror, rng, goal):
    s = forest_scene.replace(controller={"kind": "reactive", "c1": 1.0, "c2": 0.8, "c3": 12.0, "goal_heading": goal})
    m = mirror(s)
    assert m.controller.goal_heading == -goal
    states = s.domain.sample(rng, 400)
    mirrored = states * [-1.0, 1.0, -1.0]
    f = closed_loop_field(s, states)
    fm = closed_loop_field(m, mirrored)
    np.testing.assert_allclose(fm[:, 2], -f[:, 2], rtol=0, atol=1e-9)
    np.testing.assert_allclose(fm[:, 0], -f[:, 0], atol=1e-12)
    np.testing.assert_allclose(fm[:, 1], f[:, 1], atol=1e-12)
    # The obstacles are really seen: a good share of states has an obstacle term.
    pure_goal = -0.8 * np.sin(states[:, 2] - goal)
    assert np.mean(np.abs(f[:, 2] - pure_goal) > 1e-6) > 0.3
    # Ranges mirror too: ray k of the mirrored scene is ray (rays - 1 - k) of the original.
    r, rm = cast_rays(s, states), cast_rays(m, mirrored)
    assert np.array_equal(np.isinf(r), np.isinf(rm[:, ::-1]))
    fin = np.isfinite(r)
    np.testing.assert_allclose(rm[:, ::-1][fin], r[fin], atol=1e-9)


def test_mirror_symmetric_corridor_centre_line_has_zero_obstacle_term(corridor_scene):
    # The corridor is its own mirror image: on x = 0 with psi = 0 the walls balance.
    states = np.column_stack([np.zeros(9), np.linspace(-9, 9, 9), np.zeros(9)])
    u = closed_loop_field(corridor_scene, states)[:, 2]
    np.testing.assert_allclose(u, 0.0, atol=1e-9)
    # Off centre, towards the left wall (x < 0): the left wall is nearer, so turn right.
    u_left = closed_loop_field(corridor_scene, np.array([[-3.0, 0.0, 0.0]]))[0, 2]
    u_right = closed_loop_field(corridor_scene, np.array([[3.0, 0.0, 0.0]]))[0, 2]
    assert u_left < 0 < u_right and u_left == pytest.approx(-u_right, abs=1e-9)


def test_batched_equals_loop(forest_scene, rng):
    states = forest_scene.domain.sample(rng, 50)
    ranges = cast_rays(forest_scene, states)
    u = reactive_yaw_rate(states, ranges, forest_scene.controller, forest_scene.sensor)
    for i in range(50):
        ui = reactive_yaw_rate(states[i : i + 1], ranges[i : i + 1], forest_scene.controller, forest_scene.sensor)
        assert ui[0] == pytest.approx(u[i], rel=1e-13, abs=1e-15)


INF = math.inf
KINDS = ["reactive", "nearest", "optical_flow"]
# Each kind with its obstacle term switched on and the goal term off.
NO_GOAL = {
    "reactive": {"kind": "reactive", "c1": 1.0, "c2": 0.0, "c3": 12.0},
    "nearest": {"kind": "nearest", "c2": 0.0, "k": 4.0, "d0": 12.0},
    "optical_flow": {"kind": "optical_flow", "c2": 0.0, "k": 3.0, "d_min": 1.0},
}


def test_every_kind_has_a_law_and_gains():
    assert set(CONTROL_LAWS) == set(CONTROLLER_GAINS) >= set(KINDS)
    for kind in KINDS:
        assert CONTROLLER_GAINS[kind][0].name in ("c1", "c2")
        assert "c2" in [g.name for g in CONTROLLER_GAINS[kind]]


def test_nearest_hand_value():
    # Five rays at -60, -30, 0, 30, 60 deg; nearest hit 4 m at +30 deg, goal 0.2 rad to the right.
    p = ControllerParams.from_gains("nearest", {"c2": 0.5, "k": 3.0, "d0": 10.0}, goal_heading=-0.2)
    sensor = Sensor(rays=5, fov_deg=120.0)
    ranges = np.array([[9.0, INF, 6.0, 4.0, 5.0]])
    u = nearest_yaw_rate(np.array([[1.0, 2.0, 0.1]]), ranges, p, sensor)
    want = -0.5 * math.sin(0.1 + 0.2) - 3.0 * math.sin(math.radians(30)) * (1 - 4.0 / 10.0) ** 2
    assert u[0] == pytest.approx(want, rel=1e-13)
    # Beyond d0 nothing pushes; with no hit at all only the goal term is left.
    far = nearest_yaw_rate(np.array([[0, 0, 0.1]]), np.array([[INF, 12.0, INF, 11.0, INF]]), p, sensor)
    assert far[0] == pytest.approx(-0.5 * math.sin(0.3), rel=1e-14)
    none = nearest_yaw_rate(np.array([[0, 0, 0.1]]), np.full((1, 5), INF), p, sensor)
    assert none[0] == pytest.approx(-0.5 * math.sin(0.3), rel=1e-14)


def test_nearest_ties_are_averaged():
    p = ControllerParams.from_gains("nearest", {"c2": 0.0, "k": 1.0, "d0": 10.0})
    sensor = Sensor(rays=5, fov_deg=120.0)
    # Symmetric ties: zero. Ties at 30 and 60 deg: the mean of their sines.
    sym = nearest_yaw_rate(np.zeros((1, 3)), np.array([[5.0, INF, INF, INF, 5.0]]), p, sensor)
    assert sym[0] == 0.0
    two = nearest_yaw_rate(np.zeros((1, 3)), np.array([[INF, INF, 7.0, 5.0, 5.0]]), p, sensor)
    s = (math.sin(math.radians(30)) + math.sin(math.radians(60))) / 2
    assert two[0] == pytest.approx(-s * 0.25, rel=1e-13)


def test_optical_flow_hand_value():
    p = ControllerParams.from_gains("optical_flow", {"c2": 0.7, "k": 2.0, "d_min": 1.0}, goal_heading=0.1)
    sensor = Sensor(rays=5, fov_deg=120.0)
    ranges = np.array([[2.0, INF, 3.0, 4.0, 0.25]])  # the last one is clamped to d_min = 1
    v = 8.0
    u = optical_flow_yaw_rate(np.array([[0.0, 0.0, -0.2]]), ranges, p, sensor, v)
    f_left = v * (math.sin(math.radians(30)) / 4.0 + math.sin(math.radians(60)) / 1.0) / 5
    f_right = v * (math.sin(math.radians(60)) / 2.0) / 5
    want = -0.7 * math.sin(-0.2 - 0.1) - 2.0 * (f_left - f_right)
    assert u[0] == pytest.approx(want, rel=1e-13)
    # The flow scales with the speed.
    u2 = optical_flow_yaw_rate(np.array([[0.0, 0.0, -0.2]]), ranges, p, sensor, 2 * v)
    assert u2[0] - (-0.7 * math.sin(-0.3)) == pytest.approx(2 * (want + 0.7 * math.sin(-0.3)), rel=1e-13)


@pytest.mark.parametrize("kind", KINDS)
def test_saturation_applies_to_every_kind(kind):
    gains = {k: v for k, v in NO_GOAL[kind].items() if k != "kind"}
    gains = {k: (50.0 * v if k in ("c1", "k") else v) for k, v in gains.items()}
    p = ControllerParams.from_gains(kind, gains, u_max=0.5)
    sensor = Sensor(rays=3, fov_deg=90.0)
    u = yaw_rate(np.zeros((2, 3)), np.array([[INF, INF, 1.0], [1.0, INF, INF]]), p, sensor, 10.0)
    np.testing.assert_array_equal(u, [-0.5, 0.5])


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("side", [+1.0, -1.0])
def test_obstacle_on_the_left_turns_right_for_every_kind(make_scenario, kind, side):
    sq = [[-6.0, 3.0], [-3.0, 3.0], [-3.0, 6.0], [-6.0, 6.0]]
    if side < 0:
        sq = [[-x, y] for x, y in reversed(sq)]
    s = make_scenario([sq], controller=NO_GOAL[kind])
    state = np.array([[0.0, 0.0, 0.0]])
    theta = s.sensor.ray_angles
    hit = np.isfinite(cast_rays(s, state)[0])
    assert hit.any() and np.all(np.sign(theta[hit]) == side)
    u = closed_loop_field(s, state)[0, 2]
    assert np.sign(u) == -side


@pytest.mark.parametrize("kind", KINDS)
def test_mirror_flips_the_sign_of_u_for_every_kind(forest_scene, mirror, rng, kind):
    ctrl = dict(NO_GOAL[kind], c2=0.8, goal_heading=0.3)
    s = forest_scene.replace(controller=ctrl)
    m = mirror(s)
    states = s.domain.sample(rng, 400)
    f = closed_loop_field(s, states)
    fm = closed_loop_field(m, states * [-1.0, 1.0, -1.0])
    np.testing.assert_allclose(fm[:, 2], -f[:, 2], rtol=0, atol=1e-9)
    pure_goal = -0.8 * np.sin(states[:, 2] - 0.3)
    assert np.mean(np.abs(f[:, 2] - pure_goal) > 1e-6) > 0.3  # the obstacles are seen


@pytest.mark.parametrize("kind", KINDS)
def test_corridor_centre_line_balances(corridor_scene, kind):
    s = corridor_scene.replace(controller=NO_GOAL[kind])
    states = np.column_stack([np.zeros(5), np.linspace(-8, 8, 5), np.zeros(5)])
    np.testing.assert_allclose(closed_loop_field(s, states)[:, 2], 0.0, atol=1e-9)
    u = closed_loop_field(s, np.array([[-3.0, 0.0, 0.0], [3.0, 0.0, 0.0]]))[:, 2]
    assert u[0] < 0 < u[1]  # nearer the left wall: turn right


@pytest.mark.parametrize("kind", KINDS)
def test_batched_equals_loop_for_every_kind(forest_scene, rng, kind):
    s = forest_scene.replace(controller=NO_GOAL[kind])
    states = s.domain.sample(rng, 40)
    ranges = cast_rays(s, states)
    u = yaw_rate(states, ranges, s.controller, s.sensor, 10.0)
    for i in range(40):
        ui = yaw_rate(states[i : i + 1], ranges[i : i + 1], s.controller, s.sensor, 10.0)
        assert ui[0] == pytest.approx(u[i], rel=1e-12, abs=1e-12)


# ------------------------------------------------------------------ scenario files


@pytest.mark.parametrize("kind", KINDS)
def test_scenario_round_trip(make_scenario_dict, kind, tmp_path):
    d = make_scenario_dict(controller=dict(NO_GOAL[kind], goal_heading=0.25, u_max=2.0))
    s = scenario_from_dict(d)
    assert s.controller.kind == kind
    assert s.to_dict()["controller"] == d["controller"]
    assert scenario_from_dict(s.to_dict()) == s
    p = tmp_path / "s.toml"
    p.write_text(dump_scenario_toml(s))
    assert load_scenario(p) == s


def test_defaults_fill_in_for_the_new_kinds(make_scenario_dict):
    s = scenario_from_dict(make_scenario_dict(controller={"kind": "nearest"}))
    assert s.controller.gain_values == {g.name: g.default for g in CONTROLLER_GAINS["nearest"]}
    assert s.to_dict()["controller"] == {"kind": "nearest", **s.controller.gain_values, "goal_heading": 0.0}


@pytest.mark.parametrize(
    ("controller", "field", "reason"),
    [
        ({"kind": "nearest", "c1": 1.0}, "controller.c1", "unknown key for controller kind 'nearest'"),
        ({"kind": "nearest", "d_min": 1.0}, "controller.d_min", "unknown key"),
        ({"kind": "optical_flow", "d0": 1.0}, "controller.d0", "unknown key"),
        ({"kind": "reactive", "c1": 1.0, "c2": 1.0, "c3": 1.0, "k": 2.0}, "controller.k", "unknown key"),
        ({"kind": "nearest", "k": -1.0}, "controller.k", ">= 0"),
        ({"kind": "nearest", "d0": 0.0}, "controller.d0", "positive"),
        ({"kind": "optical_flow", "d_min": -1.0}, "controller.d_min", "positive"),
        ({"kind": "optical_flow", "k": "big"}, "controller.k", "must be a number"),
        ({"kind": "optical_flow", "c2": math.nan}, "controller.c2", "finite"),
        ({"kind": "pid"}, "controller.kind", "unknown controller 'pid'"),
    ],
)
def test_bad_gains_name_file_and_field(make_scenario_dict, controller, field, reason):
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict(make_scenario_dict(controller=controller), source="mine.toml")
    assert exc.value.field == field and exc.value.path == "mine.toml"
    assert reason in exc.value.reason
    assert str(exc.value).startswith(f"mine.toml: {field}: ")


def test_controller_params_api():
    p = ControllerParams.from_gains("optical_flow", {"k": 1.5, "c2": 0.2}, u_max=3.0)
    assert p.gain_values == {"c2": 0.2, "k": 1.5, "d_min": 1.0} and p.c2 == 0.2 and p.gain("k") == 1.5
    assert p == ControllerParams.from_gains("optical_flow", {"c2": 0.2, "k": 1.5, "d_min": 1.0}, u_max=3.0)
    with pytest.raises(ValueError, match="not gains of 'nearest'"):
        ControllerParams.from_gains("nearest", {"c3": 1.0})
    with pytest.raises(ValueError, match="unknown controller kind"):
        ControllerParams(kind="pid")
    with pytest.raises(KeyError):
        p.gain("c1")
