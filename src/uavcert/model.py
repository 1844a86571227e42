"""The fitted closed-loop model and its settings: ``dz/dt = p(z) / q(z)`` (no pydrake).

:class:`FitOptions` are the settings of :func:`uavcert.fit.fit_closed_loop`,
:class:`RationalModel` the model it returns and :class:`FitReport` its quality on held-out
samples. The certificate reader and the checkers use these without the solver.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uavcert.polynomial import Normalization, Polynomial
from uavcert.solvers import SOLVERS

__all__ = [
    "FitOptions",
    "RationalModel",
    "FitReport",
    "STATE_NAMES",
    "sparse_names",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True, kw_only=True)
class FitOptions:
    """Settings of :func:`uavcert.fit.fit_closed_loop`.

    Attributes
    ----------
    samples
        Number of samples of the true field used for the fit (states inside obstacles are
        left out and replaced).
    seed
        Seed of the fitting sample; the held-out sample uses ``[seed, 1]``.
    p_degree
        Total degree of each numerator ``p_j``.
    q_degree
        Total degree of the denominator ``q`` (even: ``q`` is a sum of squares).
    passes
        Sanathanan-Koerner passes (1 = plain least squares on ``q zdot - p``).
    q_margin
        ``Q >= q_margin * I`` for the Gram matrix of ``q``, hence ``q(z) >= q_margin`` for all
        ``z`` (``q`` is normalised to mean 1 on the samples). In ``(0, 1)``.
    solver
        ``"clarabel"`` (default when None), ``"scs"``, ``"csdp"`` or ``"mosek"``.
    band_edges
        Distances [m] to the nearest obstacle that split the error report into bands
        ``[0, e_0), [e_0, e_1), ..., [e_last, inf)``; positive, increasing.
    holdout
        Number of held-out samples for the error report; None means ``samples``.
    kinematics
        ``"fitted"``: all three rates come from the fit (the seed paper). ``"exact"``: only
        psi' is fitted; x' = -v sin(psi) and y' = v cos(psi) are known and enter as
        Chebyshev interpolants of degrees ``trig_degrees`` in z_psi, times q, with a
        rigorous bound on the interpolation error carried as a disturbance band; the
        fit error of psi' gets a band too (see :func:`uavcert.fit.fit_closed_loop`).
    trig_degrees
        Degrees of the sin and cos interpolants (``kinematics="exact"``).
    band_confidence
        Confidence level of the psi' error band estimated on held-out samples.
    component_weights
        Weights of the squared errors of ``x'``, ``y'``, ``psi'``, each relative to that
        component's mean square on the sample (so (1, 1, 1) weighs relative errors
        equally). One ``q`` is shared: weighting ``x', y'`` more keeps them close to the
        true ``v (-sin psi, cos psi)`` at some cost in ``psi'``.
    invariant_variables
        State variables (0: x, 1: y) that the model leaves out: ``p`` and ``q`` are
        polynomials in the others (a sparse basis). Sound for any scenario (the fit and
        its error band simply see a model that ignores them), and exact where the true
        field does not depend on them (:func:`uavcert.sensing.invariant_axes`).

    Examples
    --------
    >>> FitOptions(samples=3000).q_degree
    4
    >>> FitOptions(q_degree=3)
    Traceback (most recent call last):
    ...
    ValueError: q_degree must be even (q is a sum of squares), got 3
    """

    samples: int = 20000
    seed: int = 0
    p_degree: int = 5
    q_degree: int = 4
    passes: int = 3
    q_margin: float = 1e-3
    solver: str | None = None
    band_edges: tuple[float, ...] = (1.0, 3.0)
    holdout: int | None = None
    component_weights: tuple[float, float, float] = (1.0, 1.0, 1.0)
    kinematics: str = "fitted"
    trig_degrees: tuple[int, int] = (3, 2)
    band_confidence: float = 0.95
    invariant_variables: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        _check_degrees(self.p_degree, self.q_degree, self.passes, self.q_margin, self.solver)
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 1:
            raise ValueError(f"samples must be a positive integer, got {self.samples!r}")
        if self.holdout is not None and (
            isinstance(self.holdout, bool) or not isinstance(self.holdout, int) or self.holdout < 1
        ):
            raise ValueError(f"holdout must be a positive integer or None, got {self.holdout!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        edges = tuple(self.band_edges)
        if not all(isinstance(e, (int, float)) and not isinstance(e, bool) for e in edges):
            raise ValueError(f"band_edges must be numbers [m], got {self.band_edges!r}")
        if any(not (math.isfinite(e) and e > 0) for e in edges) or any(
            b <= a for a, b in zip(edges, edges[1:])
        ):
            raise ValueError(
                f"band_edges must be finite, positive and strictly increasing [m], got {edges}"
            )
        object.__setattr__(self, "band_edges", tuple(float(e) for e in edges))
        cw = tuple(self.component_weights)
        if (
            len(cw) != 3
            or not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in cw)
            or not all(math.isfinite(c) and c >= 0 for c in cw)
            or not any(c > 0 for c in cw)
        ):
            raise ValueError(
                "component_weights must be 3 finite numbers >= 0, not all zero, "
                f"got {self.component_weights!r}"
            )
        object.__setattr__(self, "component_weights", tuple(float(c) for c in cw))
        if self.kinematics not in ("fitted", "exact"):
            raise ValueError(f"kinematics must be 'fitted' or 'exact', got {self.kinematics!r}")
        if not 0.0 < self.band_confidence < 1.0:
            raise ValueError(f"band_confidence must be in (0, 1), got {self.band_confidence!r}")
        if len(self.trig_degrees) != 2 or any(int(d) < 0 for d in self.trig_degrees):
            raise ValueError(f"trig_degrees must be two integers >= 0, got {self.trig_degrees!r}")
        inv = tuple(self.invariant_variables)
        bad = any(isinstance(i, bool) or not isinstance(i, int) or i not in (0, 1) for i in inv)
        if bad or len(set(inv)) != len(inv):
            raise ValueError(f"invariant_variables must be distinct indices among 0 (x) and 1 (y), got {inv!r}")
        object.__setattr__(self, "invariant_variables", tuple(sorted(inv)))


STATE_NAMES = ("x", "y", "psi")
"""Names of the state variables, in column order."""


def sparse_names(invariant_variables: tuple[int, ...]) -> tuple[str, str]:
    """The state variables a sparse model keeps and leaves out, each comma-separated.

    >>> sparse_names((1,))
    ('x, psi', 'y')
    """
    kept = ", ".join(n for i, n in enumerate(STATE_NAMES) if i not in invariant_variables)
    return kept, ", ".join(STATE_NAMES[i] for i in invariant_variables)


def _check_degrees(
    p_degree: object, q_degree: object, passes: object, q_margin: object, solver: object
) -> None:
    for name, value in (("p_degree", p_degree), ("q_degree", q_degree), ("passes", passes)):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{name} must be an integer, got {value!r}")
    assert isinstance(p_degree, int) and isinstance(q_degree, int) and isinstance(passes, int)
    if p_degree < 0:
        raise ValueError(f"p_degree must be >= 0, got {p_degree}")
    if q_degree < 0:
        raise ValueError(f"q_degree must be >= 0, got {q_degree}")
    if q_degree % 2:
        raise ValueError(f"q_degree must be even (q is a sum of squares), got {q_degree}")
    if passes < 1:
        raise ValueError(f"passes must be >= 1, got {passes}")
    if (
        isinstance(q_margin, bool)
        or not isinstance(q_margin, (int, float))
        or not (0.0 < q_margin < 1.0)
    ):
        raise ValueError(f"q_margin must be a number in (0, 1), got {q_margin!r}")
    if solver is not None and solver not in SOLVERS:
        raise ValueError(f"solver must be None or one of {', '.join(SOLVERS)}; got {solver!r}")


@dataclass(frozen=True, eq=False)
class RationalModel:
    """The fitted closed loop ``dz/dt = p(z) / q(z)`` in normalised coordinates.

    Attributes
    ----------
    p
        Numerators, one per state component; ``p_j / q`` is ``dz_j/dt`` [1/s].
    q
        Common denominator, ``q = b^T Q b`` with ``Q = q_gram``.
    q_gram
        ``(nb, nb)`` Gram matrix ``Q`` of ``q``, as solved (eigenvalues >= the margin).
    q_basis
        ``(nb, k)`` exponents of the Gram basis ``b``.
    normalization
        ``z = (s - center) / half_width``.
    disturbance
        Bounds ``delta_j`` [1/s, normalised units] of an additive model error per rate:
        the true ``dz_j/dt`` is assumed within ``p_j/q +- delta_j`` (empty: none claimed).
    info
        How the model was made (kinematics, bands and how they were obtained), for the
        certificate file.
    invariant_variables
        Variables that ``q`` and every ``p_j`` leave out (the fit's sparse basis,
        :attr:`FitOptions.invariant_variables`); the barrier programs then use sparse
        bases in them too (:attr:`uavcert.problem.BarrierProblem.invariant_variables`).
    """

    p: tuple[Polynomial, ...]
    q: Polynomial
    q_gram: FloatArray
    q_basis: IntArray
    normalization: Normalization
    disturbance: tuple[float, ...] = ()
    info: dict[str, Any] = dataclasses.field(default_factory=dict)
    invariant_variables: tuple[int, ...] = ()

    def rate(self, z: ArrayLike) -> FloatArray:
        """``dz/dt = p(z) / q(z)`` at ``(n, k)`` normalised states, shape ``(n, k)`` [1/s]."""
        zz = np.asarray(z, dtype=float).reshape(-1, len(self.p))
        qz = self.q.evaluate(zz)
        return np.stack([pj.evaluate(zz) for pj in self.p], axis=1) / qz[:, None]

    def field(self, states: ArrayLike) -> FloatArray:
        """Model ``ds/dt`` at ``(n, 3)`` states: ``x'`` [m/s], ``y'`` [m/s], ``psi'`` [rad/s]."""
        s = np.asarray(states, dtype=float).reshape(-1, len(self.p))
        return self.rate(self.normalization.to_z(s)) * self.normalization.half_width

    def to_dict(self) -> dict[str, Any]:
        """The ``model`` entry of the certificate file: ``p``, ``q``, ``note``, ``disturbance``, ``how``.

        ``p`` (a list) and ``q`` are polynomials as :meth:`uavcert.polynomial.Polynomial.to_dict`
        writes them; ``disturbance`` and ``how`` (each only where set) are described in
        docs/format-additions.md.
        """
        out: dict[str, Any] = {
            "p": [pj.to_dict() for pj in self.p],
            "q": self.q.to_dict(),
            "note": "dz/dt = p(z)/q(z), in the normalized variables z",
        }
        if self.disturbance:
            out["disturbance"] = list(self.disturbance)
            out["note"] += (
                "; the certificate holds for every field dz_j/dt = p_j/q + w_j with |w_j| <= disturbance[j]"
            )
        if self.info:
            out["how"] = self.info
        return out


