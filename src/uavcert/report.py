"""Figures of a verification and the HTML report. matplotlib is imported inside the functions only.

The seed paper's Fig. 1 (the true closed loop) and the drawing primitives are in
:mod:`uavcert.figures`.

- :func:`plot_field_comparison`: Fig. 2, true vs fitted field on the psi = 0 slice.
- :func:`plot_level_sets`: Fig. 3 / 4, zero-level sets of each B_i and of max_i B_i.
- :func:`plot_level_set_field`: Fig. 5, the psi-x plane at one y with the field along
  the zero-level set.
- :func:`plot_fit_quality`: Fig. 6, psi' true, fitted and their difference, and the
  error by distance to the nearest obstacle.
- :func:`write_report`: all of these and ``report.html`` for a verification.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uavcert.figures import (
    _pyplot,
    _save,
    draw_scene,
    label_obstacles,
    legend_below,
    scene_handles,
)
from uavcert.model import sparse_names
from uavcert.options import true_loop_options
from uavcert.results import Verification, certified_value
from uavcert.scenario import Scenario
from uavcert.simulate import (
    Outcome,
    SimulateOptions,
    closed_loop_field,
    in_any_obstacle,
    simulate,
)

FloatArray = NDArray[np.float64]

__all__ = [
    "plot_field_comparison",
    "plot_level_sets",
    "true_outcome_slice",
    "plot_level_set_field",
    "plot_fit_quality",
    "write_report",
]

def _slice_grid(scenario: Scenario, n: int, psi: float = 0.0) -> tuple[FloatArray, FloatArray, FloatArray]:
    d = scenario.domain
    xs = np.linspace(d.x[0], d.x[1], n)
    ys = np.linspace(d.y[0], d.y[1], int(n * (d.y[1] - d.y[0]) / (d.x[1] - d.x[0])) + 1)
    gx, gy = np.meshgrid(xs, ys)
    states = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, psi)], axis=1)
    return gx, gy, states


def _forward_displacement(field: FloatArray, psi: FloatArray, speed: float, tau: float) -> FloatArray:
    """Displacement after ``tau`` seconds with psi' held constant (the Fig. 2 trick) [m]."""
    w = field[:, 2]
    small = np.abs(w * tau) < 1e-9
    safe_w = np.where(small, 1.0, w)
    # x' = -v sin(psi + w t), y' = v cos(psi + w t), integrated from 0 to tau.
    dx = np.where(small, -speed * np.sin(psi) * tau, speed * (np.cos(psi + w * tau) - np.cos(psi)) / safe_w)
    dy = np.where(small, speed * np.cos(psi) * tau, speed * (np.sin(psi + w * tau) - np.sin(psi)) / safe_w)
    return np.stack([dx, dy], axis=1)


def plot_field_comparison(v: Verification, path: str | Path, *, grid: int = 17, tau: float = 0.1) -> Path:
    """Fig. 2: true (wide grey, underneath) and fitted (thin red) field on the psi = 0 slice.

    At psi = 0 every arrow of ``(x', y')`` would point straight up, so (as in the paper)
    each arrow is the displacement after ``tau`` seconds with psi' held at its value at
    the sample point.
    """
    plt = _pyplot()
    sc = v.scenario
    _, _, states = _slice_grid(sc, grid)
    states = states[~in_any_obstacle(sc, states)]
    true_d = _forward_displacement(closed_loop_field(sc, states), states[:, 2], sc.aircraft.speed, tau)
    model_d = _forward_displacement(v.model.field(states), states[:, 2], sc.aircraft.speed, tau)
    fig, ax = plt.subplots(figsize=(7, 9))
    draw_scene(ax, sc)
    kw = {"angles": "xy", "scale_units": "xy", "scale": 1.0}
    # the true arrows wide and pale underneath, so that they show where the fitted ones cover them
    ax.quiver(states[:, 0], states[:, 1], true_d[:, 0], true_d[:, 1], color="0.35", alpha=0.45, width=0.007,
              label="true (wide, underneath)", zorder=3, **kw)
    ax.quiver(states[:, 0], states[:, 1], model_d[:, 0], model_d[:, 1], color="tab:red", width=0.0022,
              label="fitted p/q", zorder=4, **kw)
    ax.legend(loc="lower right", framealpha=0.9)
    ax.set_title(f"{sc.name}: true vs fitted field at psi = 0 ({tau:g} s forward, psi' held)")
    return _save(fig, plt, path)


