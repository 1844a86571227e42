"""Reactive yaw-rate laws behind one small interface, selected by ``[controller] kind``.

Every law maps states ``(n, 3)`` and sensor ranges ``(n, rays)`` [m] (``inf`` = no hit,
masked explicitly) to a yaw-rate command ``u`` ``(n,)`` [rad/s], with named gains (the
kind's gains are listed in :data:`uavcert.gains.CONTROLLER_GAINS`). ``theta_i`` is the
angle of ray i from the heading, positive to the left. Every law has the same goal term
``-c2 sin(psi - psi_G)`` and the same optional saturation (u clipped to ``[-u_max, u_max]``),
so a comparison between kinds is a comparison of their obstacle terms. Every law turns
away from an obstacle seen on the left (u < 0, turn right) and is odd under the x mirror
(x -> -x, psi -> -psi, theta -> -theta): the mirrored scene gets -u.

``reactive`` (the seed paper's Listing 1, its cross products read as the scalar 2-D cross
product ``cross(a, b) = a_x b_y - a_y b_x`` of unit vectors: ``h = (-sin psi, cos psi)``
the heading, ``r_i`` ray i's direction, ``G`` the goal heading's). With
``g(r) = (1 - r/c3)^2 / (1 + (r/c3)^3)``, ``cross(h, r_i) = sin(theta_i)`` and
``cross(G, h) = sin(psi - psi_G)``::

    u = -c2 sin(psi - psi_G) - c1 * sum_{i: ray i hits} sin(theta_i) g(r_i)

``nearest`` (repulsion from the nearest detected obstacle point, the steering form of a
potential-field law, Khatib 1986). With ``r* = min_i r_i`` over the rays that hit and
``s* = mean of sin(theta_i)`` over the rays at that minimum (ties averaged, so that the
law stays exactly odd under the mirror)::

    u = -c2 sin(psi - psi_G) - k * s* * max(0, 1 - r*/d0)^2

``optical_flow`` (balance of the translational optical flow between the left and right
halves of the field of view, the bee-centring strategy of Srinivasan et al. 1991). For
constant speed v a static point at range r seen at angle theta has flow
``w = v sin(theta) / r`` [rad/s]; with ``F_L = (1/N) sum_{theta_i > 0} |w_i|``,
``F_R = (1/N) sum_{theta_i < 0} |w_i|`` over the N rays (no hit: no flow) and ranges below
``d_min`` counted as ``d_min``::

    u = -c2 sin(psi - psi_G) - k (F_L - F_R)
      = -c2 sin(psi - psi_G) - (k / N) sum_{i: ray i hits} v sin(theta_i) / max(r_i, d_min)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from uavcert.gains import CONTROLLER_GAINS, ControllerParams
from uavcert.scenario import Sensor

__all__ = [
    "ControlLaw",
    "CONTROL_LAWS",
    "range_weight",
    "reactive_yaw_rate",
    "nearest_yaw_rate",
    "optical_flow_yaw_rate",
    "yaw_rate",
]

FloatArray = NDArray[np.float64]

YawRateFn = Callable[[FloatArray, FloatArray, ControllerParams, Sensor, float], FloatArray]


def _prepare(states: FloatArray, ranges: FloatArray) -> tuple[FloatArray, FloatArray]:
    s = np.asarray(states, dtype=float).reshape(-1, 3)
    r = np.asarray(ranges, dtype=float).reshape(s.shape[0], -1)
    return s, r


def _goal_and_saturation(s: FloatArray, obstacle_term: FloatArray, params: ControllerParams) -> FloatArray:
    u = -params.c2 * np.sin(s[:, 2] - params.goal_heading) - obstacle_term
    if params.u_max is not None:
        u = np.clip(u, -params.u_max, params.u_max)
    return u


def range_weight(ranges: FloatArray, c3: float) -> FloatArray:
    """The range weight ``g(r) = (1 - r/c3)^2 / (1 + (r/c3)^3)``; 0 where ``r`` is inf.

    Examples
    --------
    >>> range_weight(np.array([0.0, 6.0, np.inf]), c3=6.0).tolist()
    [1.0, 0.0, 0.0]
    """
    r = np.asarray(ranges, dtype=float)
    hit = np.isfinite(r)
    out = np.zeros(r.shape)
    # Only the rays that hit (in forests about a fifth): the same arithmetic on fewer numbers.
    rho = r[hit] / c3
    out[hit] = (1.0 - rho) ** 2 / (1.0 + rho**3)
    return out


def reactive_yaw_rate(
    states: FloatArray, ranges: FloatArray, params: ControllerParams, sensor: Sensor
) -> FloatArray:
    """Yaw-rate command u [rad/s] of the reactive controller, batched over states.

    ``u = -c2 sin(psi - psi_G) - c1 sum_{hits} sin(theta_i) g(r_i)``, clipped to
    ``[-u_max, u_max]`` when ``u_max`` is set.

    Parameters
    ----------
    states
        ``(n, 3)`` states ``(x [m], y [m], psi [rad])``.
    ranges
        ``(n, rays)`` sensor readings [m], ``inf`` for no hit.
    params
        Gains ``c1, c2, c3``, goal heading and optional saturation ``u_max``.
    sensor
        Gives the ray angles.

    Returns
    -------
    ndarray
        ``(n,)`` yaw rates [rad/s].

    Examples
    --------
    One ray straight ahead pushes nothing (sin 0 = 0); heading 0.1 rad left of the goal:

    >>> p = ControllerParams(c1=1.0, c2=2.0, c3=6.0)
    >>> s = Sensor(rays=1, fov_deg=10.0)
    >>> float(reactive_yaw_rate(np.array([[0, 0, 0.1]]), np.array([[3.0]]), p, s)[0]) == -2 * float(np.sin(0.1))
    True
    """
    s, r = _prepare(states, ranges)
    push = range_weight(r, params.c3) @ np.sin(sensor.ray_angles)
    return _goal_and_saturation(s, params.c1 * push, params)


def nearest_yaw_rate(
    states: FloatArray, ranges: FloatArray, params: ControllerParams, sensor: Sensor
) -> FloatArray:
    """Yaw rate [rad/s] of the nearest-obstacle repulsion law, batched over states.

    ``u = -c2 sin(psi - psi_G) - k s* max(0, 1 - r*/d0)^2`` with ``r*`` the smallest
    range among the rays that hit and ``s*`` the mean of ``sin(theta_i)`` over the rays
    within ``1e-9 (1 + r*)`` of it. No ray hits: only the goal term.

    Parameters
    ----------
    states, ranges
        ``(n, 3)`` states and ``(n, rays)`` ranges [m] (``inf`` = no hit).
    params
        Kind ``"nearest"``: gains ``c2, k, d0``, goal heading, optional ``u_max``.
    sensor
        Gives the ray angles.

    Returns
    -------
    ndarray
        ``(n,)`` yaw rates [rad/s].

    Examples
    --------
    The nearest hit is 3 m away at +45 degrees (left), so turn right:
    ``-2 sin(45 deg) (1 - 3/6)^2 = -0.3536``.

    >>> p = ControllerParams.from_gains("nearest", {"c2": 0.0, "k": 2.0, "d0": 6.0})
    >>> s = Sensor(rays=3, fov_deg=90.0)
    >>> round(float(nearest_yaw_rate(np.zeros((1, 3)), np.array([[5.0, np.inf, 3.0]]), p, s)[0]), 4)
    -0.3536
    """
    s, r = _prepare(states, ranges)
    k, d0 = params.gain("k"), params.gain("d0")
    hit = np.isfinite(r)
    any_hit = hit.any(axis=1)
    r_star = np.where(any_hit, np.min(np.where(hit, r, np.inf), axis=1), np.inf)
    ties = hit & (r <= (r_star + 1e-9 * (1.0 + np.where(any_hit, r_star, 0.0)))[:, None])
    n_ties = np.maximum(ties.sum(axis=1), 1)
    s_star = (ties * np.sin(sensor.ray_angles)).sum(axis=1) / n_ties
    weight = np.where(any_hit, np.maximum(0.0, 1.0 - np.where(any_hit, r_star, 0.0) / d0) ** 2, 0.0)
    return _goal_and_saturation(s, k * s_star * weight, params)


def optical_flow_yaw_rate(
    states: FloatArray, ranges: FloatArray, params: ControllerParams, sensor: Sensor, speed: float
) -> FloatArray:
    """Yaw rate [rad/s] of the optical-flow balance law, batched over states.

    ``u = -c2 sin(psi - psi_G) - k (F_L - F_R)``, where ``F_L`` (``F_R``) is the mean
    over all N rays of the flow magnitude ``v |sin theta_i| / max(r_i, d_min)`` of the
    rays on the left (right) that hit.

    Parameters
    ----------
    states, ranges
        ``(n, 3)`` states and ``(n, rays)`` ranges [m] (``inf`` = no hit).
    params
        Kind ``"optical_flow"``: gains ``c2, k, d_min``, goal heading, optional ``u_max``.
    sensor
        Gives the ray angles.
    speed
        Forward speed v [m/s].

    Returns
    -------
    ndarray
        ``(n,)`` yaw rates [rad/s].

    Examples
    --------
    Three rays; the left one (+45 deg) sees a point 5 m away at v = 10 m/s:
    ``F_L = 10 sin(45 deg) / 5 / 3 = 0.4714``, ``F_R = 0``, so ``u = -2 * 0.4714``.

    >>> p = ControllerParams.from_gains("optical_flow", {"c2": 0.0, "k": 2.0})
    >>> s = Sensor(rays=3, fov_deg=90.0)
    >>> u = optical_flow_yaw_rate(np.zeros((1, 3)), np.array([[np.inf, np.inf, 5.0]]), p, s, speed=10.0)
    >>> round(float(u[0]), 4)
    -0.9428
    """
    s, r = _prepare(states, ranges)
    k, d_min = params.gain("k"), params.gain("d_min")
    hit = np.isfinite(r)
    nearness = np.where(hit, 1.0 / np.maximum(np.where(hit, r, 1.0), d_min), 0.0)
    flow = speed * nearness * np.sin(sensor.ray_angles)  # signed: > 0 on the left
    difference = flow.sum(axis=1) / r.shape[1]  # F_L - F_R
    return _goal_and_saturation(s, k * difference, params)


@dataclass(frozen=True)
class ControlLaw:
    """One controller kind: its name, its equation and its yaw-rate function.

    ``fn(states (n, 3), ranges (n, rays), params, sensor, speed) -> u (n,)`` [rad/s].
    """

    kind: str
    equation: str
    fn: YawRateFn


CONTROL_LAWS: dict[str, ControlLaw] = {
    "reactive": ControlLaw(
        "reactive",
        "u = -c2 sin(psi - psi_G) - c1 sum_i sin(theta_i) g(r_i), g(r) = (1 - r/c3)^2 / (1 + (r/c3)^3)",
        lambda s, r, p, sen, v: reactive_yaw_rate(s, r, p, sen),
    ),
    "nearest": ControlLaw(
        "nearest",
        "u = -c2 sin(psi - psi_G) - k sin(theta*) max(0, 1 - r*/d0)^2, r* = nearest hit",
        lambda s, r, p, sen, v: nearest_yaw_rate(s, r, p, sen),
    ),
    "optical_flow": ControlLaw(
        "optical_flow",
        "u = -c2 sin(psi - psi_G) - (k/N) sum_i v sin(theta_i) / max(r_i, d_min)",
        optical_flow_yaw_rate,
    ),
}
"""Every controller kind; the keys are those of :data:`uavcert.gains.CONTROLLER_GAINS`."""

assert set(CONTROL_LAWS) == set(CONTROLLER_GAINS), "every controller kind needs a law and a gain list"


def yaw_rate(
    states: FloatArray, ranges: FloatArray, params: ControllerParams, sensor: Sensor, speed: float
) -> FloatArray:
    """The yaw-rate command [rad/s] of the law ``params.kind``, batched over states.

    Parameters
    ----------
    states, ranges
        ``(n, 3)`` states and ``(n, rays)`` ranges [m] (``inf`` = no hit).
    params
        The controller (kind, gains, goal heading, saturation).
    sensor
        Gives the ray angles.
    speed
        Forward speed v [m/s] (used by ``optical_flow``).

    Examples
    --------
    >>> p = ControllerParams.from_gains("optical_flow", {"c2": 1.0})
    >>> float(yaw_rate(np.array([[0.0, 0.0, 0.3]]), np.full((1, 3), np.inf), p, Sensor(rays=3), 10.0)[0])
    -0.29552020666133955
    """
    return CONTROL_LAWS[params.kind].fn(states, ranges, params, sensor, speed)
