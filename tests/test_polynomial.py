"""Polynomials: monomial enumeration, Vandermonde, calculus and arithmetic, normalisation."""

from __future__ import annotations

import itertools
import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uavcert.polynomial import Normalization, Polynomial, gradient_vandermonde, monomial_exponents, vandermonde


def _random_poly(rng: np.random.Generator, n_vars: int, degree: int, n_terms: int) -> Polynomial:
    mons = monomial_exponents(n_vars, degree)
    pick = rng.choice(len(mons), size=min(n_terms, len(mons)), replace=False)
    return Polynomial(mons[pick], rng.normal(size=len(pick)))


def _direct_eval(p: Polynomial, z: np.ndarray) -> np.ndarray:
    """Sum of c * prod z_k ** a_k, one term and one point at a time, with Python floats."""
    out = []
    for point in z.tolist():
        total = 0.0
        for row, c in zip(p.monomials.tolist(), p.coefficients.tolist()):
            term = c
            for zk, ak in zip(point, row):
                term *= zk**ak
            total += term
        out.append(total)
    return np.array(out)


# ------------------------------------------------------------------ monomial_exponents


@pytest.mark.parametrize("n_vars", [1, 2, 3, 4])
@pytest.mark.parametrize("degree", [0, 1, 2, 3, 5])
def test_monomial_count_is_binomial(n_vars, degree):
    mons = monomial_exponents(n_vars, degree)
    assert mons.shape == (math.comb(n_vars + degree, degree), n_vars)
    # All distinct, non-negative, of total degree <= degree.
    assert len({tuple(r) for r in mons.tolist()}) == len(mons)
    assert np.all(mons >= 0)
    assert np.all(mons.sum(axis=1) <= degree)
    # Every exponent vector of degree <= d appears (brute-force enumeration).
    want = {e for e in itertools.product(range(degree + 1), repeat=n_vars) if sum(e) <= degree}
    assert {tuple(r) for r in mons.tolist()} == want


@pytest.mark.parametrize("n_vars,degree,min_degree", [(3, 4, 2), (2, 3, 3), (4, 2, 1)])
def test_monomial_min_degree(n_vars, degree, min_degree):
    mons = monomial_exponents(n_vars, degree, min_degree)
    want = math.comb(n_vars + degree, degree) - math.comb(n_vars + min_degree - 1, min_degree - 1)
    assert len(mons) == want
    assert np.all(mons.sum(axis=1) >= min_degree)


def test_monomials_are_graded():
    mons = monomial_exponents(3, 4)
    deg = mons.sum(axis=1)
    assert np.all(np.diff(deg) >= 0)
    assert mons[0].tolist() == [0, 0, 0]
    assert monomial_exponents(2, 2).tolist() == [[0, 0], [1, 0], [0, 1], [2, 0], [1, 1], [0, 2]]


def test_monomial_exponents_rejects_negative():
    with pytest.raises(ValueError):
        monomial_exponents(2, -1)


# ------------------------------------------------------------------ vandermonde


def test_vandermonde_against_direct_powers(rng):
    z = rng.uniform(-1.5, 1.5, size=(20, 3))
    z[0] = 0.0  # 0 ** 0 = 1
    mons = monomial_exponents(3, 5)
    v = vandermonde(z, mons)
    ref = np.array([[np.prod([zi**a for zi, a in zip(p, m)]) for m in mons.tolist()] for p in z.tolist()])
    np.testing.assert_allclose(v, ref, rtol=1e-13, atol=1e-15)
    assert v.shape == (20, len(mons))
    assert np.all(v[0, 1:] == 0.0) and v[0, 0] == 1.0


def test_gradient_vandermonde_against_central_differences(rng):
    z = rng.uniform(-1.2, 1.2, size=(15, 3))
    mons = monomial_exponents(3, 4)
    c = rng.normal(size=len(mons))
    h = 1e-6
    for j, g in enumerate(gradient_vandermonde(z, mons)):
        step = np.zeros(3)
        step[j] = h
        ref = (vandermonde(z + step, mons) @ c - vandermonde(z - step, mons) @ c) / (2 * h)
        np.testing.assert_allclose(g @ c, ref, rtol=1e-6, atol=1e-7)


