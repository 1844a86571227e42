"""The general engine: :func:`find_barrier` for any polynomial or rational vector field.

The same SOS search and independent checks as :func:`uavcert.pipeline.verify`, with the
sets given as polynomial inequalities ``g(x) >= 0`` in the caller's variables.
"""

from __future__ import annotations

import dataclasses
import enum
import numbers
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uavcert.barrier import search_barrier
from uavcert.check import BarrierCheck, check_barrier
from uavcert.exact import exact_check_barrier
from uavcert.parse import parse_polynomial, variable_names
from uavcert.polynomial import Polynomial
from uavcert.problem import BarrierProblem, BarrierSolution, SearchStatus
from uavcert.programs import sample_in
from uavcert.sets import exact_problem_sets

__all__ = ["BarrierResult", "BarrierStatus", "find_barrier", "DEFAULT_FORMS"]

FloatArray = NDArray[np.float64]



class BarrierStatus(enum.Enum):
    """Outcome of :func:`find_barrier`; the value is the message for the user."""

    VERIFIED = "verified: a barrier was found and every check after the solve passed, in floats and exactly"
    FAILED_CHECK = (
        "not verified: the solver returned a barrier but the independent checks rejected it "
        "(try another degree, a margin or a different solver)"
    )
    INFEASIBLE = (
        "infeasible as posed: the solver proved every tried SOS program (this degree, these forms, "
        "margins and multiplier degrees) infeasible; a higher degree, other multipliers or smaller "
        "margins may still succeed, and this is no proof that no barrier exists"
    )
    NUMERICAL = (
        "not verified: the solver stopped on a numerical problem (try solver='csdp', another degree, "
        "a bounded domain or scaled variables)"
    )
    TIME_LIMIT = "not verified: time_limit ran out before a form was certified (the forms not yet tried are listed)"
    ERROR = "not verified: the solver failed"


Form = float | tuple[float, str]
"""A derivative form: a rate ``r`` (``dB/dt <= -r B``) or ``(r, "radial")``: ``dB/dt <= (|x|^2 - r) B``."""

DEFAULT_FORMS: tuple[Form, ...] = (0.0, 0.1, 1.0, 0.01, (1.0, "radial"))
"""The derivative forms that :func:`find_barrier` tries, in order.

``0`` is ``dB/dt <= 0``; it cannot be certified where the field has an equilibrium in the
domain (the derivative condition's Gram matrix would have to vanish there, and the exact
check proves positive definiteness only). A rate ``> 0`` gives the slack ``-rate * B > 0``
wherever ``B < 0``, e.g. at a stable equilibrium inside ``{B <= 0}``. The last,
``(1, "radial")``, is ``dB/dt <= (|x|^2 - 1) B`` (``x`` the state variables): decay near
the origin, growth allowed far from it, as around an unstable limit cycle (a fixed
multiplier ``L = |x|^2`` of Prajna's ``L(x) B`` form; ``{B <= 0}`` is invariant by
Gronwall for any ``L``)."""


def _form_name(form: Form) -> str:
    if isinstance(form, tuple):
        return f"dB/dt <= (|x|^2 - {form[0]:g}) B"
    rate = form
    return "dB/dt <= 0" if rate == 0 else f"dB/dt <= -{rate:g} B" if rate > 0 else f"dB/dt <= {-rate:g} B"


def _form(form: Any) -> Form:
    if isinstance(form, tuple) and len(form) == 2 and form[1] == "radial":
        return (float(form[0]), "radial")
    if isinstance(form, bool) or not isinstance(form, numbers.Real):
        raise ValueError(f"forms: each is a rate or (rate, 'radial'), got {form!r}")
    return float(form)


