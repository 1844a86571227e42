"""The ``uavcert.campaign/1`` config file: environments, controllers, sensors, verify settings, tuning."""

from __future__ import annotations

import dataclasses
import itertools
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from uavcert.cells import METHODS, CellOptions
from uavcert.errors import ScenarioError
from uavcert.model import FitOptions
from uavcert.options import COUNT_LIMIT, FLAT_KEYS, SEED_LIMIT, VerifyOptions
from uavcert.scenario import (
    CONTROLLER_GAINS,
    ControllerParams,
    Scenario,
    Sensor,
    load_scenario,
    scenario_from_dict,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "CAMPAIGN_FORMAT", "CAMPAIGN_VERIFY_DEFAULTS", "CAMPAIGN_CELLS_DEFAULTS", "EnvironmentSpec", "ControllerSpec",
    "SensorSpec", "TuneSpec", "CampaignConfig", "campaign_from_dict", "load_campaign", "cell_options",
]


CAMPAIGN_FORMAT = "uavcert.campaign/1"

CAMPAIGN_VERIFY_DEFAULTS: dict[str, Any] = {
    "samples": 3000,
    "check_samples": 2000,
    "volume_samples": 20000,
    "true_loop_samples": 200,
    "safe_set_samples": 500,
}
"""Reduced-cost verification settings used by a campaign unless its ``[verify]`` table says otherwise."""

CAMPAIGN_CELLS_DEFAULTS: dict[str, Any] = {"method": "paper", "true_loop": 2000}
"""Region-certificate settings of a campaign with a ``[cells]`` table, unless the table says otherwise."""

_CELL_FIELDS = {f.name: f for f in dataclasses.fields(CellOptions)}
_VERIFY_WITH_CELLS = ("enabled", "safe_set_samples", "seed")

_FIT_FIELDS = {f.name: f for f in dataclasses.fields(FitOptions)}
_VERIFY_FIELDS = FLAT_KEYS


@dataclass(frozen=True, kw_only=True)
class EnvironmentSpec:
    """The distribution of random forests (:func:`uavcert.forests.random_forest`).

    Environment ``i`` uses seed ``seed + i``; its obstacle count is drawn uniformly from
    ``obstacles`` (inclusive), or, with ``density`` set, is ``round(d * area / 100)`` with
    ``d`` drawn uniformly from ``density`` [obstacles per 100 m^2] and ``area`` the
    domain's x-y area.

    Attributes
    ----------
    base
        Scenario (file or built-in name) whose aircraft, sensor, controller, domain and
        initial set the forests keep.
    count
        Number of environments.
    seed
        Seed of environment 0.
    obstacles
        Range of the obstacle count.
    density
        Range of obstacle densities (instead of ``obstacles``), or None.
    radius
        Range of obstacle circumradii [m].
    gap
        Clearance between obstacles and around the initial set [m].
    """

    base: str = "forest3"
    count: int = 20
    seed: int = 0
    obstacles: tuple[int, int] = (3, 6)
    density: tuple[float, float] | None = None
    radius: tuple[float, float] = (1.0, 2.5)
    gap: float = 1.0


@dataclass(frozen=True)
class ControllerSpec:
    """One controller of a campaign: a name and its parameters."""

    name: str
    params: ControllerParams


@dataclass(frozen=True)
class SensorSpec:
    """One sensor setting of a campaign; None keeps the base scenario's sensor."""

    name: str
    sensor: Sensor | None = None


@dataclass(frozen=True, kw_only=True)
class TuneSpec:
    """The ``[tune]`` table: which controller, which gains in which ranges, how much search.

    Attributes
    ----------
    controller
        Name of a ``[[controllers]]`` entry: its kind and gains are the starting point.
    bounds
        Search interval per gain.
    train, test
        Number of training and held-out environments (environments ``0 .. train - 1``
        and ``train .. train + test - 1`` of the distribution).
    maxiter, popsize
        Differential-evolution generations and population multiplier (at least 5
        candidates per generation).
    seed
        Seed of the search.
    tie_weight
        Weight of the mean empirical safe fraction of the free space added to the
        objective: it only breaks ties (while every candidate certifies nothing).
    """

    controller: str
    bounds: tuple[tuple[str, float, float], ...]
    train: int = 4
    test: int = 4
    maxiter: int = 2
    popsize: int = 2
    seed: int = 0
    tie_weight: float = 1e-3


