"""What the stages of :func:`uavcert.pipeline.verify` return: frozen dataclasses that print themselves.

:class:`BarrierId` names what a barrier guards (an obstacle or a psi face of the domain);
:class:`Verification` is the whole answer, and ``print(v)`` gives the summary that
``uavcert verify`` shows.
"""

from __future__ import annotations

import enum
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uavcert.check import BarrierCheck, GramCheck
from uavcert.exact import ExactBarrierCheck, ExactCheck
from uavcert.model import FitReport, RationalModel, sparse_names
from uavcert.obstruction import SplitSearch, SplitSides, obstruction_class
from uavcert.options import VerifyOptions
from uavcert.polynomial import Normalization, Polynomial
from uavcert.problem import BarrierProblem, BarrierSolution, SearchStatus
from uavcert.scenario import Scenario
from uavcert.simulate import SafeSetEstimate

__all__ = [
    "BarrierId",
    "Certification",
    "Clock",
    "Obstructions",
    "ObstacleResult",
    "PositivityCheck",
    "Refinement",
    "RoundRecord",
    "TrueLoopCheck",
    "Verification",
    "VerifyStatus",
    "certified_mask",
    "certified_value",
    "clip",
    "proved_barrier",
]

FloatArray = NDArray[np.float64]

FACES = ("psi_max", "psi_min")


@dataclass(frozen=True, order=True)
class BarrierId:
    """What one barrier guards: obstacle ``obstacle`` of the scenario, or the psi face ``face``.

    Examples
    --------
    >>> BarrierId.of_obstacle(2).label, BarrierId.of_face("psi_min").label
    ('obstacle 2', 'heading guard psi_min')
    >>> BarrierId.of_face("psi_max").index, BarrierId.from_index(-2).face
    (-1, 'psi_min')
    """

    obstacle: int | None = None
    face: str | None = None

    def __post_init__(self) -> None:
        if (self.obstacle is None) == (self.face is None) or (self.face is not None and self.face not in FACES):
            raise ValueError(f"a barrier guards one obstacle index or one face of {FACES}, got {self!r}")

    @classmethod
    def of_obstacle(cls, index: int) -> BarrierId:
        """The barrier of obstacle ``index``."""
        return cls(obstacle=int(index))

    @classmethod
    def of_face(cls, face: str) -> BarrierId:
        """The heading guard of ``"psi_max"`` or ``"psi_min"``."""
        return cls(face=face)

    @classmethod
    def from_index(cls, index: int) -> BarrierId:
        """From the set functions' index: an obstacle ``>= 0``, -1 psi_max, -2 psi_min."""
        return cls.of_obstacle(index) if index >= 0 else cls.of_face(FACES[-1 - index])

    @property
    def index(self) -> int:
        """The set functions' index (:func:`uavcert.sets.exact_sets`): obstacle ``>= 0``, -1 / -2 for the faces."""
        return self.obstacle if self.obstacle is not None else -1 - FACES.index(str(self.face))

    @property
    def is_guard(self) -> bool:
        """True for a heading guard."""
        return self.face is not None

    @property
    def label(self) -> str:
        """``"obstacle 2"`` or ``"heading guard psi_max"``: how messages name it."""
        return f"obstacle {self.obstacle}" if self.face is None else f"heading guard {self.face}"


class VerifyStatus(enum.Enum):
    """Outcome of :func:`uavcert.pipeline.verify`; the value is the message for the user."""

    VERIFIED = "verified: every obstacle has a barrier and every check after the solve passed"
    FAILED = "failed: not every obstacle could be certified (see the reasons)"


class Clock:
    """Wall time per stage [s]: ``with clock("fit"): ...`` adds to ``clock.seconds["fit"]``."""

    def __init__(self) -> None:
        self.start = time.perf_counter()
        self.seconds: dict[str, float] = {}

    @contextmanager
    def __call__(self, stage: str) -> Iterator[None]:
        """Time the block and add it to ``stage``."""
        t = time.perf_counter()
        try:
            yield
        finally:
            self.add(stage, time.perf_counter() - t)

    def add(self, stage: str, seconds: float) -> None:
        """Add ``seconds`` to ``stage``."""
        self.seconds[stage] = self.seconds.get(stage, 0.0) + seconds

    def elapsed(self) -> float:
        """Seconds since the clock was made."""
        return time.perf_counter() - self.start


