"""The general engine: find_barrier on toy systems with known answers."""

import numpy as np
import pytest

from uavcert.engine import BarrierStatus, find_barrier
from uavcert.polynomial import Polynomial


def test_find_barrier_prajna_example():
    """Prajna & Jadbabaie (HSCC 2004), Example 1: a known safe system, strings parsed safely."""
    res = find_barrier(
        ["x2", "-x1 + x1^3/3 - x2"],
        ["x1", "x2"],
        initial=["0.25 - (x1 - 1.5)^2 - x2^2"],
        unsafe=["0.16 - (x1 + 1)^2 - (x2 + 1)^2"],
        domain=["9 - x1^2", "9 - x2^2"],
        degree=4,
        derivative_rate=0.1,
        sample_bounds=[(-3, 3), (-3, 3)],
        solver="csdp",
    )
    assert res.status is BarrierStatus.VERIFIED, res.checks.reasons
    # Independent of the checker: signs on the two discs, by brute force.
    t = np.linspace(0, 2 * np.pi, 200)
    r = np.sqrt(np.random.default_rng(0).uniform(0, 1, 200))
    x0 = np.column_stack([1.5 + 0.5 * r * np.cos(t), 0.5 * r * np.sin(t)])
    xu = np.column_stack([-1 + 0.4 * r * np.cos(t), -1 + 0.4 * r * np.sin(t)])
    assert np.all(res.evaluate(x0) <= 0) and np.all(res.evaluate(xu) > 0)
    # it prints as its message and the barrier's formula, which reads back as B (to its 4 digits)
    first, formula = str(res).splitlines()
    assert first == res.message and formula.startswith("B(x1, x2) = ")
    import re

    from uavcert.parse import parse_polynomial

    text = re.sub(r"(\d) (x)", r"\1*\2", formula.split(" = ", 1)[1]).replace("^", "**")
    pts = np.vstack([x0, xu])
    scale = np.abs(res.barrier.coefficients).sum()
    assert np.max(np.abs(parse_polynomial(text, ("x1", "x2")).evaluate(pts) - res.evaluate(pts))) < 1e-3 * scale


def test_find_barrier_reachable_unsafe_set_is_not_verified():
    res = find_barrier(
        ["1", "0"], ["x", "y"],
        initial=["0.01 - x^2 - y^2"], unsafe=["0.01 - (x - 1)^2 - y^2"],
        domain=["4 - x^2", "4 - y^2"], degree=4, solver="csdp", sample_bounds=[(-2, 2), (-2, 2)],
    )
    assert res.status is not BarrierStatus.VERIFIED
    assert not res.verified


def test_find_barrier_rejects_unknown_option():
    with pytest.raises(TypeError):
        find_barrier(["1"], ["x"], ["1 - x^2"], ["x - 2"], frobnicate=1)
    assert isinstance(Polynomial.constant(1.0, 1), Polynomial)


# ----------------------------------------------------------------------------- issue 17

STABLE = ["-x + y", "-x - y"]  # a stable focus: an equilibrium at the origin
DISC0 = ["0.25 - x^2 - y^2"]
HALF_PLANE = ["x - 2"]


def _signs_ok(res, x0, xu):
    return bool(np.all(res.evaluate(x0) <= 0) and np.all(res.evaluate(xu) > 0))


def _disc(cx, cy, r, n=300, seed=0):
    rng = np.random.default_rng(seed)
    t, rr = rng.uniform(0, 2 * np.pi, n), r * np.sqrt(rng.uniform(0, 1, n))
    return np.column_stack([cx + rr * np.cos(t), cy + rr * np.sin(t)])


def test_equilibrium_inside_domain_is_certified_by_a_decay_form():
    kw = dict(initial=DISC0, unsafe=HALF_PLANE, domain=["9 - x^2 - y^2"], degree=2)
    # dB/dt <= 0 alone cannot be proved with a positive definite Gram at the equilibrium.
    only_zero = find_barrier(STABLE, ["x", "y"], forms=(0.0,), **kw)
    assert only_zero.status is BarrierStatus.INFEASIBLE
    assert "as posed" in only_zero.status.value and "no barrier exists" not in only_zero.status.value.replace(
        "no proof that no barrier exists", "")
    res = find_barrier(STABLE, ["x", "y"], **kw)
    assert res.status is BarrierStatus.VERIFIED, res.message
    assert res.form is not None and res.form != "dB/dt <= 0"
    assert res.attempts[0][0] == "dB/dt <= 0" and "infeasible" in res.attempts[0][1]
    xu = np.column_stack([np.random.default_rng(1).uniform(2, 3, 200), np.random.default_rng(2).uniform(-1, 1, 200)])
    assert _signs_ok(res, _disc(0, 0, 0.5), xu)