@dataclass(frozen=True, kw_only=True)
class CampaignConfig:
    """A campaign: environments x controllers x sensors, and the per-task settings.

    Attributes
    ----------
    name
        Campaign name.
    environments
        The forest distribution.
    controllers
        At least one controller.
    sensors
        At least one sensor setting.
    fit, verify
        Keyword arguments of :class:`~uavcert.model.FitOptions` and
        :class:`~uavcert.options.VerifyOptions` (plain values, so tasks stay small).
    run_verify
        False: only the empirical safe set (no fit, no SOS programs).
    cells
        The ``[cells]`` table: keyword arguments of :class:`~uavcert.cells.CellOptions`
        (with ``method``), or None. Set, every task runs the region pipeline
        (:func:`uavcert.region.verify_region`, slab chains) instead of the global one.
    tune
        The ``[tune]`` table, if any.
    source
        File name used in messages.
    """

    name: str
    environments: EnvironmentSpec
    controllers: tuple[ControllerSpec, ...]
    sensors: tuple[SensorSpec, ...] = (SensorSpec("base"),)
    fit: dict[str, Any] = field(default_factory=dict)
    verify: dict[str, Any] = field(default_factory=dict)
    run_verify: bool = True
    cells: dict[str, Any] | None = None
    tune: TuneSpec | None = None
    source: str = "<campaign>"

    def verify_options(self) -> VerifyOptions:
        """The :class:`~uavcert.options.VerifyOptions` every task uses."""
        return _verify_options(self.fit, self.verify)


def _verify_options(fit: Mapping[str, Any], options: Mapping[str, Any]) -> VerifyOptions:
    """``[verify]``: ``method`` picks the preset (:meth:`uavcert.options.VerifyOptions.preset`), the rest change it.

    The keys are the flat names of :data:`uavcert.options.FLAT_KEYS` and the fit's fields.
    """
    rest = dict(options)
    method = rest.pop("method", "paper")
    return VerifyOptions.preset(method, fit_changes=dict(fit), **rest)


def cell_options(cells: Mapping[str, Any]) -> CellOptions:
    """``[cells]``: ``method`` picks the preset (:meth:`uavcert.cells.CellOptions.preset`), the rest change it."""
    rest = dict(cells)
    return CellOptions.preset(rest.pop("method", "paper"), **rest)


def _fail(source: str, where: str, reason: str) -> ScenarioError:
    return ScenarioError(source, where, reason)


def _check_keys(source: str, d: Mapping[str, Any], allowed: Sequence[str], where: str) -> None:
    for key in d:
        if key not in allowed:
            path = f"{where}.{key}" if where else key
            raise _fail(source, path, f"unknown key (allowed: {', '.join(allowed)})")


def _range(source: str, d: Mapping[str, Any], key: str, where: str, default: Any, integer: bool = False) -> Any:
    if key not in d:
        return default
    v = d[key]
    path = f"{where}.{key}"
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        v = [v, v]
    kinds = (int,) if integer else (int, float)
    if not (
        isinstance(v, list) and len(v) == 2 and all(isinstance(a, kinds) and not isinstance(a, bool) for a in v)
    ):
        what = "whole numbers" if integer else "numbers"
        raise _fail(source, path, f"must be [lo, hi] of {what} (or one value)")
    if not all(math.isfinite(a) for a in v) or v[0] > v[1] or v[0] < 0:
        raise _fail(source, path, f"must satisfy 0 <= lo <= hi, got {v}")
    return (int(v[0]), int(v[1])) if integer else (float(v[0]), float(v[1]))


LIMITS: dict[str, int] = {
    "environments": 100_000,  # environments.count
    "seed": SEED_LIMIT,
    "variants": 1_000,  # controllers from one entry's gain lists
    "tasks": 1_000_000,  # environments x controllers x sensors
    "samples": COUNT_LIMIT,  # any count of the [verify] table
}
"""Bounds on a campaign file's counts, checked at load time (real campaigns stay far below them)."""


def _nonneg_int(source: str, d: Mapping[str, Any], key: str, where: str, default: int, minimum: int = 0,
                maximum: int | None = None) -> int:
    if key not in d:
        return default
    v = d[key]
    path = f"{where}.{key}" if where else key
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise _fail(source, path, f"must be a whole number >= {minimum}, got {str(v)[:40]}")
    if maximum is not None and v > maximum:
        raise _fail(source, path, f"exceeds the limit {maximum} (got {str(v)[:40]})")
    return v