def test_vandermonde_hand_values():
    assert vandermonde([[2.0, 3.0]], [[0, 0], [1, 0], [1, 2], [3, 1]]).tolist() == [[1.0, 2.0, 18.0, 24.0]]
    assert vandermonde([[-2.0]], [[0], [1], [2], [3]]).tolist() == [[1.0, -2.0, 4.0, -8.0]]


# ------------------------------------------------------------------ Polynomial


def test_evaluate_against_direct(rng):
    p = _random_poly(rng, 3, 4, 12)
    z = rng.uniform(-1, 1, size=(15, 3))
    np.testing.assert_allclose(p.evaluate(z), _direct_eval(p, z), rtol=1e-12, atol=1e-13)


def test_evaluate_hand():
    p = Polynomial.from_terms({(2, 0): 1.0, (0, 1): -3.0, (1, 1): 0.5})  # z0^2 - 3 z1 + z0 z1 / 2
    assert p.evaluate([[2.0, 1.0], [-1.0, 4.0]]).tolist() == [4.0 - 3.0 + 1.0, 1.0 - 12.0 - 2.0]
    assert p.degree == 2
    assert Polynomial.zero(2).degree == -1
    assert Polynomial.zero(2).evaluate([[1.0, 2.0]]).tolist() == [0.0]


@pytest.mark.parametrize("var", [0, 1, 2])
def test_derivative_against_finite_differences(rng, var):
    p = _random_poly(rng, 3, 4, 15)
    z = rng.uniform(-1, 1, size=(10, 3))
    h = 1e-5
    e = np.zeros(3)
    e[var] = h
    fd = (p.evaluate(z + e) - p.evaluate(z - e)) / (2 * h)  # error O(h^2) ~ 1e-10
    np.testing.assert_allclose(p.derivative(var).evaluate(z), fd, atol=1e-7)
    np.testing.assert_allclose(p.gradient(z)[:, var], fd, atol=1e-7)


def test_derivative_hand():
    p = Polynomial.from_terms({(3, 1): 2.0, (0, 2): 5.0, (0, 0): 7.0})  # 2 a^3 b + 5 b^2 + 7
    assert p.derivative(0).terms() == {(2, 1): 6.0}
    assert p.derivative(1).terms() == {(3, 0): 2.0, (0, 1): 10.0}
    assert Polynomial.constant(3.0, 2).derivative(0).evaluate([[1.0, 1.0]]).tolist() == [0.0]


def test_product_and_sum_against_factors(rng):
    p = _random_poly(rng, 3, 3, 8)
    q = _random_poly(rng, 3, 2, 6)
    z = rng.uniform(-1, 1, size=(25, 3))
    np.testing.assert_allclose((p * q).evaluate(z), p.evaluate(z) * q.evaluate(z), rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose((p + q).evaluate(z), p.evaluate(z) + q.evaluate(z), rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose((p - q).evaluate(z), p.evaluate(z) - q.evaluate(z), rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose((2.5 * p).evaluate(z), 2.5 * p.evaluate(z), rtol=1e-13)
    np.testing.assert_allclose((1.0 - p).evaluate(z), 1.0 - p.evaluate(z), rtol=1e-12, atol=1e-13)
    assert (p * q).degree == p.degree + q.degree


def test_product_hand():
    x = Polynomial.variable(0, 2)
    y = Polynomial.variable(1, 2)
    sq = (x + y) * (x - y)  # x^2 - y^2: the cross terms cancel exactly
    assert sq.terms() == {(2, 0): 1.0, (0, 2): -1.0}
    assert (x * Polynomial.zero(2)).degree == -1


def test_simplified_merges_repeats():
    p = Polynomial(np.array([[1, 0], [1, 0], [0, 1], [0, 1]]), np.array([1.0, 2.0, 3.0, -3.0]))
    assert p.simplified().terms() == {(1, 0): 3.0}


def test_dict_round_trip(rng):
    p = _random_poly(rng, 3, 3, 7)
    q = Polynomial.from_dict(p.to_dict())
    assert q.terms() == p.terms()


def test_polynomial_rejects_bad_shapes():
    with pytest.raises(ValueError):
        Polynomial(np.array([[1, 0]]), np.array([1.0, 2.0]))
    with pytest.raises(ValueError):
        Polynomial(np.array([[-1, 0]]), np.array([1.0]))


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, 3), st.integers(0, 3), st.floats(-3, 3)), min_size=1, max_size=6),
    st.tuples(st.floats(-2, 2), st.floats(-2, 2)),
)
def test_property_evaluate_matches_terms(terms, point):
    """Property: evaluating equals summing c * a^i * b^j over the (merged) terms."""
    d: dict[tuple[int, int], float] = {}
    for i, j, c in terms:
        d[(i, j)] = d.get((i, j), 0.0) + c
    p = Polynomial.from_terms(d)
    a, b = point
    want = sum(c * a**i * b**j for (i, j), c in d.items())
    got = float(p.evaluate([[a, b]])[0])
    assert got == pytest.approx(want, rel=1e-12, abs=1e-11)


