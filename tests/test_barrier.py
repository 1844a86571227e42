"""Barrier search (uavcert.barrier) and its pydrake glue (uavcert._sos).

Every found barrier is checked here independently of the solver: dense samples of the
sets, the SOS identities evaluated at random points, Gram eigenvalues, and simulated
trajectories of the true field.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import sympy

from uavcert import _sos
from uavcert.barrier import search_barrier
from uavcert.errors import SolverError
from uavcert.parse import parse_polynomial
from uavcert.polynomial import Polynomial, vandermonde
from uavcert.problem import BarrierProblem, BarrierSolution, SearchStatus, SosCertificate

V2 = ("x1", "x2")
BOX3 = ("9 - x1^2", "9 - x2^2")


def prajna_problem(**overrides) -> BarrierProblem:
    """Prajna & Jadbabaie, HSCC 2004, example 1: a degree-4 barrier exists.

    x1' = x2, x2' = -x1 + x1^3/3 - x2; X0 the disk of radius 0.5 about (1.5, 0), Xu the
    disk of radius 0.4 about (-1, -1); derivative condition on the box [-3, 3]^2.

    derivative_rate > 0 is needed: the field vanishes at the origin and at (+-sqrt 3, 0)
    inside the box. There the derivative condition reads
    -rate * B(z*) - sum L_j(z*) g_j(z*) = m(z*)^T G m(z*) >= gram_margin * |m(z*)|^2 > 0,
    and with g_j(z*) >= 0 and L_j >= 0 that holds only if rate > 0 and B(z*) < 0: with
    rate = 0 the strict Gram margin makes the program infeasible (checked below).
    """
    kw = dict(
        variables=V2,
        field=("x2", "-x1 + x1^3/3 - x2"),
        initial=("0.25 - (x1 - 1.5)^2 - x2^2",),
        unsafe=("0.16 - (x1 + 1)^2 - (x2 + 1)^2",),
        domain=(BOX3,),
        degree=4,
        derivative_rate=0.1,
    )
    kw.update(overrides)
    return BarrierProblem.from_expressions(**kw)


def _disk(center, radius, n_r=25, n_t=72) -> np.ndarray:
    r = radius * np.sqrt(np.linspace(0.0, 1.0, n_r))
    t = np.linspace(0.0, 2 * np.pi, n_t, endpoint=False)
    rr, tt = np.meshgrid(r, t)
    return np.column_stack([center[0] + (rr * np.cos(tt)).ravel(), center[1] + (rr * np.sin(tt)).ravel()])


def _grid(lo, hi, n=121) -> np.ndarray:
    a = np.linspace(lo, hi, n)
    xx, yy = np.meshgrid(a, a)
    return np.column_stack([xx.ravel(), yy.ravel()])


def _field_values(problem: BarrierProblem, z: np.ndarray) -> np.ndarray:
    return np.column_stack([p.evaluate(z) for p in problem.field])


def _lie_derivative(solution: BarrierSolution, z: np.ndarray) -> np.ndarray:
    """grad B . f by central differences of B (independent of Polynomial.derivative)."""
    h = 1e-5
    out = np.zeros(len(z))
    f = _field_values(solution.problem, z)
    for j in range(z.shape[1]):
        e = np.zeros(z.shape[1])
        e[j] = h
        out += (solution.evaluate(z + e) - solution.evaluate(z - e)) / (2 * h) * f[:, j]
    return out


def _target_and_sets(solution: BarrierSolution, cert: SosCertificate):
    prob, b = solution.problem, solution.barrier
    if cert.condition == "initial":
        return lambda z: -b.evaluate(z) - prob.initial_margin, prob.initial
    if cert.condition == "unsafe":
        return lambda z: b.evaluate(z) - prob.unsafe_margin, prob.unsafe
    assert cert.condition == "derivative"

    def target(z):
        grad = np.column_stack([b.derivative(j).evaluate(z) for j in range(z.shape[1])])
        q = prob.denominator.evaluate(z) if prob.denominator is not None else 1.0
        return -(grad * _field_values(prob, z)).sum(axis=1) - prob.derivative_rate * b.evaluate(z) * q

    return target, prob.domain[cert.piece]


def identity_residual(solution: BarrierSolution, cert: SosCertificate, z: np.ndarray) -> float:
    """max |target - sum L_k g_k - m^T G m| at points z, relative to the size of the terms."""
    target, sets = _target_and_sets(solution, cert)
    lhs = target(z)
    assert len(cert.multipliers) == len(sets)
    for mult, mbasis, mgram, g in zip(
        cert.multipliers, cert.multiplier_bases, cert.multiplier_grams, sets, strict=True
    ):
        vm = vandermonde(z, mbasis)
        as_gram = np.einsum("ni,ij,nj->n", vm, mgram, vm)
        np.testing.assert_allclose(mult.evaluate(z), as_gram, rtol=1e-9, atol=1e-9)
        lhs = lhs - as_gram * g.evaluate(z)
    vm = vandermonde(z, cert.basis)
    rhs = np.einsum("ni,ij,nj->n", vm, cert.gram, vm)
    scale = max(1.0, np.abs(lhs).max(), np.abs(rhs).max())
    return float(np.abs(lhs - rhs).max() / scale)


def check_certificates(solution: BarrierSolution, rng: np.random.Generator) -> None:
    prob = solution.problem
    names = [(c.condition, c.piece) for c in solution.sos]
    assert names == [("initial", 0), ("unsafe", 0)] + [("derivative", i) for i in range(len(prob.domain))]
    z = rng.uniform(-3.0, 3.0, size=(400, prob.n_vars))
    for cert in solution.sos:
        assert identity_residual(solution, cert, z) < 1e-8, cert.condition
        for g in (cert.gram, *cert.multiplier_grams):
            np.testing.assert_array_equal(g, g.T)
            assert np.linalg.eigvalsh(g).min() >= 0.5 * prob.gram_margin
        b = cert.basis
        assert b.dtype.kind == "i" and b.shape[1] == prob.n_vars
        assert cert.gram.shape == (len(b), len(b))


# ----------------------------------------------------------------------------- known answers


@pytest.mark.parametrize("solver", ["clarabel", "drake-clarabel", "csdp"])
def test_prajna_example_barrier_is_found_and_holds(solver):
    prob = prajna_problem()
    sol = search_barrier(prob, solver)
    assert sol.status is SearchStatus.FOUND, sol.solver_status
    assert sol.barrier is not None and sol.barrier.degree <= 4
    check_certificates(sol, np.random.default_rng(0))

    x0 = _disk((1.5, 0.0), 0.5)
    xu = _disk((-1.0, -1.0), 0.4)
    dom = _grid(-3.0, 3.0)
    b0, bu = sol.evaluate(x0), sol.evaluate(xu)
    assert b0.max() <= 0.0
    assert bu.min() >= prob.unsafe_margin - 1e-9
    lie = _lie_derivative(sol, dom)
    bd = sol.evaluate(dom)
    scale = max(1.0, np.abs(bd).max())
    assert np.all(lie + prob.derivative_rate * bd <= 1e-6 * scale)
    # the paper's condition (2): dB/dt <= 0 wherever B >= 0
    assert np.all(lie[bd >= 0] <= 1e-6 * scale)


def test_prajna_trajectories_keep_barrier_nonpositive():
    """Simulate the true field from X0: B stays <= 0 and Xu is never entered in the box."""
    sol = search_barrier(prajna_problem())
    assert sol.status is SearchStatus.FOUND
    z = _disk((1.5, 0.0), 0.5, n_r=8, n_t=24)
    alive = np.ones(len(z), dtype=bool)
    f = lambda s: np.column_stack([s[:, 1], -s[:, 0] + s[:, 0] ** 3 / 3 - s[:, 1]])  # noqa: E731
    dt = 0.01
    for _ in range(1500):
        k1 = f(z)
        k2 = f(z + dt / 2 * k1)
        k3 = f(z + dt / 2 * k2)
        k4 = f(z + dt * k3)
        z = np.where(alive[:, None], z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), z)
        alive &= np.all(np.abs(z) <= 3.0, axis=1)  # the certificate speaks only on the box
        assert np.all(sol.evaluate(z[alive]) <= 1e-9)
        assert not np.any(((z[alive] - [-1.0, -1.0]) ** 2).sum(axis=1) <= 0.16)
    assert alive.sum() > 0


def test_prajna_without_rate_is_not_found():
    """rate = 0 with a strict Gram margin is infeasible (equilibria in the box, see above)."""
    sol = search_barrier(prajna_problem(derivative_rate=0.0), "csdp")
    assert sol.status in (SearchStatus.INFEASIBLE, SearchStatus.NUMERICAL)
    assert sol.barrier is None and sol.sos == ()


def test_worsened_certificate_fails_the_identity_check():
    sol = search_barrier(prajna_problem())
    assert sol.status is SearchStatus.FOUND
    z = np.random.default_rng(1).uniform(-3, 3, size=(200, 2))
    worse = BarrierSolution(
        sol.status, sol.problem, sol.barrier * 1.01, sol.sos, sol.solver, sol.solver_status, sol.seconds
    )
    for cert in worse.sos:
        assert identity_residual(worse, cert, z) > 1e-4


def test_two_domain_pieces_and_linear_sets():
    prob = prajna_problem(domain=((*BOX3, "x1"), (*BOX3, "-x1")))
    sol = search_barrier(prob)
    assert sol.status is SearchStatus.FOUND, sol.solver_status
    check_certificates(sol, np.random.default_rng(2))
    deriv = [c for c in sol.sos if c.condition == "derivative"]
    assert [c.piece for c in deriv] == [0, 1]
    assert all(len(c.multipliers) == 3 for c in deriv)
    # default multiplier degrees: condition degree 6; quadratic set -> 4, linear set -> 4
    assert [int(b.sum(axis=1).max()) * 2 for b in deriv[0].multiplier_bases] == [4, 4, 4]


def test_explicit_multiplier_degree_sets_bases():
    sol = search_barrier(prajna_problem(multiplier_degree=2))
    if sol.status is SearchStatus.FOUND:
        for cert in sol.sos:
            assert all(b.shape == (3, 2) for b in cert.multiplier_bases)
    else:
        assert sol.barrier is None


def flow_problem(unsafe_center, rate=0.0):
    """x' = 1, y' = 0 on the box [-2, 2]^2, from the disk of radius 0.25 about (-1, 0)."""
    cx, cy = unsafe_center
    return BarrierProblem.from_expressions(
        variables=("x", "y"),
        field=("1", "0"),
        initial=("0.0625 - (x + 1)^2 - y^2",),
        unsafe=(f"0.0625 - (x - {cx})^2 - (y - {cy})^2",),
        domain=(("4 - x^2", "4 - y^2"),),
        degree=4,
        derivative_rate=rate,
    )


@pytest.mark.parametrize("rate", [0.0, 0.1])
def test_reachable_unsafe_set_is_never_found(rate):
    prob = flow_problem((1.0, 0.0), rate)  # X0 flows straight into Xu
    sol = search_barrier(prob)
    assert sol.status in (SearchStatus.INFEASIBLE, SearchStatus.NUMERICAL), sol.solver_status
    assert sol.barrier is None
    with pytest.raises(ValueError, match="no barrier"):
        sol.evaluate([[0.0, 0.0]])
    csdp = search_barrier(prob, "csdp")
    assert csdp.status is SearchStatus.INFEASIBLE, csdp.solver_status
    fb = search_barrier(prob, "clarabel", fallback="csdp")
    assert fb.status is SearchStatus.INFEASIBLE
    assert fb.solver in ("clarabel", "clarabel+csdp")


def test_unsafe_set_off_the_path_is_found():
    """The same flow with Xu moved off the trajectories' band |y| <= 0.25: a barrier exists."""
    sol = search_barrier(flow_problem((1.0, 1.0)))
    assert sol.status is SearchStatus.FOUND, sol.solver_status
    check_certificates(sol, np.random.default_rng(3))
    assert sol.evaluate(_disk((-1.0, 0.0), 0.25)).max() <= 0.0
    assert sol.evaluate(_disk((1.0, 1.0), 0.25)).min() >= 1.0 - 1e-9