@dataclass(frozen=True)
class ObstacleResult:
    """Barrier search and checks for one barrier (an obstacle's or a heading guard's)."""

    id: BarrierId
    problem: BarrierProblem
    solution: BarrierSolution
    check: BarrierCheck
    seconds_check: float

    @property
    def certified(self) -> bool:
        """Whether this barrier passed every float check."""
        return self.check.ok

    @property
    def obstacle(self) -> int | None:
        """The obstacle index (None for a heading guard)."""
        return self.id.obstacle


def proved_barrier(result: ObstacleResult, exact: Mapping[BarrierId, ExactBarrierCheck]) -> Polynomial | None:
    """The barrier of ``result`` when its float check and its exact proof both passed, else None."""
    ex = exact.get(result.id)
    return result.solution.barrier if result.check.ok and ex is not None and ex.ok else None


@dataclass(frozen=True)
class PositivityCheck:
    """The float proof that the model's denominator q is positive on the whole domain."""

    gram: GramCheck
    ok: bool
    lower_bound: float
    report: dict[str, Any]

    @classmethod
    def of(cls, result: tuple[GramCheck, dict[str, Any]]) -> PositivityCheck:
        """From :func:`uavcert.check.check_positive`'s ``(check, report)``."""
        chk, rep = result
        return cls(chk, bool(rep["ok"]), float(rep["lower_bound"]), dict(rep))

    def to_dict(self) -> dict[str, Any]:
        """The certificate's ``checks.q``."""
        return {"gram": self.gram.to_dict(), **self.report}


@dataclass(frozen=True)
class TrueLoopCheck:
    """True ray-casting closed-loop runs from states sampled in the certified set."""

    n: int
    collisions: int
    counterexamples: FloatArray
    hit_points: FloatArray | None
    note: str

    @classmethod
    def none(cls, note: str) -> TrueLoopCheck:
        """No runs (no certified set, or none asked for)."""
        return cls(0, 0, np.zeros((0, 3)), None, note)

    def to_dict(self) -> dict[str, Any]:
        """The certificate's ``checks.true_loop``."""
        d: dict[str, Any] = {"n": self.n, "collisions": self.collisions,
                             "counterexamples": self.counterexamples.tolist()}
        if self.hit_points is not None:
            d["hit_points"] = self.hit_points.tolist()
        d["note"] = self.note
        return d


@dataclass(frozen=True)
class Obstructions:
    """The true loop's runs from the initial set before any SOS program (:mod:`uavcert.obstruction`).

    ``starts``: the sampled initial states (None when the tests are off); ``split``: how the
    runs pass each obstacle; ``search``: the bisection across each straddled split.
    """

    starts: FloatArray | None = None
    split: SplitSides | None = None
    search: SplitSearch | None = None


@dataclass(frozen=True)
class Certification:
    """One model's barriers, searched and checked (:func:`uavcert.stages.certify`).

    ``failures`` decide the status; ``barriers`` are the proved ones, the obstacles' then
    the guards' (None where a float or exact check failed); ``alternation`` the sampled certified volume
    after each alternation round.
    """

    results: tuple[ObstacleResult, ...]
    guards: tuple[ObstacleResult, ...]
    q_check: PositivityCheck
    exact_q: ExactCheck
    exact: dict[BarrierId, ExactBarrierCheck]
    failures: tuple[str, ...]
    barriers: tuple[Polynomial | None, ...]
    alternation: tuple[float, ...]

    @property
    def complete(self) -> bool:
        """True when every barrier was proved."""
        return bool(self.barriers) and all(b is not None for b in self.barriers)