@dataclass(frozen=True, eq=False)
class FitReport:
    """Quality of a fit, measured on held-out samples of the true field.

    Attributes
    ----------
    rms, max_abs
        ``(3,)`` RMS and largest absolute error of the model's ``ds/dt`` against the true
        one: ``x'`` [m/s], ``y'`` [m/s], ``psi'`` [rad/s].
    signal_rms
        ``(3,)`` RMS of the true ``ds/dt`` on the same samples (the yardstick).
    bands
        One dict per distance band to the nearest obstacle: ``{"lo": m, "hi": m (inf for
        the last), "n": count, "rms": [3] or None when empty, "max": [3] or None}``.
    q_min_sampled
        Smallest ``q`` on a dense sample of ``[-1, 1]^k`` (random points plus a grid).
    passes
        Sanathanan-Koerner passes run.
    kept_pass
        The pass whose model is returned (1-based; the one with the smallest weighted
        training error of ``p/q``, see :func:`uavcert.fit.fit_rational`).
    seconds
        Wall time [s] of the whole :func:`uavcert.fit.fit_closed_loop` (sampling, solves, report).
    solver, solver_status
        Solver name and the status of its last solve.
    samples, holdout
        Sizes of the fitting and held-out samples.
    """

    rms: FloatArray
    max_abs: FloatArray
    signal_rms: FloatArray
    bands: list[dict[str, Any]]
    q_min_sampled: float
    passes: int
    seconds: float
    solver: str
    solver_status: str
    samples: int = 0
    holdout: int = 0
    kept_pass: int = 0
