"""Figures of a region answer: the certified cells over the true loop's unsafe states.

:func:`plot_region` draws the positions certified at some heading (light green: the
projection of the cells onto the x-y plane, over 41 headings of the domain's range) and at
one heading (dark green), the states of that heading from which the true loop collides
(red, one run per grid point), the tubes' outlines (dotted blue: chains seeded beyond X0 by
the growth), the obstacles, X0 and true-loop runs from certified states.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from uavcert.cells import RegionVerification
from uavcert.figures import _pyplot, _save, draw_scene, legend_below, scene_handles
from uavcert.report import _unsafe_outside, true_outcome_slice
from uavcert.simulate import SimulateOptions, simulate

__all__ = ["plot_region"]


def plot_region(r: RegionVerification, path: str | Path, *, psi: float | None = None, grid: int = 81,
                runs: int = 40, mapper: Any = None) -> Path:
    """Write the region figure; ``psi`` [rad] defaults to the centre of X0's heading range.

    ``mapper``: where the true-loop runs of the slice go (see :func:`uavcert.report.true_outcome_slice`).
    """
    plt = _pyplot()
    sc = r.scenario
    heading = float(np.mean(sc.initial_set.psi)) if psi is None else float(psi)
    gx, gy, unsafe = true_outcome_slice(sc, heading, grid, SimulateOptions(exit_through_heading=False),
                                        mapper=mapper)
    states = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, heading)])
    cert = r.certified_mask(states).reshape(gx.shape)
    flat = np.zeros(gx.size, dtype=bool)
    for h in np.linspace(sc.domain.psi[0], sc.domain.psi[1], 41):
        flat |= r.certified_mask(np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, h)]))
    some = flat.reshape(gx.shape)
    span = (sc.domain.y[1] - sc.domain.y[0]) / (sc.domain.x[1] - sc.domain.x[0])
    fig, ax = plt.subplots(figsize=(6.4, float(np.clip(5.4 * span + 2.4, 4.0, 11.0))))
    from matplotlib.colors import ListedColormap

    ax.pcolormesh(gx, gy, np.where(unsafe, 1.0, np.nan), cmap=ListedColormap(["#f4a6a6"]), shading="auto",
                  zorder=0)
    ax.pcolormesh(gx, gy, np.where(some, 1.0, np.nan), cmap=ListedColormap(["#b9e4b9"]), shading="auto",
                  zorder=1)
    ax.pcolormesh(gx, gy, np.where(cert, 1.0, np.nan), cmap=ListedColormap(["#2e8b2e"]), shading="auto",
                  alpha=0.9, zorder=1)
    seeded = r.seeded
    for ch, seed in zip(r.chains, seeded, strict=True):
        for slab in ch.slabs:
            corners = slab.frame.to_s(np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0], [-1, -1, 0]], float))
            colour = ("tab:blue" if seed else "0.35") if ch.certified else "tab:red"
            dotted = seed and ch.certified  # as the legend: unproved tubes are solid red, seeded or not
            ax.plot(corners[:, 0], corners[:, 1], color=colour, lw=0.5, zorder=2, ls=":" if dotted else "-")
    draw_scene(ax, sc)
    from uavcert.region import sample_cells

    starts = sample_cells(sc, r.chains, runs, np.random.default_rng(3))
    if len(starts):
        res = simulate(sc, starts, SimulateOptions(exit_through_heading=False, record=True))
        assert res.trajectories is not None
        for tr in res.trajectories:
            ax.plot(tr[:, 0], tr[:, 1], color="k", lw=0.5, alpha=0.5, zorder=3)
    legend_below(ax, _region_handles(r, heading, some=bool(np.any(some & ~cert)), cert=bool(np.any(cert)),
                                     red=_unsafe_outside(sc, gx, gy, unsafe), runs=len(starts) > 0))
    lo, hi = r.coverage_interval
    proved = sum(c.certified for c in r.chains)
    grown = sum(seeded)
    seeds_proved = sum(c.certified for c, s in zip(r.chains, seeded, strict=True) if s)
    of_seeds = f" ({seeds_proved} of {grown} seeded beyond X0)" if grown else ""
    ax.set_title(f"{sc.name}: {r.status}, X0 coverage {r.coverage:.2f} [{lo:.2f}, {hi:.2f}], "
                 f"{r.options.method} method\n{proved} of {len(r.chains)} chains proved{of_seeds}", fontsize=10)
    return _save(fig, plt, path)


def _region_handles(r: RegionVerification, heading: float, *, some: bool, cert: bool, red: bool,
                    runs: bool) -> list[Any]:
    """The legend entries of :func:`plot_region`: only what the figure shows.

    ``some``: light green shows (certified at some heading but not at ``heading`` [rad]);
    ``cert``: dark green shows; ``red``: some colliding state lies outside the obstacles
    (else the entry says there is none); ``runs``: true-loop runs are drawn.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles: list[Any] = []
    if some:
        handles.append(Patch(color="#b9e4b9", label="certified at some heading"))
    if cert:
        handles.append(Patch(color="#2e8b2e", label=f"certified at psi = {heading:.2f} rad"))
    handles.append(Patch(color="#f4a6a6", label=f"true loop collides (psi = {heading:.2f} rad)" if red
                         else "true loop collides: nowhere outside the obstacles" if r.scenario.polygons
                         else "true loop collides: nowhere here"))
    kinds = {("proved" if ch.certified else "unproved", seed and ch.certified)
             for ch, seed in zip(r.chains, r.seeded, strict=True)}
    if ("proved", False) in kinds:
        handles.append(Patch(facecolor="none", edgecolor="0.35", label="tubes of proved chains"))
    if ("proved", True) in kinds:
        handles.append(Line2D([], [], color="tab:blue", lw=0.8, ls=":", label="tubes of chains seeded beyond X0"))
    if any(k == "unproved" for k, _ in kinds):
        handles.append(Patch(facecolor="none", edgecolor="tab:red", label="tubes of unproved chains"))
    if runs:
        handles.append(Line2D([], [], color="k", lw=0.5, label="true-loop runs from certified states"))
    return handles + scene_handles(r.scenario)
