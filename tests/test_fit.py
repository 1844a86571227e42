"""Tests of uavcert.fit: known rational fields are recovered, q keeps its margin, the
closed-loop fit of the corridor is good, bad options are refused."""

from __future__ import annotations

import numpy as np
import pytest

from uavcert.errors import SolverError
from uavcert.fit import fit_closed_loop, fit_rational
from uavcert.model import FitOptions, RationalModel
from uavcert.polynomial import vandermonde
from uavcert.samples import sample_field
from uavcert.scenario import load_scenario
from uavcert.simulate import closed_loop_field, in_any_obstacle


def _true_q(z: np.ndarray) -> np.ndarray:
    return 1.0 + 0.5 * z[:, 0] ** 2 + 0.3 * z[:, 1] ** 2


def _true_p(z: np.ndarray) -> np.ndarray:
    z0, z1 = z[:, 0], z[:, 1]
    return np.stack([0.3 + z0 - 0.7 * z1**2 + 0.2 * z0 * z1, -1.0 + 0.4 * z1 + 0.9 * z0**2], axis=1)


def _ratio(p, q, z):
    return np.stack([pj.evaluate(z) for pj in p], axis=1) / q.evaluate(z)[:, None]


@pytest.fixture(scope="module")
def corridor():
    return load_scenario("corridor")


@pytest.mark.parametrize("solver", [None, "csdp"])
def test_recovers_known_rational_field(solver):
    rng = np.random.default_rng(1)
    z = rng.uniform(-1, 1, (600, 2))
    zdot = _true_p(z) / _true_q(z)[:, None]
    p, q, gram, basis, info = fit_rational(
        z, zdot, p_degree=2, q_degree=2, passes=2, q_margin=1e-3, solver=solver
    )
    fresh = rng.uniform(-1, 1, (2000, 2))
    truth = _true_p(fresh) / _true_q(fresh)[:, None]
    assert np.max(np.abs(_ratio(p, q, fresh) - truth)) < 1e-5
    # q itself is the true q normalised to mean 1 on the samples.
    scale = np.mean(_true_q(z))
    assert np.max(np.abs(q.evaluate(fresh) - _true_q(fresh) / scale)) < 1e-5
    assert info["fit_rms"][info["kept_pass"] - 1] < 1e-6


def _sos_q3(z: np.ndarray) -> np.ndarray:
    # Quadratic part [[0.6, 0.5], [0.5, 0.6]] in (z0, z2) is positive definite: q is SOS.
    z0, z1, z2 = z.T
    return 2.0 + z0 * z2 + 0.6 * z0**2 + 0.6 * z2**2 + 0.5 * z1**2


def test_recovers_known_rational_field_in_three_variables():
    rng = np.random.default_rng(2)
    z = rng.uniform(-1, 1, (800, 3))
    q_true = _sos_q3(z)
    zdot = np.stack([z[:, 0] - z[:, 1] * z[:, 2], np.ones(800), z[:, 2] ** 2], axis=1)
    zdot = zdot / q_true[:, None]
    p, q, *_ = fit_rational(z, zdot, p_degree=2, q_degree=2, passes=1, q_margin=1e-3)
    fresh = rng.uniform(-1, 1, (1000, 3))
    qf = _sos_q3(fresh)
    want = np.stack([fresh[:, 0] - fresh[:, 1] * fresh[:, 2], np.ones(1000), fresh[:, 2] ** 2], 1)
    assert np.max(np.abs(_ratio(p, q, fresh) - want / qf[:, None])) < 1e-5


def test_recovers_polynomial_field_with_constant_q():
    rng = np.random.default_rng(3)
    z = rng.uniform(-1, 1, (800, 3))

    def field(x):
        return np.stack(
            [x[:, 0] ** 3 - x[:, 1], 0.5 + x[:, 0] * x[:, 1] * x[:, 2], -x[:, 2] ** 2 + x[:, 0]],
            axis=1,
        )

    # q zdot - p = 0 forces q constant (q * a cubic would have degree 5 > p_degree = 3), but
    # Q >= q_margin I forces q >= q_margin (1 + |z|^2): q is constant only to the margin.
    fresh = rng.uniform(-1, 1, (1000, 3))
    for margin, tol in ((1e-7, 1e-5), (1e-3, 1e-2)):
        p, q, *_ = fit_rational(z, field(z), p_degree=3, q_degree=2, passes=2, q_margin=margin)
        err = np.max(np.abs(_ratio(p, q, fresh) - field(fresh)))
        assert err < tol
        assert np.max(np.abs(q.evaluate(fresh) - 1.0)) < 10 * margin
    assert err > 1e-5  # the margin's bias is visible at 1e-3
    # With q_degree = 0, q = 1 exactly and p is the least-squares polynomial.
    p, q, *_ = fit_rational(z, field(z), p_degree=3, q_degree=0, passes=1, q_margin=1e-3)
    assert np.max(np.abs(_ratio(p, q, fresh) - field(fresh))) < 1e-9
    assert q.evaluate(fresh) == pytest.approx(1.0)


