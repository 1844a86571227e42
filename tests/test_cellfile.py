"""The uavcert.certificate/2 region file: writing, reading, membership and the re-check from the file alone."""

from __future__ import annotations

import copy
import dataclasses
import json
import os
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

import uavcert
from uavcert.cellcheck import check_region_certificate
from uavcert.cellfile import (
    FORMAT,
    box_slack,
    certified_states,
    read_region_certificate,
    stored_above,
    stored_below,
    write_region_certificate,
)
from uavcert.cells import CellOptions, Piece, region_mask
from uavcert.cli import main
from uavcert.errors import CertificateError
from uavcert.rational import RationalPolynomial
from uavcert.scenario import load_scenario, scenario_from_dict
from uavcert.simulate import wilson_interval

pytest.importorskip("pydrake")


def _scenario():
    d = load_scenario("forest3").to_dict()
    d["obstacles"] = []
    d["domain"]["y"] = [-12.0, -2.0]
    return scenario_from_dict(d)


OPTS = CellOptions.paper(slab_length=4.0, degree=4, runs=60, samples=600, true_loop=200, coverage_samples=2000,
                         strips=2)


@pytest.fixture(scope="module")
def answers(tmp_path_factory):
    """A verified region answer and a partial one (its chain certifies the right half of X0), written once."""
    from uavcert.region import certify_piece, verify_region

    sc = _scenario()
    r = verify_region(sc, OPTS)
    ini = sc.initial_set
    lo = ini.lower.copy()
    lo[0] = 0.0
    half = certify_piece((sc, Piece(tuple(lo), tuple(ini.upper), "", 30), OPTS))
    x0 = ini.sample(np.random.default_rng(5), 2000)
    inside = region_mask(sc, (half,), x0)
    part = dataclasses.replace(r, chains=(half,), status="partial", coverage=float(inside.mean()),
                               coverage_interval=wilson_interval(int(inside.sum()), len(x0)), covered_volume=0.5)
    folder = tmp_path_factory.mktemp("cellfile")
    return r, write_region_certificate(r, folder / "verified.json"), part, write_region_certificate(part,
                                                                                                  folder / "part.json")


def _tampered(path: Path, tmp_path: Path, change) -> Path:
    data = json.loads(path.read_text())
    change(data)
    out = tmp_path / "tampered.json"
    out.write_text(json.dumps(data))
    return out


def test_the_tiny_region_answer_verifies(answers):
    r = answers[0]
    assert r.status == "verified"
    assert all(ch.certified for ch in r.chains) and 2 <= sum(len(ch.slabs) for ch in r.chains) <= 3


def test_file_layout(answers):
    r, path = answers[0], answers[1]
    data = read_region_certificate(path)
    assert data["format"] == FORMAT and data["status"] == "verified" and data["barriers"] == []
    cov = data["checks"]["initial_set_coverage"]
    assert set(cov) == {"value", "interval", "samples"} and cov["value"] == r.coverage
    cells = data["certified_set"]["cells"]
    assert [c["id"] for c in cells] == [f"piece0-slab{k}" for k in range(len(r.chains[0].slabs))]
    assert all(len(c["region"]) == 10 and len(c["barriers"]) == 1 and c["barriers"][0]["obstacle"] is None
               for c in cells)
    assert len(cells[0]["model"]["p"]) == 3
    slab = data["proof"]["chains"][0]["slabs"][0]
    assert slab["barrier"]["coefficients"] == r.chains[0].barriers[0].coefficients.tolist()
    assert {c["condition"] for c in slab["conditions"]} == {"initial", "unsafe", "derivative", "handover"}
    assert all(c["gram_exact"] is not None for c in slab["conditions"])


def test_membership(answers):
    r, path = answers[0], answers[1]
    data = read_region_certificate(path)
    sc = r.scenario
    x0 = sc.initial_set.sample(np.random.default_rng(1), 3000)
    assert certified_states(data, x0).all()
    outside = x0.copy()
    outside[:, 0] += 30.0
    assert not certified_states(data, outside).any()
    above = x0.copy()
    above[:, 1] = sc.domain.y[1] + 0.5
    assert not certified_states(data, above).any()
    # the stored cells lie inside the proved ones
    dom = sc.domain.sample(np.random.default_rng(2), 50000)
    assert not np.any(certified_states(data, dom) & ~r.certified_mask(dom))


def test_check_passes_and_the_command_exits_0(answers, capsys):
    res = check_region_certificate(answers[1], samples=5000, seed=3)
    assert res.ok and res.verified, res.reasons
    assert main(["check", str(answers[1]), "--seed", "3"]) == 0
    assert "status: verified" in capsys.readouterr().out


def _handover_gram(d):
    cond = next(c for c in d["proof"]["chains"][0]["slabs"][0]["conditions"] if c["condition"] == "handover")
    v = cond["gram_exact"][0][1]
    cond["gram_exact"][0][1] = v + 1e-9 if isinstance(v, float) else 0.5


def _nudge(d, *keys, scale=1e-9):
    node = d
    for k in keys[:-1]:
        node = node[k]
    node[keys[-1]] = node[keys[-1]] + scale * max(1.0, abs(node[keys[-1]]))