@dataclass(frozen=True)
class BarrierResult:
    """What :func:`find_barrier` returns.

    Attributes
    ----------
    status
        :class:`BarrierStatus`.
    barrier
        The polynomial B (None when no candidate was found). With ``parameters``, B is a
        polynomial in the variables and then the parameters (its column order is
        :attr:`variables`).
    solution
        The raw search result (solver status, Gram matrices) of the attempt reported.
    checks
        The independent checks of that attempt.
    form
        The derivative condition that was certified (e.g. ``"dB/dt <= -0.1 B"``), or None.
    attempts
        ``(form, outcome)`` for every form tried, in order.
    seconds
        Wall-clock time of the whole call [s].
    variables
        The columns of :attr:`barrier`: the state variables, then the parameters.
    """

    status: BarrierStatus
    barrier: Polynomial | None
    solution: BarrierSolution
    checks: BarrierCheck
    form: str | None = None
    attempts: tuple[tuple[str, str], ...] = ()
    seconds: float = 0.0
    variables: tuple[str, ...] = ()

    @property
    def verified(self) -> bool:
        """True only when the status is VERIFIED."""
        return self.status is BarrierStatus.VERIFIED

    @property
    def message(self) -> str:
        """One line: the status, the certified form or what was tried."""
        tried = "; ".join(f"{f}: {o}" for f, o in self.attempts)
        if self.verified:
            return f"{self.status.value} (form {self.form}; {self.seconds:.2g} s)"
        return f"{self.status.value} [tried {tried}]"

    def __str__(self) -> str:
        """:attr:`message`, and the barrier as a formula in :attr:`variables` (4 significant digits)."""
        if self.barrier is None:
            return self.message
        names = self.variables if len(self.variables) == self.barrier.n_vars else None
        return f"{self.message}\nB({', '.join(names or ())}) = {self.barrier.to_text(names)}"

    def evaluate(self, points: FloatArray) -> FloatArray:
        """B at ``(n, k)`` points (NaN if there is no barrier); with parameters, their values are the last columns."""
        p = np.asarray(points, dtype=float)
        if self.barrier is None:
            return np.full(p.reshape(-1, len(self.solution.problem.variables)).shape[0], np.nan)
        return self.barrier.evaluate(p)


def _pieces(argument: str, sets: Any, names: tuple[str, ...]) -> list[tuple[Polynomial, ...]]:
    """A set given as inequalities ``[g1, g2]`` (one piece) or a union ``[[g1], [g2, g3]]`` (pieces)."""
    if isinstance(sets, (str, Polynomial)) or not isinstance(sets, Sequence):
        if _is_expr(sets):
            sets = [sets]
        else:
            raise TypeError(f"{argument}: expected a list of inequalities g >= 0 (or a list of such lists), "
                            f"got {type(sets).__name__}")
    items = list(sets)
    if items and all(isinstance(e, (list, tuple)) for e in items):
        if not all(items):
            raise ValueError(f"{argument}: an empty piece would be all of R^k; give its inequalities")
        return [tuple(_poly(f"{argument}[{i}][{j}]", g, names) for j, g in enumerate(pc))
                for i, pc in enumerate(items)]
    if any(isinstance(e, (list, tuple)) for e in items):
        raise TypeError(f"{argument}: mixes inequalities and lists of inequalities; give one or the other")
    if not items:
        raise ValueError(f"{argument}: needs at least one inequality g >= 0")
    return [tuple(_poly(f"{argument}[{j}]", g, names) for j, g in enumerate(items))]


def _is_expr(e: Any) -> bool:
    return isinstance(e, (str, Polynomial)) or type(e).__module__.split(".")[0] == "sympy"


def _poly(argument: str, e: Any, names: tuple[str, ...]) -> Polynomial:
    if not (_is_expr(e) or (isinstance(e, numbers.Real) and not isinstance(e, bool))):
        raise TypeError(f"{argument}: expected a string, a sympy expression, a number or a Polynomial, "
                        f"got {type(e).__name__}")
    try:
        return parse_polynomial(e, names)
    except ValueError as exc:
        raise ValueError(f"{argument}: {exc}") from None


def _field(f: Any, state: tuple[str, ...], names: tuple[str, ...]) -> list[Polynomial]:
    if callable(f) and not _is_expr(f):
        import sympy

        syms = [sympy.Symbol(n) for n in state]
        try:
            f = f(*syms)
        except Exception as exc:
            raise TypeError(f"f: calling it with sympy symbols {state} failed ({type(exc).__name__}: {exc})") from None
    if _is_expr(f) or not isinstance(f, (Sequence, np.ndarray)) and not hasattr(f, "__iter__"):
        raise TypeError(f"f: expected one expression per variable ({len(state)}), got {type(f).__name__}")
    comps = list(f)
    if len(comps) != len(state):
        raise ValueError(f"f: {len(comps)} components for {len(state)} variables {state}")
    return [_poly(f"f[{i}]", e, names) for i, e in enumerate(comps)]


