"""A cheap necessary test before the SOS search: a linear program on sampled states (scipy HiGHS).

If no barrier of the degree satisfies the conditions even at finitely many sampled
points, the SOS program (whose conditions imply those) is infeasible and can be skipped.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from uavcert.polynomial import gradient_vandermonde, vandermonde
from uavcert.problem import BarrierProblem

__all__ = ["SampledTest", "sampled_feasibility"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SampledTest:
    """Result of :func:`sampled_feasibility`: the best margin ``t`` of a linear program.

    Attributes
    ----------
    margin
        ``t*``: the largest ``t`` (at most 1) such that some B of the degree, with
        coefficients in [-1e3, 1e3], has ``B <= 0`` on the initial samples, ``B >= t`` on
        the unsafe samples and the derivative condition on the domain samples (at the two
        extremes of the largest disturbance). ``t* <= 0`` proves that the SOS program, whose
        conditions imply these, is infeasible (B may be rescaled, so any SOS solution
        gives ``t* > 0``).
    feasible_on_samples
        ``margin > tol``; also True when the LP was not settled (nothing is ruled out).
    settled
        False when the LP solver stopped without an answer (its time limit, or a
        numerical failure); then ``margin`` is nan.
    seconds
        Wall time [s].
    n
        Sample counts per set.
    """

    margin: float
    feasible_on_samples: bool
    seconds: float
    n: dict[str, int]
    settled: bool = True


def sampled_feasibility(
    problem: BarrierProblem,
    samples: dict[str, FloatArray],
    *,
    tol: float = 1e-7,
    coef_bound: float = 1e3,
    field_values: FloatArray | None = None,
    time_limit: float | None = None,
) -> SampledTest:
    """A cheap necessary test for :func:`uavcert.barrier.search_barrier`: an LP on sampled states (scipy HiGHS).

    Parameters
    ----------
    problem
        The barrier problem.
    samples
        ``(n, k)`` points of the initial set, the unsafe set and the derivative region
        (keys ``"initial"``, ``"unsafe"``, ``"domain"``).
    field_values
        ``(n, k)`` values of the vector field at ``samples["domain"]``, used instead of
        ``problem.field / problem.denominator`` (with q = 1), e.g. the true closed loop's
        field to ask whether any model could do better. None: the problem's field.
        The problem's disturbance band, if any, is still added on top.
    time_limit
        Seconds the LP solver may take (None: no limit). An LP stopped by it is not
        settled: ``feasible_on_samples`` is then True, as nothing was ruled out.

    Returns
    -------
    SampledTest
        If ``feasible_on_samples`` is False, no barrier of this degree (over
        :meth:`~uavcert.problem.BarrierProblem.barrier_monomials`: with ``invariant_variables``, of the
        sparse form only) exists: the SOS search can be skipped.
    """
    from itertools import product

    from scipy.optimize import linprog

    t0 = time.perf_counter()
    k = problem.n_vars
    mons = problem.barrier_monomials()
    x0 = np.asarray(samples.get("initial", np.zeros((0, k))), dtype=float).reshape(-1, k)
    xu = np.asarray(samples.get("unsafe", np.zeros((0, k))), dtype=float).reshape(-1, k)
    xd = np.asarray(samples.get("domain", np.zeros((0, k))), dtype=float).reshape(-1, k)
    rows: list[FloatArray] = []
    rhs: list[FloatArray] = []
    m = len(mons)
    # Variables: B's coefficients (m), then t. linprog minimises, so the cost is -t.
    if len(x0):
        v0 = vandermonde(x0, mons)
        rows.append(np.hstack([v0, np.zeros((len(x0), 1))]))
        rhs.append(-problem.initial_margin * np.ones(len(x0)))
    if len(xu):
        vu = vandermonde(xu, mons)
        rows.append(np.hstack([-vu, np.ones((len(xu), 1))]))  # t - B <= 0
        rhs.append(np.zeros(len(xu)))
    if len(xd):
        if field_values is not None:
            p = np.asarray(field_values, dtype=float)
            if p.shape != xd.shape:
                raise ValueError(f"field_values: expected shape {xd.shape} (the domain samples), got {p.shape}")
            q = np.ones(len(xd))
        else:
            p = np.stack([pj.evaluate(xd) for pj in problem.field], axis=1)
            q = problem.denominator.evaluate(xd) if problem.denominator is not None else np.ones(len(xd))
        grads = gradient_vandermonde(xd, mons)
        base = sum(grads[j] * p[:, j : j + 1] for j in range(k))
        base = base + problem.derivative_rate * vandermonde(xd, mons) * q[:, None]
        # Only the corners over the largest disturbance (the others held at 0): fewer
        # constraints than the full box, so the test stays a necessary condition.
        dist = problem.disturbed
        if dist:
            dist = (max(dist, key=lambda j: problem.disturbance[j] * float(np.max(np.abs(q)))),)
        corners = list(product(*[(-problem.disturbance[j], problem.disturbance[j]) for j in dist])) or [()]
        for corner in corners:
            extra = sum((grads[j] * (q * w)[:, None] for j, w in zip(dist, corner, strict=True)), np.zeros_like(base))
            rows.append(np.hstack([base + extra, np.zeros((len(xd), 1))]))
            rhs.append(np.zeros(len(xd)))
    a_ub = np.vstack(rows) if rows else np.zeros((0, m + 1))
    b_ub = np.concatenate(rhs) if rhs else np.zeros(0)
    scale = np.maximum(np.abs(a_ub[:, :m]).max(axis=1, initial=0.0), 1e-12)
    a_ub, b_ub = a_ub / scale[:, None], b_ub / scale
    cost = np.zeros(m + 1)
    cost[-1] = -1.0
    bounds = [(-coef_bound, coef_bound)] * m + [(None, 1.0)]
    res = linprog(cost, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs",
                  options={} if time_limit is None else {"time_limit": float(time_limit)})
    margin = float(-res.fun) if res.status == 0 else float("nan")
    return SampledTest(
        margin=margin,
        feasible_on_samples=bool(not (res.status == 0 and margin <= tol)),
        seconds=time.perf_counter() - t0,
        n={"initial": len(x0), "unsafe": len(xu), "domain": len(xd)},
        settled=res.status == 0,
    )
