"""Campaign tasks, the results file, and running a campaign (resumable, one row per finished task)."""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import hashlib
import json
import math
import os
import socket
import sys
import time
import traceback
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uavcert.campaign._config import CampaignConfig, EnvironmentSpec, _verify_options
from uavcert.campaign._engine import execute, restore_malloc_thresholds
from uavcert.forests import random_forest
from uavcert.pipeline import verify
from uavcert.scenario import (
    CONTROLLER_GAINS,
    Scenario,
    load_scenario,
    scenario_from_dict,
)
from uavcert.simulate import estimate_safe_fraction

__all__ = ["COLUMNS", "Task", "environment", "make_tasks", "run_task", "read_results", "CampaignRun", "run_campaign"]



@dataclass(frozen=True)
class Task:
    """One (environment, controller, sensor) job; ``payload`` is what travels to the worker."""

    id: str
    key: str
    payload: dict[str, Any]


def environment(spec: EnvironmentSpec, index: int, base: Scenario | None = None) -> Scenario:
    """Environment ``index`` of the distribution (a random forest; ValueError if it cannot be placed)."""
    base = base if base is not None else load_scenario(spec.base)
    seed = spec.seed + index
    rng = np.random.default_rng([seed, 7])
    if spec.density is not None:
        d = base.domain
        area = (d.x[1] - d.x[0]) * (d.y[1] - d.y[0])
        n = int(round(rng.uniform(*spec.density) * area / 100.0))
    else:
        n = int(rng.integers(spec.obstacles[0], spec.obstacles[1] + 1))
    forest = random_forest(n, seed, base=base, radius=spec.radius, gap=spec.gap)
    return forest


def _task_key(payload: Mapping[str, Any]) -> str:
    ident = {k: payload[k] for k in ("scenario", "fit", "verify", "run_verify", "error")}
    return hashlib.sha256(json.dumps(ident, sort_keys=True, default=str).encode()).hexdigest()[:16]


def make_tasks(config: CampaignConfig, environments: Sequence[int] | None = None) -> list[Task]:
    """Every task of the campaign (or of the given environment indices), in a fixed order.

    A forest that cannot be placed gives tasks that record that error when run.
    """
    base = load_scenario(config.environments.base)
    indices = range(config.environments.count) if environments is None else environments
    tasks = []
    for e in indices:
        seed = config.environments.seed + e
        try:
            forest: Scenario | None = environment(config.environments, e, base)
            error = ""
        except ValueError as exc:
            forest, error = None, f"environment {e} (seed {seed}): {exc}"
        env_name = forest.name if forest is not None else f"random-s{seed}"
        for sen in config.sensors:
            for ctrl in config.controllers:
                scenario_dict: dict[str, Any] | None = None
                if forest is not None:
                    d = forest.to_dict()
                    d["controller"] = dataclasses.replace(forest, controller=ctrl.params).to_dict()["controller"]
                    if sen.sensor is not None:
                        d["sensor"] = dataclasses.replace(forest, sensor=sen.sensor).to_dict()["sensor"]
                    scenario_dict = d
                payload = {
                    "task": f"{env_name}|{ctrl.name}|{sen.name}",
                    "environment": env_name,
                    "env_index": e,
                    "env_seed": seed,
                    "controller": ctrl.name,
                    "sensor": sen.name,
                    "scenario": scenario_dict,
                    "fit": config.fit,
                    "verify": config.verify,
                    "run_verify": config.run_verify,
                    "error": error,
                }
                tasks.append(Task(str(payload["task"]), _task_key(payload), payload))
    return tasks


COLUMNS = (
    "task", "key", "environment", "env_index", "env_seed", "n_obstacles", "controller", "kind", "gains",
    "sensor", "rays", "fov_deg", "max_range", "status", "certified_fraction", "certified_lo", "certified_hi",
    "safe_fraction", "safe_lo", "safe_hi", "safe_fraction_of_free", "crash_rate", "tightness",
    "true_loop_n", "counterexamples", "counterexample_states", "fit_rms_psi", "seconds_fit",
    "seconds_barriers", "seconds_safe_set", "seconds_total", "obstruction", "reasons", "error", "worker",
)
"""Columns of ``results.csv``, one row per task."""

_OPTIONAL = {"obstruction"}
"""Columns that files written by earlier versions lack (read as empty)."""

