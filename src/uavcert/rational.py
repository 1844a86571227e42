"""Exact rational arithmetic for the SOS proofs: polynomials, Gram matrices and their JSON form.

Every number is taken as the exact rational it denotes (a binary64 value is a dyadic
fraction, and ``Fraction(x)`` is exact). :class:`RationalPolynomial` is a polynomial with
such coefficients. :func:`round_gram`, :func:`project_gram` and :func:`positive_definite`
are the steps of the exact check of :mod:`uavcert.exact` (Peyrl & Parrilo, 2008).
:func:`gram_to_json` and :func:`gram_from_json` store an exact Gram matrix as its
upper-triangle rows, each entry a JSON number where it is a binary64 value and a string
``"p/q"`` otherwise (the certificate's ``gram_exact`` entries, docs/format-additions.md).

:func:`positive_definite` uses python-flint integers when installed, Python integers
otherwise; the arithmetic is exact either way.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from fractions import Fraction
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uavcert.polynomial import Polynomial

_INT: Any = int
try:  # optional: exact integer arithmetic in C (FLINT), faster on big entries
    from flint import fmpz as _fmpz

    _INT = _fmpz
except ImportError:  # pragma: no cover - python-flint is optional
    pass

__all__ = [
    "RationalPolynomial",
    "to_rational",
    "to_polynomial",
    "round_gram",
    "project_gram",
    "positive_definite",
    "gram_rational_polynomial",
    "rational_to_json",
    "rational_from_json",
    "gram_to_json",
    "gram_from_json",
    "DENOMINATOR_BITS",
    "ARITHMETIC",
]

DENOMINATOR_BITS = 40
"""Default rounding of the Gram matrices: entries to the nearest multiple of ``2^-40``."""

ARITHMETIC = "python int" if _INT is int else "python-flint fmpz"
"""The exact integer arithmetic in use."""

Exponent = tuple[int, ...]
Rational = Fraction | int


def to_rational(x: float | int | Fraction) -> Fraction:
    """The exact rational a finite binary64 value (or int, or Fraction) denotes.

    Examples
    --------
    >>> to_rational(0.1)
    Fraction(3602879701896397, 36028797018963968)
    """
    if isinstance(x, Fraction):
        return x
    if isinstance(x, (int, np.integer)) and not isinstance(x, bool):
        return Fraction(int(x))
    v = float(x)
    if not math.isfinite(v):
        raise ValueError(f"not a finite number: {x!r}")
    return Fraction(v)


# ----------------------------------------------------------------------------- polynomials


class RationalPolynomial:
    """A polynomial with exact rational coefficients: ``{exponent tuple: Fraction}``.

    Zero coefficients are never stored. Arithmetic (``+ - *``, with polynomials, ints and
    Fractions) is exact.

    Examples
    --------
    >>> z = RationalPolynomial.variable(0, 1)
    >>> p = (z - 1) * (z - 1)
    >>> sorted(p.terms.items())
    [((0,), Fraction(1, 1)), ((1,), Fraction(-2, 1)), ((2,), Fraction(1, 1))]
    >>> p.evaluate([Fraction(1, 2)])
    Fraction(1, 4)
    """

    __slots__ = ("n_vars", "terms")

    def __init__(self, terms: Mapping[Exponent, Rational], n_vars: int) -> None:
        self.n_vars = int(n_vars)
        out: dict[Exponent, Fraction] = {}
        for e, c in terms.items():
            key = tuple(int(x) for x in e)
            if len(key) != self.n_vars:
                raise ValueError(f"exponent {key} has {len(key)} entries, expected {self.n_vars}")
            cf = Fraction(c)
            if cf:
                out[key] = out.get(key, Fraction(0)) + cf
        self.terms: dict[Exponent, Fraction] = {e: c for e, c in out.items() if c}

    @classmethod
    def _raw(cls, terms: dict[Exponent, Fraction], n_vars: int) -> RationalPolynomial:
        obj = cls.__new__(cls)
        obj.n_vars = n_vars
        obj.terms = terms
        return obj

    @classmethod
    def from_polynomial(cls, p: Polynomial) -> RationalPolynomial:
        """The exact value of a float :class:`~uavcert.polynomial.Polynomial` (repeated monomials summed exactly)."""
        k = p.n_vars
        out: dict[Exponent, Fraction] = {}
        for row, c in zip(p.monomials.tolist(), p.coefficients.tolist(), strict=True):
            key = tuple(row)
            out[key] = out.get(key, Fraction(0)) + to_rational(c)
        return cls._raw({e: c for e, c in out.items() if c}, k)

    @classmethod
    def constant(cls, value: Rational | float, n_vars: int) -> RationalPolynomial:
        """The constant ``value`` (a float is taken exactly)."""
        return cls({(0,) * n_vars: to_rational(value)}, n_vars)

    @classmethod
    def variable(cls, index: int, n_vars: int) -> RationalPolynomial:
        """The polynomial ``z_index``."""
        e = [0] * n_vars
        e[index] = 1
        return cls._raw({tuple(e): Fraction(1)}, n_vars)

    @classmethod
    def zero(cls, n_vars: int) -> RationalPolynomial:
        """The zero polynomial."""
        return cls._raw({}, n_vars)

    @property
    def degree(self) -> int:
        """Total degree (-1 for zero)."""
        return max((sum(e) for e in self.terms), default=-1)

    def _coerce(self, other: RationalPolynomial | Rational | float) -> RationalPolynomial:
        if isinstance(other, RationalPolynomial):
            if other.n_vars != self.n_vars:
                raise ValueError(f"polynomials in {self.n_vars} and {other.n_vars} variables")
            return other
        if isinstance(other, Polynomial):
            return RationalPolynomial.from_polynomial(other)
        return RationalPolynomial.constant(other, self.n_vars)

    def __add__(self, other: RationalPolynomial | Rational | float) -> RationalPolynomial:
        o = self._coerce(other)
        out = dict(self.terms)
        for e, c in o.terms.items():
            s = out.get(e, 0) + c
            if s:
                out[e] = s
            else:
                out.pop(e, None)
        return RationalPolynomial._raw(out, self.n_vars)

    __radd__ = __add__

    def __neg__(self) -> RationalPolynomial:
        return RationalPolynomial._raw({e: -c for e, c in self.terms.items()}, self.n_vars)

    def __sub__(self, other: RationalPolynomial | Rational | float) -> RationalPolynomial:
        return self + (-self._coerce(other))

    def __rsub__(self, other: Rational | float) -> RationalPolynomial:
        return (-self) + other

    def __mul__(self, other: RationalPolynomial | Rational | float) -> RationalPolynomial:
        if not isinstance(other, (RationalPolynomial, Polynomial)):
            f = to_rational(other)
            if not f:
                return RationalPolynomial.zero(self.n_vars)
            return RationalPolynomial._raw({e: c * f for e, c in self.terms.items()}, self.n_vars)
        o = self._coerce(other)
        out: dict[Exponent, Fraction] = {}
        get = out.get
        for e1, c1 in self.terms.items():
            for e2, c2 in o.terms.items():
                key = tuple(a + b for a, b in zip(e1, e2))
                out[key] = get(key, 0) + c1 * c2
        return RationalPolynomial._raw({e: c for e, c in out.items() if c}, self.n_vars)

    __rmul__ = __mul__

    def __eq__(self, other: object) -> bool:
        if isinstance(other, RationalPolynomial):
            return self.n_vars == other.n_vars and self.terms == other.terms
        return NotImplemented

    def __hash__(self) -> int:
        return hash((self.n_vars, frozenset(self.terms.items())))

    def __repr__(self) -> str:
        return f"RationalPolynomial({self.terms!r}, n_vars={self.n_vars})"

    def derivative(self, var: int) -> RationalPolynomial:
        """Partial derivative with respect to variable ``var``."""
        out: dict[Exponent, Fraction] = {}
        for e, c in self.terms.items():
            if e[var]:
                key = e[:var] + (e[var] - 1,) + e[var + 1 :]
                out[key] = c * e[var]
        return RationalPolynomial._raw(out, self.n_vars)

    def evaluate(self, point: Sequence[Rational | float]) -> Fraction:
        """Exact value at one point (floats taken exactly)."""
        x = [to_rational(v) for v in point]
        if len(x) != self.n_vars:
            raise ValueError(f"point has {len(x)} coordinates, expected {self.n_vars}")
        total = Fraction(0)
        for e, c in self.terms.items():
            term = c
            for xi, k in zip(x, e):
                if k:
                    term *= xi**k
            total += term
        return total

    def to_polynomial(self) -> Polynomial:
        """The nearest float :class:`~uavcert.polynomial.Polynomial` (each coefficient rounded to nearest)."""
        if not self.terms:
            return Polynomial.zero(self.n_vars)
        keys = sorted(self.terms)
        return Polynomial(np.array(keys, dtype=np.int64).reshape(-1, self.n_vars),
                          np.array([float(self.terms[e]) for e in keys]))


def _exact(p: Polynomial | RationalPolynomial) -> RationalPolynomial:
    return p if isinstance(p, RationalPolynomial) else RationalPolynomial.from_polynomial(p)


def to_polynomial(exact: RationalPolynomial) -> Polynomial:
    """Float form of an exact polynomial, each coefficient rounded to the nearest binary64."""
    return exact.to_polynomial()


def gram_rational_polynomial(gram: Sequence[Sequence[Fraction]], basis: NDArray[np.int64]) -> RationalPolynomial:
    """``b^T G b`` exactly, for a symmetric rational ``G`` (the upper triangle is read)."""
    b = [tuple(int(x) for x in row) for row in np.asarray(basis, dtype=np.int64).tolist()]
    k = np.asarray(basis).shape[1] if np.asarray(basis).ndim == 2 else 0
    out: dict[Exponent, Fraction] = {}
    for i, bi in enumerate(b):
        row = gram[i]
        for j in range(i, len(b)):
            g = row[j]
            if not g:
                continue
            key = tuple(x + y for x, y in zip(bi, b[j]))
            out[key] = out.get(key, 0) + (g if i == j else 2 * g)
    return RationalPolynomial._raw({e: c for e, c in out.items() if c}, k)


# ----------------------------------------------------------------------------- Gram matrices


def round_gram(gram: NDArray[np.float64], bits: int | None = DENOMINATOR_BITS) -> list[list[Fraction]]:
    """Symmetric rational rounding of a float Gram matrix.

    Entry ``(i, j)`` becomes the nearest multiple of ``2^-bits`` to ``(G_ij + G_ji)/2``
    (computed exactly); ``bits=None`` keeps the exact binary64 values (symmetrised).

    Examples
    --------
    >>> round_gram(np.array([[1.0, 0.3], [0.3, 2.0]]), bits=2)
    [[Fraction(1, 1), Fraction(1, 4)], [Fraction(1, 4), Fraction(2, 1)]]
    """
    g = np.asarray(gram, dtype=float)
    n = g.shape[0]
    if g.shape != (n, n) or not np.all(np.isfinite(g)):
        raise ValueError("Gram matrix must be square and finite")
    out = [[Fraction(0)] * n for _ in range(n)]
    scale = None if bits is None else 1 << int(bits)
    gl = g.tolist()
    for i in range(n):
        for j in range(i, n):
            v = (Fraction(gl[i][j]) + Fraction(gl[j][i])) / 2
            if scale is not None:
                v = Fraction(round(v * scale), scale)
            out[i][j] = v
            out[j][i] = v
    return out


def _pairs(basis: NDArray[np.int64]) -> dict[Exponent, list[tuple[int, int]]]:
    b = [tuple(int(x) for x in row) for row in np.asarray(basis, dtype=np.int64).tolist()]
    pairs: dict[Exponent, list[tuple[int, int]]] = {}
    for i, bi in enumerate(b):
        for j in range(i, len(b)):
            pairs.setdefault(tuple(x + y for x, y in zip(bi, b[j])), []).append((i, j))
    return pairs


def project_gram(
    gram: list[list[Fraction]], basis: NDArray[np.int64], target: RationalPolynomial
) -> tuple[list[list[Fraction]] | None, str]:
    """Exact orthogonal projection of ``gram`` onto ``{G symmetric : b^T G b == target}``.

    The residual ``r_a`` of each monomial ``a`` is spread evenly over the ``N_a`` ordered
    Gram entries ``(i, j)`` with ``b_i + b_j = a``. Returns ``(projected, "")``, or
    ``(None, reason)`` when a monomial of the residual has no Gram entry (then no Gram
    matrix over this basis represents ``target``). ``gram`` is not modified.
    """
    n = len(gram)
    g = [list(row) for row in gram]
    residual = target - gram_rational_polynomial(g, basis)
    if not residual.terms:
        return g, ""
    pairs = _pairs(basis)
    for mono, r in residual.terms.items():
        where = pairs.get(mono)
        if not where:
            return None, f"monomial {list(mono)} (coefficient {float(r):.3g}) is not carried by any Gram entry"
        n_ordered = sum(1 if i == j else 2 for i, j in where)
        delta = r / n_ordered
        for i, j in where:
            g[i][j] += delta
            if i != j:
                g[j][i] += delta
    assert len(g) == n
    return g, ""


def positive_definite(gram: list[list[Fraction]]) -> tuple[bool, Fraction | None, int]:
    """Exact positive-definiteness test of a symmetric rational matrix.

    Clears denominators (``M = D G`` with ``D`` the least common denominator) and runs
    fraction-free symmetric Gaussian elimination (Bareiss), whose pivots are the leading
    principal minors ``Delta_k`` of ``M``; ``G`` is positive definite iff all are > 0.
    The LDL^T pivots of ``G`` are ``d_k = Delta_k / (D Delta_{k-1})``.

    Returns
    -------
    (ok, min_pivot, index)
        ``ok``; the smallest LDL^T pivot computed (exact; ``None`` for an empty matrix);
        ``index`` of the first non-positive pivot (``-1`` when ``ok``).

    Examples
    --------
    >>> F = Fraction
    >>> positive_definite([[F(2), F(1)], [F(1), F(2)]])
    (True, Fraction(3, 2), -1)
    >>> positive_definite([[F(1), F(1)], [F(1), F(1)]])[0]
    False
    """
    n = len(gram)
    if n == 0:
        return True, None, -1
    den = 1
    for row in gram:
        for v in row:
            den = math.lcm(den, v.denominator)
    m = [[_INT(v.numerator * (den // v.denominator)) for v in row] for row in gram]
    prev = _INT(1)
    prev_int = 1
    min_pivot: Fraction | None = None
    for k in range(n):
        piv = m[k][k]
        piv_int = int(piv)
        d_k = Fraction(piv_int, prev_int * den)
        if min_pivot is None or d_k < min_pivot:
            min_pivot = d_k
        if piv_int <= 0:
            return False, min_pivot, k
        rk = m[k]
        for i in range(k + 1, n):
            mik = rk[i]
            ri = m[i]
            if mik:
                for j in range(i, n):
                    ri[j] = (ri[j] * piv - mik * rk[j]) // prev
            else:
                for j in range(i, n):
                    ri[j] = (ri[j] * piv) // prev
        # Only the upper triangle (j >= i) is updated and read; M stays symmetric, so
        # M[k][i] stands for M[i][k].
        prev, prev_int = piv, piv_int
    return True, min_pivot, -1


# ----------------------------------------------------------------------------- JSON form

RationalMatrix = Sequence[Sequence[Fraction]]

_RATIONAL = re.compile(r"-?[0-9]+(/[0-9]+)?\Z")


def rational_to_json(x: Fraction) -> float | str:
    """A JSON value for an exact rational: the number itself where it is a binary64 value, else ``"p/q"``.

    Examples
    --------
    >>> rational_to_json(Fraction(3, 4)), rational_to_json(Fraction(1, 3))
    (0.75, '1/3')
    """
    f = float(x)
    if math.isfinite(f) and Fraction(f) == x:
        return f
    return f"{x.numerator}/{x.denominator}"


def rational_from_json(v: Any) -> Fraction:
    """Inverse of :func:`rational_to_json`: a JSON number (exactly) or a string ``"p/q"`` / ``"p"``.

    Raises
    ------
    ValueError
        Anything else (booleans, other strings, non-finite numbers).
    """
    if isinstance(v, bool):
        raise ValueError(f"not a rational: {v!r}")
    if isinstance(v, (int, float)):
        return to_rational(v)
    if isinstance(v, str) and _RATIONAL.match(v.strip()):
        q = Fraction(v.strip())
        return q
    raise ValueError(f"not a rational (a number or a string 'p/q'): {v!r}")


def gram_to_json(gram: RationalMatrix) -> list[list[float | str]]:
    """Upper-triangle rows ``[[G_00, G_01, ..], [G_11, ..], ..]`` of a symmetric rational matrix."""
    n = len(gram)
    return [[rational_to_json(gram[i][j]) for j in range(i, n)] for i in range(n)]


def gram_from_json(rows: Any) -> list[list[Fraction]]:
    """Inverse of :func:`gram_to_json` (the full symmetric matrix); ValueError if malformed."""
    if not isinstance(rows, list):
        raise ValueError("exact Gram matrix: expected a list of upper-triangle rows")
    n = len(rows)
    g = [[Fraction(0)] * n for _ in range(n)]
    for i, row in enumerate(rows):
        if not isinstance(row, list) or len(row) != n - i:
            raise ValueError(f"exact Gram matrix: row {i} must have {n - i} entries (upper triangle)")
        for off, v in enumerate(row):
            g[i][i + off] = g[i + off][i] = rational_from_json(v)
    return g