def test_denominator_enters_the_rate_term():
    q = "1 + x1^2"
    prob = prajna_problem(denominator=q)
    sol = search_barrier(prob)
    assert sol.status is SearchStatus.FOUND, sol.solver_status
    check_certificates(sol, np.random.default_rng(4))


# ----------------------------------------------------------------------------- problem checks


@pytest.mark.parametrize(
    ("overrides", "field_name"),
    [
        (dict(field=("x2",)), "field"),
        (dict(degree=-1), "degree"),
        (dict(multiplier_degree=3), "multiplier_degree"),
        (dict(unsafe_margin=float("nan")), "unsafe_margin"),
        (dict(initial_margin=-1.0), "initial_margin"),
        (dict(derivative_rate=float("inf")), "derivative_rate"),
        (dict(gram_margin=-1e-6), "gram_margin"),
        (dict(domain=()), "domain"),
        (dict(variables=("x1", "x1")), "variables"),
    ],
)
def test_problem_validation_names_the_field(overrides, field_name):
    kw = dict(
        variables=V2,
        field=(parse_polynomial("x2", V2), parse_polynomial("-x1", V2)),
        initial=(),
        unsafe=(),
        domain=((),),
    )
    kw.update(overrides)
    with pytest.raises(ValueError, match=field_name):
        BarrierProblem(**kw)


