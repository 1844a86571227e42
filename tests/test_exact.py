"""Exact (rational) proofs of SOS identities: known answers, sharp failures, the corridor certificate."""

import copy
import json
import time
from fractions import Fraction

import numpy as np
import pytest

from uavcert import exact, rational
from uavcert.certificate import read_certificate
from uavcert.check import gram_polynomial
from uavcert.exact import exact_check_barrier, exact_check_identity, exact_check_positive
from uavcert.options import VerifyOptions
from uavcert.polynomial import Polynomial, monomial_exponents
from uavcert.problem import BarrierSolution, SearchStatus
from uavcert.programs import barrier_problem
from uavcert.rational import (
    DENOMINATOR_BITS,
    RationalPolynomial,
    gram_from_json,
    gram_rational_polynomial,
    gram_to_json,
    positive_definite,
    project_gram,
    round_gram,
    to_polynomial,
)
from uavcert.recheck import check_certificate
from uavcert.results import BarrierId
from uavcert.scenario import load_scenario
from uavcert.sets import GUARD_PIECES_MAX, exact_heading_sets, exact_obstacle_sets, exact_problem_sets, exact_sets

F = Fraction
B1 = np.array([[0], [1]])  # basis [1, z]


def rp(terms, k=1):
    return RationalPolynomial(terms, k)


# ----------------------------------------------------------------------------- rational polynomials


def test_rational_polynomial_arithmetic_is_exact():
    z = RationalPolynomial.variable(0, 1)
    p = (z + F(1, 3)) * (z - F(1, 3))
    assert p == rp({(2,): 1, (0,): F(-1, 9)})
    assert (p - p).terms == {}
    assert p.derivative(0) == 2 * z
    # 0.1 as the exact dyadic rational it is, never 1/10
    q = RationalPolynomial.from_polynomial(Polynomial.from_terms({(1,): 0.1}))
    assert q.terms[(1,)] == F(0.1) != F(1, 10)
    # repeated monomials of a float polynomial are summed exactly
    rep = Polynomial(np.array([[0], [0]]), np.array([0.1, 0.2]))
    assert RationalPolynomial.from_polynomial(rep).terms[(0,)] == F(0.1) + F(0.2)
    assert to_polynomial(q).terms() == {(1,): 0.1}


def test_rational_json_round_trip():
    g = [[F(3, 4), F(1, 3)], [F(1, 3), F(-7, 2**70)]]
    rows = gram_to_json(g)
    assert rows == [[0.75, "1/3"], [-7 / 2**70]]
    back = gram_from_json(json.loads(json.dumps(rows)))
    assert back == g
    with pytest.raises(ValueError):
        gram_from_json([["1/3", "x"], [1.0]])
    with pytest.raises(ValueError):
        gram_from_json([[1.0], [1.0]])


# ----------------------------------------------------------------------------- single identities


def test_known_sos_polynomial_passes():
    rng = np.random.default_rng(0)
    basis = monomial_exponents(3, 2)  # 10 monomials
    a = rng.normal(size=(10, 10))
    gram = a @ a.T + 0.1 * np.eye(10)
    poly = gram_polynomial(gram, basis)  # float sums: not exactly b^T G b, the projection repairs it
    chk = exact_check_identity(poly, (), (), gram, basis)
    assert chk.ok, chk.reason
    assert chk.min_pivot > 0 and chk.size == 10 and chk.mode == "projected"
    # the tested rational matrix reproduces the polynomial exactly
    assert gram_rational_polynomial(chk.gram, basis) == RationalPolynomial.from_polynomial(poly)


def test_psd_but_singular_gram_fails():
    # (z - 1)^2 = [1 z] [[1, -1], [-1, 1]] [1 z]^T: PSD, singular; the second pivot is exactly 0
    t = rp({(0,): 1, (1,): -2, (2,): 1})
    chk = exact_check_identity(t, (), (), np.array([[1.0, -1.0], [-1.0, 1.0]]), B1)
    assert not chk.ok and chk.min_pivot == 0.0
    assert "not positive definite" in chk.reason


