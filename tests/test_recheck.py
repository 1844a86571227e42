"""The tamper suite of ``uavcert check``: the checker re-derives what a certificate assumes, never trusts it.

Each test takes a genuine certificate (the session fixtures ``corridor_trusted`` and
``corridor_paper``; nothing is verified again), edits its JSON in one way an attacker
would, and asserts that :func:`uavcert.recheck.check_certificate` fails it (or raises
:class:`~uavcert.errors.CertificateError`), with the values it reports compared against
ones computed here independently.
"""

from __future__ import annotations

import collections
import copy
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from uavcert.errors import CertificateError
from uavcert.recheck import check_certificate
from uavcert.rederive import BAND_ALPHA, binomial_threshold
from uavcert.samples import trig_interpolant

SAMPLES = 2000  # re-check sample size: enough for the fraction test, about 1 s per trusted file
SEED = 20261217  # the band test's fresh seed (fixed here so that the suite is deterministic)


def _load(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text(encoding="utf-8"))


def _write(tmp_path: Path, data: dict[str, Any], name: str = "tampered.json") -> Path:
    out = tmp_path / name
    out.write_text(json.dumps(data), encoding="utf-8")
    return out


def _check(path: Path, samples: int = SAMPLES):
    return check_certificate(path, samples=samples, band_seed=SEED)


def _l1(poly: dict[str, Any]) -> float:
    return float(np.sum(np.abs(poly["coefficients"])))


def test_untouched_files_pass(corridor_trusted, corridor_paper):
    for v, path in (corridor_trusted, corridor_paper):
        assert v.verified
        res = _check(path)
        assert res.ok, res.reasons
        assert res.stated_status == "verified"
    trusted = _check(corridor_trusted[1])
    assert any(line.startswith("x': re-derived") for line in trusted.derived)
    assert any(line.startswith("psi' band") for line in trusted.derived)
    assert trusted.band_seed == SEED
    assert any("paper method" in line for line in _check(corridor_paper[1]).derived)


def test_changed_speed_breaks_the_kinematics(corridor_trusted, tmp_path):
    """Speed 10 -> 12: p[0], p[1] are no longer -v sin, v cos times q; every SOS identity still holds."""
    _, path = corridor_trusted
    data = _load(path)
    assert data["scenario"]["aircraft"]["speed"] == 10.0
    data["scenario"]["aircraft"]["speed"] = 12.0
    res = _check(_write(tmp_path, data))
    assert not res.ok
    assert all(e.ok for e in res.exact.values()) and res.exact_q is not None and res.exact_q.ok
    kin = [r for r in res.reasons if "exact kinematics" in r]
    assert len(kin) == 2 and len(res.reasons) == 2, res.reasons
    # p[j] scales with v, so the 12 m/s kinematics differ from the stored ones by 0.2 |p[j]|_1.
    for j, reason in enumerate(kin):
        stated = float(reason.split("l1 mismatch ")[1].split(",")[0])
        assert stated == pytest.approx(0.2 * _l1(data["model"]["p"][j]), rel=2e-3)


def test_interpolant_matches_an_independent_bound():
    """The re-derived interpolation bound really bounds |sin - P| (dense check) and is tight to about 1e-4."""
    p, bound = trig_interpolant("sin", 0.0, 1.3, 3)
    z = np.linspace(-1, 1, 1_000_003)
    pts = np.zeros((z.size, 3))
    pts[:, 2] = z
    err = np.max(np.abs(np.sin(1.3 * z) - p.evaluate(pts)))
    assert err <= bound <= err + 1e-4


def test_lowered_kinematics_band_fails(corridor_trusted, tmp_path):
    _, path = corridor_trusted
    data = _load(path)
    data["model"]["disturbance"][1] *= 0.5
    res = _check(_write(tmp_path, data))
    assert not res.ok
    assert any(r.startswith("model.disturbance[1]") and "below the re-derived bound" for r in res.reasons)


