"""The stages of the trusted method: exact kinematics, error bands, collars, heading guards, refinement,
the band refuted by true-loop collisions."""

import dataclasses
import json

import numpy as np
import pytest

import uavcert.stages as stages
from uavcert import load_scenario
from uavcert.certificate import read_certificate, write_certificate
from uavcert.fit import fit_closed_loop
from uavcert.model import FitOptions
from uavcert.options import VerifyOptions, true_loop_options
from uavcert.pipeline import verify
from uavcert.programs import barrier_problem
from uavcert.recheck import check_certificate
from uavcert.results import BarrierId
from uavcert.samples import trig_interpolant
from uavcert.simulate import Outcome, simulate, wilson_interval


@pytest.fixture(scope="module")
def trusted_check(corridor_trusted):
    """``check_certificate`` of the shared trusted corridor file (an exact re-check: seconds)."""
    return check_certificate(corridor_trusted[1], band_seed=0)  # fixed: the band test is statistical


def test_trusted_corridor_verifies_with_guards_and_exact_proofs(corridor_trusted):
    v, _ = corridor_trusted
    assert v.verified, v.reasons
    assert len(v.guards) == 2 and all(g.certified for g in v.guards)
    assert v.exact_q is not None and v.exact_q.ok
    assert all(v.exact[BarrierId.from_index(k)].ok for k in (0, 1, -1, -2))
    assert v.true_loop.collisions == 0 and v.true_loop.n > 0


def test_true_runs_from_the_certified_set_keep_the_collar(corridor_trusted):
    """The trusted certificate promises the 1.5 m collar: check it on the true loop, and the bound it implies."""
    v, path = corridor_trusted
    s = load_scenario("corridor")
    states = s.domain.sample(np.random.default_rng(5), 20000)
    inside = states[v.barrier_max(states) <= 0][:400]
    assert len(inside) == 400
    sim = dataclasses.replace(true_loop_options(v.options), track_clearance=True)
    res = simulate(s, inside, sim)
    assert res.clearance.min() >= v.options.collar - s.aircraft.speed * sim.dt / 2
    # The certified set lies inside the collar-safe set, so its fraction is at most that one's
    # (up to sampling); the collar-safe set lies inside the safe set.
    c = v.collar_safe_fraction
    assert c is not None and c <= v.safe.fraction
    assert v.certified_fraction <= wilson_interval(round(c * v.safe.n), v.safe.n)[1]
    assert v.collar_tightness == pytest.approx(v.certified_fraction / c)
    r = v.safe.result  # an independent tally of the same runs
    assert c == np.mean((r.outcome != Outcome.COLLIDED) & (r.clearance >= 1.5))
    assert json.loads(path.read_text())["checks"]["empirical_collar_safe_fraction"] == pytest.approx(c)


def test_band_and_kinematics_are_recorded_and_sound(corridor_trusted):
    v, path = corridor_trusted
    how = v.model.info
    assert how["kinematics"] == "exact" and how["psi_rate_band"] > 0
    d = v.model.disturbance
    assert len(d) == 3 and d[2] == pytest.approx(how["psi_rate_band"] / 1.3)
    data = json.loads(path.read_text())
    assert data["model"]["disturbance"] == pytest.approx(list(d))
    # The psi' band covers fresh held-out errors outside the collar (a statistical claim: almost all).
    from uavcert.samples import sample_field

    s = load_scenario("corridor")
    states, ds = sample_field(s, 3000, seed=123, clearance=1.5)
    err = np.abs(v.model.field(states)[:, 2] - ds[:, 2])
    assert np.mean(err <= how["psi_rate_band"]) > 0.995


def test_trig_interpolant_bound_holds_on_a_dense_independent_grid():
    for func, deg in (("sin", 3), ("cos", 2)):
        p, bound = trig_interpolant(func, 0.1, 1.3, deg)
        z = np.linspace(-1, 1, 100_003)
        true = np.sin(0.1 + 1.3 * z) if func == "sin" else np.cos(0.1 + 1.3 * z)
        err = np.abs(p.evaluate(np.column_stack([0 * z, 0 * z, z])) - true)
        assert err.max() <= bound and bound < 2 * err.max() + 1e-3