# ------------------------------------------------------------------ Normalization


def test_normalization_round_trip(rng):
    nz = Normalization(center=np.array([0.0, 9.0, 0.0]), half_width=np.array([12.0, 21.0, 1.3]))
    s = rng.uniform([-12, -12, -1.3], [12, 30, 1.3], size=(50, 3))
    z = nz.to_z(s)
    np.testing.assert_allclose(z, (s - [0.0, 9.0, 0.0]) / [12.0, 21.0, 1.3], rtol=1e-15)
    assert np.all(np.abs(z) <= 1.0 + 1e-15)
    np.testing.assert_allclose(nz.from_z(z), s, rtol=1e-14, atol=1e-14)
    # The domain corners map to the corners of [-1, 1]^3.
    np.testing.assert_allclose(nz.to_z([[-12.0, -12.0, -1.3], [12.0, 30.0, 1.3]]), [[-1, -1, -1], [1, 1, 1]])
    # Rates scale by 1 / half_width.
    np.testing.assert_allclose(nz.rate_to_z([[12.0, 21.0, 1.3]]), [[1.0, 1.0, 1.0]])
    assert nz.to_dict() == {"center": [0.0, 9.0, 0.0], "half_width": [12.0, 21.0, 1.3]}


def test_normalization_rejects_bad_widths():
    with pytest.raises(ValueError):
        Normalization(center=np.zeros(3), half_width=np.array([1.0, 0.0, 1.0]))
    with pytest.raises(ValueError):
        Normalization(center=np.zeros(2), half_width=np.ones(3))


def test_to_text_hand():
    p = Polynomial.from_terms({(0, 0): -2.0, (1, 0): 1.0, (0, 2): -1.0, (1, 1): 3.25e-7})
    assert p.to_text(["x", "y"]) == "3.25e-07 x*y - y^2 + x - 2"
    assert p.to_text() == "3.25e-07 z0*z1 - z1^2 + z0 - 2"
    assert Polynomial.from_terms({(3,): -1.0}).to_text(["t"]) == "-t^3"
    assert Polynomial.zero(2).to_text() == "0" and Polynomial.from_terms({(1, 0): 1e-9}).to_text(digits=2) != "0"
    with pytest.raises(ValueError, match="2 names expected"):
        p.to_text(["x"])


def test_to_text_reads_back_as_the_same_polynomial(rng):
    """The text, parsed by the project's safe parser, evaluates as the polynomial (to the digits printed)."""
    from uavcert.parse import parse_polynomial

    mons = monomial_exponents(3, 4)
    p = Polynomial(mons, rng.normal(size=len(mons)))
    text = re.sub(r"(\d) ([a-c])", r"\1*\2", p.to_text(["a", "b", "c"], digits=17)).replace("^", "**")
    back = parse_polynomial(text, ("a", "b", "c"))
    pts = rng.uniform(-1, 1, size=(50, 3))
    np.testing.assert_allclose(back.evaluate(pts), p.evaluate(pts), rtol=1e-12, atol=1e-12)