def _interval(j: int, lo: float, hi: float, k: int) -> Polynomial:
    """``(z_j - lo)(hi - z_j) >= 0``."""
    z = Polynomial.variable(j, k)
    return (z - Polynomial.constant(lo, k)) * (Polynomial.constant(hi, k) - z)


def _split(solution: BarrierSolution, i0: int, iu: int) -> BarrierSolution:
    """The solution restricted to initial piece ``i0`` and unsafe piece ``iu``, as a one-piece problem."""
    prob = solution.problem
    inits = (prob.initial, *prob.extra_initial)
    unsafes = (prob.unsafe, *prob.extra_unsafe)
    sub = dataclasses.replace(prob, initial=inits[i0], unsafe=unsafes[iu], extra_initial=(), extra_unsafe=())
    sos = []
    for c in solution.sos:
        if c.condition == "initial":
            if c.piece == i0:
                sos.append(dataclasses.replace(c, piece=0))
        elif c.condition == "unsafe":
            if c.piece == iu:
                sos.append(dataclasses.replace(c, piece=0))
        else:
            sos.append(c)
    return dataclasses.replace(solution, problem=sub, sos=tuple(sos))


def _check(solution: BarrierSolution, init_pts: list[FloatArray], unsafe_pts: list[FloatArray],
           dom_pts: FloatArray) -> tuple[BarrierCheck, bool]:
    """Float and exact checks of every piece; ``(checks, exact proved)``."""
    prob = solution.problem
    n0, nu = 1 + len(prob.extra_initial), 1 + len(prob.extra_unsafe)
    all_checks: BarrierCheck | None = None
    exact_ok = solution.status is SearchStatus.FOUND
    for i in range(max(n0, nu)):
        i0, iu = min(i, n0 - 1), min(i, nu - 1)
        part = _split(solution, i0, iu) if (n0, nu) != (1, 1) else solution
        pts = {"initial": init_pts[i0], "unsafe": unsafe_pts[iu], "domain": dom_pts}
        chk = check_barrier(part, pts)
        tag = f"[initial piece {i0}, unsafe piece {iu}] " if (n0, nu) != (1, 1) else ""
        if solution.status is SearchStatus.FOUND and chk.ok:
            exact = exact_check_barrier(part, exact_problem_sets(part.problem))
            if not exact.ok:
                exact_ok = False
                chk = dataclasses.replace(chk, ok=False, reasons=chk.reasons + tuple(
                    f"exact proof failed: {r}" for r in exact.reasons))
        else:
            exact_ok = False
        chk = dataclasses.replace(chk, reasons=tuple(tag + r for r in chk.reasons))
        if all_checks is None:
            all_checks = chk
        else:
            all_checks = BarrierCheck(all_checks.ok and chk.ok, all_checks.reasons + chk.reasons,
                                      all_checks.grams + chk.grams, {**all_checks.samples, **{
                                          f"{key}{tag}": v for key, v in chk.samples.items()}})
    assert all_checks is not None
    return all_checks, exact_ok