def test_problem_rejects_strings_and_wrong_arity():
    one_var = Polynomial.variable(0, 1)
    x = Polynomial.variable(0, 2)
    with pytest.raises(ValueError, match=r"initial\[0\].*parse_polynomial"):
        BarrierProblem(variables=V2, field=(x, x), initial=("x1",), unsafe=(), domain=((),))
    with pytest.raises(ValueError, match=r"unsafe\[0\].*1 variables"):
        BarrierProblem(variables=V2, field=(x, x), initial=(), unsafe=(one_var,), domain=((),))


# ----------------------------------------------------------------------------- parsing


def _terms(p: Polynomial) -> dict:
    return {e: c for e, c in p.simplified().terms().items() if c != 0}


def test_parse_string_matches_hand_expansion():
    p = parse_polynomial("-(x - 2*y)^2 + 3.5e-1*x*y/7 - y**3 + 2^2", ("x", "y"))
    # -(x^2 - 4xy + 4y^2) + 0.05 xy - y^3 + 4
    expected = {(2, 0): -1.0, (1, 1): 4.05, (0, 2): -4.0, (0, 3): -1.0, (0, 0): 4.0}
    got = _terms(p)
    assert got.keys() == expected.keys()
    for e, c in expected.items():
        assert got[e] == pytest.approx(c, rel=1e-14)
    assert _terms(parse_polynomial("-x^2", ("x",))) == {(2,): -1.0}
    assert _terms(parse_polynomial("x - x", ("x",))) == {}
    assert _terms(parse_polynomial("2^3^2", ("x",))) == {(0,): 512.0}


