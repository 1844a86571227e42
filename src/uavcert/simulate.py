"""The true closed loop: vector field, batched RK4 simulation with exact stop events.

The closed-loop field of a state ``s = (x, y, psi)`` is

    ds/dt = (-v sin psi, v cos psi, u(s, ranges(s)))

with ``u`` the controller of ``[controller] kind`` fed by the ray-casting sensor. It is not smooth:
``u`` jumps when a ray makes or breaks contact with an obstacle.

:func:`simulate` integrates it with fixed-step RK4 and stops each trajectory

- on **collision**: the chord of each step is clipped against every obstacle
  (segment-polygon intersection), so a step that jumps over a corner is still caught
  and the hit point is exact along the chord (the arc differs from the chord by at most
  ``v dt |u| dt / 8``, about 1 mm at 10 m/s, dt = 0.01 s and |u| = 10 rad/s);
- on **leaving the domain** (the box in x, y and, unless ``exit_through_heading`` is off,
  psi; the crossing is interpolated linearly along the step);
- at the **horizon**.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from uavcert.controller import yaw_rate
from uavcert.geometry import distance_to_polygon, points_in_polygon, segment_polygon_entry
from uavcert.scenario import Scenario
from uavcert.sensing import cast_rays

__all__ = [
    "Outcome",
    "SimulateOptions",
    "SimulationResult",
    "SafeSetEstimate",
    "closed_loop_field",
    "simulate",
    "estimate_safe_fraction",
    "wilson_interval",
    "in_any_obstacle",
    "default_horizon",
]

FloatArray = NDArray[np.float64]

FIELD_CHUNK = 4096


class Outcome(enum.IntEnum):
    """How a trajectory ended."""

    EXITED = 0
    """Left the domain without touching an obstacle."""
    COLLIDED = 1
    """Touched an obstacle (or started in one)."""
    HORIZON = 2
    """Still in the domain, clear of obstacles, when the horizon was reached."""


@dataclass(frozen=True, kw_only=True)
class SimulateOptions:
    """Settings of :func:`simulate`.

    Attributes
    ----------
    dt
        RK4 step [s].
    horizon
        Longest simulated time [s]; None means 4 times the domain's x-y diagonal
        divided by the speed.
    exit_through_heading
        If True a trajectory also ends when psi leaves the domain's psi interval
        (the domain read as the whole box in x, y and psi); if False only the x-y box
        counts.
    record
        Keep every step's state in :attr:`SimulationResult.trajectories`.
    track_clearance
        Keep each trajectory's smallest distance to the obstacles in
        :attr:`SimulationResult.clearance` (costs about a quarter more time).
    chunk
        Trajectories integrated together (bounds memory).
    """

    dt: float = 0.01
    horizon: float | None = None
    exit_through_heading: bool = True
    record: bool = False
    track_clearance: bool = False
    chunk: int = 4096

    def __post_init__(self) -> None:
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise ValueError(f"dt must be a positive number of seconds, got {self.dt}")
        if self.horizon is not None and not self.horizon > 0:
            raise ValueError(f"horizon must be positive, got {self.horizon}")
        if self.chunk < 1:
            raise ValueError(f"chunk must be >= 1, got {self.chunk}")


@dataclass(frozen=True)
class SimulationResult:
    """Outcome of a batch of true closed-loop trajectories.

    Attributes
    ----------
    starts
        ``(n, 3)`` initial states.
    outcome
        ``(n,)`` :class:`Outcome` codes.
    end_state
        ``(n, 3)`` state where the trajectory stopped (the hit point or exit point).
    hit_point
        ``(n, 2)`` first contact with an obstacle [m]; NaN where there was none.
    obstacle
        ``(n,)`` index of the obstacle hit, -1 where none.
    end_time
        ``(n,)`` time [s] at which the trajectory stopped.
    trajectories
        ``(n, steps + 1, 3)`` states (NaN after the stop) if recorded, else None.
    clearance
        With ``track_clearance``: ``(n,)`` smallest distance [m] from the trajectory to any
        obstacle, over its start, every RK4 step and its end point (0 where it collided;
        inf without obstacles). Between steps (``speed * dt`` apart, 0.1 m by default) it
        may come closer by at most half a step. Else None.
    """

    starts: FloatArray
    outcome: NDArray[np.int8]
    end_state: FloatArray
    hit_point: FloatArray
    obstacle: NDArray[np.int64]
    end_time: FloatArray
    trajectories: FloatArray | None = None
    clearance: FloatArray | None = None

    @property
    def counts(self) -> dict[str, int]:
        """Number of trajectories per outcome name."""
        return {o.name.lower(): int(np.sum(self.outcome == o)) for o in Outcome}

    @property
    def collided(self) -> NDArray[np.bool_]:
        """``(n,)`` True where the trajectory touched an obstacle."""
        return self.outcome == Outcome.COLLIDED


def closed_loop_field(scenario: Scenario, states: FloatArray) -> FloatArray:
    """The true closed-loop vector field ds/dt, batched (chunked, memory bounded).

    Parameters
    ----------
    scenario
        Aircraft, sensor, controller and obstacles.
    states
        ``(n, 3)`` states ``(x [m], y [m], psi [rad])``.

    Returns
    -------
    ndarray
        ``(n, 3)``: ``x'`` [m/s], ``y'`` [m/s], ``psi'`` [rad/s].

    Examples
    --------
    >>> from uavcert.scenario import load_scenario
    >>> s = load_scenario("corridor")
    >>> f = closed_loop_field(s, [[0.0, 0.0, 0.0]])
    >>> f[0, :2].tolist(), abs(float(f[0, 2])) < 1e-9   # centred: the walls balance
    ([-0.0, 10.0], True)
    """
    s = np.asarray(states, dtype=float).reshape(-1, 3)
    out = np.empty_like(s)
    v = scenario.aircraft.speed
    for a in range(0, s.shape[0], FIELD_CHUNK):
        part = s[a : a + FIELD_CHUNK]
        ranges = cast_rays(scenario, part)
        out[a : a + FIELD_CHUNK, 0] = -v * np.sin(part[:, 2])
        out[a : a + FIELD_CHUNK, 1] = v * np.cos(part[:, 2])
        out[a : a + FIELD_CHUNK, 2] = yaw_rate(part, ranges, scenario.controller, scenario.sensor, v)
    return out


def in_any_obstacle(scenario: Scenario, points: FloatArray) -> NDArray[np.bool_]:
    """Whether each of ``(n, >=2)`` points (x, y first) lies in some closed obstacle."""
    p = np.asarray(points, dtype=float).reshape(-1, np.shape(points)[-1])[:, :2]
    inside = np.zeros(p.shape[0], dtype=bool)
    for poly in scenario.polygons:
        inside |= points_in_polygon(p, poly)
    return inside


def default_horizon(scenario: Scenario) -> float:
    """The default horizon of :func:`simulate` [s]: 4 domain diagonals of flight."""
    d = scenario.domain
    return 4.0 * math.hypot(d.x[1] - d.x[0], d.y[1] - d.y[0]) / scenario.aircraft.speed


def simulate(
    scenario: Scenario,
    states: FloatArray,
    options: SimulateOptions | None = None,
    *,
    progress: Callable[[int], None] | None = None,
) -> SimulationResult:
    """Simulate the true closed loop from each state until collision, exit or horizon.

    Parameters
    ----------
    scenario
        The scenario.
    states
        ``(n, 3)`` initial states.
    options
        Step, horizon, exit reading, recording; defaults to :class:`SimulateOptions`.
    progress
        Called with the number of trajectories just finished (for progress bars).

    Returns
    -------
    SimulationResult

    Examples
    --------
    >>> from uavcert.scenario import load_scenario
    >>> s = load_scenario("forest3")
    >>> r = simulate(s, [[0.0, 0.0, 0.0], [0.0, 10.0, 0.0]])
    >>> r.counts["collided"] + r.counts["exited"]
    2
    """
    opts = options or SimulateOptions()
    s = np.asarray(states, dtype=float).reshape(-1, 3)
    parts = [
        _simulate_chunk(scenario, s[a : a + opts.chunk], opts, progress)
        for a in range(0, s.shape[0], opts.chunk)
    ]
    if not parts:
        parts = [_simulate_chunk(scenario, s, opts, progress)]
    trajectories = None
    if opts.record:
        longest = max(p.trajectories.shape[1] for p in parts if p.trajectories is not None)
        padded = []
        for p in parts:
            t = p.trajectories
            assert t is not None
            pad = np.full((t.shape[0], longest - t.shape[1], 3), np.nan)
            padded.append(np.concatenate([t, pad], axis=1))
        trajectories = np.concatenate(padded)
    return SimulationResult(
        starts=s.copy(),
        outcome=np.concatenate([p.outcome for p in parts]),
        end_state=np.concatenate([p.end_state for p in parts]),
        hit_point=np.concatenate([p.hit_point for p in parts]),
        obstacle=np.concatenate([p.obstacle for p in parts]),
        end_time=np.concatenate([p.end_time for p in parts]),
        trajectories=trajectories,
        clearance=np.concatenate([p.clearance for p in parts if p.clearance is not None]) if opts.track_clearance
        else None,
    )


def _simulate_chunk(
    scenario: Scenario,
    s: FloatArray,
    opts: SimulateOptions,
    progress: Callable[[int], None] | None,
) -> SimulationResult:
    n = s.shape[0]
    dt = opts.dt
    horizon = opts.horizon if opts.horizon is not None else default_horizon(scenario)
    n_steps = int(math.ceil(horizon / dt - 1e-9))
    lo, hi = scenario.domain.lower.copy(), scenario.domain.upper.copy()
    if not opts.exit_through_heading:
        lo[2], hi[2] = -np.inf, np.inf
    c = _Chunk.at_horizon(scenario, s, n_steps, opts)
    active = c.stop_at_start(scenario, s, lo, hi)
    if progress is not None and n - int(active.sum()):
        progress(n - int(active.sum()))

    idx = np.flatnonzero(active)
    cur = s[idx].copy()
    for step in range(n_steps):
        if idx.size == 0:
            break
        nxt = _rk4_step(scenario, cur, dt)
        keep = c.stop_in_step(scenario, idx, cur, nxt, step, dt, lo, hi)
        if progress is not None and idx.size - int(keep.sum()):
            progress(idx.size - int(keep.sum()))
        idx, cur = idx[keep], nxt[keep]
        if step == n_steps - 1:
            c.end_state[idx] = cur
            if progress is not None and idx.size:
                progress(idx.size)
    if c.clearance is not None:
        c.clearance[c.outcome == Outcome.COLLIDED] = 0.0
    return SimulationResult(
        starts=s, outcome=c.outcome, end_state=c.end_state, hit_point=c.hit_point,
        obstacle=c.obstacle, end_time=c.end_time, trajectories=c.traj, clearance=c.clearance,
    )


def _rk4_step(scenario: Scenario, cur: FloatArray, dt: float) -> FloatArray:
    """One classical RK4 step of :func:`closed_loop_field` from the ``(m, 3)`` states ``cur``."""
    k1 = closed_loop_field(scenario, cur)
    k2 = closed_loop_field(scenario, cur + 0.5 * dt * k1)
    k3 = closed_loop_field(scenario, cur + 0.5 * dt * k2)
    k4 = closed_loop_field(scenario, cur + dt * k3)
    return cur + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _step_events(
    scenario: Scenario, cur: FloatArray, nxt: FloatArray, lo: FloatArray, hi: FloatArray
) -> tuple[FloatArray, NDArray[np.int64], FloatArray, FloatArray]:
    """Where along the chords ``cur -> nxt`` each trajectory first touches an obstacle and leaves the box.

    Returns ``(t_col, which, t_exit, delta)``: the fraction of the step at first contact
    (inf for none) and the obstacle touched (-1 for none), the fraction at which the
    linear interpolation leaves the box ``[lo, hi]`` (inf for none), and ``nxt - cur``.
    """
    t_col = np.full(cur.shape[0], np.inf)
    which = np.full(cur.shape[0], -1, dtype=np.int64)
    for j, poly in enumerate(scenario.polygons):
        t = segment_polygon_entry(cur[:, :2], nxt[:, :2], poly)
        closer = t < t_col
        t_col[closer], which[closer] = t[closer], j
    delta = nxt - cur
    with np.errstate(divide="ignore", invalid="ignore"):
        t_hi = np.where(nxt > hi, (hi - cur) / delta, np.inf)
        t_lo = np.where(nxt < lo, (lo - cur) / delta, np.inf)
    t_exit = np.min(np.minimum(t_hi, t_lo), axis=1)
    return t_col, which, t_exit, delta


@dataclass
class _Chunk:
    """The outputs of one chunk of trajectories (as in :class:`SimulationResult`), filled in as they stop."""

    outcome: NDArray[np.int8]
    end_state: FloatArray
    hit_point: FloatArray
    obstacle: NDArray[np.int64]
    end_time: FloatArray
    traj: FloatArray | None
    clearance: FloatArray | None

    @classmethod
    def at_horizon(cls, scenario: Scenario, s: FloatArray, n_steps: int, opts: SimulateOptions) -> _Chunk:
        """Every trajectory reaching the horizon, at its start (its start recorded, its clearance measured)."""
        n = s.shape[0]
        traj = np.full((n, n_steps + 1, 3), np.nan) if opts.record else None
        if traj is not None:
            traj[:, 0] = s
        return cls(
            outcome=np.full(n, Outcome.HORIZON, dtype=np.int8),
            end_state=s.copy(),
            hit_point=np.full((n, 2), np.nan),
            obstacle=np.full(n, -1, dtype=np.int64),
            end_time=np.full(n, n_steps * opts.dt),
            traj=traj,
            clearance=_clearance(scenario, s[:, :2], np.full(n, np.inf)) if opts.track_clearance else None,
        )

    def stop_at_start(self, scenario: Scenario, s: FloatArray, lo: FloatArray, hi: FloatArray) -> NDArray[np.bool_]:
        """Stop the trajectories that start in an obstacle (collided) or outside the box (exited).

        Returns the mask of the others (still active).
        """
        active = np.ones(s.shape[0], dtype=bool)
        for j, poly in enumerate(scenario.polygons):
            inside = active & points_in_polygon(s[:, :2], poly)
            self.outcome[inside], self.hit_point[inside], self.obstacle[inside] = Outcome.COLLIDED, s[inside, :2], j
            self.end_time[inside] = 0.0
            active &= ~inside
        outside = active & ~np.all((s >= lo) & (s <= hi), axis=1)
        self.outcome[outside], self.end_time[outside] = Outcome.EXITED, 0.0
        active &= ~outside
        return active

    def stop_in_step(
        self,
        scenario: Scenario,
        idx: NDArray[np.intp],
        cur: FloatArray,
        nxt: FloatArray,
        step: int,
        dt: float,
        lo: FloatArray,
        hi: FloatArray,
    ) -> NDArray[np.bool_]:
        """Record step ``step`` (``cur -> nxt``) of the trajectories ``idx``; stop those that collide or exit in it.

        A contact no later than the exit along the chord is a collision. Returns the mask
        (over ``idx``) of the trajectories that go on.
        """
        t_col, which, t_exit, delta = _step_events(scenario, cur, nxt, lo, hi)
        collided = np.isfinite(t_col) & (t_col <= t_exit)
        exited = ~collided & np.isfinite(t_exit)
        if self.traj is not None:
            self.traj[idx, step + 1] = nxt
        if np.any(collided):
            g = idx[collided]
            p = cur[collided] + t_col[collided, None] * delta[collided]
            self.outcome[g], self.obstacle[g] = Outcome.COLLIDED, which[collided]
            self.hit_point[g], self.end_state[g] = p[:, :2], p
            self.end_time[g] = step * dt + t_col[collided] * dt
            if self.traj is not None:
                self.traj[g, step + 1] = p
        if np.any(exited):
            g = idx[exited]
            p = cur[exited] + t_exit[exited, None] * delta[exited]
            self.outcome[g], self.end_state[g] = Outcome.EXITED, p
            self.end_time[g] = step * dt + t_exit[exited] * dt
            if self.traj is not None:
                self.traj[g, step + 1] = p
        keep = ~(collided | exited)
        if self.clearance is not None:
            g = idx[exited]
            self.clearance[g] = _clearance(scenario, self.end_state[g, :2], self.clearance[g])
            self.clearance[idx[keep]] = _clearance(scenario, nxt[keep, :2], self.clearance[idx[keep]])
        return keep


def _clearance(scenario: Scenario, points: FloatArray, so_far: FloatArray) -> FloatArray:
    """``min(so_far, distance of each point to the nearest obstacle)`` [m]."""
    out = so_far.copy()
    for poly in scenario.polygons:
        out = np.minimum(out, distance_to_polygon(points, poly))
    return out


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (95 % by default).

    Examples
    --------
    >>> lo, hi = wilson_interval(50, 100)
    >>> round(lo, 4), round(hi, 4)
    (0.4038, 0.5962)
    """
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # At p = 0 (p = 1) the lower (upper) end is exactly 0 (1); rounding must not move it.
    lo = 0.0 if successes <= 0 else max(0.0, centre - half)
    hi = 1.0 if successes >= n else min(1.0, centre + half)
    return (lo, hi)