def _recast_trig(f: Any, state: tuple[str, ...], sets: list[Any]) -> tuple[Any, tuple[str, ...], list[Any],
                                                                          list[tuple[int, str, str]]]:
    """Replace ``sin(v)``, ``cos(v)`` of state variables ``v`` by new states ``sin_v``, ``cos_v``.

    Returns the new field (with ``sin_v' = cos_v * f_v``, ``cos_v' = -sin_v * f_v``), the
    extended state names, the sets with the same substitution, and ``(j, sin_v, cos_v)`` per
    recast variable. Only sympy expressions are searched; ``sin(2 x)`` and the like stay.
    """
    import sympy

    comps = list(f)
    syms = {n: sympy.Symbol(n) for n in state}
    found: list[int] = []
    for e in comps + [g for g in _flat(sets)]:
        if not hasattr(e, "atoms"):
            continue
        for a in e.atoms(sympy.sin, sympy.cos):
            arg = a.args[0]
            if isinstance(arg, sympy.Symbol) and str(arg) in syms:
                j = state.index(str(arg))
                if j not in found:
                    found.append(j)
    if not found:
        return f, state, sets, []
    found.sort()
    subs: dict[Any, Any] = {}
    new: list[tuple[int, str, str]] = []
    for j in found:
        sn, cn = f"sin_{state[j]}", f"cos_{state[j]}"
        if sn in state or cn in state:
            raise ValueError(f"recast_trig: the names {sn}, {cn} are taken")
        new.append((j, sn, cn))
        for e in list(comps) + list(_flat(sets)):
            if hasattr(e, "atoms"):
                for a in e.atoms(sympy.sin, sympy.cos):
                    if a.args[0] == sympy.Symbol(state[j]) or str(a.args[0]) == state[j]:
                        subs[a] = sympy.Symbol(sn) if isinstance(a, sympy.sin) else sympy.Symbol(cn)

    def sub(e: Any) -> Any:
        return e.xreplace(subs) if hasattr(e, "xreplace") else e

    comps = [sub(e) for e in comps]
    for j, sn, cn in new:
        fv = comps[j]
        comps.append(sympy.Symbol(cn) * fv)
        comps.append(-sympy.Symbol(sn) * fv)
    return comps, state + tuple(n for _, sn, cn in new for n in (sn, cn)), _map(sets, sub), new


def _flat(x: Any) -> list[Any]:
    if isinstance(x, (list, tuple)):
        return [e for item in x for e in _flat(item)]
    return [x]


def _map(x: Any, fn: Callable[[Any], Any]) -> Any:
    if isinstance(x, (list, tuple)):
        return [_map(item, fn) for item in x]
    return fn(x)


def _sample(pieces: Sequence[Polynomial], bounds: FloatArray, n: int, rng: np.random.Generator,
            trig: list[tuple[int, int, int]], skip: set[int]) -> FloatArray:
    """As :func:`uavcert.programs.sample_in`, with each recast pair ``(j, s, c)`` set to ``sin, cos`` of column j.

    Set polynomials whose ``id`` is in ``skip`` (the circle constraints) are not tested:
    they hold by construction, up to rounding.
    """
    if not trig:
        return sample_in(pieces, bounds, n, rng)

    def on_the_circle(cand: FloatArray) -> None:
        for j, si, ci in trig:
            cand[:, si], cand[:, ci] = np.sin(cand[:, j]), np.cos(cand[:, j])

    return sample_in([g for g in pieces if id(g) not in skip], bounds, n, rng, transform=on_the_circle)