def test_parse_sympy_matches_string():
    x, y = sympy.symbols("x y")
    expr = (x - 1) ** 3 * y / 4 + sympy.Rational(1, 3)
    a = parse_polynomial(expr, ("x", "y"))
    b = parse_polynomial("(x - 1)^3 * y / 4 + 1/3", ("x", "y"))
    assert _terms(a).keys() == _terms(b).keys()
    for e, c in _terms(b).items():
        assert _terms(a)[e] == pytest.approx(c, rel=1e-14)
    # a variable that does not occur still sets the column count
    assert parse_polynomial(x**2, ("x", "y", "z")).n_vars == 3
    assert _terms(parse_polynomial(sympy.Integer(5), ("x",))) == {(0,): 5.0}


def test_parse_passes_polynomials_and_numbers_through():
    p = Polynomial.variable(1, 2)
    assert parse_polynomial(p, V2) is p
    assert _terms(parse_polynomial(2.5, V2)) == {(0, 0): 2.5}
    with pytest.raises(ValueError, match="variables"):
        parse_polynomial(Polynomial.variable(0, 3), V2)


@pytest.mark.parametrize(
    "text",
    [
        "1/x",
        "x / (1 + y)",
        "z + 1",
        "__import__('os')",
        "x ^ -1",
        "x ^ 0.5",
        "x ^ y",
        "2x",
        "(x + 1",
        "x +",
        "",
        "x $ y",
        "1/0",
        "open",
        "x.real",
        "x ^ 1000",
        "1e400 * x",
        "(" * 5000 + "x" + ")" * 5000,
    ],
)
def test_parse_rejects_bad_strings(text):
    with pytest.raises(ValueError, match="cannot read polynomial") as info:
        parse_polynomial(text, ("x", "y"))
    assert len(str(info.value)) < 300


