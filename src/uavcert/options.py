"""Settings of :func:`uavcert.pipeline.verify`: a few frozen objects and two presets.

:class:`VerifyOptions` holds one object per concern. A part that can be switched off is
an optional sub-object, and ``None`` is the one way to say "off":

- ``fit``: samples and rational fit (:class:`~uavcert.model.FitOptions`);
- ``barrier``: the SOS programs' form (:class:`BarrierOptions`);
- ``solver``: the SDP solver (None: Clarabel);
- ``collar``: the clearance [m] the certificate promises around obstacles;
- ``robust``: the derivative condition for every field within the error bands;
- ``guards``: barriers on the psi faces (:class:`GuardOptions`; None: off);
- ``precheck``: a sampled LP before each SOS program (:class:`PrecheckOptions`; None: off);
- ``refine``: counterexample-guided refitting (:class:`RefineOptions`; None: off);
- ``alternation``: the B / multiplier alternation (:class:`AlternationOptions`; None: off);
- ``sparse``: sparse bases where the field is invariant (:class:`SparseOptions`; None: off);
- ``sampling``: Monte Carlo sizes and the seed (:class:`SamplingOptions`);
- ``simulate``: the true-loop simulation (:class:`~uavcert.simulate.SimulateOptions`).

The presets are constructors: :meth:`VerifyOptions.trusted` (the default, in Python as in
the CLI) and :meth:`VerifyOptions.paper`. Both take changes as *flat keys*
(:data:`FLAT_KEYS`, e.g. ``barrier_degree=6``, ``alternation_rounds=None``): the names the
campaign files' ``[verify]`` table and the certificate's ``proof.options`` use.

Settings that a scenario forces are resolved in one place, :func:`resolve`: where the
true field does not depend on x or y, :attr:`VerifyOptions.sparse` replaces the fit's
degrees and the collar. :func:`uavcert.pipeline.verify` records the resolved options in
its result and the certificate.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from uavcert.model import FitOptions
from uavcert.scenario import Scenario
from uavcert.sensing import invariant_axes
from uavcert.simulate import SimulateOptions
from uavcert.solvers import SOLVERS

__all__ = [
    "AlternationOptions",
    "BarrierOptions",
    "FLAT_KEYS",
    "GuardOptions",
    "COUNT_LIMIT",
    "PRESETS",
    "SEED_LIMIT",
    "PrecheckOptions",
    "RefineOptions",
    "SamplingOptions",
    "SparseOptions",
    "VerifyOptions",
    "resolve",
    "true_loop_options",
]

REGIONS = ("box", "outside")

COUNT_LIMIT = 10_000_000
"""The largest sample or run count the CLI and the campaign files accept for a verification."""

SEED_LIMIT = 2**32 - 1
"""The largest seed the CLI and the campaign files accept."""


def _int(name: str, value: Any, low: int = 0, *, even: bool = False, none: bool = False) -> None:
    if none and value is None:
        return
    if isinstance(value, bool) or not isinstance(value, int) or value < low or (even and value % 2):
        kind = "an even integer" if even else "an integer"
        raise ValueError(f"{name} must be {kind} >= {low}{' or None' if none else ''}, got {value!r}")


def _number(name: str, value: Any, *, positive: bool = False, none: bool = False) -> None:
    if none and value is None:
        return
    ok = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
    if not ok or value < 0 or (positive and value == 0):
        what = "a positive number" if positive else "a number >= 0"
        raise ValueError(f"{name} must be {what}{' or None' if none else ''}, got {value!r}")


def _region(name: str, value: Any) -> None:
    if value not in REGIONS:
        raise ValueError(f"{name} must be 'box' or 'outside', got {value!r}")


@dataclass(frozen=True, kw_only=True)
class BarrierOptions:
    """The form of each barrier's SOS program.

    Attributes
    ----------
    degree
        Degree of each barrier B_i (even).
    multiplier_degree
        Degree of the SOS multipliers; None chooses it from each condition's degree.
    unsafe_margin
        B_i >= unsafe_margin on the unsafe set (this also fixes the scale of B_i).
    initial_margin
        B_i <= -initial_margin on the initial set.
    gram_margin
        Every Gram matrix >= gram_margin * I, so that the solution lies strictly inside the
        SOS cone and survives the checks after the solve.
    region
        Where dB_i/dt <= 0 is imposed: ``"box"``, the whole domain box (the seed paper);
        ``"outside"``, only outside obstacle i grown by the collar (sound by the
        max-combination argument, docs/method.md).
    volume_objective
        Minimise the mean of B_i over the domain box (a convex surrogate for a large
        certified set) instead of pure feasibility.
    """

    degree: int = 4
    multiplier_degree: int | None = None
    unsafe_margin: float = 1.0
    initial_margin: float = 0.0
    gram_margin: float = 1e-6
    region: str = "box"
    volume_objective: bool = False

    def __post_init__(self) -> None:
        _int("barrier_degree", self.degree, 2, even=True)
        _int("multiplier_degree", self.multiplier_degree, 0, even=True, none=True)
        _number("unsafe_margin", self.unsafe_margin, positive=True)
        _number("gram_margin", self.gram_margin, positive=True)
        _number("initial_margin", self.initial_margin)
        _region("derivative_region", self.region)


@dataclass(frozen=True, kw_only=True)
class GuardOptions:
    """Two more barriers, one per psi face of the domain; then "leaves the domain" means the x-y box.

    Attributes
    ----------
    slab
        Each guard is >= unsafe_margin on a slab of this relative width (fraction of the psi
        half-range) at its face.
    region
        Where the guards' derivative condition is imposed: ``"box"`` or ``"outside"`` every
        obstacle grown by the collar (up to :data:`uavcert.sets.GUARD_PIECES_MAX` pieces,
        else the box).
    """

    slab: float = 0.05
    region: str = "box"

    def __post_init__(self) -> None:
        _number("heading_slab", self.slab, positive=True)
        _region("guard_region", self.region)


@dataclass(frozen=True, kw_only=True)
class PrecheckOptions:
    """A linear program over B's coefficients on sampled sets before each SOS program.

    Where it proves that no barrier of the degree exists even on the samples, the SOS solve
    is skipped (:func:`uavcert.precheck.sampled_feasibility`).

    Attributes
    ----------
    samples
        Points per set.
    seconds
        Time limit [s] of each LP (None: none). An LP stopped by it rules nothing out.
    """

    samples: int = 3000
    seconds: float | None = 60.0

    def __post_init__(self) -> None:
        _int("precheck_samples", self.samples, 1)
        _number("precheck_seconds", self.seconds, positive=True, none=True)


@dataclass(frozen=True, kw_only=True)
class RefineOptions:
    """Counterexample-guided refinement of the fit.

    Up to ``rounds`` times: simulate the true loop from ``samples`` states of the certified
    set, add the colliding starts and states upstream on their trajectories (at most
    ``max_counterexamples`` runs) to the fit with weight ``weight``, refit and re-verify;
    stop early when no run collides or after ``seconds`` [s].
    """

    rounds: int = 2
    samples: int = 1000
    weight: float = 20.0
    seconds: float = 120.0
    max_counterexamples: int = 50

    def __post_init__(self) -> None:
        _int("refine_rounds", self.rounds, 1)
        _int("refine_samples", self.samples, 1)
        _int("refine_max_counterexamples", self.max_counterexamples, 1)
        _number("refine_weight", self.weight, positive=True)
        _number("refine_seconds", self.seconds)


@dataclass(frozen=True, kw_only=True)
class AlternationOptions:
    """Grow each certified set by the bilinear alternation between B and L in ``dB/dt <= L B``.

    At most ``rounds`` rounds, each a multiplier step and a B-step per barrier that
    minimises the mean of B where the other barriers are <= 0; stops when the sampled
    certified volume grows by less than 1 % (:func:`uavcert.barrier.alternate_barrier`).
    ``multiplier_degree`` is the degree of L (any sign).
    """

    rounds: int = 2
    multiplier_degree: int = 2

    def __post_init__(self) -> None:
        _int("alternation_rounds", self.rounds, 1)
        _int("alternation_multiplier_degree", self.multiplier_degree, 0)


@dataclass(frozen=True, kw_only=True)
class SparseOptions:
    """Sparse bases where the true field does not depend on x or y (an infinite corridor).

    The model then leaves that variable out and each barrier depends on it only through
    one linear term (:func:`uavcert.sensing.invariant_axes` decides it exactly). The
    programs are much smaller, which pays for a closer fit, a smaller error band and so a
    smaller collar: where it applies, these settings replace ``fit.p_degree``,
    ``fit.q_degree`` and ``collar`` (None: keep the general setting). See :func:`resolve`.
    """

    p_degree: int | None = None
    q_degree: int | None = None
    collar: float | None = None

    def __post_init__(self) -> None:
        _int("invariant_p_degree", self.p_degree, 0, none=True)
        _int("invariant_q_degree", self.q_degree, 0, even=True, none=True)
        _number("invariant_collar", self.collar, none=True)


@dataclass(frozen=True, kw_only=True)
class SamplingOptions:
    """Monte Carlo sizes after the fit, and their seed.

    Attributes
    ----------
    check
        Points per set for the sample checks after the solve.
    volume
        Points for the certified volume fraction of the domain.
    true_loop
        True closed-loop simulations started in the certified set.
    safe_set
        States for the empirical safe fraction (None: skip; no tightness then).
    obstruction
        States of the initial set from which the fitted model and the true loop are run
        before any SOS program (:mod:`uavcert.obstruction`; None: skip these tests).
    seed
        Seed of every random sample after the fit.
    """

    check: int = 20000
    volume: int = 200_000
    true_loop: int = 2000
    safe_set: int | None = 2000
    obstruction: int | None = 500
    seed: int = 0

    def __post_init__(self) -> None:
        for name, value in (("check_samples", self.check), ("volume_samples", self.volume),
                            ("true_loop_samples", self.true_loop), ("seed", self.seed)):
            _int(name, value, 0)
        _int("safe_set_samples", self.safe_set, 1, none=True)
        _int("obstruction_samples", self.obstruction, 1, none=True)


def _trusted_fit() -> FitOptions:
    return FitOptions(kinematics="exact", q_degree=2)


@dataclass(frozen=True, kw_only=True)
class VerifyOptions:
    """Settings of :func:`uavcert.pipeline.verify`; the defaults are the trusted preset.

    See the module docstring for the fields; ``None`` switches an optional part off.

    Examples
    --------
    >>> VerifyOptions() == VerifyOptions.trusted()
    True
    >>> VerifyOptions.paper().fit.q_degree, VerifyOptions.trusted().robust
    (4, True)
    >>> o = VerifyOptions.trusted(barrier_degree=6, alternation_rounds=None)
    >>> o.barrier.degree, o.alternation
    (6, None)
    """

    fit: FitOptions = field(default_factory=_trusted_fit)
    barrier: BarrierOptions = BarrierOptions(region="outside")
    solver: str | None = None
    collar: float = 1.5
    robust: bool = True
    guards: GuardOptions | None = GuardOptions(region="outside")
    precheck: PrecheckOptions | None = PrecheckOptions()
    refine: RefineOptions | None = RefineOptions()
    alternation: AlternationOptions | None = AlternationOptions()
    sparse: SparseOptions | None = SparseOptions(q_degree=4, collar=0.5)
    sampling: SamplingOptions = SamplingOptions()
    simulate: SimulateOptions = SimulateOptions()

    def __post_init__(self) -> None:
        _number("collar", self.collar)
        required: dict[str, type] = {"fit": FitOptions, "barrier": BarrierOptions, "sampling": SamplingOptions,
                                     "simulate": SimulateOptions}
        for name, kind in (*required.items(), *_PARTS.items()):
            value = getattr(self, name)
            if not isinstance(value, kind) and (name in required or value is not None):
                raise ValueError(f"{name} must be a {kind.__name__}{'' if name in required else ' or None'}, "
                                 f"got {value!r}")
        if not isinstance(self.robust, bool):
            raise ValueError(f"robust must be true or false, got {self.robust!r}")
        if self.solver is not None and self.solver not in SOLVERS:
            raise ValueError(f"solver must be one of {', '.join(SOLVERS)} or None, got {self.solver!r}")

    @classmethod
    def trusted(cls, *, fit_changes: Mapping[str, Any] | None = None, **changes: Any) -> VerifyOptions:
        """Certificates meant to hold for the true loop (the default).

        x' and y' from the exact kinematics (Chebyshev interpolants with rigorous error
        bounds), psi' fitted by p5/q2 outside a 1.5 m collar around the obstacles, the
        derivative condition for every field within the error bands and only outside the
        grown obstacles, heading guards (so "leaves the domain" means leaving the x-y box),
        up to two rounds of counterexample-guided refitting and two rounds of the
        B / multiplier alternation. Where the true field does not depend on x or y, sparse
        bases allow a p5/q4 fit and a 0.5 m collar.

        ``changes`` are flat keys (:data:`FLAT_KEYS`), ``fit_changes`` fields of the fit.
        """
        return cls().updated(fit_changes=fit_changes, **changes)

    @classmethod
    def paper(cls, *, fit_changes: Mapping[str, Any] | None = None, **changes: Any) -> VerifyOptions:
        """The seed paper's method: all three rates fitted by p5/q4, dB/dt <= 0 on the whole box.

        No error band, no guards (psi faces count as exits), no refinement, alternation or
        sparse bases; the certificate is a proof about the fitted model.
        """
        base = cls(fit=FitOptions(), barrier=BarrierOptions(), collar=0.0, robust=False, guards=None, refine=None,
                   alternation=None, sparse=None)
        return base.updated(fit_changes=fit_changes, **changes)

    @classmethod
    def preset(cls, method: str, **changes: Any) -> VerifyOptions:
        """:meth:`trusted` or :meth:`paper` by name (``PRESETS``)."""
        if method not in PRESETS:
            raise ValueError(f"unknown method {method!r} (known: {', '.join(PRESETS)})")
        return cls.trusted(**changes) if method == "trusted" else cls.paper(**changes)

    def updated(self, *, fit_changes: Mapping[str, Any] | None = None, **changes: Any) -> VerifyOptions:
        """These options with flat-key ``changes`` (:data:`FLAT_KEYS`) and fit ``fit_changes``.

        A top-level field may also be given whole (``fit=FitOptions(...)``,
        ``refine=None``). Switches (``guard_heading``, ``precheck``, ``invariance``) and
        counts whose 0 means off (``refine_rounds``, ``alternation_rounds``,
        ``safe_set_samples``, ``obstruction_samples``) accept that spelling, as in the
        campaign files; the objects hold ``None``. An explicit ``collar`` or fit degree
        also holds where the sparse bases apply, unless its ``invariant_*`` key is given.

        Examples
        --------
        >>> VerifyOptions.paper(refine_rounds=3, refine_samples=100).refine.samples
        100
        >>> VerifyOptions.trusted(collar=2.0).sparse.collar
        2.0
        >>> VerifyOptions.paper(heading_slab=0.1)
        Traceback (most recent call last):
        ...
        ValueError: heading_slab sets guards, which is off here: set guard_heading=True too
        """
        fit_changes = dict(fit_changes or {})
        whole = {k: changes.pop(k) for k in list(changes) if k in _FIELDS and (
            k not in FLAT_KEYS or (k in _PARTS and isinstance(changes[k], _PARTS[k])))}
        unknown = sorted(set(changes) - set(FLAT_KEYS))
        if unknown:
            raise ValueError(f"unknown option(s) {', '.join(unknown)} (known: {', '.join(sorted(FLAT_KEYS))})")
        parts = {name: getattr(self, name) for name in _FIELDS}
        parts.update(whole)
        if fit_changes:
            parts["fit"] = dataclasses.replace(parts["fit"], **fit_changes)
        # Switches first, so that their sub-settings in the same call find them on.
        for key in sorted(changes, key=lambda k: FLAT_KEYS[k][1] is not None):
            _apply(parts, key, changes[key], changes)
        if parts["sparse"] is not None:
            for key, value in (("invariant_collar", changes.get("collar")),
                               ("invariant_p_degree", fit_changes.get("p_degree")),
                               ("invariant_q_degree", fit_changes.get("q_degree"))):
                if value is not None and key not in changes:
                    _apply(parts, key, value, changes)
        return VerifyOptions(**parts)

    def flat(self) -> dict[str, Any]:
        """Every setting but ``fit`` and ``simulate`` under its flat key (:data:`FLAT_KEYS`).

        Off parts read as their switch off (``guard_heading=False``, counts 0) and their
        sub-settings as the defaults; :meth:`updated` reads this back.
        """
        out: dict[str, Any] = {}
        for key, (part, attr) in FLAT_KEYS.items():
            obj = getattr(self, part)
            if part not in _PARTS:
                value = obj if attr is None else getattr(obj, attr)
                out[key] = 0 if key in _ZERO_OFF and value is None else value
            elif attr is None:
                if obj is None:
                    out[key] = _SWITCH_OFF[key]
                elif key in _COUNT_SWITCHES:
                    out[key] = getattr(obj, _COUNT_SWITCHES[key])
                else:
                    out[key] = _SWITCH_ON.get(key, True)
            else:
                out[key] = getattr(obj if obj is not None else _PARTS[part](), attr)
        return out


_PARTS: dict[str, type] = {
    "guards": GuardOptions, "precheck": PrecheckOptions, "refine": RefineOptions,
    "alternation": AlternationOptions, "sparse": SparseOptions,
}
_FIELDS = tuple(f.name for f in dataclasses.fields(VerifyOptions))

FLAT_KEYS: dict[str, tuple[str, str | None]] = {
    "barrier_degree": ("barrier", "degree"),
    "multiplier_degree": ("barrier", "multiplier_degree"),
    "unsafe_margin": ("barrier", "unsafe_margin"),
    "initial_margin": ("barrier", "initial_margin"),
    "gram_margin": ("barrier", "gram_margin"),
    "derivative_region": ("barrier", "region"),
    "volume_objective": ("barrier", "volume_objective"),
    "solver": ("solver", None),
    "collar": ("collar", None),
    "robust": ("robust", None),
    "guard_heading": ("guards", None),
    "heading_slab": ("guards", "slab"),
    "guard_region": ("guards", "region"),
    "precheck": ("precheck", None),
    "precheck_samples": ("precheck", "samples"),
    "precheck_seconds": ("precheck", "seconds"),
    "refine_rounds": ("refine", None),
    "refine_samples": ("refine", "samples"),
    "refine_weight": ("refine", "weight"),
    "refine_seconds": ("refine", "seconds"),
    "refine_max_counterexamples": ("refine", "max_counterexamples"),
    "alternation_rounds": ("alternation", None),
    "alternation_multiplier_degree": ("alternation", "multiplier_degree"),
    "invariance": ("sparse", None),
    "invariant_p_degree": ("sparse", "p_degree"),
    "invariant_q_degree": ("sparse", "q_degree"),
    "invariant_collar": ("sparse", "collar"),
    "check_samples": ("sampling", "check"),
    "volume_samples": ("sampling", "volume"),
    "true_loop_samples": ("sampling", "true_loop"),
    "safe_set_samples": ("sampling", "safe_set"),
    "obstruction_samples": ("sampling", "obstruction"),
    "seed": ("sampling", "seed"),
}
"""Flat key -> (field of :class:`VerifyOptions`, attribute of that part or None for the field itself).