def find_barrier(
    f: Sequence[Any] | Callable[..., Sequence[Any]],
    variables: Any,
    initial: Sequence[Any],
    unsafe: Sequence[Any],
    domain: Sequence[Any] | None = None,
    degree: int = 4,
    denominator: Any | None = None,
    *,
    parameters: Mapping[Any, tuple[float, float]] | None = None,
    forms: Sequence[Form] | None = None,
    time_limit: float | None = None,
    recast_trig: bool = False,
    solver: str | None = None,
    sample_bounds: Sequence[tuple[float, float]] | None = None,
    samples: int = 5000,
    seed: int = 0,
    **problem_options: Any,
) -> BarrierResult:
    """Search and independently check a polynomial barrier certificate for ``x' = f(x) [/ q(x)]``.

    The certificate proves: no trajectory starting in ``initial`` reaches ``unsafe`` while
    it stays in ``domain``. Conditions (each an SOS program constraint with SOS
    multipliers): ``B <= -initial_margin`` on every piece of ``initial``, ``B >=
    unsafe_margin`` on every piece of ``unsafe``, and ``dB/dt <= -rate * B`` on ``domain``,
    for each rate of ``forms`` in turn until one passes every check (the float check and
    the exact rational proof of :mod:`uavcert.exact`); ``result.form`` says which.

    Parameters
    ----------
    f
        Components of the vector field (with ``denominator``: its numerator p), as sympy
        expressions, strings such as ``"x2"`` or ``"-x1 + x1^3/3 - x2"`` (read by a safe
        parser, never ``eval``), numbers or :class:`~uavcert.polynomial.Polynomial`; or a
        callable that takes one sympy symbol per variable and returns them.
    variables
        The state variables, in order: names or sympy symbols (``sympy.symbols("x1 x2")``),
        or one string ``"x1 x2"``.
    initial, unsafe
        Inequalities ``g(x) >= 0`` (one set), or a list of such lists (a union: one SOS
        condition per piece).
    domain
        Inequalities ``g(x) >= 0``; None means all of R^k.
    degree
        Degree of B: even, >= 2.
    denominator
        Optional q with q > 0 on the domain (the caller must ensure it; it is not proved here).
    parameters
        ``{name: (lo, hi)}``: constant parameters (``a' = 0``) that may appear in every
        polynomial; each becomes an extra indeterminate with ``(a - lo)(hi - a) >= 0`` added
        to every set. The certificate then holds for every parameter in the box, and B
        *depends on* the parameters (one barrier per parameter value, found jointly).
    forms
        The derivative forms to try, in order (default :data:`DEFAULT_FORMS`): rates ``r``
        (``dB/dt <= -r B``) or ``(r, "radial")`` (``dB/dt <= (|x|^2 - r) B``); with
        ``derivative_rate=`` in the options only that rate.
    time_limit
        Seconds for the whole call: checked before each form (a solve that has started
        runs to its end); when it fires the status is ``TIME_LIMIT``.
    recast_trig
        Recast ``sin(v)`` and ``cos(v)`` of a state variable ``v`` (sympy expressions only)
        as two new states ``sin_v``, ``cos_v`` with ``sin_v' = cos_v v'``, ``cos_v' = -sin_v v'``
        and ``sin_v^2 + cos_v^2 = 1`` added to every set (two inequalities). The certificate
        is then for the lifted system, whose trajectories include the real ones, so it is
        sound for them; B is a polynomial in the lifted variables (:attr:`BarrierResult.variables`).
        False (default): such terms are refused.
    solver
        ``"clarabel"`` (default), ``"scs"``, ``"csdp"`` or ``"mosek"``.
    sample_bounds
        Box ``[(lo, hi)] * k`` in which the sets are sampled for the sample checks
        (default ``(-5, 5)`` per variable; the parameters' own box for them).
    samples, seed
        Size and seed of those samples.
    **problem_options
        Further :class:`~uavcert.problem.BarrierProblem` fields: ``multiplier_degree``,
        ``unsafe_margin``, ``initial_margin``, ``derivative_rate``, ``gram_margin``.

    Returns
    -------
    BarrierResult

    Raises
    ------
    TypeError, ValueError
        One line naming the argument: an unknown option, a bad degree, a non-polynomial
        term (``sin(x)``), an unknown name.
    """
    t_start = time.perf_counter()
    state = variable_names(variables)
    n_orig = len(state)
    trig_names: list[tuple[int, str, str]] = []
    if recast_trig:
        if callable(f) and not _is_expr(f):
            import sympy

            f = f(*[sympy.Symbol(n) for n in state])
        f, state, sets_, trig_names = _recast_trig(f, state, [initial, unsafe, domain])
        initial, unsafe, domain = sets_[0], sets_[1], sets_[2]
    par = dict(parameters or {})
    names = state + variable_names(list(par), "parameters")
    if len(set(names)) != len(names):
        raise ValueError(f"variables/parameters: names must be distinct, got {names}")
    _check_arguments(problem_options, degree, time_limit)
    k = len(names)
    boxes = _parameter_boxes(par, names[len(state):])
    circle, trig_cols = _circle_sets(trig_names, names)
    par_sets = tuple(circle) + tuple(_interval(len(state) + i, lo, hi, k) for i, (lo, hi) in enumerate(boxes))
    field = _field(f, state, names) + [Polynomial.zero(k) for _ in par]
    inits = [pc + par_sets for pc in _pieces("initial", initial, names)]
    unsafes = [pc + par_sets for pc in _pieces("unsafe", unsafe, names)]
    if domain is None:
        dom: tuple[Polynomial, ...] = par_sets
    else:
        if isinstance(domain, (str, Polynomial)) or _is_expr(domain):
            domain = [domain]
        dom = tuple(_poly(f"domain[{j}]", g, names) for j, g in enumerate(domain)) + par_sets
    rates = _rates(forms, problem_options)
    problem = BarrierProblem(
        variables=names,
        field=tuple(field),
        denominator=_poly("denominator", denominator, names) if denominator is not None else None,
        initial=inits[0],
        unsafe=unsafes[0],
        domain=(dom,),
        extra_initial=tuple(inits[1:]),
        extra_unsafe=tuple(unsafes[1:]),
        degree=int(degree),
        derivative_rate=0.0,
        **problem_options,
    )
    bounds = _sample_bounds(sample_bounds, n_orig, len(state), boxes, names)
    rng = np.random.default_rng(seed)
    skip = {id(g) for g in circle}
    points = ([_sample(pc, bounds, samples, rng, trig_cols, skip) for pc in inits],
              [_sample(pc, bounds, samples, rng, trig_cols, skip) for pc in unsafes],
              _sample(dom, bounds, samples, rng, trig_cols, skip))
    radial = Polynomial.zero(k)
    for j in range(len(state)):
        radial = radial + Polynomial.variable(j, k) * Polynomial.variable(j, k)
    return _try_forms(problem, rates, radial, points, solver, time_limit, t_start)