def test_changed_gain_refutes_the_band(corridor_trusted, tmp_path):
    """Gain c1 1 -> 3: most states leave the psi' band; only the statistical band test can see it."""
    from uavcert.samples import sample_field
    from uavcert.scenario import scenario_from_dict

    v, path = corridor_trusted
    data = _load(path)
    data["scenario"]["controller"]["c1"] = 3.0
    res = _check(_write(tmp_path, data))
    assert not res.ok
    assert len(res.reasons) == 1 and res.reasons[0].startswith("psi' band refuted"), res.reasons
    assert all(e.ok for e in res.exact.values())
    # Independently: the share of true-field samples (the fit's own sampler) outside the band.
    changed = scenario_from_dict(data["scenario"])
    states, ds = sample_field(changed, 2000, seed=99, clearance=v.options.collar)
    band = v.model.disturbance[2] * v.model.normalization.half_width[2]
    share = float(np.mean(np.abs(v.model.field(states)[:, 2] - ds[:, 2]) > band))
    stated = float(res.reasons[0].split("(")[1].split("%")[0]) / 100
    assert share > 0.5
    assert stated == pytest.approx(share, abs=0.05)


def test_a_weakened_band_claim_fails(corridor_trusted, tmp_path):
    """The claim's sample size is read from model.how: one edited to claim next to nothing is refused."""
    _, path = corridor_trusted
    data = _load(path)
    how = data["model"]["how"]
    assert "over 6000 held-out" in how["psi_rate_band_how"]
    how["psi_rate_band_how"] = how["psi_rate_band_how"].replace("over 6000 held-out", "over 10 held-out")
    res = _check(_write(tmp_path, data))
    assert not res.ok
    (reason,) = res.reasons
    assert f"fraction {1 - math.log(20) / 10:.4f} of the domain" in reason


def test_binomial_threshold_against_scipy():
    from scipy.stats import binom

    for m, eps in ((4000, math.log(20) / 6000), (4000, math.log(20) / 20000), (2000, 0.01)):
        k = binomial_threshold(m, eps, BAND_ALPHA)
        assert binom.sf(k, m, eps) <= BAND_ALPHA < binom.sf(k - 1, m, eps)


def test_edited_certified_fraction_fails(corridor_trusted, tmp_path):
    v, path = corridor_trusted
    data = _load(path)
    assert abs(v.certified_fraction - 0.99) > 0.3
    data["checks"]["certified_fraction"] = 0.99
    res = _check(_write(tmp_path, data))
    assert not res.ok
    (reason,) = res.reasons
    estimate = float(reason.split("re-estimated ")[1].split(" ")[0])
    assert estimate == pytest.approx(v.certified_fraction, abs=0.04)  # verify's own Monte Carlo estimate


def test_recorded_collisions_fail_a_trusted_file(corridor_trusted, tmp_path):
    _, path = corridor_trusted
    data = _load(path)
    assert data["checks"]["true_loop"]["collisions"] == 0
    data["checks"]["true_loop"]["collisions"] = 37
    res = _check(_write(tmp_path, data))
    assert not res.ok
    assert res.reasons == ("checks.true_loop records 37 colliding true-loop runs from the certified set: "
                           "the band assumption is refuted",)
    data["checks"]["true_loop"]["collisions"] = 0
    assert data["checks"]["initial_set"]["collision"] is None
    data["checks"]["initial_set"]["collision"] = {"start": [0.0, -8.0, 0.0], "obstacle": 0, "time": 1.0}
    res = _check(_write(tmp_path, data))
    assert not res.ok
    assert len(res.reasons) == 1 and "colliding start of the initial set" in res.reasons[0]


def test_status_is_checked(corridor_paper, tmp_path):
    _, path = corridor_paper
    data = _load(path)
    data["status"] = "VERIFIED!"
    with pytest.raises(CertificateError, match=r"status: must be one of verified, failed"):
        _check(_write(tmp_path, data))
    data["status"] = "failed"
    res = _check(_write(tmp_path, data))
    assert not res.ok and res.stated_status == "failed"
    assert any("status is 'failed'" in r for r in res.reasons)
    assert all(e.ok for e in res.exact.values())  # the proofs themselves still hold


