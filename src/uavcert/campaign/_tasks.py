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
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uavcert.campaign._config import CampaignConfig, EnvironmentSpec, _verify_options, cell_options
from uavcert.campaign._engine import execute, restore_malloc_thresholds
from uavcert.cells import CellOptions
from uavcert.errors import ScenarioError
from uavcert.forests import random_forest
from uavcert.pipeline import verify
from uavcert.region import verify_region
from uavcert.scenario import (
    CONTROLLER_GAINS,
    Scenario,
    load_scenario,
    scenario_from_dict,
)
from uavcert.simulate import SafeSetEstimate, estimate_safe_fraction

__all__ = [
    "COLUMNS", "DAMAGED_NAME", "DamagedLine", "Task", "environment", "make_tasks", "run_task", "read_results",
    "CampaignRun", "run_campaign",
]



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
    if payload.get("cells") is not None:  # only then: the keys of global campaigns stay as they were
        # every setting the task runs with, defaults included: a changed default is another task
        cells = dataclasses.asdict(cell_options(payload["cells"]))
        if not cells["domain_rounds"]:  # growth off (None or 0): the keys of the files before growth stay
            cells.pop("domain_rounds")
            cells.pop("domain_stop")
        if not cells["cut_depth"]:  # no cuts (None or 0): the keys of the files before cuts stay
            cells.pop("cut_depth")
        if not cells["side_cells"]:  # no side pieces (None or 0): the keys of the files before them stay
            cells.pop("side_cells")
        if not cells["join"]:  # pieces not joined: the keys of the files before joined pieces stay
            cells.pop("join")
        if tuple(cells["tubes"]) == ("fitted",):  # the tubes of the files before tube shapes: their keys stay
            cells.pop("tubes")
        ident["cells"] = cells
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
                    "cells": config.cells,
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
    "certificate", "x0_coverage", "x0_coverage_lo", "x0_coverage_hi", "x0_safe_fraction", "x0_tightness",
)
"""Columns of ``results.csv``, one row per task."""

_OPTIONAL = {"obstruction", "certificate", "x0_coverage", "x0_coverage_lo", "x0_coverage_hi", "x0_safe_fraction",
             "x0_tightness"}
"""Columns that files written by earlier versions lack (read as empty)."""

