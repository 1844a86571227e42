"""Fit a rational model ``dz/dt = p(z) / q(z)`` of the closed loop, with ``q`` SOS-positive.

The seed paper (section IV-A) replaces the discontinuous closed loop by its best smooth
approximation: ``p`` a vector of polynomials, ``q`` one sums-of-squares polynomial, the
coefficients minimising ``sum_i (q(z_i) zdot_i - p(z_i))^2`` over sampled states.

How the fit is posed here:

- ``q = b(z)^T Q b(z)`` with ``b`` all monomials of degree ``<= q_degree / 2`` and
  ``Q >= q_margin * I``. Since ``b`` contains the monomial 1, ``q(z) >= q_margin`` for
  *every* real ``z``, whatever the solver's tolerance (only the eigenvalues of ``Q`` matter,
  and those are checked and, if need be, clipped after the solve).
- ``p = q = 0`` is ruled out by the linear normalisation ``mean_i q(z_i) = 1``.
- For fixed ``q`` the best ``p`` is a weighted least-squares projection, so ``p`` is
  eliminated in closed form: the cost becomes ``|F c_q|^2`` with ``c_q`` the coefficients of
  ``q`` and ``F`` a small triangular factor (one row per monomial of ``q``), obtained by QR
  from the samples. The SDP then has only the entries of ``Q`` and one second-order cone,
  whatever the number of samples.
- Sanathanan-Koerner re-weighting: pass ``k + 1`` uses weights ``w_i / q_k(z_i)^2``, so that
  the minimised quantity approaches the error of ``p/q`` itself rather than of ``q zdot - p``.
- After each pass, ``p`` is refitted for that pass's ``q`` to minimise the error of ``p/q``
  itself (linear in ``p`` for fixed ``q``), and the pass with the smallest such error is
  kept: on the built-in scenarios re-weighting does not lower it monotonically.

Nothing here verifies anything: this module fits and reports fit errors.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uavcert._sos import make_solver, solver_status_name
from uavcert.errors import SolverError
from uavcert.geometry import distance_to_polygon
from uavcert.model import FitOptions, FitReport, RationalModel, _check_degrees
from uavcert.polynomial import Normalization, Polynomial, monomial_exponents, vandermonde
from uavcert.samples import sample_field, trig_interpolant
from uavcert.scenario import Scenario
from uavcert.simulate import closed_loop_field, in_any_obstacle

__all__ = [
    "fit_rational",
    "fit_closed_loop",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


_Q_CHECK_SAMPLES = 100_000  # random points of [-1, 1]^k on which q_min_sampled is taken
_Q_CHECK_GRID = 11  # plus a regular grid with this many points per axis (k <= 4)




def _gram_map(basis: IntArray, monomials: IntArray) -> tuple[IntArray, IntArray, FloatArray]:
    """Upper-triangle index pairs of a Gram matrix and their map to polynomial coefficients.

    Returns ``(rows, cols, A)`` with ``A[m, t]`` the coefficient of ``z^monomials[m]`` in
    ``b^T Q b`` per unit of ``Q[rows[t], cols[t]]`` (1 on the diagonal, 2 off it).
    """
    rows, cols = np.triu_indices(basis.shape[0])
    sums = basis[rows] + basis[cols]
    index = {tuple(m): i for i, m in enumerate(monomials.tolist())}
    a = np.zeros((monomials.shape[0], rows.size))
    for t, m in enumerate(sums.tolist()):
        a[index[tuple(m)], t] += 1.0 if rows[t] == cols[t] else 2.0
    return rows, cols, a


def _solve_gram(
    f: FloatArray,
    a: FloatArray,
    rows: IntArray,
    cols: IntArray,
    nb: int,
    g_mean: FloatArray,
    q_margin: float,
    solver: Any,
) -> tuple[FloatArray, str]:
    """Minimise ``|F A s|`` over ``Q = q_margin I + S``, ``S >= 0``, ``<Q, G> = 1``.

    ``s`` are the upper-triangle entries of ``Q``; ``G`` is the sample mean of ``b b^T``.
    Returns ``(Q, status text)``.
    """
    from pydrake.solvers import MathematicalProgram

    prog = MathematicalProgram()
    s_mat = prog.NewSymmetricContinuousVariables(nb, "S")
    t = prog.NewContinuousVariables(1, "t")
    prog.AddPositiveSemidefiniteConstraint(s_mat)
    s_vars = np.array([s_mat[i, j] for i, j in zip(rows, cols)])
    # <Q, G> = sum_t s_t * G[r, c] * (1 or 2) = 1, with Q = q_margin I + S.
    mult = np.where(rows == cols, 1.0, 2.0)
    g_row = g_mean[rows, cols] * mult
    prog.AddLinearEqualityConstraint(
        g_row[None, :], np.array([1.0 - q_margin * float(np.trace(g_mean))]), s_vars
    )
    # Cost t >= |F (c0 + A s)|, c0 = coefficients of q_margin * |b|^2.
    diag = np.zeros(rows.size)
    diag[rows == cols] = q_margin
    c0 = a @ diag
    fa = f @ a
    r = fa.shape[0]
    lhs = np.zeros((r + 1, rows.size + 1))
    lhs[0, 0] = 1.0
    lhs[1:, 1:] = fa
    rhs = np.concatenate([[0.0], f @ c0])
    prog.AddLorentzConeConstraint(lhs, rhs, np.concatenate([t, s_vars]))
    prog.AddLinearCost(np.array([1.0]), 0.0, t)
    result = solver.Solve(prog)
    status = solver_status_name(result)
    if not result.is_success():
        raise SolverError(
            f"fit of q: solver {solver.solver_id().name()} failed with status {status}"
        )
    s_val = result.GetSolution(s_mat)
    q = q_margin * np.eye(nb) + 0.5 * (s_val + s_val.T)
    # The solver's S may be PSD only to its tolerance: clip so that Q >= q_margin I holds.
    lam, vec = np.linalg.eigh(q - q_margin * np.eye(nb))
    if lam.min() < 0:
        q = q_margin * np.eye(nb) + (vec * np.maximum(lam, 0.0)) @ vec.T
    return 0.5 * (q + q.T), status


def _fit_inputs(
    z: ArrayLike,
    zdot: ArrayLike,
    weights: ArrayLike | None,
    component_weights: ArrayLike | None,
    invariant_variables: tuple[int, ...],
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, list[int]]:
    """The checked inputs of :func:`fit_rational`: ``z``, ``zdot``, weights, component weights, present variables."""
    zz = np.asarray(z, dtype=float)
    zd = np.asarray(zdot, dtype=float)
    if zz.ndim != 2 or zd.shape != zz.shape:
        raise ValueError(f"z and zdot must both be (n, k); got {zz.shape} and {zd.shape}")
    n, k = zz.shape
    if not (np.all(np.isfinite(zz)) and np.all(np.isfinite(zd))):
        raise ValueError("z and zdot must be finite")
    w0 = np.ones(n) if weights is None else np.asarray(weights, dtype=float).reshape(-1)
    if w0.shape != (n,) or np.any(~np.isfinite(w0)) or np.any(w0 < 0) or not np.any(w0 > 0):
        raise ValueError(f"weights must be ({n},), finite, >= 0 and not all zero")
    cw = np.ones(k) if component_weights is None else np.asarray(component_weights, dtype=float)
    if cw.shape != (k,) or np.any(~np.isfinite(cw)) or np.any(cw < 0) or not np.any(cw > 0):
        raise ValueError(f"component_weights must be ({k},), finite, >= 0 and not all zero")
    inv = tuple(sorted({int(i) for i in invariant_variables}))
    if any(not 0 <= i < k for i in inv) or len(inv) >= k:
        raise ValueError(f"invariant_variables must be fewer than {k} indices in [0, {k}), got {invariant_variables!r}")
    return zz, zd, w0, cw, [j for j in range(k) if j not in inv]


def _q_cost_factor(
    vp_s: FloatArray, vq_s: FloatArray, q_scale: FloatArray, zd: FloatArray, w: FloatArray, sqrt_cw: FloatArray
) -> FloatArray:
    """``F`` with ``|F c_q|^2`` the pass's weighted cost, ``p`` eliminated (scaled to norm 1)."""
    sw = np.sqrt(w)[:, None]
    qp, _r = np.linalg.qr(sw * vp_s)
    # Residual of sw * zdot_j * vq after projecting out the span of sw * vp, per j:
    # min over p of the weighted cost is |F c_q|^2 with F the R factor of the stack.
    stacked = []
    for j in range(zd.shape[1]):
        x = (sqrt_cw[j] * sw) * zd[:, j : j + 1] * vq_s
        stacked.append(x - qp @ (qp.T @ x))
    # numpy's stubs type mode="r" as the (Q, R) pair; it returns R alone.
    r_fac: FloatArray = np.linalg.qr(np.concatenate(stacked), mode="r")  # type: ignore[assignment]
    f = r_fac * q_scale[None, :]  # acts on unscaled q coefficients (vq_s = vq / q_scale)
    norm = np.linalg.norm(f, 2)
    return f / (norm if norm > 0 else 1.0)