def test_rounded_solution_without_margin_fails_and_with_margin_passes():
    gram = np.array([[1.0, -1.0], [-1.0, 1.0]])
    below = rp({(0,): 1 - 1e-12, (1,): -2, (2,): 1})  # (z-1)^2 - 1e-12 < 0 at z = 1: not SOS
    above = rp({(0,): 1 + 1e-12, (1,): -2, (2,): 1})  # (z-1)^2 + 1e-12: SOS with a 1e-12 margin
    bad = exact_check_identity(below, (), (), gram, B1)
    good = exact_check_identity(above, (), (), gram, B1)
    assert not bad.ok and bad.min_pivot < 0
    assert good.ok and 0 < good.min_pivot < 1e-11


def test_motzkin_polynomial_fails_with_any_gram():
    # x^4 y^2 + x^2 y^4 - 3 x^2 y^2 + 1 >= 0 but is not a sum of squares
    motzkin = rp({(4, 2): 1, (2, 4): 1, (2, 2): -3, (0, 0): 1}, 2)
    basis = monomial_exponents(2, 3)
    n = len(basis)
    rng = np.random.default_rng(1)
    for gram in (np.eye(n), np.zeros((n, n)), (lambda a: a @ a.T)(rng.normal(size=(n, n)))):
        chk = exact_check_identity(motzkin, (), (), gram, basis)
        assert not chk.ok
    # a basis that cannot carry x^4 y^2 fails in the projection
    chk = exact_check_identity(motzkin, (), (), np.eye(3), monomial_exponents(2, 1))
    assert not chk.ok and "not carried" in chk.reason


def test_multipliers_and_sets_enter_the_identity():
    # 1 - z^2 >= 0 implies 2 - z^2 >= 1 - ... : target 2 - z^2 = 1 * (1 - z^2) + 1
    g = rp({(0,): 1, (2,): -1})
    target = rp({(0,): 2, (2,): -1})
    lam = Polynomial.constant(1.0, 1)
    assert exact_check_identity(target, (lam,), (g,), np.eye(1), np.array([[0]])).ok
    assert not exact_check_identity(target, (), (), np.eye(2), B1).ok  # 2 - z^2 is not SOS
    assert not exact_check_identity(target, (lam,), (), np.eye(1), np.array([[0]])).ok  # count mismatch


def test_stored_gram_must_give_the_identity_exactly():
    t = rp({(0,): 2, (1,): -2, (2,): 1})
    g = [[F(2), F(-1)], [F(-1), F(1)]]
    assert exact_check_identity(t, (), (), None, B1, exact_gram=g).ok
    nudged = t + F(1, 10**9)  # still SOS, but the stored matrix no longer proves it
    chk = exact_check_identity(nudged, (), (), None, B1, exact_gram=g)
    assert not chk.ok and "does not give the identity" in chk.reason
    assert exact_check_identity(nudged, (), (), np.array([[2.0, -1.0], [-1.0, 1.0]]), B1).ok  # re-projected


def test_positive_q_needs_the_constant_monomial_and_a_pd_gram():
    q = rp({(0,): 1, (2,): 1})
    assert exact_check_positive(q, np.eye(2), B1).ok
    assert not exact_check_positive(rp({(2,): 1}), np.diag([0.0, 1.0]), B1).ok  # z^2: singular
    assert not exact_check_positive(q, np.eye(1), np.array([[1]])).ok


def test_positive_definite_python_ints_agree_with_flint(monkeypatch):
    rng = np.random.default_rng(2)
    a = rng.normal(size=(8, 8))
    g = round_gram(a @ a.T + 1e-3 * np.eye(8), 30)
    g_bad = [row[:] for row in g]
    g_bad[7][7] -= 10**3
    fast = positive_definite(g), positive_definite(g_bad)
    monkeypatch.setattr(rational, "_INT", int)
    slow = positive_definite(g), positive_definite(g_bad)
    assert fast == slow
    assert fast[0][0] and not fast[1][0] and fast[1][2] == 7


def test_pivots_are_the_ldl_pivots():
    rng = np.random.default_rng(5)
    a = rng.normal(size=(12, 12))
    g = a @ a.T + 0.5 * np.eye(12)
    ok, pivot, _ = positive_definite(round_gram(g, None))
    chol = np.linalg.cholesky(g)
    assert ok and float(pivot) == pytest.approx(float(np.min(np.diag(chol) ** 2)), rel=1e-9)


