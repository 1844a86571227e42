"""Obstructions: facts, found before any SOS program, that rule a certificate out.

Two tests on trajectories from the initial set X0:

* :func:`model_collisions`: the fitted model's own (nominal) trajectories, integrated with
  RK4. If one of them reaches an obstacle (grown by the collar), no barrier certificate of
  that model exists at all: along that trajectory ``B <= 0`` would have to hold from X0 to
  the obstacle, where ``B >= unsafe_margin``. This holds for every form of the derivative
  condition (``dB/dt <= 0``, ``<= L B``, on the box or outside the obstacles) and for the
  trusted method, whose band contains the nominal model. The SOS search can be skipped.
* :func:`split_sides`: on which side the *true* loop passes each obstacle. Take the line
  through the obstacle's vertex centroid across the goal direction. If every trajectory
  from X0 crosses it and the crossings fall on both sides of the centroid, then for any
  closed loop that is continuous in its initial state (every fitted model is) the crossing
  point moves continuously over the connected X0, so some start crosses at the centroid,
  inside the obstacle: it collides. A model that follows the true loop on X0 therefore has
  a colliding trajectory from X0 and no certificate. The true loop escapes this only through
  its discontinuities (rays that start or stop hitting an edge, the tie in front of an
  obstacle), on a set of starts too thin for sampling to find. This is a diagnosis from
  samples, not a proof. The same runs give each obstacle's smallest true-loop clearance
  from X0: where it is below the collar, no certificate promising that clearance can hold.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from uavcert.geometry import distance_to_polygon, points_in_polygon
from uavcert.model import RationalModel
from uavcert.scenario import Scenario
from uavcert.simulate import Outcome, SimulateOptions, SimulationResult, default_horizon, simulate

__all__ = [
    "ModelCollisions", "model_collisions", "SplitSides", "split_sides", "SplitSearch", "split_search",
    "initial_samples", "obstruction_class",
]

FloatArray = NDArray[np.float64]


def initial_samples(scenario: Scenario, n: int, seed: int) -> FloatArray:
    """``n`` states drawn uniformly from the initial box, ``(n, 3)`` [m, m, rad]."""
    return scenario.initial_set.sample(np.random.default_rng(seed), n)


@dataclass(frozen=True)
class ModelCollisions:
    """Result of :func:`model_collisions`.

    Attributes
    ----------
    starts
        ``(n, 3)`` initial states tried.
    obstacle
        ``(n,)`` index of the (grown) obstacle each trajectory reached, -1 if none.
    time
        ``(n,)`` time of that contact [s] (nan if none).
    """

    starts: FloatArray
    obstacle: NDArray[np.int64]
    time: FloatArray

    @property
    def n_collided(self) -> int:
        """How many of the trajectories reached an obstacle."""
        return int(np.sum(self.obstacle >= 0))

    def reason(self) -> str | None:
        """One sentence for the user, or None when no trajectory collided."""
        hit = np.nonzero(self.obstacle >= 0)[0]
        if len(hit) == 0:
            return None
        i = int(hit[0])
        s = self.starts[i]
        obs = sorted({int(o) for o in self.obstacle[hit]})
        return (f"no certificate of this model exists: {len(hit)} of {len(self.starts)} of the fitted model's own "
                f"trajectories from the initial set reach obstacle(s) {obs} (e.g. from x={s[0]:.3f} m, "
                f"y={s[1]:.3f} m, psi={s[2]:.4f} rad into obstacle {int(self.obstacle[i])} after "
                f"{self.time[i]:.2f} s)")


def model_collisions(
    scenario: Scenario,
    model: RationalModel,
    starts: FloatArray,
    *,
    collar: float = 0.0,
    dt: float = 0.01,
    horizon: float | None = None,
    exit_through_heading: bool = True,
) -> ModelCollisions:
    """Integrate the fitted model's nominal field ``model.field`` with RK4 from ``starts``.

    A trajectory stops when it enters an obstacle grown by ``collar`` [m] (recorded) or
    leaves the domain box (x-y faces, and the psi faces if ``exit_through_heading``), or
    at ``horizon`` [s] (default: 4 domain diagonals of flight, as :func:`uavcert.simulate`).
    """
    x = np.array(starts, dtype=float).reshape(-1, 3)
    n = len(x)
    dom = scenario.domain
    if horizon is None:
        horizon = default_horizon(scenario)
    obstacle = np.full(n, -1, dtype=np.int64)
    when = np.full(n, np.nan)
    alive = np.ones(n, dtype=bool)

    def contact(points: FloatArray) -> NDArray[np.int64]:
        out = np.full(len(points), -1, dtype=np.int64)
        for k, poly in enumerate(scenario.polygons):
            out[(out < 0) & points_in_polygon(points[:, :2], poly, collar)] = k
        return out

    first = contact(x)
    obstacle[first >= 0], when[first >= 0] = first[first >= 0], 0.0
    alive &= first < 0
    f = model.field
    for step in range(int(np.ceil(horizon / dt))):
        if not alive.any():
            break
        z = x[alive]
        k1 = f(z)
        k2 = f(z + 0.5 * dt * k1)
        k3 = f(z + 0.5 * dt * k2)
        k4 = f(z + dt * k3)
        z = z + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        idx = np.nonzero(alive)[0]
        x[idx] = z
        hit = contact(z)
        obstacle[idx[hit >= 0]], when[idx[hit >= 0]] = hit[hit >= 0], (step + 1) * dt
        out = (z[:, 0] < dom.x[0]) | (z[:, 0] > dom.x[1]) | (z[:, 1] < dom.y[0]) | (z[:, 1] > dom.y[1])
        if exit_through_heading:
            out |= (z[:, 2] < dom.psi[0]) | (z[:, 2] > dom.psi[1])
        alive[idx[(hit >= 0) | out]] = False
    return ModelCollisions(np.array(starts, dtype=float).reshape(-1, 3), obstacle, when)


@dataclass(frozen=True)
class SplitSides:
    """Result of :func:`split_sides`: per obstacle, how true-loop runs from X0 pass it.

    Attributes
    ----------
    left, right, missed
        ``(K,)`` counts of runs crossing the obstacle's line left of its centroid, right of
        it, or not at all (collided, left the domain or stopped before it).
    clearance
        ``(K,)`` smallest distance [m] of any recorded state of any run to each obstacle.
    side
        ``(n, K)`` per run and obstacle: -1 passed left, +1 right, 0 missed (None if not kept).
    crash
        ``(3,)`` the first start whose true run collided, or None; ``crash_obstacle`` and
        ``crash_time`` [s] say where and when (-1 and nan without one).
    collided
        ``(n,)`` per run: whether it collided (None if not kept).
    """

    left: NDArray[np.int64]
    right: NDArray[np.int64]
    missed: NDArray[np.int64]
    clearance: FloatArray
    side: NDArray[np.int8] | None = None
    crash: FloatArray | None = None
    crash_obstacle: int = -1
    crash_time: float = float("nan")
    collided: NDArray[np.bool_] | None = None

    def to_dict(self) -> dict[str, object]:
        """JSON-ready record (plain floats and ints): counts, clearances [m], straddled obstacles, the crash."""
        return {
            "runs": int(self.left[0] + self.right[0] + self.missed[0]) if len(self.left) else 0,
            "left": [int(v) for v in self.left],
            "right": [int(v) for v in self.right],
            "missed": [int(v) for v in self.missed],
            "clearance": [float(v) for v in self.clearance],
            "straddled": self.straddled(),
            "collision": _crash_dict(self.crash, self.crash_obstacle, self.crash_time),
        }

    def crash_reason(self) -> str | None:
        """One sentence when a sampled start of the initial set collided (a counterexample), else None."""
        if self.crash is None:
            return None
        return _crash_sentence(self.crash, self.crash_obstacle, self.crash_time, "a sampled start of the initial set")

    def straddled(self) -> list[int]:
        """Obstacles that every run crosses, some on each side (see the module docstring)."""
        return [k for k in range(len(self.left)) if self.missed[k] == 0 and self.left[k] and self.right[k]]

    def reason(self) -> str | None:
        """One sentence for the user, or None when no obstacle is straddled."""
        st = self.straddled()
        if not st:
            return None
        parts = ", ".join(f"obstacle {k} ({self.left[k]} pass left, {self.right[k]} right)" for k in st)
        return (f"the initial set straddles the split in front of {parts}: by continuity, any model that "
                "follows the true loop has a trajectory from the initial set into that obstacle, so no "
                "certificate of such a model exists (the true loop avoids it only through its discontinuities)")

    def collar_reason(self, collar: float) -> str | None:
        """One sentence when true-loop runs from X0 come closer than ``collar`` [m] to an obstacle."""
        close = [k for k in range(len(self.clearance)) if self.clearance[k] < collar]
        if not close:
            return None
        parts = ", ".join(f"obstacle {k} ({self.clearance[k]:.2f} m)" for k in close)
        return (f"true-loop runs from the initial set come closer than the {collar:g} m collar to {parts}: "
                "no certificate that promises that clearance can hold for the true loop (try a smaller --collar)")


def split_sides(scenario: Scenario, starts: FloatArray, options: SimulateOptions | None = None) -> SplitSides:
    """Simulate the true loop from ``starts`` and count, per obstacle, the side each run passes it.

    The line of obstacle ``k`` passes through its vertex centroid ``c``, across the goal
    direction ``d = (-sin psi_G, cos psi_G)``; a run crosses it where ``d . (p - c)``
    turns from negative to nonnegative, and passes left where then ``e . (p - c) < 0`` with
    ``e = (cos psi_G, sin psi_G)`` (to the right of ``d``).
    """
    start = np.asarray(starts, dtype=float).reshape(-1, 3)
    side, clearance, rec = _passes(scenario, start, options)
    hit = np.nonzero(rec.outcome == Outcome.COLLIDED)[0]
    j = int(hit[0]) if len(hit) else -1
    return SplitSides(
        np.sum(side == -1, axis=0), np.sum(side == 1, axis=0), np.sum(side == 0, axis=0),
        np.min(clearance, axis=0) if len(side) else np.full(len(scenario.obstacles), np.inf), side,
        start[j].copy() if j >= 0 else None, int(rec.obstacle[j]) if j >= 0 else -1,
        float(rec.end_time[j]) if j >= 0 else float("nan"), rec.outcome == Outcome.COLLIDED,
    )


def _crash_sentence(start: FloatArray, obstacle: int, when: float, found: str) -> str:
    """The counterexample sentence shared by :class:`SplitSides` and :class:`SplitSearch`."""
    x, y, psi = (float(v) for v in start)
    return (f"the initial set is not safe: the true loop from x={x!r} m, y={y!r} m, psi={psi!r} rad ({found}) "
            f"collides with obstacle {obstacle} after {when:.2f} s, so no certificate of the true loop can contain "
            "the initial set")


def _crash_dict(start: FloatArray | None, obstacle: int, when: float) -> dict[str, object] | None:
    """The counterexample as a JSON-ready dict (start [m, m, rad], obstacle, time [s]), or None."""
    if start is None:
        return None
    return {"start": [float(v) for v in start], "obstacle": int(obstacle), "time": float(when)}


def obstruction_class(
    sides: SplitSides | None, search: SplitSearch | None = None, *, model_hits: bool = False, collar: float = 0.0
) -> str:
    """The first obstruction that applies, as one word (see ``Verification.obstruction``).

    In order: ``"crash"`` (a start of the initial set collides in the true loop, in
    ``sides`` or found by ``search``), ``"straddled"``, ``"model"`` (``model_hits``: the
    fitted model's own runs reach an obstacle), ``"collar"`` (a true run from the initial
    set comes closer than ``collar`` [m] > 0), else ``"none"``. ``sides`` None: the true-loop
    tests did not run.
    """
    if sides is not None and (sides.crash is not None or (search is not None and search.crash is not None)):
        return "crash"
    if sides is not None and sides.straddled():
        return "straddled"
    if model_hits:
        return "model"
    if sides is not None and collar > 0 and sides.collar_reason(collar) is not None:
        return "collar"
    return "none"


def _passes(
    scenario: Scenario, starts: FloatArray, options: SimulateOptions | None
) -> tuple[NDArray[np.int8], FloatArray, SimulationResult]:
    """True-loop runs from ``starts``, per run and obstacle: side and smallest distance [m].

    The side is -1 (passed left), +1 (right) or 0 (missed), as in :func:`split_sides`; the
    recorded simulation is returned too.
    """
    opts = dataclasses.replace(options or SimulateOptions(), record=True)
    rec = simulate(scenario, starts.reshape(-1, 3), opts)
    assert rec.trajectories is not None
    g = scenario.controller.goal_heading
    d = np.array([-np.sin(g), np.cos(g)])
    e = np.array([np.cos(g), np.sin(g)])
    k_obs = len(scenario.obstacles)
    side = np.zeros((len(rec.outcome), k_obs), dtype=np.int8)
    clearance = np.full((len(rec.outcome), k_obs), np.inf)
    centres = [np.asarray(o.vertices, dtype=float).mean(axis=0) for o in scenario.obstacles]
    for i, (traj, outcome) in enumerate(zip(rec.trajectories, rec.outcome, strict=True)):
        t = traj[np.isfinite(traj[:, 0]), :2]
        for k, poly in enumerate(scenario.polygons):
            clearance[i, k] = float(np.min(distance_to_polygon(t, poly)))
        if outcome == Outcome.COLLIDED:
            continue
        for k, c in enumerate(centres):
            a = (t - c) @ d
            cross = np.nonzero((a[:-1] < 0) & (a[1:] >= 0))[0]
            if len(cross):
                side[i, k] = -1 if float((t[cross[0] + 1] - c) @ e) < 0 else 1
    return side, clearance, rec


@dataclass(frozen=True)
class SplitSearch:
    """Result of :func:`split_search`: the true loop bisected across each straddled split.

    Attributes
    ----------
    obstacles
        The straddled obstacles searched, in order.
    brackets
        ``(len(obstacles), 2, 3)`` initial states [m, m, rad]: per obstacle the last pair
        found, the first passing it on the left, the second on the right.
    width
        ``(len(obstacles),)`` largest coordinate difference within each last pair, in units
        of the initial box's half-widths (0 where a pair shrank to one floating-point state).
    clearance
        ``(len(obstacles),)`` smallest distance [m] to that obstacle of any run of the search.
    stop
        ``(len(obstacles),)`` why each search ended: ``"closed"`` (the pair is narrower than
        the tolerance: the runs switch sides there to simulation precision), ``"neither
        side"`` (runs between the two pass neither side: they leave the domain or time
        out), ``"rounds"`` (the rounds ran out) or ``"crash"``.
    crash
        ``(3,)`` a state of the initial set whose true run collided, or None.
    crash_obstacle, crash_time
        The obstacle it hit and when [s] (-1 and nan without a crash).
    crash_segment
        The straddled obstacle on whose segment the crash was found (-1 without one).
    runs
        True-loop runs made by the search.
    """

    obstacles: tuple[int, ...]
    brackets: FloatArray
    width: FloatArray
    clearance: FloatArray
    stop: tuple[str, ...]
    crash: FloatArray | None
    crash_obstacle: int
    crash_time: float
    crash_segment: int
    runs: int

    def to_dict(self) -> dict[str, object]:
        """JSON-ready record (plain floats): per obstacle searched its last pair, width and stop; the crash."""
        return {
            "runs": int(self.runs),
            "obstacles": [
                {"obstacle": int(k), "stop": st, "width": float(w), "clearance": float(c),
                 "last_pair": [[float(v) for v in s] for s in pair]}
                for k, st, w, c, pair in zip(self.obstacles, self.stop, self.width, self.clearance, self.brackets,
                                             strict=True)
            ],
            "collision": _crash_dict(self.crash, self.crash_obstacle, self.crash_time),
            "segment": int(self.crash_segment) if self.crash is not None else None,
        }

    def reason(self) -> str | None:
        """One sentence when the search found a colliding start (a counterexample), else None."""
        if self.crash is None:
            return None
        return _crash_sentence(self.crash, self.crash_obstacle, self.crash_time,
                               f"a start of the initial set found by bisection across the split in front of "
                               f"obstacle {self.crash_segment}")

    def summary(self) -> str:
        """One line for the user: the counterexample, or how each search ended."""
        if self.crash is not None:
            return (f"bisection across the split of obstacle {self.crash_segment} found a colliding start "
                    f"({self.runs} runs): it hits obstacle {self.crash_obstacle} after {self.crash_time:.2f} s")
        how = {"closed": "the runs switch sides between starts {w:.0e} apart",
               "neither side": "stopped {w:.0e} apart: runs between pass neither side",
               "rounds": "rounds ran out {w:.0e} apart"}
        parts = "; ".join(f"obstacle {k}: {how[st].format(w=w)}, closest {c:.2f} m"
                          for k, w, c, st in zip(self.obstacles, self.width, self.clearance, self.stop, strict=True))
        return (f"bisection across the split ({self.runs} runs) found no colliding start on the segments "
                f"searched ({parts})")


def split_search(
    scenario: Scenario,
    sides: SplitSides,
    starts: FloatArray,
    options: SimulateOptions | None = None,
    *,
    points: int = 7,
    rounds: int = 16,
    tolerance: float = 1e-12,
) -> SplitSearch | None:
    """Look for a colliding start of the initial set on the split of each straddled obstacle.

    For each obstacle that ``sides`` (from ``starts``) finds straddled, take the closest
    pair of starts passing it on opposite sides (in half-widths of the initial box, which
    is convex, so the segment between them lies in it) and cut the segment at ``points``
    interior states, simulated together with the true loop. The pair shrinks to the
    first neighbours that pass on opposite sides, for ``rounds`` rounds or until it is
    ``tolerance`` wide; it stops early where the runs between the two sides pass neither
    (they leave the domain or time out). Any run that collides is a counterexample: the
    initial set is not safe. If the true loop were continuous in its initial state along
    the segment, the crossing point would move continuously and the search would close in
    on a collision. A pair that shrinks to nothing without one shows that, along this
    segment, the runs switch sides between neighbouring floating-point starts (a jump of
    the ray-casting controller, to simulation precision), which no continuous model can
    follow. It does not show that the initial set is safe: colliding starts may lie off
    the segment (on the tests' head-on square they lie on the tie x = 0, psi = 0). None
    when no obstacle is straddled.
    """
    if isinstance(points, bool) or not isinstance(points, int) or points < 1:
        raise ValueError(f"points must be an integer >= 1, got {points!r}")
    if isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 0:
        raise ValueError(f"rounds must be an integer >= 0, got {rounds!r}")
    if not tolerance >= 0:
        raise ValueError(f"tolerance must be >= 0, got {tolerance!r}")
    straddled = sides.straddled()
    if not straddled:
        return None
    start = np.asarray(starts, dtype=float).reshape(-1, 3)
    if sides.side is None or len(sides.side) != len(start):
        raise ValueError("split_search needs the per-run sides of split_sides for the same starts")
    box = scenario.initial_set
    lo, hi = box.lower, box.upper
    half = np.where(box.half_width > 0, box.half_width, 1.0)
    a, b = np.zeros((len(straddled), 3)), np.zeros((len(straddled), 3))
    for i, k in enumerate(straddled):
        left, right = start[sides.side[:, k] == -1], start[sides.side[:, k] == 1]
        gap, nearest = cKDTree(right / half).query(left / half, p=np.inf)
        il = int(np.argmin(gap))
        a[i], b[i] = left[il], right[int(nearest[il])]
    clearance = np.full(len(straddled), np.inf)
    stop = ["rounds"] * len(straddled)
    active = np.ones(len(straddled), dtype=bool)
    frac = np.arange(1, points + 1) / (points + 1)
    runs = 0

    def width() -> FloatArray:
        return np.max(np.abs(b - a) / half, axis=1)

    def close_narrow() -> None:
        for i in np.nonzero(active & (width() <= tolerance))[0].tolist():
            active[i], stop[i] = False, "closed"

    def result(crash: FloatArray | None = None, obstacle: int = -1, when: float = float("nan"),
               segment: int = -1) -> SplitSearch:
        return SplitSearch(tuple(straddled), np.stack([a, b], axis=1), width(), clearance, tuple(stop), crash,
                           obstacle, when, segment, runs)

    for _ in range(rounds):
        close_narrow()
        idx = np.nonzero(active)[0].tolist()
        if not idx:
            break
        z = np.clip(a[idx, None, :] + frac[None, :, None] * (b[idx] - a[idx])[:, None, :], lo, hi)
        side, clear, rec = _passes(scenario, z.reshape(-1, 3), options)
        runs += len(side)
        for n, i in enumerate(idx):
            clearance[i] = min(clearance[i], float(np.min(clear[n * points:(n + 1) * points, straddled[i]])))
        hit = np.nonzero(rec.outcome == Outcome.COLLIDED)[0]
        if len(hit):
            j = int(hit[0])
            stop[idx[j // points]] = "crash"
            return result(z.reshape(-1, 3)[j].copy(), int(rec.obstacle[j]), float(rec.end_time[j]),
                          straddled[idx[j // points]])
        for n, i in enumerate(idx):
            k = straddled[i]
            block = slice(n * points, (n + 1) * points)
            row = np.concatenate([[-1], side[block, k], [1]])
            pts = np.concatenate([a[i][None], z[n], b[i][None]])
            change = np.nonzero((row[:-1] == -1) & (row[1:] == 1))[0]  # neighbours passing left, then right
            if len(change):
                a[i], b[i] = pts[change[0]], pts[change[0] + 1]
            else:
                active[i], stop[i] = False, "neither side"
    close_narrow()  # a pair that closed in the last round
    return result()