def _check_arguments(problem_options: Mapping[str, Any], degree: Any, time_limit: Any) -> None:
    """One-line errors for unknown options, a bad degree or a bad time limit."""
    bad_keys = {"variables", "field", "denominator", "initial", "unsafe", "domain", "degree",
                "extra_initial", "extra_unsafe"}
    allowed = {fl.name for fl in dataclasses.fields(BarrierProblem)} - bad_keys
    unknown = set(problem_options) - allowed
    if unknown:
        raise TypeError(f"find_barrier() got unknown option(s) {sorted(unknown)}; allowed: {sorted(allowed)}")
    if "derivative_multiplier" in problem_options:
        raise TypeError("find_barrier() takes no derivative_multiplier; use forms=[(rate, 'radial')]")
    if isinstance(degree, bool) or not isinstance(degree, numbers.Integral) or degree < 2 or degree % 2:
        raise ValueError(f"degree: must be an even integer >= 2 (a barrier's SOS conditions need even degree), "
                         f"got {degree!r}")
    if time_limit is not None and (isinstance(time_limit, bool) or not isinstance(time_limit, numbers.Real)
                                   or not float(time_limit) > 0):
        raise ValueError(f"time_limit: must be a number of seconds > 0, got {time_limit!r}")


def _parameter_boxes(par: Mapping[Any, Any], names: Sequence[str]) -> list[tuple[float, float]]:
    """The ``(lo, hi)`` box of every parameter, checked."""
    boxes = []
    for name, rng_ in zip(names, par.values(), strict=True):
        try:
            lo, hi = (float(v) for v in rng_)
        except (TypeError, ValueError):
            raise ValueError(f"parameters[{name!r}]: expected (lo, hi), got {rng_!r}") from None
        if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
            raise ValueError(f"parameters[{name!r}]: need finite lo <= hi, got {rng_!r}")
        boxes.append((lo, hi))
    return boxes


def _circle_sets(
    trig_names: Sequence[tuple[int, str, str]], names: Sequence[str]
) -> tuple[list[Polynomial], list[tuple[int, int, int]]]:
    """``sin_v^2 + cos_v^2 = 1`` as two inequalities per recast variable, and the columns ``(v, sin_v, cos_v)``."""
    k = len(names)
    circle: list[Polynomial] = []
    cols: list[tuple[int, int, int]] = []
    for j, sn, cn in trig_names:
        si, ci = names.index(sn), names.index(cn)
        cols.append((j, si, ci))
        r2 = Polynomial.variable(si, k) * Polynomial.variable(si, k) + Polynomial.variable(ci, k) * \
            Polynomial.variable(ci, k)
        circle += [Polynomial.constant(1.0, k) - r2, r2 - Polynomial.constant(1.0, k)]
    return circle, cols


def _rates(forms: Sequence[Form] | None, problem_options: dict[str, Any]) -> tuple[Form, ...]:
    """The derivative forms to try, in order (``derivative_rate`` in the options: only that one)."""
    if forms is None:
        if "derivative_rate" in problem_options:
            return (float(problem_options.pop("derivative_rate")),)
        return DEFAULT_FORMS
    if isinstance(forms, (str, numbers.Real)):
        raise ValueError(f"forms: expected a list of rates, got {forms!r}")
    rates = tuple(_form(r) for r in forms)
    if not rates:
        raise ValueError("forms: needs at least one rate")
    problem_options.pop("derivative_rate", None)
    return rates


