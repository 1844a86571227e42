"""The monomial bases of each SOS condition of a barrier program (numpy only, no solver).

Every condition ``target - sum_k L_k g_k = m^T G m`` of :func:`uavcert.barrier.search_barrier`
needs a monomial basis for each multiplier ``L_k`` and a Gram basis ``m``. Without
:attr:`~uavcert.problem.BarrierProblem.invariant_variables` both hold all monomials up to
the degree the condition needs (the *dense* form). With them, each condition gets one of
three forms:

* *sparse*, where the target leaves every invariant variable out and the sets involve them
  only in set polynomials of these variables alone (the domain's y interval; dropping a
  slanted edge would widen the set in x): multipliers and Gram basis in the present
  variables only, and those set polynomials are dropped (multiplier 0, empty basis). The
  condition then holds on a larger set, which is sound.
* *affine*, where target and sets are of degree <= 2 in each invariant variable (B's clock
  terms ``c_j z_j``, times a multiplier L): multipliers in the present variables, a Gram
  basis of degree <= 1 in the invariant ones.
* *dense* otherwise.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from uavcert.polynomial import Polynomial, monomial_exponents
from uavcert.problem import BarrierProblem, _involves

__all__ = ["ConditionBases", "condition_bases"]

IntArray = NDArray[np.int64]


def _even_up(d: int) -> int:
    return d + (d % 2)


def _pad(exponents: IntArray, n: int) -> IntArray:
    """Exponent rows padded with zero columns to ``n`` variables."""
    out = np.zeros((exponents.shape[0], n), dtype=np.int64)
    out[:, : exponents.shape[1]] = exponents
    return out


def _degree_in(poly: Polynomial, variable: int) -> int:
    """The highest exponent of ``variable`` in a nonzero term of ``poly`` (0 if none)."""
    live = poly.coefficients != 0
    return int(poly.monomials[live][:, variable].max(initial=0))


def _affine_basis(k: int, present: tuple[int, ...], half: int, linear: tuple[int, ...]) -> IntArray:
    """A Gram basis for a target of degree <= 2 in each ``z_j`` of ``linear``.

    The monomials of the present variables up to ``half``, and ``z_j`` times those of one
    degree less.
    """
    blocks = [monomial_exponents(k, half, variables=present)]
    for j in linear:
        if half >= 1:
            blk = monomial_exponents(k, half - 1, variables=present)
            blk[:, j] += 1
            blocks.append(blk)
    return np.concatenate(blocks)


@dataclass(frozen=True)
class ConditionBases:
    """The monomial bases of one SOS condition, as :func:`condition_bases` chooses them.

    Attributes
    ----------
    form
        ``"dense"``, ``"sparse"`` or ``"affine"`` (see the module docstring).
    multiplier_bases
        One ``(b, n)`` exponent array per set polynomial, ``n`` the number of the
        condition's variables: the ``k`` state variables, or for a derivative condition
        with a disturbance :attr:`~uavcert.problem.BarrierProblem.derivative_variables`.
        ``(0, n)`` where the set polynomial is dropped.
    dropped
        Per set polynomial: left out (the sparse form; its multiplier is 0).
    basis
        ``(m, n)`` exponents of the Gram basis.
    """

    form: str
    multiplier_bases: tuple[IntArray, ...]
    dropped: tuple[bool, ...]
    basis: IntArray


def condition_bases(
    problem: BarrierProblem,
    name: str,
    piece: int,
    sets: Sequence[Polynomial],
    degree: int,
    target_degrees: Mapping[int, int],
) -> ConditionBases:
    """The multiplier and Gram bases of one condition of ``problem``.

    Each multiplier of a set polynomial ``g`` gets the largest even degree with
    ``deg L + deg g <= D`` (``D`` is ``degree`` rounded up to even), or
    ``problem.multiplier_degree``; the Gram basis has half the (even) degree the target
    and every ``L g`` reach. A derivative condition with a disturbance also carries the
    box ``delta_j^2 - w_j^2`` per disturbed rate: its multiplier and a Gram block
    ``w_j * m_r(z)`` cover the terms linear in ``w_j`` (half-degree ``r`` from
    ``problem.disturbance_degree``, or the smallest that covers ``q dB/dz_j``).

    Parameters
    ----------
    problem
        The barrier problem.
    name
        ``"initial"``, ``"unsafe"``, ``"derivative"`` or ``"lower"``.
    piece
        The domain piece of a derivative condition (0 for the others).
    sets
        The condition's set polynomials (for a derivative condition
        :meth:`~uavcert.problem.BarrierProblem.derivative_sets`).
    degree
        Degree of the condition's target, from the problem's degrees.
    target_degrees
        The target's degree in each invariant variable, ``{j: degree}`` for every ``j`` in
        ``problem.invariant_variables`` (``{}`` without them).

    Examples
    --------
    >>> prob = BarrierProblem.from_expressions(variables=("x", "y"), field=("-x", "-y"),
    ...     initial=("1 - x^2 - y^2",), unsafe=("x - 2",), domain=((),), degree=2)
    >>> cb = condition_bases(prob, "initial", 0, prob.initial, 2, {})
    >>> cb.form, cb.basis.tolist(), [b.tolist() for b in cb.multiplier_bases]
    ('dense', [[0, 0], [1, 0], [0, 1]], [[[0, 0]]])
    """
    k = problem.n_vars
    invariant, present = problem.invariant_variables, problem.present_variables
    lifted = name == "derivative" and bool(problem.disturbed)
    n_all = len(problem.derivative_variables)
    n = n_all if lifted else k
    q_deg = max(problem.denominator.degree, 0) if problem.denominator is not None else 0
    r_w = problem.disturbance_degree

    def mono(half: int, sparse: bool) -> IntArray:
        return monomial_exponents(k, half, variables=present if sparse else None)

    in_target = {j: int(target_degrees[j]) for j in invariant}
    mixed = [g for g in sets if _involves(g, invariant) and _involves(g, present)]
    sparse = bool(invariant) and all(d == 0 for d in in_target.values()) and not mixed
    in_sets = {j: max((_degree_in(g, j) for g in sets), default=0) for j in invariant}
    affine = bool(invariant) and not sparse and all(max(in_target[j], in_sets[j]) <= 2 for j in invariant)
    lean = sparse or affine
    top = _even_up(max(degree, 0))
    reach = top
    mult_bases: list[IntArray] = []
    dropped: list[bool] = []
    for j, g in enumerate(sets):
        gdeg = max(g.degree, 0)
        is_w_box = lifted and j >= len(problem.domain[piece])
        if sparse and _involves(g, invariant):
            # Dropped: multiplier 0 (empty basis); the condition then holds on a larger set.
            mult_bases.append(np.zeros((0, n), dtype=np.int64))
            dropped.append(True)
            continue
        if is_w_box:
            # delta^2 - w^2: its multiplier mu(z) carries the w^2 block of the Gram.
            half_w = r_w if r_w is not None else max(0, q_deg + problem.degree - 1 - top // 2)
            mb = _pad(mono(half_w, lean), n_all)
            mdeg = 2 * half_w
        else:
            if problem.multiplier_degree is not None:
                mdeg = problem.multiplier_degree
            else:
                mdeg = max(0, 2 * ((top - gdeg) // 2))
            mb = mono(mdeg // 2, lean)
            if lifted:
                mb = _pad(mb, n_all)
        mult_bases.append(mb)
        dropped.append(False)
        if not is_w_box:
            reach = max(reach, mdeg + gdeg)
    z_basis_half = _even_up(reach) // 2
    if affine:
        linear = tuple(j for j in invariant if in_target[j] or in_sets[j])
        basis = _affine_basis(k, present, z_basis_half, linear)
    else:
        basis = mono(z_basis_half, sparse)
    if lifted:
        # Half-degree of the w_j * m_r(z) Gram blocks: cover the z-degree of q dB/dz_j.
        half_w = r_w if r_w is not None else max(0, q_deg + problem.degree - 1 - z_basis_half)
        blocks = [_pad(basis, n_all)]
        for i in range(len(problem.disturbed)):
            blk = _pad(mono(half_w, lean), n_all)
            blk[:, k + i] = 1
            blocks.append(blk)
        basis = np.concatenate(blocks)
    form = "sparse" if sparse else "affine" if affine else "dense"
    return ConditionBases(form, tuple(mult_bases), tuple(dropped), basis)