def test_parse_rejects_bad_sympy_and_types():
    x, z = sympy.symbols("x z")
    for bad in (1 / x, sympy.sqrt(x), sympy.sin(x), x + z):
        with pytest.raises(ValueError, match="cannot read polynomial"):
            parse_polynomial(bad, ("x",))
    for bad in (None, [1.0], {"x": 1}):
        with pytest.raises(ValueError, match="cannot read polynomial"):
            parse_polynomial(bad, ("x",))


# ----------------------------------------------------------------------------- _sos glue


def test_make_solver_unknown_name():
    with pytest.raises(SolverError, match=r"unknown solver 'gurobi'.*clarabel"):
        _sos.make_solver("gurobi")
    assert _sos.make_solver(None).solver_id().name() == "Clarabel"
    with pytest.raises(SolverError):
        search_barrier(prajna_problem(), "nope")


@pytest.mark.skipif("mosek" in _sos.available_solvers(), reason="MOSEK is licensed here")
def test_make_solver_unlicensed_mosek():
    with pytest.raises(SolverError, match=r"mosek.*available here: .*clarabel"):
        _sos.make_solver("mosek")
    assert "mosek" not in _sos.available_solvers()


def test_polynomial_round_trip_through_drake():
    x = _sos.make_variables(("a", "b", "c"))
    rng = np.random.default_rng(5)
    mons = rng.integers(0, 4, size=(12, 3))
    p = Polynomial(mons, rng.standard_normal(12)).simplified()
    back = _sos.from_drake(_sos.to_drake(p, x), x)
    z = rng.standard_normal((50, 3))
    np.testing.assert_allclose(back.evaluate(z), p.evaluate(z), rtol=1e-12, atol=1e-12)
    basis = np.array([[0, 0, 0], [1, 0, 0], [0, 2, 1]])
    np.testing.assert_array_equal(_sos.basis_exponents(_sos.monomial_basis(x, basis), x), basis)
    assert _sos.from_drake(_sos.to_drake(Polynomial.zero(3), x), x).degree == -1


def test_gram_polynomial_matches_quadratic_form():
    rng = np.random.default_rng(6)
    basis = np.array([[0, 0], [1, 0], [0, 1], [1, 1]])
    a = rng.standard_normal((4, 4))
    g = a @ a.T
    z = rng.standard_normal((30, 2))
    vm = vandermonde(z, basis)
    np.testing.assert_allclose(
        _sos.gram_polynomial(basis, g).evaluate(z), np.einsum("ni,ij,nj->n", vm, g, vm), rtol=1e-12
    )


def test_volume_objective_bounds_b_below_and_still_checks():
    """Property: with the volume surrogate (mean of B over [-1, 1]^k), B >= -1 there is proved.

    The surrogate does not always enlarge {B <= 0} (on this example it shrinks it by about
    5 %; see the README), so only its constraint and the checks are asserted.
    """
    from uavcert.check import check_barrier
    from uavcert.engine import find_barrier

    common = dict(
        f=["x2", "-x1 + x1^3/3 - x2"], variables=["x1", "x2"],
        initial=["0.25 - (x1 - 1.5)^2 - x2^2"], unsafe=["0.16 - (x1 + 1)^2 - (x2 + 1)^2"],
        domain=["1 - x1^2/9", "1 - x2^2/9"], degree=4, derivative_rate=0.1, sample_bounds=[(-3, 3), (-3, 3)],
    )
    plain = find_barrier(**common)
    vol = find_barrier(**common, volume_objective=True)
    assert plain.verified and vol.verified, (plain.checks.reasons, vol.checks.reasons)
    assert any(c.condition == "lower" for c in vol.solution.sos)
    pts = np.random.default_rng(0).uniform(-1, 1, size=(20000, 2))  # the surrogate's box [-1, 1]^k
    assert np.min(vol.evaluate(pts)) >= -1 - 1e-9
    assert np.min(plain.evaluate(pts)) < -1  # without the objective nothing bounds B below
    # The "lower" identity is part of the check: dropping it fails.
    import dataclasses

    cut = dataclasses.replace(vol.solution, sos=tuple(c for c in vol.solution.sos if c.condition != "lower"))
    assert not check_barrier(cut).ok