def test_certified_states_keep_the_collar_and_the_heading_bounds(corridor_trusted):
    v, _ = corridor_trusted
    s = v.scenario
    states = s.domain.sample(np.random.default_rng(9), 40000)
    inside = states[v.barrier_max(states) <= 0]
    assert len(inside) > 100
    assert np.all(np.abs(inside[:, 0]) <= 5.0 - 1.5)  # walls at |x| >= 5, collar 1.5 m
    assert np.all(np.abs(inside[:, 2]) <= 1.3 * (1 - 0.05))  # guards on the psi slabs


def test_trusted_file_rechecks_exactly_and_a_nudge_fails(corridor_trusted, trusted_check, tmp_path):
    _, path = corridor_trusted
    res = trusted_check
    assert res.ok, res.reasons
    # The summary states the conditions as the file's proof.options give them.
    assert res.summary_lines()[0] == (
        "conditions: barrier degree 4, dB/dt condition outside each (grown) obstacle, collar 1.5 m, "
        "for every field within model.disturbance, heading guards (slab 0.05, their dB/dt condition outside the "
        "grown obstacles)")
    data = read_certificate(path)
    coef = data["barriers"][0]["coefficients"]
    k = int(np.argmax(np.abs(coef)))
    coef[k] *= 1 + 1e-6
    bad = tmp_path / "nudged.json"
    bad.write_text(json.dumps(data))
    assert not check_certificate(bad).ok


def test_disturbance_band_makes_the_program_harder():
    """Property: a larger error band can only shrink what is certifiable (here: to nothing)."""
    import dataclasses

    s = load_scenario("corridor")
    opts = VerifyOptions.trusted(fit_changes={"samples": 3000, "holdout": 3000})
    model, _ = fit_closed_loop(s, opts.fit, collar=opts.collar)
    huge = dataclasses.replace(model, disturbance=(model.disturbance[0], model.disturbance[1], 50.0))
    from uavcert.barrier import search_barrier
    from uavcert.problem import SearchStatus

    sol = search_barrier(barrier_problem(s, huge, BarrierId.of_obstacle(1), opts))
    assert sol.status is not SearchStatus.FOUND


@pytest.mark.slow
def test_refinement_loop_adds_counterexamples_and_stops_when_none(monkeypatch):
    """A seeded run whose first certificate is reported with counterexamples ends with none.

    The first round's true-loop result is replaced by one with two counterexample states
    (natural counterexamples did not occur in our measurements, docs/results.md); the loop
    must refit with them (and their upstream states) and stop once a round has none.
    """
    real = stages.true_loop_check
    calls = []
    fits = []
    real_fit = stages.fit_closed_loop

    def fake_true_loop(barriers, nz, scenario, options, n):
        out = real(barriers, nz, scenario, options, n)
        calls.append(out.collisions)
        if len(calls) == 1:
            bad = np.array([[3.0, -2.0, 0.5], [-3.0, 0.0, -0.5]])
            out = dataclasses.replace(out, collisions=2, counterexamples=bad)
        return out

    def counting_fit(scenario, options=None, **kw):
        fits.append(kw.get("extra_states"))
        return real_fit(scenario, options, **kw)

    monkeypatch.setattr(stages, "true_loop_check", fake_true_loop)
    monkeypatch.setattr(stages, "fit_closed_loop", counting_fit)
    opts = VerifyOptions.paper(fit=FitOptions(samples=3000), refine_rounds=3, refine_samples=100,
                          true_loop_samples=100, safe_set_samples=0, check_samples=1000, volume_samples=5000)
    v = verify(load_scenario("corridor"), opts)
    assert [r.collisions for r in v.rounds] == [2, 0]
    assert len(fits) == 2 and fits[0] is None and len(fits[1]) > 2  # starts plus upstream states
    assert v.rounds[1].extra_states == len(fits[1])
    assert v.verified and v.true_loop.collisions == 0


