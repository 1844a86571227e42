"""Campaigns: config, tasks, resumability, failing tasks, the Dask path, statistics, tuning."""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
import platform
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

import uavcert.campaign._tasks as campaign
from uavcert.campaign import (
    campaign_from_dict,
    campaign_statistics,
    execute,
    load_campaign,
    make_tasks,
    mean_interval,
    paired_comparison,
    read_results,
    run_campaign,
    tune,
    write_summary,
    write_tuned,
)
from uavcert.cli import main
from uavcert.errors import ScenarioError
from uavcert.scenario import load_scenario

# Simulation-only tasks (no fit, no SOS): a fraction of a second each.
SIM = {
    "format": "uavcert.campaign/1",
    "name": "sim",
    "environments": {"count": 3, "obstacles": [1, 2], "seed": 5},
    "controllers": [{"kind": "reactive"}, {"kind": "optical_flow", "name": "flow"}],
    "verify": {"enabled": False, "safe_set_samples": 24},
}
# Tiny verifications: degree-2 barriers on a few hundred samples.
TINY_VERIFY = {"samples": 400, "barrier_degree": 2, "check_samples": 200, "volume_samples": 1000,
               "true_loop_samples": 10, "safe_set_samples": 24}


def config(**changes):
    d = json.loads(json.dumps(SIM))
    d.update(changes)
    return campaign_from_dict(d, source="test.toml")


def rows_of(path: Path) -> list[dict]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


# ------------------------------------------------------------------ config and tasks


def test_example_config_loads():
    c = load_campaign(Path(__file__).parent.parent / "examples" / "campaign-small.toml")
    assert c.environments.count == 4 and len(c.controllers) == 2
    assert len(make_tasks(c)) == 8


def test_verify_method_picks_the_preset():
    assert config().verify_options().robust is False
    trusted = config(verify={"method": "trusted", "samples": 1000}).verify_options()
    assert trusted.robust and trusted.guards is not None and trusted.fit.kinematics == "exact"
    assert trusted.fit.samples == 1000 and trusted.collar == 1.5


def test_gain_lists_expand_and_sensors_multiply():
    c = config(
        controllers=[{"kind": "reactive", "c1": [0.5, 2.0]}, {"kind": "nearest", "name": "near", "k": 8.0}],
        sensors=[{"rays": 31}, {"name": "wide", "fov_deg": 140.0}],
    )
    assert [x.name for x in c.controllers] == ["reactive[c1=0.5]", "reactive[c1=2]", "near"]
    assert [s.name for s in c.sensors] == ["rays31-fov100-range25", "wide"]
    assert c.controllers[0].params.c1 == 0.5 and c.controllers[2].params.gain("k") == 8.0
    tasks = make_tasks(c)
    assert len(tasks) == 3 * 3 * 2 and len({t.key for t in tasks}) == len(tasks) == len({t.id for t in tasks})
    assert {t.payload["scenario"]["sensor"]["rays"] for t in tasks} == {31, 101}
    # Inputs are small: a scenario dictionary and the options, no arrays.
    assert max(len(json.dumps(t.payload)) for t in tasks) < 20_000
    # Deterministic: the same config gives the same tasks.
    assert [t.key for t in make_tasks(c)] == [t.key for t in tasks]


def test_environments_follow_the_distribution():
    c = config(environments={"count": 6, "obstacles": [2, 4], "radius": [0.5, 1.0], "seed": 11})
    tasks = make_tasks(c)[::2]
    counts = [len(t.payload["scenario"]["obstacles"]) for t in tasks]
    assert all(2 <= n <= 4 for n in counts) and [t.payload["env_seed"] for t in tasks] == list(range(11, 17))
    dens = config(environments={"count": 2, "density": [0.4, 0.4]})  # 0.4 per 100 m^2 of 24 x 42 m
    assert [len(t.payload["scenario"]["obstacles"]) for t in make_tasks(dens)[::2]] == [4, 4]


