"""The direct Clarabel path (uavcert._clarabel): programs with closed-form optima.

Each program is solved three ways: the closed form by hand, Drake's bundled Clarabel
(an independent translation of the same program), and :func:`uavcert._clarabel.solve`.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from pydrake.solvers import ClarabelSolver, MathematicalProgram, MathematicalProgramResult
from pydrake.symbolic import Polynomial as DrakePolynomial
from pydrake.symbolic import Variables

from uavcert import _clarabel, _sos

pytestmark = pytest.mark.skipif(not _clarabel.available(), reason="the clarabel package is not installed")


def _every_kind() -> tuple[MathematicalProgram, dict[str, object]]:
    """One variable block per constraint kind, each with a known optimum.

    - PSD: min trace X, X 2x2, X_01 = 1 -> X = [[1, 1], [1, 1]] (trace 2).
    - Linear inequality and bounds: min u + 2w, u + w >= 3, 0 <= w <= 5, u <= 1 -> u = 1, w = 2.
    - Lorentz cone: min t, t >= |(a - 1, b - 2)|, a = b = 0 -> t = sqrt(5).
    - Rotated Lorentz cone: min c + d, c d >= 4 -> c = d = 2.
    - Quadratic cost: min (e - 3)^2 -> e = 3.
    """
    prog = MathematicalProgram()
    x = prog.NewSymmetricContinuousVariables(2, "X")
    prog.AddPositiveSemidefiniteConstraint(x)
    prog.AddLinearEqualityConstraint(x[0, 1] == 1.0)
    prog.AddLinearCost(x[0, 0] + x[1, 1])
    u, w = prog.NewContinuousVariables(2, "uw")
    prog.AddLinearConstraint(u + w >= 3.0)
    prog.AddBoundingBoxConstraint(0.0, 5.0, w)
    prog.AddLinearConstraint(u <= 1.0)
    prog.AddLinearCost(u + 2.0 * w)
    a, b, t = prog.NewContinuousVariables(3, "abt")
    prog.AddLinearEqualityConstraint(a == 0.0)
    prog.AddLinearEqualityConstraint(b == 0.0)
    prog.AddLorentzConeConstraint(np.array([t, a - 1.0, b - 2.0]))
    prog.AddLinearCost(t)
    c, d = prog.NewContinuousVariables(2, "cd")
    prog.AddRotatedLorentzConeConstraint(np.array([c, d, 2.0 + 0.0 * c]))
    prog.AddLinearCost(c + d)
    (e,) = prog.NewContinuousVariables(1, "e")
    prog.AddQuadraticCost((e - 3.0) ** 2)
    return prog, {"X": x, "u": u, "w": w, "t": t, "c": c, "d": d, "e": e}


def test_every_kind_reaches_the_closed_form_optimum():
    prog, v = _every_kind()
    ours = _clarabel.solve(prog)
    assert ours.is_success(), ours.status
    np.testing.assert_allclose(ours.GetSolution(v["X"]), [[1.0, 1.0], [1.0, 1.0]], atol=1e-6)
    assert ours.GetSolution(v["u"]) == pytest.approx(1.0, abs=1e-6)
    assert ours.GetSolution(v["w"]) == pytest.approx(2.0, abs=1e-6)
    assert ours.GetSolution(v["t"]) == pytest.approx(math.sqrt(5.0), abs=1e-6)
    assert ours.GetSolution(v["c"]) == pytest.approx(2.0, abs=1e-5)
    assert ours.GetSolution(v["d"]) == pytest.approx(2.0, abs=1e-5)
    assert ours.GetSolution(v["e"]) == pytest.approx(3.0, abs=1e-6)
    drake = ClarabelSolver().Solve(prog)
    assert drake.is_success()
    np.testing.assert_allclose(ours.get_x_val(), drake.get_x_val(), atol=1e-5)


def test_cones_of_one_kind_keep_their_own_variables():
    """Cones of one kind share one block of rows: interleaved, each keeps its own variables and optimum.

    min trace X + trace Y + t1 + t2 with X 2x2, X_01 = 1 (trace 2); Y 3x3, Y_02 = 1 (trace 2);
    t1 >= |(1, 2)| (sqrt 5) and t2 >= |(3, 4)| (5).
    """
    prog = MathematicalProgram()
    x = prog.NewSymmetricContinuousVariables(2, "X")
    (t1,) = prog.NewContinuousVariables(1, "t1")
    prog.AddPositiveSemidefiniteConstraint(x)
    prog.AddLorentzConeConstraint(np.array([t1, 1.0 + 0.0 * t1, 2.0 + 0.0 * t1]))
    y = prog.NewSymmetricContinuousVariables(3, "Y")
    (t2,) = prog.NewContinuousVariables(1, "t2")
    prog.AddPositiveSemidefiniteConstraint(y)
    prog.AddLorentzConeConstraint(np.array([t2, 3.0 + 0.0 * t2, 4.0 + 0.0 * t2]))
    prog.AddLinearEqualityConstraint(x[0, 1] == 1.0)
    prog.AddLinearEqualityConstraint(y[0, 2] == 1.0)
    prog.AddLinearCost(x[0, 0] + x[1, 1] + y[0, 0] + y[1, 1] + y[2, 2] + t1 + t2)
    ours = _clarabel.solve(prog)
    assert ours.is_success(), ours.status
    np.testing.assert_allclose(ours.GetSolution(x), [[1.0, 1.0], [1.0, 1.0]], atol=1e-6)
    np.testing.assert_allclose(ours.GetSolution(y), [[1.0, 0.0, 1.0], [0.0, 0.0, 0.0], [1.0, 0.0, 1.0]], atol=1e-5)
    assert ours.GetSolution(t1) == pytest.approx(math.sqrt(5.0), abs=1e-6)
    assert ours.GetSolution(t2) == pytest.approx(5.0, abs=1e-6)


def test_sos_polynomial_solution_matches_drakes():
    """min gamma such that x^4 - 3 x^2 + gamma is SOS: gamma = 9/4 (the minimum of x^4 - 3x^2 is -9/4)."""
    prog = MathematicalProgram()
    x = prog.NewIndeterminates(1, "x")
    (gamma,) = prog.NewContinuousVariables(1, "gamma")
    p = DrakePolynomial(x[0] ** 4 - 3 * x[0] ** 2 + gamma, Variables(x))
    prog.AddSosConstraint(p)
    prog.AddLinearCost(gamma)
    ours = _clarabel.solve(prog)
    assert ours.is_success()
    assert ours.GetSolution(gamma) == pytest.approx(9.0 / 4.0, abs=1e-6)
    value = ours.GetSolution(p)
    coefs = {m.total_degree(): c.Evaluate() for m, c in value.monomial_to_coefficient_map().items()}
    assert coefs == pytest.approx({0: 9.0 / 4.0, 2: -3.0, 4: 1.0}, abs=1e-6)


def test_infeasible_program_is_reported_infeasible():
    prog = MathematicalProgram()
    (y,) = prog.NewContinuousVariables(1, "y")
    prog.AddLinearConstraint(y >= 2.0)
    prog.AddLinearConstraint(y <= 1.0)
    result, status, _ = _sos.solve(prog, "clarabel")
    assert status == "infeasible"
    assert isinstance(result, _clarabel.ConicResult)
    assert not result.is_success()


def test_untranslated_program_falls_back_to_drake():
    """An exponential cone is not translated: the fast path declines and Drake's Clarabel answers.

    min s such that s >= exp(r), r = 1 (z = (s, 1, r) in Drake's exponential cone
    z0 >= z1 exp(z2 / z1)): s = e.
    """
    prog = MathematicalProgram()
    r, s = prog.NewContinuousVariables(2, "rs")
    prog.AddLinearEqualityConstraint(r == 1.0)
    prog.AddExponentialConeConstraint(np.array([[0.0, 1.0], [0.0, 0.0], [1.0, 0.0]]), np.array([0.0, 1.0, 0.0]),
                                      np.array([r, s]))
    prog.AddLinearCost(s)
    with pytest.raises(_clarabel.Unsupported):
        _clarabel.solve(prog)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # an expected decline is silent
        result, status, _ = _sos.solve(prog, "clarabel")
    assert status == "solved" and isinstance(result, MathematicalProgramResult)
    assert result.GetSolution(s) == pytest.approx(math.e, rel=1e-5)


def test_a_failure_of_the_fast_path_is_said_and_drake_answers(monkeypatch):
    def broken(prog, **kwargs):
        raise ZeroDivisionError("boom")

    monkeypatch.setattr(_clarabel, "solve", broken)
    prog, _ = _every_kind()
    with pytest.warns(RuntimeWarning, match="ZeroDivisionError: boom"):
        result, status, _ = _sos.solve(prog, "clarabel")
    assert status == "solved" and isinstance(result, MathematicalProgramResult)
    assert "faer" not in _sos.solver_status_name(result)


def test_status_text_names_the_direct_backend():
    prog, _ = _every_kind()
    result, status, _ = _sos.solve(prog, None)
    assert status == "solved"
    assert _sos.solver_status_name(result) == "kSolutionFound (Clarabel-faer: Solved)"
    result, _, _ = _sos.solve(prog, "drake-clarabel")
    assert _sos.solver_status_name(result).startswith("kSolutionFound (Clarabel")
    assert "faer" not in _sos.solver_status_name(result)