def test_gram_matrix_reproduces_q_and_keeps_the_margin():
    # A step field: the best q wants to vanish on the step, so the margin is active.
    rng = np.random.default_rng(4)
    z = rng.uniform(-1, 1, (3000, 2))
    zdot = np.stack([np.sign(z[:, 0]), np.tanh(8 * z[:, 1])], axis=1)
    margin = 1e-3
    p, q, gram, basis, info = fit_rational(
        z, zdot, p_degree=5, q_degree=4, passes=3, q_margin=margin
    )
    assert basis.shape == (6, 2) and gram.shape == (6, 6)
    np.testing.assert_array_equal(gram, gram.T)
    assert np.linalg.eigvalsh(gram).min() >= margin * (1 - 1e-6)
    pts = rng.uniform(-1.5, 1.5, (5000, 2))  # also outside the box: b^T Q b is global
    b = vandermonde(pts, basis)
    gram_value = np.einsum("ni,ij,nj->n", b, gram, b)
    np.testing.assert_allclose(q.evaluate(pts), gram_value, rtol=1e-9, atol=1e-12)
    dense = rng.uniform(-1, 1, (200_000, 2))
    assert q.evaluate(dense).min() >= margin * (1 - 1e-6)
    assert np.mean(q.evaluate(z)) == pytest.approx(1.0, abs=1e-6)
    # The margin is really what holds q up: a larger margin gives a larger minimum.
    q2 = fit_rational(z, zdot, p_degree=5, q_degree=4, passes=3, q_margin=1e-2)[1]
    assert q2.evaluate(dense).min() >= 1e-2 * (1 - 1e-6)
    assert q.evaluate(dense).min() < 1e-2


def test_weights_select_the_samples_fitted():
    # Two different fields on the two halves; zero weight on one half ignores it.
    rng = np.random.default_rng(5)
    z = rng.uniform(-1, 1, (1000, 1))
    left = z[:, 0] < 0
    right = 5.0 * z[:, 0] ** 2 / (1.0 + z[:, 0] ** 2)
    zdot = np.where(left, 1.0 + z[:, 0], right)[:, None]
    p, q, *_ = fit_rational(
        z, zdot, p_degree=2, q_degree=2, passes=1, q_margin=1e-3, weights=(~left).astype(float)
    )
    fresh = np.linspace(0.05, 1, 50)[:, None]
    want = 5.0 * fresh[:, 0] ** 2 / (1.0 + fresh[:, 0] ** 2)
    assert np.max(np.abs(_ratio(p, q, fresh)[:, 0] - want)) < 1e-5
    # With all weights equal the left half spoils the fit.
    p, q, *_ = fit_rational(z, zdot, p_degree=2, q_degree=2, passes=1, q_margin=1e-3)
    assert np.max(np.abs(_ratio(p, q, fresh)[:, 0] - want)) > 1e-2


def test_sample_field_is_uniform_outside_obstacles_and_seeded():
    s = load_scenario("forest3")
    states, ds = sample_field(s, 3000, seed=7)
    assert states.shape == ds.shape == (3000, 3)
    assert not np.any(in_any_obstacle(s, states))
    assert np.all(s.domain.contains(states))
    np.testing.assert_array_equal(ds, closed_loop_field(s, states))
    again, _ = sample_field(s, 3000, seed=7)
    np.testing.assert_array_equal(states, again)
    other, _ = sample_field(s, 3000, seed=8)
    assert not np.array_equal(states, other)
    # Uniform on the box: the mean of each coordinate is near the box centre.
    spread = (states - s.domain.center) / s.domain.half_width
    assert np.all(np.abs(spread[:, 2].mean()) < 0.1)
    assert np.all(spread.min(axis=0) < -0.95) and np.all(spread.max(axis=0) > 0.95)


