"""Hostile input (issue 18): generated malformed scenarios, and one test per reported failure.

The property tests generate broken scenario dictionaries and TOML text and check the
contract: a :class:`~uavcert.scenario.Scenario` or a one-line
:class:`~uavcert.errors.ScenarioError`, never any other exception. The tests after them
reproduce each failure of the issue, which now ends in exit code 2 and one line.
"""

from __future__ import annotations

import copy
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from uavcert.cli import main
from uavcert.errors import ScenarioError
from uavcert.geometry import ConvexPolygon, polygon_problem
from uavcert.scenario import (
    LIMITS,
    Scenario,
    dump_scenario_toml,
    load_scenario,
    output_folder_name,
    scenario_from_dict,
)

BASE = load_scenario("forest3").to_dict()
SETTINGS = settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

# Anything a TOML file (or a careless caller) can put in a field.
ATOMS = st.one_of(
    st.booleans(),
    st.integers(min_value=-(10**400), max_value=10**400),
    st.integers(min_value=-5, max_value=20_000),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 5e-324, 1e308, -1e308, 1e6, 1e6 + 1, 1e4 + 1, 10_001, 1e8]),
    st.text(max_size=8),
)
KEYS = st.text(max_size=5) | st.integers() | st.sampled_from(["a\nb", "k" * 500])
VALUES = st.recursive(
    ATOMS, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(KEYS, inner, max_size=3), max_leaves=8)
COORD = st.one_of(
    st.sampled_from([0.0, 1.0, 2.0, -1.0, 1e-13, 1e6, 1e7, -1e308, 10**400]),
    st.floats(min_value=-50, max_value=50),
    st.floats(allow_nan=True, allow_infinity=True),
)
POLYGONS = st.lists(st.lists(COORD, min_size=2, max_size=2), max_size=9)