def _sample_bounds(
    sample_bounds: Sequence[tuple[float, float]] | None, n_orig: int, n_state: int,
    boxes: Sequence[tuple[float, float]], names: Sequence[str],
) -> NDArray[np.float64]:
    """The sampling box of every variable: the caller's (default +-5), [-1, 1] for recast ones, the parameter boxes."""
    lifted = [(-1.0, 1.0)] * (n_state - n_orig)
    if sample_bounds is None:
        return np.array([(-5.0, 5.0)] * n_orig + lifted + list(boxes), dtype=float)
    sb = [tuple(b) for b in sample_bounds]
    if len(sb) == n_orig:
        sb += lifted + list(boxes)
    elif len(sb) == n_state:
        sb += list(boxes)
    if len(sb) != len(names):
        raise ValueError(f"sample_bounds: {len(sb)} intervals for {len(names)} variables and parameters {names}")
    return np.array(sb, dtype=float)


def _outcome(solution: BarrierSolution, checks: BarrierCheck, exact_ok: bool) -> BarrierStatus:
    if solution.status is SearchStatus.FOUND:
        return BarrierStatus.VERIFIED if checks.ok and exact_ok else BarrierStatus.FAILED_CHECK
    return {SearchStatus.INFEASIBLE: BarrierStatus.INFEASIBLE,
            SearchStatus.NUMERICAL: BarrierStatus.NUMERICAL}.get(solution.status, BarrierStatus.ERROR)


def _try_forms(
    problem: BarrierProblem, rates: Sequence[Form], radial: Polynomial,
    points: tuple[list[FloatArray], list[FloatArray], FloatArray], solver: str | None, time_limit: float | None,
    t_start: float,
) -> BarrierResult:
    """Search and check each derivative form in turn; the first that passes every check, else the most telling."""
    init_pts, unsafe_pts, dom_pts = points
    attempts: list[tuple[str, str]] = []
    reported: tuple[BarrierSolution, BarrierCheck] | None = None
    outcomes: list[BarrierStatus] = []
    timed_out = False
    for n_done, rate in enumerate(rates):
        if time_limit is not None and n_done and time.perf_counter() - t_start > time_limit:
            timed_out = True
            attempts.extend((_form_name(r), "not tried (time_limit)") for r in rates[n_done:])
            break
        if isinstance(rate, tuple):
            prob = dataclasses.replace(problem, derivative_rate=rate[0], derivative_multiplier=radial)
        else:
            prob = dataclasses.replace(problem, derivative_rate=rate)
        solution = search_barrier(prob, solver=solver)
        checks, exact_ok = _check(solution, init_pts, unsafe_pts, dom_pts)
        outcome = _outcome(solution, checks, exact_ok)
        outcomes.append(outcome)
        word = {BarrierStatus.FAILED_CHECK: "candidate rejected by the checks"}.get(outcome, outcome.name.lower())
        attempts.append((_form_name(rate), f"{word} ({solution.solver_status}, {solution.seconds:.2g} s)"))
        if outcome is BarrierStatus.VERIFIED:
            return BarrierResult(outcome, solution.barrier, solution, checks, _form_name(rate), tuple(attempts),
                                 time.perf_counter() - t_start, problem.variables)
        if reported is None or (outcome is BarrierStatus.FAILED_CHECK and reported[0].status
                                is not SearchStatus.FOUND):
            reported = (solution, checks)
    if timed_out:
        status = BarrierStatus.TIME_LIMIT
    elif BarrierStatus.FAILED_CHECK in outcomes:
        status = BarrierStatus.FAILED_CHECK
    elif outcomes and all(o is BarrierStatus.INFEASIBLE for o in outcomes):
        status = BarrierStatus.INFEASIBLE
    elif BarrierStatus.NUMERICAL in outcomes:
        status = BarrierStatus.NUMERICAL
    else:
        status = BarrierStatus.ERROR
    assert reported is not None
    sol, chk = reported
    return BarrierResult(status, sol.barrier, sol, chk, None, tuple(attempts), time.perf_counter() - t_start,
                         problem.variables)