@pytest.mark.parametrize(
    ("change", "field", "reason"),
    [
        ({"format": "x"}, "format", "uavcert.campaign/1"),
        ({"colour": 1}, "colour", "unknown key"),
        ({"environments": {"count": 0}}, "environments.count", ">= 1"),
        ({"environments": {"obstacles": [3, 1]}}, "environments.obstacles", "lo <= hi"),
        ({"environments": {"obstacles": [1, 2], "density": [0.1, 0.2]}}, "environments.density", "not both"),
        ({"environments": {"base": "nowhere"}}, "environments.base", "no such file"),
        ({"controllers": []}, "controllers", "non-empty"),
        ({"controllers": [{"kind": "nearest", "c1": 1.0}]}, "controllers[0].c1", "unknown key"),
        ({"controllers": [{"kind": "pid"}]}, "controllers[0].kind", "unknown controller"),
        ({"controllers": [{"kind": "reactive", "c1": []}]}, "controllers[0].c1", "empty list"),
        ({"controllers": [{"kind": "reactive"}, {"kind": "nearest", "k": [], "d0": [4.0, 8.0]}]},
         "controllers[1].k", "empty list"),
        ({"controllers": [{"kind": "nearest"}, {"kind": "nearest"}]}, "controllers", "names must differ"),
        ({"sensors": [{"rays": 0}]}, "sensors[0].rays", ">= 1"),
        ({"verify": {"sample": 10}}, "verify.sample", "unknown key"),
        ({"verify": {"barrier_degree": 3}}, "verify", "barrier_degree"),
        ({"verify": {"method": "fancy"}}, "verify.method", "'paper' or 'trusted'"),
        ({"tune": {"gains": {"k": [1, 2]}}}, "tune.gains.k", "not a gain of 'reactive'"),
        ({"tune": {"gains": {"c3": [0, 2]}}}, "tune.gains.c3", "lo > 0"),
        ({"tune": {"controller": "nope", "gains": {"c1": [0, 1]}}}, "tune.controller", "no controller"),
    ],
)
def test_bad_config_names_file_and_field(change, field, reason):
    with pytest.raises(ScenarioError) as exc:
        config(**change)
    assert exc.value.path == "test.toml" and exc.value.field == field, str(exc.value)
    assert reason in exc.value.reason


# ------------------------------------------------------------------ resumability