def _parse_environments(source: str, e: Mapping[str, Any]) -> EnvironmentSpec:
    w = "environments"
    _check_keys(source, e, ("base", "count", "seed", "obstacles", "density", "radius", "gap"), w)
    base = e.get("base", "forest3")
    if not isinstance(base, str):
        raise _fail(source, f"{w}.base", "must be a scenario file or built-in name")
    if "obstacles" in e and "density" in e:
        raise _fail(source, f"{w}.density", "give either obstacles or density, not both")
    radius = _range(source, e, "radius", w, (1.0, 2.5))
    if radius[0] <= 0:
        raise _fail(source, f"{w}.radius", "radii must be positive")
    gap = e.get("gap", 1.0)
    if isinstance(gap, bool) or not isinstance(gap, (int, float)) or not (math.isfinite(gap) and gap >= 0):
        raise _fail(source, f"{w}.gap", f"must be a number >= 0, got {gap!r}")
    return EnvironmentSpec(
        base=base,
        count=_nonneg_int(source, e, "count", w, 20, minimum=1, maximum=LIMITS["environments"]),
        seed=_nonneg_int(source, e, "seed", w, 0, maximum=LIMITS["seed"]),
        obstacles=_range(source, e, "obstacles", w, (3, 6), integer=True),
        density=_range(source, e, "density", w, None),
        radius=radius,
        gap=float(gap),
    )


def _expand_gains(source: str, entry: Mapping[str, Any], where: str) -> list[tuple[str, dict[str, Any]]]:
    """A controller entry with list-valued gains -> one entry per combination.

    An empty list would expand into no controller at all (the entry silently gone from
    the campaign): it is an error naming the key.
    """
    lists = {k: v for k, v in entry.items() if isinstance(v, list) and k not in ("name",)}
    for k, v in lists.items():
        if not v:
            raise _fail(source, f"{where}.{k}", "empty list of values (give one value or a non-empty list)")
    if math.prod(len(v) for v in lists.values()) > LIMITS["variants"]:
        raise _fail(source, where, f"its gain lists make more than {LIMITS['variants']} controllers")
    if not lists:
        return [("", dict(entry))]
    out = []
    for combo in itertools.product(*lists.values()):
        e = dict(entry)
        e.update(zip(lists, combo))
        suffix = "[" + ",".join(f"{k}={v:g}" if isinstance(v, (int, float)) else f"{k}={v}"
                                for k, v in zip(lists, combo)) + "]"
        out.append((suffix, e))
    return out


