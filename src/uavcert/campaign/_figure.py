"""The campaign's figure: per-task metrics of each controller as box plots over violins (issue 6).

Matplotlib is imported lazily (:func:`uavcert.figures._pyplot`), as for every figure.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from uavcert.figures import _pyplot, _save

_CAMPAIGN_TITLES = {
    "certified_fraction": "certified fraction of the domain",
    "crash_rate": "empirical crash rate (free-space starts)",
    "tightness": "tightness (certified / empirical safe)",
    "x0_coverage": "certified coverage of X0 (region certificates)",
    "x0_tightness": "X0 tightness (coverage / truly safe fraction of X0)",
}


def plot_campaign_distributions(
    values: dict[str, dict[str, list[float]]],
    path: str | Path,
    *,
    title: str = "",
) -> Path:
    """Box plots over violins, with the points, of per-task metrics for each controller.

    Parameters
    ----------
    values
        ``{metric: {controller label: [value per environment, ...]}}``; NaN values are
        left out (a metric or controller with no finite value gets an empty slot).
    path
        PNG file to write.
    title
        Figure title.

    Returns
    -------
    Path
    """
    plt = _pyplot()
    metrics = list(values)
    fig, axes = plt.subplots(1, max(1, len(metrics)), figsize=(4.6 * max(1, len(metrics)), 4.2), squeeze=False)
    for ax, metric in zip(axes[0], metrics):
        groups = values[metric]
        labels = list(groups)
        data = [np.asarray([v for v in groups[k] if np.isfinite(v)], dtype=float) for k in labels]
        pos = np.arange(1, len(labels) + 1)
        spread = [i for i, d in enumerate(data) if d.size > 1 and np.ptp(d) > 0]
        if spread:
            parts = ax.violinplot([data[i] for i in spread], positions=pos[spread], showextrema=False)
            for body in parts["bodies"]:
                body.set_alpha(0.25)
        nonempty = [i for i, d in enumerate(data) if d.size]
        if nonempty:
            ax.boxplot([data[i] for i in nonempty], positions=pos[nonempty], widths=0.25, showfliers=False)
        rng = np.random.default_rng(0)
        for p, d in zip(pos, data):
            ax.plot(p + rng.uniform(-0.08, 0.08, d.size), d, "o", ms=3, alpha=0.6, color="tab:blue")
        ax.set_xticks(pos)
        ax.set_xticklabels(labels, rotation=20, ha="right")
        ax.set_title(_CAMPAIGN_TITLES.get(metric, metric), fontsize=10)
        ax.set_xlim(0.4, len(labels) + 0.6)
        top = max((float(d.max()) for d in data if d.size), default=0.0)
        ax.set_ylim(0.0, top * 1.1 if top > 0 else 1.0)  # fractions and ratios: never below 0
        ax.grid(axis="y", alpha=0.3)
    if title:
        fig.suptitle(title)
    return _save(fig, plt, path)
