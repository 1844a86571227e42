"""Polynomials as monomial-exponent arrays, evaluated with numpy; state normalisation.

A polynomial in ``k`` variables is a pair ``(monomials, coefficients)``: ``monomials`` is
an ``(m, k)`` integer array whose row ``[a, b, c]`` stands for ``z_0^a z_1^b z_2^c``, and
``coefficients`` an ``(m,)`` float array. The certificate file (``uavcert.certificate/1``)
stores every polynomial in this form, as ``{"monomials": [[...]], "coefficients": [...]}``,
so an outside checker needs nothing else.

Barriers and models live in normalised coordinates ``z = (s - center) / half_width``,
which keeps every coordinate in [-1, 1] on the domain and the SOS programs well scaled.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["monomial_exponents", "vandermonde", "gradient_vandermonde", "Polynomial", "Normalization"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def monomial_exponents(
    n_vars: int, degree: int, min_degree: int = 0, variables: Sequence[int] | None = None
) -> IntArray:
    """All exponent rows of total degree ``min_degree .. degree``, graded, then lexicographic.

    ``variables``: only monomials in these variables (a sparse basis), still written with
    ``n_vars`` columns; None: all of them.

    Examples
    --------
    >>> monomial_exponents(2, 2).tolist()
    [[0, 0], [1, 0], [0, 1], [2, 0], [1, 1], [0, 2]]
    >>> len(monomial_exponents(3, 4))   # C(3 + 4, 4)
    35
    >>> monomial_exponents(3, 1, variables=(0, 2)).tolist()
    [[0, 0, 0], [1, 0, 0], [0, 0, 1]]
    """
    if degree < 0 or n_vars < 0:
        raise ValueError(f"degree and n_vars must be >= 0, got {degree}, {n_vars}")
    if variables is not None:
        cols = list(variables)
        sub = monomial_exponents(len(cols), degree, min_degree)
        out = np.zeros((sub.shape[0], n_vars), dtype=np.int64)
        out[:, cols] = sub
        return out
    rows: list[tuple[int, ...]] = []
    for d in range(min_degree, degree + 1):
        block = [e for e in itertools.product(range(d, -1, -1), repeat=n_vars) if sum(e) == d]
        rows.extend(sorted(block, reverse=True))
    return np.array(rows, dtype=np.int64).reshape(-1, n_vars)


def vandermonde(points: ArrayLike, monomials: ArrayLike) -> FloatArray:
    """Matrix ``V[i, j] = prod_k points[i, k] ** monomials[j, k]``, shape ``(n, m)``.

    Powers are built by repeated multiplication, column by column.

    Examples
    --------
    >>> vandermonde([[2.0, 3.0]], [[0, 0], [1, 0], [1, 2]]).tolist()
    [[1.0, 2.0, 18.0]]
    """
    z = np.asarray(points, dtype=float)
    mons = np.asarray(monomials, dtype=np.int64)
    n, k = z.shape
    max_deg = int(mons.max()) if mons.size else 0
    powers = np.ones((max_deg + 1, n, k))
    for d in range(1, max_deg + 1):
        powers[d] = powers[d - 1] * z
    out = np.ones((n, mons.shape[0]))
    for var in range(k):
        out *= powers[mons[:, var], :, var].T
    return out


def gradient_vandermonde(points: ArrayLike, monomials: ArrayLike) -> list[FloatArray]:
    """Per variable ``j``, the ``(n, m)`` matrix of d(monomial)/d(z_j) at the points.

    ``gradient_vandermonde(z, mons)[j] @ c`` is ``dp/dz_j`` at ``z`` for ``p = sum_i c_i
    m_i``, so ``sum_j G[j] * f[:, j:j+1]`` gives the rows of ``grad p . f`` that are linear
    in the coefficients (the sampled derivative condition of a barrier).

    Examples
    --------
    >>> [g.tolist() for g in gradient_vandermonde([[2.0, 3.0]], [[0, 0], [1, 0], [1, 2]])]
    [[[0.0, 1.0, 9.0]], [[0.0, 0.0, 12.0]]]
    """
    mons = np.asarray(monomials, dtype=np.int64)
    out = []
    for j in range(mons.shape[1]):
        d = mons.copy()
        factor = d[:, j].astype(float)
        d[:, j] = np.maximum(d[:, j] - 1, 0)
        out.append(vandermonde(points, d) * factor)
    return out


@dataclass(frozen=True, eq=False)
class Polynomial:
    """A real polynomial ``sum_j coefficients[j] * z^monomials[j]``.

    Examples
    --------
    >>> p = Polynomial.from_terms({(2, 0): 1.0, (0, 1): -3.0})   # z0^2 - 3 z1
    >>> p.evaluate([[2.0, 1.0]]).tolist(), p.degree
    ([1.0], 2)
    >>> p.derivative(0).evaluate([[2.0, 1.0]]).tolist()
    [4.0]
    """

    monomials: IntArray
    coefficients: FloatArray

    def __post_init__(self) -> None:
        mons = np.asarray(self.monomials, dtype=np.int64)
        coef = np.asarray(self.coefficients, dtype=float)
        if mons.ndim != 2 or coef.shape != (mons.shape[0],):
            raise ValueError(f"monomials (m, k) and coefficients (m,) expected, got {mons.shape}, {coef.shape}")
        if np.any(mons < 0):
            raise ValueError("exponents must be >= 0")
        object.__setattr__(self, "monomials", mons)
        object.__setattr__(self, "coefficients", coef)

    @classmethod
    def from_terms(cls, terms: dict[tuple[int, ...], float], n_vars: int | None = None) -> Polynomial:
        """Build from ``{exponent tuple: coefficient}``."""
        if not terms:
            k = n_vars or 0
            return cls(np.zeros((0, k), dtype=np.int64), np.zeros(0))
        keys = list(terms)
        return cls(np.array(keys, dtype=np.int64), np.array([terms[t] for t in keys], dtype=float))

    @classmethod
    def zero(cls, n_vars: int) -> Polynomial:
        """The zero polynomial in ``n_vars`` variables."""
        return cls(np.zeros((0, n_vars), dtype=np.int64), np.zeros(0))

    @property
    def n_vars(self) -> int:
        """Number of variables."""
        return int(self.monomials.shape[1])

    @property
    def degree(self) -> int:
        """Total degree (-1 for the zero polynomial)."""
        nz = self.coefficients != 0
        return int(self.monomials[nz].sum(axis=1).max()) if np.any(nz) else -1

    def evaluate(self, points: ArrayLike) -> FloatArray:
        """Values at ``(n, k)`` points, shape ``(n,)``."""
        z = np.asarray(points, dtype=float).reshape(-1, self.n_vars)
        if self.monomials.shape[0] == 0:
            return np.zeros(z.shape[0])
        return vandermonde(z, self.monomials) @ self.coefficients

    def derivative(self, var: int) -> Polynomial:
        """Partial derivative with respect to variable ``var``."""
        mons = self.monomials.copy()
        factor = mons[:, var].astype(float)
        keep = factor > 0
        mons = mons[keep]
        mons[:, var] -= 1
        return Polynomial(mons, self.coefficients[keep] * factor[keep])

    def gradient(self, points: ArrayLike) -> FloatArray:
        """Gradient at ``(n, k)`` points, shape ``(n, k)``."""
        z = np.asarray(points, dtype=float).reshape(-1, self.n_vars)
        return np.stack([self.derivative(v).evaluate(z) for v in range(self.n_vars)], axis=1)

    def simplified(self) -> Polynomial:
        """Equal polynomial with repeated monomials merged and zero terms dropped."""
        t = {e: c for e, c in self.terms().items() if c != 0.0}
        return Polynomial.from_terms(t, self.n_vars) if t else Polynomial.zero(self.n_vars)

    def __add__(self, other: Polynomial | float) -> Polynomial:
        """Sum (a number is a constant polynomial)."""
        if not isinstance(other, Polynomial):
            other = Polynomial.constant(float(other), self.n_vars)
        return Polynomial(
            np.concatenate([self.monomials, other.monomials]).reshape(-1, self.n_vars),
            np.concatenate([self.coefficients, other.coefficients]),
        ).simplified()

    __radd__ = __add__

    def __neg__(self) -> Polynomial:
        """Negation."""
        return Polynomial(self.monomials, -self.coefficients)

    def __sub__(self, other: Polynomial | float) -> Polynomial:
        """Difference."""
        return self + (-other)

    def __rsub__(self, other: float) -> Polynomial:
        """Number minus polynomial."""
        return (-self) + other

    def __mul__(self, other: Polynomial | float) -> Polynomial:
        """Product (floating point, exact only where the products of coefficients are)."""
        if not isinstance(other, Polynomial):
            return Polynomial(self.monomials, self.coefficients * float(other)).simplified()
        if self.monomials.shape[0] == 0 or other.monomials.shape[0] == 0:
            return Polynomial.zero(self.n_vars)
        mons = (self.monomials[:, None, :] + other.monomials[None, :, :]).reshape(-1, self.n_vars)
        coef = (self.coefficients[:, None] * other.coefficients[None, :]).reshape(-1)
        uniq, inv = np.unique(mons, axis=0, return_inverse=True)
        summed = np.zeros(uniq.shape[0])
        np.add.at(summed, inv.reshape(-1), coef)
        keep = summed != 0.0
        return Polynomial(uniq[keep], summed[keep])

    __rmul__ = __mul__

    @classmethod
    def constant(cls, value: float, n_vars: int) -> Polynomial:
        """The constant polynomial ``value``."""
        return cls(np.zeros((1, n_vars), dtype=np.int64), np.array([float(value)]))

    @classmethod
    def variable(cls, index: int, n_vars: int) -> Polynomial:
        """The polynomial ``z_index``."""
        e = np.zeros((1, n_vars), dtype=np.int64)
        e[0, index] = 1
        return cls(e, np.ones(1))

    def terms(self) -> dict[tuple[int, ...], float]:
        """``{exponent tuple: coefficient}`` with repeated monomials merged."""
        out: dict[tuple[int, ...], float] = {}
        for row, c in zip(self.monomials.tolist(), self.coefficients.tolist(), strict=True):
            out[tuple(row)] = out.get(tuple(row), 0.0) + c
        return out

    def to_text(self, names: Sequence[str] | None = None, digits: int = 4) -> str:
        """A readable formula, highest degree first, coefficients to ``digits`` significant digits.

        ``names``: the variables' names (default ``z0``, ``z1``, ...). Terms that round to 0 are
        left out; the zero polynomial is ``"0"``.

        Examples
        --------
        >>> Polynomial.from_terms({(2, 0): 1.0, (1, 1): -0.5, (0, 0): 0.25}).to_text(["x", "y"])
        'x^2 - 0.5 x*y + 0.25'
        """
        names = list(names) if names is not None else [f"z{i}" for i in range(self.n_vars)]
        if len(names) != self.n_vars:
            raise ValueError(f"{self.n_vars} names expected, got {len(names)}")
        out = ""
        for mono, c in sorted(self.terms().items(), key=lambda t: (-sum(t[0]), [-e for e in t[0]])):
            text = f"{abs(c):.{digits}g}"
            if float(text) == 0:
                continue
            var = "*".join(n if e == 1 else f"{n}^{e}" for n, e in zip(names, mono, strict=True) if e)
            term = var if var and text == "1" else f"{text} {var}".strip()
            out += (" - " if c < 0 else " + ") + term if out else ("-" if c < 0 else "") + term
        return out or "0"

    def to_dict(self) -> dict[str, Any]:
        """``{"monomials": [[...]], "coefficients": [...]}`` as in the certificate file."""
        return {"monomials": self.monomials.tolist(), "coefficients": self.coefficients.tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Polynomial:
        """Inverse of :meth:`to_dict`."""
        mons = np.array(d["monomials"], dtype=np.int64)
        coef = np.array(d["coefficients"], dtype=float)
        if mons.size == 0:
            mons = mons.reshape(0, 0)
        return cls(mons, coef)


@dataclass(frozen=True, eq=False)
class Normalization:
    """Affine map ``z = (s - center) / half_width`` between states and normalised states.

    Examples
    --------
    >>> nz = Normalization(center=np.array([0.0, 9.0, 0.0]), half_width=np.array([12.0, 21.0, 1.3]))
    >>> nz.to_z([[12.0, 30.0, -1.3]]).tolist()
    [[1.0, 1.0, -1.0]]
    """

    center: FloatArray
    half_width: FloatArray

    def __post_init__(self) -> None:
        c = np.asarray(self.center, dtype=float)
        h = np.asarray(self.half_width, dtype=float)
        if c.shape != h.shape or np.any(h <= 0):
            raise ValueError("center and half_width must have one shape and half_width > 0")
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "half_width", h)

    def to_z(self, states: ArrayLike) -> FloatArray:
        """Normalised coordinates of ``(n, k)`` states."""
        return (np.asarray(states, dtype=float) - self.center) / self.half_width

    def from_z(self, z: ArrayLike) -> FloatArray:
        """States of ``(n, k)`` normalised coordinates."""
        return np.asarray(z, dtype=float) * self.half_width + self.center

    def rate_to_z(self, ds_dt: ArrayLike) -> FloatArray:
        """Time derivative in normalised units: ``dz/dt = (ds/dt) / half_width`` [1/s]."""
        return np.asarray(ds_dt, dtype=float) / self.half_width

    def to_dict(self) -> dict[str, list[float]]:
        """``{"center": [...], "half_width": [...]}`` as in the certificate file."""
        return {"center": self.center.tolist(), "half_width": self.half_width.tolist()}