LEVEL_COLOURS = ("tab:cyan", "tab:green", "tab:purple", "tab:orange", "tab:pink", "tab:olive", "tab:brown")
UNSAFE_GREY = "#b0b0b0"
CERTIFIED_YELLOW = "#ffe08a"


def _outcomes(job: tuple[Scenario, FloatArray, SimulateOptions | None]) -> NDArray[np.int64]:
    """The true-loop outcome of each state (a picklable job for a mapper)."""
    scenario, states, options = job
    return np.asarray(simulate(scenario, states, options).outcome)


def true_outcome_slice(
    scenario: Scenario, psi: float = 0.0, grid: int = 81, options: SimulateOptions | None = None,
    *, mapper: Any = None,
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Which states of the slice at heading ``psi`` [rad] are truly unsafe: one true-loop run per grid point.

    Returns ``(gx, gy, unsafe)``: the grid [m] (``grid`` points across x, as many per metre
    along y) and a mask of the states that start inside an obstacle or whose ray-casting
    trajectory collides or is still in the domain at the horizon (the complement of the
    empirical safe set of :func:`uavcert.simulate.estimate_safe_fraction`, on a grid).
    ``mapper`` (``map``-like, results in order, e.g. :func:`uavcert.campaign.process_map`):
    the runs go to it in two halves; the answer is the same (the runs are independent).
    """
    gx, gy, states = _slice_grid(scenario, grid, psi)
    if mapper is None:
        outcome = _outcomes((scenario, states, options))
    else:
        halves = [h for h in np.array_split(states, 2) if len(h)]
        outcome = np.concatenate(list(mapper(_outcomes, [(scenario, h, options) for h in halves])))
    unsafe = (outcome != Outcome.EXITED) | in_any_obstacle(scenario, states[:, :2])
    return gx, gy, unsafe.reshape(gx.shape)


def plot_level_sets(
    v: Verification,
    path: str | Path,
    *,
    psi: float = 0.0,
    grid: int = 241,
    others: Verification | None = None,
    labels: tuple[str, str] | None = None,
    truth_grid: int = 81,
) -> Path:
    """Fig. 3 / 4: zero-level sets of each B_i (colours) and of max_i B_i (black) at ``psi``.

    The certified set ``{max_i B_i <= 0}`` is shaded yellow. Behind it, grey marks the
    states of the slice that are truly unsafe (:func:`true_outcome_slice` with
    ``truth_grid`` points across x; 0 skips it), so the figure shows how much of the truly
    safe set (white) the certificate covers. With ``others``, a second verification is
    drawn beside it (for side-by-side comparisons).
    """
    plt = _pyplot()
    items = [v] if others is None else [v, others]
    fig, axes = plt.subplots(1, len(items), figsize=(7 * len(items), 9), squeeze=False)
    names = labels or tuple("" for _ in items)
    truth: dict[tuple[str, bool], tuple[FloatArray, FloatArray, NDArray[np.bool_]]] = {}
    for ax, ver, label in zip(axes[0], items, names, strict=False):
        sc = ver.scenario
        gx, gy, states = _slice_grid(sc, grid, psi)
        z = ver.model.normalization.to_z(states)
        if truth_grid:
            sim = true_loop_options(ver.options)
            key = (sc.name, sim.exit_through_heading)
            if key not in truth:
                truth[key] = true_outcome_slice(sc, psi, truth_grid, sim)
            tx, ty, unsafe = truth[key]
            ax.contourf(tx, ty, unsafe.astype(float), levels=[0.5, 1.5], colors=[UNSAFE_GREY], alpha=0.8)
        draw_scene(ax, sc)
        label_obstacles(ax, sc)
        found = [(o.id.index, o.solution.barrier) for o in ver.obstacles if o.solution.barrier is not None]
        for i, b in found:
            ax.contour(gx, gy, b.evaluate(z).reshape(gx.shape), levels=[0.0],
                       colors=[LEVEL_COLOURS[i % len(LEVEL_COLOURS)]], linewidths=1.2)
        certified = bool(ver.barriers) and all(b is not None for b in ver.barriers)
        if certified:
            # max over every barrier that defines the certified set (heading guards included)
            bmax = certified_value(ver.barriers, ver.model.normalization, states).reshape(gx.shape)
            ax.contourf(gx, gy, bmax, levels=[-np.inf, 0.0], colors=[CERTIFIED_YELLOW], alpha=0.5)
            ax.contour(gx, gy, bmax, levels=[0.0], colors=["k"], linewidths=2.0)
        grey = _unsafe_outside(sc, tx, ty, unsafe) if truth_grid else None
        _level_legend(ax, [i for i, _ in found], certified, grey, scene=sc)
        ax.set_title(f"{sc.name}{f' ({label})' if label else ''}: {ver.status.name.lower()}, "
                     f"certified {ver.certified_fraction:.1%} of domain\nslice psi = {psi:g} rad")
    return _save(fig, plt, path)


def _unsafe_outside(sc: Scenario, tx: FloatArray, ty: FloatArray, unsafe: NDArray[np.bool_]) -> bool:
    """Whether some truly unsafe state of the slice (grid ``tx``, ``ty`` [m]) lies outside the obstacles.

    Inside them the grey is hidden under the obstacles' fill.
    """
    return bool(np.any(unsafe.ravel() & ~in_any_obstacle(sc, np.stack([tx.ravel(), ty.ravel()], axis=1))))


def _level_legend(ax: Any, obstacles: list[int], certified: bool, grey: bool | None,
                  scene: Scenario | None = None) -> None:
    """The legend of :func:`plot_level_sets`, below the axes: what each colour is, in this slice.

    ``grey``: whether the slice has truly unsafe states (None: the true loop was not run).
    ``scene``: the scenario drawn by :func:`draw_scene` with numbered obstacles (its entries last).
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles: list[Any] = [Line2D([], [], color=LEVEL_COLOURS[i % len(LEVEL_COLOURS)], lw=1.2,
                                 label=f"B_{i} = 0 (obstacle {i})") for i in obstacles]
    if certified:
        handles += [Line2D([], [], color="k", lw=2.0, label="max_i B_i = 0"),
                    Patch(color=CERTIFIED_YELLOW, alpha=0.5, label="certified (max_i B_i <= 0)")]
    if grey is not None:
        handles.append(Patch(color=UNSAFE_GREY, alpha=0.8, label="true loop unsafe" if grey
                             else "true loop unsafe: none outside the obstacles here"))
    if scene is not None:
        handles += scene_handles(scene, numbered=True)
    if handles:
        legend_below(ax, handles)


def plot_level_set_field(v: Verification, path: str | Path, *, y: float | None = None, grid: int = 201) -> Path:
    """Fig. 5: the psi-x plane at one ``y`` [m]: zero-level set of max_i B_i and the model field on it."""
    plt = _pyplot()
    sc = v.scenario
    d = sc.domain
    y0 = float(np.mean(sc.initial_set.y)) if y is None else float(y)
    xs = np.linspace(d.x[0], d.x[1], grid)
    ps = np.linspace(d.psi[0], d.psi[1], grid)
    gx, gp = np.meshgrid(xs, ps)
    states = np.stack([gx.ravel(), np.full(gx.size, y0), gp.ravel()], axis=1)
    fig, ax = plt.subplots(figsize=(8, 6))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("psi [rad]")
    barriers = v.barriers
    if all(b is not None for b in barriers) and barriers:
        bmax = certified_value(barriers, v.model.normalization, states).reshape(gx.shape)
        ax.contourf(gx, gp, bmax, levels=[-np.inf, 0.0], colors=[CERTIFIED_YELLOW], alpha=0.6)
        cs = ax.contour(gx, gp, bmax, levels=[0.0], colors=["k"], linewidths=1.8)
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch

        handles: list[Any] = [Patch(color=CERTIFIED_YELLOW, alpha=0.6, label="certified (max_i B_i <= 0)"),
                              Line2D([], [], color="k", lw=1.8, label="max_i B_i = 0")]
        segs = [seg for level in cs.allsegs for seg in level]
        pts = np.concatenate(segs) if segs else np.zeros((0, 2))
        if len(pts):
            pts = pts[:: max(1, len(pts) // 60)]
            on = np.stack([pts[:, 0], np.full(len(pts), y0), pts[:, 1]], axis=1)
            f = v.model.field(on)
            wx, wp = d.x[1] - d.x[0], d.psi[1] - d.psi[0]
            norm = np.hypot(f[:, 0] / wx, f[:, 2] / wp) + 1e-12
            ux, up = 0.035 * (f[:, 0] / wx) / norm, 0.035 * (f[:, 2] / wp) / norm
            ax.quiver(pts[:, 0], pts[:, 1], ux * wx, up * wp, color="tab:red", angles="xy", scale_units="xy",
                      scale=1.0, width=0.003)
            handles.append(Line2D([], [], ls="none", marker=r"$\rightarrow$", ms=14, color="tab:red",
                                  label="model field (x', psi') on max_i B_i = 0 (direction)"))
        legend_below(ax, handles)
    else:
        ax.text(0.5, 0.5, "no certified set", transform=ax.transAxes, ha="center")
    ax.set_title(f"{sc.name}: psi-x plane at y = {y0:g} m")
    return _save(fig, plt, path)


def plot_fit_quality(v: Verification, path: str | Path, *, grid: int = 121) -> Path:
    """Fig. 6: psi' true, fitted and difference on the psi = 0 slice, and error by distance band."""
    plt = _pyplot()
    sc = v.scenario
    gx, gy, states = _slice_grid(sc, grid)
    true = closed_loop_field(sc, states)[:, 2]
    model = v.model.field(states)[:, 2]
    mask = in_any_obstacle(sc, states)
    true[mask] = np.nan
    model[mask] = np.nan
    lim = float(np.nanpercentile(np.abs(true), 99)) or 1.0
    fig, axes = plt.subplots(1, 4, figsize=(20, 7), gridspec_kw={"width_ratios": [1, 1, 1, 1.2]})
    err_lim = float(np.nanpercentile(np.abs(model - true), 99)) or 1.0
    for ax, data, title, c in ((axes[0], true, "true psi' [rad/s]", lim), (axes[1], model, "fitted psi' [rad/s]", lim),
                               (axes[2], model - true, "fitted - true [rad/s]", err_lim)):
        im = ax.pcolormesh(gx, gy, data.reshape(gx.shape), cmap="coolwarm", vmin=-c, vmax=c, shading="auto")
        draw_scene(ax, sc, initial_set=False)
        ax.set_title(f"{title}, psi = 0")
        fig.colorbar(im, ax=ax, shrink=0.6)
    bands = v.fit_report.bands
    labels = [f"{b['lo']:g}-{b['hi']:g} m" for b in bands]
    rms = [b["rms"][2] if b["rms"] is not None else 0.0 for b in bands]
    mx = [b["max"][2] if b["max"] is not None else 0.0 for b in bands]
    pos = np.arange(len(bands))
    axes[3].bar(pos - 0.2, rms, 0.4, label="RMS")
    axes[3].bar(pos + 0.2, mx, 0.4, label="max")
    axes[3].axhline(float(v.fit_report.signal_rms[2]), color="k", ls="--", label="signal RMS")
    axes[3].set_xticks(pos, labels)
    axes[3].set_xlabel("distance to the nearest obstacle")
    axes[3].set_ylabel("psi' error [rad/s] (held-out samples)")
    axes[3].set_yscale("log")
    axes[3].legend()
    axes[3].set_title("fit error by distance band")
    return _save(fig, plt, path)


def plot_split(v: Verification, path: str | Path) -> Path | None:
    """Write the true runs from the last pair of :attr:`Verification.split_search` (PNG).

    For each straddled obstacle, the two starts of the initial set that the bisection left
    (about 1e-13 apart when the true loop jumps there) pass it on opposite sides: drawn in
    two colours over the scene, with the colliding run in red if the search found one.
    None (nothing written) when no obstacle is straddled.
    """
    search = v.split_search
    if search is None:
        return None
    sc = v.scenario
    opts = dataclasses.replace(true_loop_options(v.options), record=True)
    starts = search.brackets.reshape(-1, 3)
    if search.crash is not None:
        starts = np.concatenate([starts, search.crash[None, :]])
    rec = simulate(sc, starts, opts)
    assert rec.trajectories is not None
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 9))
    draw_scene(ax, sc)
    label_obstacles(ax, sc)
    names = f"obstacle{'s' if len(search.obstacles) > 1 else ''} {', '.join(map(str, search.obstacles))}"
    for i, _ in enumerate(search.obstacles):
        for j, colour in ((0, "tab:purple"), (1, "tab:orange")):
            t = rec.trajectories[2 * i + j]
            t = t[np.isfinite(t[:, 0])]
            label = f"passes {names} on the {'left' if j == 0 else 'right'}" if i == 0 else None
            ax.plot(t[:, 0], t[:, 1], color=colour, lw=1.4 - 0.6 * j, label=label)
    if search.crash is not None:
        t = rec.trajectories[-1]
        t = t[np.isfinite(t[:, 0])]
        ax.plot(t[:, 0], t[:, 1], color="tab:red", lw=1.6, label="colliding start found")
    handles, _ = ax.get_legend_handles_labels()
    legend_below(ax, handles + scene_handles(sc, numbered=True))
    what = ("a colliding start" if search.crash is not None else
            "the runs switch sides" if all(st == "closed" for st in search.stop) else "no colliding start")
    ax.set_title(f"{sc.name}: bisection across the split ({what})\nthe last pairs of starts: "
                 + ", ".join(f"{w:.0e}" for w in search.width) + " apart", fontsize=10)
    return _save(fig, plt, path, dpi=130)


def level_sets_name(psi: float) -> str:
    """File name of the level-set figure at heading ``psi`` [rad], to 0.01 rad.

    >>> level_sets_name(0.0), level_sets_name(-0.3), level_sets_name(0.004)
    ('level_sets.png', 'level_sets_psi-0.30.png', 'level_sets.png')
    """
    tag = f"{psi:+.2f}"
    return "level_sets.png" if tag in ("+0.00", "-0.00") else f"level_sets_psi{tag}.png"


def check_psi_slices(psi_slices: tuple[float, ...], psi_range: tuple[float, float]) -> None:
    """Raise ValueError unless ``psi_slices`` [rad] are fit for :func:`write_report`.

    That is: at least one heading, each inside ``psi_range``, and no two sharing a figure
    name (:func:`level_sets_name`).
    """
    if not psi_slices:
        raise ValueError("give at least one heading")
    lo, hi = psi_range
    seen: dict[str, float] = {}
    for psi in psi_slices:
        if not lo <= psi <= hi:
            raise ValueError(f"{psi:g} rad is outside the domain's psi range [{lo:g}, {hi:g}]")
        name = level_sets_name(psi)
        if name in seen and seen[name] != psi:
            raise ValueError(f"headings {seen[name]:g} and {psi:g} rad would share the figure {name} "
                             "(keep them at least 0.01 rad apart)")
        seen[name] = psi


def write_report(v: Verification, out_dir: str | Path, *, psi_slices: tuple[float, ...] = (0.0,)) -> dict[str, Path]:
    """Write Fig. 2, 3/4, 5, 6, the bisection figure and ``report.html`` into ``out_dir``.

    ``psi_slices``: the headings [rad] of the level-set figures (Fig. 3/4), one file each
    (:func:`level_sets_name`; checked by :func:`check_psi_slices`). ``split.png``
    (:func:`plot_split`) is written only when the initial set straddles an obstacle.
    """
    import html

    check_psi_slices(tuple(psi_slices), v.scenario.domain.psi)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figs = {"field": plot_field_comparison(v, out / "field.png")}
    for psi in dict.fromkeys(float(p) for p in psi_slices):
        name = level_sets_name(psi)
        key = "level_sets" if name == "level_sets.png" else f"level_sets psi = {psi:+.2f}"
        figs[key] = plot_level_sets(v, out / name, psi=psi)
    figs["psi_x"] = plot_level_set_field(v, out / "psi_x.png")
    figs["fit"] = plot_fit_quality(v, out / "fit.png")
    split = plot_split(v, out / "split.png")
    if split is not None:
        figs["split"] = split
    def row(o: Any, name: str) -> str:
        return (f"<tr><td>{html.escape(name)}</td><td>{'certified' if o.certified else 'not certified'}</td>"
                f"<td>{html.escape(o.solution.solver)} / {html.escape(o.solution.solver_status)}</td>"
                f"<td>{o.solution.seconds:.2f}</td><td>{html.escape('; '.join(o.check.reasons))}</td></tr>")

    rows = "".join(row(o, o.id.label) for o in v.obstacles + v.guards)
    tl = v.true_loop
    safe = "" if v.safe is None else (
        f"<li>empirical safe fraction of the true loop: {v.safe.fraction:.3f} "
        f"(95% {v.safe.interval[0]:.3f}-{v.safe.interval[1]:.3f}); tightness "
        f"{'n/a' if v.tightness is None else f'{v.tightness:.3f}'}</li>"
    )
    collar = v.collar_summary()
    if collar is not None:
        safe += f"<li>{html.escape(collar)}</li>"
    fr = v.fit_report
    if v.options.robust:
        band = v.model.info.get("psi_rate_band")
        meaning = (
            "every true closed-loop trajectory from the certified set (max over all barriers <= 0) stays "
            f"{v.options.collar:g} m clear of every obstacle until it leaves the domain"
            f"{' x-y box' if v.options.guards is not None else ''}, provided its psi' stays within "
            f"+-{band:.3g} rad/s of the model's (the band, estimated as stated in the certificate); "
            "x' and y' are exact up to proved interpolation bounds."
        )
    else:
        meaning = ("every state with max_i B_i <= 0 is safe for the fitted model p/q until it leaves the domain; "
                   "the true ray-casting loop is only approximated by the model.")
    why = "".join(f"<li>{html.escape(r)}</li>" for r in v.reasons
                  if not r.startswith(("obstacle ", "heading guard ")))  # those are in the table
    why = f"<p>Why:</p><ul>{why}</ul>" if why else ""
    if v.split_search is not None:
        safe += f"<li>initial set: {html.escape(v.split_search.summary())}</li>"
    inv = v.options.fit.invariant_variables
    sparse = ""
    if inv:
        kept, names = sparse_names(inv)
        sparse = (f" in {kept} (the true field does not depend on {names} here: sparse bases, each barrier a "
                  f"polynomial in {kept} plus a linear term in {names})")
    body = f"""<!doctype html><html><head><meta charset="utf-8"><title>uavcert: {html.escape(v.scenario.name)}</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:auto}} img{{max-width:100%}}
td,th{{border:1px solid #ccc;padding:3px 8px}} table{{border-collapse:collapse}}</style></head><body>
<h1>uavcert verification: {html.escape(v.scenario.name)}</h1>
<p><b>{html.escape(v.status.value)}</b></p>{why}
<p>What this means: {html.escape(meaning)} {tl.collisions} of {tl.n}
true-loop simulations started in the certified set collided.</p>
<ul><li>certified fraction of the domain: {v.certified_fraction:.3f}
(95% {v.certified_interval[0]:.3f}-{v.certified_interval[1]:.3f})</li>{safe}
<li>fit: p{v.options.fit.p_degree}/q{v.options.fit.q_degree}{html.escape(sparse)}, psi' RMS error
{fr.rms[2]:.3f} rad/s against a signal RMS of {fr.signal_rms[2]:.3f}; q &gt; 0 on the domain
{'proved' if v.q_check.ok else 'NOT proved'} (q &ge; {v.q_check.lower_bound:.3g}, a proved lower bound; the smallest
q on the fit's samples is {fr.q_min_sampled:.3g})</li>
<li>time per stage [s]: {html.escape(', '.join(f'{k} {t:.2f}' for k, t in v.seconds.items()))}</li></ul>
<table><tr><th>obstacle</th><th>result</th><th>solver / status</th><th>seconds</th><th>reasons</th></tr>{rows}</table>
{''.join(f'<h2>{k}</h2><img src="{p.name}">' for k, p in figs.items())}
</body></html>"""
    report = out / "report.html"
    report.write_text(body, encoding="utf-8")
    figs["html"] = report
    return figs
