"""The verification pipeline: sample -> fit p/q -> one SOS barrier per obstacle -> checks.

:func:`verify` runs the seed paper's method (sections IV-A, IV-B) on a scenario and
returns a :class:`Verification`. Its status is ``VERIFIED`` only when every obstacle has
a barrier and :mod:`uavcert.check` proved every SOS identity and the positivity of q
after the solve. The meaning (FORMATS.md section 3): every state of the domain with
``max_i B_i(z(s)) <= 0`` is safe *for the fitted model* until it leaves the domain. How
the certificate fares against the true ray-casting loop is measured separately
(``true_loop``): the model only approximates it.

:func:`find_barrier` is the same engine for any polynomial or rational vector field with
sets given as polynomial inequalities.
"""

from __future__ import annotations

import dataclasses
import enum
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uavcert.barrier import alternate_barrier, search_barrier
from uavcert.check import BarrierCheck, GramCheck, check_barrier, check_positive
from uavcert.exact import exact_check_barrier, exact_check_positive
from uavcert.fit import fit_closed_loop, translated_variants
from uavcert.model import FitOptions, FitReport, RationalModel, sparse_names
from uavcert.obstruction import (
    SplitSearch,
    SplitSides,
    initial_samples,
    model_collisions,
    obstruction_class,
    split_search,
    split_sides,
)
from uavcert.parse import parse_polynomial
from uavcert.polynomial import Normalization, Polynomial
from uavcert.precheck import sampled_feasibility
from uavcert.problem import BarrierProblem, BarrierSolution, SearchStatus
from uavcert.rational import to_polynomial
from uavcert.scenario import Scenario
from uavcert.sensing import invariant_axes
from uavcert.sets import exact_problem_sets, exact_sets
from uavcert.simulate import (
    Outcome,
    SafeSetEstimate,
    SimulateOptions,
    estimate_safe_fraction,
    simulate,
    wilson_interval,
)

__all__ = [
    "VerifyOptions",
    "VerifyStatus",
    "verify_options",
    "effective_options",
    "PRESETS",
    "ObstacleResult",
    "Verification",
    "verify",
    "obstacle_problem",
    "model_problems",
    "find_barrier",
    "BarrierResult",
    "BarrierStatus",
    "certified_mask",
    "certified_value",
    "sample_barrier_sets",
    "true_loop_options",
    "barrier_sets",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, kw_only=True)
