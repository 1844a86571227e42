"""Campaigns of region certificates (a ``[cells]`` table): the config, one task's row, the statistics.

The known answer: without obstacles every trajectory from X0 leaves the domain, so a
region certificate must cover all of X0 (coverage 1, status verified) for every
controller, and a paired comparison of the X0 coverage must find no difference.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from uavcert.campaign import campaign_from_dict, campaign_statistics, format_statistics, run_campaign, write_summary
from uavcert.cells import CellOptions
from uavcert.cli import main
from uavcert.errors import ScenarioError
from uavcert.scenario import load_scenario, scenario_from_dict, write_scenario

# The toy of tests/test_chain.py: slabs of 4 m, degree-4 barriers, few samples.
TOY_CELLS = {"slab_length": 4.0, "degree": 4, "runs": 60, "samples": 600, "true_loop": 200,
             "coverage_samples": 2000, "strips": 2, "min_runs": 10}


def _free_base(tmp_path):
    """forest3's aircraft, controller and X0 in a domain without obstacles, y up to -2 m."""
    d = load_scenario("forest3").to_dict()
    d["name"], d["obstacles"] = "free", []
    d["domain"]["y"], d["domain"]["x"] = [-12.0, -2.0], [-12.0, 12.0]
    return write_scenario(scenario_from_dict(d, source="free.toml"), tmp_path / "free.toml")


def _config(tmp_path, **changes):
    d = {"format": "uavcert.campaign/1", "name": "cells",
         "environments": {"base": str(_free_base(tmp_path)), "count": 1, "obstacles": [0, 0], "seed": 3},
         "controllers": [{"kind": "reactive"}, {"kind": "optical_flow", "name": "flow"}],
         "verify": {"safe_set_samples": 24}, "cells": dict(TOY_CELLS)}
    d.update(changes)
    return campaign_from_dict(d, source="cells.toml")


def test_cells_table_defaults_and_options(tmp_path):
    c = _config(tmp_path)
    assert c.cells is not None and c.cells["method"] == "paper" and c.cells["true_loop"] == 200
    from uavcert.campaign import cell_options

    assert cell_options(c.cells) == CellOptions.paper(**TOY_CELLS)
    assert _config(tmp_path, cells={"method": "trusted"}).cells == {"method": "trusted", "true_loop": 2000}


@pytest.mark.parametrize(("cells", "verify", "field"), [
    ({"bands": 3}, {}, "cells.bands"),
    ({"degree": 40}, {}, "cells.degree"),
    ({"slab_length": 0.01}, {}, "cells.slab_length"),
    ({"runs": 10**9}, {}, "cells.runs"),
    ({"margin": [0.3]}, {}, "cells.margin"),
    ({"method": "magic"}, {}, "cells.method"),
    ({"degree": "six"}, {}, "cells.degree"),
    ({"tubes": "faces"}, {}, "cells.tubes"),
    ({"tubes": ["faces", "round"]}, {}, "cells.tubes"),
    ({}, {"barrier_degree": 4}, "verify.barrier_degree"),
])
def test_bad_cells_table_names_the_field(tmp_path, cells, verify, field):
    with pytest.raises(ScenarioError) as err:
        _config(tmp_path, cells=cells, verify=verify)
    assert f"cells.toml: {field}:" in str(err.value) and "\n" not in str(err.value)


def test_cells_and_tune_do_not_mix(tmp_path):
    with pytest.raises(ScenarioError, match="cells.toml: cells:"):
        _config(tmp_path, tune={"gains": {"c1": [0.5, 2.0]}})


def test_global_task_keys_do_not_change_with_the_cells_column(tmp_path):
    """A campaign without [cells] keeps the keys of its finished rows (they are not re-run)."""
    import hashlib

    from uavcert.campaign import make_tasks

    d = {"format": "uavcert.campaign/1", "environments": {"count": 1, "obstacles": [1, 1]},
         "controllers": [{"kind": "reactive"}], "verify": {"enabled": False}}
    (t,) = make_tasks(campaign_from_dict(d, source="g.toml"))
    # the key as the version before [cells] computed it
    ident = {k: t.payload[k] for k in ("scenario", "fit", "verify", "run_verify", "error")}
    legacy = hashlib.sha256(json.dumps(ident, sort_keys=True, default=str).encode()).hexdigest()[:16]
    assert t.payload["cells"] is None and t.key == legacy
    (c,) = make_tasks(campaign_from_dict({**d, "cells": {}}, source="g.toml"))
    assert c.key != legacy  # a region task is another task