def test_sampled_lp_test_is_necessary_and_settles_a_hopeless_case():
    """x' = 1 carries X0 straight into Xu: no barrier exists, and the LP proves it on samples;
    the Prajna example, which has one, passes the test."""
    from uavcert.parse import parse_polynomial as P
    from uavcert.precheck import sampled_feasibility
    from uavcert.problem import BarrierProblem

    v = ("x", "y")
    rng = np.random.default_rng(0)

    def disc(cx, cy, r, n):
        t = rng.uniform(0, 2 * np.pi, n)
        rad = r * np.sqrt(rng.uniform(0, 1, n))
        return np.column_stack([cx + rad * np.cos(t), cy + rad * np.sin(t)])

    hopeless = BarrierProblem(variables=v, field=(P("1", v), P("0", v)), initial=(P("0.01 - x^2 - y^2", v),),
                              unsafe=(P("0.01 - (x-1)^2 - y^2", v),), domain=((P("4-x^2", v), P("4-y^2", v)),))
    pts = {"initial": disc(0, 0, 0.1, 500), "unsafe": disc(1, 0, 0.1, 500), "domain": rng.uniform(-2, 2, (2000, 2))}
    assert not sampled_feasibility(hopeless, pts).feasible_on_samples
    # The same sets with the field given at the samples instead: x' = -1 flies X0 away from
    # Xu, and B = x - 1/2 separates them (B <= -0.4 on X0, >= 0.4 on Xu, dB/dt = -1).
    away = np.tile([-1.0, 0.0], (len(pts["domain"]), 1))
    assert sampled_feasibility(hopeless, pts, field_values=away).feasible_on_samples
    # Given as values, the problem's own field x' = 1 gives the same verdict as the polynomials.
    assert not sampled_feasibility(hopeless, pts, field_values=-away).feasible_on_samples
    with pytest.raises(ValueError, match="field_values"):
        sampled_feasibility(hopeless, pts, field_values=away[:10])
    # An LP stopped by its time limit rules nothing out.
    cut = sampled_feasibility(hopeless, pts, time_limit=1e-9)
    assert not cut.settled and cut.feasible_on_samples and np.isnan(cut.margin)
    prajna = BarrierProblem(
        variables=v, field=(P("y", v), P("-x + x^3/3 - y", v)), initial=(P("0.25 - (x - 1.5)^2 - y^2", v),),
        unsafe=(P("0.16 - (x + 1)^2 - (y + 1)^2", v),), domain=((P("9 - x^2", v), P("9 - y^2", v)),),
        derivative_rate=0.1,
    )
    pts = {"initial": disc(1.5, 0, 0.5, 500), "unsafe": disc(-1, -1, 0.4, 500), "domain": rng.uniform(-3, 3, (2000, 2))}
    test = sampled_feasibility(prajna, pts)
    assert test.feasible_on_samples and test.margin > 0


# ----------------------------------------------------------------------------- the bilinear alternation


def _prajna_flow(z, steps=1500, dt=0.01):
    """RK4 of the Prajna field from ``z``; yields (states, alive) after each step (alive: still in the box)."""
    f = lambda s: np.column_stack([s[:, 1], -s[:, 0] + s[:, 0] ** 3 / 3 - s[:, 1]])  # noqa: E731
    alive = np.ones(len(z), dtype=bool)
    for _ in range(steps):
        k1 = f(z)
        k2 = f(z + dt / 2 * k1)
        k3 = f(z + dt / 2 * k2)
        k4 = f(z + dt * k3)
        z = np.where(alive[:, None], z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), z)
        alive &= np.all(np.abs(z) <= 3.0, axis=1)
        yield z, alive


def test_signed_rate_finds_no_barrier_where_xu_is_reached():
    """x' = x on [-2, 2]: the state x = 0.5 of X0 = [-0.5, 0.5] flies into Xu = [0.8, 1], so no
    barrier exists; allowing growth (dB/dt <= B, rate -1) must not make one appear."""
    prob = BarrierProblem.from_expressions(
        variables=("x",), field=("x",), initial=("0.25 - x^2",), unsafe=("(x - 0.8) * (1 - x)",),
        domain=(("4 - x^2",),), degree=4, derivative_rate=-1.0,
    )
    assert search_barrier(prob, "csdp").status is not SearchStatus.FOUND