class VerifyOptions:
    """Settings of :func:`verify`.

    Attributes
    ----------
    fit
        Sampling and rational-fit settings (degrees 5 / 4 as in the paper).
    barrier_degree
        Degree of each barrier B_i (even).
    multiplier_degree
        Degree of the SOS multipliers; None chooses it from the condition's degree.
    solver
        ``"clarabel"``, ``"scs"``, ``"csdp"`` or ``"mosek"``; None: Clarabel.
    unsafe_margin
        B_i >= unsafe_margin on obstacle i (this also fixes the scale of B_i).
    initial_margin
        B_i <= -initial_margin on the initial set.
    gram_margin
        Every Gram matrix >= gram_margin * I in the program, so that the solution lies
        strictly inside the SOS cone and survives the checks.
    check_samples
        Points per set for the sample checks.
    volume_samples
        Monte Carlo points for the certified volume fraction.
    true_loop_samples
        True closed-loop simulations started in the certified set.
    safe_set_samples
        Monte Carlo states for the empirical safe fraction (0: skip; no tightness then).
    seed
        Seed of every random sample after the fit.
    simulate
        Settings of the true-loop simulations.
    robust
        Require the derivative condition for every field within the model's disturbance
        band (:attr:`RationalModel.disturbance`: the kinematics' interpolation error and the
        psi' fit-error band of ``fit.kinematics="exact"``).
    guard_heading
        Also certify that no trajectory from the certified set reaches the psi faces of
        the domain: two more barriers, each >= ``unsafe_margin`` on a slab of relative
        width ``heading_slab`` at one psi face. Then "leaves the domain" means leaving the
        x-y box.
    heading_slab
        Width of those slabs in normalised units (fraction of the psi half-range).
    guard_region
        Where the guards' derivative condition is imposed: ``"box"``, the whole domain box;
        ``"outside"``, only outside every obstacle grown by the collar, which is all the
        max-combination argument needs (:func:`uavcert.exact.exact_heading_sets`; up to
        :data:`uavcert.exact.GUARD_PIECES_MAX` pieces, else the box).
    derivative_region
        ``"box"``: dB_i/dt <= 0 on the whole domain box (the paper); ``"outside"``: only
        outside obstacle i (see :func:`obstacle_problem`).
    precheck
        Before each SOS program, a linear program over B's coefficients on the sampled
        sets (:func:`uavcert.barrier.sampled_feasibility`); where it proves that no
        barrier of the degree exists even on the samples, the SOS solve is skipped.
    precheck_samples
        Points per set for that test.
    precheck_seconds
        Time limit [s] of each such LP (None: none). An LP stopped by it rules nothing
        out: the SOS program runs as if there were no precheck.
    volume_objective
        Minimise the mean of each B_i over the domain box (a convex surrogate for a large
        certified set) instead of pure feasibility.
    collar
        Obstacles are grown by this many metres (edges moved outwards) in the unsafe sets
        and derivative pieces; the certificate then also promises this clearance, and the
        model is not needed inside the collar.
    refine_rounds
        Counterexample-guided refinement: up to this many times, simulate the true loop
        from ``refine_samples`` states of the certified set, add the colliding starts and
        states upstream on their trajectories to the fit with weight ``refine_weight``,
        refit and re-verify; stop early when no run collides or after ``refine_seconds``.
        0: no refinement.
    refine_samples, refine_weight, refine_seconds, refine_max_counterexamples
        See ``refine_rounds``.
    alternation_rounds
        Grow each barrier's certified set by bilinear alternation between B and the
        multiplier L of ``dB_i/dt <= L B_i`` (the seed paper's section VI-D; see
        :func:`uavcert.barrier.alternate_barrier`): at most this many rounds, each a
        multiplier step and a B-step per barrier that minimises the mean of B over the
        states where the other barriers are <= 0; stops when the sampled certified volume
        grows by less than 1 %. 0: the convex program only.
    alternation_multiplier_degree
        Degree of L (any sign).
    invariance
        ``"auto"``: where the true field does not depend on x or y
        (:func:`uavcert.sensing.invariant_axes`, e.g. an infinite corridor), the model
        leaves that variable out and each barrier depends on it only through one linear
        term (sparse monomial bases, :attr:`uavcert.barrier.BarrierProblem.invariant_variables`).
        The programs are then much smaller, which pays for a closer fit and so a smaller
        error band and collar: the ``invariant_*`` settings replace ``fit.p_degree``,
        ``fit.q_degree`` and ``collar`` there (:func:`effective_options`). ``"none"``:
        always all three variables.
    invariant_p_degree, invariant_q_degree, invariant_collar
        Those replacements (None: keep the general setting).
    obstruction_samples
        States of the initial set from which, before any SOS program, the fitted model and
        the true loop are run (:mod:`uavcert.obstruction`). If a model trajectory reaches
        a (grown) obstacle, no certificate of that model exists and the SOS searches are
        skipped; if a true-loop run comes closer than the collar, no certificate promising
        that clearance can hold and the verification fails. 0: skip these tests.
    """

    fit: FitOptions = field(default_factory=FitOptions)
    barrier_degree: int = 4
    multiplier_degree: int | None = None
    solver: str | None = None
    unsafe_margin: float = 1.0
    initial_margin: float = 0.0
    gram_margin: float = 1e-6
    check_samples: int = 20000
    volume_samples: int = 200_000
    true_loop_samples: int = 2000
    safe_set_samples: int = 2000
    seed: int = 0
    simulate: SimulateOptions = field(default_factory=SimulateOptions)
    robust: bool = False
    guard_heading: bool = False
    heading_slab: float = 0.05
    guard_region: str = "box"
    derivative_region: str = "box"
    collar: float = 0.0
    volume_objective: bool = False
    precheck: bool = True
    precheck_samples: int = 3000
    precheck_seconds: float | None = 60.0
    refine_rounds: int = 0
    refine_samples: int = 1000
    refine_weight: float = 20.0
    refine_seconds: float = 120.0
    refine_max_counterexamples: int = 50
    alternation_rounds: int = 0
    alternation_multiplier_degree: int = 2
    obstruction_samples: int = 500
    invariance: str = "none"
    invariant_p_degree: int | None = None
    invariant_q_degree: int | None = None
    invariant_collar: float | None = None

    def __post_init__(self) -> None:
        if self.barrier_degree < 2 or self.barrier_degree % 2:
            raise ValueError(f"barrier_degree must be even and >= 2, got {self.barrier_degree}")
        if self.multiplier_degree is not None and (self.multiplier_degree < 0 or self.multiplier_degree % 2):
            raise ValueError(f"multiplier_degree must be even and >= 0, got {self.multiplier_degree}")
        for name in ("unsafe_margin", "gram_margin"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.initial_margin < 0:
            raise ValueError(f"initial_margin must be >= 0, got {self.initial_margin}")
        if self.derivative_region not in ("box", "outside"):
            raise ValueError(f"derivative_region must be 'box' or 'outside', got {self.derivative_region!r}")
        if self.guard_region not in ("box", "outside"):
            raise ValueError(f"guard_region must be 'box' or 'outside', got {self.guard_region!r}")
        if self.invariance not in ("none", "auto"):
            raise ValueError(f"invariance must be 'none' or 'auto', got {self.invariance!r}")
        for name in ("invariant_p_degree", "invariant_q_degree"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 0
                                      or (name == "invariant_q_degree" and value % 2)):
                raise ValueError(f"{name} must be an integer >= 0 (q: even) or None, got {value!r}")
        if self.invariant_collar is not None and not self.invariant_collar >= 0:
            raise ValueError(f"invariant_collar must be >= 0 metres or None, got {self.invariant_collar}")
        if self.alternation_rounds < 0 or self.alternation_multiplier_degree < 0:
            raise ValueError("alternation_rounds and alternation_multiplier_degree must be >= 0")
        if self.precheck_seconds is not None and (
            isinstance(self.precheck_seconds, bool) or not isinstance(self.precheck_seconds, (int, float))
            or not self.precheck_seconds > 0
        ):
            raise ValueError(f"precheck_seconds must be positive seconds or None, got {self.precheck_seconds}")
        if not self.collar >= 0:
            raise ValueError(f"collar must be >= 0 metres, got {self.collar}")
        if self.fit.collar != self.collar:
            # The model is needed (and its error band estimated) exactly outside the collar.
            object.__setattr__(self, "fit", dataclasses.replace(self.fit, collar=self.collar))
        for name in ("check_samples", "volume_samples", "true_loop_samples", "safe_set_samples", "seed",
                     "obstruction_samples"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")


PRESETS = ("trusted", "paper")


def verify_options(method: str = "trusted", **changes: Any) -> VerifyOptions:
    """Named settings of :func:`verify`, with optional changes to any field.

    ``"paper"``: the seed paper's method: all three rates fitted by p5/q4, the derivative
    condition on the whole domain box, no error band, psi faces count as exits.

    ``"trusted"``: certificates meant to hold for the true loop: x' and y' from the exact
    kinematics (Chebyshev interpolants with rigorous error bounds), psi' fitted by p5/q2
    outside a 1.5 m collar around the obstacles, the derivative condition for every field
    within the error bands and only outside the grown obstacles, barriers guarding the
    psi faces (so "leaves the domain" means leaving the x-y box; their condition, too,
    only outside the grown obstacles), up to two rounds of
    counterexample-guided refitting, and two rounds of the B / multiplier alternation
    (``dB/dt <= L B`` with L of degree 2) that grow the certified set. Where the true field
    does not depend on x or y (an infinite corridor), sparse bases (``invariance="auto"``)
    make the programs small enough for a p5/q4 fit, whose smaller error band allows a
    0.5 m collar there.

    Examples
    --------
    >>> verify_options("paper").fit.q_degree, verify_options("trusted").robust
    (4, True)
    >>> verify_options("trusted", collar=2.0).fit.collar
    2.0
    """
    fit_changes = changes.pop("fit_changes", {})
    # An explicit collar or fit degree holds with and without invariance (unless its
    # invariant_* setting is given too).
    for name, value in (("invariant_collar", changes.get("collar")),
                        ("invariant_p_degree", fit_changes.get("p_degree")),
                        ("invariant_q_degree", fit_changes.get("q_degree"))):
        if value is not None:
            changes.setdefault(name, value)
    if method == "paper":
        base = VerifyOptions()
    elif method == "trusted":
        base = VerifyOptions(
            fit=FitOptions(kinematics="exact", q_degree=2),
            robust=True,
            derivative_region="outside",
            collar=1.5,
            guard_heading=True,
            guard_region="outside",
            refine_rounds=2,
            alternation_rounds=2,
            invariance="auto",
            invariant_q_degree=4,
            invariant_collar=0.5,
        )
    else:
        raise ValueError(f"unknown method {method!r} (known: {', '.join(PRESETS)})")
    if fit_changes:
        changes["fit"] = dataclasses.replace(changes.get("fit", base.fit), **fit_changes)
    if "collar" in changes and "fit" not in changes:
        changes["fit"] = dataclasses.replace(base.fit, collar=changes["collar"])
    return dataclasses.replace(base, **changes)


class VerifyStatus(enum.Enum):
    """Outcome of :func:`verify`; the value is the message for the user."""

    VERIFIED = "verified: every obstacle has a barrier and every check after the solve passed"
    FAILED = "failed: not every obstacle could be certified (see the reasons)"


@dataclass(frozen=True)
class ObstacleResult:
    """Barrier search and checks for one obstacle."""

    obstacle: int
    problem: BarrierProblem
    solution: BarrierSolution
    check: BarrierCheck
    seconds_check: float

    @property
    def certified(self) -> bool:
        """Whether this obstacle's barrier passed every check."""
        return self.check.ok


@dataclass(frozen=True)
class Verification:
    """Everything :func:`verify` found.

    Attributes
    ----------
    status
        ``VERIFIED`` or ``FAILED``.
    reasons
        Why not verified (empty when verified).
    scenario, options, model, fit_report
        Inputs and the fitted closed loop.
    obstacles
        One :class:`ObstacleResult` per obstacle.
    q_check
        Gram check of the denominator and its sample report.
    certified_fraction, certified_interval
        Fraction of the domain box with ``max_i B_i <= 0`` (Monte Carlo, 95 % interval);
        0 unless every obstacle has a barrier.
    safe
        Empirical safe fraction of the true loop (None if skipped).
    tightness
        ``certified_fraction / safe.fraction`` (None without ``safe``). With a collar,
        :attr:`collar_safe_fraction` and :attr:`collar_tightness` measure against the
        states whose true trajectory keeps the collar's clearance.
    true_loop
        True-loop simulations from the certified set: ``{"n", "collisions",
        "counterexamples": [[x, y, psi], ...]}``.
    seconds
        Wall time per stage [s].
    split
        How true-loop runs from the initial set pass each obstacle, and their clearance
        (:func:`uavcert.obstruction.split_sides`); None when ``obstruction_samples`` is 0.
    split_search
        The true loop bisected across the split of each straddled obstacle, looking for a
        colliding start of the initial set (:func:`uavcert.obstruction.split_search`);
        None when no obstacle is straddled, ``obstruction_samples`` is 0 or the scenario
        has no obstacles.
    """

    status: VerifyStatus
    reasons: tuple[str, ...]
    scenario: Scenario
    options: VerifyOptions
    model: RationalModel
    fit_report: FitReport
    obstacles: tuple[ObstacleResult, ...]
    q_check: tuple[GramCheck, dict[str, Any]]
    certified_fraction: float
    certified_interval: tuple[float, float]
    safe: SafeSetEstimate | None
    tightness: float | None
    true_loop: dict[str, Any]
    seconds: dict[str, float]
    guards: tuple[ObstacleResult, ...] = ()
    rounds: tuple[dict[str, Any], ...] = ()
    exact: dict[Any, Any] = field(default_factory=dict)
    split: SplitSides | None = None
    split_search: SplitSearch | None = None

    @property
    def verified(self) -> bool:
        """True only when :attr:`status` is ``VERIFIED``."""
        return self.status is VerifyStatus.VERIFIED

    @property
    def obstruction(self) -> str:
        """The first obstruction found before the SOS programs, as one word.

        ``"crash"``: a start of the initial set collides in the true loop (the initial set
        is not safe); ``"straddled"``: the true loop passes some obstacle on both sides (no
        certificate built on a continuous model exists); ``"model"``: the fitted model's
        own trajectories from the initial set reach an obstacle (no certificate of this
        model); ``"collar"``: true-loop runs from the initial set come closer than the
        collar (no certificate promising it); ``"none"``: nothing rules a certificate out
        (the tests did not run, or found nothing).
        """
        hits = any(o.solution.status is SearchStatus.OBSTRUCTED for o in self.obstacles)
        return obstruction_class(self.split, self.split_search, model_hits=hits, collar=self.options.collar)

    @property
    def collar_safe_fraction(self) -> float | None:
        """Fraction of the domain whose true trajectory keeps the collar (None without a collar).

        A certificate that promises the collar's clearance cannot contain other states,
        so this is, as far as sampling tells, the most it could certify.
        """
        if self.safe is None or self.options.collar <= 0 or self.safe.result.clearance is None:
            return None
        return self.safe.fraction_with_clearance(self.options.collar)

    @property
    def collar_tightness(self) -> float | None:
        """``certified_fraction / collar_safe_fraction``: how much of what the collar allows is certified."""
        c = self.collar_safe_fraction
        return self.certified_fraction / c if c else None

    def collar_summary(self) -> str | None:
        """One line on :attr:`collar_safe_fraction` and :attr:`collar_tightness` (None without a collar)."""
        c = self.collar_safe_fraction
        if c is None:
            return None
        ct = "n/a" if self.collar_tightness is None else f"{self.collar_tightness:.3f}"
        return (f"true-loop states that keep the {self.options.collar:g} m collar: {c:.3f} (the most a certificate "
                f"promising that clearance can cover); certified share of them {ct}")

    @property
    def barriers(self) -> tuple[Polynomial | None, ...]:
        """Barriers defining the certified set: one per obstacle, then the heading guards.

        Normalised coordinates; None where the float or the exact checks failed.
        """
        return tuple(
            o.solution.barrier if o.check.ok and getattr(self.exact.get(o.obstacle), "ok", False) else None
            for o in self.obstacles + self.guards
        )

    def barrier_max(self, states: FloatArray) -> FloatArray:
        """``max_i B_i(z(s))`` at ``(n, 3)`` states (inf if some obstacle has no barrier)."""
        return certified_value(self.barriers, self.model.normalization, states)


def certified_value(
    barriers: Sequence[Polynomial | None], normalization: Normalization, states: FloatArray
) -> FloatArray:
    """``max_i B_i(z(s))`` at ``(n, 3)`` states; ``inf`` where any barrier is missing."""
    s = np.asarray(states, dtype=float).reshape(-1, 3)
    if not barriers or any(b is None for b in barriers):
        return np.full(s.shape[0], np.inf)
    z = normalization.to_z(s)
    return np.max(np.stack([b.evaluate(z) for b in barriers if b is not None]), axis=0)


def certified_mask(
    barriers: Sequence[Polynomial | None], normalization: Normalization, states: FloatArray
) -> NDArray[np.bool_]:
    """Whether each of ``(n, 3)`` states is in the certified set ``{max_i B_i <= 0}``."""
    return certified_value(barriers, normalization, states) <= 0.0


# ------------------------------------------------------------------ sets in z coordinates


def obstacle_problem(
    scenario: Scenario,
    model: RationalModel,
    index: int,
    options: VerifyOptions,
) -> BarrierProblem:
    """The SOS program data for obstacle ``index`` in normalised coordinates.

    Initial set: the initial box, one product inequality per coordinate. Unsafe set: the
    polygon as the intersection of its edge half-planes, each moved out by ``collar``
    metres, with psi in the domain's range (and clipped to the domain's x-y box where the
    polygon reaches beyond it). Derivative condition: on the whole domain box (the
    paper's convex form, ``derivative_region="box"``), or only outside the (grown)
    obstacle (``"outside"``): one piece per edge whose outer half-plane meets the domain,
    "domain box and that half-plane".

    Why ``"outside"`` is enough: a trajectory from ``{max_j B_j <= 0}`` stays outside every
    grown obstacle until it first touches one, say obstacle k, at time t. Until t it is
    outside all of them, where every B_j decreases, so ``B_k <= 0`` at t; but the grown
    obstacle k has ``B_k >= unsafe_margin > 0`` on it: contradiction. So it never enters a
    grown obstacle (the seed paper's max-combination argument, with each condition needed
    only off its own obstacle).

    With a multiplier (``alternation_rounds``) the condition is ``dB_j/dt <= L_j B_j`` for a
    polynomial ``L_j`` of any sign. Then ``d/dt (B_j e^{-int L_j}) <= 0`` along the
    trajectory while it is in the derivative region, so ``B_j(t) <= B_j(0) e^{int L_j} <= 0``
    (Gronwall), and the same argument holds.
    """
    return _problem(scenario, model, index, options)


def _gram_margin(options: VerifyOptions) -> float:
    """The Gram margin of the programs.

    With an objective the optimum sits on the cone's boundary, where solver tolerances
    (about 1e-6) would eat a margin of 1e-6, so it is raised to 1e-4.
    """
    return max(options.gram_margin, 1e-4) if options.volume_objective else options.gram_margin


def heading_problem(scenario: Scenario, model: RationalModel, side: int, options: VerifyOptions) -> BarrierProblem:
    """The SOS program data guarding the psi face ``side`` (+1: psi = psi_max, -1: psi_min).

    Unsafe set: the slab ``1 - heading_slab <= side * z_psi <= 1`` over the domain's x-y box.
    """
    return _problem(scenario, model, -1 if side == 1 else -2, options)


def barrier_sets(
    scenario: Scenario, normalization: Normalization, index: int, options: VerifyOptions
) -> dict[str, Any]:
    """The exact sets of barrier ``index`` (obstacle ``>= 0``, guard -1 / -2) under ``options``.

    :func:`uavcert.exact.exact_sets` with the options that shape the sets (collar,
    derivative and guard regions, heading slab): the one place the solver's programs, the
    exact check after the solve and the re-check of a file all take their sets from.
    """
    return exact_sets(scenario, normalization.center, normalization.half_width, index, collar=options.collar,
                      derivative_region=options.derivative_region, heading_slab=options.heading_slab,
                      guard_region=options.guard_region)


def _problem(scenario: Scenario, model: RationalModel, index: int, options: VerifyOptions) -> BarrierProblem:
    """Barrier ``index`` (an obstacle, or -1 / -2 for the psi_max / psi_min guard) as SOS program data.

    The sets are :func:`uavcert.exact.exact_sets` rounded to floats, so the solver and the
    exact checker work on the same sets.
    """
    initial, unsafe, pieces = _float_sets(barrier_sets(scenario, model.normalization, index, options))
    return BarrierProblem(
        variables=("z_x", "z_y", "z_psi"),
        field=tuple(model.p),
        denominator=model.q,
        initial=initial,
        unsafe=unsafe,
        domain=pieces,
        degree=options.barrier_degree,
        multiplier_degree=options.multiplier_degree,
        unsafe_margin=options.unsafe_margin,
        initial_margin=options.initial_margin,
        gram_margin=_gram_margin(options),
        disturbance=tuple(model.disturbance) if options.robust else (),
        volume_objective=options.volume_objective,
        invariant_variables=tuple(model.invariant_variables),
    )


_Sets = tuple[tuple[Polynomial, ...], tuple[Polynomial, ...], tuple[tuple[Polynomial, ...], ...]]


def _float_sets(ex: dict[str, Any]) -> _Sets:
    """The solver's float sets: the exact rational sets of :mod:`uavcert.exact`, rounded."""

    def fl(polys: Sequence[Any]) -> tuple[Polynomial, ...]:
        return tuple(to_polynomial(g) for g in polys)

    return fl(ex["initial"]), fl(ex["unsafe"]), tuple(fl(p) for p in ex["domain"])


def model_problems(scenario: Scenario, model: RationalModel, options: VerifyOptions) -> list[BarrierProblem]:
    """:func:`obstacle_problem` for every obstacle, then the two heading guards if asked for."""
    probs = [obstacle_problem(scenario, model, i, options) for i in range(len(scenario.obstacles))]
    if options.guard_heading:
        probs += [heading_problem(scenario, model, side, options) for side in (1, -1)]
    return probs


def sample_barrier_sets(
    scenario: Scenario,
    nz: Normalization,
    index: int,
    n: int,
    rng: np.random.Generator,
    problem: BarrierProblem,
) -> dict[str, FloatArray]:
    """Normalised sample points of barrier ``index``'s three sets, for the sample checks.

    ``index`` is an obstacle (``>= 0``) or a heading guard (-1, -2), as in
    :class:`ObstacleResult`. ``initial``: uniform in the initial box; ``unsafe``: uniform
    in ``problem.unsafe`` (for an obstacle drawn from its bounding box grown by 5 m plus its
    position uncertainty, clipped to the domain; for a guard from the whole domain);
    ``domain``: uniform in the domain box, kept where some derivative piece holds.
    """
    dom = scenario.domain
    lo, hi = dom.lower.copy(), dom.upper.copy()
    if index >= 0:
        v = np.asarray(scenario.obstacles[index].vertices)
        pad = 5.0 + scenario.obstacles[index].position_uncertainty  # room for a collar; the sets decide
        lo[:2] = np.maximum(v.min(axis=0) - pad, lo[:2])
        hi[:2] = np.minimum(v.max(axis=0) + pad, hi[:2])
    unsafe = np.zeros((0, 3))
    if np.all(hi > lo):
        bounds = np.stack([nz.to_z(lo[None])[0], nz.to_z(hi[None])[0]], axis=1)
        unsafe = _rejection_sample(problem.unsafe, bounds, n, rng)
    domain = nz.to_z(dom.sample(rng, 2 * n))
    return {
        "initial": nz.to_z(scenario.initial_set.sample(rng, n)),
        "unsafe": unsafe,
        "domain": domain[problem.in_domain(domain)][:n],
    }


def _volume(
    barriers: Sequence[Polynomial | None], nz: Normalization, scenario: Scenario, n: int, seed: int
) -> tuple[float, tuple[float, float]]:
    if not barriers or any(b is None for b in barriers):
        return 0.0, (0.0, 0.0)  # no certificate: the certified set is empty
    if n == 0:
        return float("nan"), (0.0, 1.0)
    rng = np.random.default_rng([seed, 2])
    inside = 0
    for a in range(0, n, 50_000):
        m = min(50_000, n - a)
        inside += int(np.sum(certified_mask(barriers, nz, scenario.domain.sample(rng, m))))
    return inside / n, wilson_interval(inside, n)


def _true_loop(
    barriers: Sequence[Polynomial | None],
    nz: Normalization,
    scenario: Scenario,
    options: VerifyOptions,
    n: int,
) -> dict[str, Any]:
    if n == 0 or not barriers or any(b is None for b in barriers):
        return {"n": 0, "collisions": 0, "counterexamples": [], "note": "no certified set to sample"}
    rng = np.random.default_rng([options.seed, 3])
    starts = np.zeros((0, 3))
    for _ in range(200):
        cand = scenario.domain.sample(rng, 20 * n)
        starts = np.concatenate([starts, cand[certified_mask(barriers, nz, cand)]])
        if len(starts) >= n:
            break
    starts = starts[:n]
    if len(starts) == 0:
        return {"n": 0, "collisions": 0, "counterexamples": [], "note": "certified set too small to sample"}
    sim = true_loop_options(options)
    uncertain = any(o.position_uncertainty for o in scenario.obstacles)
    if uncertain:
        # Every translation must be safe: spread the runs over random translated environments.
        envs = translated_variants(scenario, 5, rng)
        chunks = np.array_split(starts, len(envs))
        results = [simulate(env, part, sim) for env, part in zip(envs, chunks, strict=True) if len(part)]
        bad = np.concatenate([r.outcome == Outcome.COLLIDED for r in results])
        hits = np.concatenate([r.hit_point for r in results])
    else:
        res = simulate(scenario, starts, sim)
        bad, hits = res.outcome == Outcome.COLLIDED, res.hit_point
    return {
        "n": int(len(starts)),
        "collisions": int(bad.sum()),
        "counterexamples": starts[bad].tolist(),
        "hit_points": hits[bad].tolist(),
        "note": "true ray-casting closed loop simulated from states sampled uniformly in {max_i B_i <= 0}"
        + ("; a run ends only on leaving the x-y box" if not sim.exit_through_heading else "")
        + ("; obstacles translated at random within their position uncertainty (5 environments)" if uncertain
           else ""),
    }


Mapper = Callable[[Callable[[Any], Any], Sequence[Any]], Sequence[Any]]
"""A function like the builtin ``map`` (``mapper(fn, items) -> results in order``); the
campaign module supplies one backed by worker processes."""


def _search(job: tuple[BarrierProblem, str | None]) -> BarrierSolution:
    return search_barrier(job[0], solver=job[1])


def _alternate(job: tuple[BarrierProblem, BarrierSolution, FloatArray, int, str | None]) -> BarrierSolution:
    """One round of the B / multiplier alternation for one barrier, from its current solution."""
    problem, start, points, mult_degree, solver = job
    alt = alternate_barrier(problem, points, rounds=1, multiplier_degree=mult_degree, solver=solver, start=start)
    return alt.solution


def _grow(
    problems: Sequence[BarrierProblem],
    solutions: list[BarrierSolution],
    opts: VerifyOptions,
    run: Mapper,
    say: Callable[[str], None],
) -> tuple[list[BarrierSolution], list[float]]:
    """Grow the certified set by rounds of the bilinear alternation (``alternation_rounds``).

    In each round every barrier does one multiplier step and one B-step (in parallel
    through ``run``), its surrogate and volume taken over the samples of the domain box
    where all the other barriers are <= 0: so each barrier grows where the certified set
    (the intersection) can grow. Stops when the certified volume grows by less than 1 %;
    returns the best round's solutions and the certified volume after each round.
    """
    cube = np.random.default_rng([opts.seed, 4]).uniform(-1.0, 1.0, size=(20_000, 3))

    def values(sols: Sequence[BarrierSolution]) -> FloatArray:
        return np.stack([s.barrier.evaluate(cube) for s in sols if s.barrier is not None])

    current = list(solutions)
    vals = values(current)
    history = [float(np.mean(np.all(vals <= 0, axis=0)))]
    for r in range(opts.alternation_rounds):
        jobs = []
        for i in range(len(current)):
            others = np.all(np.delete(vals, i, axis=0) <= 0, axis=0) if len(current) > 1 else np.ones(len(cube), bool)
            pts = cube[others] if others.sum() >= 200 else cube
            jobs.append((problems[i], current[i], pts, opts.alternation_multiplier_degree, opts.solver))
        new = [s if s.barrier is not None else old for s, old in zip(run(_alternate, jobs), current, strict=True)]
        new_vals = values(new)
        vol = float(np.mean(np.all(new_vals <= 0, axis=0)))
        say(f"alternation round {r + 1}: certified volume {history[-1]:.3f} -> {vol:.3f} (sampled)")
        history.append(vol)
        if vol <= history[-2]:
            break
        gain = vol / max(history[-2], 1e-12) - 1.0
        current, vals = new, new_vals
        if gain < 0.01:
            break
    return current, history


def _serial_map(fn: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
    return [fn(x) for x in items]


def verify(
    scenario: Scenario,
    options: VerifyOptions | None = None,
    *,
    progress: Callable[[str], None] | None = None,
    mapper: Mapper | None = None,
) -> Verification:
    """Verify a scenario with the seed paper's method and check the result independently.

    Parameters
    ----------
    scenario
        The scenario.
    options
        :class:`VerifyOptions` (defaults as in the paper: p degree 5, q degree 4, B degree 4).
    progress
        Called with a short message as each stage starts.
    mapper
        How the per-obstacle SOS programs are run: ``mapper(fn, jobs)`` like ``map``
        (default: one after the other in this process). ``uavcert.campaign.process_map``
        solves them in worker processes.

    Returns
    -------
    Verification
    """
    opts = options or VerifyOptions()
    run = mapper or _serial_map
    say = progress or (lambda msg: None)
    seconds: dict[str, float] = {}
    t0 = time.perf_counter()
    opts = effective_options(scenario, opts)
    axes = opts.fit.invariant_variables
    say("fitting the closed loop" + (f" (the field does not depend on {sparse_names(axes)[1]}: sparse bases)"
                                     if axes else ""))
    model, fit_report = fit_closed_loop(scenario, opts.fit)
    seconds["fit"] = time.perf_counter() - t0
    # The initial states of the obstruction tests: the true loop runs from them once, the
    # fitted model of every refinement round again.
    starts = initial_samples(scenario, opts.obstruction_samples, opts.seed) if opts.obstruction_samples else None
    sides, search = None, None
    if starts is not None and scenario.obstacles:
        sim = true_loop_options(opts)
        t1 = time.perf_counter()
        sides = split_sides(scenario, starts, sim)
        seconds["split_sides"] = time.perf_counter() - t1
        t1 = time.perf_counter()
        search = split_search(scenario, sides, starts, sim)
        seconds["split_search"] = time.perf_counter() - t1
    rng = np.random.default_rng([opts.seed, 1])
    rounds: list[dict[str, Any]] = []
    extra = np.zeros((0, 3))
    while True:
        cert = _certify(scenario, model, opts, run, rng, say, starts)
        for key, val in cert["seconds"].items():
            seconds[key] = seconds.get(key, 0.0) + val
        t1 = time.perf_counter()
        n_true = opts.refine_samples if opts.refine_rounds else opts.true_loop_samples
        true_loop = _true_loop(cert["barriers"], model.normalization, scenario, opts, n_true)
        seconds["true_loop"] = seconds.get("true_loop", 0.0) + time.perf_counter() - t1
        rounds.append({
            "round": len(rounds),
            "certified": [r.check.ok for r in cert["results"] + cert["guards"]],
            "collisions": true_loop["collisions"],
            "simulations": true_loop["n"],
            "fit_psi_rms": float(fit_report.rms[2]),
            "extra_states": int(len(extra)),
            "alternation_volumes": cert["alternation"],
        })
        say(f"round {len(rounds) - 1}: {sum(rounds[-1]['certified'])}/{len(rounds[-1]['certified'])} barriers "
            f"certified, {true_loop['collisions']} of {true_loop['n']} true-loop runs from the certified set collided")
        done = (
            not opts.refine_rounds
            or true_loop["collisions"] == 0
            or len(rounds) > opts.refine_rounds
            or time.perf_counter() - t0 > opts.refine_seconds
        )
        if done:
            break
        extra = np.concatenate([extra, _upstream_states(scenario, np.array(true_loop["counterexamples"]), opts)])
        t1 = time.perf_counter()
        say(f"refitting with {len(extra)} counterexample and upstream states (weight {opts.refine_weight:g})")
        model, fit_report = fit_closed_loop(scenario, opts.fit, extra_states=extra, extra_weight=opts.refine_weight)
        seconds["fit"] += time.perf_counter() - t1
    results, guards, reasons, q_check = cert["results"], cert["guards"], cert["reasons"], cert["q_check"]
    barriers = cert["barriers"]
    nz = model.normalization
    if opts.refine_rounds and opts.true_loop_samples != true_loop["n"] and all(b is not None for b in barriers):
        t1 = time.perf_counter()
        true_loop = _true_loop(barriers, nz, scenario, opts, opts.true_loop_samples)
        seconds["true_loop"] += time.perf_counter() - t1
    t1 = time.perf_counter()
    say("certified volume")
    frac, interval = _volume(barriers, nz, scenario, opts.volume_samples, opts.seed)
    seconds["volume"] = time.perf_counter() - t1
    safe = None
    if opts.safe_set_samples:
        t1 = time.perf_counter()
        say("empirical safe set")
        sim = dataclasses.replace(true_loop_options(opts), track_clearance=opts.collar > 0)
        safe = estimate_safe_fraction(scenario, opts.safe_set_samples, opts.seed, sim)
        seconds["safe_set"] = time.perf_counter() - t1
    tightness = frac / safe.fraction if safe is not None and safe.fraction > 0 else None
    seconds["total"] = time.perf_counter() - t0
    if opts.robust and true_loop["collisions"]:
        # The certificate's one assumption (the true loop stays in the band) was seen to fail.
        reasons.append(f"band assumption refuted: {true_loop['collisions']} of {true_loop['n']} true-loop runs from "
                       "the certified set collided")
    if sides is not None:
        # A true-loop run from the initial set that breaks the clearance the certificate
        # would promise fails it; the split diagnosis only explains a failure.
        too_close, split = sides.collar_reason(opts.collar), sides.reason()
        crash = sides.crash_reason() or (search.reason() if search is not None else None)
        if crash is not None and (opts.robust or reasons):
            # A colliding start of the initial set refutes any certificate of the true loop (a
            # trusted one); the paper's certificate is about the model, so there it explains only.
            reasons.append(crash)
        if too_close is not None:
            reasons.append(too_close)
        if split is not None and reasons:
            reasons.append(split)
    status = VerifyStatus.VERIFIED if not reasons and results else VerifyStatus.FAILED
    if not results:
        reasons.append("the scenario has no obstacles: nothing to certify")
    return Verification(
        status=status,
        reasons=tuple(reasons),
        scenario=scenario,
        options=opts,
        model=model,
        fit_report=fit_report,
        obstacles=tuple(results),
        q_check=q_check,
        certified_fraction=frac,
        certified_interval=interval,
        safe=safe,
        tightness=tightness,
        true_loop=true_loop,
        seconds=seconds,
        guards=tuple(guards),
        rounds=tuple(rounds),
        exact=cert["exact"],
        split=sides,
        split_search=search,
    )


def effective_options(scenario: Scenario, opts: VerifyOptions) -> VerifyOptions:
    """The settings :func:`verify` runs ``scenario`` with (and records in its result).

    ``opts`` as given, except under ``invariance="auto"`` where the true field does not
    depend on x or y (:func:`uavcert.sensing.invariant_axes`): then the fit leaves those
    variables out (``fit.invariant_variables``) and the ``invariant_*`` settings replace
    the fit's degrees and the collar.

    Examples
    --------
    >>> from uavcert.scenario import load_scenario
    >>> o = verify_options("trusted", invariance="auto", invariant_p_degree=9, invariant_collar=0.5)
    >>> e = effective_options(load_scenario("corridor"), o)
    >>> e.fit.invariant_variables, e.fit.p_degree, e.collar, e.fit.collar
    ((1,), 9, 0.5, 0.5)
    >>> effective_options(load_scenario("forest3"), o) is o
    True
    """
    axes = invariant_axes(scenario) if opts.invariance == "auto" else ()
    if not axes:
        return opts
    fit = dataclasses.replace(
        opts.fit, invariant_variables=axes,
        p_degree=opts.fit.p_degree if opts.invariant_p_degree is None else opts.invariant_p_degree,
        q_degree=opts.fit.q_degree if opts.invariant_q_degree is None else opts.invariant_q_degree,
    )
    collar = opts.collar if opts.invariant_collar is None else opts.invariant_collar
    return dataclasses.replace(opts, fit=dataclasses.replace(fit, collar=collar), collar=collar)


def true_loop_options(opts: VerifyOptions) -> SimulateOptions:
    """True-loop simulation settings matching the certificate's reading of "leaves the domain".

    With ``guard_heading`` only the x-y faces of the domain count as exits (the guards
    certify that psi stays inside), else every face does, as in the seed paper.
    """
    if opts.guard_heading:
        return dataclasses.replace(opts.simulate, exit_through_heading=False)
    return opts.simulate


def _certify(
    scenario: Scenario,
    model: RationalModel,
    opts: VerifyOptions,
    run: Mapper,
    rng: np.random.Generator,
    say: Callable[[str], None],
    starts: FloatArray | None = None,
) -> dict[str, Any]:
    """Search and check every barrier for one model; returns results, guards, reasons, barriers.

    ``starts``: initial states for the model's obstruction test (None: no test).
    """
    seconds: dict[str, float] = {}
    nz = model.normalization
    cube = rng.uniform(-1, 1, size=(max(opts.check_samples, 1), 3))
    q_check = check_positive("q", model.q, model.q_gram, model.q_basis, cube)
    reasons: list[str] = []
    if not q_check[1]["ok"]:
        reasons.append(f"q > 0 not proved (lower bound {q_check[1]['lower_bound']:.3g})")
    problems = model_problems(scenario, model, opts)
    n_obs = len(scenario.obstacles)
    # Sample points of every problem's sets: for the sampled LP test before the solve and
    # for the sample checks after it.
    labels = list(range(n_obs)) + ([-1, -2] if opts.guard_heading else [])
    points = [sample_barrier_sets(scenario, nz, idx, opts.check_samples, rng, problem)
              for idx, problem in zip(labels, problems, strict=True)]
    todo = list(range(len(problems)))
    solutions: list[BarrierSolution | None] = [None] * len(problems)
    if starts is not None:
        t_o = time.perf_counter()
        hits = model_collisions(scenario, model, starts, collar=opts.collar, dt=opts.simulate.dt,
                                horizon=opts.simulate.horizon, exit_through_heading=not opts.guard_heading)
        seconds["obstruction"] = time.perf_counter() - t_o
        why = hits.reason()
        if why is not None:
            say(why)
            reasons.append(why)
            solutions = [BarrierSolution(SearchStatus.OBSTRUCTED, problem, None, (), "obstruction",
                                         "skipped (see the reasons)", 0.0) for problem in problems]
            todo = []
    if opts.precheck and todo:
        t_p = time.perf_counter()
        for i, problem in enumerate(problems):
            if i >= n_obs and any(solutions[j] is not None for j in range(n_obs)):
                break  # an obstacle is already lost; the guards are skipped below
            test = sampled_feasibility(problem, {k: v[: opts.precheck_samples] for k, v in points[i].items()},
                                       time_limit=opts.precheck_seconds)
            if not test.feasible_on_samples:
                solutions[i] = BarrierSolution(
                    SearchStatus.INFEASIBLE, problem, None, (), "lp-precheck",
                    f"no degree-{problem.degree} barrier{_form(problem)} exists even on {sum(test.n.values())} "
                    f"sampled states (LP margin {test.margin:.2g})", 0.0,
                )
        seconds["precheck"] = time.perf_counter() - t_p
        if opts.guard_heading and any(solutions[i] is not None for i in range(n_obs)):
            # An obstacle is already lost: the heading guards cannot make the certificate whole.
            for i in range(n_obs, len(problems)):
                solutions[i] = solutions[i] or BarrierSolution(
                    SearchStatus.ERROR, problems[i], None, (), "skipped", "skipped: an obstacle has no barrier", 0.0
                )
        todo = [i for i in range(len(problems)) if solutions[i] is None]
    say(f"barriers: {n_obs} obstacles" + (" + 2 heading guards" if opts.guard_heading else "")
        + (f" ({len(problems) - len(todo)} settled before the SOS programs)" if len(todo) < len(problems) else ""))
    t_b = time.perf_counter()
    for i, sol in zip(todo, run(_search, [(problems[i], opts.solver) for i in todo]), strict=True):
        solutions[i] = sol
    seconds["barriers_wall"] = time.perf_counter() - t_b
    history: list[float] = []
    if opts.alternation_rounds and all(x is not None and x.barrier is not None for x in solutions):
        t_a = time.perf_counter()
        grown, history = _grow(problems, [x for x in solutions if x is not None], opts, run, say)
        solutions = list(grown)
        seconds["alternation_wall"] = time.perf_counter() - t_a
    results: list[ObstacleResult] = []
    guards: list[ObstacleResult] = []
    t_c = 0.0
    for i, (problem, solution) in enumerate(zip(problems, solutions, strict=True)):
        assert solution is not None
        t1 = time.perf_counter()
        pts = points[i]
        if i < n_obs:
            seconds[f"barrier[{i}]"] = solution.seconds
        else:
            label = "psi_max" if i == n_obs else "psi_min"
            seconds[f"guard[{label}]"] = solution.seconds
        chk = check_barrier(solution, pts)
        t_c += time.perf_counter() - t1
        if i < n_obs:
            results.append(ObstacleResult(i, problem, solution, chk, time.perf_counter() - t1))
            if not chk.ok:
                reasons.append(f"obstacle {i}: " + "; ".join(chk.reasons))
        else:
            guards.append(ObstacleResult(-1 if i == n_obs else -2, problem, solution, chk, time.perf_counter() - t1))
            if not chk.ok:
                reasons.append(f"heading guard {label}: " + "; ".join(chk.reasons))
    seconds["checks"] = t_c
    # Exact proofs (rational arithmetic) of every identity that passed the float checks.
    t_e = time.perf_counter()
    exact: dict[Any, Any] = {"q": exact_check_positive(model.q, model.q_gram, model.q_basis)}
    if not exact["q"].ok:
        reasons.append(f"q > 0 not proved exactly: {exact['q'].reason}")
    for r in results + guards:
        if not r.check.ok:
            continue
        ex = exact_check_barrier(
            r.solution,
            barrier_sets(scenario, nz, r.obstacle, opts),
        )
        exact[r.obstacle] = ex
        if not ex.ok:
            what = f"obstacle {r.obstacle}" if r.obstacle >= 0 else ("heading guard psi_max" if r.obstacle == -1
                                                                     else "heading guard psi_min")
            reasons.append(f"{what}: exact proof failed: " + "; ".join(ex.reasons))
    seconds["exact"] = time.perf_counter() - t_e
    proved = {r.obstacle for r in results + guards if r.check.ok and exact.get(r.obstacle) is not None
              and exact[r.obstacle].ok}
    barriers = [r.solution.barrier if r.obstacle in proved else None for r in results + guards]
    return {"results": results, "guards": guards, "reasons": reasons, "barriers": barriers,
            "q_check": q_check, "seconds": seconds, "exact": exact, "alternation": history}


def _form(problem: BarrierProblem) -> str:
    """`` of the sparse form (...)`` for a problem with invariant variables, else empty."""
    inv = problem.invariant_variables
    if not inv:
        return ""
    names = problem.variables
    kept = ", ".join(n for j, n in enumerate(names) if j not in inv)
    return f" of the sparse form (a polynomial in {kept} plus {' + '.join(f'c {names[j]}' for j in inv)})"


def _upstream_states(scenario: Scenario, starts: FloatArray, opts: VerifyOptions) -> FloatArray:
    """Counterexample starts and states along their true trajectories up to the collision."""
    if len(starts) == 0:
        return np.zeros((0, 3))
    rec = simulate(scenario, starts[: opts.refine_max_counterexamples],
                   dataclasses.replace(true_loop_options(opts), record=True))
    assert rec.trajectories is not None
    pts = [starts]
    stride = max(1, rec.trajectories.shape[1] // 40)
    for traj in rec.trajectories:
        t = traj[np.isfinite(traj[:, 0])]
        pts.append(t[::stride])
    return np.concatenate(pts)


# ------------------------------------------------------------------ the general engine


class BarrierStatus(enum.Enum):
    """Outcome of :func:`find_barrier`; the value is the message for the user."""

    VERIFIED = "verified: a barrier was found and every check after the solve passed, in floats and exactly"
    FAILED_CHECK = "failed: the solver returned a barrier but the independent checks rejected it"
    INFEASIBLE = "no barrier: the solver reports the SOS program infeasible"
    NUMERICAL = "no barrier: the solver stopped on a numerical problem"
    ERROR = "no barrier: the solver failed"


@dataclass(frozen=True)
class BarrierResult:
    """What :func:`find_barrier` returns.

    Attributes
    ----------
    status
        :class:`BarrierStatus`.
    barrier
        The polynomial B (None when no candidate was found).
    solution
        The raw search result (solver status, Gram matrices).
    checks
        The independent checks.
    """

    status: BarrierStatus
    barrier: Polynomial | None
    solution: BarrierSolution
    checks: BarrierCheck

    @property
    def verified(self) -> bool:
        """True only when the status is VERIFIED."""
        return self.status is BarrierStatus.VERIFIED

    def evaluate(self, points: FloatArray) -> FloatArray:
        """B at ``(n, k)`` points (NaN if there is no barrier)."""
        p = np.asarray(points, dtype=float)
        if self.barrier is None:
            return np.full(p.reshape(-1, len(self.solution.problem.variables)).shape[0], np.nan)
        return self.barrier.evaluate(p)


def _rejection_sample(
    sets: Sequence[Polynomial], bounds: FloatArray, n: int, rng: np.random.Generator
) -> FloatArray:
    k = bounds.shape[0]
    keep = np.zeros((0, k))
    for _ in range(50):
        cand = rng.uniform(bounds[:, 0], bounds[:, 1], size=(20 * n, k))
        ok = np.ones(len(cand), dtype=bool)
        for g in sets:
            ok &= g.evaluate(cand) >= 0
        keep = np.concatenate([keep, cand[ok]])
        if len(keep) >= n:
            break
    return keep[:n]


def find_barrier(
    f: Sequence[Any],
    variables: Sequence[str],
    initial: Sequence[Any],
    unsafe: Sequence[Any],
    domain: Sequence[Any] | None = None,
    degree: int = 4,
    denominator: Any | None = None,
    *,
    solver: str | None = None,
    sample_bounds: Sequence[tuple[float, float]] | None = None,
    samples: int = 5000,
    seed: int = 0,
    **problem_options: Any,
) -> BarrierResult:
    """Search and independently check a polynomial barrier certificate for ``x' = f(x) [/ q(x)]``.

    The certificate proves: no trajectory starting in ``initial`` reaches ``unsafe`` while
    it stays in ``domain``. Conditions (each an SOS program constraint with SOS
    multipliers): ``B <= -initial_margin`` on ``initial``, ``B >= unsafe_margin`` on
    ``unsafe``, and ``dB/dt <= -derivative_rate * B`` on ``domain``.

    Parameters
    ----------
    f
        Components of the vector field (with ``denominator``: its numerator p), as sympy
        expressions, strings such as ``"x2"`` or ``"-x1 + x1^3/3 - x2"`` (read by a safe
        parser, never ``eval``), or :class:`~uavcert.polynomial.Polynomial`.
    variables
        Names of the state variables, in order.
    initial, unsafe, domain
        Lists of polynomial inequalities ``g(x) >= 0``; ``domain`` None means all of R^k.
    degree
        Degree of B (even).
    denominator
        Optional q with q > 0 on the domain (the caller must ensure it; it is not proved here).
    solver
        ``"clarabel"`` (default), ``"scs"``, ``"csdp"`` or ``"mosek"``.
    sample_bounds
        Box ``[(lo, hi)] * k`` in which the sets are sampled for the sample checks
        (default ``(-5, 5)`` per variable).
    samples, seed
        Size and seed of those samples.
    **problem_options
        Further :class:`~uavcert.barrier.BarrierProblem` fields: ``multiplier_degree``,
        ``unsafe_margin``, ``initial_margin``, ``derivative_rate``, ``gram_margin``.

    Returns
    -------
    BarrierResult
    """
    names = tuple(variables)
    allowed = {f.name for f in dataclasses.fields(BarrierProblem)} - {
        "variables", "field", "denominator", "initial", "unsafe", "domain", "degree"
    }
    unknown = set(problem_options) - allowed
    if unknown:
        raise TypeError(f"find_barrier() got unknown option(s) {sorted(unknown)}; allowed: {sorted(allowed)}")

    def polys(items: Sequence[Any]) -> tuple[Polynomial, ...]:
        return tuple(parse_polynomial(e, names) for e in items)

    problem = BarrierProblem(
        variables=names,
        field=polys(f),
        denominator=parse_polynomial(denominator, names) if denominator is not None else None,
        initial=polys(initial),
        unsafe=polys(unsafe),
        domain=(polys(domain) if domain is not None else (),),
        degree=degree,
        **problem_options,
    )
    solution = search_barrier(problem, solver=solver)
    bounds = np.array(sample_bounds if sample_bounds is not None else [(-5.0, 5.0)] * len(names), dtype=float)
    rng = np.random.default_rng(seed)
    pts = {
        "initial": _rejection_sample(problem.initial, bounds, samples, rng),
        "unsafe": _rejection_sample(problem.unsafe, bounds, samples, rng),
        "domain": _rejection_sample(problem.domain[0], bounds, samples, rng),
    }
    checks = check_barrier(solution, pts)
    exact_ok = False
    if solution.status is SearchStatus.FOUND and checks.ok:
        exact = exact_check_barrier(solution, exact_problem_sets(problem))
        exact_ok = exact.ok
        if not exact.ok:
            checks = dataclasses.replace(checks, ok=False, reasons=checks.reasons + tuple(
                f"exact proof failed: {r}" for r in exact.reasons))
    if solution.status is SearchStatus.FOUND:
        status = BarrierStatus.VERIFIED if checks.ok and exact_ok else BarrierStatus.FAILED_CHECK
    else:
        status = {
            SearchStatus.INFEASIBLE: BarrierStatus.INFEASIBLE,
            SearchStatus.NUMERICAL: BarrierStatus.NUMERICAL,
        }.get(solution.status, BarrierStatus.ERROR)
    return BarrierResult(status=status, barrier=solution.barrier, solution=solution, checks=checks)