_NUMERIC = {
    "env_index", "env_seed", "n_obstacles", "rays", "fov_deg", "max_range", "certified_fraction", "certified_lo",
    "certified_hi", "safe_fraction", "safe_lo", "safe_hi", "safe_fraction_of_free", "crash_rate", "tightness",
    "true_loop_n", "counterexamples", "fit_rms_psi", "seconds_fit", "seconds_barriers", "seconds_safe_set",
    "seconds_total",
}


def _blank_row(payload: Mapping[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = dict.fromkeys(COLUMNS, "")
    for k in ("task", "environment", "env_index", "env_seed", "controller", "sensor"):
        row[k] = payload.get(k, "")
    row["key"] = _task_key(payload) if "scenario" in payload else ""
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    d = payload.get("scenario")
    if isinstance(d, dict):
        with contextlib.suppress(Exception):
            row["n_obstacles"] = len(d.get("obstacles", []))
            c = dict(d["controller"])
            row["kind"] = c.pop("kind", "")
            row["gains"] = json.dumps({k: v for k, v in c.items() if k in {g.name for g in CONTROLLER_GAINS.get(
                str(row["kind"]), ())}}, sort_keys=False)
            row["rays"], row["fov_deg"], row["max_range"] = (d["sensor"][k] for k in ("rays", "fov_deg", "max_range"))
    return row


def _run_one(payload: Mapping[str, Any], row: dict[str, Any]) -> None:
    """Fill ``row`` with the results of one task (raises on failure)."""
    if payload.get("error"):
        raise RuntimeError(payload["error"])
    scenario = scenario_from_dict(payload["scenario"], source=f"{payload['task']}")
    opts = _verify_options(payload["fit"], payload["verify"])
    t0 = time.perf_counter()
    if payload.get("run_verify", True):
        v = verify(scenario, opts)
        safe = v.safe
        row["status"] = "verified" if v.verified else "failed"
        row["certified_fraction"] = v.certified_fraction
        row["certified_lo"], row["certified_hi"] = v.certified_interval
        row["tightness"] = "" if v.tightness is None else v.tightness
        row["true_loop_n"] = v.true_loop.n
        row["counterexamples"] = v.true_loop.collisions
        row["counterexample_states"] = json.dumps(v.true_loop.counterexamples[:10].tolist())
        row["fit_rms_psi"] = float(v.fit_report.rms[2])
        row["seconds_fit"] = v.seconds.get("fit", "")
        row["seconds_barriers"] = v.seconds.get("barriers_wall", "")
        row["seconds_safe_set"] = v.seconds.get("safe_set", "")
        row["obstruction"] = v.obstruction
        row["reasons"] = "; ".join(v.reasons)[:500]
    else:
        safe = estimate_safe_fraction(scenario, opts.sampling.safe_set or 500, opts.sampling.seed, opts.simulate)
        row["status"] = "simulated"
        row["seconds_safe_set"] = time.perf_counter() - t0
    if safe is not None:
        row["safe_fraction"] = safe.fraction
        row["safe_lo"], row["safe_hi"] = safe.interval
        row["safe_fraction_of_free"] = safe.fraction_of_free
        row["crash_rate"] = 1.0 - safe.fraction_of_free
    row["seconds_total"] = time.perf_counter() - t0


def run_task(payload: Mapping[str, Any]) -> dict[str, Any]:
    """Run one campaign task and return its row; an exception becomes ``status = "error"``.

    This is the function the workers run (module level, so that it pickles by name).
    """
    restore_malloc_thresholds()  # no-op outside Dask workers
    row = _blank_row(payload)
    try:
        _run_one(payload, row)
    except Exception as exc:
        row["status"] = "error"
        row["error"] = f"{type(exc).__name__}: {exc}"[:1000]
        tb = traceback.extract_tb(exc.__traceback__)
        if tb:
            row["error"] += f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})"
    return row



# ----------------------------------------------------------------------------- results file



def _parse_row(raw: Mapping[str, str | None]) -> dict[str, Any] | None:
    if any(raw.get(c) is None for c in COLUMNS if c not in _OPTIONAL) or not raw.get("key") or not raw.get("status"):
        return None  # a torn line (the campaign was killed while writing it)
    row: dict[str, Any] = {}
    for c in COLUMNS:
        v = raw.get(c) or ""
        if c in _NUMERIC:
            try:
                row[c] = float(v) if v != "" else math.nan
            except ValueError:
                row[c] = math.nan
        else:
            row[c] = v
    return row


