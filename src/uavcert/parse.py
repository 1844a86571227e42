"""A safe reader of polynomials: strings (no ``eval``), sympy expressions and numbers.

:func:`parse_polynomial` turns ``"(x - 1)^2 + 3*y/2"`` into a
:class:`~uavcert.polynomial.Polynomial` whose column ``j`` is ``variables[j]``.
"""

from __future__ import annotations

import math
import numbers
import re
from typing import Any

from uavcert.polynomial import Polynomial

__all__ = ["parse_polynomial", "variable_names"]


_TOKEN = re.compile(
    r"\s*(?:(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)|(?P<name>[A-Za-z_][A-Za-z_0-9]*)"
    r"|(?P<op>\*\*|[-+*/^()]))"
)
_MAX_POWER = 64


class _Parser:
    """Recursive descent over ``+ - * / ^ ** ( )``, numbers and variable names."""

    def __init__(self, text: str, variables: tuple[str, ...]) -> None:
        self.text = text
        self.index = {n: i for i, n in enumerate(variables)}
        self.k = len(variables)
        self.tokens: list[tuple[str, str, int]] = []
        pos = 0
        stripped = text.rstrip()
        while pos < len(stripped):
            m = _TOKEN.match(stripped, pos)
            if m is None or m.end() == pos:
                at = pos + len(stripped[pos:]) - len(stripped[pos:].lstrip())
                raise self.error(f"unexpected character {stripped[at]!r} at position {at}")
            kind = m.lastgroup or ""
            self.tokens.append((kind, m.group(kind), m.start(kind)))
            pos = m.end()
        self.pos = 0

    def error(self, why: str) -> ValueError:
        shown = self.text if len(self.text) <= 80 else self.text[:77] + "..."
        return ValueError(f"cannot read polynomial {shown!r}: {why}")

    def peek(self) -> tuple[str, str, int] | None:
        return self.tokens[self.pos] if self.pos < len(self.tokens) else None

    def take(self, *ops: str) -> str | None:
        tok = self.peek()
        if tok is not None and tok[0] == "op" and tok[1] in ops:
            self.pos += 1
            return tok[1]
        return None

    def parse(self) -> Polynomial:
        if not self.tokens:
            raise self.error("empty expression")
        out = self.expr()
        tok = self.peek()
        if tok is not None:
            raise self.error(f"unexpected {tok[1]!r} at position {tok[2]}")
        return out

    def expr(self) -> Polynomial:
        out = self.term()
        while (op := self.take("+", "-")) is not None:
            rhs = self.term()
            out = out + rhs if op == "+" else out - rhs
        return out

    def term(self) -> Polynomial:
        out = self.unary()
        while (op := self.take("*", "/")) is not None:
            rhs = self.unary()
            if op == "*":
                out = out * rhs
            else:
                c = self.constant(rhs, "division is only by a nonzero constant")
                if c == 0.0:
                    raise self.error("division by zero")
                out = out * (1.0 / c)
        return out

    def unary(self) -> Polynomial:
        if self.take("-") is not None:
            return -self.unary()
        if self.take("+") is not None:
            return self.unary()
        return self.power()

    def power(self) -> Polynomial:
        base = self.atom()
        if self.take("^", "**") is None:
            return base
        e = self.constant(self.unary(), "exponents must be constant")
        if e != int(e) or e < 0:
            raise self.error(f"exponent must be a non-negative integer, got {e:g}")
        if e > _MAX_POWER:
            raise self.error(f"exponent {int(e)} exceeds {_MAX_POWER}")
        out = Polynomial.constant(1.0, self.k)
        for _ in range(int(e)):
            out = out * base
        return out

    def atom(self) -> Polynomial:
        tok = self.peek()
        if tok is None:
            raise self.error("unexpected end of expression")
        kind, text, at = tok
        self.pos += 1
        if kind == "num":
            value = float(text)
            if not math.isfinite(value):
                raise self.error(f"number {text} at position {at} is not finite in double precision")
            return Polynomial.constant(value, self.k)
        if kind == "name":
            if text not in self.index:
                known = ", ".join(self.index)
                raise self.error(f"unknown name {text!r} at position {at} (variables: {known})")
            return Polynomial.variable(self.index[text], self.k)
        if text == "(":
            out = self.expr()
            if self.take(")") is None:
                raise self.error(f"missing ')' for '(' at position {at}")
            return out
        raise self.error(f"unexpected {text!r} at position {at}")

    def constant(self, p: Polynomial, why: str) -> float:
        p = p.simplified()
        if p.degree > 0:
            raise self.error(why)
        return float(p.coefficients.sum()) if p.coefficients.size else 0.0


def variable_names(variables: Any, argument: str = "variables") -> tuple[str, ...]:
    """Names of ``variables``: strings, sympy symbols, or one string of names (``"x y"`` or ``"x, y"``).

    Raises
    ------
    TypeError
        Anything else (the argument is named in the message).

    Examples
    --------
    >>> variable_names("x1, x2"), variable_names(["a", "b"])
    (('x1', 'x2'), ('a', 'b'))
    """
    if isinstance(variables, str):
        items: list[Any] = [v for v in re.split(r"[\s,]+", variables.strip()) if v]
    elif _is_sympy(variables) and getattr(variables, "is_Symbol", False):
        items = [variables]
    else:
        try:
            items = list(variables)
        except TypeError:
            raise TypeError(
                f"{argument}: expected names or sympy symbols, got {type(variables).__name__}"
            ) from None
    out = []
    for v in items:
        if isinstance(v, str):
            out.append(v)
        elif _is_sympy(v) and getattr(v, "is_Symbol", False):
            out.append(str(v))
        else:
            raise TypeError(f"{argument}: expected names or sympy symbols, got {v!r} ({type(v).__name__})")
    return tuple(out)


