"""The monomial bases of the SOS conditions (uavcert.bases), against bases worked out by hand.

No solver: :func:`condition_bases` is numpy only.
"""

from __future__ import annotations

import numpy as np
import pytest

from uavcert.bases import condition_bases
from uavcert.problem import BarrierProblem

V3 = ("x", "y", "p")  # y (index 1) is the invariant variable below
BOX3 = ("1 - x^2", "1 - y^2", "1 - p^2")


def rows(a: np.ndarray) -> set[tuple[int, ...]]:
    return {tuple(r) for r in np.asarray(a).tolist()}


def plane(degree: int = 2, **kw) -> BarrierProblem:
    return BarrierProblem.from_expressions(
        variables=("x", "y"), field=("-x", "-y"), initial=("1 - x^2 - y^2",), unsafe=("x - 2",),
        domain=(("4 - x^2", "4 - y^2"),), degree=degree, **kw)


def corridor(degree: int = 2, **kw) -> BarrierProblem:
    """A field free of y (x' = -p, y' = 1, p' = -x - p): y may be left out of the bases."""
    kw.setdefault("domain", (BOX3,))
    kw.setdefault("unsafe", ("x - 0.8",))
    return BarrierProblem.from_expressions(
        variables=V3, field=("-p", "1", "-x - p"), initial=BOX3, degree=degree, invariant_variables=(1,), **kw)


def test_dense_degree_2_in_two_variables_is_one_x_y():
    prob = plane()
    cb = condition_bases(prob, "initial", 0, prob.initial, 2, {})
    assert cb.form == "dense"
    assert cb.basis.tolist() == [[0, 0], [1, 0], [0, 1]]  # 1, x, y
    assert [b.tolist() for b in cb.multiplier_bases] == [[[0, 0]]]  # deg L + deg g <= 2: L constant
    assert cb.dropped == (False,)


def test_dense_degree_4_fills_the_multipliers_up_to_the_degree():
    prob = plane(degree=4)
    cb = condition_bases(prob, "initial", 0, prob.initial, 4, {})
    assert cb.basis.tolist() == [[0, 0], [1, 0], [0, 1], [2, 0], [1, 1], [0, 2]]
    assert rows(cb.multiplier_bases[0]) == {(0, 0), (1, 0), (0, 1)}  # L of degree 2 times a quadratic g
    # A linear set polynomial (x - 2): deg L <= 3, even, so 2 again.
    cu = condition_bases(prob, "unsafe", 0, prob.unsafe, 4, {})
    assert rows(cu.multiplier_bases[0]) == {(0, 0), (1, 0), (0, 1)}
    assert len(cu.basis) == 6


def test_an_explicit_multiplier_degree_widens_the_gram_basis():
    prob = plane(multiplier_degree=2)
    cb = condition_bases(prob, "initial", 0, prob.initial, 2, {})
    assert rows(cb.multiplier_bases[0]) == {(0, 0), (1, 0), (0, 1)}
    assert len(cb.basis) == 6  # L g reaches degree 4: half-degree 2


def test_sparse_form_leaves_the_invariant_variable_out_and_drops_its_interval():
    prob = corridor()
    sets = prob.derivative_sets(0)
    cb = condition_bases(prob, "derivative", 0, sets, 2, {1: 0})  # the target has no y
    assert cb.form == "sparse"
    assert cb.dropped == (False, True, False)  # 1 - y^2 is dropped (multiplier 0)
    assert cb.multiplier_bases[1].shape == (0, 3)
    assert rows(cb.multiplier_bases[0]) == rows(cb.multiplier_bases[2]) == {(0, 0, 0)}
    assert cb.basis.tolist() == [[0, 0, 0], [1, 0, 0], [0, 0, 1]]  # 1, x, p: no y
    assert not np.any(cb.basis[:, 1])


def test_a_set_mixing_the_invariant_variable_gives_the_affine_form():
    prob = corridor(domain=(("1 - x^2", "x + y", "1 - p^2"),))
    cb = condition_bases(prob, "derivative", 0, prob.derivative_sets(0), 2, {1: 0})
    assert cb.form == "affine"
    assert cb.dropped == (False, False, False)  # dropping x + y >= 0 would widen the set in x
    assert all(not np.any(b[:, 1]) for b in cb.multiplier_bases)  # multipliers free of y
    assert rows(cb.basis) == {(0, 0, 0), (1, 0, 0), (0, 0, 1), (0, 1, 0)}  # 1, x, p, y


def test_affine_form_has_degree_at_most_one_in_the_invariant_variable():
    prob = corridor(degree=4)
    # B's clock term c_y y: the unsafe target is of degree 1 in y.
    cb = condition_bases(prob, "unsafe", 0, prob.unsafe, 4, {1: 1})
    assert cb.form == "affine"
    present = {(0, 0, 0), (1, 0, 0), (0, 0, 1), (2, 0, 0), (1, 0, 1), (0, 0, 2)}
    times_y = {(0, 1, 0), (1, 1, 0), (0, 1, 1)}
    assert rows(cb.basis) == present | times_y
    assert cb.basis[:, 1].max() == 1
    assert all(not np.any(b[:, 1]) for b in cb.multiplier_bases)


@pytest.mark.parametrize(("in_target", "unsafe"), [(3, ("x - 0.8",)), (1, ("x - 0.8", "1 - y^4"))])
def test_degree_above_two_in_the_invariant_variable_keeps_the_dense_form(in_target, unsafe):
    prob = corridor(degree=4, unsafe=unsafe)
    cb = condition_bases(prob, "unsafe", 0, prob.unsafe, 4, {1: in_target})
    assert cb.form == "dense"
    assert len(cb.basis) == 10  # every monomial of degree <= 2 in x, y, p
    assert (0, 2, 0) in rows(cb.basis)


def test_disturbance_adds_the_w_box_and_a_w_block_to_the_gram_basis():
    kw = dict(variables=("x",), field=("-x",), initial=("0.25 - x^2",), unsafe=("x - 2",),
              domain=(("1 - x^2",),), degree=2, disturbance=(0.1,))
    prob = BarrierProblem.from_expressions(**kw)
    sets = prob.derivative_sets(0)  # 1 - x^2, then 0.01 - w^2
    cb = condition_bases(prob, "derivative", 0, sets, 2, {})
    assert [b.tolist() for b in cb.multiplier_bases] == [[[0, 0]], [[0, 0]]]
    assert cb.basis.tolist() == [[0, 0], [1, 0], [0, 1]]  # 1, x, then w * 1
    # The other conditions are not lifted: no w column.
    assert condition_bases(prob, "initial", 0, prob.initial, 2, {}).basis.shape == (2, 1)
    # disturbance_degree = 1: the w box's multiplier and the w block go up to degree 1 in x.
    wide = BarrierProblem.from_expressions(**kw, disturbance_degree=1)
    cw = condition_bases(wide, "derivative", 0, wide.derivative_sets(0), 2, {})
    assert cw.multiplier_bases[1].tolist() == [[0, 0], [1, 0]]
    assert cw.basis.tolist() == [[0, 0], [1, 0], [0, 1], [1, 1]]  # 1, x, w, x w
