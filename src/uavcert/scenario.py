"""Scenarios: frozen dataclasses, TOML loading and validation, built-ins.

The file format is ``uavcert.scenario/1``, a TOML file (uavcert's additions to the shared
format are listed in docs/format-additions.md). Every problem in a file raises
:class:`~uavcert.errors.ScenarioError` naming the file, the field and the fault. Unknown
keys are rejected so that a misspelt gain cannot be silently ignored.
"""

from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uavcert.errors import ScenarioError
from uavcert.gains import CONTROLLER_GAINS, CONTROLLER_KINDS, ControllerParams
from uavcert.geometry import (
    ConvexPolygon,
    box_problem,
    polygon_intersects_box,
    polygon_problem,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "FORMAT",
    "LIMITS",
    "output_folder_name",
    "Aircraft",
    "Sensor",
    "Box",
    "Obstacle",
    "Scenario",
    "load_scenario",
    "scenario_from_dict",
    "builtin_names",
    "dump_scenario_toml",
    "write_scenario",
]

FORMAT = "uavcert.scenario/1"

LIMITS: dict[str, float] = {
    "coordinate": 1e6,  # |x|, |y| of vertices and of the domain and initial boxes [m]
    "heading": 1e3,  # |psi| of the boxes, |goal_heading| [rad]
    "min_width": 1e-6,  # hi - lo of every domain interval [m or rad]
    "speed": 1e4,  # aircraft.speed [m/s]
    "rays": 10_000,  # sensor.rays
    "max_range": 1e6,  # sensor.max_range [m]
    "gain": 1e6,  # |gain| of every controller gain and u_max
    "position_uncertainty": 1e6,  # obstacles[i].position_uncertainty [m]
    "obstacles": 1_000,  # number of obstacles
    "vertices": 1_000,  # vertices of one polygon
    "total_vertices": 100_000,  # vertices of all obstacles together
    "name": 200,  # characters of the scenario's name
    "file_bytes": 16 * 2**20,  # size of a scenario file
}
"""Bounds that every scenario must keep (docs/format-additions.md, "Limits"); chosen so that
real scenarios never meet them and the work and memory of a run stay bounded."""


@dataclass(frozen=True, kw_only=True)
class Aircraft:
    """Dubins-style aircraft. ``speed`` is the constant forward speed v [m/s]."""

    speed: float = 10.0


@dataclass(frozen=True, kw_only=True)
class Sensor:
    """Range sensor: ``rays`` readings spread evenly over ``fov_deg`` [deg], up to ``max_range`` [m]."""

    rays: int = 101
    fov_deg: float = 100.0
    max_range: float = 25.0

    @property
    def ray_angles(self) -> NDArray[np.float64]:
        """Angles theta_k [rad] of the rays from the heading, positive to the left.

        Examples
        --------
        >>> Sensor(rays=3, fov_deg=90.0).ray_angles.round(4).tolist()
        [-0.7854, 0.0, 0.7854]
        """
        fov = math.radians(self.fov_deg)
        if self.rays == 1:
            return np.zeros(1)
        return -fov / 2 + np.arange(self.rays) * fov / (self.rays - 1)