@dataclass(frozen=True)
class SafeSetEstimate:
    """Monte Carlo estimate of the truly safe part of the domain.

    A state is *safe* if its true closed-loop trajectory leaves the domain (or reaches
    the horizon) without touching an obstacle; states inside obstacles are unsafe.

    Attributes
    ----------
    fraction
        Safe states / all sampled states of the domain box (the yardstick for the
        certified volume fraction).
    interval
        95 % Wilson interval of ``fraction``.
    fraction_of_free
        Safe states / sampled states outside obstacles.
    n, n_safe, n_in_obstacles, n_horizon
        Sample count, safe count, samples inside obstacles, safe ones that reached the horizon.
    seed
        Seed of the sample.
    """

    fraction: float
    interval: tuple[float, float]
    fraction_of_free: float
    n: int
    n_safe: int
    n_in_obstacles: int
    n_horizon: int
    seed: int
    result: SimulationResult

    def fraction_with_clearance(self, clearance: float) -> float:
        """Fraction of the domain box whose true trajectory never comes closer than ``clearance`` [m].

        A certificate that promises that clearance (the trusted collar) cannot contain any
        other state, so this fraction bounds its certified fraction, as far as sampling
        tells. ``fraction_with_clearance(0)`` is :attr:`fraction`.

        Raises
        ------
        ValueError
            The estimate was made without ``track_clearance``.
        """
        res = self.result
        if res.clearance is None:
            raise ValueError("this estimate was simulated without SimulateOptions(track_clearance=True)")
        ok = (res.outcome != Outcome.COLLIDED) & (res.clearance >= clearance)
        return float(np.sum(ok)) / self.n