def test_projection_is_exact_and_symmetric():
    basis = monomial_exponents(2, 2)
    target = rp({(4, 0): 1, (0, 4): 1, (2, 2): F(1, 3), (1, 1): F(-1, 7), (0, 0): 5}, 2)
    g, why = project_gram(round_gram(np.eye(6), 10), basis, target)
    assert why == "" and g is not None
    assert all(g[i][j] == g[j][i] for i in range(6) for j in range(6))
    assert gram_rational_polynomial(g, basis) == target


# ----------------------------------------------------------------------------- the sets


def _z(point, c, h):
    return [(F(s) - F(ci)) / F(hi) for s, ci, hi in zip(point, c, h)]


@pytest.mark.parametrize("fixture", ["forest_scene", "corridor_scene"])
def test_exact_sets_contain_the_obstacle_exactly(fixture, request):
    sc = request.getfixturevalue(fixture)
    c, h = sc.domain.center, sc.domain.half_width
    for i, ob in enumerate(sc.obstacles):
        sets = exact_obstacle_sets(sc, c, h, i)
        edges = sets["unsafe"][: len(ob.vertices)]
        v = [(F(x), F(y)) for x, y in ob.vertices]
        for x, y in v:
            for psi in (sc.domain.psi[0], 0.0, sc.domain.psi[1]):
                z = [(x - F(c[0])) / F(h[0]), (y - F(c[1])) / F(h[1]), (F(psi) - F(c[2])) / F(h[2])]
                assert all(g.evaluate(z) >= 0 for g in edges)
                # vertices lie exactly on two edges
                assert sum(g.evaluate(z) == 0 for g in edges) == 2
        # just outside the midpoint of each edge (1e-9 m along the outward normal)
        for k in range(len(v)):
            (x0, y0), (x1, y1) = v[k], v[(k + 1) % len(v)]
            nx, ny = y1 - y0, -(x1 - x0)
            norm = F(np.hypot(float(nx), float(ny)))
            out = ((x0 + x1) / 2 + nx / norm * F(1e-9), (y0 + y1) / 2 + ny / norm * F(1e-9), F(0))
            z = _z(out, c, h)
            assert edges[k].evaluate(z) < 0
            inside = ((x0 + x1) / 2 - nx / norm * F(1e-9), (y0 + y1) / 2 - ny / norm * F(1e-9), F(0))
            assert edges[k].evaluate(_z(inside, c, h)) > 0


@pytest.mark.parametrize("opts", [{}, {"collar": 1.5, "derivative_region": "outside"}, {"collar": 0.3}])
def test_exact_sets_round_to_the_pipeline_sets(corridor_scene, forest_scene, opts):
    # same number, order and (up to rounding) coefficients as the solver's programs (programs.barrier_problem)
    from uavcert.polynomial import Normalization

    vo = VerifyOptions.paper(guard_heading=True, **opts)
    for sc in (corridor_scene, forest_scene):

        class _Model:
            p = (Polynomial.zero(3),) * 3
            q = Polynomial.constant(1.0, 3)
            normalization = Normalization(sc.domain.center, sc.domain.half_width)
            disturbance = ()
            invariant_variables = ()

        c, h = sc.domain.center, sc.domain.half_width
        ids = [*range(len(sc.obstacles)), -1, -2]
        jobs = [(i, barrier_problem(sc, _Model, BarrierId.from_index(i), vo)) for i in ids]
        for i, prob in jobs:
            ex = exact_sets(sc, c, h, i, collar=vo.collar, derivative_region=vo.barrier.region, heading_slab=0.05)
            assert len(ex["domain"]) == len(prob.domain)
            pairs = [(ex["initial"], prob.initial), (ex["unsafe"], prob.unsafe)]
            pairs += list(zip(ex["domain"], prob.domain))
            for mine, fl in pairs:
                assert len(mine) == len(fl), (i, opts)
                for a, b in zip(mine, fl):
                    ta, tb = to_polynomial(a).terms(), b.simplified().terms()
                    assert set(ta) == set(tb)
                    for e in ta:
                        assert ta[e] == pytest.approx(tb[e], rel=1e-13, abs=1e-14)