@pytest.fixture(scope="module")
def corridor_fit(corridor):
    return fit_closed_loop(corridor, FitOptions(samples=3000, holdout=3000))


def test_fit_closed_loop_corridor_quality(corridor, corridor_fit):
    model, report = corridor_fit
    assert isinstance(model, RationalModel)
    # Measured: errors/signal about (0.009, 0.033, 0.042) over seeds 0-3.
    ratio = report.rms / report.signal_rms
    assert ratio[2] < 0.10, report.rms
    assert ratio[0] < 0.03 and ratio[1] < 0.08, report.rms
    assert report.signal_rms[2] > 5.0  # the walls do turn the aircraft
    assert report.q_min_sampled >= 1e-3 * (1 - 1e-6)
    assert np.linalg.eigvalsh(model.q_gram).min() >= 1e-3 * (1 - 1e-6)
    assert report.solver == "Clarabel" and "kSolutionFound" in report.solver_status
    assert [b["lo"] for b in report.bands] == [0.0, 1.0, 3.0]
    assert report.bands[-1]["hi"] == np.inf
    assert sum(b["n"] for b in report.bands) == report.holdout == 3000
    # The rational model beats a pure polynomial of the same numerator degree on psi'.
    _, poly = fit_closed_loop(corridor, FitOptions(samples=3000, holdout=3000, q_degree=0))
    assert report.rms[2] < 0.6 * poly.rms[2]


def test_model_field_is_rate_in_physical_units(corridor, corridor_fit):
    model, _ = corridor_fit
    rng = np.random.default_rng(0)
    s = corridor.domain.sample(rng, 50)
    z = model.normalization.to_z(s)
    np.testing.assert_allclose(model.field(s), model.rate(z) * corridor.domain.half_width)
    one = np.array([model.field(s[i : i + 1])[0] for i in range(5)])
    np.testing.assert_allclose(one, model.field(s[:5]))
    d = model.to_dict()
    assert len(d["p"]) == 3 and set(d["q"]) == {"monomials", "coefficients"}


@pytest.mark.parametrize(
    "kwargs",
    [
        {"q_degree": 3},
        {"q_degree": -2},
        {"p_degree": -1},
        {"p_degree": 2.0},
        {"passes": 0},
        {"q_margin": 0.0},
        {"q_margin": 1.0},
        {"q_margin": float("nan")},
        {"solver": "gurobi"},
        {"samples": 0},
        {"holdout": 0},
        {"seed": -1},
        {"band_edges": (3.0, 1.0)},
        {"band_edges": (0.0, 1.0)},
        {"band_edges": (1.0, float("inf"))},
        {"component_weights": (0.0, 0.0, 0.0)},
        {"component_weights": (1.0, 1.0)},
        {"component_weights": (1.0, -1.0, 1.0)},
    ],
)
def test_options_validation(kwargs):
    with pytest.raises(ValueError):
        FitOptions(**kwargs)


def test_fit_rational_rejects_bad_input():
    z = np.zeros((100, 2))
    good = dict(p_degree=2, q_degree=2, passes=1, q_margin=1e-3)
    with pytest.raises(ValueError, match="both be"):
        fit_rational(z, np.zeros((100, 3)), **good)
    with pytest.raises(ValueError, match="weights"):
        fit_rational(z, z, weights=-np.ones(100), **good)
    with pytest.raises(ValueError, match="too few"):
        fit_rational(z[:5], z[:5], **good)
    with pytest.raises(ValueError, match="finite"):
        fit_rational(np.full((100, 2), np.nan), z, **good)
    zr = np.random.default_rng(0).uniform(-1, 1, (100, 2))  # mean |b|^2 about 1 + 2/3
    with pytest.raises(ValueError, match="q_margin 0.9 is infeasible"):
        fit_rational(zr, zr, p_degree=2, q_degree=2, passes=1, q_margin=0.9)


def test_unusable_solver_raises_solver_error():
    from pydrake.solvers import MosekSolver

    if MosekSolver().available() and MosekSolver().enabled():
        pytest.skip("MOSEK is licensed here")
    rng = np.random.default_rng(0)
    z = rng.uniform(-1, 1, (100, 1))
    with pytest.raises(SolverError, match="mosek"):
        fit_rational(z, z, p_degree=1, q_degree=2, passes=1, q_margin=1e-3, solver="mosek")
