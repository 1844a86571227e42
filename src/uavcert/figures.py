"""Drawing primitives shared by every figure, and the true closed loop's figure (the seed paper's Fig. 1).

matplotlib is imported inside the functions only (:func:`_pyplot`).

- :func:`draw_scene`, :func:`scene_handles`, :func:`label_obstacles`: obstacles (numbered),
  the initial set and the domain box, and their legend entries.
- :func:`legend_below`: a legend under the axes, clear of the x label.
- :func:`plot_simulation`, :func:`draw_simulation`: obstacles, aircraft with their rays
  drawn to the hit points, sample trajectories coloured by outcome.
- :func:`_save`: lay out, write the PNG and close the figure.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from uavcert.scenario import Scenario
from uavcert.sensing import cast_rays, ray_directions
from uavcert.simulate import Outcome, SimulationResult

FloatArray = NDArray[np.float64]

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

__all__ = ["plot_simulation", "draw_simulation", "draw_scene", "scene_handles", "label_obstacles", "legend_below"]

OUTCOME_COLOURS = {Outcome.EXITED: "tab:green", Outcome.COLLIDED: "tab:red", Outcome.HORIZON: "tab:gray"}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


OBSTACLE_FACE, OBSTACLE_EDGE = "#3b6fb6", "#1d3f73"
INITIAL_FACE, INITIAL_EDGE = "#7fd17f", "darkgreen"
LEGEND_FONTSIZE = 10  # [pt]


def draw_scene(ax: Axes, scenario: Scenario, *, initial_set: bool = True, domain: bool = True) -> None:
    """Draw obstacles (blue), the domain's x-y box (dashed) and the initial set (green) on ``ax``.

    :func:`scene_handles` gives the matching legend entries.
    """
    from matplotlib.patches import Polygon, Rectangle

    d = scenario.domain
    for poly in scenario.polygons:
        ax.add_patch(Polygon(poly.vertices, closed=True, facecolor=OBSTACLE_FACE, edgecolor=OBSTACLE_EDGE, alpha=0.9))
    if domain:
        ax.add_patch(
            Rectangle((d.x[0], d.y[0]), d.x[1] - d.x[0], d.y[1] - d.y[0], fill=False, ls="--", ec="0.4", lw=1)
        )
    if initial_set:
        x0 = scenario.initial_set
        ax.add_patch(
            Rectangle((x0.x[0], x0.y[0]), x0.x[1] - x0.x[0], x0.y[1] - x0.y[0], fc=INITIAL_FACE, ec=INITIAL_EDGE,
                      alpha=0.8)
        )
    ax.set_xlim(d.x[0] - 1, d.x[1] + 1)
    ax.set_ylim(d.y[0] - 1, d.y[1] + 1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def scene_handles(scenario: Scenario, *, initial_set: bool = True, domain: bool = True,
                  numbered: bool = False) -> list[Any]:
    """Legend entries for what :func:`draw_scene` draws (obstacles only when there are some).

    ``numbered``: the obstacles carry their index (:func:`label_obstacles`).
    """
    from matplotlib.patches import Patch

    handles: list[Any] = []
    if scenario.polygons:
        handles.append(Patch(fc=OBSTACLE_FACE, ec=OBSTACLE_EDGE, alpha=0.9,
                             label="obstacle (its number on it)" if numbered else "obstacle"))
    if initial_set:
        handles.append(Patch(fc=INITIAL_FACE, ec=INITIAL_EDGE, alpha=0.8, label="initial set X0"))
    if domain:
        handles.append(Patch(fill=False, ls="--", ec="0.4", lw=1, label="domain (x-y box)"))
    return handles


def _clip_to_box(vertices: FloatArray, lo: tuple[float, float], hi: tuple[float, float]) -> FloatArray:
    """The convex polygon ``vertices`` clipped to the box ``lo``-``hi`` (Sutherland-Hodgman; maybe empty)."""
    pts = [tuple(p) for p in np.asarray(vertices, dtype=float)]
    for axis in (0, 1):
        for bound, keep_below in ((lo[axis], False), (hi[axis], True)):
            def inside(p: tuple[float, ...], b: float = bound, below: bool = keep_below, k: int = axis) -> bool:
                return p[k] <= b if below else p[k] >= b

            out: list[tuple[float, ...]] = []
            for a, b in zip(pts, pts[1:] + pts[:1], strict=True):
                if inside(b):
                    if not inside(a):
                        out.append(_cross(a, b, axis, bound))
                    out.append(b)
                elif inside(a):
                    out.append(_cross(a, b, axis, bound))
            pts = out
            if not pts:
                return np.zeros((0, 2))
    return np.array(pts, dtype=float)


def _cross(a: tuple[float, ...], b: tuple[float, ...], axis: int, bound: float) -> tuple[float, ...]:
    t = (bound - a[axis]) / (b[axis] - a[axis])
    return (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))


def _centroid(pts: FloatArray) -> FloatArray:
    """Area centroid of a polygon (the mean of its vertices when it is degenerate)."""
    x, y = pts[:, 0], pts[:, 1]
    cross = x * np.roll(y, -1) - np.roll(x, -1) * y
    area = cross.sum() / 2
    if abs(area) < 1e-12:
        return np.asarray(pts.mean(axis=0), dtype=float)
    return np.array([((x + np.roll(x, -1)) * cross).sum(), ((y + np.roll(y, -1)) * cross).sum()]) / (6 * area)


def label_obstacles(ax: Axes, scenario: Scenario) -> list[Any]:
    """Write each obstacle's index at the centroid of its part inside the axes' limits (white, bold).

    Returns the text artists (clipped to the axes, on a dark disc so that lines crossing them
    leave them readable); an obstacle wholly outside the limits gets none.
    """
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    lo, hi = (min(x0, x1), min(y0, y1)), (max(x0, x1), max(y0, y1))
    texts = []
    for i, poly in enumerate(scenario.polygons):
        seen = _clip_to_box(poly.vertices, lo, hi)
        if len(seen) < 3:
            continue
        cx, cy = _centroid(seen)
        texts.append(ax.text(cx, cy, str(i), color="w", ha="center", va="center", fontsize=11, weight="bold",
                             clip_on=True, zorder=6,
                             bbox={"boxstyle": "circle,pad=0.2", "fc": OBSTACLE_EDGE, "ec": "w", "lw": 0.8}))
    return texts


def legend_below(ax: Axes, handles: list[Any], *, ncol: int = 2, fontsize: float = LEGEND_FONTSIZE) -> Any:
    """Put the legend of ``handles`` under the axes, below the x tick labels and the x label."""
    from matplotlib import rcParams
    from matplotlib.transforms import ScaledTranslation

    # tick, its pad, the tick labels, the label's pad and the label, in points, and a margin
    tick = float(rcParams["xtick.major.size"]) + float(rcParams["xtick.major.pad"])
    text = ax.xaxis.get_label().get_fontsize()
    ticks = max((t.get_fontsize() for t in ax.get_xticklabels()), default=text)
    gap = tick + float(ticks) + float(rcParams["axes.labelpad"]) + float(text) + 6.0
    below = ax.transAxes + ScaledTranslation(0.0, -gap / 72.0, ax.figure.dpi_scale_trans)
    return ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, 0.0), bbox_transform=below,
                     ncol=ncol, fontsize=fontsize, frameon=False)


def _draw_aircraft(ax: Axes, scenario: Scenario, state: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Draw the aircraft at ``state`` and its rays; return whether (some ray hits, some ray misses)."""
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
    return np.array([hit.any(), (~hit).any()])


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
    draw_simulation(ax, scenario, result, aircraft=aircraft)
    ax.set_title(title or f"{scenario.name}: true closed loop ({scenario.sensor.rays} rays)")
    return _save(fig, plt, path, dpi=130)