def _paths(d: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every key path of a nested dict/list (the places a mutation can hit)."""
    out = [prefix] if prefix else []
    if isinstance(d, dict):
        for k, v in d.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            out += _paths(v, (*prefix, i))
    return out


PATHS = _paths(BASE)


def _apply(d: dict[str, Any], path: tuple[Any, ...], op: str, value: Any) -> dict[str, Any]:
    d = copy.deepcopy(d)
    parent: Any = d
    for k in path[:-1]:
        parent = parent[k]
    last = path[-1]
    if op == "set":
        parent[last] = value
    elif op == "delete":
        del parent[last]
    elif op == "extra" and isinstance(parent, dict):
        parent[f"zz_{last}"] = value
    return d


def _contract(d: Any) -> Scenario | ScenarioError:
    """What the contract allows: a Scenario or a one-line ScenarioError (anything else propagates)."""
    try:
        return scenario_from_dict(d, source="h.toml")
    except ScenarioError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("h.toml: ")
        assert len(str(exc)) < 400
        return exc


@SETTINGS
@given(mutations=st.lists(st.tuples(st.sampled_from(PATHS), st.sampled_from(["set", "delete", "extra"]), VALUES),
                          min_size=1, max_size=3))
def test_mutated_dict_gives_a_scenario_or_a_scenario_error(mutations):
    """Property: any field set to any value, deleted or joined by an extra key gives a Scenario or a ScenarioError."""
    d = BASE
    for path, op, value in mutations:
        try:
            d = _apply(d, path, op, value)
        except (KeyError, IndexError, TypeError):  # an earlier mutation removed the place
            continue
    _contract(d)


@SETTINGS
@given(polys=st.lists(POLYGONS, max_size=3), extra=st.dictionaries(st.sampled_from(
    ["vertices", "position_uncertainty", "colour"]), VALUES, max_size=2))
def test_degenerate_obstacles_give_a_scenario_or_a_scenario_error(polys, extra):
    """Property: obstacles with degenerate, huge, NaN or repeated vertices give a Scenario or a ScenarioError."""
    d = copy.deepcopy(BASE)
    d["obstacles"] = [{"vertices": p} for p in polys] + ([extra] if extra else [])
    result = _contract(d)
    if isinstance(result, Scenario):  # every accepted obstacle is a valid polygon within the limits
        for o in result.obstacles:
            assert max(abs(c) for v in o.vertices for c in v) <= LIMITS["coordinate"]


@SETTINGS
@given(vertices=st.one_of(POLYGONS, VALUES))
def test_polygon_problem_never_raises(vertices):
    """Property: polygon_problem answers None or a reason for any input, and None means a usable polygon."""
    problem = polygon_problem(vertices, coordinate_limit=LIMITS["coordinate"], max_vertices=1000)
    assert problem is None or isinstance(problem, str)
    if problem is None:
        assert ConvexPolygon.from_vertices(vertices).area > 0


@SETTINGS
@given(n=st.integers(3, 1000), radius=st.floats(1e-3, 1e5), cx=st.floats(-5e5, 5e5))
def test_regular_polygons_up_to_the_vertex_limit_are_accepted(n, radius, cx):
    """Property: a regular polygon with up to 1,000 vertices is valid, wherever it is and whatever its size."""
    v = [[cx + radius * math.cos(2 * math.pi * k / n), radius * math.sin(2 * math.pi * k / n)] for k in range(n)]
    assert polygon_problem(v, coordinate_limit=LIMITS["coordinate"], max_vertices=1000) is None


@SETTINGS
@given(line=st.integers(0, 60), junk=st.text(max_size=30))
def test_corrupted_toml_text_gives_a_scenario_or_a_scenario_error(line, junk):
    """Property: a scenario file with one line replaced by junk loads, or fails with a one-line ScenarioError."""
    lines = dump_scenario_toml(load_scenario("forest3")).splitlines()
    lines[line % len(lines)] = junk
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "h.toml"
        p.write_text("\n".join(lines), encoding="utf-8")
        try:
            load_scenario(p)
        except ScenarioError as exc:
            assert "\n" not in str(exc) and str(exc).startswith("h.toml: ")


# ------------------------------------------------------------------ via the command line

def _bad_files() -> dict[str, str]:
    text = dump_scenario_toml(load_scenario("forest3"))
    return {
        "nan-speed": text.replace("speed = 10.0", "speed = nan"),
        "huge-int-speed": text.replace("speed = 10.0", "speed = 1" + "0" * 400),
        "wide-domain": text.replace("x = [-12.0, 12.0]", "x = [-1e308, 1e308]", 1),
        "million-rays": text.replace("rays = 101", "rays = 1e8"),
        "huge-vertex": text.replace("[[3.0, 3.0], [5.0, 3.0]", "[[3.0, 3.0], [5e300, 3.0]"),
        "no-aircraft": text.replace("[aircraft]\nspeed = 10.0", ""),
        "deep": text + "\nextra = " + "[" * 5000 + "]" * 5000,
        "binary": "\xff\x00garbage",
    }


@pytest.mark.parametrize("name", list(_bad_files()))
def test_cli_bad_files_exit_2_with_one_line(tmp_path, capsys, name):
    """Property: each broken file gives exit 2 and one line naming the file, no traceback, no internal error."""
    p = tmp_path / f"{name}.toml"
    p.write_text(_bad_files()[name], encoding="utf-8")
    assert main(["simulate", str(p), "--n", "1", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {name}.toml: ")
    assert "Traceback" not in err[0] and "internal error" not in err[0]


def test_cli_subprocess_bad_file_and_bad_out_are_one_line(tmp_path):
    """Property: through the real entry point, a bad file and an --out that is a file each give one line and exit 2."""
    p = tmp_path / "wide.toml"
    p.write_text(_bad_files()["wide-domain"], encoding="utf-8")
    (tmp_path / "afile").write_text("x")
    import os

    import uavcert

    # The uavcert under test, not whichever one the interpreter would find on its own.
    env = {**os.environ, "PYTHONPATH": str(Path(uavcert.__file__).parent.parent)}
    for argv in (["simulate", str(p)], ["simulate", "corridor", "--n", "5", "--out", str(tmp_path / "afile")]):
        res = subprocess.run([sys.executable, "-m", "uavcert.cli", *argv], capture_output=True, text=True,
                             timeout=120, cwd=tmp_path, env=env)
        assert res.returncode == 2, res.stderr
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in res.stderr and "internal error" not in res.stderr


# ------------------------------------------------------------------ the failures of issue 18, one by one

def _fake_verify(monkeypatch):
    """Replace the pipeline's verify so that a test sees whether (and with what) the run started."""
    import uavcert.pipeline

    calls = []

    def fake(scenario, *args, **kwargs):
        calls.append(scenario)
        from uavcert.errors import SolverError

        raise SolverError("stopped by the test")

    monkeypatch.setattr(uavcert.pipeline, "verify", fake)
    return calls


@pytest.mark.parametrize("name,folder", [("/tmp/uavcert-escape-abs", "tmpuavcert-escape-abs"),
                                         ("../../escaped", "escaped"), (".hidden/..", "hidden..")])
def test_scenario_name_cannot_move_the_default_output_folder(tmp_path, monkeypatch, capsys, name, folder):
    """The name makes out/<sanitised name> in the working directory, never a path outside it."""
    monkeypatch.chdir(tmp_path)
    calls = _fake_verify(monkeypatch)
    p = tmp_path / "evil.toml"
    p.write_text(dump_scenario_toml(load_scenario("corridor").replace(name=name)), encoding="utf-8")
    assert main(["verify", str(p), "--no-figures"]) == 1 and len(calls) == 1
    assert [x.name for x in (tmp_path / "out").iterdir()] == [folder]
    assert not Path("/tmp/uavcert-escape-abs").exists() and not (tmp_path.parent.parent / "escaped").exists()


def test_a_name_with_nothing_usable_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    calls = _fake_verify(monkeypatch)
    p = tmp_path / "dots.toml"
    p.write_text(dump_scenario_toml(load_scenario("corridor").replace(name="../..")), encoding="utf-8")
    assert main(["verify", str(p)]) == 2 and not calls
    assert "dots.toml: name: '../..' has no characters usable in a folder name" in capsys.readouterr().err
    with pytest.raises(ScenarioError):
        output_folder_name(load_scenario("corridor").replace(name="///"))


def test_verify_out_onto_a_file_is_refused_before_the_run(tmp_path, monkeypatch, capsys):
    calls = _fake_verify(monkeypatch)
    f = tmp_path / "afile"
    f.write_text("keep me")
    for out in (f, f / "sub"):
        assert main(["verify", "corridor", "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"uavcert verify: error: --out {out}: ")
    assert not calls and f.read_text() == "keep me"
    (tmp_path / "d" / "certificate.json").mkdir(parents=True)
    assert main(["verify", "corridor", "--out", str(tmp_path / "d")]) == 2 and not calls
    assert "certificate.json in it is a folder" in capsys.readouterr().err


def test_simulate_out_onto_a_file_is_refused_before_the_run(tmp_path, monkeypatch, capsys):
    import uavcert.cli

    def boom(*a, **k):
        raise AssertionError("the simulation started")

    monkeypatch.setattr(uavcert.cli, "estimate_safe_fraction", boom)
    f = tmp_path / "afile"
    f.write_text("x")
    assert main(["simulate", "corridor", "--out", str(f), "--no-progress"]) == 2
    assert capsys.readouterr().err.strip() == f"uavcert simulate: error: --out {f}: exists and is not a folder"


def test_scenario_random_out_unwritable_is_exit_2(tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("x")
    for out, fragment in ((f / "x.toml", "is not a folder"), (tmp_path, "is a folder, not a file")):
        assert main(["scenario", "random", "--obstacles", "2", "--seed", "1", "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and fragment in err[0] and err[0].startswith("uavcert scenario random: error: --out")


def _load(d: dict[str, Any]) -> ScenarioError:
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict(d, source="f.toml")
    return exc.value


@pytest.mark.parametrize("field,value,where,fragment", [
    ("domain", {"x": [-1e308, 1e308], "y": [-12.0, 30.0], "psi": [-1.3, 1.3]}, "domain.x", "within +-1000000"),
    ("aircraft", {"speed": 10**400}, "aircraft.speed", "exceeds the limit 10000"),
    ("aircraft", {"speed": 10**30}, "aircraft.speed", "exceeds the limit 10000"),
    ("sensor", {"rays": 10**30}, "sensor.rays", "exceeds the limit 10000"),
    ("sensor", {"rays": 1e8}, "sensor.rays", "exceeds the limit 10000"),
    ("sensor", {"max_range": 1e7}, "sensor.max_range", "exceeds the limit"),
    ("obstacles", [{"vertices": [[2.0, 4.0], [4.0, 4.0], [4.0, 6.0]]}] * 1001, "obstacles", "too many obstacles"),
])
def test_nonsense_numbers_are_one_line_errors(field, value, where, fragment):
    """Numbers that parse but exceed the limits name the field (they were internal errors, exit 1)."""
    d = copy.deepcopy(BASE)
    d[field] = value if field in ("domain", "obstacles") else {**d[field], **value}
    err = _load(d)
    assert err.field == where and fragment in err.reason, str(err)


def test_many_vertices_are_refused_at_once_and_the_limit_is_accepted():
    """5,000 vertices took 76 s and were called collinear; now refused in well under a second, and 1,000 pass."""
    d = copy.deepcopy(BASE)
    for n, ok in ((5000, False), (1000, True)):
        ring = [(math.cos(2 * math.pi * k / n), math.sin(2 * math.pi * k / n)) for k in range(n)]
        d["obstacles"] = [{"vertices": [[100 + 20 * c, 100 + 20 * s] for c, s in ring]}]
        t = time.perf_counter()
        if ok:
            assert len(scenario_from_dict(d).obstacles[0].vertices) == 1000
        else:
            assert "too many vertices: 5000" in _load(d).reason
        assert time.perf_counter() - t < 1.0
    # Without the limit, the check itself scales: 100,000 vertices in well under a second, and valid.
    big = [[math.cos(2 * math.pi * k / 100_000), math.sin(2 * math.pi * k / 100_000)] for k in range(100_000)]
    t = time.perf_counter()
    assert polygon_problem(big) is None and time.perf_counter() - t < 1.0


def test_a_huge_vertex_says_coordinate_limit_not_repeats():
    d = copy.deepcopy(BASE)
    for huge in (4e300, 10**400, 2e6):
        d["obstacles"] = [{"vertices": [[2.0, 4.0], [4.0, 4.0], [4.0, 6.0], [huge, 6.0]]}]
        err = _load(d)
        assert err.field == "obstacles[0].vertices" and "exceeds the coordinate limit" in err.reason, str(err)


def test_a_folder_never_shadows_a_builtin_and_a_file_wins(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "corridor").mkdir()
    s = load_scenario("corridor")  # the folder is no scenario: the built-in
    assert s.source == "corridor.toml" and s.name == "corridor" and len(s.obstacles) == 2
    mine = load_scenario("forest3").replace(name="mine")
    (tmp_path / "forest3").write_text(dump_scenario_toml(mine), encoding="utf-8")
    assert load_scenario("forest3").name == "mine"  # an existing file wins
    (tmp_path / "corridor.toml").write_text(dump_scenario_toml(mine), encoding="utf-8")
    assert load_scenario("./corridor.toml").name == "mine" and load_scenario("corridor").name == "corridor"


def test_an_unusable_solver_is_refused_at_argument_time(monkeypatch, capsys):
    import uavcert._sos

    calls = _fake_verify(monkeypatch)
    if "mosek" not in uavcert._sos.available_solvers():
        with pytest.raises(SystemExit) as exc:
            main(["verify", "corridor", "--solver", "mosek"])
        assert exc.value.code == 2 and not calls
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "solver 'mosek' is not available here" in err[0]
    # Whatever is installed here: a solver reported unusable is refused before any work.
    monkeypatch.setattr(uavcert._sos, "available_solvers", lambda: ("clarabel",))
    with pytest.raises(SystemExit) as exc:
        main(["verify", "corridor", "--solver", "scs"])
    assert exc.value.code == 2 and not calls
    assert "solver 'scs' is not available here" in capsys.readouterr().err