def test_multiplier_form_finds_what_the_convex_form_cannot():
    """x' = x (x - 1): 0 is stable, 1 an unstable equilibrium; Xu = [1.5, 2] is reached from (1, 1.5].

    The truly safe part of [-2, 2] is [-2, 1]. With dB/dt <= -r B for a constant r of either
    sign, the strict Gram margin makes the program infeasible at one of the two equilibria
    (dB/dt = 0 there; B(0) <= 0 needs r > 0, B(1) >= 1 needs r < 0). With dB/dt <= L B and the
    sign-changing multiplier L = 2x - 1 it is solvable, and the certified set lies in [-2, 1].
    """
    from uavcert.check import check_barrier
    from uavcert.exact import exact_check_barrier
    from uavcert.sets import exact_problem_sets

    kw = dict(variables=("x",), field=("x^2 - x",), initial=("0.25 - x^2",), unsafe=("(x - 1.5) * (2 - x)",),
              domain=(("4 - x^2",),), degree=4)
    for rate in (0.0, 1.0, -1.0):
        prob = BarrierProblem.from_expressions(**kw, derivative_rate=rate)
        assert search_barrier(prob, "csdp").status is not SearchStatus.FOUND, rate
    prob = BarrierProblem.from_expressions(**kw, derivative_multiplier=parse_polynomial("2*x - 1", ("x",)))
    sol = search_barrier(prob, "clarabel")
    assert sol.status is SearchStatus.FOUND, sol.solver_status
    xs = np.linspace(-2, 2, 4001)[:, None]
    chk = check_barrier(sol, {"initial": xs[np.abs(xs[:, 0]) <= 0.5], "unsafe": xs[xs[:, 0] >= 1.5], "domain": xs})
    assert chk.ok, chk.reasons
    assert exact_check_barrier(sol, exact_problem_sets(sol.problem)).ok
    certified = xs[sol.evaluate(xs) <= 0, 0]
    assert certified.min() < -0.5 and certified.max() < 1.0  # inside the closed-form safe set [-2, 1]
    # A wrong multiplier in the check (L = 0) makes the same SOS data fail.
    wrong = dataclasses.replace(sol, problem=dataclasses.replace(sol.problem, derivative_multiplier=None))
    assert not check_barrier(wrong, {"domain": xs}).ok


def test_alternation_grows_the_certified_set_and_stays_sound():
    """Prajna's example: the alternation enlarges {B <= 0}; simulated trajectories from the new set stay safe."""
    from uavcert.barrier import alternate_barrier, search_multiplier
    from uavcert.check import check_barrier
    from uavcert.exact import exact_check_barrier
    from uavcert.sets import exact_problem_sets

    prob = prajna_problem()
    pts = np.random.default_rng(3).uniform(-3, 3, size=(20000, 2))
    first = search_barrier(prob)
    alt = alternate_barrier(prob, pts, rounds=3, multiplier_degree=2)
    assert len(alt.volumes) >= 2 and alt.volumes[0] == pytest.approx(np.mean(first.evaluate(pts) <= 0), abs=0.02)
    best = alt.solution
    vol = float(np.mean(best.evaluate(pts) <= 0))
    assert vol == max(alt.volumes) and vol > 1.2 * alt.volumes[0], alt.volumes
    assert best.problem.derivative_multiplier is not None
    dom = _grid(-3.0, 3.0)
    chk = check_barrier(best, {"initial": _disk((1.5, 0.0), 0.5), "unsafe": _disk((-1.0, -1.0), 0.4), "domain": dom})
    assert chk.ok, chk.reasons
    assert exact_check_barrier(best, exact_problem_sets(best.problem)).ok
    # A brute-force reference: trajectories from the certified set keep B <= 0 and miss Xu in the box.
    z = pts[best.evaluate(pts) <= 0][:400]
    for states, alive in _prajna_flow(z):
        assert np.all(best.evaluate(states[alive]) <= 1e-9)
        assert not np.any(((states[alive] - [-1.0, -1.0]) ** 2).sum(axis=1) <= 0.16)
    # The multiplier step on the convex solution finds slack (L = 0 is feasible there).
    mult, slack, status = search_multiplier(prob, first.barrier, 2)
    assert mult is not None and slack > 0, status