def draw_simulation(
    ax: Axes, scenario: Scenario, result: SimulationResult, *, aircraft: NDArray[np.float64] | None = None
) -> None:
    """Draw :func:`plot_simulation`'s scene, runs, aircraft and legend on ``ax``.

    The legend names what is drawn only: each outcome that some drawn run has, with its
    count, the aircraft and their rays when there are some, the collision points when a
    drawn run collides, and the scene (:func:`scene_handles`).
    """
    draw_scene(ax, scenario)
    traj = result.trajectories
    drawn: dict[Outcome, int] = {}
    hits = np.zeros((0, 2))
    if traj is not None:
        for i in range(traj.shape[0]):
            t = traj[i]
            t = t[np.isfinite(t[:, 0])]
            outcome = Outcome(int(result.outcome[i]))
            drawn[outcome] = drawn.get(outcome, 0) + 1
            ax.plot(t[:, 0], t[:, 1], color=OUTCOME_COLOURS[outcome], lw=0.9, alpha=0.8)
        hits = result.hit_point[np.isfinite(result.hit_point[:, 0])]
        ax.plot(hits[:, 0], hits[:, 1], "x", color="darkred", ms=6, mew=1.5, zorder=6)
    if aircraft is None and traj is not None and traj.shape[0] > 0:
        picks = []
        for i, k in zip(range(min(3, traj.shape[0])), (0.15, 0.45, 0.7), strict=False):
            t = traj[i][np.isfinite(traj[i][:, 0])]
            picks.append(t[int(k * (len(t) - 1))])
        aircraft = np.array(picks)
    states = np.zeros((0, 3)) if aircraft is None else np.asarray(aircraft, dtype=float).reshape(-1, 3)
    rays = np.zeros(2, dtype=bool)  # some ray hits, some ray misses
    for st in states:
        rays |= _draw_aircraft(ax, scenario, st)
    from matplotlib.lines import Line2D

    handles: list[Any] = [Line2D([], [], color=OUTCOME_COLOURS[o], label=f"{o.name.lower()} ({drawn[o]} runs drawn)")
                          for o in OUTCOME_COLOURS if drawn.get(o)]
    if len(hits):
        handles.append(Line2D([], [], ls="none", marker="x", color="darkred", ms=6, mew=1.5, label="collision point"))
    if len(states):
        handles.append(Line2D([], [], ls="none", marker="^", color="k", ms=9, label="aircraft (tip: heading)"))
    if rays[0]:
        handles.append(Line2D([], [], color="tab:orange", lw=0.8, marker=".", mfc="tab:red", mec="tab:red", ms=4,
                              label="ray hitting an obstacle (red dot)"))
    if rays[1]:
        handles.append(Line2D([], [], color="0.75", lw=0.8,
                              label=f"ray, nothing within {scenario.sensor.max_range:g} m"))
    handles += scene_handles(scenario)
    legend_below(ax, handles)


def _save(fig: Any, plt: Any, path: str | Path, dpi: int = 120) -> Path:
    """Lay out, write the PNG (parent folders created) and close the figure.

    The layout runs twice: with equal-aspect axes and a legend under them (:func:`legend_below`)
    one pass can leave the legend's last rows off the bottom of the figure.
    """
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.tight_layout()
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out