def _parse_controllers(source: str, raw: Any, base: Scenario) -> tuple[ControllerSpec, ...]:
    if not isinstance(raw, list) or not raw or not all(isinstance(c, dict) for c in raw):
        raise _fail(source, "controllers", "must be a non-empty array of tables ([[controllers]])")
    specs: list[ControllerSpec] = []
    for i, entry in enumerate(raw):
        where = f"controllers[{i}]"
        kind = entry.get("kind", "reactive")
        name = entry.get("name", kind)
        if not isinstance(name, str) or not name or "|" in name:
            raise _fail(source, f"{where}.name", "must be a non-empty string without '|'")
        for suffix, e in _expand_gains(source, entry, where):
            table = {k: v for k, v in e.items() if k != "name"}
            if table.get("kind", "reactive") == "reactive":
                # The reactive kind needs every gain: take the missing ones from the base scenario.
                base_ctrl = base.to_dict()["controller"]
                table = {**{k: base_ctrl[k] for k in ("c1", "c2", "c3")}, **table}
            d = base.to_dict()
            d["controller"] = table
            try:
                s = scenario_from_dict(d, source=source)
            except ScenarioError as exc:
                raise _fail(source, exc.field.replace("controller", where, 1), exc.reason) from None
            specs.append(ControllerSpec(name + suffix, s.controller))
    names = [c.name for c in specs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise _fail(source, "controllers", f"controller names must differ (repeated: {', '.join(dup)}); set name")
    return tuple(specs)


def _parse_sensors(source: str, raw: Any, base: Scenario) -> tuple[SensorSpec, ...]:
    if raw is None:
        return (SensorSpec("base"),)
    if not isinstance(raw, list) or not raw or not all(isinstance(c, dict) for c in raw):
        raise _fail(source, "sensors", "must be a non-empty array of tables ([[sensors]])")
    specs = []
    for i, entry in enumerate(raw):
        where = f"sensors[{i}]"
        table = {k: v for k, v in entry.items() if k != "name"}
        d = base.to_dict()
        d["sensor"] = {**d["sensor"], **table}
        try:
            s = scenario_from_dict(d, source=source)
        except ScenarioError as exc:
            raise _fail(source, exc.field.replace("sensor", where, 1), exc.reason) from None
        sen = s.sensor
        name = entry.get("name", f"rays{sen.rays}-fov{sen.fov_deg:g}-range{sen.max_range:g}")
        if not isinstance(name, str) or not name or "|" in name:
            raise _fail(source, f"{where}.name", "must be a non-empty string without '|'")
        specs.append(SensorSpec(name, sen))
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise _fail(source, "sensors", "sensor names must differ; set name")
    return tuple(specs)


def _parse_verify(source: str, v: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any], bool]:
    run = v.get("enabled", True)
    if not isinstance(run, bool):
        raise _fail(source, "verify.enabled", "must be true or false")
    fit: dict[str, Any] = {}
    opts: dict[str, Any] = {}
    merged = {**CAMPAIGN_VERIFY_DEFAULTS, **{k: val for k, val in v.items() if k != "enabled"}}
    allowed = sorted((set(_FIT_FIELDS) | set(_VERIFY_FIELDS)) - {"holdout"} | {"enabled", "method"})
    if "method" in merged:
        method = merged.pop("method")
        if method not in ("paper", "trusted"):
            raise _fail(source, "verify.method", f"must be 'paper' or 'trusted', got {method!r}")
        opts["method"] = method
    for key, val in merged.items():
        if key not in _FIT_FIELDS and key not in _VERIFY_FIELDS:
            raise _fail(source, f"verify.{key}", f"unknown key (allowed: {', '.join(allowed)})")
        if isinstance(val, int) and not isinstance(val, bool) and abs(val) > LIMITS["samples"]:
            raise _fail(source, f"verify.{key}", f"exceeds the limit {LIMITS['samples']} (got {str(val)[:40]})")
        f = _FIT_FIELDS.get(key)
        if isinstance(val, list) and f is not None and isinstance(f.default, tuple):
            val = tuple(val)
        if key in _FIT_FIELDS:
            fit[key] = val
        if key in _VERIFY_FIELDS:
            opts[key] = val
    try:
        _verify_options(fit, opts)
    except (TypeError, ValueError) as exc:
        raise _fail(source, "verify", str(exc)) from None
    return fit, opts, run


def _parse_cells(source: str, c: Mapping[str, Any], verify: Mapping[str, Any]) -> dict[str, Any]:
    """The ``[cells]`` table over :data:`CAMPAIGN_CELLS_DEFAULTS`, each value checked by building the options.

    ``verify``: the raw ``[verify]`` table; with ``[cells]`` only its safe-set keys apply.
    """
    for key in verify:
        if key not in _VERIFY_WITH_CELLS:
            raise _fail(source, f"verify.{key}", "does not apply with [cells] (there [verify] takes only "
                        f"{', '.join(_VERIFY_WITH_CELLS)}; the region settings go in [cells])")
    out = dict(CAMPAIGN_CELLS_DEFAULTS)
    for key, val in c.items():
        if key not in _CELL_FIELDS:
            raise _fail(source, f"cells.{key}", f"unknown key (allowed: {', '.join(sorted(_CELL_FIELDS))})")
        out[key] = tuple(val) if isinstance(val, list) else val
    if out["method"] not in METHODS:
        raise _fail(source, "cells.method", f"must be one of {', '.join(METHODS)}, got {out['method']!r}")
    for key, val in out.items():
        try:
            cell_options({"method": out["method"], key: val})
        except (TypeError, ValueError) as exc:
            raise _fail(source, f"cells.{key}", str(exc)) from None
    return out