def read_results(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a ``results.csv`` (numbers as floats, blanks as NaN); torn lines are skipped."""
    p = Path(path)
    if not p.exists():
        return []
    with p.open(newline="", encoding="utf-8") as fh:
        rows = [_parse_row(r) for r in csv.DictReader(fh)]
    return [r for r in rows if r is not None]


def _rewrite(path: Path, keep: Sequence[Mapping[str, Any]]) -> None:
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for r in keep:
            w.writerow({c: ("" if isinstance(r[c], float) and math.isnan(r[c]) else r[c]) for c in COLUMNS})
    tmp.replace(path)


@dataclass(frozen=True)
class CampaignRun:
    """What :func:`run_campaign` did.

    Attributes
    ----------
    rows
        The rows of the campaign's current tasks (old and new), in task order.
    ran, skipped, errors
        Tasks run now, tasks skipped because their row was there, rows with an error.
    seconds
        Wall time of this run [s].
    results
        Path of ``results.csv``.
    """

    rows: list[dict[str, Any]]
    ran: int
    skipped: int
    errors: int
    seconds: float
    results: Path


def run_campaign(
    config: CampaignConfig,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    retry_errors: bool = False,
    progress: bool = True,
    tasks: Sequence[Task] | None = None,
) -> CampaignRun:
    """Run every task of a campaign that has no row yet, appending each row as it finishes.

    Parameters
    ----------
    config
        The campaign.
    out_dir
        Folder of ``results.csv`` (created); re-running with the same folder resumes.
    workers
        Local worker processes (default: every core; 1: in this process).
    scheduler
        Dask distributed scheduler address: run the tasks there instead.
    retry_errors
        Run the tasks whose row records an error again (their old rows are dropped).
    progress
        Show a tqdm progress bar with an ETA on stderr.
    tasks
        The tasks (default :func:`make_tasks`).

    Returns
    -------
    CampaignRun
    """
    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "results.csv"
    all_tasks = list(tasks) if tasks is not None else make_tasks(config)
    old = read_results(path)
    torn = path.exists() and path.stat().st_size > 0 and not path.read_bytes().endswith(b"\n")
    if path.exists() and path.stat().st_size > 0:
        with path.open(newline="", encoding="utf-8") as fh:
            torn = torn or next(csv.reader(fh), []) != list(COLUMNS)  # an earlier version's header: rewrite
    if retry_errors and any(r["status"] == "error" for r in old):
        old = [r for r in old if r["status"] != "error"]
        torn = True
    if torn:
        _rewrite(path, old)
    done = {r["key"]: r for r in old}
    pending = [t for t in all_tasks if t.key not in done]
    from tqdm import tqdm

    bar = tqdm(total=len(all_tasks), initial=len(all_tasks) - len(pending), desc=config.name, unit="task",
               disable=not progress, file=sys.stderr, dynamic_ncols=True)
    new_file = not path.exists() or path.stat().st_size == 0
    errors = 0
    with path.open("a", newline="", encoding="utf-8") as fh, bar:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        if new_file:
            writer.writeheader()
            fh.flush()
        for i, row, exc in execute(run_task, [t.payload for t in pending], workers=workers, scheduler=scheduler):
            if exc is not None or not isinstance(row, dict):  # the worker itself failed
                row = _blank_row(pending[i].payload)
                row["status"], row["error"] = "error", f"{type(exc).__name__}: {exc}"[:1000]
            row["key"] = pending[i].key
            writer.writerow(row)
            fh.flush()
            errors += row["status"] == "error"
            bar.update(1)
            bar.set_postfix(errors=errors, refresh=False)
    rows_by_key = {r["key"]: r for r in read_results(path)}
    rows = [rows_by_key[t.key] for t in all_tasks if t.key in rows_by_key]
    _write_parquet(rows, out / "results.parquet")
    return CampaignRun(
        rows=rows, ran=len(pending), skipped=len(all_tasks) - len(pending),
        errors=sum(r["status"] == "error" for r in rows), seconds=time.perf_counter() - t0, results=path,
    )


def _write_parquet(rows: Sequence[Mapping[str, Any]], path: Path) -> Path | None:
    """A columnar copy of the rows, when pyarrow is installed (the CSV is the durable log)."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    table = pa.table({c: [r[c] for r in rows] for c in COLUMNS}) if rows else pa.table({c: [] for c in COLUMNS})
    pq.write_table(table, path)
    return path