The names of the campaign files' ``[verify]`` table, the CLI's settings and the
certificate's ``proof.options``."""

# Counts whose flat spelling 0 (or None) means "off": key -> attribute of the part.
_COUNT_SWITCHES = {"refine_rounds": "rounds", "alternation_rounds": "rounds"}
_ZERO_OFF = {"safe_set_samples", "obstruction_samples"}
# Switches spelled as words: the value meaning "off", and the value written for "on".
_SWITCH_OFF: dict[str, Any] = {"guard_heading": False, "precheck": False, "invariance": "none",
                               "refine_rounds": 0, "alternation_rounds": 0}
_SWITCH_ON: dict[str, Any] = {"invariance": "auto"}


def _apply(parts: dict[str, Any], key: str, value: Any, changes: Mapping[str, Any]) -> None:
    """Set flat ``key`` to ``value`` in ``parts`` (the fields of a :class:`VerifyOptions` being built)."""
    part, attr = FLAT_KEYS[key]
    if attr is None and part in _PARTS:
        parts[part] = _switch(key, value, parts[part])
        return
    if attr is None:
        parts[part] = value
        return
    if key in _ZERO_OFF and value == 0 and not isinstance(value, bool):
        value = None
    obj = parts[part]
    if obj is None:
        switch = next(k for k, (p, a) in FLAT_KEYS.items() if p == part and a is None)
        if switch in changes:
            return  # switched off in the same call: its sub-settings do not apply
        raise ValueError(f"{key} sets {part}, which is off here: set {switch}={_SWITCH_ON.get(switch, True)!r} too")
    parts[part] = dataclasses.replace(obj, **{attr: value})