def test_collar_moves_every_edge_out_by_at_least_the_collar(forest_scene):
    sc = forest_scene
    c, h = sc.domain.center, sc.domain.half_width
    grow = 1.5
    for i, ob in enumerate(sc.obstacles):
        plain = exact_obstacle_sets(sc, c, h, i)["unsafe"][: len(ob.vertices)]
        grown = exact_obstacle_sets(sc, c, h, i, collar=grow)["unsafe"][: len(ob.vertices)]
        v = [(F(x), F(y)) for x, y in ob.vertices]
        for k in range(len(v)):
            (x0, y0), (x1, y1) = v[k], v[(k + 1) % len(v)]
            nx, ny = float(y1 - y0), float(x0 - x1)
            un = np.array([nx, ny]) / np.hypot(nx, ny)
            mid = ((float(x0) + float(x1)) / 2, (float(y0) + float(y1)) / 2)
            at = [(mid[0] + grow * (1 - 1e-9) * un[0]), (mid[1] + grow * (1 - 1e-9) * un[1]), 0.0]
            assert plain[k].evaluate(_z(at, c, h)) < 0 <= grown[k].evaluate(_z(at, c, h))
            beyond = [mid[0] + grow * (1 + 1e-9) * un[0], mid[1] + grow * (1 + 1e-9) * un[1], 0.0]
            assert grown[k].evaluate(_z(beyond, c, h)) < 0


def test_outside_pieces_and_grown_obstacle_cover_the_domain(corridor_scene, forest_scene):
    rng = np.random.default_rng(3)
    for sc in (corridor_scene, forest_scene):
        c, h = sc.domain.center, sc.domain.half_width
        for i in range(len(sc.obstacles)):
            sets = exact_obstacle_sets(sc, c, h, i, collar=1.0, derivative_region="outside")
            fl_unsafe = [to_polynomial(g) for g in sets["unsafe"]]
            fl_pieces = [[to_polynomial(g) for g in piece] for piece in sets["domain"]]
            assert len(sets["domain"]) >= 1 and all(len(piece) == 4 for piece in sets["domain"])
            z = rng.uniform(-1, 1, size=(4000, 3))
            in_unsafe = np.all([g.evaluate(z) >= -1e-12 for g in fl_unsafe], axis=0)
            in_piece = np.any([np.all([g.evaluate(z) >= -1e-12 for g in piece], axis=0) for piece in fl_pieces],
                              axis=0)
            assert np.all(in_unsafe | in_piece)


def test_heading_sets(corridor_scene):
    sc = corridor_scene
    c, h = sc.domain.center, sc.domain.half_width
    for side in (1, -1):
        sets = exact_sets(sc, c, h, -1 if side == 1 else -2, heading_slab=0.05)
        slab = sets["unsafe"][0]
        assert slab.evaluate([0, 0, side * 1]) == 1
        assert slab.evaluate([0, 0, side * (1 - F(0.05))]) == 0  # the binary64 0.05, exactly
        assert slab.evaluate([0, 0, side * F(9, 10)]) < 0
        assert len(sets["unsafe"]) == 4 and len(sets["domain"]) == 1
    with pytest.raises(ValueError):
        exact_sets(sc, c, h, -3)


def test_disturbed_derivative_condition_is_proved_exactly():
    from uavcert.barrier import search_barrier
    from uavcert.problem import BarrierProblem

    prob = BarrierProblem.from_expressions(
        variables=("x", "y"), field=("-x", "-y"), initial=("0.04 - x^2 - y^2",), unsafe=("x - 2",),
        domain=(("4 - x^2 - y^2", "x^2 + y^2 - 0.01"),), degree=2, disturbance=(0.05, 0.05))
    sol = search_barrier(prob)
    assert sol.status is SearchStatus.FOUND
    res = exact_check_barrier(sol, exact_problem_sets(prob))
    assert res.ok, res.reasons
    deriv = next(c for c in sol.sos if c.condition == "derivative")
    assert deriv.basis.shape[1] == 4 and len(res.by_name()["derivative[0]"].gram) == len(deriv.basis)
    # the exact sets and target round to the solver's
    ex = exact.exact_derivative_sets(prob, exact_problem_sets(prob)["domain"][0])
    fl = prob.derivative_sets(0)
    assert [to_polynomial(g).terms() for g in ex] == [g.simplified().terms() for g in fl]
    target = exact.exact_barrier_targets(prob, sol.barrier)["derivative"]
    assert to_polynomial(target).n_vars == 4
    pts = np.random.default_rng(4).uniform(-1, 1, size=(50, 4))
    np.testing.assert_allclose(to_polynomial(target).evaluate(pts),
                               prob.derivative_target(sol.barrier).evaluate(pts), rtol=1e-12, atol=1e-12)
    # the problem without the disturbance proves a different identity: the stored Grams fail it
    plain = BarrierProblem.from_expressions(
        variables=("x", "y"), field=("-x", "-y"), initial=("0.04 - x^2 - y^2",), unsafe=("x - 2",),
        domain=(("4 - x^2 - y^2", "x^2 + y^2 - 0.01"),), degree=2)
    wrong = BarrierSolution(SearchStatus.FOUND, plain, sol.barrier, sol.sos, "x", "x", 0.0)
    assert not exact_check_barrier(wrong, exact_problem_sets(plain)).ok