def test_region_task_keys_follow_the_resolved_settings(monkeypatch):
    """The key of a region task holds every CellOptions field, defaults included: a [cells] table that spells
    out a default is the same task, another value or a changed default is another task (its rows are re-run)."""
    import uavcert.cells as cells
    from uavcert.campaign import make_tasks

    d = {"format": "uavcert.campaign/1", "environments": {"count": 1, "obstacles": [1, 1]},
         "controllers": [{"kind": "reactive"}], "verify": {"enabled": False}}

    def key(table):
        (t,) = make_tasks(campaign_from_dict({**d, "cells": table}, source="g.toml"))
        return t.key

    base = key({})
    assert key({"psi_strips": cells.CellOptions().psi_strips, "method": "paper"}) == base
    assert key({"psi_strips": 1}) != base
    assert key({"domain_rounds": 2}) != base
    assert key({"domain_stop": 0.5}) == base == key({"domain_rounds": 0})  # growth off: its settings play no part
    assert key({"tubes": cells.CellOptions().tubes}) == base
    assert key({"cut_depth": cells.CellOptions().cut_depth}) == base != key({"cut_depth": 0})
    # the key of {} before tube shapes, cuts, side cells and joined pieces existed (computed by 56a4ff0's code):
    # tubes = [fitted], no cuts, no side cells and no joining keep it
    assert key({"tubes": ["fitted"], "cut_depth": 0, "side_cells": 0, "join": False}) == "a7f70f4dcfa12eea"
    assert key({"join": True}) == base != key({"join": False})
    assert key({"side_cells": cells.CellOptions().side_cells}) == base != key({"side_cells": 0})
    assert key({"tubes": ["faces"]}) != key({"tubes": ["fitted"]}) != key({"tubes": ["fitted", "faces"]})
    monkeypatch.setattr(cells.CellOptions, "__init__", _with_default(cells.CellOptions.__init__, "psi_strips", 1))
    assert key({}) == key({"psi_strips": 1}) != base


def _with_default(init, name, value):
    """``init`` with another default for keyword ``name`` (a stand-in for a changed default)."""
    def changed(self, *args, **kwargs):
        kwargs.setdefault(name, value)
        init(self, *args, **kwargs)
    return changed


@pytest.fixture(scope="module")
def free_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cells")
    c = _config(tmp)
    return c, tmp, run_campaign(c, tmp / "out", workers=1, progress=False)


def test_a_cells_campaign_certifies_all_of_x0_in_free_space(free_run):
    c, tmp, run = free_run
    assert run.errors == 0 and len(run.rows) == 2
    for r in run.rows:
        assert r["certificate"] == "cells" and r["status"] == "verified"
        assert r["x0_coverage"] == 1.0 and r["x0_coverage_hi"] == 1.0 and r["x0_safe_fraction"] == 1.0
        assert r["x0_tightness"] == 1.0 and r["counterexamples"] == 0 and r["true_loop_n"] > 0
        # the certified fraction is the domain's: inside (0, 1), the cells follow the flight from X0
        assert 0.0 < r["certified_fraction"] < 1.0 and math.isnan(r["tightness"])
        assert r["safe_fraction"] == 1.0 and r["crash_rate"] == 0.0  # no obstacle: nothing collides
    s = campaign_statistics(run.rows)
    g = s["groups"]["reactive"]
    assert (g["n_verified"], g["n_partial"], g["x0_coverage"]["mean"]) == (1, 0, 1.0)
    (pair,) = s["pairs"]
    assert pair["x0_coverage"]["mean"] == 0.0 and pair["x0_coverage"]["wilcoxon_p"] == 1.0
    text = "\n".join(format_statistics(s))
    assert "X0 coverage" in text and "paired reactive - flow (x0_coverage, 1 environments)" in text
    paths = write_summary(c, tmp / "out", run.rows)
    assert "X0 coverage (95% CI)" in paths["html"].read_text()
    assert json.loads(paths["json"].read_text())["groups"]["flow"]["x0_coverage"]["mean"] == 1.0


def test_a_cells_campaign_resumes(free_run):
    c, tmp, first = free_run
    again = run_campaign(c, tmp / "out", workers=1, progress=False)
    assert (again.ran, again.skipped) == (0, 2)
    assert [r["x0_coverage"] for r in again.rows] == [r["x0_coverage"] for r in first.rows]


def test_statistics_count_partial_regions_by_hand():
    """Three environments: coverage 1 (verified), 0.5 (partial), 0 (failed) for A; B 0.25 less each."""
    rows = []
    for e, (ca, cb) in enumerate([(1.0, 0.75), (0.5, 0.25), (0.0, 0.0)]):
        for name, cov in (("A", ca), ("B", cb)):
            status = "verified" if cov == 1.0 else ("partial" if cov > 0 else "failed")
            rows.append({"task": f"e{e}|{name}", "environment": f"e{e}", "controller": name, "kind": "reactive",
                         "sensor": "base", "status": status, "certificate": "cells", "x0_coverage": cov,
                         "certified_fraction": cov / 200, "crash_rate": 0.0, "safe_fraction": 0.9,
                         "tightness": math.nan, "seconds_total": 1.0, "counterexamples": 0.0, "obstruction": ""})
    s = campaign_statistics(rows)
    a, b = s["groups"]["A"], s["groups"]["B"]
    assert (a["n_verified"], a["n_partial"], b["n_verified"], b["n_partial"]) == (1, 1, 0, 2)
    assert a["verified_rate"] == pytest.approx(1 / 3) and a["x0_coverage"]["mean"] == pytest.approx(0.5)
    (pair,) = s["pairs"]
    d = np.array([0.25, 0.25, 0.0])
    assert pair["x0_coverage"]["mean"] == pytest.approx(d.mean()) and pair["x0_coverage"]["a_better"] == 2


def test_cli_bad_cells_table_is_one_line_exit_2(tmp_path, capsys):
    p = tmp_path / "c.toml"
    p.write_text('format = "uavcert.campaign/1"\n[[controllers]]\nkind = "reactive"\n[cells]\ndegree = 99\n')
    assert main(["campaign", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "c.toml: cells.degree:" in err
