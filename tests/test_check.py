"""The independent checker: known SOS identities pass, near misses fail."""

import numpy as np
import pytest

from uavcert.check import check_gram_identity, check_positive, gram_polynomial
from uavcert.polynomial import Polynomial, monomial_exponents


def _random_sos(rng, k=3, half=2, eps=0.1):
    basis = monomial_exponents(k, half)
    a = rng.normal(size=(len(basis), len(basis)))
    gram = a @ a.T + eps * np.eye(len(basis))
    return gram_polynomial(gram, basis), gram, basis


def test_gram_polynomial_matches_quadratic_form():
    rng = np.random.default_rng(0)
    poly, gram, basis = _random_sos(rng)
    z = rng.uniform(-1, 1, size=(50, 3))
    m = np.prod(z[:, None, :] ** basis[None, :, :], axis=2)  # (50, b)
    expected = np.einsum("ni,ij,nj->n", m, gram, m)
    assert np.allclose(poly.evaluate(z), expected, rtol=1e-12, atol=1e-10)


def test_known_sos_passes_and_reports_eigenvalue():
    rng = np.random.default_rng(1)
    poly, gram, basis = _random_sos(rng)
    chk = check_gram_identity("t", poly, gram, basis)
    assert chk.ok
    assert chk.min_eigenvalue == pytest.approx(np.linalg.eigvalsh(gram)[0])


def test_motzkin_like_non_sos_fails():
    # x^2 + y^2 - 3xy... a hand example: 1 - z^2 is not SOS; any Gram "proof" must fail.
    lhs = Polynomial.from_terms({(0,): 1.0, (2,): -1.0})
    basis = np.array([[0], [1]])
    for gram in (np.diag([1.0, -1.0]), np.diag([1.0, 0.0]), np.eye(2)):
        assert not check_gram_identity("t", lhs, gram, basis).ok


def test_nudged_coefficient_beyond_margin_fails_small_one_passes():
    # (1 + z)^2 + 0.5 = 1.5 + 2z + z^2 with Gram [[1.5, 1], [1, 1]], lambda_min ~ 0.219.
    basis = np.array([[0], [1]])
    gram = np.array([[1.5, 1.0], [1.0, 1.0]])
    lam = np.linalg.eigvalsh(gram)[0]
    exact = Polynomial.from_terms({(0,): 1.5, (1,): 2.0, (2,): 1.0})
    assert check_gram_identity("t", exact, gram, basis).ok
    # A residual r on z^2 (one Gram pair) needs ||E||_F = |r|: fails once |r| > lambda_min.
    assert check_gram_identity("t", exact + Polynomial.from_terms({(2,): 0.9 * lam}), gram, basis).ok
    assert not check_gram_identity("t", exact + Polynomial.from_terms({(2,): 1.1 * lam}), gram, basis).ok
    # z^3 cannot be carried by any Gram entry of the basis {1, z}.
    assert not check_gram_identity("t", exact + Polynomial.from_terms({(3,): 1e-12}), gram, basis).ok


def test_rounded_solution_with_no_margin_fails():
    # z^2 - 2z + 1 = (z - 1)^2: Gram [[1, -1], [-1, 1]] is singular (no margin); rounding breaks it.
    basis = np.array([[0], [1]])
    gram = np.array([[1.0, -1.0], [-1.0, 1.0]])
    poly = Polynomial.from_terms({(0,): 1.0, (1,): -2.0, (2,): 1.0})
    assert not check_gram_identity("t", poly, gram, basis).ok


def test_check_positive_lower_bound():
    basis = np.array([[0, 0], [1, 0], [0, 1]])
    gram = np.diag([0.5, 1.0, 2.0])
    q = gram_polynomial(gram, basis)  # 0.5 + x^2 + 2 y^2 >= 0.5
    chk, rep = check_positive("q", q, gram, basis, np.random.default_rng(0).uniform(-1, 1, (100, 2)))
    assert chk.ok and rep["ok"]
    assert rep["lower_bound"] == pytest.approx(0.5)
    assert rep["min"] >= 0.5
    # Without the constant monomial, positivity at the origin is not proved.
    basis2 = np.array([[1, 0], [0, 1]])
    q2 = gram_polynomial(np.eye(2), basis2)
    _, rep2 = check_positive("q", q2, np.eye(2), basis2)
    assert not rep2["ok"]