_NUMERIC = {
    "env_index", "env_seed", "n_obstacles", "rays", "fov_deg", "max_range", "certified_fraction", "certified_lo",
    "certified_hi", "safe_fraction", "safe_lo", "safe_hi", "safe_fraction_of_free", "crash_rate", "tightness",
    "true_loop_n", "counterexamples", "fit_rms_psi", "seconds_fit", "seconds_barriers", "seconds_safe_set",
    "seconds_total", "x0_coverage", "x0_coverage_lo", "x0_coverage_hi", "x0_safe_fraction", "x0_tightness",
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
    run_verify, cells = payload.get("run_verify", True), payload.get("cells")
    safe: SafeSetEstimate | None = None
    if not run_verify:
        row["status"] = "simulated"
    elif cells is not None:
        _run_cells(scenario, cell_options(cells), row)
    else:
        row["certificate"] = "global"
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
    if not run_verify or cells is not None:  # the global pipeline estimates the safe set itself
        t1 = time.perf_counter()
        safe = estimate_safe_fraction(scenario, opts.sampling.safe_set or 500, opts.sampling.seed, opts.simulate)
        row["seconds_safe_set"] = time.perf_counter() - t1
    if safe is not None:
        row["safe_fraction"] = safe.fraction
        row["safe_lo"], row["safe_hi"] = safe.interval
        row["safe_fraction_of_free"] = safe.fraction_of_free
        row["crash_rate"] = 1.0 - safe.fraction_of_free
    row["seconds_total"] = time.perf_counter() - t0


def _run_cells(scenario: Scenario, opts: CellOptions, row: dict[str, Any]) -> None:
    """Fill ``row`` with a region certificate's answer (:func:`uavcert.region.verify_region`, pieces in turn).

    ``certified_fraction`` is then the certified fraction of the domain (its interval
    left empty: the region answer estimates it on 200,000 samples without one) and the
    ``x0_*`` columns hold the coverage of X0, its interval, X0's truly safe fraction and
    their ratio; ``tightness`` stays empty (it is the domain's ratio in global rows).
    """
    r = verify_region(scenario, opts)
    row["certificate"] = "cells"
    row["status"] = r.status
    row["certified_fraction"] = r.domain_fraction
    row["x0_coverage"] = r.coverage
    row["x0_coverage_lo"], row["x0_coverage_hi"] = r.coverage_interval
    row["x0_safe_fraction"] = r.safe_fraction
    row["x0_tightness"] = r.tightness
    row["true_loop_n"] = r.true_loop_runs
    row["counterexamples"] = r.true_loop_collisions
    row["seconds_barriers"] = r.seconds
    why = [f"piece {c.piece.side or '-'}: {c.why()}" for c in r.chains if not c.certified]
    row["reasons"] = "; ".join(list(r.reasons) + (why if any(c.certified for c in r.chains) else []))[:500]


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



STATUSES = ("verified", "partial", "failed", "error", "simulated")
"""Values of the ``status`` column."""

DAMAGED_NAME = "results.damaged.csv"
"""Side file (next to ``results.csv``) that damaged lines are moved to, with their line numbers."""

DAMAGED_COLUMNS = ("line", "moved_at", "reason", "text")
"""Columns of the side file: line number in ``results.csv`` when it was read, UTC time of the move,
what was wrong, and the line's original text (without its line ending)."""

_KEY_DIGITS = set("0123456789abcdef")


@dataclass(frozen=True)
class DamagedLine:
    """A line of ``results.csv`` that is not a well-formed row.

    Attributes
    ----------
    line
        Its line number in the file (1 is the header).
    text
        Its original text, without the line ending.
    reason
        What is wrong with it (wrong field count, a value that is not a number, an
        unterminated quote, a missing key or status, no line ending).
    """

    line: int
    text: str
    reason: str

    def message(self, path: str | Path) -> str:
        """One line for the user: ``results.csv: line 7: 12 fields, expected 35``."""
        return f"{path}: line {self.line}: damaged row ({self.reason})"


@dataclass(frozen=True)
class _Scan:
    header: tuple[str, ...] | None  # None: no header (an empty or missing file, or a torn header only)
    rows: list[dict[str, Any]]
    raw: list[str]  # the original text of each good row
    damaged: list[DamagedLine]
    needs_rewrite: bool  # lines to drop, an earlier header, or no final line ending


def _check_fields(fields: Sequence[str], header: Sequence[str]) -> tuple[dict[str, Any] | None, str]:
    """The row of one line's fields, or None and why it is damaged."""
    if len(fields) != len(header):
        return None, f"{len(fields)} fields, expected {len(header)}"
    raw = dict(zip(header, fields))
    key = raw.get("key", "")
    if len(key) != 16 or not set(key) <= _KEY_DIGITS:
        return None, f"key {key[:40]!r} is not a task key (16 hex digits)"
    if raw.get("status") not in STATUSES:
        return None, f"status {raw.get('status', '')[:40]!r} is not one of {', '.join(STATUSES)}"
    row: dict[str, Any] = {}
    for c in COLUMNS:
        v = raw.get(c, "")
        if c in _NUMERIC:
            try:
                row[c] = float(v) if v != "" else math.nan
            except ValueError:
                return None, f"{c} = {v[:40]!r} is not a number"
        else:
            row[c] = v
    return row, ""


def _is_utf8(data: bytes) -> bool:
    try:
        data.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return True


def _scan_results(path: Path) -> _Scan:
    """Read ``results.csv`` one physical line at a time.

    Every row the campaign writes is one line (line breaks in text fields are written as
    spaces), so a line is parsed on its own: a damaged one (an unterminated quote, a
    wrong number of fields, a value that does not parse) is reported and cannot take the
    next line with it, as a multi-line CSV reader lets an open quote do.
    """
    if not path.exists() or path.stat().st_size == 0:
        return _Scan(None, [], [], [], False)
    data = path.read_bytes()
    lines = data.split(b"\n")
    ends_with_newline = lines[-1] == b""
    if ends_with_newline:
        lines.pop()
    texts = [ln.decode("utf-8", errors="backslashreplace").removesuffix("\r") for ln in lines]
    not_utf8 = {n for n, ln in enumerate(lines, start=1) if not _is_utf8(ln)}
    head_line = texts[0]
    columns_line = ",".join(COLUMNS)
    if len(texts) == 1 and not ends_with_newline and columns_line.startswith(head_line):
        return _Scan(None, [], [], [], True)  # killed while writing the header: start afresh
    try:
        header = tuple(next(csv.reader([head_line], strict=True)))
    except (csv.Error, StopIteration):
        header = ()
    required = {c for c in COLUMNS if c not in _OPTIONAL}
    if not required <= set(header) or not set(header) <= set(COLUMNS) or len(set(header)) != len(header):
        raise ScenarioError(str(path), "line 1", "not the header of a uavcert results file; move the file away")
    rows: list[dict[str, Any]] = []
    raw: list[str] = []
    damaged: list[DamagedLine] = []
    for number, text in enumerate(texts[1:], start=2):
        if text.strip() == "":
            continue  # a blank line holds no row
        if number in not_utf8:
            row, why = None, "not UTF-8 (its bad bytes are shown as \\xNN)"
        elif text.count('"') % 2:
            row, why = None, "unterminated quote"
        else:
            try:
                fields = next(csv.reader([text], strict=True))
            except csv.Error as exc:
                row, why = None, f"not CSV ({exc})"
            else:
                row, why = _check_fields(fields, header)
        if number == len(texts) and not ends_with_newline:
            # Every row is written with its line ending: this one was cut off (the campaign was killed).
            row, why = None, f"no line ending, cut off while being written{'; ' + why if why else ''}"
        if row is None:
            damaged.append(DamagedLine(number, text, why))
        else:
            rows.append(row)
            raw.append(text)
    rewrite = bool(damaged) or not ends_with_newline or header != COLUMNS
    return _Scan(header, rows, raw, damaged, rewrite)


def read_results(path: str | Path, damaged: list[DamagedLine] | None = None) -> list[dict[str, Any]]:
    """The good rows of a ``results.csv`` (numbers as floats, blanks as NaN).

    Damaged lines (see :class:`DamagedLine`) are not rows: they are appended to
    ``damaged`` when a list is given, else each is reported with a ``UserWarning`` naming
    its line number. The file is not changed (:func:`run_campaign` moves them aside).
    """
    p = Path(path)
    scan = _scan_results(p)
    if damaged is not None:
        damaged.extend(scan.damaged)
    else:
        for d in scan.damaged:
            warnings.warn(d.message(p), stacklevel=2)
    return scan.rows


def _one_line(v: Any) -> Any:
    """Text fields without line breaks, so that every row stays one line of the file."""
    if isinstance(v, float) and math.isnan(v):
        return ""
    if isinstance(v, str) and ("\n" in v or "\r" in v):
        return v.replace("\r\n", " ").replace("\n", " ").replace("\r", " ")
    return v


def _csv_row(r: Mapping[str, Any]) -> dict[str, Any]:
    return {c: _one_line(r.get(c, "")) for c in COLUMNS}


def _move_damaged(path: Path, damaged: Sequence[DamagedLine]) -> Path:
    """Append the damaged lines to the side file (before they leave ``results.csv``)."""
    side = path.with_name(DAMAGED_NAME)
    new = not side.exists() or side.stat().st_size == 0
    stamp = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    with side.open("a", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        if new:
            w.writerow(DAMAGED_COLUMNS)
        for d in damaged:
            w.writerow([d.line, stamp, d.reason, d.text])
        fh.flush()
        os.fsync(fh.fileno())
    return side


def _rewrite(path: Path, scan: _Scan, keep: Sequence[bool] | None = None) -> None:
    """``results.csv`` with the current header and the kept rows (their original lines where possible)."""
    keep = [True] * len(scan.rows) if keep is None else keep
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for r, text, k in zip(scan.rows, scan.raw, keep, strict=True):
            if not k:
                continue
            if scan.header == COLUMNS:
                fh.write(text + "\r\n")  # kept exactly
            else:
                w.writerow(_csv_row(r))  # an earlier version's columns: written anew
        fh.flush()
        os.fsync(fh.fileno())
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
    damaged
        Damaged lines found in ``results.csv`` at the start, moved to
        ``results.damaged.csv`` (their tasks ran again).
    """

    rows: list[dict[str, Any]]
    ran: int
    skipped: int
    errors: int
    seconds: float
    results: Path
    damaged: tuple[DamagedLine, ...] = ()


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
    scan = _scan_results(path)
    if scan.damaged:
        side = _move_damaged(path, scan.damaged)  # first, so that a kill here loses no line
        for d in scan.damaged:
            print(f"{d.message(path)}; moved to {side.name}, its task runs again", file=sys.stderr, flush=True)
    keep = [not (retry_errors and r["status"] == "error") for r in scan.rows]
    if scan.needs_rewrite or not all(keep):
        _rewrite(path, scan, keep)
    old = [r for r, k in zip(scan.rows, keep, strict=True) if k]
    done = {r["key"]: r for r in old}
    pending = [t for t in all_tasks if t.key not in done]
    from tqdm import tqdm

    bar = tqdm(total=len(all_tasks), initial=len(all_tasks) - len(pending), desc=config.name, unit="task",
               disable=not progress, file=sys.stderr, dynamic_ncols=True)
    new_file = not path.exists() or path.stat().st_size == 0
    errors = 0
    results = execute(run_task, [t.payload for t in pending], workers=workers, scheduler=scheduler)
    with path.open("a", newline="", encoding="utf-8") as fh, bar, contextlib.closing(results):
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        if new_file:
            writer.writeheader()
            fh.flush()
        for i, row, exc in results:
            if exc is not None or not isinstance(row, dict):  # the worker itself failed
                row = _blank_row(pending[i].payload)
                row["status"], row["error"] = "error", f"{type(exc).__name__}: {exc}"[:1000]
            row["key"] = pending[i].key
            writer.writerow(_csv_row(row))
            fh.flush()
            errors += row["status"] == "error"
            bar.update(1)
            bar.set_postfix(errors=errors, refresh=False)
    rows_by_key = {r["key"]: r for r in _scan_results(path).rows}
    rows = [rows_by_key[t.key] for t in all_tasks if t.key in rows_by_key]
    _write_parquet(rows, out / "results.parquet")
    return CampaignRun(
        rows=rows, ran=len(pending), skipped=len(all_tasks) - len(pending),
        errors=sum(r["status"] == "error" for r in rows), seconds=time.perf_counter() - t0, results=path,
        damaged=tuple(scan.damaged),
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
