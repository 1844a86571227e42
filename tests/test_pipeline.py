"""verify end to end: the certificate file, `uavcert check`, exit codes, figures; the slow whole runs."""

import copy
import json

import numpy as np
import pytest
from conftest import FAST

from uavcert import load_scenario
from uavcert.campaign import process_map
from uavcert.certificate import read_certificate, write_certificate
from uavcert.cli import main
from uavcert.options import VerifyOptions
from uavcert.pipeline import verify
from uavcert.problem import SearchStatus
from uavcert.recheck import check_certificate
from uavcert.report import write_report


def test_corridor_verifies_and_file_follows_formats(corridor_paper):
    v, path = corridor_paper
    assert v.verified, v.reasons
    data = json.loads(path.read_text())
    assert data["format"] == "uavcert.certificate/1"
    assert data["status"] == "verified"
    assert data["variables"] == ["x", "y", "psi"]
    assert data["normalization"] == {"center": [0.0, 0.0, 0.0], "half_width": [6.0, 10.0, 1.3]}
    assert sorted(b["obstacle"] for b in data["barriers"]) == [0, 1]
    assert len(data["model"]["p"]) == 3
    assert data["scenario"]["name"] == "corridor"
    assert set(data["solver"]) >= {"name", "seconds"}


def test_exported_json_evaluates_to_the_in_memory_barrier(corridor_paper):
    v, path = corridor_paper
    data = json.loads(path.read_text())
    rng = np.random.default_rng(5)
    states = v.scenario.domain.sample(rng, 500)
    c = np.array(data["normalization"]["center"])
    h = np.array(data["normalization"]["half_width"])
    z = (states - c) / h
    for entry in data["barriers"]:
        mons = np.array(entry["monomials"])
        coef = np.array(entry["coefficients"])
        by_hand = np.array([np.sum(coef * np.prod(zi ** mons, axis=1)) for zi in z])
        in_memory = v.obstacles[entry["obstacle"]].solution.barrier.evaluate(z)
        np.testing.assert_allclose(by_hand, in_memory, rtol=1e-12, atol=1e-12)


def test_certified_set_contains_initial_set_and_excludes_obstacles(corridor_paper):
    v, _ = corridor_paper
    rng = np.random.default_rng(2)
    assert np.all(v.barrier_max(v.scenario.initial_set.sample(rng, 2000)) <= 0)
    wall = np.column_stack([rng.uniform(5, 6, 2000), rng.uniform(-10, 10, 2000), rng.uniform(-1.3, 1.3, 2000)])
    assert np.all(v.barrier_max(wall) > 0)
    assert 0 < v.certified_fraction < 1
    assert v.true_loop.n > 0


def test_check_accepts_the_file_and_rejects_a_nudged_coefficient(corridor_paper, tmp_path):
    _, path = corridor_paper
    assert check_certificate(path).ok
    assert main(["check", str(path)]) == 0
    data = read_certificate(path)
    bad = copy.deepcopy(data)
    # Nudge the largest coefficient of barrier 0 by a relative 1e-3.
    coef = bad["barriers"][0]["coefficients"]
    k = int(np.argmax(np.abs(coef)))
    coef[k] *= 1 + 1e-3
    nudged = tmp_path / "nudged.json"
    nudged.write_text(json.dumps(bad))
    res = check_certificate(nudged)
    assert not res.ok
    assert main(["check", str(nudged)]) == 1
    # A Gram matrix made indefinite also fails.
    bad2 = copy.deepcopy(data)
    g = np.array(bad2["proof"]["barriers"][0]["sos"][0]["gram"])
    g[0, 0] = -abs(g[0, 0]) - 1.0
    bad2["proof"]["barriers"][0]["sos"][0]["gram"] = g.tolist()
    f2 = tmp_path / "gram.json"
    f2.write_text(json.dumps(bad2))
    assert not check_certificate(f2).ok


def test_check_rejects_a_missing_barrier(corridor_paper, tmp_path):
    _, path = corridor_paper
    data = read_certificate(path)
    data["barriers"] = data["barriers"][:1]
    f = tmp_path / "one.json"
    f.write_text(json.dumps(data))
    res = check_certificate(f)
    assert not res.ok and any("no barrier" in r for r in res.reasons)


@pytest.mark.slow
def test_report_writes_one_level_set_figure_per_heading(corridor_paper, tmp_path, coarse_figures):
    v, _ = corridor_paper
    figs = write_report(v, tmp_path, psi_slices=(0.0, 0.4))
    assert figs["level_sets"].name == "level_sets.png"
    assert figs["level_sets psi = +0.40"].name == "level_sets_psi+0.40.png"
    for p in figs.values():
        assert p.exists() and p.stat().st_size > 0
    assert "level_sets_psi+0.40.png" in figs["html"].read_text()
    assert "split" not in figs  # nothing straddled in the corridor
    with pytest.raises(ValueError, match="outside the domain's psi range"):
        write_report(v, tmp_path / "bad", psi_slices=(2.0,))


@pytest.mark.e2e
def test_cli_verify_exit_codes(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["verify", "corridor", "--method", "paper", "--out", str(out), "--samples", "3000", "--true-loop", "50",
                 "--safe-samples", "50", "--no-figures"])
    assert code == 0
    assert (out / "certificate.json").exists()
    text = capsys.readouterr().out
    assert "status: verified" in text and "true ray-casting loop" in text