# ----------------------------------------------------------------------------- a real certificate

@pytest.fixture
def corridor_cert(corridor_paper):
    """The shared paper-method corridor certificate (conftest.py), which must have verified."""
    v, _ = corridor_paper
    assert v.verified, v.reasons
    return corridor_paper


def test_corridor_barriers_are_proved_exactly(corridor_cert):
    v, _ = corridor_cert
    nz = v.model.normalization
    t0 = time.perf_counter()
    q_chk = exact_check_positive(v.model.q, v.model.q_gram, v.model.q_basis)
    results = [
        exact_check_barrier(r.solution, exact_obstacle_sets(v.scenario, nz.center, nz.half_width, r.obstacle))
        for r in v.obstacles
    ]
    seconds = time.perf_counter() - t0
    assert q_chk.ok, q_chk.reason
    for res in results:
        assert res.ok, res.reasons
        names = set(res.by_name())
        assert {"initial", "unsafe", "derivative[0]", "derivative[0].multiplier[0]"} <= names
    assert seconds < 5.0


def test_corridor_file_carries_and_rechecks_the_exact_proof(corridor_cert):
    _, path = corridor_cert
    data = read_certificate(path)
    ex = data["checks"]["exact"]
    assert ex["ok"] and ex["mode"] == "projected" and ex["denominator_bits"] == DENOMINATOR_BITS
    assert ex["seconds"] > 0 and len(ex["obstacles"]) == 2
    sos = data["proof"]["barriers"][0]["sos"]
    assert all(c["gram_exact"] is not None for c in sos)
    assert any(isinstance(x, str) for row in sos[0]["gram_exact"] for x in row)  # "p/q" strings
    res = check_certificate(path, samples=2000)
    assert res.ok, res.reasons
    assert res.exact_mode == "stored"
    assert res.exact_q is not None and res.exact_q.ok
    assert set(res.exact) == {BarrierId.of_obstacle(0), BarrierId.of_obstacle(1)}
    assert all(e.ok for e in res.exact.values())
    assert res.exact_seconds < 5.0
    text = "\n".join(res.summary_lines())
    assert "obstacle 0: float check proved; exact check ok" in text
    assert res.summary_lines()[0] == "conditions: barrier degree 4, dB/dt condition on the whole domain box"


@pytest.mark.parametrize("which", ["largest", "constant"])
def test_nudged_barrier_coefficient_fails_the_exact_check(corridor_cert, tmp_path, which):
    _, path = corridor_cert
    data = read_certificate(path)
    coef = data["barriers"][0]["coefficients"]
    mons = data["barriers"][0]["monomials"]
    k = int(np.argmax(np.abs(coef))) if which == "largest" else mons.index([0, 0, 0])
    bad = copy.deepcopy(data)
    bad["barriers"][0]["coefficients"][k] *= 1 + 1e-6
    f = tmp_path / "nudged.json"
    f.write_text(json.dumps(bad))
    res = check_certificate(f, samples=2000)
    assert not res.ok
    assert not res.exact[BarrierId.of_obstacle(0)].ok and res.exact[BarrierId.of_obstacle(1)].ok
    assert any("exact check failed" in r and "does not give the identity" in r for r in res.reasons)


def test_nudged_multiplier_or_q_fails_the_exact_check(corridor_cert, tmp_path):
    _, path = corridor_cert
    data = read_certificate(path)
    bad = copy.deepcopy(data)
    m = bad["proof"]["barriers"][1]["sos"][2]["multipliers"][0]["coefficients"]
    m[0] *= 1 + 1e-9
    f = tmp_path / "mult.json"
    f.write_text(json.dumps(bad))
    res = check_certificate(f, samples=2000)
    assert not res.ok and res.exact[BarrierId.of_obstacle(0)].ok and not res.exact[BarrierId.of_obstacle(1)].ok
    bad = copy.deepcopy(data)
    bad["model"]["q"]["coefficients"][0] *= 1 + 1e-9
    f = tmp_path / "q.json"
    f.write_text(json.dumps(bad))
    res = check_certificate(f, samples=2000)
    assert not res.ok and res.exact_q is not None and not res.exact_q.ok