def test_rerun_skips_finished_tasks_and_recomputes_a_deleted_row(tmp_path, monkeypatch):
    c = config()
    first = run_campaign(c, tmp_path, workers=2, progress=False)
    assert (first.ran, first.skipped, first.errors) == (6, 0, 0)
    assert [r["status"] for r in first.rows] == ["simulated"] * 6
    assert all(0.0 <= r["crash_rate"] <= 1.0 for r in first.rows)
    before = (tmp_path / "results.csv").read_text()

    calls = []
    real = campaign._run_one
    monkeypatch.setattr(campaign, "_run_one", lambda p, row: (calls.append(p["task"]), real(p, row)))
    again = run_campaign(c, tmp_path, workers=1, progress=False)
    assert (again.ran, again.skipped, calls) == (0, 6, [])
    assert (tmp_path / "results.csv").read_text() == before

    # Delete one row: only that task runs again, and gives the same numbers.
    rows = rows_of(tmp_path / "results.csv")
    gone = rows.pop(3)
    with (tmp_path / "results.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=campaign.COLUMNS)
        w.writeheader()
        w.writerows(rows)
    third = run_campaign(c, tmp_path, workers=1, progress=False)
    assert (third.ran, third.skipped, calls) == (1, 5, [gone["task"]])
    redone = next(r for r in third.rows if r["task"] == gone["task"])
    assert redone["crash_rate"] == float(gone["crash_rate"]) and len(third.rows) == 6


def test_torn_last_line_is_dropped_and_rerun(tmp_path):
    c = config(environments={"count": 1, "obstacles": [1, 1]})
    run_campaign(c, tmp_path, workers=1, progress=False)
    path = tmp_path / "results.csv"
    text = path.read_bytes()
    path.write_bytes(text[: len(text) - 40])  # killed while writing the last row
    damaged: list = []
    assert len(read_results(path, damaged)) == 1
    assert [d.line for d in damaged] == [3] and damaged[0].reason.startswith("no line ending")
    again = run_campaign(c, tmp_path, workers=1, progress=False)
    assert again.ran == 1 and len(read_results(path)) == 2 and len(rows_of(path)) == 2
    (side,) = rows_of(tmp_path / "results.damaged.csv")
    assert side["line"] == "3" and side["text"].encode() == text.splitlines()[2][:-38]


def test_a_torn_header_starts_afresh_and_a_foreign_header_is_an_error(tmp_path):
    c = config(environments={"count": 1, "obstacles": [1, 1]})
    path = tmp_path / "results.csv"
    path.write_text("task,key,envi")  # killed while writing the header
    assert run_campaign(c, tmp_path, workers=1, progress=False).ran == 2 and len(read_results(path)) == 2
    path.write_text("name,value\nx,1\n")
    with pytest.raises(ScenarioError, match="line 1: not the header of a uavcert results file"):
        run_campaign(c, tmp_path, workers=1, progress=False)
    assert path.read_text() == "name,value\nx,1\n"


def test_damaged_lines_are_reported_moved_aside_and_their_tasks_rerun(tmp_path, capsys):
    c = config(environments={"count": 3, "obstacles": [1, 1]})
    first = run_campaign(c, tmp_path, workers=1, progress=False)
    path = tmp_path / "results.csv"
    header, *good = path.read_bytes().decode().split("\r\n")[:-1]
    assert len(good) == 6 and [r["key"] for r in first.rows] == [g.split(",")[1] for g in good]
    fields = list(csv.reader(good))
    crash = campaign.COLUMNS.index("crash_rate")
    open_quote = '"' + good[1]  # an unterminated quote at the start of the row
    short = good[3].rsplit(",", 1)[0]  # the last field gone: one field short
    buf = io.StringIO()
    csv.writer(buf, lineterminator="").writerow(fields[4][:crash] + ["abc"] + fields[4][crash + 1:])
    not_a_number = buf.getvalue()
    lines = [header, good[0], open_quote, good[2], short, not_a_number, good[5], "garbage"]
    latin1 = good[5].replace(",", ",caf\xe9", 1)  # a text field in Latin-1: not UTF-8
    path.write_bytes(("\r\n".join(lines) + "\r\n").encode() + latin1.encode("latin-1") + b"\r\n")
    not_utf8 = latin1.replace("\xe9", "\\xe9")

    damaged: list = []
    rows = read_results(path, damaged)
    # The row after the open quote survives: a multi-line reader took it into the quoted field.
    assert [r["key"] for r in rows] == [first.rows[i]["key"] for i in (0, 2, 5)]
    assert [(d.line, d.text) for d in damaged] == [(3, open_quote), (5, short), (6, not_a_number), (8, "garbage"),
                                                   (9, not_utf8)]
    reasons = [d.reason for d in damaged]
    n = len(campaign.COLUMNS)
    assert reasons[0] == "unterminated quote" and reasons[1] == f"{n - 1} fields, expected {n}"
    assert reasons[2] == "crash_rate = 'abc' is not a number" and reasons[3] == f"1 fields, expected {n}"
    assert reasons[4] == "not UTF-8 (its bad bytes are shown as \\xNN)"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert len(read_results(path)) == 3
    assert [str(w.message) for w in caught] == [d.message(path) for d in damaged]
    assert str(caught[0].message) == f"{path}: line 3: damaged row (unterminated quote)"

    again = run_campaign(c, tmp_path, workers=1, progress=False)
    assert (again.ran, again.skipped) == (3, 3) and [d.line for d in again.damaged] == [3, 5, 6, 8, 9]
    err = capsys.readouterr().err
    assert err.count("moved to results.damaged.csv, its task runs again") == 5 and "line 6:" in err
    text = path.read_bytes().decode().split("\r\n")
    assert text[:4] == [header, good[0], good[2], good[5]]  # the good rows, kept exactly
    assert len(text) == 8 and text[-1] == ""
    assert [r["task"] for r in again.rows] == [r["task"] for r in first.rows]
    assert [r["crash_rate"] for r in again.rows] == [r["crash_rate"] for r in first.rows]
    side = rows_of(tmp_path / "results.damaged.csv")
    assert [(d["line"], d["text"]) for d in side] == [("3", open_quote), ("5", short), ("6", not_a_number),
                                                      ("8", "garbage"), ("9", not_utf8)]
    assert side[0]["reason"] == "unterminated quote" and side[0]["moved_at"].endswith("Z")
    # Nothing left to move: a third run neither re-runs nor reports anything.
    third = run_campaign(c, tmp_path, workers=1, progress=False)
    assert (third.ran, third.damaged) == (0, ()) and len(rows_of(tmp_path / "results.damaged.csv")) == 5


def test_line_breaks_in_an_error_stay_on_one_line_of_the_file(tmp_path, monkeypatch):
    def two_lines(payload, row):
        raise RuntimeError("first line\nsecond line\r\nthird")

    monkeypatch.setattr(campaign, "_run_one", two_lines)
    c = config(environments={"count": 1, "obstacles": [1, 1]})
    run_campaign(c, tmp_path, workers=1, progress=False)
    assert len((tmp_path / "results.csv").read_bytes().split(b"\n")) == 4  # header, 2 rows, final ""
    damaged: list = []
    rows = read_results(tmp_path / "results.csv", damaged)
    assert damaged == [] and rows[0]["error"].startswith("RuntimeError: first line second line third (at ")


def test_a_results_file_of_an_earlier_version_is_kept_and_given_the_new_columns(tmp_path):
    c = config(environments={"count": 1, "obstacles": [1, 1]})
    first = run_campaign(c, tmp_path, workers=1, progress=False)
    path = tmp_path / "results.csv"
    old_columns = [k for k in campaign.COLUMNS if k != "obstruction"]
    rows = rows_of(path)
    with path.open("w", newline="") as fh:  # as written before the obstruction column
        w = csv.DictWriter(fh, fieldnames=old_columns, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    again = run_campaign(c, tmp_path, workers=1, progress=False)
    assert (again.ran, again.skipped) == (0, first.ran)
    with path.open(newline="") as fh:
        assert next(csv.reader(fh)) == list(campaign.COLUMNS)
    assert [r["crash_rate"] for r in again.rows] == [r["crash_rate"] for r in first.rows]


def test_changed_settings_are_new_tasks(tmp_path):
    d = json.loads(json.dumps(SIM))
    d["environments"]["count"] = 1
    run_campaign(campaign_from_dict(d), tmp_path, workers=1, progress=False)
    d["verify"]["safe_set_samples"] = 20
    changed = run_campaign(campaign_from_dict(d), tmp_path, workers=1, progress=False)
    assert changed.ran == 2 and len(changed.rows) == 2  # the old rows stay in the file but are not these tasks
    assert len(read_results(tmp_path / "results.csv")) == 4


# ------------------------------------------------------------------ failing tasks


def test_a_failing_task_is_recorded_and_the_campaign_goes_on(tmp_path, monkeypatch):
    real = campaign._run_one

    def flaky(payload, row):
        if payload["controller"] == "flow" and payload["env_index"] == 1:
            raise RuntimeError("solver exploded")
        real(payload, row)

    monkeypatch.setattr(campaign, "_run_one", flaky)
    c = config()
    run = run_campaign(c, tmp_path, workers=2, progress=False)  # forked workers see the patch
    assert run.ran == 6 and run.errors == 1
    bad = [r for r in run.rows if r["status"] == "error"]
    assert len(bad) == 1 and bad[0]["controller"] == "flow" and bad[0]["env_index"] == 1
    assert bad[0]["error"].startswith("RuntimeError: solver exploded")
    assert sum(r["status"] == "simulated" for r in run.rows) == 5
    stats = campaign_statistics(run.rows)
    assert stats["n_errors"] == 1 and stats["groups"]["flow"]["n_error"] == 1
    assert stats["groups"]["flow"]["crash_rate"]["n"] == 2
    # Errors are finished tasks unless asked to retry; a retry runs only that one.
    assert run_campaign(c, tmp_path, workers=1, progress=False).ran == 0
    monkeypatch.setattr(campaign, "_run_one", real)
    retry = run_campaign(c, tmp_path, workers=1, progress=False, retry_errors=True)
    assert retry.ran == 1 and retry.errors == 0 and len(read_results(tmp_path / "results.csv")) == 6


def test_an_environment_that_cannot_be_built_fails_its_tasks_only(tmp_path):
    c = config(environments={"count": 2, "obstacles": [40, 40], "radius": [4.0, 4.0]})
    run = run_campaign(c, tmp_path, workers=2, progress=False)
    assert run.errors == 4 and all("could not place" in r["error"] for r in run.rows)
    assert all(r["environment"].startswith("random-s") for r in run.rows)


def test_execute_reports_exceptions_in_place():
    out = sorted(execute(math.sqrt, [4.0, -1.0, 9.0], workers=2), key=lambda t: t[0])
    assert [(i, r) for i, r, _ in out] == [(0, 2.0), (1, None), (2, 3.0)]
    assert isinstance(out[1][2], ValueError)


# ------------------------------------------------------------------ Dask


@pytest.mark.e2e
def test_local_cluster_gives_the_same_rows(tmp_path):
    distributed = pytest.importorskip("distributed")
    c = config(environments={"count": 2, "obstacles": [1, 2], "seed": 5})
    tiny = config(verify=TINY_VERIFY, environments={"count": 1, "obstacles": [1, 1]}, controllers=[{"kind": "nearest"}])
    local = run_campaign(c, tmp_path / "local", workers=1, progress=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        remote = run_campaign(c, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False)
        assert remote.ran == 4 and remote.errors == 0
        assert run_campaign(c, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False).ran == 0
        verified = run_campaign(tiny, tmp_path / "verify", scheduler=cluster.scheduler_address, progress=False)
    for a, b in zip(local.rows, remote.rows, strict=True):
        assert a["task"] == b["task"] and a["status"] == b["status"] == "simulated"
        assert a["crash_rate"] == b["crash_rate"] and a["safe_fraction"] == b["safe_fraction"]
    (row,) = verified.rows
    assert row["status"] in ("verified", "failed") and math.isfinite(row["fit_rms_psi"]), row["error"]


# ------------------------------------------------------------------ statistics


T_975_2 = 4.302652729911275  # Student t quantile, 2 degrees of freedom (tables)
T_975_3 = 3.182446305284263


def test_mean_interval_by_hand():
    m, lo, hi = mean_interval([0.1, 0.4, 0.7, math.nan])
    half = T_975_2 * 0.3 / math.sqrt(3)  # sample std of (0.1, 0.4, 0.7) is 0.3
    assert m == pytest.approx(0.4) and lo == pytest.approx(0.4 - half) and hi == pytest.approx(0.4 + half)
    assert mean_interval([0.1, 0.4, 0.7], clip=(0.0, 1.0)) == (pytest.approx(0.4), 0.0, 1.0)
    assert mean_interval([2.0]) == (2.0, 2.0, 2.0)
    assert all(math.isnan(v) for v in mean_interval([]))


def wilcoxon_exact(d):
    """Two-sided exact signed-rank p-value by enumerating all sign patterns (no ties in |d|)."""
    ranks = np.argsort(np.argsort(np.abs(d))) + 1
    w_obs = ranks[np.asarray(d) > 0].sum()
    total = ranks.sum()
    stats = [sum(r for r, s in zip(ranks, signs) if s) for signs in itertools.product([0, 1], repeat=len(d))]
    lo = min(w_obs, total - w_obs)
    return min(1.0, 2 * np.mean([w <= lo for w in stats]))


def test_paired_comparison_by_hand():
    a = [0.30, 0.10, 0.50, 0.20, math.nan]
    b = [0.10, 0.15, 0.20, 0.10, 0.40]
    r = paired_comparison(a, b)
    d = [0.20, -0.05, 0.30, 0.10]
    half = T_975_3 * np.std(d, ddof=1) / 2
    assert r["n"] == 4 and r["mean"] == pytest.approx(0.1375)
    assert r["lo"] == pytest.approx(0.1375 - half) and r["hi"] == pytest.approx(0.1375 + half)
    assert (r["a_better"], r["b_better"]) == (3, 1)
    assert r["wilcoxon_p"] == pytest.approx(wilcoxon_exact(d))  # = 2 * 2/16 = 0.25
    assert paired_comparison([0.0, 0.0], [0.0, 0.0])["wilcoxon_p"] == 1.0
    assert math.isnan(paired_comparison([], [])["wilcoxon_p"])


def hand_rows():
    def row(env, ctrl, status, cf, crash, tight=math.nan):
        return {"task": f"{env}|{ctrl}|base", "key": f"{env}{ctrl}", "environment": env, "controller": ctrl,
                "kind": "reactive", "sensor": "base", "status": status, "certified_fraction": cf,
                "crash_rate": crash, "safe_fraction": 1 - crash, "tightness": tight, "counterexamples": 0.0,
                "seconds_total": 1.0, "error": ""}

    rows = [
        row("e0", "A", "verified", 0.3, 0.01, 0.5), row("e0", "B", "failed", 0.0, 0.02),
        row("e1", "A", "failed", 0.0, 0.03), row("e1", "B", "failed", 0.0, 0.01),
        row("e2", "A", "verified", 0.6, 0.00, 0.8), row("e2", "B", "verified", 0.2, 0.04, 0.4),
        row("e3", "A", "error", math.nan, math.nan), row("e3", "B", "verified", 0.4, 0.00, 0.6),
    ]
    # B's failures: one initial set straddles an obstacle, one only has a model that hits.
    for r, why in zip(rows, ["none", "straddled", "crash", "model", "none", "none", "", "none"], strict=True):
        r["obstruction"] = why
    return rows


def test_campaign_statistics_by_hand():
    s = campaign_statistics(hand_rows())
    a, b = s["groups"]["A"], s["groups"]["B"]
    assert (a["n"], a["n_error"], a["n_verified"], b["n_verified"]) == (4, 1, 2, 2)
    assert a["verified_rate"] == pytest.approx(2 / 3) and b["verified_rate"] == pytest.approx(0.5)
    lo, hi = a["verified_interval"]
    z = 1.959963984540054
    centre, half = (2 / 3 + z * z / 6) / (1 + z * z / 3), z * math.sqrt(2 / 27 + z * z / 36) / (1 + z * z / 3)
    assert lo == pytest.approx(centre - half) and hi == pytest.approx(centre + half)
    # Mean certified fraction over A's three good tasks: (0.3 + 0 + 0.6) / 3, sample std 0.3.
    assert a["certified_fraction"]["mean"] == pytest.approx(0.3)
    # 0.3 -/+ 4.303 * 0.3 / sqrt(3) = 0.3 -/+ 0.745, clipped to the range of a fraction.
    assert (a["certified_fraction"]["lo"], a["certified_fraction"]["hi"]) == (0.0, 1.0)
    half = T_975_3 * np.std([0.02, 0.01, 0.04, 0.0], ddof=1) / 2
    assert b["crash_rate"]["hi"] == pytest.approx(0.0175 + half) and b["crash_rate"]["lo"] == max(0.0, 0.0175 - half)
    assert b["crash_rate"]["mean"] == pytest.approx(0.0175) and a["tightness"]["mean"] == pytest.approx(0.65)
    # Ruled out for any continuous model: A's e1 (crash); B's e0 (straddled), not e1 (model).
    assert (a["n_ruled_out"], b["n_ruled_out"]) == (1, 1)
    (pair,) = s["pairs"]
    assert (pair["a"], pair["b"], pair["environments"]) == ("A", "B", 3)  # e3 is left out: A errored there
    assert pair["certified_fraction"]["mean"] == pytest.approx((0.3 + 0.0 + 0.4) / 3)
    assert pair["crash_rate"]["mean"] == pytest.approx((-0.01 + 0.02 - 0.04) / 3)


def test_summary_files(tmp_path):
    c = config()
    paths = write_summary(c, tmp_path, hand_rows())
    assert {"json", "figure", "html"} <= set(paths) and paths["figure"].stat().st_size > 5000
    page = paths["html"].read_text()
    assert "Paired comparisons" in page and "A - B" in page and "campaign.png" in page
    data = json.loads(paths["json"].read_text())
    assert data["groups"]["A"]["n_verified"] == 2


# ------------------------------------------------------------------ tuning


def test_tune_finds_the_best_gain_and_writes_a_scenario(tmp_path, monkeypatch):
    # A stand-in for verify: certified fraction 1 - (c1 - 2)^2 / 4, so the best c1 is 2.
    def fake(payload, row):
        c1 = payload["scenario"]["controller"]["c1"]
        row.update(status="verified", certified_fraction=max(0.0, 1 - (c1 - 2.0) ** 2 / 4), safe_fraction_of_free=1.0)

    monkeypatch.setattr(campaign, "_run_one", fake)
    c = config(tune={"controller": "reactive", "gains": {"c1": [0.1, 4.0]}, "train": 2, "test": 1,
                     "maxiter": 6, "popsize": 3, "seed": 1})
    res = tune(c, workers=1)
    # 5 candidates x 7 populations, each distinct point evaluated once; the start is a candidate.
    gains = [t["gains"]["c1"] for t in res.trials]
    assert 20 <= len(gains) <= 35 and len(set(gains)) == len(gains) and gains[0] == 1.0
    assert abs(res.controller.c1 - 2.0) < 0.25 and res.train["certified_fraction"] > 0.98
    assert res.test["best"]["certified_fraction"][0] > res.test["start"]["certified_fraction"][0]
    scen, report = write_tuned(c, res, tmp_path / "best.toml")
    s = load_scenario(scen)
    assert s.controller.c1 == res.controller.c1 and s.controller.c3 == 12.0 and s.obstacles
    assert json.loads(report.read_text())["best_gains"]["c1"] == res.controller.c1


# ------------------------------------------------------------------ command line


def write_toml(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


SIM_TOML = """format = "uavcert.campaign/1"
name = "cli"
[environments]
count = 2
obstacles = [1, 1]
[[controllers]]
kind = "reactive"
[[controllers]]
kind = "nearest"
[verify]
enabled = false
safe_set_samples = 16
"""


def test_cli_campaign_and_resume(tmp_path, capsys):
    cfg = write_toml(tmp_path / "c.toml", SIM_TOML)
    assert main(["campaign", str(cfg), "--out", str(tmp_path / "o"), "--workers", "2", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "ran 4 tasks, skipped 0" in out and "paired reactive - nearest" in out
    assert (tmp_path / "o" / "summary.html").exists() and (tmp_path / "o" / "campaign.png").exists()
    assert main(["campaign", str(cfg), "--out", str(tmp_path / "o"), "--no-progress", "--no-figures"]) == 0
    assert "ran 0 tasks, skipped 4" in capsys.readouterr().out


def test_cli_bad_config_is_one_line_exit_2(tmp_path, capsys):
    cfg = write_toml(tmp_path / "c.toml", SIM_TOML.replace("count = 2", "count = -2"))
    assert main(["campaign", str(cfg), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: c.toml: environments.count: must be a whole number >= 1, got -2"]
    assert main(["tune", str(cfg).replace("c.toml", "none.toml"), "--out", str(tmp_path / "b.toml")]) == 2


def test_cli_empty_gain_list_is_one_line_exit_2(tmp_path, capsys):
    # Before: a gain list [] expanded into no controller at all, and "nearest" silently left the campaign.
    cfg = write_toml(tmp_path / "c.toml", SIM_TOML.replace('kind = "nearest"\n', 'kind = "nearest"\nk = []\n'))
    assert main(["campaign", str(cfg), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: c.toml: controllers[1].k: empty list of values (give one value or a non-empty list)"]
    assert not (tmp_path / "o" / "results.csv").exists()


@pytest.mark.e2e
def test_cli_tune_tiny(tmp_path, capsys):
    text = SIM_TOML.replace("enabled = false\nsafe_set_samples = 16\n", "")
    text += "".join(f"{k} = {v}\n" for k, v in TINY_VERIFY.items())
    text += '[tune]\ncontroller = "nearest"\ngains = {k = [4.0, 32.0]}\ntrain = 1\ntest = 1\nmaxiter = 0\n'
    cfg = write_toml(tmp_path / "t.toml", text)
    assert main(["tune", str(cfg), "--out", str(tmp_path / "best.toml"), "--workers", "2"]) == 0
    out = capsys.readouterr().out
    assert "5 candidates on 1 training environments" in out and "held-out (1 environments)" in out
    best = load_scenario(tmp_path / "best.toml")
    assert best.controller.kind == "nearest" and 4.0 <= best.controller.gain("k") <= 32.0


def test_malloc_thresholds_are_restored_once_in_dask_like_workers(monkeypatch):
    import uavcert.campaign._engine as engine

    monkeypatch.setattr(engine, "_MALLOC_DONE", False)
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    assert engine.restore_malloc_thresholds() is False  # not a Dask worker: nothing to do
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "65536")
    first = engine.restore_malloc_thresholds()
    assert first is (sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc")
    assert engine.restore_malloc_thresholds() is False  # once per process


def _blas_threads(_: int) -> list[int]:
    from threadpoolctl import threadpool_info

    return sorted({int(info["num_threads"]) for info in threadpool_info()})


def test_worker_processes_run_one_blas_thread_each():
    # Two workers already fill this machine: their BLAS / OpenMP pools get one thread each.
    from threadpoolctl import threadpool_limits

    from uavcert.campaign import execute, process_map

    with threadpool_limits(limits=2):  # the parent runs two, so the workers' one is their own
        assert _blas_threads(0) == [2]
        assert process_map(2)(_blas_threads, [0, 1]) == [[1], [1]]
        assert [r for _, r, _ in execute(_blas_threads, [0, 1], workers=2)] == [[1], [1]]


def _wait_for(job: tuple[str, float]) -> bool:
    """Wait up to ``job[1]`` s for the file ``job[0]`` to exist (no file name: return at once)."""
    import pathlib

    path, limit = job
    t0 = time.monotonic()
    while path and not pathlib.Path(path).exists():
        if time.monotonic() - t0 > limit:
            return False
        time.sleep(0.02)
    return True


def test_process_imap_yields_each_result_while_later_tasks_still_run(tmp_path):
    """The second task waits for a file the caller writes only after it got the first result.

    A map that returned its results all at once would let the second task time out
    (False); in order and lazily it sees the file (True).
    """
    from uavcert.campaign import process_imap

    flag = tmp_path / "got-first"
    got = []
    for res in process_imap(2)(_wait_for, [("", 0.0), (str(flag), 30.0)]):
        got.append(res)
        flag.touch()
    assert got == [True, True]
    assert list(process_imap(1)(abs, [-1, -2, 3])) == [1, 2, 3]
    assert list(process_imap(2)(abs, [-4])) == [4]


@pytest.mark.parametrize(("change", "where"), [
    ({"environments": {"count": 100_001}}, "environments.count: exceeds the limit 100000"),
    ({"environments": {"seed": 2**40}}, "environments.seed: exceeds the limit"),
    ({"verify": {"samples": 10**12}}, "verify.samples: exceeds the limit 10000000"),
    ({"controllers": [{"kind": "reactive", "c1": list(range(40)), "c3": list(range(1, 41))}]},
     "controllers[0]: its gain lists make more than 1000 controllers"),
    ({"environments": {"count": 100_000}, "controllers": [{"kind": "reactive", "c1": list(range(11))}]},
     "make more than 1000000 tasks"),
])
def test_counts_beyond_the_limits_are_one_line_errors(change, where):
    """A campaign of 1e8 environments (or a sample count of 1e12) is refused at load time, naming the key."""
    d = {"format": "uavcert.campaign/1", "controllers": [{"kind": "reactive"}], **change}
    with pytest.raises(ScenarioError) as err:
        campaign_from_dict(d, source="c.toml")
    assert where in str(err.value) and "\n" not in str(err.value)
