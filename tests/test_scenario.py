"""Scenario files: the built-ins, every kind of bad input, the TOML round trip, random forests."""

from __future__ import annotations

import copy
import itertools
import math
import re
import sys
from importlib import resources
from typing import Any

import numpy as np
import pytest
from shapely.geometry import Polygon, box

from uavcert.errors import ScenarioError
from uavcert.forests import random_forest
from uavcert.geometry import polygon_problem
from uavcert.scenario import (
    FORMAT,
    Scenario,
    builtin_names,
    dump_scenario_toml,
    load_scenario,
    scenario_from_dict,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

NAN = float("nan")
INF = float("inf")


# ------------------------------------------------------------------ a TOML writer for the tests


def _value(v: Any) -> str:
    """TOML text of one value; NaN and inf become TOML's ``nan`` and ``inf``."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(a) for a in v) + "]"
    raise TypeError(v)


def to_toml(d: dict[str, Any]) -> str:
    """Minimal TOML writer: scalars and arrays first, then tables, then arrays of tables."""
    scalars = {k: v for k, v in d.items() if not isinstance(v, dict) and not _is_table_array(v)}
    tables = {k: v for k, v in d.items() if isinstance(v, dict)}
    arrays = {k: v for k, v in d.items() if _is_table_array(v)}
    lines = [f"{k} = {_value(v)}" for k, v in scalars.items()]
    for name, t in tables.items():
        lines += ["", f"[{name}]"] + [f"{k} = {_value(v)}" for k, v in t.items()]
    for name, items in arrays.items():
        for t in items:
            lines += ["", f"[[{name}]]"] + [f"{k} = {_value(v)}" for k, v in t.items()]
    return "\n".join(lines) + "\n"


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and len(v) > 0 and all(isinstance(a, dict) for a in v)


def write_and_load(tmp_path, d: dict[str, Any], name: str = "x.toml") -> Scenario:
    path = tmp_path / name
    path.write_text(to_toml(d), encoding="utf-8")
    return load_scenario(path)


def test_writer_round_trips_through_tomllib(make_scenario_dict):
    d = make_scenario_dict([[[0, 5], [1, 5], [0, 6]]], aircraft={"speed": NAN})
    back = tomllib.loads(to_toml(d))
    assert math.isnan(back["aircraft"]["speed"])
    back["aircraft"]["speed"] = d["aircraft"]["speed"] = 1.0
    assert back == d


# ------------------------------------------------------------------ built-ins


def test_builtin_names():
    assert {"forest3", "forest3-straddled", "corridor"} <= set(builtin_names())


def test_load_forest3():
    s = load_scenario("forest3")
    assert s.name == "forest3"
    assert s.source == "forest3.toml"
    assert (s.aircraft.speed, s.sensor.rays, s.sensor.fov_deg, s.sensor.max_range) == (10.0, 101, 100.0, 25.0)
    assert s.controller.kind == "reactive" and s.controller.u_max is None
    assert s.domain.x == (-12.0, 12.0) and s.domain.y == (-12.0, 30.0) and s.domain.psi == (-1.3, 1.3)
    assert s.initial_set.x == (-1.0, 1.0) and s.initial_set.y == (-10.0, -8.0)
    assert len(s.obstacles) == 3 and [len(o.vertices) for o in s.obstacles] == [4, 3, 5]
    assert s.obstacles[0].vertices == ((3.0, 3.0), (5.0, 3.0), (5.0, 5.0), (3.0, 5.0))
    # Independent check of the file contents against tomllib.
    raw = tomllib.loads(resources.files("uavcert").joinpath("scenarios", "forest3.toml").read_text())
    assert [list(map(list, o.vertices)) for o in s.obstacles] == [o["vertices"] for o in raw["obstacles"]]
    assert s.to_dict() == raw
    ini = box(s.initial_set.x[0], s.initial_set.y[0], s.initial_set.x[1], s.initial_set.y[1])
    for o in s.obstacles:
        assert not Polygon(o.vertices).intersects(ini)


def test_forest3_straddled_is_the_old_forest3_layout():
    s, new = load_scenario("forest3-straddled"), load_scenario("forest3")
    assert s.name == "forest3-straddled" and s.source == "forest3-straddled.toml"
    assert (s.aircraft, s.sensor, s.controller, s.domain, s.initial_set) == (
        new.aircraft, new.sensor, new.controller, new.domain, new.initial_set)
    assert [o.vertices for o in s.obstacles] == [
        ((2.0, 4.0), (4.0, 4.0), (4.0, 6.0), (2.0, 6.0)),
        ((-7.5, 13.0), (-4.0, 12.0), (-5.0, 16.0)),
        ((4.0, 17.0), (6.5, 16.5), (7.5, 19.0), (5.5, 21.0), (3.5, 19.5)),
    ]
    raw = tomllib.loads(resources.files("uavcert").joinpath("scenarios", "forest3-straddled.toml").read_text())
    assert s.to_dict() == raw


def test_load_corridor():
    s = load_scenario("corridor")
    assert s.name == "corridor" and len(s.obstacles) == 2
    walls = [Polygon(o.vertices) for o in s.obstacles]
    # Two walls, mirror images of each other in the y axis, |x| >= 5 inside them.
    assert walls[0].bounds == (-8.0, -100.0, -5.0, 100.0)
    assert walls[1].bounds == (5.0, -100.0, 8.0, 100.0)
    assert s.domain.x == (-6.0, 6.0)


def test_builtin_by_path_equals_by_name(tmp_path):
    text = resources.files("uavcert").joinpath("scenarios", "corridor.toml").read_text()
    p = tmp_path / "mine.toml"
    p.write_text(text)
    by_path = load_scenario(p)
    assert by_path == load_scenario("corridor")
    assert by_path.source == "mine.toml"


def test_missing_name_defaults_to_file_stem(tmp_path, make_scenario_dict):
    d = make_scenario_dict()
    del d["name"]
    assert write_and_load(tmp_path, d, "my-scene.toml").name == "my-scene"


def test_scenario_from_dict_equals_file(tmp_path, make_scenario_dict):
    d = make_scenario_dict([[[-1, 4], [1, 4], [0, 6]]])
    assert write_and_load(tmp_path, d) == scenario_from_dict(d)


# ------------------------------------------------------------------ bad input


def _set(path: str, value: Any):
    """Mutation: set ``a.b`` (or ``a[0].b``) to value; ``...`` deletes it."""

    def mutate(d: dict[str, Any]) -> None:
        parts = path.replace("]", "").replace("[", ".").split(".")
        node: Any = d
        for p in parts[:-1]:
            node = node[int(p)] if p.isdigit() else node[p]
        last = parts[-1]
        if value is ...:
            del node[int(last) if last.isdigit() else last]
        elif last.isdigit():
            node[int(last)] = value
        else:
            node[last] = value

    return mutate


SQ = [[-1.0, 4.0], [1.0, 4.0], [1.0, 6.0], [-1.0, 6.0]]
TRI = [[-7.5, 13.0], [-4.0, 12.0], [-5.0, 16.0]]

BAD_CASES = [
    # (id, mutation, field named in the message, fragment of the reason)
    ("format-missing", _set("format", ...), "format", "missing"),
    ("format-unknown", _set("format", "uavcert.scenario/2"), "format", "unknown format"),
    ("format-number", _set("format", 1), "format", "unknown format"),
    ("name-empty", _set("name", ""), "name", "non-empty string"),
    ("name-number", _set("name", 3), "name", "non-empty string"),
    ("unknown-top", _set("colour", "red"), "colour", "unknown key"),
    ("aircraft-missing", _set("aircraft", ...), "aircraft", "missing table"),
    ("aircraft-scalar", _set("aircraft", 3.0), "aircraft", "must be a table"),
    ("speed-missing", _set("aircraft.speed", ...), "aircraft.speed", "missing"),
    ("speed-string", _set("aircraft.speed", "fast"), "aircraft.speed", "must be a number"),
    ("speed-bool", _set("aircraft.speed", True), "aircraft.speed", "must be a number"),
    ("speed-list", _set("aircraft.speed", [1.0]), "aircraft.speed", "must be a number"),
    ("speed-zero", _set("aircraft.speed", 0.0), "aircraft.speed", "positive"),
    ("speed-negative", _set("aircraft.speed", -3), "aircraft.speed", "positive"),
    ("speed-nan", _set("aircraft.speed", NAN), "aircraft.speed", "finite"),
    ("speed-inf", _set("aircraft.speed", INF), "aircraft.speed", "finite"),
    ("unknown-aircraft", _set("aircraft.mass", 1.0), "aircraft.mass", "unknown key"),
    ("sensor-missing", _set("sensor", ...), "sensor", "missing table"),
    ("rays-zero", _set("sensor.rays", 0), "sensor.rays", ">= 1"),
    ("rays-negative", _set("sensor.rays", -5), "sensor.rays", ">= 1"),
    ("rays-fraction", _set("sensor.rays", 2.5), "sensor.rays", "integer"),
    ("rays-string", _set("sensor.rays", "many"), "sensor.rays", "integer"),
    ("rays-bool", _set("sensor.rays", True), "sensor.rays", "integer"),
    ("rays-nan", _set("sensor.rays", NAN), "sensor.rays", "integer"),
    ("fov-zero", _set("sensor.fov_deg", 0.0), "sensor.fov_deg", "(0, 360)"),
    ("fov-360", _set("sensor.fov_deg", 360.0), "sensor.fov_deg", "(0, 360)"),
    ("fov-negative", _set("sensor.fov_deg", -10.0), "sensor.fov_deg", "(0, 360)"),
    ("fov-large", _set("sensor.fov_deg", 400), "sensor.fov_deg", "(0, 360)"),
    ("fov-nan", _set("sensor.fov_deg", NAN), "sensor.fov_deg", "finite"),
    ("range-zero", _set("sensor.max_range", 0.0), "sensor.max_range", "positive"),
    ("range-negative", _set("sensor.max_range", -1.0), "sensor.max_range", "positive"),
    ("range-inf", _set("sensor.max_range", INF), "sensor.max_range", "finite"),
    ("unknown-sensor", _set("sensor.range", 3.0), "sensor.range", "unknown key"),
    ("controller-missing", _set("controller", ...), "controller", "missing table"),
    ("kind-unknown", _set("controller.kind", "pid"), "controller.kind", "unknown controller"),
    ("c1-missing", _set("controller.c1", ...), "controller.c1", "missing"),
    ("c2-string", _set("controller.c2", "one"), "controller.c2", "must be a number"),
    ("c1-negative", _set("controller.c1", -1.0), "controller.c1", ">= 0"),
    ("c3-zero", _set("controller.c3", 0.0), "controller.c3", "positive"),
    ("c3-nan", _set("controller.c3", NAN), "controller.c3", "finite"),
    ("goal-nan", _set("controller.goal_heading", NAN), "controller.goal_heading", "finite"),
    ("goal-string", _set("controller.goal_heading", "north"), "controller.goal_heading", "must be a number"),
    ("umax-zero", _set("controller.u_max", 0.0), "controller.u_max", "positive"),
    ("umax-inf", _set("controller.u_max", INF), "controller.u_max", "finite"),
    ("unknown-controller", _set("controller.c4", 1.0), "controller.c4", "unknown key"),
    ("domain-missing", _set("domain", ...), "domain", "missing table"),
    ("domain-x-missing", _set("domain.x", ...), "domain.x", "missing interval"),
    ("domain-x-empty", _set("domain.x", [1.0, 1.0]), "domain.x", "empty"),
    ("domain-y-inverted", _set("domain.y", [30.0, -12.0]), "domain.y", "inverted"),
    ("domain-psi-short", _set("domain.psi", [1.0]), "domain.psi", "interval"),
    ("domain-psi-long", _set("domain.psi", [-1.0, 0.0, 1.0]), "domain.psi", "interval"),
    ("domain-x-string", _set("domain.x", "wide"), "domain.x", "interval"),
    ("domain-x-strings", _set("domain.x", ["a", "b"]), "domain.x", "interval"),
    ("domain-x-nan", _set("domain.x", [-12.0, NAN]), "domain.x", "finite"),
    ("domain-y-inf", _set("domain.y", [-INF, 30.0]), "domain.y", "finite"),
    ("unknown-domain", _set("domain.z", [0.0, 1.0]), "domain.z", "unknown key"),
    ("initial-missing", _set("initial_set", ...), "initial_set", "missing table"),
    ("initial-psi-empty", _set("initial_set.psi", [0.1, 0.1]), "initial_set.psi", "empty"),
    ("initial-x-inverted", _set("initial_set.x", [1.0, -1.0]), "initial_set.x", "inverted"),
    ("initial-x-outside", _set("initial_set.x", [-13.0, 1.0]), "initial_set.x", "not inside the domain"),
    ("initial-y-outside", _set("initial_set.y", [-10.0, 31.0]), "initial_set.y", "not inside the domain"),
    ("initial-psi-outside", _set("initial_set.psi", [-0.1, 1.5]), "initial_set.psi", "not inside the domain"),
    ("obstacles-scalar", _set("obstacles", 3), "obstacles", "array"),
    ("obstacle-not-table", _set("obstacles", [1, 2]), "obstacles[0]", "must be a table"),
    ("vertices-missing", _set("obstacles[0].vertices", ...), "obstacles[0].vertices", "missing"),
    ("vertices-string", _set("obstacles[0].vertices", "square"), "obstacles[0].vertices", "pairs"),
    ("vertices-triples", _set("obstacles[0].vertices", [[0, 4, 0], [1, 4, 0], [0, 5, 0]]),
     "obstacles[0].vertices", "pairs"),
    ("vertices-strings", _set("obstacles[0].vertices", [["a", "b"], [1, 4], [0, 5]]),
     "obstacles[0].vertices", "pairs"),
    ("vertices-bool", _set("obstacles[0].vertices", [[True, 4], [1, 4], [0, 5]]), "obstacles[0].vertices", "pairs"),
    ("vertices-empty", _set("obstacles[0].vertices", []), "obstacles[0].vertices", "at least 3"),
    ("vertices-two", _set("obstacles[0].vertices", [[0.0, 4.0], [1.0, 4.0]]), "obstacles[0].vertices", "at least 3"),
    ("vertices-repeated", _set("obstacles[0].vertices", [[0.0, 4.0], [1.0, 4.0], [1.0, 4.0], [0.0, 5.0]]),
     "obstacles[0].vertices", "repeats"),
    ("vertices-collinear", _set("obstacles[0].vertices", [[0.0, 4.0], [1.0, 5.0], [2.0, 6.0]]),
     "obstacles[0].vertices", "collinear"),
    ("vertices-three-in-a-row", _set("obstacles[0].vertices", [[0.0, 4.0], [1.0, 4.0], [2.0, 4.0], [1.0, 6.0]]),
     "obstacles[0].vertices", "collinear"),
    ("vertices-clockwise", _set("obstacles[0].vertices", SQ[::-1]), "obstacles[0].vertices", "clockwise"),
    ("vertices-nonconvex", _set("obstacles[0].vertices", [[-1.0, 4.0], [1.0, 4.0], [0.0, 4.5], [1.0, 6.0],
                                                          [-1.0, 6.0]]), "obstacles[0].vertices", "not convex"),
    ("vertices-nan", _set("obstacles[0].vertices", [[-1.0, 4.0], [1.0, 4.0], [NAN, 6.0]]),
     "obstacles[0].vertices", "finite"),
    ("vertices-inf", _set("obstacles[0].vertices", [[-1.0, 4.0], [1.0, 4.0], [0.0, INF]]),
     "obstacles[0].vertices", "finite"),
    ("second-obstacle-clockwise", _set("obstacles[1].vertices", TRI[::-1]), "obstacles[1].vertices", "clockwise"),
    ("unknown-obstacle", _set("obstacles[1].colour", "green"), "obstacles[1].colour", "unknown key"),
    # Touching the initial set x [-1, 1], y [-10, -8]: sharing an edge, a corner, overlapping, containing.
    ("touch-edge", _set("obstacles[1].vertices", [[-3.0, -8.0], [3.0, -8.0], [0.0, -6.0]]),
     "obstacles[1].vertices", "touches the initial set"),
    ("touch-corner", _set("obstacles[0].vertices", [[1.0, -8.0], [3.0, -8.0], [3.0, -6.0]]),
     "obstacles[0].vertices", "touches the initial set"),
    ("touch-overlap", _set("obstacles[0].vertices", [[0.0, -9.0], [3.0, -9.0], [3.0, -6.0]]),
     "obstacles[0].vertices", "touches the initial set"),
    ("touch-contains", _set("obstacles[0].vertices", [[-5.0, -11.0], [5.0, -11.0], [5.0, -7.0], [-5.0, -7.0]]),
     "obstacles[0].vertices", "touches the initial set"),
]


@pytest.mark.parametrize("mutate,field,fragment", [c[1:] for c in BAD_CASES], ids=[c[0] for c in BAD_CASES])
def test_bad_file_names_file_and_field(tmp_path, make_scenario_dict, mutate, field, fragment):
    d = make_scenario_dict([SQ, TRI], controller={"kind": "reactive", "c1": 1.0, "c2": 1.0, "c3": 12.0,
                                                  "goal_heading": 0.0, "u_max": 3.0})
    mutate(d)
    with pytest.raises(ScenarioError) as info:
        write_and_load(tmp_path, d, "bad.toml")
    err = info.value
    msg = str(err)
    assert msg.startswith(f"bad.toml: {field}: "), msg
    assert fragment in msg, msg
    assert (err.path, err.field) == ("bad.toml", field)
    assert isinstance(err, ValueError)
    # The same dictionary, in memory, fails the same way.
    with pytest.raises(ScenarioError) as info2:
        scenario_from_dict(d, source="mem.toml")
    assert str(info2.value) == msg.replace("bad.toml", "mem.toml", 1)


def test_the_unmutated_base_is_valid(tmp_path, make_scenario_dict):
    d = make_scenario_dict([SQ, TRI], controller={"kind": "reactive", "c1": 1.0, "c2": 1.0, "c3": 12.0,
                                                  "goal_heading": 0.0, "u_max": 3.0})
    s = write_and_load(tmp_path, d)
    assert s.controller.u_max == 3.0 and len(s.obstacles) == 2


@pytest.mark.parametrize(
    "replace,new,field,fragment",
    [
        ("speed = 10.0", "speed = nan", "aircraft.speed", "finite"),
        ("speed = 10.0", "speed = -inf", "aircraft.speed", "finite"),
        ("max_range = 25.0", "max_range = +inf", "sensor.max_range", "finite"),
        ("c3 = 12.0", "c3 = -nan", "controller.c3", "finite"),
        ("x = [-12.0, 12.0]", "x = [-inf, 12.0]", "domain.x", "finite"),
        ("[3.0, 3.0], [5.0, 3.0]", "[3.0, 3.0], [nan, 3.0]", "obstacles[0].vertices", "finite"),
    ],
)
def test_toml_nan_and_inf_literals(tmp_path, replace, new, field, fragment):
    text = resources.files("uavcert").joinpath("scenarios", "forest3.toml").read_text()
    assert replace in text
    p = tmp_path / "lit.toml"
    p.write_text(text.replace(replace, new, 1))
    with pytest.raises(ScenarioError, match=rf"^lit\.toml: {re.escape(field)}: .*{fragment}"):
        load_scenario(p)


def test_near_but_clear_of_initial_set_is_accepted(make_scenario):
    s = make_scenario([[[-3.0, -8.0 + 1e-6], [3.0, -8.0 + 1e-6], [0.0, -6.0]]])
    assert len(s.obstacles) == 1
    # The initial set may touch the domain boundary.
    s2 = make_scenario(initial_set={"x": [-12.0, 12.0], "y": [-12.0, -8.0], "psi": [-1.3, 1.3]})
    assert s2.initial_set.x == s2.domain.x


def test_integer_values_are_accepted_as_floats(make_scenario):
    s = make_scenario(aircraft={"speed": 7}, sensor={"rays": 3.0, "fov_deg": 90, "max_range": 10})
    assert s.aircraft.speed == 7.0 and isinstance(s.aircraft.speed, float)
    assert s.sensor.rays == 3 and isinstance(s.sensor.rays, int)


def test_defaults_for_optional_sensor_fields(make_scenario):
    s = make_scenario(sensor={})
    assert (s.sensor.rays, s.sensor.fov_deg, s.sensor.max_range) == (101, 100.0, 25.0)


def test_not_toml_names_the_file(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text('format = "uavcert.scenario/1"\nname = \n')
    with pytest.raises(ScenarioError, match=r"^broken\.toml: not valid TOML"):
        load_scenario(p)


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(ScenarioError, match="no such file"):
        load_scenario(tmp_path / "nope.toml")
    with pytest.raises(ScenarioError, match="directory"):
        load_scenario(tmp_path)


# ------------------------------------------------------------------ round trip


def _roundtrip(tmp_path, s: Scenario) -> Scenario:
    p = tmp_path / "rt.toml"
    p.write_text(dump_scenario_toml(s), encoding="utf-8")
    return load_scenario(p)


@pytest.mark.parametrize("name", ["forest3", "forest3-straddled", "corridor"])
def test_round_trip_builtins(tmp_path, name):
    s = load_scenario(name)
    back = _roundtrip(tmp_path, s)
    assert back == s
    assert tomllib.loads(dump_scenario_toml(s)) == s.to_dict()


def test_round_trip_awkward_values(tmp_path, make_scenario):
    s = make_scenario(
        [[[0.1, 4.0], [1.0 / 3.0, 4.0], [0.2, 2.0**0.5 + 4.0]]],
        name='odd "name" \\ with quotes',
        controller={"kind": "reactive", "c1": 0.1, "c2": 1e-300, "c3": 12.000000000000002,
                    "goal_heading": -0.7, "u_max": 2.5},
        sensor={"rays": 1, "fov_deg": 359.99999, "max_range": 1e5},
    )
    back = _roundtrip(tmp_path, s)
    assert back == s
    assert back.controller.c3 == 12.000000000000002 and back.obstacles[0].vertices[1][0] == 1.0 / 3.0
    assert back.name == 'odd "name" \\ with quotes'


@pytest.mark.parametrize("name", ["two\nlines", "tab\there", "bell\x07 del\x7f", "\\u0041 literal", "é 🚁"])
def test_round_trip_names_with_control_and_unicode_characters(tmp_path, make_scenario, name):
    s = make_scenario(name=name)
    assert _roundtrip(tmp_path, s).name == name


def test_round_trip_random_forest(tmp_path):
    f = random_forest(6, seed=3)
    assert _roundtrip(tmp_path, f) == f


def test_equality_ignores_source_and_sees_changes(make_scenario):
    a = scenario_from_dict(make_scenario().to_dict(), source="a.toml")
    b = scenario_from_dict(make_scenario().to_dict(), source="b.toml")
    assert a == b
    assert a.replace(name="other") != a
    assert a.replace(name="other").name == "other"


def test_replace_validates(make_scenario):
    s = make_scenario()
    with pytest.raises(ScenarioError, match="sensor.rays"):
        s.replace(sensor={"rays": 0})


def test_box_helpers(make_scenario):
    s = make_scenario()
    b = s.domain
    np.testing.assert_array_equal(b.lower, [-12.0, -12.0, -1.3])
    np.testing.assert_array_equal(b.center, [0.0, 9.0, 0.0])
    np.testing.assert_allclose(b.half_width, [12.0, 21.0, 1.3])
    assert b.volume == pytest.approx(24 * 42 * 2.6)
    pts = b.sample(np.random.default_rng(0), 500)
    assert b.contains(pts).all()
    assert not b.contains(np.array([[0.0, 0.0, 1.31], [12.01, 0.0, 0.0]])).any()


def test_sensor_ray_angles(make_scenario):
    s = make_scenario(sensor={"rays": 5, "fov_deg": 120.0, "max_range": 10.0})
    np.testing.assert_allclose(np.degrees(s.sensor.ray_angles), [-60, -30, 0, 30, 60], atol=1e-12)
    s1 = make_scenario(sensor={"rays": 1, "fov_deg": 120.0, "max_range": 10.0})
    assert s1.sensor.ray_angles.tolist() == [0.0]


# ------------------------------------------------------------------ random forests


def test_random_forest_reproducible_and_seed_dependent():
    a = random_forest(5, seed=11)
    assert random_forest(5, seed=11) == a
    assert random_forest(5, seed=12) != a
    assert a.name == "random-k5-s11"
    assert random_forest(0, seed=1).obstacles == ()
    with pytest.raises(ValueError):
        random_forest(-1, seed=0)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_random_forest_is_valid(seed):
    f = random_forest(8, seed=seed)
    base = load_scenario("forest3")
    assert (f.aircraft, f.sensor, f.controller, f.domain, f.initial_set) == (
        base.aircraft, base.sensor, base.controller, base.domain, base.initial_set)
    assert len(f.obstacles) == 8
    polys = [Polygon(o.vertices) for o in f.obstacles]
    ini = box(f.initial_set.x[0], f.initial_set.y[0], f.initial_set.x[1], f.initial_set.y[1])
    for o, p in zip(f.obstacles, polys):
        assert 3 <= len(o.vertices) <= 8
        assert polygon_problem(o.vertices) is None
        assert p.is_valid and p.exterior.is_ccw
        assert p.distance(ini) >= 1.0 - 1e-3  # the default gap, up to vertex rounding
        cx, cy = p.centroid.x, p.centroid.y
        assert f.domain.x[0] <= cx <= f.domain.x[1] and f.domain.y[0] <= cy <= f.domain.y[1]
    for p, q in itertools.combinations(polys, 2):
        assert not p.intersects(q)
        assert p.distance(q) >= 1.0 - 1e-3


def test_random_forest_vertex_counts_vary():
    counts = {len(o.vertices) for seed in range(6) for o in random_forest(8, seed=seed).obstacles}
    assert len(counts) >= 4 and counts <= set(range(3, 9))


def test_random_forest_custom_base_and_gap(make_scenario):
    base = make_scenario(domain={"x": [-30.0, 30.0], "y": [-12.0, 60.0], "psi": [-1.3, 1.3]})
    f = random_forest(10, seed=5, base=base, radius=(0.5, 1.0), gap=3.0)
    assert f.domain == base.domain
    polys = [Polygon(o.vertices) for o in f.obstacles]
    for p, q in itertools.combinations(polys, 2):
        assert p.distance(q) >= 3.0 - 1e-3
    for p in polys:
        # circumradius within the requested range (vertices lie on the circle, up to rounding)
        c = np.mean(np.asarray(p.exterior.coords[:-1]), axis=0)
        assert np.max(np.linalg.norm(np.asarray(p.exterior.coords) - c, axis=1)) <= 2.0 + 1e-3


def test_format_constant():
    assert FORMAT == "uavcert.scenario/1"


def test_dict_copy_is_not_mutated(make_scenario_dict):
    d = make_scenario_dict([SQ])
    before = copy.deepcopy(d)
    scenario_from_dict(d)
    assert d == before


# ------------------------------------------------------------------ limits (docs/format-additions.md, "Limits")

def _forest3_with(table: str | None, key: str, value: Any) -> dict[str, Any]:
    d = load_scenario("forest3").to_dict()
    if table is None:
        d[key] = value
    else:
        d[table][key] = value
    return d


@pytest.mark.parametrize("table,key,at_limit,beyond,fragment", [
    ("aircraft", "speed", 1e4, 1e4 * (1 + 1e-12), "exceeds the limit 10000"),
    ("sensor", "rays", 10_000, 10_001, "exceeds the limit 10000"),
    ("sensor", "max_range", 1e6, 2e6, "exceeds the limit 1e+06"),
    ("controller", "c1", 1e6, -2e6, "exceeds the limit 1e+06"),
    ("controller", "u_max", 1e6, 1e7, "exceeds the limit 1e+06"),
    ("controller", "goal_heading", -1e3, 1001.0, "exceeds the limit 1000"),
    ("domain", "x", [-1e6, 1e6], [-1e6, 1.5e6], "within +-1000000"),
    ("domain", "psi", [-1e3, 1e3], [-1e4, 1.0], "within +-1000"),
    ("domain", "y", [-12.0, 30.0], [0.0, 1e-7], "narrower than 1e-06"),
    (None, "name", "n" * 200, "n" * 201, "201 characters long"),
])
def test_limits_at_and_beyond(table, key, at_limit, beyond, fragment):
    scenario_from_dict(_forest3_with(table, key, at_limit))  # the limit itself is allowed
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict(_forest3_with(table, key, beyond), source="f.toml")
    field = key if table is None else f"{table}.{key}"
    assert exc.value.field == field and fragment in exc.value.reason, str(exc.value)


def test_position_uncertainty_and_vertex_limits():
    d = load_scenario("forest3").to_dict()
    d["obstacles"][0]["position_uncertainty"] = 2e6
    with pytest.raises(ScenarioError, match=r"obstacles\[0\]\.position_uncertainty: exceeds the limit"):
        scenario_from_dict(d)
    d = load_scenario("forest3").to_dict()
    ring = [[100 + math.cos(2 * math.pi * k / 1001), 100 + math.sin(2 * math.pi * k / 1001)] for k in range(1001)]
    d["obstacles"][1]["vertices"] = ring
    with pytest.raises(ScenarioError, match=r"obstacles\[1\]\.vertices: too many vertices: 1001"):
        scenario_from_dict(d)
    d["obstacles"] = [{"vertices": [[x + 3 * k, y] for x, y in ring[:-1:2]]} for k in range(201)]
    with pytest.raises(ScenarioError, match=r"obstacles\[200\]\.vertices: too many vertices in all \(100500"):
        scenario_from_dict(d)


def test_files_that_are_not_small_regular_files(tmp_path):
    with pytest.raises(ScenarioError, match="is not a regular file"):
        load_scenario("/dev/null")
    big = tmp_path / "big.toml"
    big.write_bytes(b"#" * (16 * 2**20 + 1))
    with pytest.raises(ScenarioError, match="big.toml: file is larger than the limit of 16 MiB"):
        load_scenario(big)
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 3000 + "]" * 3000)
    with pytest.raises(ScenarioError, match="deep.toml: not valid TOML"):
        load_scenario(deep)
