"""The reactive controller of the seed paper's Listing 1 (cross-product reading).

With ``g(r) = (1 - r/c3)^2 / (1 + (r/c3)^3)`` and ray angle ``theta_i`` from the heading
(positive to the left), ``cross(h, r_i) = sin(theta_i)`` and ``cross(G, h) = sin(psi - psi_G)``,
so the commanded yaw rate [rad/s] is

    u = -c2 sin(psi - psi_G) - c1 * sum_{i: ray i hits} sin(theta_i) g(r_i),

clipped to ``[-u_max, u_max]`` when ``u_max`` is set. An obstacle seen on the left gives
u < 0 (turn right); heading left of the goal gives u < 0. Rays that hit nothing (range
``inf``) are masked out explicitly: they contribute no force.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from uavcert.scenario import ControllerParams, Sensor

__all__ = ["range_weight", "reactive_yaw_rate"]

FloatArray = NDArray[np.float64]


def range_weight(ranges: FloatArray, c3: float) -> FloatArray:
    """The range weight ``g(r) = (1 - r/c3)^2 / (1 + (r/c3)^3)``; 0 where ``r`` is inf.

    Examples
    --------
    >>> range_weight(np.array([0.0, 6.0, np.inf]), c3=6.0).tolist()
    [1.0, 0.0, 0.0]
    """
    r = np.asarray(ranges, dtype=float)
    hit = np.isfinite(r)
    rho = np.where(hit, r, 0.0) / c3
    return np.where(hit, (1.0 - rho) ** 2 / (1.0 + rho**3), 0.0)


def reactive_yaw_rate(
    states: FloatArray, ranges: FloatArray, params: ControllerParams, sensor: Sensor
) -> FloatArray:
    """Yaw-rate command u [rad/s] of the reactive controller, batched over states.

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
    s = np.asarray(states, dtype=float).reshape(-1, 3)
    r = np.asarray(ranges, dtype=float).reshape(s.shape[0], -1)
    sin_theta = np.sin(sensor.ray_angles)
    push = range_weight(r, params.c3) @ sin_theta
    u = -params.c2 * np.sin(s[:, 2] - params.goal_heading) - params.c1 * push
    if params.u_max is not None:
        u = np.clip(u, -params.u_max, params.u_max)
    return u