def test_file_without_exact_grams_is_checked_by_projection(corridor_cert, tmp_path):
    _, path = corridor_cert
    data = read_certificate(path)
    for b in data["proof"]["barriers"]:
        for c in b["sos"]:
            del c["gram_exact"], c["multiplier_grams_exact"]
    del data["proof"]["q"]["gram_exact"]
    f = tmp_path / "float_only.json"
    f.write_text(json.dumps(data))
    res = check_certificate(f, samples=2000)
    assert res.ok, res.reasons
    assert res.exact_mode == "projected" and all(e.ok for e in res.exact.values())
    # the projection re-proves whatever the file holds, so a barrier made invalid fails:
    # B(0) raised above the largest B on the initial box cannot satisfy B <= 0 there
    coef = data["barriers"][0]["coefficients"]
    coef[data["barriers"][0]["monomials"].index([0, 0, 0])] += float(np.sum(np.abs(coef)))
    f.write_text(json.dumps(data))
    res = check_certificate(f, samples=2000)
    assert not res.ok and not res.exact[BarrierId.of_obstacle(0)].ok and res.exact[BarrierId.of_obstacle(1)].ok
    assert not res.exact[BarrierId.of_obstacle(0)].by_name()["initial"].ok


def test_missing_identity_fails(corridor_cert):
    v, _ = corridor_cert
    r = v.obstacles[0]
    nz = v.model.normalization
    sol = r.solution
    short = BarrierSolution(SearchStatus.FOUND, sol.problem, sol.barrier, sol.sos[:-1], "x", "x", 0.0)
    res = exact_check_barrier(short, exact_obstacle_sets(v.scenario, nz.center, nz.half_width, 0))
    assert not res.ok and any("no SOS identity" in x for x in res.reasons)


# ----------------------------------------------------------------------------- guard regions


def _in_pieces(pieces, z):
    inside = np.zeros(len(z), dtype=bool)
    for piece in pieces:
        ok = np.ones(len(z), dtype=bool)
        for g in piece:
            ok &= to_polynomial(g).evaluate(z) >= 0
        inside |= ok
    return inside


def test_guard_region_outside_is_the_box_minus_every_obstacle(make_scenario):
    """Two obstacles inside the domain: a square (4 outer edges) and a triangle (3), so
    4 x 3 = 12 pieces, whose union is the box minus both polygons (shapely, independently)."""
    from shapely.geometry import Point, Polygon

    tri = [[4.0, 10.0], [8.0, 10.0], [6.0, 14.0]]
    s = make_scenario([[[-1.0, 4.0], [1.0, 4.0], [1.0, 6.0], [-1.0, 6.0]], tri])
    d = s.domain
    c, h = (d.lower + d.upper) / 2, (d.upper - d.lower) / 2
    out = exact_heading_sets(s, c, h, 1, guard_region="outside")
    box = exact_heading_sets(s, c, h, 1)
    assert len(box["domain"]) == 1 and len(out["domain"]) == 12
    assert out["unsafe"] == box["unsafe"] and out["initial"] == box["initial"]
    states = d.sample(np.random.default_rng(4), 4000)
    z = (states - c) / h
    polys = [Polygon(o.vertices) for o in s.obstacles]
    free = np.array([not any(p.covers(Point(x, y)) for p in polys) for x, y in states[:, :2]])
    np.testing.assert_array_equal(_in_pieces(out["domain"], z), free)
    assert _in_pieces(box["domain"], z).all()


def test_guard_region_outside_falls_back_to_the_box_beyond_the_cap():
    s = load_scenario("forest3")  # 4 x 3 x 5 = 60 pieces > GUARD_PIECES_MAX
    d = s.domain
    c, h = (d.lower + d.upper) / 2, (d.upper - d.lower) / 2
    assert GUARD_PIECES_MAX < 60
    assert exact_heading_sets(s, c, h, -1, guard_region="outside") == exact_heading_sets(s, c, h, -1)
    with pytest.raises(ValueError, match="guard_region"):
        exact_heading_sets(s, c, h, -1, guard_region="inside")
