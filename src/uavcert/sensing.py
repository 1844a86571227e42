"""The range sensor: batched ray casting against convex polygons.

Ray ``k`` of a state ``(x, y, psi)`` starts at ``(x, y)`` and points at angle
``psi + theta_k`` (``theta_k`` from :attr:`Sensor.ray_angles`), i.e. along
``(-sin(psi + theta_k), cos(psi + theta_k))``. Its reading is

    r_k = min { t in [0, max_range] : (x, y) + t * d_k lies in some closed obstacle },

or ``inf`` when that set is empty. For a state outside every obstacle this is the
distance to the first edge hit. A state inside an obstacle, or on its boundary, reads
0 m on every ray (the ray starts in the obstacle); a ray that only grazes a vertex or
runs along an edge counts as a hit.

The kernel is compiled with numba. Per state and obstacle it rejects obstacles farther
than ``max_range`` (a half-plane lower bound), finds the rays inside the obstacle's
angular span of each front-facing edge, and intersects only those rays with that edge,
so the cost grows with the number of rays that actually see an obstacle.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from uavcert.scenario import Scenario

__all__ = ["CHUNK_READINGS", "cast_rays", "pack_obstacles", "ray_directions", "invariant_axes"]

FloatArray = NDArray[np.float64]


def pack_obstacles(scenario: Scenario) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.int64]]:
    """Stack the obstacles' half-plane forms for the kernel.

    Returns
    -------
    normals, offsets, vertices, starts
        ``(E, 2)``, ``(E,)``, ``(E, 2)`` for all E edges, and ``(P + 1,)`` with the
        edges of obstacle ``j`` at ``starts[j]:starts[j + 1]``.
    """
    polys = scenario.polygons
    if not polys:
        empty = np.zeros((0, 2))
        return empty, np.zeros(0), empty, np.zeros(1, dtype=np.int64)
    normals = np.ascontiguousarray(np.concatenate([p.normals for p in polys]))
    offsets = np.ascontiguousarray(np.concatenate([p.offsets for p in polys]))
    vertices = np.ascontiguousarray(np.concatenate([p.vertices for p in polys]))
    starts = np.cumsum([0] + [len(p.offsets) for p in polys]).astype(np.int64)
    return normals, offsets, vertices, starts


def ray_directions(scenario: Scenario, states: FloatArray) -> FloatArray:
    """Unit ray directions ``(n, rays, 2)`` of ``(n, 3)`` states."""
    s = np.asarray(states, dtype=float).reshape(-1, 3)
    phi = s[:, 2:3] + scenario.sensor.ray_angles[None, :]
    return np.stack([-np.sin(phi), np.cos(phi)], axis=-1)


@numba.njit(cache=True, nogil=True)
def _wrap(a: float) -> float:  # pragma: no cover - compiled
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@numba.njit(cache=True, nogil=True)
def _cast_kernel(  # pragma: no cover - compiled
    states: FloatArray,
    theta0: float,
    dtheta: float,
    cos_t: FloatArray,
    sin_t: FloatArray,
    normals: FloatArray,
    offsets: FloatArray,
    vertices: FloatArray,
    starts: NDArray[np.int64],
    max_range: float,
    out: FloatArray,
) -> None:
    """Fill ``out`` (n, rays), pre-set to inf, with the first-hit distances.

    From a point outside a convex polygon every ray that meets it first meets a
    front-facing edge (one whose outer half-plane holds the point). So each such
    edge is intersected with the rays inside its angular span (one ray of slack
    each side), and a ray counts only where it meets the closed edge segment.
    """
    n = states.shape[0]
    n_rays = cos_t.shape[0]
    n_obs = starts.shape[0] - 1
    two_pi = 2.0 * math.pi
    tol = 1e-9
    ang = np.empty(vertices.shape[0])
    for i in range(n):
        ox = states[i, 0]
        oy = states[i, 1]
        psi = states[i, 2]
        hx = -math.sin(psi)
        hy = math.cos(psi)
        for j in range(n_obs):
            e0 = starts[j]
            e1 = starts[j + 1]
            inside = True
            lower_bound = 0.0
            for e in range(e0, e1):
                num = offsets[e] - (normals[e, 0] * ox + normals[e, 1] * oy)
                if num < 0.0:
                    inside = False
                    if -num > lower_bound:
                        lower_bound = -num
            if inside:
                for k in range(n_rays):
                    out[i, k] = 0.0
                continue
            if lower_bound > max_range:
                continue
            for e in range(e0, e1):
                vx = vertices[e, 0] - ox
                vy = vertices[e, 1] - oy
                ang[e] = math.atan2(hx * vy - hy * vx, hx * vx + hy * vy)
            for e in range(e0, e1):
                num = offsets[e] - (normals[e, 0] * ox + normals[e, 1] * oy)
                if num >= 0.0:
                    continue  # not front-facing
                f = e + 1 if e + 1 < e1 else e0
                ax = vertices[e, 0]
                ay = vertices[e, 1]
                ex = vertices[f, 0] - ax
                ey = vertices[f, 1] - ay
                wx = ox - ax
                wy = oy - ay
                a = ang[e]
                b = a + _wrap(ang[f] - a)
                lo = a if a < b else b
                hi = b if a < b else a
                for shift in (-two_pi, 0.0, two_pi):
                    k_lo = int(math.floor((lo + shift - theta0) / dtheta)) - 1
                    k_hi = int(math.ceil((hi + shift - theta0) / dtheta)) + 1
                    if k_lo < 0:
                        k_lo = 0
                    if k_hi > n_rays - 1:
                        k_hi = n_rays - 1
                    for k in range(k_lo, k_hi + 1):
                        dx = hx * cos_t[k] - hy * sin_t[k]
                        dy = hx * sin_t[k] + hy * cos_t[k]
                        den = normals[e, 0] * dx + normals[e, 1] * dy
                        if den >= 0.0:
                            continue
                        t = num / den
                        if t > max_range or t >= out[i, k]:
                            continue
                        # Edge parameter of the hit point o + t d itself, so that t and s
                        # agree even when the ray is (nearly) along the edge's line, where
                        # num / den is 0 / 0 up to rounding.
                        s = ((wx + t * dx) * ex + (wy + t * dy) * ey) / (ex * ex + ey * ey)
                        if s < -tol or s > 1.0 + tol:
                            continue
                        out[i, k] = t


CHUNK_READINGS = 1 << 20
"""Readings (states x rays) the kernel fills per call of :func:`cast_rays` (8 MiB of output)."""


def cast_rays(scenario: Scenario, states: FloatArray, *, chunk: int | None = None) -> FloatArray:
    """Range readings of the sensor at each state.

    Parameters
    ----------
    scenario
        Supplies the sensor (rays, field of view, range) and the obstacles.
    states
        ``(n, 3)`` states ``(x [m], y [m], psi [rad])``; a single ``(3,)`` state is accepted.
    chunk
        States per kernel call (default: as many as make :data:`CHUNK_READINGS`
        readings, at least 1). The kernel works on one block of states at a time; the
        result does not depend on ``chunk`` (bit for bit).

    Returns
    -------
    ndarray
        ``(n, rays)`` ranges [m]; ``inf`` where a ray hits nothing within ``max_range``;
        0 on every ray of a state inside or on an obstacle.

    Examples
    --------
    >>> from uavcert.scenario import load_scenario
    >>> s = load_scenario("forest3")
    >>> r = cast_rays(s, [[4.0, 0.0, 0.0]])   # the square obstacle starts 3 m ahead
    >>> r.shape, float(r[0, 50])
    ((1, 101), 3.0)
    """
    s = np.ascontiguousarray(np.asarray(states, dtype=np.float64).reshape(-1, 3))
    theta = scenario.sensor.ray_angles
    n_rays = theta.shape[0]
    theta0 = float(theta[0])
    dtheta = float(theta[1] - theta[0]) if n_rays > 1 else 1.0
    normals, offsets, vertices, starts = pack_obstacles(scenario)
    cos_t, sin_t = np.cos(theta), np.sin(theta)
    step = max(1, CHUNK_READINGS // n_rays) if chunk is None else int(chunk)
    if step < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk}")
    out = np.empty((s.shape[0], n_rays))
    for a in range(0, s.shape[0], step):
        part = out[a:a + step]  # a contiguous block of rows: the kernel fills it in place
        part.fill(np.inf)
        _cast_kernel(
            s[a:a + step], theta0, dtheta, cos_t, sin_t,
            normals, offsets, vertices, starts, float(scenario.sensor.max_range), part,
        )
    return out


def _segment_meets_box(p0: tuple[float, float], p1: tuple[float, float], lo: FloatArray, hi: FloatArray) -> bool:
    """Whether the closed segment ``p0 p1`` meets the closed box ``[lo, hi]`` (Liang-Barsky clipping)."""
    t0, t1 = 0.0, 1.0
    for j in range(2):
        d = p1[j] - p0[j]
        for num, den in ((p0[j] - lo[j], -d), (hi[j] - p0[j], d)):
            # The part of the segment on the box's side of this face: den * t <= num.
            if den == 0.0:
                if num < 0.0:
                    return False
                continue
            t = num / den
            if den > 0.0:
                t1 = min(t1, t)
            else:
                t0 = max(t0, t)
            if t0 > t1:
                return False
    return True


def invariant_axes(scenario: Scenario) -> tuple[int, ...]:
    """The planar axes (0: x, 1: y) along which the true closed-loop field is invariant on the domain.

    Every reading of a ray from a state of the domain is decided by the obstacles' edges
    within ``max_range`` of the domain's x-y box: in the box grown by ``max_range``
    (and by each obstacle's ``position_uncertainty``). If every edge that meets that
    grown box is parallel to the y axis (its two vertices have the same x), moving a
    state along y changes no reading, so the field, which depends on the position only
    through the readings, does not depend on y: axis 1 is invariant. Likewise axis 0
    with edges parallel to x. An "infinite corridor" along y is invariant in y. The test
    is exact (float equality of the vertices) and conservative (a box, not the disc of
    each ray's reach). It assumes what every law of :mod:`uavcert.controller` does: the
    yaw rate depends on the position only through the readings (tested for each law).

    Examples
    --------
    >>> from uavcert.scenario import load_scenario
    >>> invariant_axes(load_scenario("corridor")), invariant_axes(load_scenario("forest3"))
    ((1,), ())
    """
    # A hair more than the range, so that rounding cannot put a reachable vertex outside.
    reach = float(scenario.sensor.max_range) * (1 + 1e-9) + 1e-9
    lo0 = np.array([scenario.domain.x[0], scenario.domain.y[0]], dtype=float)
    hi0 = np.array([scenario.domain.x[1], scenario.domain.y[1]], dtype=float)

    def seen_across(axis: int) -> bool:
        """Whether an edge not parallel to ``axis`` (unequal other coordinates) is in reach."""
        for o in scenario.obstacles:
            grow = reach + float(o.position_uncertainty)
            for a, b in zip(o.vertices, o.vertices[1:] + o.vertices[:1]):
                if a[1 - axis] != b[1 - axis] and _segment_meets_box(a, b, lo0 - grow, hi0 + grow):
                    return True
        return False

    return tuple(axis for axis in (0, 1) if not seen_across(axis))