@pytest.mark.slow
def test_unproved_band_is_not_written_and_a_planted_one_is_rejected(tmp_path):
    """A model band only appears in the file when the proof used it (robust)."""
    opts = VerifyOptions.paper(fit=FitOptions(kinematics="exact", q_degree=2, samples=3000),
                          check_samples=1000, volume_samples=5000, true_loop_samples=50, safe_set_samples=0)
    v = verify(load_scenario("corridor"), opts)
    assert v.verified and v.model.disturbance  # the fit computed a band, but robust is off
    path = write_certificate(v, tmp_path / "c.json")
    data = read_certificate(path)
    assert "disturbance" not in data["model"]
    assert check_certificate(path).ok
    data["model"]["disturbance"] = list(v.model.disturbance)
    planted = tmp_path / "planted.json"
    planted.write_text(json.dumps(data))
    res = check_certificate(planted)
    assert not res.ok and any("band was not proved" in r for r in res.reasons)


@pytest.mark.slow
def test_robust_run_with_true_loop_collisions_is_not_verified(monkeypatch):
    """The band is the certificate's one assumption: a colliding true-loop run refutes it."""
    real = stages.true_loop_check

    def colliding(barriers, nz, scenario, options, n):
        return dataclasses.replace(real(barriers, nz, scenario, options, n), collisions=1,
                                   counterexamples=np.zeros((1, 3)))

    monkeypatch.setattr(stages, "true_loop_check", colliding)
    opts = VerifyOptions.paper(robust=True, fit=FitOptions(samples=3000), check_samples=1000,
                          volume_samples=5000, true_loop_samples=50, safe_set_samples=0)
    v = verify(load_scenario("corridor"), opts)
    assert not v.verified and any("band assumption refuted" in r for r in v.reasons)


def test_guards_outside_the_grown_walls_verify_and_recheck_from_the_file(corridor_trusted, trusted_check, tmp_path):
    """guard_region="outside" (the trusted default): one guard piece on the corridor (between
    the grown walls); the file records it, and `uavcert check` re-proves the guards on that piece."""
    v, path = corridor_trusted  # path: write_certificate(v, ...)
    assert v.options.guards is not None and v.options.guards.region == "outside" and v.verified, v.reasons
    assert all(len(g.problem.domain) == 1 and len(g.problem.domain[0]) == 5 for g in v.guards)  # box + 2 walls
    data = read_certificate(path)
    assert data["proof"]["options"]["guard_region"] == "outside"
    res = trusted_check
    assert res.ok, res.reasons
    assert "their dB/dt condition outside the grown obstacles" in res.summary_lines()[0]
    # The same proofs read as box guards must fail: the pieces differ.
    data["proof"]["options"]["guard_region"] = "box"
    wrong = tmp_path / "box.json"
    wrong.write_text(json.dumps(data))
    assert not check_certificate(wrong).ok


@pytest.mark.slow
def test_a_collision_of_the_last_round_is_not_dropped_by_a_smaller_final_check(monkeypatch):
    """The rounds run refine_samples true-loop runs; the final check with fewer runs (here 10) must not
    forget collisions that the last round saw among its 100: the starts of 10 runs are the first 10 of 100."""
    real = stages.true_loop_check
    sizes = []

    def collides_beyond_the_first_ten(barriers, nz, scenario, options, n):
        out = real(barriers, nz, scenario, options, n)
        sizes.append(n)
        if n > 10:  # a collision at run 50, say: seen by every check of more than 10 runs
            out = dataclasses.replace(out, collisions=1, counterexamples=np.zeros((1, 3)))
        return out

    monkeypatch.setattr(stages, "true_loop_check", collides_beyond_the_first_ten)
    opts = VerifyOptions.paper(robust=True, fit=FitOptions(samples=3000), refine_rounds=1, refine_samples=100,
                               obstruction_samples=0,
                               true_loop_samples=10, check_samples=1000, volume_samples=5000, safe_set_samples=0)
    v = verify(load_scenario("corridor"), opts)
    assert sizes[:2] == [100, 100] and sizes[-1] >= 100  # two rounds, then a final check at least as large
    assert v.true_loop.collisions == 1
    assert not v.verified and any("band assumption refuted" in r for r in v.reasons)