@pytest.mark.parametrize(
    "argv",
    [
        ["verify", "corridor", "--degree", "3"],
        ["verify", "corridor", "--method", "fancy"],
        ["verify", "corridor", "--collar", "-1"],
        ["verify", "corridor", "--solver", "gurobi"],
        ["verify", "corridor", "--samples", "0"],
        ["verify", "corridor", "--q-degree", "5"],
        ["verify", "corridor", "--alternate", "-1"],
        ["verify", "corridor", "--invariance", "maybe"],
        ["verify", "corridor", "--psi-slices", "0,abc"],
        ["verify", "corridor", "--psi-slices", "0,2.0"],  # the corridor's psi range is [-1.3, 1.3]
        ["verify", "corridor", "--psi-slices", "0.001,0.004"],  # both would be level_sets.png
        ["verify", "corridor", "--psi-slices", "nan"],
        ["verify", "no-such-scenario"],
        ["check", "/nonexistent/certificate.json"],
        ["frobnicate"],
    ],
)
def test_bad_options_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(argv))
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.strip()


def test_bad_scenario_file_exit_2(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text('format = "uavcert.scenario/1"\n[aircraft]\nspeed = -1\n')
    assert main(["verify", str(f)]) == 2
    assert "bad.toml: aircraft.speed: must be positive" in capsys.readouterr().err


def test_check_rejects_a_malformed_proof_piece_with_exit_2(corridor_paper, tmp_path, capsys):
    _, path = corridor_paper
    data = read_certificate(path)
    data["proof"]["barriers"][0]["sos"][-1]["piece"] = 99
    f = tmp_path / "piece.json"
    f.write_text(json.dumps(data))
    assert main(["check", str(f)]) == 2
    assert "is not a condition of this problem" in capsys.readouterr().err


@pytest.mark.e2e
def test_alternation_grows_the_corridor_and_the_file_proves_the_multipliers(corridor_paper, tmp_path):
    """The B / multiplier alternation (paper method, constant L): a larger certified set, still proved.

    The file stores each barrier's multiplier L; ``uavcert check`` rebuilds dB/dt <= L B from
    it, so a changed L (or a dropped one) fails the check.
    """
    opts = FAST.updated(alternation_rounds=2, alternation_multiplier_degree=0, true_loop_samples=300)
    v = verify(load_scenario("corridor"), opts)
    base = corridor_paper[0]
    assert v.verified and base.verified, v.reasons
    assert v.certified_fraction > 1.1 * base.certified_fraction
    assert v.true_loop.collisions == 0
    # The certified set still holds the initial set and misses the walls (sampled, independently).
    sc = v.scenario
    assert np.all(v.barrier_max(sc.initial_set.sample(np.random.default_rng(1), 2000)) <= 0)
    path = write_certificate(v, tmp_path / "certificate.json")
    data = read_certificate(path)
    mults = [b.get("derivative_multiplier") for b in data["proof"]["barriers"]]
    assert all(m is not None for m in mults)
    assert check_certificate(path).ok
    for change in ("nudge", "drop"):
        bad = copy.deepcopy(data)
        entry = bad["proof"]["barriers"][0]
        if change == "nudge":
            coef = entry["derivative_multiplier"]["coefficients"]
            coef[0] += 0.05 * (1 + abs(coef[0]))
        else:
            del entry["derivative_multiplier"]
        f = tmp_path / f"{change}.json"
        f.write_text(json.dumps(bad))
        assert not check_certificate(f).ok, change


@pytest.mark.slow
def test_trusted_corridor_certificate_survives_10000_true_loop_runs(tmp_path):
    """The trust issue's figure: 0 collisions in 10,000 runs started in the certified set."""
    v = verify(load_scenario("corridor"), VerifyOptions.trusted(true_loop_samples=10_000, safe_set_samples=0),
               mapper=process_map())
    assert v.verified, v.reasons
    assert v.true_loop.n == 10_000 and v.true_loop.collisions == 0
    assert check_certificate(write_certificate(v, tmp_path / "certificate.json"), band_seed=0).ok


@pytest.mark.slow
def test_forest3_straddled_fails_honestly_and_fast():
    """forest3-straddled (the old forest3 layout) has no trusted certificate, and verify says so
    in seconds, without an SOS program.

    Since the obstruction tests, the trusted model's own trajectories from the initial set
    reach a grown obstacle (267 of 500), so every barrier is OBSTRUCTED before the sampled
    LP test would run; without them the LP test settles every obstacle instead.
    """
    v = verify(load_scenario("forest3-straddled"), VerifyOptions.trusted(safe_set_samples=0), mapper=process_map())
    assert not v.verified and v.certified_fraction == 0.0
    assert all(o.solution.status is SearchStatus.OBSTRUCTED for o in v.obstacles)
    assert v.seconds["total"] < 60
    off = verify(load_scenario("forest3-straddled"), VerifyOptions.trusted(safe_set_samples=0, obstruction_samples=0),
                 mapper=process_map())
    assert not off.verified and all(o.solution.solver == "lp-precheck" for o in off.obstacles)
    assert off.seconds["total"] < 60
