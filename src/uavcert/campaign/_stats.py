"""Campaign statistics (per controller, paired between controllers) and the HTML summary."""

from __future__ import annotations

import html
import itertools
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from uavcert.campaign._config import CampaignConfig
from uavcert.simulate import wilson_interval

__all__ = ["mean_interval", "paired_comparison", "campaign_statistics", "format_statistics", "write_summary"]



def mean_interval(
    values: Sequence[float], confidence: float = 0.95, clip: tuple[float, float] | None = None
) -> tuple[float, float, float]:
    """Mean and Student-t confidence interval of the mean; NaN values are left out.

    With one value the interval is that value; with none everything is NaN. ``clip``
    limits the interval to the range the quantity can take (``(0, 1)`` for fractions).

    Examples
    --------
    >>> m, lo, hi = mean_interval([1.0, 2.0, 3.0])
    >>> m, round(lo, 4), round(hi, 4)
    (2.0, -0.4841, 4.4841)
    """
    from scipy import stats

    x = np.asarray([v for v in values if not math.isnan(v)], dtype=float)
    if x.size == 0:
        return (math.nan, math.nan, math.nan)
    m = float(x.mean())
    if x.size == 1:
        return (m, m, m)
    half = float(stats.t.ppf(0.5 + confidence / 2, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    lo, hi = m - half, m + half
    if clip is not None:
        lo, hi = max(lo, clip[0]), min(hi, clip[1])
    return (m, lo, hi)


def paired_comparison(a: Sequence[float], b: Sequence[float]) -> dict[str, Any]:
    """Paired comparison of ``a - b`` (same environments): mean difference, 95 % t-interval, Wilcoxon.

    Pairs with a NaN on either side are left out. The Wilcoxon signed-rank p-value is 1
    when every difference is zero (no evidence of a difference) and NaN with no pairs.

    Examples
    --------
    >>> r = paired_comparison([0.5, 0.4, 0.3], [0.1, 0.2, 0.3])
    >>> r["n"], round(r["mean"], 4), r["a_better"], r["b_better"]
    (3, 0.2, 2, 0)
    """
    from scipy import stats

    pa = np.asarray(a, dtype=float)
    pb = np.asarray(b, dtype=float)
    ok = ~(np.isnan(pa) | np.isnan(pb))
    d = pa[ok] - pb[ok]
    mean, lo, hi = mean_interval(d.tolist())
    if d.size == 0:
        p = math.nan
    elif np.all(d == 0):
        p = 1.0
    else:
        p = float(stats.wilcoxon(d, zero_method="wilcox").pvalue)
    return {"n": int(d.size), "mean": mean, "lo": lo, "hi": hi, "wilcoxon_p": p,
            "a_better": int(np.sum(d > 0)), "b_better": int(np.sum(d < 0))}


_FRACTIONS = ("certified_fraction", "crash_rate", "safe_fraction", "x0_coverage")
_DECIDED = ("verified", "partial", "failed")
"""Statuses of a verification that ran (``partial``: a region certificate covers part of X0)."""


def _cells(rows: Sequence[Mapping[str, Any]]) -> bool:
    """Whether the rows hold region certificates (``[cells]``), whose main measure is X0's coverage."""
    return any(r.get("certificate") == "cells" for r in rows)


def _float(v: Any) -> float:
    return math.nan if v in ("", None) else float(v)


def _group_label(row: Mapping[str, Any], several_sensors: bool) -> str:
    return f"{row['controller']} @ {row['sensor']}" if several_sensors else str(row["controller"])


_RULED_OUT = ("crash", "straddled")
"""Obstructions (``Verification.obstruction``) under which no certificate of the true loop
built on a continuous model exists, whatever the fit, degree or solver."""


def campaign_statistics(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Per-controller statistics and paired comparisons of a campaign's rows.

    Rows with ``status = "error"`` are counted but left out of every mean. Failed
    verifications count with certified fraction 0. Rows of region certificates
    (``certificate = "cells"``, a ``[cells]`` campaign) also carry X0's coverage, and
    ``partial`` (part of X0 certified) counts as decided but not verified.

    Returns
    -------
    dict
        ``{"groups": {label: {...}}, "pairs": [{...}], "n_rows", "n_errors", "cells"}``
        (``cells``: the rows hold region certificates). Each group
        has ``n``, ``n_error``, ``n_verified``, ``n_partial``, ``verified_rate`` with its Wilson interval,
        ``n_ruled_out`` (verifications whose initial set collides or straddles an obstacle in
        the true loop, so that no certificate of the true loop built on a continuous model
        exists: under the trusted method at most ``1 - n_ruled_out / (n - n_error)`` can be
        verified; the paper method's certificates are about the model and may still verify),
        ``certified_fraction`` / ``crash_rate`` / ``safe_fraction`` / ``tightness`` /
        ``seconds_total`` / ``x0_coverage`` as ``{"mean", "lo", "hi", "n"}`` (95 % t-intervals over
        environments, clipped to [0, 1] for the fractions and at 0 for the others)
        and ``counterexamples`` (total true-loop collisions from certified sets). Each pair
        compares two controllers with the same sensor on the environments both ran:
        ``certified_fraction`` and ``crash_rate`` (and ``x0_coverage`` for region
        certificates) as in :func:`paired_comparison`.
    """
    sensors = {r["sensor"] for r in rows}
    several = len(sensors) > 1
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault(_group_label(r, several), []).append(r)
    out: dict[str, Any] = {"groups": {}, "pairs": [], "n_rows": len(rows), "cells": _cells(rows),
                           "n_errors": sum(r["status"] == "error" for r in rows)}
    for label, rs in groups.items():
        good = [r for r in rs if r["status"] != "error"]
        verified_runs = [r for r in good if r["status"] in _DECIDED]
        n_ver = sum(r["status"] == "verified" for r in verified_runs)
        g: dict[str, Any] = {
            "controller": rs[0]["controller"], "kind": rs[0]["kind"], "sensor": rs[0]["sensor"],
            "n": len(rs), "n_error": len(rs) - len(good), "n_verified": n_ver,
            "n_partial": sum(r["status"] == "partial" for r in verified_runs),
            "verified_rate": n_ver / len(verified_runs) if verified_runs else math.nan,
            "verified_interval": list(wilson_interval(n_ver, len(verified_runs))) if verified_runs else [math.nan] * 2,
            "counterexamples": int(np.nansum([float(r["counterexamples"]) for r in good])) if good else 0,
            "n_ruled_out": sum(r.get("obstruction") in _RULED_OUT for r in verified_runs),
        }
        for metric in ("certified_fraction", "crash_rate", "safe_fraction", "tightness", "seconds_total",
                       "x0_coverage"):
            vals = [_float(r.get(metric, "")) for r in good]
            m, lo, hi = mean_interval(vals, clip=(0.0, 1.0) if metric in _FRACTIONS else (0.0, math.inf))
            g[metric] = {"mean": m, "lo": lo, "hi": hi, "n": int(np.sum(~np.isnan(vals))) if vals else 0}
        out["groups"][label] = g
    names = list(dict.fromkeys(r["controller"] for r in rows))
    paired = _PAIR_METRICS if out["cells"] else _PAIR_METRICS[1:]  # X0's coverage first for region certificates
    for sensor in dict.fromkeys(r["sensor"] for r in rows):
        by = {(r["controller"], r["environment"]): r for r in rows if r["sensor"] == sensor and r["status"] != "error"}
        for a, b in itertools.combinations(names, 2):
            envs = sorted({e for (c, e) in by if c == a} & {e for (c, e) in by if c == b})
            pair: dict[str, Any] = {"a": a, "b": b, "sensor": sensor, "environments": len(envs)}
            for metric in paired:
                pair[metric] = paired_comparison([_float(by[(a, e)].get(metric, "")) for e in envs],
                                                 [_float(by[(b, e)].get(metric, "")) for e in envs])
            out["pairs"].append(pair)
    return out


_PAIR_METRICS = ("x0_coverage", "certified_fraction", "crash_rate")


def _fmt(x: Any, digits: int = 3) -> str:
    if isinstance(x, float) and math.isnan(x):
        return "-"
    return f"{x:.{digits}f}" if isinstance(x, float) else str(x)


def _ci(m: Mapping[str, Any], digits: int = 3) -> str:
    if math.isnan(m["mean"]):
        return "-"
    return f"{m['mean']:.{digits}f} [{m['lo']:.{digits}f}, {m['hi']:.{digits}f}]"


def format_statistics(stats: Mapping[str, Any]) -> list[str]:
    """The statistics as lines of plain text (what ``uavcert campaign`` prints)."""
    cells = bool(stats.get("cells"))
    x0 = f" {'X0 coverage [95% CI]':>28s}" if cells else ""
    lines = [f"{'controller':28s} {'tasks':>5s} {'err':>4s} {'verified':>9s} {'ruled out':>9s}{x0} "
             f"{'certified fraction [95% CI]':>28s} {'crash rate [95% CI]':>26s}"]
    for label, g in stats["groups"].items():
        ver = "-" if math.isnan(g["verified_rate"]) else f"{g['n_verified']}/{g['n'] - g['n_error']}"
        out = "-" if math.isnan(g["verified_rate"]) or cells else f"{g['n_ruled_out']}/{g['n'] - g['n_error']}"
        x0v = f" {_ci(g['x0_coverage']):>28s}" if cells else ""
        lines.append(f"{label:28s} {g['n']:5d} {g['n_error']:4d} {ver:>9s} {out:>9s}{x0v} "
                     f"{_ci(g['certified_fraction']):>28s} {_ci(g['crash_rate']):>26s}")
        if g.get("n_partial"):
            lines.append(f"{'':28s} ({g['n_partial']} partial: a region certificate covers part of X0)")
    for p in stats["pairs"]:
        for metric in _PAIR_METRICS:
            if metric not in p:
                continue
            c = p[metric]
            lines.append(f"paired {p['a']} - {p['b']} ({metric}, {c['n']} environments): mean {_fmt(c['mean'], 4)} "
                         f"[{_fmt(c['lo'], 4)}, {_fmt(c['hi'], 4)}], Wilcoxon p = {_fmt(c['wilcoxon_p'], 3)}")
    return lines


_CELLS_NOTE = ("Region certificates (slab chains): X0 coverage is the fraction of the initial set in proved cells "
               "(verified: all of it, partial: some); the certified fraction is that of the domain, and tightness "
               "is left empty (the rows' x0_tightness holds X0's). ")


def _json_safe(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    return x


def write_summary(
    config: CampaignConfig, out_dir: str | Path, rows: Sequence[Mapping[str, Any]], *, figures: bool = True
) -> dict[str, Path]:
    """Write ``summary.json``, the box/violin figure and ``summary.html`` for a campaign's rows."""
    from uavcert.campaign._figure import plot_campaign_distributions

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stats = campaign_statistics(rows)
    paths: dict[str, Path] = {}
    (out / "summary.json").write_text(json.dumps(_json_safe({"campaign": config.name, **stats}), indent=1),
                                      encoding="utf-8")
    paths["json"] = out / "summary.json"
    several = len({r["sensor"] for r in rows}) > 1
    if figures and rows:
        values: dict[str, dict[str, list[float]]] = {}
        metrics = (("x0_coverage", "x0_tightness", "certified_fraction", "crash_rate") if stats["cells"]
                   else ("certified_fraction", "crash_rate", "tightness"))
        for metric in metrics:
            values[metric] = {}
            for r in rows:
                if r["status"] != "error":
                    values[metric].setdefault(_group_label(r, several), []).append(_float(r.get(metric, "")))
        paths["figure"] = plot_campaign_distributions(values, out / "campaign.png", title=config.name)
    e = html.escape
    x0 = stats["cells"]
    head = ("controller", "tasks", "errors", "verified (95% CI)", "ruled out") + (("X0 coverage (95% CI)",) if x0
                                                                                  else ()) + (
        "certified fraction (95% CI)", "empirical crash rate (95% CI)", "tightness", "true-loop collisions",
        "seconds / task")
    body = []
    for label, g in stats["groups"].items():
        vi = g["verified_interval"]
        ver = "-" if math.isnan(g["verified_rate"]) else f"{g['verified_rate']:.2f} [{vi[0]:.2f}, {vi[1]:.2f}]"
        ruled = "-" if math.isnan(g["verified_rate"]) or x0 else f"{g['n_ruled_out']} / {g['n'] - g['n_error']}"
        cells = (label, g["n"], g["n_error"], ver, ruled) + ((_ci(g["x0_coverage"]),) if x0 else ()) + (
            _ci(g["certified_fraction"]), _ci(g["crash_rate"]), _ci(g["tightness"]), g["counterexamples"],
            _ci(g["seconds_total"], 1))
        body.append("<tr>" + "".join(f"<td>{e(str(c))}</td>" for c in cells) + "</tr>")
    pairs = []
    for p in stats["pairs"]:
        for metric in (m for m in _PAIR_METRICS if m in p):
            c = p[metric]
            pcells = (f"{p['a']} - {p['b']}", p["sensor"], metric, c["n"],
                     f"{_fmt(c['mean'], 4)} [{_fmt(c['lo'], 4)}, {_fmt(c['hi'], 4)}]",
                     f"{c['a_better']} / {c['b_better']}", _fmt(c["wilcoxon_p"], 3))
            pairs.append("<tr>" + "".join(f"<td>{e(str(x))}</td>" for x in pcells) + "</tr>")
    errs = [r for r in rows if r["status"] == "error"][:50]
    err_html = "".join(f"<li><code>{e(r['task'])}</code>: {e(str(r['error']))}</li>" for r in errs)
    img = '<p><img src="campaign.png" alt="distributions per controller" style="max-width:100%"></p>' \
        if "figure" in paths else ""
    page = f"""<!doctype html>
<html><head><meta charset="utf-8"><title>campaign {e(config.name)}</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto}}
td,th{{padding:2px 8px;border-bottom:1px solid #ddd}} table{{border-collapse:collapse}}</style></head><body>
<h1>Campaign {e(config.name)}</h1>
<p>{len(rows)} tasks ({stats['n_errors']} with errors); {config.environments.count} random forests from
<code>{e(config.environments.base)}</code>, {len(config.controllers)} controllers,
{len(config.sensors)} sensor settings.
Rows: <a href="results.csv">results.csv</a>. {_CELLS_NOTE if x0 else ""}Certified fraction: Monte Carlo
fraction of the domain with max_i B_i &lt;= 0 (0 when not verified); crash rate: fraction of true-loop
trajectories started in the free space that collide; intervals are 95 % Student-t intervals over environments
(Wilson for the verified rate).
Ruled out: verifications whose initial set has a colliding true-loop start or straddles an obstacle (passes it on
both sides), so that no certificate of the true loop built on a continuous closed-loop model can exist (column
<code>obstruction</code> of the rows; a paper-method certificate is about its model and may still verify).</p>
<h2>Per controller</h2><table><tr>{''.join(f'<th>{e(h)}</th>' for h in head)}</tr>{''.join(body)}</table>
<h2>Paired comparisons (same environments)</h2>
<table><tr><th>a - b</th><th>sensor</th><th>metric</th><th>pairs</th><th>mean difference (95% CI)</th>
<th>a better / b better</th><th>Wilcoxon p</th></tr>{''.join(pairs)}</table>
{img}
{'<h2>Errors</h2><ul>' + err_html + '</ul>' if errs else ''}
</body></html>
"""
    (out / "summary.html").write_text(page, encoding="utf-8")
    paths["html"] = out / "summary.html"
    return paths