def _high_degree_region(d):
    """The reviewer's forgery: a z_x^24 term that keeps the bounding-box slack but reaches far outside the tube."""
    for g in d["certified_set"]["cells"][0]["region"][:6]:
        g["monomials"].append([24, 0, 0])
        g["coefficients"].append(1e10)
        g["coefficients"][g["monomials"].index([0, 0, 0])] -= 2e10


TAMPER = {
    "high-degree region": _high_degree_region,
    "cell barrier": lambda d: _nudge(d, "certified_set", "cells", 0, "barriers", 0, "coefficients", 0, scale=-1e-9),
    "cell region": lambda d: _nudge(d, "certified_set", "cells", 1, "region", 2, "coefficients", 0, scale=1e-6),
    "proof barrier": lambda d: _nudge(d, "proof", "chains", 0, "slabs", 0, "barrier", "coefficients", 3),
    "handover exact Gram": _handover_gram,
    "frame": lambda d: _nudge(d, "proof", "chains", 0, "slabs", 1, "frame", "A", 0, 0, scale=1 / 64),
    "coverage": lambda d: d["checks"]["initial_set_coverage"].update(value=0.8, interval=[0.78, 0.82]),
    "extra cell": lambda d: d["certified_set"]["cells"].append(
        dict(copy.deepcopy(d["certified_set"]["cells"][0]), id="piece7-slab0")),
    "model": lambda d: _nudge(d, "proof", "chains", 0, "slabs", 0, "model", "coefficients", 0, scale=1e-3),
}


@pytest.mark.parametrize("what", sorted(TAMPER))
def test_tampered_files_fail(answers, tmp_path, what, capsys):
    bad = _tampered(answers[1], tmp_path, TAMPER[what])
    res = check_region_certificate(bad, samples=3000, seed=1)
    assert not res.ok and res.reasons
    assert main(["check", str(bad), "--seed", "1"]) == 1


def test_partial_file_passes_but_is_not_verified(answers, tmp_path):
    path = answers[3]
    res = check_region_certificate(path, samples=4000, seed=2)
    assert res.stated_status == "partial" and res.ok and not res.verified, res.reasons
    assert 0.3 < res.coverage < 0.7
    assert main(["check", str(path), "--seed", "2"]) == 1
    lied = _tampered(path, tmp_path, lambda d: d.update(status="verified"))
    res = check_region_certificate(lied, samples=4000, seed=2)
    assert not res.ok and any("do not cover X0" in r for r in res.reasons)
    assert main(["check", str(lied), "--seed", "2"]) == 1