def _is_sympy(obj: Any) -> bool:
    return type(obj).__module__.split(".")[0] == "sympy"


def _non_polynomial_term(expr: Any, variables: tuple[str, ...]) -> Any | None:
    """The first sub-expression of ``expr`` that is not polynomial in ``variables`` (None if all are)."""
    import sympy

    names = set(variables)
    for sub in sympy.preorder_traversal(expr):
        if not (sub.free_symbols and {str(s) for s in sub.free_symbols} & names):
            continue
        if isinstance(sub, sympy.Function) or isinstance(sub, sympy.Piecewise):
            return sub
        if isinstance(sub, sympy.Pow):
            e = sub.exp
            if not (e.is_Integer and int(e) >= 0) and sub.base.free_symbols:
                return sub
    return None


def _from_sympy(expr: Any, variables: tuple[str, ...]) -> Polynomial:
    import sympy

    k = len(variables)
    shown = str(expr) if len(str(expr)) <= 80 else str(expr)[:77] + "..."
    by_name: dict[str, Any] = {}
    for s in expr.free_symbols:
        name = str(s)
        if name not in variables:
            raise ValueError(
                f"cannot read polynomial {shown}: unknown name {name!r} (variables: {', '.join(variables)})"
            )
        if name in by_name and by_name[name] != s:
            raise ValueError(f"cannot read polynomial {shown}: two different symbols named {name!r}")
        by_name[name] = s
    bad = _non_polynomial_term(expr, variables)
    if bad is not None:
        raise ValueError(
            f"cannot read polynomial {shown}: the term {bad} is not polynomial in "
            f"{', '.join(variables)} (sin, cos, exp, roots and division by a variable are not supported; "
            "find_barrier(..., recast_trig=True) recasts sin(v), cos(v) of a variable as two new states)"
        )
    gens = [by_name.get(n, sympy.Symbol(n)) for n in variables]
    try:
        poly = sympy.Poly(expr, *gens)
    except sympy.PolynomialError as exc:
        raise ValueError(
            f"cannot read polynomial {shown}: not a polynomial in {', '.join(variables)} ({exc})"
        ) from None
    terms: dict[tuple[int, ...], float] = {}
    for mono, coef in poly.terms():
        try:
            c = float(coef)
        except (TypeError, ValueError):
            raise ValueError(f"cannot read polynomial {shown}: coefficient {coef} is not a number") from None
        if not math.isfinite(c):
            raise ValueError(f"cannot read polynomial {shown}: coefficient {coef} is not finite")
        if c != 0.0:
            terms[tuple(int(e) for e in mono)] = c
    return Polynomial.from_terms(terms, k) if terms else Polynomial.zero(k)


def parse_polynomial(expr: Any, variables: tuple[str, ...]) -> Polynomial:
    """Read ``expr`` as a polynomial in ``variables`` (column ``j`` is ``variables[j]``).

    ``expr`` is a uavcert :class:`~uavcert.polynomial.Polynomial` (returned as is), a real number, a sympy
    expression, or a string over numbers, the variable names, ``+ - * / ^ **`` and
    parentheses. Strings are read by a small parser that evaluates nothing else
    (no ``eval``); division is only by a nonzero constant, powers only by non-negative
    integer constants.

    Raises
    ------
    ValueError
        An unknown name, a non-polynomial (``1/x``, ``sqrt(x)``), a syntax error, or a
        Polynomial with the wrong number of variables.

    Examples
    --------
    >>> sorted(parse_polynomial("(x - 1)^2 + 3*y/2", ("x", "y")).terms().items())
    [((0, 0), 1.0), ((0, 1), 1.5), ((1, 0), -2.0), ((2, 0), 1.0)]
    >>> parse_polynomial("1/x", ("x",))
    Traceback (most recent call last):
    ...
    ValueError: cannot read polynomial '1/x': division is only by a nonzero constant
    """
    names = variable_names(variables)
    k = len(names)
    if isinstance(expr, Polynomial):
        if expr.n_vars != k:
            raise ValueError(f"polynomial has {expr.n_vars} variables, expected {k} {names}")
        return expr
    if isinstance(expr, str):
        parser = _Parser(expr, names)
        try:
            return parser.parse().simplified()
        except RecursionError:
            raise parser.error("nested too deeply") from None
    if isinstance(expr, numbers.Real) and not isinstance(expr, bool):
        return Polynomial.constant(float(expr), k).simplified()
    if _is_sympy(expr):
        if getattr(expr, "is_Relational", False) or not hasattr(expr, "free_symbols"):
            raise ValueError(f"cannot read polynomial {expr}: expected an expression, got {type(expr).__name__}")
        return _from_sympy(expr, names)
    raise ValueError(
        f"cannot read polynomial {expr!r}: expected a Polynomial, a number, a string or a "
        f"sympy expression, got {type(expr).__name__}"
    )