def test_unbounded_domain_with_an_equilibrium():
    """On all of R^2 (domain None), the stable focus: certified by a decay form."""
    res = find_barrier(STABLE, ["x", "y"], initial=DISC0, unsafe=HALF_PLANE, domain=None, degree=2)
    assert res.status is BarrierStatus.VERIFIED, res.message
    assert res.form != "dB/dt <= 0"
    xu = np.column_stack([np.random.default_rng(1).uniform(2, 50, 200), np.random.default_rng(2).uniform(-50, 50, 200)])
    assert _signs_ok(res, _disc(0, 0, 0.5), xu)
    # An unstable node on R^2 reaches x >= 2 from the initial disc: never verified.
    assert not find_barrier(["x", "y"], ["x", "y"], initial=DISC0, unsafe=HALF_PLANE, domain=None, degree=2).verified


def test_union_initial_set_every_piece_certified():
    pieces = [["0.09 - (x - 1.5)^2 - y^2"], ["0.09 - (x + 1.5)^2 - y^2"]]
    kw = dict(unsafe=["0.09 - x^2 - (y - 2)^2"], domain=["16 - x^2 - y^2"], degree=2)
    res = find_barrier(["-x", "-y"], ["x", "y"], initial=pieces, **kw)
    assert res.status is BarrierStatus.VERIFIED, res.message
    assert _signs_ok(res, np.vstack([_disc(1.5, 0, 0.3), _disc(-1.5, 0, 0.3)]), _disc(0, 2, 0.3))
    # A second piece that overlaps the unsafe disc: no barrier can separate it.
    bad = [pieces[0], ["0.09 - x^2 - (y - 2.1)^2"]]
    assert not find_barrier(["-x", "-y"], ["x", "y"], initial=bad, **kw).verified


def test_box_parameter_must_hold_for_the_whole_box():
    kw = dict(initial=["0.25 - x^2"], unsafe=["x - 2"], domain=["9 - x^2"], degree=2)
    res = find_barrier(["-a*x"], ["x"], parameters={"a": (0.5, 1.5)}, **kw)
    assert res.status is BarrierStatus.VERIFIED, res.message
    assert res.variables == ("x", "a") and res.barrier is not None and res.barrier.n_vars == 2
    grid = np.array([[x, a] for x in np.linspace(-0.5, 0.5, 11) for a in np.linspace(0.5, 1.5, 5)])
    assert np.all(res.evaluate(grid) <= 0)
    # a in [-1, 1] includes growth x' = x: 0.5 reaches 2.
    assert not find_barrier(["-a*x"], ["x"], parameters={"a": (-1.0, 1.0)}, **kw).verified


def test_time_limit_fires_between_forms():
    res = find_barrier(STABLE, ["x", "y"], initial=DISC0, unsafe=HALF_PLANE, domain=["9 - x^2 - y^2"], degree=2,
                       time_limit=1e-9)
    assert res.status is BarrierStatus.TIME_LIMIT
    assert not res.verified and any("not tried" in o for _, o in res.attempts)
    with pytest.raises(ValueError, match="time_limit"):
        find_barrier(STABLE, ["x", "y"], DISC0, HALF_PLANE, time_limit=-1)


def test_sympy_symbols_expressions_and_callables():
    sympy = pytest.importorskip("sympy")
    x, y = sympy.symbols("x y")
    res = find_barrier([-x + y, -x - y], (x, y), initial=[sympy.Rational(1, 4) - x**2 - y**2], unsafe=[x - 2],
                       domain=[9 - x**2 - y**2], degree=2)
    assert res.status is BarrierStatus.VERIFIED, res.message
    res2 = find_barrier(lambda a, b: [-a + b, -a - b], "x y", initial=DISC0, unsafe=HALF_PLANE,
                        domain=["9 - x^2 - y^2"], degree=2)
    assert res2.status is BarrierStatus.VERIFIED
    # The same program either way: the same barrier.
    assert np.allclose(res.evaluate(_disc(0, 0, 2)), res2.evaluate(_disc(0, 0, 2)), atol=1e-6)
    with pytest.raises(TypeError, match="variables"):
        find_barrier(["x"], [1.5], ["1 - x^2"], ["x - 2"])
    with pytest.raises(TypeError, match=r"initial\[0\]"):
        find_barrier(["-x"], ["x"], [object()], ["x - 2"])


@pytest.mark.parametrize("deg", [0, 1, 3, 2.0, True, "4"])
def test_bad_degree_is_one_line_error(deg):
    with pytest.raises(ValueError, match="degree: must be an even integer >= 2"):
        find_barrier(["-x"], ["x"], ["1 - x^2"], ["x - 2"], degree=deg)