def test_no_obstacles_is_nothing_to_certify(corridor_paper, tmp_path):
    _, path = corridor_paper
    data = _load(path)
    data["scenario"]["obstacles"] = []
    data["barriers"] = []
    data["proof"]["barriers"] = []
    res = _check(_write(tmp_path, data))
    assert not res.ok
    assert "the scenario has no obstacles: nothing to certify" in res.reasons


@pytest.mark.parametrize(("raw_edit", "field"), [
    (lambda s: s.replace('"coefficients": [', '"coefficients": [1e300, ', 1), "barriers[0].coefficients[0]"),
    (lambda s: s.replace('"coefficients": [', '"coefficients": [1e400, ', 1), "barriers[0].coefficients[0]"),
    (lambda s: s.replace('"coefficients": [', '"coefficients": [NaN, ', 1), "barriers[0].coefficients[0]"),
    (lambda s: s.replace('"coefficients": [', '"coefficients": [' + "9" * 400 + ", ", 1),
     "barriers[0].coefficients[0]"),
    (lambda s: s.replace('"coefficients": [', '"coefficients": ["inf", ', 1), "barriers[0].coefficients"),
    (lambda s: s[:-1] + ', "deep": ' + "[" * 50 + "]" * 50 + "}", "deep"),
    (lambda s: s[:-1] + ', "deeper": ' + "[" * 100_000 + "]" * 100_000 + "}", ""),
])
def test_hostile_numbers_are_one_line_errors(corridor_paper, tmp_path, raw_edit, field):
    _, path = corridor_paper
    out = tmp_path / "hostile.json"
    out.write_text(raw_edit(path.read_text(encoding="utf-8")), encoding="utf-8")
    with pytest.raises(CertificateError) as info:
        _check(out)
    assert info.value.field.startswith(field)
    assert "\n" not in str(info.value) and "internal" not in str(info.value)


def test_oversized_gram_and_degree_are_refused(corridor_paper, tmp_path):
    _, path = corridor_paper
    data = _load(path)
    big = copy.deepcopy(data)
    big["proof"]["barriers"][0]["sos"][0]["gram"] = [[0.0] * 200 for _ in range(200)]
    with pytest.raises(CertificateError, match=r"proof.barriers\[0\].sos\[0\].gram: .*at most 150 rows"):
        _check(_write(tmp_path, big))
    many = copy.deepcopy(data)  # 40 matrices of 120 rows each: each allowed, together too much exact work
    many["proof"]["barriers"][0]["sos"] = [{**many["proof"]["barriers"][0]["sos"][0], "gram": [[0.0] * 120] * 120}
                                           for _ in range(40)]
    with pytest.raises(CertificateError, match=r"proof: Gram matrices too large in total"):
        _check(_write(tmp_path, many))
    deg = copy.deepcopy(data)
    deg["barriers"][0]["monomials"][0] = [1000, 0, 0]
    with pytest.raises(CertificateError, match=r"barriers\[0\].monomials: .*total degree <= 24"):
        _check(_write(tmp_path, deg))


_LEAF = st.one_of(
    st.none(), st.booleans(), st.integers(-(10**40), 10**40), st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8), st.sampled_from(["nan", "inf", "-inf", "1/0", "3/7", "verified"]),
    st.lists(st.integers(-3, 3), max_size=4), st.just({}),
)


def _leaves(obj: Any, path: tuple = ()) -> list[tuple]:
    """Every path of the tree: leaves and inner nodes (so that whole objects and lists get replaced too)."""
    here = [path] if path else []
    if isinstance(obj, dict):
        return here + [p for k, v in obj.items() for p in _leaves(v, (*path, k))]
    if isinstance(obj, list):
        return here + [p for i, v in enumerate(obj) for p in _leaves(v, (*path, i))]
    return here


