"""Controller kinds and their gains: :class:`GainSpec` per gain, :class:`ControllerParams` per controller.

The laws themselves are in :mod:`uavcert.controller`; the ``[controller]`` table of a
scenario file is read by :mod:`uavcert.scenario` into a :class:`ControllerParams`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

__all__ = ["CONTROLLER_GAINS", "CONTROLLER_KINDS", "ControllerParams", "GainSpec"]


@dataclass(frozen=True)
class GainSpec:
    """One named gain of a controller kind: its default, sign rule and unit.

    Attributes
    ----------
    name
        Key in the ``[controller]`` table.
    default
        Value used when the key is absent (ignored when ``required``).
    positive
        True: must be > 0; False: must be >= 0.
    required
        True: the key must be present in a scenario file.
    unit, doc
        For the documentation and error messages.
    """

    name: str
    default: float
    positive: bool = False
    required: bool = False
    unit: str = ""
    doc: str = ""


_GOAL_GAIN = GainSpec("c2", 1.0, unit="rad/s", doc="goal gain: u_goal = -c2 sin(psi - goal_heading)")

CONTROLLER_GAINS: dict[str, tuple[GainSpec, ...]] = {
    "reactive": (
        GainSpec("c1", 1.0, required=True, unit="rad/s", doc="obstacle gain"),
        dataclasses.replace(_GOAL_GAIN, required=True),
        GainSpec("c3", 12.0, positive=True, required=True, unit="m", doc="range scale of g(r)"),
    ),
    "nearest": (
        _GOAL_GAIN,
        GainSpec("k", 16.0, unit="rad/s", doc="repulsion gain"),
        GainSpec("d0", 12.0, positive=True, unit="m", doc="influence distance of the nearest obstacle"),
    ),
    "optical_flow": (
        _GOAL_GAIN,
        GainSpec("k", 8.0, unit="1", doc="gain on the left-right flow difference [rad/s per rad/s]"),
        GainSpec("d_min", 1.0, positive=True, unit="m", doc="ranges below d_min count as d_min (bounds the flow)"),
    ),
}
"""The gains of every controller kind, in file order (the laws are in :mod:`uavcert.controller`)."""

CONTROLLER_KINDS: tuple[str, ...] = tuple(CONTROLLER_GAINS)

# Gains that are dataclass fields of ControllerParams (the reactive controller's, kept for
# compatibility); every other kind's gains live in ``ControllerParams.gains``.
_FIELD_GAINS = ("c1", "c2", "c3")


@dataclass(frozen=True, kw_only=True)
class ControllerParams:
    """A controller: its kind, its named gains, the goal heading and an optional saturation.

    The laws are in :mod:`uavcert.controller` (``reactive``: the seed paper's Listing 1);
    the gains of each kind are listed in :data:`CONTROLLER_GAINS`. The reactive
    controller's gains are the fields ``c1, c2, c3``; the goal gain ``c2`` is shared by
    every kind; the other kinds' gains are in ``gains`` (use :meth:`from_gains` or
    :attr:`gain_values` rather than this field directly).

    Attributes
    ----------
    kind
        ``"reactive"``, ``"nearest"`` or ``"optical_flow"``.
    c1
        Obstacle gain of ``reactive`` [rad/s per unit of ``g``].
    c2
        Goal gain [rad/s] (every kind).
    c3
        Range scale of ``g(r) = (1 - r/c3)^2 / (1 + (r/c3)^3)`` of ``reactive`` [m].
    goal_heading
        psi of the goal direction [rad].
    u_max
        Optional yaw-rate saturation [rad/s]; None for none.
    gains
        ``(name, value)`` pairs of the kind's other gains (filled with the defaults of
        :data:`CONTROLLER_GAINS`, in its order).

    Examples
    --------
    >>> p = ControllerParams.from_gains("nearest", {"k": 2.0})
    >>> p.gain_values
    {'c2': 1.0, 'k': 2.0, 'd0': 12.0}
    >>> ControllerParams(c1=0.5).gain_values
    {'c1': 0.5, 'c2': 1.0, 'c3': 12.0}
    """

    kind: str = "reactive"
    c1: float = 1.0
    c2: float = 1.0
    c3: float = 12.0
    goal_heading: float = 0.0
    u_max: float | None = None
    gains: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in CONTROLLER_GAINS:
            raise ValueError(f"unknown controller kind {self.kind!r} (known: {', '.join(CONTROLLER_KINDS)})")
        given = dict(self.gains)
        extra = [g for g in CONTROLLER_GAINS[self.kind] if g.name not in _FIELD_GAINS]
        unknown = set(given) - {g.name for g in extra}
        if unknown or len(given) != len(self.gains):
            allowed = ", ".join(g.name for g in CONTROLLER_GAINS[self.kind])
            raise ValueError(f"gains {sorted(unknown)} are not gains of {self.kind!r} (its gains: {allowed})")
        filled = tuple((g.name, float(given.get(g.name, g.default))) for g in extra)
        object.__setattr__(self, "gains", filled)

    @classmethod
    def from_gains(
        cls,
        kind: str,
        gains: Mapping[str, float] | None = None,
        *,
        goal_heading: float = 0.0,
        u_max: float | None = None,
    ) -> ControllerParams:
        """A controller of ``kind`` with the named ``gains`` (missing ones take their defaults)."""
        if kind not in CONTROLLER_GAINS:
            raise ValueError(f"unknown controller kind {kind!r} (known: {', '.join(CONTROLLER_KINDS)})")
        g = dict(gains or {})
        names = {s.name for s in CONTROLLER_GAINS[kind]}
        unknown = set(g) - names
        if unknown:
            raise ValueError(f"gains {sorted(unknown)} are not gains of {kind!r} (its gains: {', '.join(names)})")
        fields = {k: float(g.pop(k)) for k in _FIELD_GAINS if k in g}
        if kind != "reactive":
            # Fields that are not gains of this kind keep the class defaults.
            fields.pop("c1", None)
            fields.pop("c3", None)
        return cls(kind=kind, goal_heading=goal_heading, u_max=u_max, gains=tuple(g.items()), **fields)

    @property
    def gain_values(self) -> dict[str, float]:
        """The kind's gains by name, in the order of :data:`CONTROLLER_GAINS`."""
        extra = dict(self.gains)
        return {
            g.name: float(getattr(self, g.name)) if g.name in _FIELD_GAINS else extra[g.name]
            for g in CONTROLLER_GAINS[self.kind]
        }

    def gain(self, name: str) -> float:
        """The gain ``name`` of this controller's kind (KeyError if it has none of that name)."""
        values = self.gain_values
        if name not in values:
            raise KeyError(f"{self.kind!r} has no gain {name!r} (its gains: {', '.join(values)})")
        return values[name]