def _parse_tune(source: str, t: Mapping[str, Any], controllers: Sequence[ControllerSpec]) -> TuneSpec:
    w = "tune"
    _check_keys(source, t, ("controller", "gains", "train", "test", "maxiter", "popsize", "seed", "tie_weight"), w)
    name = t.get("controller", controllers[0].name)
    by_name = {c.name: c for c in controllers}
    if name not in by_name:
        raise _fail(source, f"{w}.controller", f"no controller named {name!r} (known: {', '.join(by_name)})")
    kind = by_name[name].params.kind
    specs = {g.name: g for g in CONTROLLER_GAINS[kind]}
    gains = t.get("gains")
    if not isinstance(gains, dict) or not gains:
        raise _fail(source, f"{w}.gains", "must be a table of search intervals, e.g. {c1 = [0.25, 4.0]}")
    bounds = []
    for g in gains:
        if g not in specs:
            raise _fail(source, f"{w}.gains.{g}", f"not a gain of {kind!r} (its gains: {', '.join(specs)})")
        lo, hi = _range(source, gains, g, f"{w}.gains", None)
        if lo == hi or (specs[g].positive and lo <= 0):
            raise _fail(source, f"{w}.gains.{g}", f"needs lo < hi{' and lo > 0' if specs[g].positive else ''}")
        bounds.append((g, lo, hi))
    tie = t.get("tie_weight", 1e-3)
    if isinstance(tie, bool) or not isinstance(tie, (int, float)) or not (math.isfinite(tie) and tie >= 0):
        raise _fail(source, f"{w}.tie_weight", f"must be a number >= 0, got {tie!r}")
    return TuneSpec(
        controller=name,
        bounds=tuple(bounds),
        train=_nonneg_int(source, t, "train", w, 4, minimum=1),
        test=_nonneg_int(source, t, "test", w, 4),
        maxiter=_nonneg_int(source, t, "maxiter", w, 2),
        popsize=_nonneg_int(source, t, "popsize", w, 2, minimum=1),
        seed=_nonneg_int(source, t, "seed", w, 0),
        tie_weight=float(tie),
    )


def campaign_from_dict(d: Mapping[str, Any], source: str = "<campaign>") -> CampaignConfig:
    """Validate a campaign dictionary (the parsed TOML) and build a :class:`CampaignConfig`.

    Raises
    ------
    ScenarioError
        On the first problem, naming the file and the field (as for scenario files).

    Examples
    --------
    >>> c = campaign_from_dict({"format": "uavcert.campaign/1", "environments": {"count": 2},
    ...                         "controllers": [{"kind": "reactive"}, {"kind": "nearest", "k": [8, 16]}]})
    >>> [x.name for x in c.controllers], c.environments.count
    (['reactive', 'nearest[k=8]', 'nearest[k=16]'], 2)
    """
    if not isinstance(d, Mapping):
        raise _fail(source, "", "campaign must be a table")
    _check_keys(source, d, ("format", "name", "environments", "controllers", "sensors", "verify", "cells", "tune"), "")
    if d.get("format") != CAMPAIGN_FORMAT:
        raise _fail(source, "format", f'must be "{CAMPAIGN_FORMAT}", got {d.get("format")!r}')
    name = d.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        raise _fail(source, "name", "must be a non-empty string")
    for key in ("environments", "verify", "cells", "tune"):
        if key in d and not isinstance(d[key], dict):
            raise _fail(source, key, "must be a table")
    env = _parse_environments(source, d.get("environments", {}))
    try:
        base = load_scenario(env.base)
    except ScenarioError as exc:
        raise _fail(source, "environments.base", str(exc)) from None
    controllers = _parse_controllers(source, d.get("controllers"), base)
    sensors = _parse_sensors(source, d.get("sensors"), base)
    fit, opts, run = _parse_verify(source, d.get("verify", {}))
    cells = _parse_cells(source, d["cells"], d.get("verify", {})) if "cells" in d else None
    tune_spec = _parse_tune(source, d["tune"], controllers) if "tune" in d else None
    if cells is not None and tune_spec is not None:
        raise _fail(source, "cells", "uavcert tune searches gains on the global certified fraction; drop [cells] "
                    "or [tune]")
    if env.count * len(controllers) * len(sensors) > LIMITS["tasks"]:
        raise _fail(source, "environments.count", f"{env.count} environments x {len(controllers)} controllers x "
                    f"{len(sensors)} sensors make more than {LIMITS['tasks']} tasks")
    return CampaignConfig(
        name=name, environments=env, controllers=controllers, sensors=sensors,
        fit=fit, verify=opts, run_verify=run, cells=cells, tune=tune_spec, source=source,
    )


def load_campaign(path: str | Path) -> CampaignConfig:
    """Read and validate a ``uavcert.campaign/1`` TOML file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), "", f"cannot read campaign file ({exc.__class__.__name__})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(p.name, "", f"not valid TOML ({exc})") from None
    return campaign_from_dict(data, source=p.name)
