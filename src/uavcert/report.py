"""Figures and the HTML report. matplotlib is imported inside the functions only.

- :func:`plot_simulation`: the seed paper's Fig. 1 style (obstacles, aircraft with
  their whiskers drawn to the hit points, sample trajectories coloured by outcome).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from uavcert.scenario import Scenario
from uavcert.sensing import cast_rays, ray_directions
from uavcert.simulate import Outcome, SimulationResult

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

__all__ = ["plot_simulation", "draw_scene"]

OUTCOME_COLOURS = {Outcome.EXITED: "tab:green", Outcome.COLLIDED: "tab:red", Outcome.HORIZON: "tab:gray"}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def draw_scene(ax: Axes, scenario: Scenario, *, initial_set: bool = True, domain: bool = True) -> None:
    """Draw obstacles (blue), the domain's x-y box (dashed) and the initial set (green) on ``ax``."""
    from matplotlib.patches import Polygon, Rectangle

    d = scenario.domain
    for poly in scenario.polygons:
        ax.add_patch(Polygon(poly.vertices, closed=True, facecolor="#3b6fb6", edgecolor="#1d3f73", alpha=0.9))
    if domain:
        ax.add_patch(
            Rectangle((d.x[0], d.y[0]), d.x[1] - d.x[0], d.y[1] - d.y[0], fill=False, ls="--", ec="0.4", lw=1)
        )
    if initial_set:
        x0 = scenario.initial_set
        ax.add_patch(
            Rectangle((x0.x[0], x0.y[0]), x0.x[1] - x0.x[0], x0.y[1] - x0.y[0], fc="#7fd17f", ec="darkgreen", alpha=0.8)
        )
    ax.set_xlim(d.x[0] - 1, d.x[1] + 1)
    ax.set_ylim(d.y[0] - 1, d.y[1] + 1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def _draw_aircraft(ax: Axes, scenario: Scenario, state: NDArray[np.float64]) -> None:
    ranges = cast_rays(scenario, state[None])[0]
    dirs = ray_directions(scenario, state[None])[0]
    hit = np.isfinite(ranges)
    length = np.where(hit, ranges, scenario.sensor.max_range)
    ends = state[None, :2] + dirs * length[:, None]
    for k in range(ranges.size):
        ax.plot(
            [state[0], ends[k, 0]], [state[1], ends[k, 1]],
            color="tab:orange" if hit[k] else "0.75", lw=0.5, alpha=0.9 if hit[k] else 0.5, zorder=3,
        )
    ax.plot(ends[hit, 0], ends[hit, 1], ".", color="tab:red", ms=2, zorder=4)
    h = np.array([-np.sin(state[2]), np.cos(state[2])])
    side = np.array([h[1], -h[0]])
    tri = np.array([state[:2] + 0.9 * h, state[:2] - 0.5 * h + 0.45 * side, state[:2] - 0.5 * h - 0.45 * side])
    from matplotlib.patches import Polygon

    ax.add_patch(Polygon(tri, closed=True, fc="k", ec="k", zorder=5))


def plot_simulation(
    scenario: Scenario,
    result: SimulationResult,
    path: str | Path,
    *,
    aircraft: NDArray[np.float64] | None = None,
    title: str | None = None,
) -> Path:
    """Write a Fig. 1-style PNG: obstacles, whiskers of a few aircraft, trajectories by outcome.

    Parameters
    ----------
    scenario
        The scenario drawn.
    result
        A simulation recorded with ``SimulateOptions(record=True)``.
    path
        PNG file to write.
    aircraft
        ``(m, 3)`` states at which to draw the aircraft and its rays (default: three
        states from the recorded trajectories).
    title
        Figure title.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 9))
    draw_scene(ax, scenario)
    traj = result.trajectories
    if traj is not None:
        for i in range(traj.shape[0]):
            t = traj[i]
            t = t[np.isfinite(t[:, 0])]
            ax.plot(t[:, 0], t[:, 1], color=OUTCOME_COLOURS[Outcome(int(result.outcome[i]))], lw=0.9, alpha=0.8)
        hits = result.hit_point[np.isfinite(result.hit_point[:, 0])]
        ax.plot(hits[:, 0], hits[:, 1], "x", color="darkred", ms=6, mew=1.5, zorder=6)
    if aircraft is None and traj is not None and traj.shape[0] > 0:
        picks = []
        for i, k in zip(range(min(3, traj.shape[0])), (0.15, 0.45, 0.7), strict=False):
            t = traj[i][np.isfinite(traj[i][:, 0])]
            picks.append(t[int(k * (len(t) - 1))])
        aircraft = np.array(picks)
    if aircraft is not None:
        for st in np.asarray(aircraft, dtype=float).reshape(-1, 3):
            _draw_aircraft(ax, scenario, st)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=c, label=o.name.lower()) for o, c in OUTCOME_COLOURS.items()]
    handles.append(Line2D([], [], color="tab:orange", lw=0.8, label="ray (hit)"))
    ax.legend(handles=handles, loc="lower right", fontsize=8, framealpha=0.9)
    ax.set_title(title or f"{scenario.name}: true closed loop ({scenario.sensor.rays} rays)")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out