@dataclass(frozen=True, kw_only=True)
class Box:
    """Axis-aligned box in state space: intervals ``x`` [m], ``y`` [m], ``psi`` [rad]."""

    x: tuple[float, float]
    y: tuple[float, float]
    psi: tuple[float, float]

    @property
    def lower(self) -> NDArray[np.float64]:
        """Lower corner ``(3,)``."""
        return np.array([self.x[0], self.y[0], self.psi[0]])

    @property
    def upper(self) -> NDArray[np.float64]:
        """Upper corner ``(3,)``."""
        return np.array([self.x[1], self.y[1], self.psi[1]])

    @property
    def center(self) -> NDArray[np.float64]:
        """Centre ``(3,)``."""
        return (self.lower + self.upper) / 2

    @property
    def half_width(self) -> NDArray[np.float64]:
        """Half widths ``(3,)``."""
        return (self.upper - self.lower) / 2

    @property
    def volume(self) -> float:
        """Volume [m^2 rad]."""
        return float(np.prod(self.upper - self.lower))

    def contains(self, states: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Whether each of ``(n, 3)`` states lies in the closed box."""
        s = np.asarray(states, dtype=float)
        return np.all((s >= self.lower) & (s <= self.upper), axis=-1)

    def sample(self, rng: np.random.Generator, n: int) -> NDArray[np.float64]:
        """``(n, 3)`` states drawn uniformly from the box."""
        return rng.uniform(self.lower, self.upper, size=(n, 3))


@dataclass(frozen=True, kw_only=True)
class Obstacle:
    """A convex polygonal obstacle; ``vertices`` counter-clockwise [m].

    ``position_uncertainty`` r [m]: the obstacle may sit anywhere in its nominal place
    translated by ``(dx, dy)`` with ``|dx|, |dy| <= r``; certificates must hold for all of
    these (the seed paper's section VI-C).
    """

    vertices: tuple[tuple[float, float], ...]
    position_uncertainty: float = 0.0

    def translated(self, dx: float, dy: float) -> Obstacle:
        """The obstacle moved by ``(dx, dy)`` metres (same uncertainty)."""
        return Obstacle(vertices=tuple((x + dx, y + dy) for x, y in self.vertices),
                        position_uncertainty=self.position_uncertainty)

    @property
    def polygon(self) -> ConvexPolygon:
        """The obstacle in half-plane form."""
        return ConvexPolygon.from_vertices(self.vertices)


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """Everything that defines one verification problem: one ``uavcert.scenario/1`` file."""

    name: str
    aircraft: Aircraft
    sensor: Sensor
    controller: ControllerParams
    domain: Box
    initial_set: Box
    obstacles: tuple[Obstacle, ...]
    source: str = field(default="<scenario>", compare=False)
    polygons: tuple[ConvexPolygon, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # The half-plane form of every obstacle, computed once (the hot paths need it).
        object.__setattr__(self, "polygons", tuple(o.polygon for o in self.obstacles))

    def to_dict(self) -> dict[str, Any]:
        """The scenario as a dictionary with the keys of the TOML file."""
        ctrl: dict[str, Any] = {
            "kind": self.controller.kind,
            **self.controller.gain_values,
            "goal_heading": self.controller.goal_heading,
        }
        if self.controller.u_max is not None:
            ctrl["u_max"] = self.controller.u_max
        return {
            "format": FORMAT,
            "name": self.name,
            "aircraft": {"speed": self.aircraft.speed},
            "sensor": {
                "rays": self.sensor.rays,
                "fov_deg": self.sensor.fov_deg,
                "max_range": self.sensor.max_range,
            },
            "controller": ctrl,
            "domain": {k: list(getattr(self.domain, k)) for k in ("x", "y", "psi")},
            "initial_set": {k: list(getattr(self.initial_set, k)) for k in ("x", "y", "psi")},
            "obstacles": [
                {"vertices": [list(v) for v in o.vertices]}
                | ({"position_uncertainty": o.position_uncertainty} if o.position_uncertainty else {})
                for o in self.obstacles
            ],
        }

    def replace(self, **changes: Any) -> Scenario:
        """A copy with some top-level fields changed, validated again."""
        d = self.to_dict()
        for key, value in changes.items():
            d[key] = value
        return scenario_from_dict(d, source=self.source)


# ----------------------------------------------------------------------------- parsing


class _Reader:
    """Typed access to a nested dict that raises ScenarioError with the field path."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, where: str, reason: str) -> ScenarioError:
        return ScenarioError(self.source, where, reason)

    def table(self, d: dict[str, Any], key: str, where: str, required: bool = True) -> dict[str, Any]:
        if key not in d:
            if required:
                raise self.fail(_join(where, key), "missing table")
            return {}
        value = d[key]
        if not isinstance(value, dict):
            raise self.fail(_join(where, key), f"must be a table, got {_kind(value)}")
        return value

    def number(
        self,
        d: dict[str, Any],
        key: str,
        where: str,
        default: float | None = None,
        required: bool = False,
        limit: float | None = None,
    ) -> float:
        """The number ``d[key]``, finite and (with ``limit``) with ``|value| <= limit``."""
        path = _join(where, key)
        if key not in d:
            if required or default is None:
                raise self.fail(path, "missing number")
            return default
        value = d[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(path, f"must be a number, got {_kind(value)}")
        try:
            f = float(value)
        except OverflowError:  # an integer beyond the float range
            raise self.fail(path, f"exceeds the limit {_show(limit)} (got {_show(value)})") from None
        if not math.isfinite(f):
            raise self.fail(path, f"must be a finite number, got {value}")
        if limit is not None and abs(f) > limit:
            raise self.fail(path, f"exceeds the limit {_show(limit)} (got {_show(value)})")
        return f

    def integer(self, d: dict[str, Any], key: str, where: str, default: int, limit: int) -> int:
        """The whole number ``d[key]`` (an integral float counts), at most ``limit``."""
        path = _join(where, key)
        if key not in d:
            return default
        value = d[key]
        if isinstance(value, bool) or not isinstance(value, int):
            if not (isinstance(value, float) and value.is_integer()):
                raise self.fail(path, f"must be an integer, got {_kind(value)}")
        if value > limit:
            raise self.fail(path, f"exceeds the limit {_show(limit)} (got {_show(value)})")
        return int(value)

    def interval(self, d: dict[str, Any], key: str, where: str, limit: float, min_width: float = 0.0
                 ) -> tuple[float, float]:
        path = _join(where, key)
        if key not in d:
            raise self.fail(path, "missing interval [lo, hi]")
        value = d[key]
        problem = box_problem(value, limit=limit, min_width=min_width)
        if problem is not None:
            raise self.fail(path, problem)
        return (float(value[0]), float(value[1]))

    def no_unknown(self, d: dict[str, Any], allowed: tuple[str, ...], where: str) -> None:
        for key in d:
            if key not in allowed:
                raise self.fail(_join(where, key), f"unknown key (allowed: {', '.join(allowed)})")


def _join(where: str, key: object) -> str:
    """``where.key``, the key made printable and short (keys come from the file)."""
    key = str(key) if isinstance(key, str) and key.isprintable() else repr(key)
    key = key if len(key) <= 40 else key[:40] + "..."
    return f"{where}.{key}" if where else key


def _brief(value: object) -> str:
    """``repr(value)``, cut to a length that fits one line of an error message."""
    text = repr(value) if not isinstance(value, int) or abs(value) < 10**16 else _show(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _show(value: float | int | None) -> str:
    """A number for a one-line message: short, even for an integer of a thousand digits."""
    if value is None:
        return "none"
    if isinstance(value, int) and abs(value) >= 10**16:
        return f"an integer of {len(str(abs(value)))} digits"
    return f"{value:g}" if isinstance(value, float) or abs(value) >= 10**7 else str(value)


def _kind(value: object) -> str:
    names = {bool: "a boolean", str: "a string", list: "a list", dict: "a table", int: "an integer"}
    return names.get(type(value), f"{type(value).__name__}")


def scenario_from_dict(d: dict[str, Any], source: str = "<scenario>") -> Scenario:
    """Validate a scenario dictionary (the parsed TOML) and build a :class:`Scenario`.

    Parameters
    ----------
    d
        The parsed file: ``format``, ``name`` and the tables ``aircraft``, ``sensor``,
        ``controller``, ``domain``, ``initial_set`` and ``obstacles``.
    source
        Name used in error messages (usually the file name).

    Raises
    ------
    ScenarioError
        On the first problem found, naming the field.
    """
    r = _Reader(source)
    if not isinstance(d, dict):
        raise r.fail("", "scenario must be a table")
    r.no_unknown(
        d,
        ("format", "name", "aircraft", "sensor", "controller", "domain", "initial_set", "obstacles"),
        "",
    )
    fmt = d.get("format")
    if fmt is None:
        raise r.fail("format", f'missing (expected "{FORMAT}")')
    if fmt != FORMAT:
        raise r.fail("format", f'unknown format {_brief(fmt)} (expected "{FORMAT}")')
    name = d.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        raise r.fail("name", f"must be a non-empty string, got {_kind(name)}")
    if len(name) > LIMITS["name"]:
        raise r.fail("name", f"is {len(name)} characters long (the limit is {LIMITS['name']:.0f})")
    aircraft = _parse_aircraft(r, r.table(d, "aircraft", "", required=True))
    sensor = _parse_sensor(r, r.table(d, "sensor", "", required=True))
    controller = _parse_controller(r, r.table(d, "controller", "", required=True))
    domain, initial = _parse_boxes(r, d)
    obstacles = _parse_obstacles(r, d.get("obstacles", []), initial)
    return Scenario(name=name, aircraft=aircraft, sensor=sensor, controller=controller, domain=domain,
                    initial_set=initial, obstacles=obstacles, source=source)


def _parse_aircraft(r: _Reader, a: dict[str, Any]) -> Aircraft:
    """The ``[aircraft]`` table: a positive ``speed``."""
    r.no_unknown(a, ("speed",), "aircraft")
    speed = r.number(a, "speed", "aircraft", required=True, limit=LIMITS["speed"])
    if speed <= 0:
        raise r.fail("aircraft.speed", f"must be positive, got {speed}")
    return Aircraft(speed=speed)


def _parse_sensor(r: _Reader, s: dict[str, Any]) -> Sensor:
    """The ``[sensor]`` table: ``rays >= 1``, ``0 < fov_deg < 360``, a positive ``max_range``."""
    r.no_unknown(s, ("rays", "fov_deg", "max_range"), "sensor")
    rays = r.integer(s, "rays", "sensor", 101, limit=int(LIMITS["rays"]))
    if rays < 1:
        raise r.fail("sensor.rays", f"must be >= 1, got {_show(rays)}")
    fov = r.number(s, "fov_deg", "sensor", 100.0)
    if not 0 < fov < 360:
        raise r.fail("sensor.fov_deg", f"must be in (0, 360), got {fov}")
    max_range = r.number(s, "max_range", "sensor", 25.0, limit=LIMITS["max_range"])
    if max_range <= 0:
        raise r.fail("sensor.max_range", f"must be positive, got {max_range}")
    return Sensor(rays=rays, fov_deg=fov, max_range=max_range)


def _parse_boxes(r: _Reader, d: dict[str, Any]) -> tuple[Box, Box]:
    """The ``[domain]`` and ``[initial_set]`` boxes, the initial set inside the domain."""
    boxes = {}
    for key in ("domain", "initial_set"):
        t = r.table(d, key, "", required=True)
        r.no_unknown(t, ("x", "y", "psi"), key)
        xy, psi = LIMITS["coordinate"], LIMITS["heading"]
        # The domain box normalises every polynomial (z = (s - center) / half_width), so its
        # widths are bounded below; the initial set may be as thin as a single heading.
        w = LIMITS["min_width"] if key == "domain" else 0.0
        boxes[key] = Box(x=r.interval(t, "x", key, xy, w), y=r.interval(t, "y", key, xy, w),
                         psi=r.interval(t, "psi", key, psi, w))
    domain, initial = boxes["domain"], boxes["initial_set"]
    for k in ("x", "y", "psi"):
        lo, hi = getattr(initial, k)
        dlo, dhi = getattr(domain, k)
        if lo < dlo or hi > dhi:
            raise r.fail(f"initial_set.{k}", f"[{lo}, {hi}] is not inside the domain's [{dlo}, {dhi}]")
    return domain, initial


def _parse_obstacles(r: _Reader, raw_obs: object, initial: Box) -> tuple[Obstacle, ...]:
    """The ``[[obstacles]]`` array: convex ``vertices`` and ``position_uncertainty >= 0`` each.

    No obstacle may touch the initial set grown by its position uncertainty.
    """
    if not isinstance(raw_obs, list):
        raise r.fail("obstacles", f"must be an array of tables, got {_kind(raw_obs)}")
    if len(raw_obs) > LIMITS["obstacles"]:
        raise r.fail("obstacles", f"too many obstacles: {len(raw_obs)} (the limit is {LIMITS['obstacles']:.0f})")
    obstacles = []
    total = 0
    for i, o in enumerate(raw_obs):
        where = f"obstacles[{i}]"
        if not isinstance(o, dict):
            raise r.fail(where, f"must be a table, got {_kind(o)}")
        r.no_unknown(o, ("vertices", "position_uncertainty"), where)
        if "vertices" not in o:
            raise r.fail(f"{where}.vertices", "missing list of [x, y] vertices")
        verts = o["vertices"]
        if isinstance(verts, list) and len(verts) > LIMITS["vertices"]:
            raise r.fail(f"{where}.vertices",
                         f"too many vertices: {len(verts)} (the limit is {LIMITS['vertices']:.0f} per polygon)")
        total += len(verts) if isinstance(verts, list) else 0
        if total > LIMITS["total_vertices"]:
            raise r.fail(f"{where}.vertices",
                         f"too many vertices in all ({total}; the limit is {LIMITS['total_vertices']:.0f})")
        if not isinstance(verts, list) or not all(
            isinstance(v, list)
            and len(v) == 2
            and all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in v)
            for v in verts
        ):
            raise r.fail(f"{where}.vertices", "must be a list of [x, y] pairs of numbers")
        problem = polygon_problem(verts, coordinate_limit=LIMITS["coordinate"], max_vertices=int(LIMITS["vertices"]))
        if problem is not None:
            raise r.fail(f"{where}.vertices", problem)
        unc = r.number(o, "position_uncertainty", where, 0.0, limit=LIMITS["position_uncertainty"])
        if unc < 0:
            raise r.fail(f"{where}.position_uncertainty", f"must be >= 0 metres, got {unc}")
        obstacle = Obstacle(vertices=tuple((float(v[0]), float(v[1])) for v in verts), position_uncertainty=unc)
        reach_x = (initial.x[0] - unc, initial.x[1] + unc)
        reach_y = (initial.y[0] - unc, initial.y[1] + unc)
        if polygon_intersects_box(obstacle.polygon, reach_x, reach_y):
            what = "obstacle touches the initial set" + (" (within its position uncertainty)" if unc else "")
            raise r.fail(f"{where}.vertices", what)
        obstacles.append(obstacle)
    return tuple(obstacles)


def _parse_controller(r: _Reader, c: dict[str, Any]) -> ControllerParams:
    """The ``[controller]`` table: the kind first, then exactly that kind's gains."""
    kind = c.get("kind", "reactive")
    if not isinstance(kind, str):
        raise r.fail("controller.kind", f"must be a string (one of {', '.join(CONTROLLER_KINDS)}), got {_kind(kind)}")
    if kind not in CONTROLLER_GAINS:
        raise r.fail("controller.kind", f"unknown controller {_brief(kind)} (known: {', '.join(CONTROLLER_KINDS)})")
    specs = CONTROLLER_GAINS[kind]
    allowed = ("kind", *(g.name for g in specs), "goal_heading", "u_max")
    for key in c:
        if key not in allowed:
            reason = f"unknown key for controller kind {kind!r} (allowed: {', '.join(allowed)})"
            raise r.fail(_join("controller", key), reason)
    gains: dict[str, float] = {}
    for g in specs:
        val = r.number(c, g.name, "controller", default=None if g.required else g.default, required=g.required,
                       limit=LIMITS["gain"])
        if g.positive and val <= 0:
            raise r.fail(f"controller.{g.name}", f"must be positive, got {val}")
        if not g.positive and val < 0:
            raise r.fail(f"controller.{g.name}", f"must be >= 0, got {val}")
        gains[g.name] = val
    goal = r.number(c, "goal_heading", "controller", 0.0, limit=LIMITS["heading"])
    u_max: float | None = None
    if "u_max" in c:
        u_max = r.number(c, "u_max", "controller", required=True, limit=LIMITS["gain"])
        if u_max <= 0:
            raise r.fail("controller.u_max", f"must be positive, got {u_max}")
    return ControllerParams.from_gains(kind, gains, goal_heading=goal, u_max=u_max)


def builtin_names() -> list[str]:
    """Names of the scenarios shipped with uavcert (``forest3``, ``corridor``, ...)."""
    files = resources.files("uavcert").joinpath("scenarios")
    return sorted(p.name[: -len(".toml")] for p in files.iterdir() if p.name.endswith(".toml"))


def load_scenario(path_or_name: str | Path) -> Scenario:
    """Load a scenario from a TOML file, or a built-in one by name.

    Parameters
    ----------
    path_or_name
        A path to a ``.toml`` file, or a built-in name such as ``"forest3"``.

    Examples
    --------
    >>> s = load_scenario("forest3")
    >>> s.sensor.rays, len(s.obstacles)
    (101, 3)
    """
    text_source = str(path_or_name)
    p = Path(path_or_name)
    # An existing file wins; a folder never counts as a scenario; a built-in name otherwise.
    if not p.is_file() and text_source in builtin_names():
        res = resources.files("uavcert").joinpath("scenarios", f"{text_source}.toml")
        text = res.read_text(encoding="utf-8")
        text_source = f"{text_source}.toml"
    else:
        text = _read_file(p, text_source)
        text_source = p.name
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(text_source, "", f"not valid TOML ({exc})") from None
    except RecursionError:
        raise ScenarioError(text_source, "", "not valid TOML (nested too deeply)") from None
    return scenario_from_dict(data, source=text_source)


def _read_file(p: Path, shown: str) -> str:
    """The text of the scenario file ``p``: a regular file of at most ``LIMITS["file_bytes"]``."""
    if not p.exists():
        names = ", ".join(builtin_names())
        raise ScenarioError(shown, "", f"no such file or built-in scenario (built-ins: {names})")
    if p.is_dir():
        raise ScenarioError(shown, "", "is a directory, not a scenario file")
    if not p.is_file():
        raise ScenarioError(shown, "", "is not a regular file")
    limit = int(LIMITS["file_bytes"])
    try:
        with p.open("rb") as f:
            data = f.read(limit + 1)
    except OSError as exc:
        raise ScenarioError(shown, "", f"cannot read file ({exc.__class__.__name__})") from None
    if len(data) > limit:
        raise ScenarioError(shown, "", f"file is larger than the limit of {limit // 2**20} MiB")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise ScenarioError(shown, "", "cannot read file (not UTF-8 text)") from None


_FOLDER_CHARS = re.compile(r"[^A-Za-z0-9._-]")


def output_folder_name(scenario: Scenario) -> str:
    """The scenario's name made safe as one folder name (``uavcert verify``'s default ``out/<name>``).

    Only ``A-Z a-z 0-9 . _ -`` are kept and leading dots are dropped, so the result never
    leaves its parent folder (no ``/``, no ``..``, not absolute, not hidden).

    Raises
    ------
    ScenarioError
        Nothing is left of the name.

    Examples
    --------
    >>> output_folder_name(load_scenario("corridor"))
    'corridor'
    >>> output_folder_name(load_scenario("forest3").replace(name="../../etc/x y"))
    'etcxy'
    """
    safe = _FOLDER_CHARS.sub("", scenario.name).lstrip(".")
    if not safe:
        raise ScenarioError(scenario.source, "name",
                            f"{scenario.name!r} has no characters usable in a folder name (A-Z a-z 0-9 . _ -); "
                            "give --out")
    return safe


def _toml_value(v: Any) -> str:
    if isinstance(v, str):
        text = v.replace("\\", "\\\\").replace('"', '\\"')
        # TOML basic strings may not hold raw control characters (newline, ...): escape them.
        text = "".join(f"\\u{ord(c):04x}" if ord(c) < 0x20 or ord(c) == 0x7F else c for c in text)
        return '"' + text + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(a) for a in v) + "]"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def dump_scenario_toml(scenario: Scenario) -> str:
    """The scenario as ``uavcert.scenario/1`` TOML text (loads back to an equal scenario)."""
    d = scenario.to_dict()
    lines = [f"format = {_toml_value(d['format'])}", f"name = {_toml_value(d['name'])}", ""]
    for table in ("aircraft", "sensor", "controller", "domain", "initial_set"):
        lines.append(f"[{table}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in d[table].items()]
        lines.append("")
    for o in d["obstacles"]:
        lines += ["[[obstacles]]", f"vertices = {_toml_value(o['vertices'])}"]
        if "position_uncertainty" in o:
            lines.append(f"position_uncertainty = {_toml_value(o['position_uncertainty'])}")
        lines.append("")
    return "\n".join(lines)


def write_scenario(scenario: Scenario, path: str | Path) -> Path:
    """Write the scenario as a TOML file (parent folders are created)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(dump_scenario_toml(scenario), encoding="utf-8")
    return out