def test_unreadable_files(answers, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    with pytest.raises(CertificateError):
        read_region_certificate(bad)
    assert main(["check", str(bad)]) == 2
    wrong = _tampered(answers[1], tmp_path, lambda d: d.update(status="maybe"))
    with pytest.raises(CertificateError, match="status"):
        check_region_certificate(wrong)
    broken = _tampered(answers[1], tmp_path, lambda d: d["proof"]["chains"][0]["slabs"][0].pop("frame"))
    with pytest.raises(CertificateError, match=r"slabs\[0\]\.frame"):
        check_region_certificate(broken)


def test_rounding_keeps_the_stored_cell_inside():
    z = [RationalPolynomial.variable(i, 3) for i in range(3)]
    exact = RationalPolynomial.constant(Fraction(1), 3) - z[0] * Fraction(1, 3) + z[1] * z[2] * Fraction(2, 7)
    bounds = [Fraction(1, 2), Fraction(3), Fraction(1, 10)]
    below, above = stored_below(exact, bounds), stored_above(exact, bounds)
    assert box_slack(exact - RationalPolynomial.from_polynomial(below), bounds) > 0
    assert box_slack(RationalPolynomial.from_polynomial(above) - exact, bounds) >= 0


def test_the_checker_loads_no_pydrake():
    src = Path(uavcert.__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=str(src))
    code = ("import sys, uavcert.cellcheck, uavcert.cellfile; "
            "assert not any(m.startswith('pydrake') for m in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr


@pytest.mark.slow
def test_trusted_file_retests_every_band(tmp_path):
    from uavcert.region import verify_region

    r = verify_region(_scenario(), OPTS.updated(method="trusted"))
    assert r.status == "verified"
    path = write_region_certificate(r, tmp_path / "trusted.json")
    res = check_region_certificate(path, samples=3000, seed=4)
    assert res.verified, res.reasons
    assert sum("fresh states beyond it" in line for line in res.derived) == sum(len(c.slabs) for c in r.chains)
    bad = _tampered(path, tmp_path, lambda d: d["proof"]["chains"][0]["slabs"][0].update(band=0.0))
    assert not check_region_certificate(bad, samples=3000, seed=4).ok


def _two_chains(answers, tmp_path):
    """A verified file of two chains: all of X0, and its right half again (a second piece, index 1)."""
    r, part = answers[0], answers[2]
    both = dataclasses.replace(r, chains=(r.chains[0], part.chains[0]))
    return write_region_certificate(both, tmp_path / "two.json")


@pytest.fixture(scope="module")
def trusted_two(tmp_path_factory):
    """A trusted file of two chains (all of X0 and its right half): its band re-tests draw from the chains' seeds."""
    from uavcert.region import certify_piece, verify_region

    sc, opts = _scenario(), OPTS.updated(method="trusted")
    r = verify_region(sc, opts)
    lo = sc.initial_set.lower.copy()
    lo[0] = 0.0
    half = certify_piece((sc, Piece(tuple(lo), tuple(sc.initial_set.upper), "", 30), opts))
    assert r.status == "verified" and half.certified
    both = dataclasses.replace(r, chains=(r.chains[0], half))
    return write_region_certificate(both, tmp_path_factory.mktemp("trusted2") / "two.json")


def test_a_process_pool_re_proves_the_chains_with_the_same_answer(trusted_two, tmp_path):
    from uavcert.campaign import process_imap

    path = trusted_two
    calls, lines = [], []

    def counting_map(fn, jobs):
        calls.append(len(jobs))
        return map(fn, jobs)

    serial = check_region_certificate(path, samples=3000, seed=5, mapper=counting_map, progress=lines.append)
    pooled = check_region_certificate(path, samples=3000, seed=5, mapper=process_imap(2))
    assert calls == [2] and len(lines) == 2 and lines[1].startswith("chain 2/2:") and "proved" in lines[1]
    assert serial.verified and pooled.verified, (serial.reasons, pooled.reasons)
    n_slabs = sum(len(ch["slabs"]) for ch in read_region_certificate(path)["proof"]["chains"])
    assert (serial.chains, serial.slabs) == (pooled.chains, pooled.slabs) == (2, n_slabs)
    # the band re-tests' notes (their fresh samples' errors) are the same only if each chain draws from its own seed
    assert sum("fresh states beyond it" in line for line in pooled.derived) == n_slabs
    assert serial.coverage == pooled.coverage and serial.derived == pooled.derived
    other = check_region_certificate(path, samples=3000, seed=6, mapper=process_imap(2))
    assert other.verified and other.derived != pooled.derived  # another seed: other fresh samples
    # a nudged coefficient in the second chain fails in the pool as in this process, for the same reason
    bad = _tampered(path, tmp_path, lambda d: _nudge(d, "proof", "chains", 1, "slabs", 0, "barrier",
                                                      "coefficients", 3))
    one = check_region_certificate(bad, samples=3000, seed=5)
    two = check_region_certificate(bad, samples=3000, seed=5, mapper=process_imap(2))
    assert not one.ok and one.reasons == two.reasons and any("chain 1" in r for r in two.reasons)


def test_a_malformed_chain_raises_the_same_error_from_a_worker(answers, tmp_path):
    from uavcert.campaign import process_imap

    path = _two_chains(answers, tmp_path)
    broken = _tampered(path, tmp_path, lambda d: d["proof"]["chains"][1]["slabs"][0].pop("frame"))
    with pytest.raises(CertificateError, match=r"chains\[1\]\.slabs\[0\]\.frame"):
        check_region_certificate(broken, mapper=process_imap(2))
    assert main(["check", str(broken), "--workers", "2"]) == 2


def test_a_dead_worker_is_a_one_line_error(answers):
    from concurrent.futures.process import BrokenProcessPool

    def dying(fn, jobs):
        raise BrokenProcessPool("a process in the process pool was terminated abruptly")

    with pytest.raises(CertificateError, match="a worker process died"):
        check_region_certificate(answers[1], mapper=dying)


def test_options_beyond_the_verifiers_bounds_are_refused(answers, tmp_path):
    for key, value in (("degree", 99), ("trig_degrees", [3, 40]), ("gram_margin", 5.0)):
        bad = _tampered(answers[1], tmp_path, lambda d: d["proof"]["options"].update({key: value}))  # noqa: B023
        with pytest.raises(CertificateError, match=rf"proof\.options: {key}"):
            check_region_certificate(bad)


def test_check_workers_must_be_a_positive_count(answers, capsys):
    with pytest.raises(SystemExit) as e:
        main(["check", str(answers[1]), "--workers", "0"])
    assert e.value.code == 2 and "--workers" in capsys.readouterr().err


def test_the_checker_is_picked_from_the_leading_format_or_the_whole_file(answers, tmp_path, capsys):
    from uavcert.cellfile import leading_format

    assert leading_format(answers[1]) == FORMAT
    v1 = tmp_path / "v1.json"
    v1.write_text('{\n "format": "uavcert.certificate/1",\n "status": "verified"}')
    assert leading_format(v1) == "uavcert.certificate/1"
    data = json.loads(answers[1].read_text())
    late = tmp_path / "late.json"  # the format key last: found by reading the whole file
    late.write_text(json.dumps({**{k: v for k, v in data.items() if k != "format"}, "format": data["format"]}))
    assert leading_format(late) is None and leading_format(tmp_path / "missing.json") is None
    assert main(["check", str(late), "--seed", "3", "--workers", "1"]) == 0
    assert "region file says 'verified'" in capsys.readouterr().out
    assert main(["check", str(tmp_path / "missing.json")]) == 2
