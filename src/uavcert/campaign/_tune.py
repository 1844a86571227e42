"""Gain tuning: differential evolution over training environments, report on held-out ones."""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uavcert.campaign._config import CampaignConfig, ControllerSpec
from uavcert.campaign._engine import execute
from uavcert.campaign._stats import _json_safe, mean_interval
from uavcert.campaign._tasks import make_tasks, run_task
from uavcert.scenario import (
    ControllerParams,
    load_scenario,
    write_scenario,
)

__all__ = ["TuneResult", "tune", "write_tuned"]



@dataclass(frozen=True)
class TuneResult:
    """What :func:`tune` found.

    Attributes
    ----------
    controller
        The best controller found.
    start
        The starting controller (the config's).
    train, test
        ``{"certified_fraction": (mean, lo, hi), "safe_fraction_of_free": ..., "errors": n}``
        of the best controller on the training and held-out environments, and the same
        for the starting controller under ``"start"``.
    trials
        Every evaluated candidate: gains, mean certified fraction, mean safe fraction, objective.
    seconds
        Wall time [s].
    """

    controller: ControllerParams
    start: ControllerParams
    train: dict[str, Any]
    test: dict[str, Any]
    trials: list[dict[str, Any]]
    seconds: float


def _evaluate(
    config: CampaignConfig,
    params: ControllerParams,
    envs: Sequence[int],
    workers: int | None,
    scheduler: str | None,
) -> dict[str, Any]:
    cfg = dataclasses.replace(config, controllers=(ControllerSpec("candidate", params),),
                              sensors=config.sensors[:1], run_verify=True)
    tasks = make_tasks(cfg, envs)
    rows = [r for _, r, _ in execute(run_task, [t.payload for t in tasks], workers=workers, scheduler=scheduler)]
    good = [r for r in rows if isinstance(r, dict) and r["status"] != "error"]
    cf = [float(r["certified_fraction"]) for r in good] + [0.0] * (len(tasks) - len(good))
    sf = [float(r["safe_fraction_of_free"]) for r in good] + [0.0] * (len(tasks) - len(good))
    unit = (0.0, 1.0)
    return {"certified_fraction": mean_interval(cf, clip=unit), "safe_fraction_of_free": mean_interval(sf, clip=unit),
            "errors": len(tasks) - len(good), "n": len(tasks)}


def tune(
    config: CampaignConfig,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> TuneResult:
    """Search the gains of ``config.tune.controller`` with differential evolution (scipy).

    Objective (maximised): mean certified fraction over the ``train`` environments plus
    ``tie_weight`` times their mean empirical safe fraction of the free space (which only
    breaks ties while nothing verifies). A task that errors counts as 0. The best
    candidate and the starting gains are then evaluated on the ``test`` held-out
    environments. Each candidate's environments run in parallel on the engine.

    Raises
    ------
    ValueError
        If the config has no ``[tune]`` table.
    """
    from scipy.optimize import differential_evolution

    if config.tune is None:
        raise ValueError(f"{config.source}: no [tune] table")
    spec = config.tune
    t0 = time.perf_counter()
    say = progress or (lambda msg: None)
    start = {c.name: c for c in config.controllers}[spec.controller].params
    names = [b[0] for b in spec.bounds]
    bounds = [(b[1], b[2]) for b in spec.bounds]
    train_envs = list(range(spec.train))
    test_envs = list(range(spec.train, spec.train + spec.test))
    trials: list[dict[str, Any]] = []

    def params_of(x: Sequence[float] | np.ndarray) -> ControllerParams:
        gains = {**start.gain_values, **{n: float(v) for n, v in zip(names, x)}}
        return ControllerParams.from_gains(start.kind, gains, goal_heading=start.goal_heading, u_max=start.u_max)

    seen: dict[tuple[float, ...], float] = {}

    def objective(x: np.ndarray) -> float:
        p = params_of(x)
        key = tuple(p.gain_values.values())
        if key in seen:  # differential evolution can propose the same point twice (clipped to a bound)
            return seen[key]
        ev = _evaluate(config, p, train_envs, workers, scheduler)
        cf, sf = ev["certified_fraction"][0], ev["safe_fraction_of_free"][0]
        value = cf + spec.tie_weight * sf
        trials.append({"gains": p.gain_values, "certified_fraction": cf, "safe_fraction_of_free": sf,
                       "errors": ev["errors"], "objective": value})
        say(f"trial {len(trials)}: {json.dumps({n: round(float(v), 4) for n, v in zip(names, x)})} "
            f"-> certified {cf:.4f}, safe {sf:.4f}")
        seen[key] = -value
        return -value

    x0 = np.clip([start.gain(n) for n in names], [b[0] for b in bounds], [b[1] for b in bounds])
    res = differential_evolution(
        objective, bounds, maxiter=spec.maxiter, popsize=spec.popsize, seed=spec.seed, polish=False,
        init="latinhypercube", x0=x0, tol=0.0, atol=0.0, updating="immediate",
    )
    best = params_of(res.x)
    best_trial = max(trials, key=lambda t: t["objective"])
    say("held-out environments")
    test_best = _evaluate(config, best, test_envs, workers, scheduler) if test_envs else {}
    test_start = _evaluate(config, start, test_envs, workers, scheduler) if test_envs else {}
    start_trial = trials[0] if trials and trials[0]["gains"] == start.gain_values else None
    return TuneResult(
        controller=best,
        start=start,
        train={"certified_fraction": best_trial["certified_fraction"],
               "safe_fraction_of_free": best_trial["safe_fraction_of_free"],
               "start": start_trial, "environments": train_envs},
        test={"best": test_best, "start": test_start, "environments": test_envs},
        trials=trials,
        seconds=time.perf_counter() - t0,
    )


def write_tuned(config: CampaignConfig, result: TuneResult, path: str | Path) -> tuple[Path, Path]:
    """Write the base scenario with the tuned controller (TOML) and a JSON report beside it."""
    base = load_scenario(config.environments.base)
    scenario_path = write_scenario(dataclasses.replace(base, controller=result.controller), path)
    report = scenario_path.with_suffix(".tune.json")
    report.write_text(json.dumps(_json_safe({
        "campaign": config.name, "kind": result.controller.kind, "best_gains": result.controller.gain_values,
        "start_gains": result.start.gain_values, "train": result.train, "test": result.test,
        "trials": result.trials, "seconds": result.seconds,
    }), indent=1), encoding="utf-8")
    return scenario_path, report
