"""The monomial bases of the SOS conditions (uavcert.bases), against bases worked out by hand; and the
sparse bases end to end where the true field does not depend on x or y (the infinite corridor).

No solver: :func:`condition_bases` is numpy only.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from uavcert import load_scenario
from uavcert.barrier import search_barrier
from uavcert.bases import condition_bases
from uavcert.check import check_barrier
from uavcert.exact import exact_check_barrier
from uavcert.fit import fit_rational
from uavcert.model import FitOptions
from uavcert.options import VerifyOptions, resolve
from uavcert.precheck import sampled_feasibility
from uavcert.problem import BarrierProblem, SearchStatus
from uavcert.sensing import invariant_axes
from uavcert.simulate import closed_loop_field

V3 = ("x", "y", "p")  # y (index 1) is the invariant variable below
BOX3 = ("1 - x^2", "1 - y^2", "1 - p^2")


def rows(a: np.ndarray) -> set[tuple[int, ...]]:
    return {tuple(r) for r in np.asarray(a).tolist()}


def plane(degree: int = 2, **kw) -> BarrierProblem:
    return BarrierProblem.from_expressions(
        variables=("x", "y"), field=("-x", "-y"), initial=("1 - x^2 - y^2",), unsafe=("x - 2",),
        domain=(("4 - x^2", "4 - y^2"),), degree=degree, **kw)


def corridor(degree: int = 2, **kw) -> BarrierProblem:
    """A field free of y (x' = -p, y' = 1, p' = -x - p): y may be left out of the bases."""
    kw.setdefault("domain", (BOX3,))
    kw.setdefault("unsafe", ("x - 0.8",))
    return BarrierProblem.from_expressions(
        variables=V3, field=("-p", "1", "-x - p"), initial=BOX3, degree=degree, invariant_variables=(1,), **kw)


def test_dense_degree_2_in_two_variables_is_one_x_y():
    prob = plane()
    cb = condition_bases(prob, "initial", 0, prob.initial, 2, {})
    assert cb.form == "dense"
    assert cb.basis.tolist() == [[0, 0], [1, 0], [0, 1]]  # 1, x, y
    assert [b.tolist() for b in cb.multiplier_bases] == [[[0, 0]]]  # deg L + deg g <= 2: L constant
    assert cb.dropped == (False,)


def test_dense_degree_4_fills_the_multipliers_up_to_the_degree():
    prob = plane(degree=4)
    cb = condition_bases(prob, "initial", 0, prob.initial, 4, {})
    assert cb.basis.tolist() == [[0, 0], [1, 0], [0, 1], [2, 0], [1, 1], [0, 2]]
    assert rows(cb.multiplier_bases[0]) == {(0, 0), (1, 0), (0, 1)}  # L of degree 2 times a quadratic g
    # A linear set polynomial (x - 2): deg L <= 3, even, so 2 again.
    cu = condition_bases(prob, "unsafe", 0, prob.unsafe, 4, {})
    assert rows(cu.multiplier_bases[0]) == {(0, 0), (1, 0), (0, 1)}
    assert len(cu.basis) == 6


def test_an_explicit_multiplier_degree_widens_the_gram_basis():
    prob = plane(multiplier_degree=2)
    cb = condition_bases(prob, "initial", 0, prob.initial, 2, {})
    assert rows(cb.multiplier_bases[0]) == {(0, 0), (1, 0), (0, 1)}
    assert len(cb.basis) == 6  # L g reaches degree 4: half-degree 2


def test_sparse_form_leaves_the_invariant_variable_out_and_drops_its_interval():
    prob = corridor()
    sets = prob.derivative_sets(0)
    cb = condition_bases(prob, "derivative", 0, sets, 2, {1: 0})  # the target has no y
    assert cb.form == "sparse"
    assert cb.dropped == (False, True, False)  # 1 - y^2 is dropped (multiplier 0)
    assert cb.multiplier_bases[1].shape == (0, 3)
    assert rows(cb.multiplier_bases[0]) == rows(cb.multiplier_bases[2]) == {(0, 0, 0)}
    assert cb.basis.tolist() == [[0, 0, 0], [1, 0, 0], [0, 0, 1]]  # 1, x, p: no y
    assert not np.any(cb.basis[:, 1])


def test_a_set_mixing_the_invariant_variable_gives_the_affine_form():
    prob = corridor(domain=(("1 - x^2", "x + y", "1 - p^2"),))
    cb = condition_bases(prob, "derivative", 0, prob.derivative_sets(0), 2, {1: 0})
    assert cb.form == "affine"
    assert cb.dropped == (False, False, False)  # dropping x + y >= 0 would widen the set in x
    assert all(not np.any(b[:, 1]) for b in cb.multiplier_bases)  # multipliers free of y
    assert rows(cb.basis) == {(0, 0, 0), (1, 0, 0), (0, 0, 1), (0, 1, 0)}  # 1, x, p, y


def test_affine_form_has_degree_at_most_one_in_the_invariant_variable():
    prob = corridor(degree=4)
    # B's clock term c_y y: the unsafe target is of degree 1 in y.
    cb = condition_bases(prob, "unsafe", 0, prob.unsafe, 4, {1: 1})
    assert cb.form == "affine"
    present = {(0, 0, 0), (1, 0, 0), (0, 0, 1), (2, 0, 0), (1, 0, 1), (0, 0, 2)}
    times_y = {(0, 1, 0), (1, 1, 0), (0, 1, 1)}
    assert rows(cb.basis) == present | times_y
    assert cb.basis[:, 1].max() == 1
    assert all(not np.any(b[:, 1]) for b in cb.multiplier_bases)


@pytest.mark.parametrize(("in_target", "unsafe"), [(3, ("x - 0.8",)), (1, ("x - 0.8", "1 - y^4"))])
def test_degree_above_two_in_the_invariant_variable_keeps_the_dense_form(in_target, unsafe):
    prob = corridor(degree=4, unsafe=unsafe)
    cb = condition_bases(prob, "unsafe", 0, prob.unsafe, 4, {1: in_target})
    assert cb.form == "dense"
    assert len(cb.basis) == 10  # every monomial of degree <= 2 in x, y, p
    assert (0, 2, 0) in rows(cb.basis)


def test_disturbance_adds_the_w_box_and_a_w_block_to_the_gram_basis():
    kw = dict(variables=("x",), field=("-x",), initial=("0.25 - x^2",), unsafe=("x - 2",),
              domain=(("1 - x^2",),), degree=2, disturbance=(0.1,))
    prob = BarrierProblem.from_expressions(**kw)
    sets = prob.derivative_sets(0)  # 1 - x^2, then 0.01 - w^2
    cb = condition_bases(prob, "derivative", 0, sets, 2, {})
    assert [b.tolist() for b in cb.multiplier_bases] == [[[0, 0]], [[0, 0]]]
    assert cb.basis.tolist() == [[0, 0], [1, 0], [0, 1]]  # 1, x, then w * 1
    # The other conditions are not lifted: no w column.
    assert condition_bases(prob, "initial", 0, prob.initial, 2, {}).basis.shape == (2, 1)
    # disturbance_degree = 1: the w box's multiplier and the w block go up to degree 1 in x.
    wide = BarrierProblem.from_expressions(**kw, disturbance_degree=1)
    cw = condition_bases(wide, "derivative", 0, wide.derivative_sets(0), 2, {})
    assert cw.multiplier_bases[1].tolist() == [[0, 0], [1, 0]]
    assert cw.basis.tolist() == [[0, 0], [1, 0], [0, 1], [1, 1]]  # 1, x, w, x w


def _walls(corridor, vertices):
    return corridor.replace(obstacles=[{"vertices": v} for v in vertices])


def test_corridor_is_invariant_in_y_and_the_true_field_agrees():
    s = load_scenario("corridor")
    assert invariant_axes(s) == (1,)
    # Independent check: the ray-casting field at states moved along y is the same.
    rng = np.random.default_rng(3)
    states = s.domain.sample(rng, 400)
    states = states[np.abs(states[:, 0]) < 4.9]
    moved = states + np.array([0.0, 7.3, 0.0])
    np.testing.assert_array_equal(closed_loop_field(s, states), closed_loop_field(s, moved))


def test_invariance_is_refused_where_the_rays_can_tell_the_difference():
    s = load_scenario("corridor")
    # The left wall ends 25.6 m above the domain (y = 10): beyond the 25 m range, still invariant.
    far = [[[-8, -100], [-5, -100], [-5, 35.6], [-8, 35.6]], [[5, -100], [8, -100], [8, 100], [5, 100]]]
    assert invariant_axes(_walls(s, far)) == (1,)
    # Ending 20 m above it, the end is in reach of a ray from the top of the domain.
    near = [[[-8, -100], [-5, -100], [-5, 30.0], [-8, 30.0]], [[5, -100], [8, -100], [8, 100], [5, 100]]]
    assert invariant_axes(_walls(s, near)) == ()
    # ... and the true field does change along y there (a ray from y = 9.5 sees the end).
    st = np.array([[-4.0, 9.5, 0.6], [-4.0, 2.0, 0.6]])
    f_near = closed_loop_field(_walls(s, near), st)
    assert f_near[0, 2] != f_near[1, 2]
    # A wall 1e-3 rad off vertical is not invariant; nor is one whose end an uncertainty of 1 m brings in reach.
    tilted = [[[-8, -100], [-5, -100], [-4.8, 100], [-8, 100]], [[5, -100], [8, -100], [8, 100], [5, 100]]]
    assert invariant_axes(_walls(s, tilted)) == ()
    unsure = s.replace(obstacles=[{"vertices": far[0], "position_uncertainty": 1.0}, {"vertices": far[1]}])
    assert invariant_axes(unsure) == ()
    # A corridor along x (walls above and below) is invariant in x; forest3 in neither.
    along_x = s.replace(
        domain={"x": [-10.0, 10.0], "y": [-6.0, 6.0], "psi": [-1.3, 1.3]},
        initial_set={"x": [-9.0, -7.0], "y": [-1.0, 1.0], "psi": [-0.2, 0.2]},
        obstacles=[{"vertices": [[-100, -8], [100, -8], [100, -5], [-100, -5]]},
                   {"vertices": [[-100, 5], [100, 5], [100, 8], [-100, 8]]}])
    assert invariant_axes(along_x) == (0,)
    assert invariant_axes(load_scenario("forest3")) == ()


def test_fit_with_an_invariant_variable_equals_the_fit_without_it():
    """Leaving y out of p and q is the same fit as fitting in x alone (an independent reference)."""
    rng = np.random.default_rng(0)
    z = rng.uniform(-1, 1, (600, 2))
    f = np.column_stack([np.tanh(2 * z[:, 0]), np.ones(len(z))])
    kw = {"p_degree": 3, "q_degree": 2, "passes": 2, "q_margin": 1e-3}
    p, q, _, basis, _ = fit_rational(z, f, invariant_variables=(1,), component_weights=[1.0, 0.0], **kw)
    assert all(np.all(pj.monomials[pj.coefficients != 0][:, 1] == 0) for pj in (p[0], q))
    assert np.all(basis[:, 1] == 0)
    p1, q1, *_ = fit_rational(z[:, :1], f[:, :1], **kw)
    zt = np.column_stack([np.linspace(-1, 1, 9), np.linspace(1, -1, 9)])
    ours = p[0].evaluate(zt) / q.evaluate(zt)
    ref = p1[0].evaluate(zt[:, :1]) / q1.evaluate(zt[:, :1])
    np.testing.assert_allclose(ours, ref, atol=1e-5)
    with pytest.raises(ValueError, match="invariant_variables"):
        FitOptions(invariant_variables=(2,))


def _clock_problem(invariant, domain=("1 - x^2", "1 - y^2")):
    """x' = 1, y' = 1 on [-1, 1]^2: from x - y <= -1.7 the flight leaves the box before x = 0.5.

    No barrier B(x) exists (it would have to fall along x from <= 0 to >= 1), but
    B = 2 (x - y) + 3 does: dB/dt = 0, B <= -0.4 on the start, B >= 2 on {x >= 0.5}.
    """
    return BarrierProblem.from_expressions(
        variables=("x", "y"), field=("1", "1"),
        initial=("(x + 1) * (-0.9 - x) / 0.0025", "(y - 0.8) * (1 - y) / 0.01"),
        unsafe=("x - 0.5", "1 - x^2", "1 - y^2"), domain=(domain,), degree=2,
        invariant_variables=invariant)


def test_a_clock_term_certifies_what_no_barrier_free_of_y_can():
    prob = _clock_problem((1,))
    sol = search_barrier(prob)
    assert sol.status is SearchStatus.FOUND
    b = sol.barrier
    # B is a polynomial in x plus c * y, with c < 0 (it falls as the flight goes up).
    y_terms = {m: c for m, c in b.terms().items() if m[1] > 0}
    assert set(y_terms) == {(0, 1)} and y_terms[(0, 1)] < 0
    deriv = next(c for c in sol.sos if c.condition == "derivative")
    assert np.all(deriv.basis[:, 1] == 0)  # its Gram basis leaves y out ...
    assert [len(m) for m in deriv.multiplier_bases] == [len(deriv.multiplier_bases[0]), 0]  # ... and 1 - y^2
    # The checks after the solve (float, then exact with the sets as given) pass.
    rng = np.random.default_rng(1)
    pts = {"initial": np.column_stack([rng.uniform(-1, -0.9, 500), rng.uniform(0.8, 1, 500)]),
           "unsafe": np.column_stack([rng.uniform(0.5, 1, 500), rng.uniform(-1, 1, 500)]),
           "domain": rng.uniform(-1, 1, (500, 2))}
    assert check_barrier(sol, pts).ok
    exact_sets = {"initial": prob.initial, "unsafe": prob.unsafe, "domain": prob.domain}
    assert exact_check_barrier(sol, exact_sets).ok
    # Without the clock (y left out of B altogether) no barrier exists, even on samples.
    no_clock = BarrierProblem.from_expressions(
        variables=("x",), field=("1",), initial=("(x + 1) * (-0.9 - x) / 0.0025",),
        unsafe=("x - 0.5", "1 - x^2"), domain=(("1 - x^2",),), degree=2)
    test = sampled_feasibility(no_clock, {k: v[:, :1] for k, v in pts.items()})
    assert not test.feasible_on_samples


def test_the_sparse_program_is_smaller_and_agrees_with_the_dense_one():
    dense, sparse = search_barrier(_clock_problem(())), search_barrier(_clock_problem((1,)))
    assert dense.status is sparse.status is SearchStatus.FOUND
    size = {s: sum(len(c.basis) for c in sol.sos) for s, sol in (("dense", dense), ("sparse", sparse))}
    assert size["sparse"] < size["dense"]
    # Both certify the same start; on the trajectories x - y = const, B may only fall.
    for sol in (dense, sparse):
        assert np.all(sol.evaluate(np.array([[-0.95, 0.9], [-1.0, 1.0]])) <= 0)


def test_problems_whose_field_depends_on_the_invariant_variable_are_refused():
    with pytest.raises(ValueError, match="field\\[0\\]: depends on y"):
        BarrierProblem.from_expressions(variables=("x", "y"), field=("-x * y", "1"), initial=("1 - x^2",),
                                        unsafe=("x - 2",), domain=((),), invariant_variables=(1,))
    with pytest.raises(ValueError, match="invariant_variables"):
        BarrierProblem.from_expressions(variables=("x",), field=("-x",), initial=("1 - x^2",),
                                        unsafe=("x - 2",), domain=((),), invariant_variables=(0,))


def test_a_set_that_mixes_x_and_y_is_kept_not_dropped():
    """Dropping ``3 - x - y`` would widen the derivative piece in x: it keeps a multiplier."""
    prob = _clock_problem((1,), domain=("1 - x^2", "1 - y^2", "3 - x - y"))
    sol = search_barrier(prob)
    assert sol.status is SearchStatus.FOUND
    deriv = next(c for c in sol.sos if c.condition == "derivative")
    assert len(deriv.multiplier_bases) == 3 and all(len(b) > 0 for b in deriv.multiplier_bases)
    assert np.any(deriv.basis[:, 1] == 1) and deriv.basis[:, 1].max() == 1  # y to degree 1: the affine form
    assert exact_check_barrier(sol, {"initial": prob.initial, "unsafe": prob.unsafe, "domain": prob.domain}).ok


def test_every_control_law_depends_on_the_position_only_through_the_readings():
    """What invariant_axes assumes: the same readings and heading give the same yaw rate anywhere."""
    from uavcert.controller import CONTROL_LAWS, yaw_rate
    from uavcert.gains import CONTROLLER_GAINS

    s = load_scenario("corridor")
    rng = np.random.default_rng(4)
    states = s.domain.sample(rng, 50)
    ranges = np.where(rng.uniform(size=(50, s.sensor.rays)) < 0.3, np.inf, rng.uniform(1, 25, (50, s.sensor.rays)))
    moved = states + np.column_stack([rng.uniform(-40, 40, 50), rng.uniform(-40, 40, 50), np.zeros(50)])
    for kind in CONTROL_LAWS:
        gains = {g.name: 1.0 for g in CONTROLLER_GAINS[kind]}
        params = s.replace(controller={"kind": kind, **gains}).controller
        np.testing.assert_array_equal(yaw_rate(states, ranges, params, s.sensor, 10.0),
                                      yaw_rate(moved, ranges, params, s.sensor, 10.0))


def test_explicit_collar_and_degrees_hold_under_invariance():
    o = VerifyOptions.trusted(collar=1.5, fit_changes={"q_degree": 2})
    e = resolve(load_scenario("corridor"), o)
    assert (e.collar, e.fit.q_degree, e.fit.invariant_variables) == (1.5, 2, (1,))
    # Setting the invariant ones as well: those win there.
    e = resolve(load_scenario("corridor"), VerifyOptions.trusted(collar=1.5, invariant_collar=0.75))
    assert e.collar == 0.75 and VerifyOptions.trusted(collar=1.5, invariant_collar=0.75).collar == 1.5
    # Applying them twice changes nothing.
    assert resolve(load_scenario("corridor"), e) == e


def test_resolve_follows_the_scenario_and_the_option():
    o = VerifyOptions.trusted(invariance="auto", invariant_p_degree=9, invariant_q_degree=4, invariant_collar=0.5)
    e = resolve(load_scenario("corridor"), o)
    assert (e.fit.invariant_variables, e.fit.p_degree, e.fit.q_degree, e.collar) == ((1,), 9, 4, 0.5)
    assert resolve(load_scenario("forest3"), o) is o
    off = o.updated(invariance="none")
    assert resolve(load_scenario("corridor"), off) is off
    for bad in ({"invariance": "yes"}, {"invariant_p_degree": -1}, {"invariant_q_degree": 3},
                {"invariant_collar": -0.5}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            VerifyOptions.trusted(**bad)


@pytest.mark.slow
def test_sparse_corridor_verifies_and_its_file_rechecks_exactly(corridor_sparse):
    import json

    from uavcert.recheck import check_certificate

    v, path = corridor_sparse
    assert v.verified, v.reasons
    assert v.model.invariant_variables == (1,)
    for pj in (*v.model.p, v.model.q):
        assert np.all(pj.monomials[pj.coefficients != 0][:, 1] == 0)
    for b in v.barriers:
        y_deg = b.monomials[b.coefficients != 0][:, 1]
        assert y_deg.max() <= 1 and np.all(b.monomials[b.coefficients != 0][y_deg == 1].sum(axis=1) == 1)
    # The convex programs' derivative identities are free of y (the alternation's, with L, are not:
    # the e2e test below re-checks such a file).
    res = check_certificate(path, band_seed=0)  # a fixed band seed: the band test is statistical
    assert res.ok, res.reasons
    data = json.loads(path.read_text())
    assert data["model"]["how"]["invariant_variables"] == [1]
    bases = [np.array(c["basis"]).reshape(-1, 3 + len(v.model.disturbance)) for e in data["proof"]["barriers"]
             for c in e["sos"] if c["condition"] == "derivative"]
    assert bases and all(b.shape[0] > 0 for b in bases)


@pytest.mark.slow
def test_sparse_corridor_true_runs_keep_the_collar(corridor_sparse):
    """Independent of the proof: true-loop runs from the certified set keep the 0.5 m collar."""

    from uavcert.options import true_loop_options
    from uavcert.simulate import simulate

    v, _ = corridor_sparse
    s = v.scenario
    states = s.domain.sample(np.random.default_rng(11), 20000)
    inside = states[v.barrier_max(states) <= 0][:300]
    assert len(inside) == 300
    res = simulate(s, inside, dataclasses.replace(true_loop_options(v.options), track_clearance=True))
    assert v.options.collar == 0.5 and (v.options.fit.p_degree, v.options.fit.q_degree) == (5, 4)
    assert res.clearance.min() >= 0.5 - s.aircraft.speed * v.options.simulate.dt / 2


@pytest.mark.e2e
def test_cli_says_when_it_uses_the_sparse_bases(tmp_path, capsys):
    from uavcert.cli import main

    argv = ["verify", "corridor", "--out", str(tmp_path), "--samples", "3000", "--true-loop", "50",
            "--safe-samples", "50", "--alternate", "0", "--refine", "0", "--no-figures"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "fit p5/q4 in x, psi on 3000 samples" in text and "does not depend on y here" in text
    assert "keep the 0.5 m collar" in text and "status: verified" in text
    # The file holds dropped multipliers ([] bases) and re-checks; tampering with them fails.
    import json

    path = tmp_path / "certificate.json"
    data = json.loads(path.read_text())
    entries = [c for e in data["proof"]["barriers"] + data["proof"]["guards"] for c in e["sos"]]
    dropped = [(c, k) for c in entries for k, b in enumerate(c["multiplier_bases"]) if b == []]
    kept = [(c, k) for c in entries if c["condition"] == "derivative"
            for k, b in enumerate(c["multiplier_bases"]) if b != []]
    assert dropped and kept
    assert main(["check", str(path), "--seed", "0"]) == 0
    capsys.readouterr()
    for label, (c, k) in (("planted", dropped[0]), ("removed", kept[0])):
        bad = json.loads(path.read_text())
        entry = next(x for e in bad["proof"]["barriers"] + bad["proof"]["guards"] for x in e["sos"]
                     if x["condition"] == c["condition"] and x["piece"] == c["piece"] and x["basis"] == c["basis"])
        if label == "planted":  # a nonzero multiplier where the proof had none
            entry["multipliers"][k] = {"monomials": [[0] * len(entry["basis"][0])], "coefficients": [1e-3]}
        else:  # a needed multiplier taken out
            entry["multipliers"][k] = {"monomials": [], "coefficients": []}
            entry["multiplier_bases"][k], entry["multiplier_grams"][k] = [], []
            if "multiplier_grams_exact" in entry:
                entry["multiplier_grams_exact"][k] = []
        tampered = tmp_path / f"{label}.json"
        tampered.write_text(json.dumps(bad))
        assert main(["check", str(tampered)]) != 0, label
        capsys.readouterr()
    # --invariance none: all three variables, the general trusted settings (p5/q2, 1.5 m).
    assert main(argv + ["--invariance", "none"]) == 0
    text = capsys.readouterr().out
    assert "fit p5/q2 on 3000 samples" in text and "does not depend" not in text and "1.5 m collar" in text


@pytest.mark.slow
def test_report_says_which_fit_and_bases_it_used(corridor_sparse, tmp_path, coarse_figures):
    from uavcert.report import write_report

    v, _ = corridor_sparse
    page = write_report(v, tmp_path)["html"].read_text()
    assert "fit: p5/q4 in x, psi (the true field does not depend on y here" in page
    assert "stays 0.5 m clear of every obstacle" in page