def estimate_safe_fraction(
    scenario: Scenario,
    n: int = 2000,
    seed: int = 0,
    options: SimulateOptions | None = None,
    *,
    progress: Callable[[int], None] | None = None,
) -> SafeSetEstimate:
    """Estimate the fraction of the domain whose true trajectories never collide.

    States are drawn uniformly from the domain box with ``numpy.random.default_rng(seed)``.

    Examples
    --------
    >>> from uavcert.scenario import load_scenario
    >>> e = estimate_safe_fraction(load_scenario("corridor"), n=50, seed=1)
    >>> 0.0 <= e.interval[0] <= e.fraction <= e.interval[1] <= 1.0
    True
    """
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    rng = np.random.default_rng(seed)
    starts = scenario.domain.sample(rng, n)
    res = simulate(scenario, starts, options, progress=progress)
    safe = res.outcome != Outcome.COLLIDED
    in_obs = in_any_obstacle(scenario, starts)
    n_safe = int(safe.sum())
    free = int((~in_obs).sum())
    return SafeSetEstimate(
        fraction=n_safe / n,
        interval=wilson_interval(n_safe, n),
        fraction_of_free=n_safe / free if free else 0.0,
        n=n,
        n_safe=n_safe,
        n_in_obstacles=int(in_obs.sum()),
        n_horizon=int(np.sum(res.outcome == Outcome.HORIZON)),
        seed=seed,
        result=res,
    )