def test_non_polynomial_field_is_refused_naming_the_term():
    sympy = pytest.importorskip("sympy")
    x, y = sympy.symbols("x y")
    with pytest.raises(ValueError, match=r"f\[1\].*sin\(x\)") as err:
        find_barrier([y, -sympy.sin(x) - y], [x, y], initial=DISC0, unsafe=HALF_PLANE, degree=2)
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match=r"exp\(y\)"):
        find_barrier([y, sympy.exp(y)], [x, y], initial=DISC0, unsafe=HALF_PLANE, degree=2)
    with pytest.raises(ValueError, match="unknown name 'cos'"):
        find_barrier(["y", "-cos(x)"], ["x", "y"], initial=DISC0, unsafe=HALF_PLANE, degree=2)


def test_radial_form_certifies_van_der_pol_inside_its_unstable_cycle():
    """Reversed Van der Pol (FOSSIL's benchmark): the annulus 2.5 <= |x| <= 3 is unsafe.

    Trajectories just outside the unstable limit cycle reach it, so no pure decay form works
    (B would have to cross 0 upwards, or decay on a periodic orbit); dB/dt <= (|x|^2 - 1) B does.
    """
    kw = dict(initial=["0.25 - x^2 - y^2"], unsafe=[["x^2 + y^2 - 6.25", "9 - x^2 - y^2"]],
              domain=["9 - x^2", "9 - y^2"], degree=4, sample_bounds=[(-3, 3), (-3, 3)])
    field = ["y", "-0.5*(1 - x^2)*y - x"]
    assert find_barrier(field, "x y", forms=(0.0, 0.1, 1.0, 0.01), **kw).status is BarrierStatus.INFEASIBLE
    res = find_barrier(field, "x y", **kw)
    assert res.status is BarrierStatus.VERIFIED, res.message
    assert res.form == "dB/dt <= (|x|^2 - 1) B"
    ring = _disc(0, 0, 3, n=2000)
    ring = ring[np.hypot(ring[:, 0], ring[:, 1]) >= 2.5]
    assert _signs_ok(res, _disc(0, 0, 0.5), ring)
    with pytest.raises(ValueError, match="forms"):
        find_barrier(field, "x y", forms=("fast",), **kw)


def test_parse_polynomial_takes_sympy_symbols_as_variables():
    """The traceback of issue 17: sympy symbols as ``variables`` now work, and errors stay one line."""
    sympy = pytest.importorskip("sympy")
    from uavcert.parse import parse_polynomial

    x1, x2 = sympy.symbols("x1 x2")
    p = parse_polynomial(x1**2 - 3 * x2, (x1, x2))
    assert sorted(p.terms().items()) == [((0, 1), -3.0), ((2, 0), 1.0)]
    with pytest.raises(ValueError, match="unknown name 'z'.*variables: x1, x2"):
        parse_polynomial(sympy.Symbol("z") + x1, (x1, x2))
    with pytest.raises(ValueError, match=r"the term 1/x1 is not polynomial|the term x1\*\*\(-1\)"):
        parse_polynomial(1 / x1, (x1, x2))


def test_recast_trig_certifies_the_damped_pendulum_and_holds_along_real_trajectories():
    """x' = y, y' = -sin(x) - y with sin_x, cos_x as new states on the unit circle."""
    sympy = pytest.importorskip("sympy")
    x, y = sympy.symbols("x y")
    kw = dict(initial=[sympy.Rational(1, 16) - x**2 - y**2], unsafe=[y - 2], domain=[4 - x**2, 9 - y**2],
              degree=2, sample_bounds=[(-2, 2), (-3, 3)])
    with pytest.raises(ValueError, match=r"sin\(x\)"):
        find_barrier([y, -sympy.sin(x) - y], [x, y], **kw)
    res = find_barrier([y, -sympy.sin(x) - y], [x, y], recast_trig=True, **kw)
    assert res.status is BarrierStatus.VERIFIED, res.message
    assert res.variables == ("x", "y", "sin_x", "cos_x")
    # Euler steps of the real pendulum from the initial disc: B(x, y, sin x, cos x) stays <= 0.
    z = _disc(0, 0, 0.25, n=50)
    for _ in range(2000):
        lifted = np.column_stack([z, np.sin(z[:, 0]), np.cos(z[:, 0])])
        assert np.all(res.evaluate(lifted) <= 1e-9)
        z = z + 0.005 * np.column_stack([z[:, 1], -np.sin(z[:, 0]) - z[:, 1]])