def fit_rational(
    z: ArrayLike,
    zdot: ArrayLike,
    *,
    p_degree: int,
    q_degree: int,
    passes: int,
    q_margin: float,
    weights: ArrayLike | None = None,
    component_weights: ArrayLike | None = None,
    solver: str | None = None,
    invariant_variables: tuple[int, ...] = (),
) -> tuple[tuple[Polynomial, ...], Polynomial, FloatArray, IntArray, dict[str, Any]]:
    """Fit ``zdot ~ p(z) / q(z)`` with one SOS denominator ``q``, in any dimension ``k``.

    Each pass minimises ``sum_i w_i sum_j c_j (q(z_i) zdot_ij - p_j(z_i))^2`` subject to
    ``q = b^T Q b``, ``Q >= q_margin I`` and ``mean_i q(z_i) = 1`` (an SDP with one
    second-order cone; ``p`` is eliminated by least squares first). Pass ``k + 1``
    re-weights with ``w_i / q_k(z_i)^2`` (Sanathanan-Koerner). After each pass's ``q``,
    ``p`` is refitted to minimise the error of the ratio itself,
    ``sum_i w_i (p_j(z_i) / q(z_i) - zdot_ij)^2`` (linear in ``p`` for fixed ``q``), and the
    pass with the smallest ``sum_j c_j`` of that error is returned: re-weighting does not
    always lower it.

    Parameters
    ----------
    z
        ``(n, k)`` points (best scaled to about ``[-1, 1]^k``).
    zdot
        ``(n, k)`` values to fit.
    p_degree, q_degree
        Total degrees of ``p_j`` and of ``q`` (even).
    passes
        Number of weighted solves (>= 1).
    q_margin
        Lower bound on the eigenvalues of ``Q``; then ``q(z) >= q_margin`` for all ``z``.
    weights
        ``(n,)`` non-negative sample weights ``w_i``; None for all ones.
    component_weights
        ``(k,)`` non-negative weights ``c_j`` of the components; None for all ones.
    solver
        ``"clarabel"`` (None), ``"scs"``, ``"csdp"`` or ``"mosek"``.
    invariant_variables
        Indices of variables that ``p`` and ``q`` leave out (a sparse basis: monomials in
        the other variables only), for a field known not to depend on them.

    Returns
    -------
    p : tuple of Polynomial
        ``k`` numerators.
    q : Polynomial
        Denominator, coefficients ``b^T Q b`` of the returned ``Q``.
    q_gram : ndarray
        ``(nb, nb)`` Gram matrix ``Q``.
    q_basis : ndarray
        ``(nb, k)`` exponents of ``b``.
    info : dict
        ``solver``, ``solver_status`` (last pass), ``passes``, ``seconds`` (solver time
        summed), ``weighted_rms`` (per pass: root of the pass's own weighted
        ``sum_j c_j (q zdot_j - p_j)^2``, mean over samples), ``fit_rms`` (per pass: root
        of the mean ``w``-weighted ``sum_j c_j (p_j/q - zdot_j)^2``), ``kept_pass``
        (1-based index of the pass returned).

    Raises
    ------
    SolverError
        If the solver is unusable or a solve fails (the message has its status).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> z = rng.uniform(-1, 1, (400, 1))
    >>> p, q, Q, b, info = fit_rational(z, 2 * z / (1 + z**2), p_degree=1, q_degree=2,
    ...                                 passes=1, q_margin=1e-3)
    >>> zt = np.array([[0.3]])
    >>> round(float(p[0].evaluate(zt)[0] / q.evaluate(zt)[0]), 6)
    0.550459
    """
    _check_degrees(p_degree, q_degree, passes, q_margin, solver)
    zz, zd, w0, cw, present = _fit_inputs(z, zdot, weights, component_weights, invariant_variables)
    n, k = zz.shape
    sqrt_cw = np.sqrt(cw)
    p_mons = monomial_exponents(k, p_degree, variables=present)
    q_mons = monomial_exponents(k, q_degree, variables=present)
    basis = monomial_exponents(k, q_degree // 2, variables=present)
    nb = basis.shape[0]
    if n < p_mons.shape[0] + q_mons.shape[0]:
        raise ValueError(
            f"{n} samples are too few for {p_mons.shape[0]} + {q_mons.shape[0]} coefficients"
        )
    rows, cols, a_map = _gram_map(basis, q_mons)
    vp = vandermonde(zz, p_mons)
    vq = vandermonde(zz, q_mons)
    vb = vandermonde(zz, basis)
    g_mean = vb.T @ vb / n  # mean of b b^T: <Q, G> = mean q
    if q_margin * float(np.trace(g_mean)) >= 1.0:
        raise ValueError(
            f"q_margin {q_margin} is infeasible with mean q = 1: need q_margin < "
            f"{1.0 / float(np.trace(g_mean)):.3g} for these samples"
        )
    # Column scaling for conditioning (the fit is invariant to it).
    p_scale = np.sqrt(np.mean(vp**2, axis=0))
    p_scale[p_scale == 0] = 1.0
    vp_s = vp / p_scale
    q_scale = np.sqrt(np.mean(vq**2, axis=0))
    q_scale[q_scale == 0] = 1.0
    vq_s = vq / q_scale

    drake_solver = make_solver(solver)
    w = w0 / np.mean(w0)
    solve_seconds = 0.0
    status = ""
    weighted_rms: list[float] = []
    fit_rms: list[float] = []
    best: tuple[float, int, FloatArray, FloatArray, FloatArray] | None = None
    sw0 = np.sqrt(w0 / np.mean(w0))[:, None]
    for k_pass in range(passes):
        f = _q_cost_factor(vp_s, vq_s, q_scale, zd, w, sqrt_cw)
        t0 = time.perf_counter()
        q_gram, status = _solve_gram(f, a_map, rows, cols, nb, g_mean, q_margin, drake_solver)
        solve_seconds += time.perf_counter() - t0
        q_coef = a_map @ q_gram[rows, cols]
        qz = vq @ q_coef
        qmin = float(qz.min())
        if qmin <= 0:  # impossible with Q >= q_margin I; guards against a broken solve
            raise SolverError(f"fit of q: q <= 0 at a sample ({qmin:.3g}) after the solve")
        resid_lin = qz[:, None] * zd
        # Given q, p_j minimises sum_i w_i (p_j(z_i)/q(z_i) - zdot_ij)^2 exactly (linear in p).
        sol, *_ = np.linalg.lstsq(sw0 * vp_s / qz[:, None], sw0 * zd, rcond=None)
        p_coef = (sol / p_scale[:, None]).T
        pz = vp @ p_coef.T
        weighted_rms.append(
            float(np.sqrt(np.mean(w[:, None] * cw * (resid_lin - pz) ** 2) * k))
        )
        err = float(np.sqrt(np.mean(sw0**2 * cw * (pz / qz[:, None] - zd) ** 2) * k))
        fit_rms.append(err)
        if best is None or err < best[0]:
            best = (err, k_pass, q_gram, q_coef, p_coef)
        w = w0 / qz**2
        w = w / np.mean(w)
    assert best is not None
    _, kept, q_gram, q_coef, p_coef = best

    p = tuple(Polynomial(p_mons, p_coef[j]) for j in range(k))
    q = Polynomial(q_mons, q_coef)
    info = {
        "solver": drake_solver.solver_id().name(),
        "solver_status": status,
        "passes": passes,
        "seconds": solve_seconds,
        "weighted_rms": weighted_rms,
        "fit_rms": fit_rms,
        "kept_pass": kept + 1,
    }
    return p, q, q_gram, basis.copy(), info


def _dense_min(q: Polynomial, k: int) -> float:
    """Smallest value of ``q`` on random points and a grid of ``[-1, 1]^k``."""
    rng = np.random.default_rng(20240917)
    pts = [rng.uniform(-1.0, 1.0, size=(_Q_CHECK_SAMPLES, k))]
    if k <= 4:
        axis = np.linspace(-1.0, 1.0, _Q_CHECK_GRID)
        pts.append(np.stack(np.meshgrid(*([axis] * k), indexing="ij"), axis=-1).reshape(-1, k))
    return float(min(q.evaluate(x).min() for x in pts))


def _errors(err: FloatArray) -> tuple[list[float], list[float]]:
    return np.sqrt(np.mean(err**2, axis=0)).tolist(), np.max(np.abs(err), axis=0).tolist()


def _exact_kinematics(
    scenario: Scenario, norm: Normalization, opts: FitOptions, p: tuple[Polynomial, ...], q: Polynomial,
    how: dict[str, Any],
) -> tuple[Polynomial, ...]:
    """``p`` with the known ``x' = -v sin(psi)``, ``y' = v cos(psi)`` as interpolants times ``q``; ``how`` updated."""
    v = scenario.aircraft.speed
    c_psi, h_psi = float(norm.center[2]), float(norm.half_width[2])
    sin_p, sin_err = trig_interpolant("sin", c_psi, h_psi, int(opts.trig_degrees[0]))
    cos_p, cos_err = trig_interpolant("cos", c_psi, h_psi, int(opts.trig_degrees[1]))
    hx, hy = float(norm.half_width[0]), float(norm.half_width[1])
    how.update(
        x_rate=f"exact: -v sin(psi), sin as a degree-{opts.trig_degrees[0]} Chebyshev interpolant, "
        f"|error| <= {sin_err:.3g}",
        y_rate=f"exact: v cos(psi), cos as a degree-{opts.trig_degrees[1]} Chebyshev interpolant, "
        f"|error| <= {cos_err:.3g}",
        sin_error_bound=sin_err,
        cos_error_bound=cos_err,
    )
    return (q * sin_p * (-v / hx), q * cos_p * (v / hy), p[2])


def _disturbance_band(
    scenario: Scenario, norm: Normalization, opts: FitOptions, err: FloatArray, n_test: int, how: dict[str, Any],
    collar: float,
) -> tuple[float, ...]:
    """The disturbance bounds of the exact kinematics (interpolation errors, the psi' band); ``how`` updated."""
    # Band of the psi' error: the largest error over n_test held-out samples. With
    # probability >= band_confidence, at least a fraction 1 - eps of the free domain
    # has error <= band, eps = ln(1 / (1 - confidence)) / n_test.
    band = float(np.max(np.abs(err[:, 2])))
    eps = math.log(1.0 / (1.0 - opts.band_confidence)) / n_test
    v = scenario.aircraft.speed
    hx, hy, hp = (float(h) for h in norm.half_width)
    bounds = (v * how["sin_error_bound"] / hx, v * how["cos_error_bound"] / hy, band / hp)
    how.update(
        psi_rate_band=band,
        psi_rate_band_how=(
            f"largest |psi' true - psi' model| over {n_test} held-out uniform samples of the free domain"
            f"{f' farther than {collar:g} m from obstacles' if collar else ''}: "
            f"with confidence {opts.band_confidence:g}, at least a fraction {1 - eps:.6f} of the free "
            "domain has a smaller error"
        ),
    )
    return tuple(float(b) for b in bounds)


def _error_bands(
    scenario: Scenario, states: FloatArray, err: FloatArray, band_edges: tuple[float, ...]
) -> list[dict[str, Any]]:
    """The error report by distance to the nearest obstacle (:attr:`~uavcert.model.FitReport.bands`)."""
    dist = np.full(len(states), np.inf)
    for poly in scenario.polygons:
        dist = np.minimum(dist, distance_to_polygon(states[:, :2], poly))
    edges = (0.0, *band_edges, math.inf)
    bands = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (dist >= lo) & (dist < hi)
        b_rms, b_max = _errors(err[sel]) if np.any(sel) else (None, None)
        bands.append({"lo": lo, "hi": hi, "n": int(sel.sum()), "rms": b_rms, "max": b_max})
    return bands


def fit_closed_loop(
    scenario: Scenario,
    options: FitOptions | None = None,
    *,
    extra_states: ArrayLike | None = None,
    extra_weight: float = 10.0,
    collar: float = 0.0,
) -> tuple[RationalModel, FitReport]:
    """Fit ``p/q`` to the true closed-loop field of a scenario and measure the fit.

    Samples the true field (:func:`sample_field`, seed ``options.seed``), normalises with
    the domain box (``z = (s - center) / half_width``, ``dz/dt = (ds/dt) / half_width``),
    fits with :func:`fit_rational`, then measures the error of ``ds/dt`` on a separate
    held-out sample (seed ``[options.seed, 1]``), also by distance to the nearest obstacle.

    Parameters
    ----------
    scenario
        The scenario.
    options
        Degrees, sample sizes, margin, solver; :class:`~uavcert.model.FitOptions` by default.
    extra_states, extra_weight
        States added to the fit (counterexamples) and their weight relative to the samples.
    collar
        States closer than this [m] to an obstacle are left out of the fit, the error
        report and the band: a certificate with the same collar does not use the model there.

    Returns
    -------
    model : RationalModel
    report : FitReport

    Raises
    ------
    SolverError
        If the solver fails.

    Examples
    --------
    >>> from uavcert.scenario import load_scenario
    >>> m, r = fit_closed_loop(load_scenario("corridor"), FitOptions(samples=500, p_degree=2,
    ...                        q_degree=2, passes=1))
    >>> len(m.p), r.q_min_sampled >= 1e-3
    (3, True)
    """
    opts = options or FitOptions()
    t0 = time.perf_counter()
    norm = Normalization(center=scenario.domain.center, half_width=scenario.domain.half_width)
    states, ds = sample_field(scenario, opts.samples, opts.seed, collar)
    weights = np.ones(len(states))
    if extra_states is not None and len(np.asarray(extra_states)):
        extra = np.asarray(extra_states, dtype=float).reshape(-1, 3)
        extra = extra[scenario.domain.contains(extra) & ~in_any_obstacle(scenario, extra)]
        states = np.concatenate([states, extra])
        ds = np.concatenate([ds, closed_loop_field(scenario, extra)])
        weights = np.concatenate([weights, np.full(len(extra), float(extra_weight))])
    zdot = norm.rate_to_z(ds)
    mean_sq = np.mean(zdot**2, axis=0)
    cw = np.array(opts.component_weights, dtype=float)
    if opts.kinematics == "exact":
        cw = np.array([0.0, 0.0, 1.0])  # only psi' is fitted
    relative = cw / np.where(mean_sq > 0, mean_sq, 1.0)
    p, q, q_gram, q_basis, info = fit_rational(
        norm.to_z(states),
        zdot,
        p_degree=opts.p_degree,
        q_degree=opts.q_degree,
        passes=opts.passes,
        q_margin=opts.q_margin,
        weights=weights,
        component_weights=relative,
        solver=opts.solver,
        invariant_variables=opts.invariant_variables,
    )
    how: dict[str, Any] = {"kinematics": opts.kinematics, "samples": int(len(states)),
                           "extra_states": int(len(states) - opts.samples)}
    if opts.invariant_variables:
        how["invariant_variables"] = list(opts.invariant_variables)
    if opts.kinematics == "exact":
        p = _exact_kinematics(scenario, norm, opts, p, q, how)
    model = RationalModel(p=p, q=q, q_gram=q_gram, q_basis=q_basis, normalization=norm, info=how,
                          invariant_variables=opts.invariant_variables)

    n_test = opts.holdout if opts.holdout is not None else opts.samples
    test_states, test_ds = sample_field(scenario, n_test, [opts.seed, 1], collar)
    err = model.field(test_states) - test_ds
    if opts.kinematics == "exact":
        bounds = _disturbance_band(scenario, norm, opts, err, n_test, how, collar)
        model = dataclasses.replace(model, disturbance=bounds, info=how)
    rms, max_abs = _errors(err)
    bands = _error_bands(scenario, test_states, err, opts.band_edges)
    report = FitReport(
        rms=np.array(rms),
        max_abs=np.array(max_abs),
        signal_rms=np.sqrt(np.mean(test_ds**2, axis=0)),
        bands=bands,
        q_min_sampled=_dense_min(q, states.shape[1]),
        passes=opts.passes,
        seconds=time.perf_counter() - t0,
        solver=str(info["solver"]),
        solver_status=str(info["solver_status"]),
        samples=opts.samples,
        holdout=n_test,
        kept_pass=int(info["kept_pass"]),
    )
    return model, report