def _switch(key: str, value: Any, current: Any) -> Any:
    """The part that switch ``key`` = ``value`` leaves: None (off), ``current`` or a new default."""
    cls = _PARTS[FLAT_KEYS[key][0]]
    if key in _COUNT_SWITCHES:
        if value is None or (value == 0 and not isinstance(value, bool)):
            return None
        _int(key, value, 1)
        return dataclasses.replace(current or cls(), **{_COUNT_SWITCHES[key]: value})
    on, off = _SWITCH_ON.get(key, True), _SWITCH_OFF[key]
    if value is None or value == off and type(value) is type(off):
        return None
    if value == on and type(value) is type(on):
        return current or cls()
    raise ValueError(f"{key} must be {on!r} or {off!r}, got {value!r}")


PRESETS = ("trusted", "paper")


def resolve(scenario: Scenario, opts: VerifyOptions) -> VerifyOptions:
    """The settings :func:`uavcert.pipeline.verify` runs ``scenario`` with (and records).

    ``opts`` as given, except where ``opts.sparse`` is set and the true field does not
    depend on x or y (:func:`uavcert.sensing.invariant_axes`): then the fit leaves those
    variables out (``fit.invariant_variables``) and the sparse settings replace the fit's
    degrees and the collar.

    Examples
    --------
    >>> from uavcert.scenario import load_scenario
    >>> o = VerifyOptions.trusted(invariant_p_degree=9, invariant_collar=0.5)
    >>> e = resolve(load_scenario("corridor"), o)
    >>> e.fit.invariant_variables, e.fit.p_degree, e.collar
    ((1,), 9, 0.5)
    >>> resolve(load_scenario("forest3"), o) is o
    True
    """
    sp = opts.sparse
    axes = invariant_axes(scenario) if sp is not None else ()
    if sp is None or not axes:
        return opts
    fit = dataclasses.replace(opts.fit, invariant_variables=axes,
                              p_degree=opts.fit.p_degree if sp.p_degree is None else sp.p_degree,
                              q_degree=opts.fit.q_degree if sp.q_degree is None else sp.q_degree)
    return dataclasses.replace(opts, fit=fit, collar=opts.collar if sp.collar is None else sp.collar)


def true_loop_options(opts: VerifyOptions) -> SimulateOptions:
    """True-loop simulation settings matching the certificate's reading of "leaves the domain".

    With heading guards only the x-y faces of the domain count as exits (the guards certify
    that psi stays inside), else every face does, as in the seed paper.
    """
    if opts.guards is not None:
        return dataclasses.replace(opts.simulate, exit_through_heading=False)
    return opts.simulate