@pytest.fixture(scope="module")
def paper_data(corridor_paper):
    data = _load(corridor_paper[1])
    return data, _leaves(data)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_random_leaf_mutations_never_crash(paper_data, tmp_path, data):
    """Property: replacing up to three random leaves or inner nodes of a genuine certificate by arbitrary JSON
    values gives a FileCheck or a CertificateError from check_certificate, never another exception."""
    genuine, leaves = paper_data
    mutated = copy.deepcopy(genuine)
    for _ in range(data.draw(st.integers(1, 3))):
        path = leaves[data.draw(st.integers(0, len(leaves) - 1))]
        target = mutated
        try:  # an earlier mutation may have replaced a node on this path
            for key in path[:-1]:
                target = target[key]
            target[path[-1]] = data.draw(_LEAF)
        except (KeyError, IndexError, TypeError):
            continue
    out = tmp_path / "mutated.json"
    out.write_text(json.dumps(mutated), encoding="utf-8")
    try:
        res = check_certificate(out, samples=300, band_seed=SEED)
    except CertificateError as exc:
        assert "\n" not in str(exc)
    else:
        assert isinstance(res.ok, bool)




def _reference_ok(v: Any, depth: int = 0) -> bool:
    """The bounds of a certificate's JSON tree, written from their definition (recursive; small trees only)."""
    from uavcert.certificate import MAX_DEPTH, MAX_MAGNITUDE, MAX_STRING, _Literal

    if depth > MAX_DEPTH:
        return False
    if isinstance(v, dict):
        return all(_reference_ok(x, depth + 1) for x in v.values())
    if isinstance(v, list):
        return all(_reference_ok(x, depth + 1) for x in v)
    if v is None or isinstance(v, bool):
        return True
    if isinstance(v, _Literal):
        return False
    if isinstance(v, float):
        return math.isfinite(v) and abs(v) <= MAX_MAGNITUDE
    if isinstance(v, int):
        return abs(v) <= MAX_MAGNITUDE
    return isinstance(v, str) and len(v) <= MAX_STRING


def _json_leaves():
    from uavcert.certificate import MAX_STRING, _Literal

    return st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([1e30, -1e30, 1.0000001e30]),
                     st.integers(-10**31, 10**31), st.booleans(), st.none(), st.text(max_size=5),
                     st.just("a" * (MAX_STRING + 1)), st.just(_Literal("NaN")), st.just(_Literal("9" * 400)))


@settings(max_examples=400, deadline=None)
@given(st.recursive(_json_leaves(), lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=3), kids,
                                                                                          max_size=4),
                    max_leaves=30), st.integers(0, 34))
@example([1.0, float("nan")], 0)
@example({"a": [2.0, {"b": float("-inf")}]}, 1)
@example([0.5, 10**31], 2)
@example([True, None, "x" * 100_001], 0)
@example(collections.OrderedDict(a=float("nan")), 1)  # subclasses of dict and list are walked too
def test_the_fast_tree_test_agrees_with_the_definition(tree, wrap):
    """validate_tree's fast pass (and its naming pass) accept exactly the trees the definition accepts."""
    from uavcert.certificate import _tree_ok, validate_tree

    for _ in range(wrap):  # also trees that reach the depth limit
        tree = [tree]
    ok = _reference_ok(tree)
    assert _tree_ok(tree) == ok
    if ok:
        validate_tree(tree, "t.json")
    else:
        with pytest.raises(CertificateError):
            validate_tree(tree, "t.json")


def test_the_depth_limit_is_exact():
    from uavcert.certificate import MAX_DEPTH, validate_tree

    for depth, ok in ((MAX_DEPTH, True), (MAX_DEPTH + 1, False)):  # a leaf at path length depth
        tree: Any = 1.0
        for _ in range(depth):
            tree = {"k": tree}
        assert _reference_ok(tree) == ok
        if ok:
            validate_tree(tree, "t.json")
        else:
            with pytest.raises(CertificateError, match="nested deeper than"):
                validate_tree(tree, "t.json")