@dataclass(frozen=True)
class RoundRecord:
    """One round of counterexample-guided refinement: the barriers certified and the true-loop runs."""

    round: int
    certified: tuple[bool, ...]
    collisions: int
    simulations: int
    fit_psi_rms: float
    extra_states: int
    alternation_volumes: tuple[float, ...]

    def summary(self) -> str:
        """One line for the progress messages."""
        alt = len(self.alternation_volumes) - 1
        after = f" after {alt} alternation round{'' if alt == 1 else 's'}" if alt > 0 else ""
        return (f"refinement round {self.round}: {sum(self.certified)}/{len(self.certified)} barriers "
                f"certified{after}; {self.collisions} of {self.simulations} true-loop runs from the certified set "
                "collided (the refinement's sample; the final check follows)")


@dataclass(frozen=True)
class Refinement:
    """The certification after counterexample-guided refinement (:func:`uavcert.stages.refine`).

    The last round's model, fit report, certification and true-loop runs (at the full
    ``sampling.true_loop`` count), and one :class:`RoundRecord` per round.
    """

    model: RationalModel
    report: FitReport
    certification: Certification
    true_loop: TrueLoopCheck
    rounds: tuple[RoundRecord, ...]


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


@dataclass(frozen=True)
class Verification:
    """Everything :func:`uavcert.pipeline.verify` found; ``print(v)`` gives its summary.

    Attributes
    ----------
    status
        ``VERIFIED`` or ``FAILED``.
    failures
        What decided a ``FAILED`` status (empty when verified).
    notes
        Explanations that decide nothing (e.g. which obstacle the initial set straddles).
    scenario, options, model, fit_report
        Inputs (``options`` as run: :func:`uavcert.options.resolve`) and the fitted closed loop.
    obstacles, guards
        One :class:`ObstacleResult` per obstacle, then per heading guard.
    q_check
        Float proof that q > 0.
    certified_fraction, certified_interval
        Fraction of the domain box with ``max_i B_i <= 0`` (Monte Carlo, 95 % interval);
        0 unless every obstacle (and heading guard) has a proved barrier.
    safe
        Empirical safe fraction of the true loop (None if skipped).
    tightness
        ``certified_fraction / safe.fraction`` (None without ``safe``).
    true_loop
        True-loop simulations from the certified set.
    seconds
        Wall time per stage [s].
    rounds
        One :class:`RoundRecord` per refinement round.
    exact
        Exact (rational) proofs per barrier, and ``exact_q`` that of q > 0.
    split, split_search
        The obstruction tests' results (None when off, or nothing straddled).
    """

    status: VerifyStatus
    failures: tuple[str, ...]
    notes: tuple[str, ...]
    scenario: Scenario
    options: VerifyOptions
    model: RationalModel
    fit_report: FitReport
    obstacles: tuple[ObstacleResult, ...]
    guards: tuple[ObstacleResult, ...]
    q_check: PositivityCheck
    certified_fraction: float
    certified_interval: tuple[float, float]
    safe: SafeSetEstimate | None
    tightness: float | None
    true_loop: TrueLoopCheck
    seconds: dict[str, float]
    rounds: tuple[RoundRecord, ...] = ()
    exact: dict[BarrierId, ExactBarrierCheck] = field(default_factory=dict)
    exact_q: ExactCheck | None = None
    split: SplitSides | None = None
    split_search: SplitSearch | None = None

    @property
    def verified(self) -> bool:
        """True only when :attr:`status` is ``VERIFIED``."""
        return self.status is VerifyStatus.VERIFIED

    @property
    def reasons(self) -> tuple[str, ...]:
        """The failures, then the notes: what the certificate's ``checks.reasons`` lists."""
        return self.failures + self.notes

    @property
    def obstruction(self) -> str:
        """The first obstruction found before the SOS programs, as one word.

        ``"crash"``: a start of the initial set collides in the true loop; ``"straddled"``:
        the true loop passes some obstacle on both sides (no certificate built on a
        continuous model exists); ``"model"``: the fitted model's own trajectories from the
        initial set reach an obstacle; ``"collar"``: true-loop runs from the initial set
        come closer than the collar; ``"none"``: nothing rules a certificate out.
        """
        hits = any(o.solution.status is SearchStatus.OBSTRUCTED for o in self.obstacles)
        return obstruction_class(self.split, self.split_search, model_hits=hits, collar=self.options.collar)

    @property
    def collar_safe_fraction(self) -> float | None:
        """Fraction of the domain whose true trajectory keeps the collar (None without a collar)."""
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
        """Barriers defining the certified set: one per obstacle, then the heading guards (None if unproved)."""
        return tuple(proved_barrier(o, self.exact) for o in self.obstacles + self.guards)

    def barrier_max(self, states: FloatArray) -> FloatArray:
        """``max_i B_i(z(s))`` at ``(n, 3)`` states (inf if some obstacle has no barrier)."""
        return certified_value(self.barriers, self.model.normalization, states)

    def summary_lines(self, method: str | None = None) -> list[str]:
        """The lines ``uavcert verify`` prints: fit, obstructions, barriers, fractions, times.

        ``method``: the preset's name for the first line (``"trusted"``, ``"paper"``).
        """
        return [self._fit_line(method), *(_indent(self._fit_lines() + self._obstruction_lines()
                                                  + self._barrier_lines() + self._fraction_lines()))]

    def _fit_line(self, method: str | None) -> str:
        fo, fr = self.options.fit, self.fit_report
        kept, _ = sparse_names(fo.invariant_variables)
        sparse = f" in {kept}" if fo.invariant_variables else ""
        how = f" ({method} method)" if method else ""
        return (f"scenario {self.scenario.name}{how}: {len(self.scenario.obstacles)} obstacles; "
                f"fit p{fo.p_degree}/q{fo.q_degree}{sparse} on {fo.samples} samples, psi' RMS error "
                f"{fr.rms[2]:.3f} rad/s (signal {fr.signal_rms[2]:.3f})")

    def _fit_lines(self) -> list[str]:
        fo, how = self.options.fit, self.model.info
        kept, names = sparse_names(fo.invariant_variables)
        out = []
        if fo.invariant_variables:
            out.append(f"the true field does not depend on {names} here: sparse bases (model in {kept}; each "
                       f"barrier a polynomial in {kept} plus a linear term in {names})")
        if how.get("kinematics") == "exact":
            out.append(f"x', y' exact (sin, cos interpolation errors <= {how['sin_error_bound']:.2g}, "
                       f"{how['cos_error_bound']:.2g}; times v / half-width, the rates' bounds in z that `uavcert "
                       f"check` re-derives); psi' error band +-{how['psi_rate_band']:.3g} rad/s "
                       f"({how['psi_rate_band_how']})")
        out += [f"refinement round {r.round}: {r.collisions} of {r.simulations} true-loop runs collided; "
                "refitted with counterexamples" for r in self.rounds[:-1]]
        q = self.q_check
        out.append(f"q > 0 on the domain: {'proved' if q.ok else 'NOT proved'} (q >= {q.lower_bound:.3g})")
        return out

    def _obstruction_lines(self) -> list[str]:
        out = []
        if self.split is not None:
            both = self.split.straddled()
            out.append(f"initial set, {self.options.sampling.obstruction} true-loop runs: closest approach to an "
                       f"obstacle {float(min(self.split.clearance)):.2f} m"
                       + (f"; obstacle(s) {both} passed on both sides" if both
                          else "; every obstacle passed on one side"))
        if self.split_search is not None:
            out.append(self.split_search.summary())
        if self.split is not None and self.split.crash is not None:
            out.append(f"a sampled start of the initial set collides in the true loop (obstacle "
                       f"{self.split.crash_obstacle} after {self.split.crash_time:.2f} s)")
        return out

    def _barrier_lines(self) -> list[str]:
        out = []
        for o in self.obstacles:
            exact = self.exact.get(o.id)
            proved = proved_barrier(o, self.exact) is not None
            word = "certified" if proved else "NOT certified"
            reasons = o.check.reasons if not o.certified else (("exact proof failed: " + "; ".join(exact.reasons),)
                                                               if exact is not None and not exact.ok else ())
            why = "" if proved else f" - {clip('; '.join(reasons), 200)}"
            out.append(f"{o.id.label}: {word} (degree {self.options.barrier.degree}, {o.solution.solver}: "
                       f"{o.solution.solver_status}, {o.solution.seconds:.1f} s){why}")
        for o in self.guards:
            word = "certified" if proved_barrier(o, self.exact) is not None else "NOT certified"
            out.append(f"{o.id.label}: {word} ({o.solution.solver_status}, {o.solution.seconds:.1f} s)")
        return out

    def _fraction_lines(self) -> list[str]:
        lo, hi = self.certified_interval
        out = [f"certified fraction of the domain: {self.certified_fraction:.3f} (95% {lo:.3f} - {hi:.3f})"]
        if self.safe is not None:
            tight = "n/a" if self.tightness is None else f"{self.tightness:.3f}"
            out.append(f"empirical safe fraction (true loop): {self.safe.fraction:.3f}; tightness {tight}")
            collar = self.collar_summary()
            if collar is not None:
                out.append(collar)
        tl = self.true_loop
        if tl.n:
            assumption = (
                "the proof covers every field within the error bands; the true loop is assumed to stay in them"
                if self.options.robust
                else "the certificate is a proof about the fitted model p/q, which only approximates the true loop"
            )
            out.append(f"true ray-casting loop from the certified set: {tl.collisions} of {tl.n} simulations "
                       f"collided ({assumption})")
        each = {k: t for k, t in self.seconds.items() if "[" in k}  # one barrier's programs, in a worker
        out.append("time [s]: " + ", ".join(f"{k} {t:.2f}" for k, t in self.seconds.items() if k not in each)
                   + ("; per barrier (solved side by side, inside the wall times): "
                      + ", ".join(f"{k} {t:.2f}" for k, t in each.items()) if each else ""))
        return out

    def outcome_lines(self) -> list[str]:
        """The ``why:`` lines, the ``next:`` lines and the final ``status:`` line."""
        lines = [f"why: {r}" for r in self.reasons if not r.startswith(("obstacle ", "heading guard "))]
        why = "" if self.verified else f" ({clip('; '.join(self.reasons), 300)})"
        return lines + [f"next: {t}" for t in self.next_steps()] + [
            f"status: {'verified' if self.verified else 'failed'}{why}"]

    def next_steps(self) -> list[str]:
        """What to try when the global certificate fails (empty when verified)."""
        if self.verified or not self.scenario.obstacles:
            return []
        out = []
        rms, signal = float(self.fit_report.rms[2]), float(self.fit_report.signal_rms[2])
        if signal > 0 and rms > 0.5 * signal:
            out.append(f"the global model p/q misses the true psi' (RMS error {rms:.2f} of a {signal:.2f} rad/s "
                       "signal): the ray-casting loop jumps where obstacles' silhouettes change, and one rational "
                       "model cannot follow; region certificates fit a model per slab of the flight")
        out.append("--cells certifies the part of X0 that slab chains (one per passing class, local models, no "
                   "global barrier) can prove; on forests only --cells --method paper certifies (docs/results.md)")
        return out

    def __str__(self) -> str:
        return "\n".join([*self.summary_lines(), *self.outcome_lines()])


def clip(text: str, most: int) -> str:
    """``text`` cut to at most ``most`` characters at a word boundary, with " ..." where cut.

    Examples
    --------
    >>> clip("no barrier exists here", 15)
    'no barrier ...'
    """
    if len(text) <= most:
        return text
    cut = text[:max(most - 4, 1)]
    return (cut.rsplit(" ", 1)[0] if " " in cut else cut).rstrip(" ,;(") + " ..."


def _indent(lines: list[str]) -> list[str]:
    return ["  " + line for line in lines]
