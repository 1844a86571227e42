"""Chain certificates (issue 16): tubes, the joint SOS program, the exact proof and the region answer.

Known answers: without obstacles every trajectory leaves the domain, so the whole X0 must
be certified; in a box canyon every run collides, so nothing may be. A
hand-over that is broken on purpose must fail the exact proof, with a point of the face
where the broken inequality is violated as independent evidence. A straddled toy forest
gets one piece on each side.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from uavcert.cells import CellOptions
from uavcert.rational import RationalPolynomial, to_rational
from uavcert.scenario import load_scenario, scenario_from_dict
from uavcert.simulate import Outcome, SimulateOptions, simulate
from uavcert.tubes import Frame, frame_map, slab_edges, substitute

TOY = CellOptions.paper(slab_length=4.0, degree=4, runs=60, samples=600, true_loop=200, coverage_samples=2000,
                        strips=2, min_runs=10)


def _toy(obstacles: list[dict], y_top: float = -2.0, x: tuple[float, float] = (-12.0, 12.0)):
    d = load_scenario("forest3").to_dict()
    d["name"] = "toy"
    d["domain"]["y"] = [-12.0, y_top]
    d["domain"]["x"] = list(x)
    d["obstacles"] = obstacles
    return scenario_from_dict(d, source="toy.toml")


# ----------------------------------------------------------------------------- tubes (no solver)


def test_frame_round_trip_and_exact_inverse():
    f = Frame(((0.5, 0.125, 0.0), (0.0, 2.0, 0.0), (0.0, -0.25, 0.1875)), (0.25, -8.0, 0.0625))
    rng = np.random.default_rng(0)
    w = rng.uniform(-1, 1, size=(20, 3))
    np.testing.assert_allclose(f.to_w(f.to_s(w)), w, atol=1e-12)
    inv = np.array([[float(v) for v in row] for row in f.exact_inverse()])
    np.testing.assert_allclose(inv @ f.matrix, np.eye(3), atol=1e-15)
    # x = c_x + r_x u + s_x t by hand at w = (1, 1, 0)
    assert f.to_s(np.array([[1.0, 1.0, 0.0]]))[0, 0] == pytest.approx(0.25 + 0.5 + 0.125)


def test_frame_map_is_exact():
    a = Frame(((0.5, 0.125, 0.0), (0.0, 2.0, 0.0), (0.0, -0.25, 0.1875)), (0.25, -8.0, 0.0625))
    b = Frame(((0.75, 0.0625, 0.0), (0.0, 1.0, 0.0), (0.0, 0.125, 0.25)), (0.5, -5.0, 0.0))
    lin = frame_map(a, b)
    p = RationalPolynomial({(2, 1, 0): 3, (0, 0, 1): -1, (0, 0, 0): 2}, 3)
    q = substitute(p, lin)
    for w in ([0.5, -0.25, 0.75], [-1.0, 1.0, 0.0]):
        s = a.to_s(np.array([w]))[0]
        wb = np.linalg.solve(b.matrix, s - b.center)
        exact_wb = [lin[j].evaluate([to_rational(v) for v in w]) for j in range(3)]
        np.testing.assert_allclose([float(v) for v in exact_wb], wb, atol=1e-12)
        assert float(q.evaluate([to_rational(v) for v in w])) == pytest.approx(
            float(p.evaluate([to_rational(v) for v in wb])), abs=1e-9)


def test_slab_edges():
    sc = load_scenario("forest3")
    assert slab_edges(sc, 2.0)[:3] == [-10.0, -6.0, -4.0]
    assert slab_edges(sc, 2.0)[-1] == 30.0
    assert all(b > a for a, b in zip(slab_edges(sc, 3.0)[:-1], slab_edges(sc, 3.0)[1:], strict=True))


def test_slab_edges_are_binary_and_consecutive_slabs_meet_exactly():
    """With L = 2.2 m the float edges are not binary fractions; rounded to 1/64 the slabs meet exactly."""
    from uavcert.tubes import QUANTUM, chain_faults, plan_frames

    sc = _toy([], y_top=4.0)
    edges = slab_edges(sc, 2.2)
    assert all(float(e / QUANTUM).is_integer() for e in edges)
    piece = (sc.initial_set.lower, sc.initial_set.upper)
    frames = plan_frames(sc, piece, 2.2, (0.3, 0.1), 40, np.random.default_rng(0))
    assert len(frames) == len(edges) - 1
    assert chain_faults(sc, frames, piece) == []
    moved = Frame(frames[1].A, (frames[1].c[0], frames[1].c[1] + QUANTUM, frames[1].c[2]))
    assert any("does not start" in f for f in chain_faults(sc, (frames[0], moved), piece))


def test_uncertain_obstacles_are_refused():
    from uavcert.region import verify_region

    sc = _toy([{"vertices": [[5.0, 0.0], [6.0, 0.0], [6.0, 1.0]], "position_uncertainty": 0.2}])
    with pytest.raises(ValueError, match="position_uncertainty"):
        verify_region(sc, TOY)


def test_frame_refuses_bad_shapes():
    with pytest.raises(ValueError, match="form"):
        Frame(((0.5, 0.0, 0.1), (0.0, 2.0, 0.0), (0.0, 0.0, 0.2)), (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="> 0"):
        Frame(((0.0, 0.0, 0.0), (0.0, 2.0, 0.0), (0.0, 0.0, 0.2)), (0.0, 0.0, 0.0))


def test_hold_faces_by_hand():
    """Tube 1's lower face must hold tube 0's upper face: widths by hand, then exactly on a grid of the face."""
    from fractions import Fraction

    from uavcert.tubes import hold_faces

    below = Frame(((1.0, 0.5, 0.0), (0.0, 2.0, 0.0), (0.0, -0.25, 0.25)), (0.0, -8.0, 0.0))
    # upper face of `below` (t = 1, y = -6): x in 0.5 +- 1 = [-0.5, 1.5], psi in -0.25 +- 0.25 = [-0.5, 0]
    above = Frame(((0.5, 0.25, 0.0), (0.0, 1.0, 0.0), (0.0, 0.125, 0.375)), (0.75, -5.0, -0.125))
    # lower face of `above` (t = -1): x centre 0.5, psi centre -0.25; so r_x >= 1.0, r_psi stays 0.375 >= 0.25
    out = hold_faces((below, above))
    assert out[0] == below
    assert out[1].A == ((1.0, 0.25, 0.0), (0.0, 1.0, 0.0), (0.0, 0.125, 0.375)) and out[1].c == above.c
    # brute force: every point of the face below, in exact rationals, lies in the face above (|u|, |v| <= 1)
    a, c = out[1].exact()
    inv = out[1].exact_inverse()
    for u in np.linspace(-1, 1, 9):
        for v in np.linspace(-1, 1, 9):
            s = below.to_s(np.array([[u, 1.0, v]]))[0]
            w = [sum((to_rational(float(s[m])) - c[m]) * inv[j][m] for m in range(3)) for j in range(3)]
            assert w[1] == Fraction(-1) and abs(w[0]) <= 1 and abs(w[2]) <= 1
    # widths already large enough are kept; a tube that is shifted gets wider by the shift
    assert hold_faces((below, Frame(((2.0, 0.25, 0.0), (0.0, 1.0, 0.0), (0.0, 0.125, 0.5)), above.c)))[1].A[0][0] == 2.0
    shifted = Frame(above.A, (1.75, -5.0, -0.125))  # lower-face centre 1.5: reach down to -0.5 needs r_x 2
    assert hold_faces((below, shifted))[1].A[0][0] == 2.0


def _held(below, above):
    """Every corner of ``below``'s upper face lies in ``above``'s lower face, in exact rationals."""
    c, inv = above.exact()[1], above.exact_inverse()
    for u in (-1.0, 1.0):
        for v in (-1.0, 1.0):
            s = below.to_s(np.array([[u, 1.0, v]]))[0]
            w = [sum((to_rational(float(s[m])) - c[m]) * inv[j][m] for m in range(3)) for j in range(3)]
            if w[1] != -1 or abs(w[0]) > 1 or abs(w[2]) > 1:
                return False
    return True


def test_joined_tubes_recover_a_known_centre_line():
    """States on a known piecewise-linear centre line (knots on the 1/32 grid): the fit returns it exactly."""
    from fractions import Fraction

    from uavcert.tubes import _joined_frames

    edges = [-10.0, -8.0, -6.0, -4.0]
    knots_x, knots_psi = [0.0, 0.5, 1.25, 1.0], [0.0, 0.125, -0.0625, 0.0]
    data = []
    for k, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        y = np.linspace(a, b, 50)
        t = (y - a) / (b - a)
        x = knots_x[k] + t * (knots_x[k + 1] - knots_x[k])
        psi = knots_psi[k] + t * (knots_psi[k + 1] - knots_psi[k])
        data.append((a, b, np.column_stack([x, y, psi])))
    frames = _joined_frames(data, (0.3, 0.1))
    for k, f in enumerate(frames):
        assert f.c[0] - f.A[0][1] == knots_x[k] and f.c[0] + f.A[0][1] == knots_x[k + 1]
        assert f.c[2] - f.A[2][1] == knots_psi[k] and f.c[2] + f.A[2][1] == knots_psi[k + 1]
        assert f.A[0][0] == 20 / 64 and f.A[2][2] == 7 / 64  # the margins rounded up to 1/64: 0.3 -> 0.3125
        assert f.c[1] == (edges[k] + edges[k + 1]) / 2 and f.A[1][1] == 1.0
    # knots off the grid: rounded to the nearest 1/32 (within 1/64), so centres, slopes and widths are
    # multiples of 1/64 and the slabs still meet exactly; the widths grow by the rounding to hold the runs
    off = [(a, b, st + np.array([0.3, 0.0, 0.011])) for a, b, st in data]
    frames = _joined_frames(off, (0.3, 0.1))
    for k, f in enumerate(frames):
        for v in (f.c[0], f.c[2], f.A[0][1], f.A[2][1], f.A[0][0], f.A[2][2]):
            assert Fraction(v * 64).denominator == 1
        assert abs(f.c[0] - f.A[0][1] - (knots_x[k] + 0.3)) <= 1 / 64
        assert abs(f.c[2] - f.A[2][1] - (knots_psi[k] + 0.011)) <= 1 / 64
        assert np.all(np.abs(f.to_w(off[k][2])) <= 1)
    assert all(a.c[0] + a.A[0][1] == b.c[0] - b.A[0][1] for a, b in zip(frames[:-1], frames[1:], strict=True))


def test_joined_tubes_meet_at_every_face_hold_the_runs_and_never_narrow():
    from uavcert.tubes import chain_faults, plan_frames, plan_tubes, slab_states

    sc = load_scenario("forest3")
    piece = (sc.initial_set.lower, sc.initial_set.upper)
    joined = plan_frames(sc, piece, 2.0, (0.3, 0.1), 40, np.random.default_rng(0), "joined")
    states = [st for _, _, st in slab_states(sc, piece, 2.0, 40, np.random.default_rng(0))]
    assert len(joined) == len(states) > 5
    for f, st in zip(joined, states, strict=True):
        assert np.all(np.abs(f.to_w(st)) <= 1 + 1e-12)  # every run's state of the slab is in its tube
    for a, b in zip(joined[:-1], joined[1:], strict=True):
        for row in (0, 2):  # centre lines continuous (exactly), widths never shrinking
            assert a.c[row] + a.A[row][1] == b.c[row] - b.A[row][1]
            assert b.A[row][row] >= a.A[row][row]
        assert _held(a, b)
    assert not chain_faults(sc, joined, piece)
    tubes = plan_tubes(sc, piece, 2.0, (0.3, 0.1), 40, np.random.default_rng(0))
    assert tuple(tubes) == ("fitted", "faces", "joined") and tubes["joined"] == joined  # one set of runs for all
    assert tubes["fitted"] == plan_frames(sc, piece, 2.0, (0.3, 0.1), 40, np.random.default_rng(0))


def test_faces_tubes_only_widen_the_fitted_ones():
    from uavcert.tubes import plan_frames

    sc = load_scenario("forest3")
    piece = (sc.initial_set.lower, sc.initial_set.upper)
    fitted = plan_frames(sc, piece, 2.0, (0.3, 0.1), 40, np.random.default_rng(0))
    faces = plan_frames(sc, piece, 2.0, (0.3, 0.1), 40, np.random.default_rng(0), "faces")
    assert len(faces) == len(fitted)
    for f, g in zip(fitted, faces, strict=True):
        assert g.c == f.c and g.A[1] == f.A[1] and g.A[0][1] == f.A[0][1] and g.A[2][1] == f.A[2][1]
        assert g.A[0][0] >= f.A[0][0] and g.A[2][2] >= f.A[2][2]
    assert any(g.A[0][0] > f.A[0][0] for f, g in zip(fitted, faces, strict=True))

    assert all(_held(a, b) for a, b in zip(faces[:-1], faces[1:], strict=True))
    assert not all(_held(a, b) for a, b in zip(fitted[:-1], fitted[1:], strict=True))  # what faces tubes fix
    with pytest.raises(ValueError, match="tube shape"):
        plan_frames(sc, piece, 2.0, (0.3, 0.1), 40, np.random.default_rng(0), "round")
    for bad in ("faces", (), ("faces", "faces"), ("round",)):
        with pytest.raises(ValueError, match="tubes must be a list of distinct shapes"):
            CellOptions(tubes=bad)
    assert CellOptions(tubes=("faces", "fitted")).tubes == ("faces", "fitted")


def test_cell_options_check_their_values():
    with pytest.raises(ValueError, match="method"):
        CellOptions(method="magic")
    with pytest.raises(ValueError, match="slab_length"):
        CellOptions(slab_length=0.0)
    with pytest.raises(ValueError, match="margin"):
        CellOptions(margin=(0.3, -0.1))
    with pytest.raises(ValueError, match=r"domain_rounds must be None or an integer in \[0, 32\], got 33"):
        CellOptions(domain_rounds=33)
    with pytest.raises(ValueError, match="domain_stop"):
        CellOptions(domain_stop=1.5)
    assert CellOptions(domain_rounds=0).domain_rounds == 0


# ----------------------------------------------------------------------------- the solver and the proof


def _rebuilt(sc, ch):
    """The frames, exact sets and problems of a chain, rebuilt as the checker does."""
    from uavcert.tubes import slab_problem, slab_sets

    frames = tuple(s.frame for s in ch.slabs)
    sets = [slab_sets(sc, frames, k, ch.piece.box, TOY.collar) for k in range(len(frames))]
    probs = [slab_problem(sc, ch.slabs[k], sets[k], TOY.degree, TOY.trig_degrees, TOY.gram_margin)
             for k in range(len(frames))]
    return frames, sets, probs


@pytest.fixture(scope="module")
def free():
    """No obstacles, y up to -2 m: three slabs; every trajectory is safe (the known answer)."""
    from uavcert.region import verify_region

    sc = _toy([])
    return sc, verify_region(sc, TOY)


@pytest.mark.slow
def test_free_toy_answer_is_the_same_with_worker_processes(free):
    """The chains and the true-loop runs through 2-process mappers: the same region answer.

    With the lazy mapper each chain is named in a progress line as it is done.
    """
    from uavcert.campaign import process_imap, process_map
    from uavcert.region import verify_region

    sc, r = free
    p = verify_region(sc, TOY, mapper=process_map(2))
    assert (p.status, p.coverage, p.true_loop_runs, p.true_loop_collisions) == (
        r.status, r.coverage, r.true_loop_runs, r.true_loop_collisions)
    said: list[str] = []
    q = verify_region(sc, TOY, mapper=process_imap(2), progress=said.append)
    assert (q.status, q.coverage) == (r.status, r.coverage)
    lines = [m for m in said if m.startswith("chain ")]
    assert [m.split(" ")[1] for m in lines] == [f"{i + 1}/{len(r.chains)}" for i in range(len(r.chains))]
    assert all(("proved" in m) == c.certified for m, c in zip(lines, r.chains, strict=True))
    for a, b in zip(p.chains, r.chains, strict=True):
        assert all(np.array_equal(x.coefficients, y.coefficients) for x, y in zip(a.barriers, b.barriers, strict=True))


def test_free_toy_chain_certifies_all_of_x0(free):
    sc, r = free
    assert r.status == "verified"
    assert len(r.chains) == 1 and r.chains[0].certified and len(r.chains[0].slabs) >= 2
    assert r.coverage == 1.0 and r.covered_volume == 1.0
    assert r.true_loop_collisions == 0
    # every X0 state, and none outside the domain, is certified
    x0 = sc.initial_set.sample(np.random.default_rng(5), 500)
    assert r.certified_mask(x0).all()
    assert not r.certified_mask(np.array([[0.0, 5.0, 0.0], [20.0, -9.0, 0.0]])).any()
    assert "status: verified" in str(r)


def test_broken_handover_fails_the_exact_proof(free):
    """B_1 raised above B_0 on the face breaks the hand-over ``B_1 <= B_0``: the exact proof must say so."""
    from uavcert.chainproof import prove_chain

    sc, r = free
    ch = r.chains[0]
    frames, sets, probs = _rebuilt(sc, ch)
    assert prove_chain(probs, sets, ch.barriers, ch.certificates).ok
    # true-loop states of X0's runs on the face between slab 0 and slab 1 (certified, so B_0 <= 0 there)
    res = simulate(sc, sc.initial_set.sample(np.random.default_rng(1), 50),
                   SimulateOptions(exit_through_heading=False, record=True))
    face_y = frames[0].center[1] + frames[0].matrix[1, 1]
    hits = []
    for tr in res.trajectories:
        tr = tr[np.isfinite(tr[:, 0])]
        j = np.nonzero(tr[:, 1] >= face_y)[0]
        hits.append(tr[j[0]])
    s = np.array(hits)
    s[:, 1] = face_y
    b0 = ch.barriers[0].evaluate(frames[0].to_w(s))
    b1 = ch.barriers[1].evaluate(frames[1].to_w(s))
    assert np.all(b0 <= 0) and np.all(b1 <= b0 + 1e-9)
    lift = float(np.max(b0 - b1)) + 1.0  # now B_1 > B_0 at every one of these face states
    broken = list(ch.barriers)
    broken[1] = broken[1] + lift
    assert np.all(broken[1].evaluate(frames[1].to_w(s)) > b0)
    proof = prove_chain(probs, sets, tuple(broken), ch.certificates)
    assert not proof.ok
    assert any(why.startswith("slab 0: handover") for why in proof.reasons)


def test_nudged_barrier_fails_with_the_stored_exact_grams(free):
    from uavcert.chainproof import prove_chain

    sc, r = free
    ch = r.chains[0]
    frames, sets, probs = _rebuilt(sc, ch)
    assert prove_chain(probs, sets, ch.barriers, ch.certificates, exact_grams=ch.exact_grams).ok
    b = ch.barriers[1]
    nudged = dataclasses.replace(b, coefficients=b.coefficients + np.eye(len(b.coefficients))[3] * 1e-9)
    bars = list(ch.barriers)
    bars[1] = nudged
    assert not prove_chain(probs, sets, tuple(bars), ch.certificates, exact_grams=ch.exact_grams).ok


def test_the_proof_through_worker_processes_is_the_same_proof(free):
    """The slabs' proofs through a 2-process mapper: the same exact Grams, and a nudge still fails on its slab."""
    from uavcert.campaign import process_imap
    from uavcert.chainproof import prove_chain

    sc, r = free
    ch = r.chains[0]
    frames, sets, probs = _rebuilt(sc, ch)
    here = prove_chain(probs, sets, ch.barriers, ch.certificates)
    there = prove_chain(probs, sets, ch.barriers, ch.certificates, mapper=process_imap(2))
    assert here.ok and there.ok and here.grams.keys() == there.grams.keys() == ch.exact_grams.keys()
    assert all(here.grams[k] == there.grams[k] for k in here.grams)
    last = len(ch.barriers) - 1  # its own identities and the hand-over below it hold B_last
    b = ch.barriers[last]
    bars = list(ch.barriers)
    bars[last] = dataclasses.replace(b, coefficients=b.coefficients + np.eye(len(b.coefficients))[0] * 1e-9)
    bad = prove_chain(probs, sets, tuple(bars), ch.certificates, exact_grams=ch.exact_grams, mapper=process_imap(2))
    assert not bad.ok and bad.reasons
    assert all(w.startswith((f"slab {last - 1}:", f"slab {last}:")) for w in bad.reasons)


def test_a_piece_not_proved_with_one_tube_shape_is_chained_with_the_next(monkeypatch):
    """tubes = (fitted, faces): the first chain fails (made infeasible here), so the piece gets a faces chain."""
    import uavcert.chainpiece as chainpiece
    import uavcert.region as region
    from uavcert.tubes import hold_faces

    sc = _toy([])
    (piece,), _ = region.passing_pieces(sc, TOY)
    real, calls = chainpiece.solve_chain, []

    def first_fails(problems, sets, **kw):
        calls.append(len(problems))
        return chainpiece.ChainSolution(status="infeasible", solver="stub") if len(calls) == 1 else real(problems, sets,
                                                                                                      **kw)

    monkeypatch.setattr(chainpiece, "solve_chain", first_fails)
    opts = dataclasses.replace(TOY, tubes=("fitted", "faces"))
    ch = region.certify_piece((sc, piece, opts))
    assert len(calls) == 2 and ch.certified and ch.tubes == "faces"
    assert ch.earlier == ("fitted tubes: no solution of the joint program (infeasible; stub)",)
    fitted, _ = region.plan_piece(sc, piece.box, opts, "fitted")
    assert tuple(s.frame for s in ch.slabs) == hold_faces(fitted)  # the second chain is on the widened tubes
    _, faces_slabs = region.plan_piece(sc, piece.box, opts, "faces")
    assert len(ch.slabs) == len(faces_slabs)
    assert all(np.array_equal(a.model.coefficients, b.model.coefficients) for a, b in zip(ch.slabs, faces_slabs))
    calls.clear()
    alone = region.certify_piece((sc, piece, dataclasses.replace(TOY, tubes=("fitted",))))
    assert len(calls) == 1 and not alone.certified and alone.earlier == () and alone.tubes == "fitted"


def test_a_piece_draws_its_runs_once_for_every_tube_shape(monkeypatch):
    """certify_piece with three shapes, none proved (stubbed): the true-loop runs are drawn by one plan_tubes call."""
    import uavcert.chainpiece as chainpiece
    import uavcert.region as region

    sc = _toy([])
    (piece,), _ = region.passing_pieces(sc, TOY)
    plans, real = [], chainpiece.plan_tubes
    monkeypatch.setattr(chainpiece, "plan_tubes", lambda *a, **k: plans.append(a[6]) or real(*a, **k))
    stub = chainpiece.ChainSolution(status="infeasible", solver="s")
    monkeypatch.setattr(chainpiece, "solve_chain", lambda *a, **k: stub)
    opts = dataclasses.replace(TOY, tubes=("joined", "faces", "fitted"))
    ch = region.certify_piece((sc, piece, opts))
    assert plans == [("joined", "faces", "fitted")] and len(ch.earlier) == 2 and ch.tubes == "fitted"


def test_an_earlier_shape_that_cannot_be_posed_fits_no_models(monkeypatch):
    """Faces tubes not posed (stubbed): no psi' model is fitted for them; the last shape's unposed chain keeps its."""
    import uavcert.chainpiece as chainpiece
    import uavcert.region as region

    sc = _toy([])
    (piece,), _ = region.passing_pieces(sc, TOY)
    fits = []
    real_fit = chainpiece.fit_slab
    monkeypatch.setattr(chainpiece, "chain_faults", lambda *a, **k: ["slab 1: stub"])
    monkeypatch.setattr(chainpiece, "fit_slab", lambda *a: fits.append(a[1]) or real_fit(*a))
    ch = region.certify_piece((sc, piece, dataclasses.replace(TOY, tubes=("faces", "fitted"))))
    fitted, _ = region.plan_piece(sc, piece.box, TOY, "fitted")
    assert ch.tubes == "fitted" and ch.earlier == ("faces tubes: not posed: slab 1: stub",)
    assert fits[:len(fitted)] == list(fitted) and len(fits) == 2 * len(fitted)  # the chain's fits, then plan_piece's
    assert tuple(s.frame for s in ch.slabs) == fitted and not ch.certified


def test_a_piece_is_posed_when_only_its_joined_tubes_can_be(monkeypatch):
    """_posed asks every shape of opts.tubes: joined tubes alone (stubbed as the only posable ones) suffice."""
    import uavcert.pieces as pieces
    from uavcert.tubes import plan_tubes

    sc = _toy([])
    (piece,), _ = pieces.passing_pieces(sc, TOY)
    joined = plan_tubes(sc, piece.box, TOY.slab_length, TOY.margin, TOY.runs,
                        np.random.default_rng([TOY.seed, 11]))["joined"]
    monkeypatch.setattr(pieces, "chain_faults", lambda sc_, frames, box, more=(): [] if frames == joined
                        else ["slab 0: stub"])
    assert pieces._posed(sc, piece, dataclasses.replace(TOY, tubes=("fitted", "joined")))
    assert not pieces._posed(sc, piece, dataclasses.replace(TOY, tubes=("fitted", "faces")))


def test_a_single_piece_sends_its_proof_through_the_mapper(monkeypatch):
    """One piece: its chain is solved here and the mapper gets the slabs' proofs (one job per slab)."""
    import uavcert.chainpiece as chainpiece
    import uavcert.region as region

    seen: list[tuple[str, int]] = []

    def mapper(fn, jobs):
        seen.append((fn.__name__, len(jobs)))
        return [fn(j) for j in jobs]

    sc = _toy([])
    pieces, _ = region.passing_pieces(sc, TOY)
    stub = chainpiece.ChainSolution(status="infeasible")
    monkeypatch.setattr(chainpiece, "solve_chain", lambda problems, sets, **kw: stub)
    (ch,) = region._solve_chains(sc, pieces[:1], TOY, mapper, lambda msg: None)
    assert ch.status == "infeasible" and seen == []  # nothing to prove
    monkeypatch.undo()
    (ch,) = region._solve_chains(sc, pieces[:1], TOY, mapper, lambda msg: None)
    assert ch.certified and seen == [("prove_slab", len(ch.slabs))]
    seen.clear()
    region._solve_chains(sc, pieces[:1] * 2, TOY, mapper, lambda msg: None)
    assert seen == [("certify_piece", 2)]  # two pieces: the chains go to the mapper, each proved where it is solved


@pytest.mark.slow
def test_box_canyon_certifies_nothing():
    """Walls left, right and ahead of X0: every run collides, so no state of X0 may be certified."""
    from uavcert.region import verify_region

    sc = _toy([{"vertices": [[-3.5, -12.5], [-2.5, -12.5], [-2.5, -2.0], [-3.5, -2.0]]},
               {"vertices": [[2.5, -12.5], [3.5, -12.5], [3.5, -2.0], [2.5, -2.0]]},
               {"vertices": [[-2.4, -3.5], [2.4, -3.5], [2.4, -2.5], [-2.4, -2.5]]}], y_top=0.0)
    res = simulate(sc, sc.initial_set.sample(np.random.default_rng(0), 100),
                   SimulateOptions(exit_through_heading=False))
    assert np.all(res.outcome == Outcome.COLLIDED)
    r = verify_region(sc, TOY)
    assert r.status == "failed" and r.coverage == 0.0 and not any(c.certified for c in r.chains)


@pytest.mark.slow
def test_straddled_toy_forest_splits_into_two_classes():
    """A thin post straight ahead of X0's centre: runs pass it left or right, split along a diagonal in (x, psi).

    The grid of X0 gives pieces of both classes and leaves the mixed cells out; every
    piece's own runs pass on its side only (an independent re-simulation).
    """
    from uavcert.obstruction import split_sides
    from uavcert.region import passing_pieces

    sc = _toy([{"vertices": [[-0.25, 4.0], [0.25, 4.0], [0.25, 5.0], [-0.25, 5.0]]}], y_top=12.0)
    sides = split_sides(sc, sc.initial_set.sample(np.random.default_rng(0), 200))
    assert sides.straddled() == [0]
    opts = TOY.updated(strips=8, runs=64, psi_strips=4, min_runs=4)
    pieces, dropped = passing_pieces(sc, opts)
    assert {p.side for p in pieces} == {"L", "R"} and dropped
    assert passing_pieces(sc, opts.updated(psi_strips=1))[0] == ()  # x strips alone: every strip is mixed
    assert CellOptions().psi_strips == 4  # so the default classifies this grid where the strips keep nothing
    maps: list[int] = []

    def counting(fn, jobs):
        maps.append(len(jobs))
        return [fn(j) for j in jobs]

    # the cells' runs through a mapper: one map per partition (8 strips, then the 8 x 4 grid), each in
    # RUN_BATCHES jobs of cells, the same answer
    from uavcert.pieces import RUN_BATCHES

    assert passing_pieces(sc, opts, run=counting) == (pieces, dropped) and maps == [RUN_BATCHES] * 2
    rng = np.random.default_rng(9)
    for p in pieces:
        lo, hi = p.box
        res = split_sides(sc, rng.uniform(lo, hi, size=(30, 3)))
        assert res.crash is None
        assert (res.left[0] == 0) if p.side == "R" else (res.right[0] == 0)


@pytest.mark.slow
def test_straddled_toy_region_answer_is_honest():
    """The chains of the straddled toy are measured infeasible (runs pass 0.2-1 m from the post and turn hard):
    whatever they prove, no state of a dropped cell or an unproved piece counts, and no certified run collides."""
    from uavcert.region import verify_region

    sc = _toy([{"vertices": [[-0.25, 4.0], [0.25, 4.0], [0.25, 5.0], [-0.25, 5.0]]}], y_top=12.0)
    r = verify_region(sc, TOY.updated(strips=8, runs=160, psi_strips=4))
    proved = sum(c.piece.volume for c in r.chains if c.certified) / sc.initial_set.volume
    assert r.covered_volume == pytest.approx(proved)
    assert r.coverage <= r.coverage_interval[1] and r.coverage_interval[0] <= proved + 1e-9
    assert r.status == ("partial" if proved > 0 else "failed") and r.true_loop_collisions == 0


@pytest.mark.slow
def test_cli_verify_cells_writes_a_region_file_that_checks(tmp_path, capsys):
    """`uavcert verify --cells` on the obstacle-free toy: exit 0, a /2 file that `uavcert check` re-proves."""
    from uavcert.cli import main
    from uavcert.scenario import write_scenario

    toml = write_scenario(_toy([]), tmp_path / "toy.toml")
    out = tmp_path / "out"
    args = ["verify", str(toml), "--cells", "--method", "paper", "--slab-length", "4", "--degree", "4",
            "--true-loop", "200", "--out", str(out), "--no-figures", "--workers", "1"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "X0 coverage: 1.000" in text and "status: verified" in text
    assert main(["check", str(out / "certificate.json"), "--seed", "4"]) == 0


def test_cli_verify_cells_refuses_settings_that_do_not_apply(capsys):
    from uavcert.cli import main

    assert main(["verify", "forest3", "--cells", "--samples", "100"]) == 2
    assert "--samples does not apply with --cells" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["verify", "forest3", "--cells", "--slab-length", "0.1"])
    assert exc.value.code == 2
    capsys.readouterr()
    assert main(["verify", "forest3", "--grow-domain", "2", "--slab-length", "3"]) == 2
    assert capsys.readouterr().err.strip() == ("uavcert verify: error: --slab-length, --grow-domain apply only "
                                               "with --cells")
    for rounds in ("0", "33", "two"):
        with pytest.raises(SystemExit) as exc:
            main(["verify", "forest3", "--cells", "--grow-domain", rounds])
        assert exc.value.code == 2
    capsys.readouterr()
    assert main(["verify", "forest3", "--tubes", "faces"]) == 2
    assert capsys.readouterr().err.strip() == "uavcert verify: error: --tubes apply only with --cells"
    assert main(["verify", "forest3", "--cut-failed", "1"]) == 2
    assert capsys.readouterr().err.strip() == "uavcert verify: error: --cut-failed apply only with --cells"
    for depth in ("4", "-1", "one"):
        with pytest.raises(SystemExit) as exc:
            main(["verify", "forest3", "--cells", "--cut-failed", depth])
        assert exc.value.code == 2
    capsys.readouterr()
    assert main(["verify", "forest3", "--side-cells", "2"]) == 2
    assert capsys.readouterr().err.strip() == "uavcert verify: error: --side-cells apply only with --cells"
    assert main(["verify", "forest3", "--no-join"]) == 2
    assert capsys.readouterr().err.strip() == "uavcert verify: error: --no-join apply only with --cells"
    for count in ("17", "-1", "two"):
        with pytest.raises(SystemExit) as exc:
            main(["verify", "forest3", "--cells", "--side-cells", count])
        assert exc.value.code == 2
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(["verify", "forest3", "--cells", "--tubes", "round"])
    assert exc.value.code == 2
    capsys.readouterr()
    assert main(["verify", "forest3", "--cells", "--tubes", "faces", "faces"]) == 2
    assert "tubes must be a list of distinct shapes" in capsys.readouterr().err


def test_cli_tubes_and_cuts_reach_the_region_options(monkeypatch, tmp_path):
    import uavcert.region as region
    from uavcert.cli import main

    got = []

    def stop(scenario, opts, **kw):
        got.append(opts)
        raise ValueError("stopped here")

    monkeypatch.setattr(region, "verify_region", stop)
    for flags, want in (([], ("joined", "faces", "fitted")), (["--tubes", "fitted"], ("fitted",)),
                        (["--tubes", "fitted", "faces"], ("fitted", "faces"))):
        assert main(["verify", "forest3", "--cells", "--out", str(tmp_path / "o"), *flags]) == 2
        assert got[-1].tubes == want
    for flags, depth in (([], 1), (["--cut-failed", "0"], 0), (["--cut-failed", "3"], 3)):
        assert main(["verify", "forest3", "--cells", "--out", str(tmp_path / "o"), *flags]) == 2
        assert got[-1].cut_depth == depth
    for flags, count in (([], 2), (["--side-cells", "0"], 0), (["--side-cells", "16"], 16)):
        assert main(["verify", "forest3", "--cells", "--out", str(tmp_path / "o"), *flags]) == 2
        assert got[-1].side_cells == count
    for flags, join in (([], True), (["--no-join"], False)):
        assert main(["verify", "forest3", "--cells", "--out", str(tmp_path / "o"), *flags]) == 2
        assert got[-1].join is join


# ----------------------------------------------------------------------------- pieces whose tubes cannot be posed


def test_split_unposed_halves_until_posed_by_hand(monkeypatch):
    """A stand-in rule: a piece can be posed iff it lies in x >= 0 and is at most 0.5 m wide.

    X0's piece x in [-1, 1]: halves [-1, 0] (no), [0, 1] (no: 1 m); quarters [-1, -0.5],
    [-0.5, 0] (no, at depth 2 they are left out), [0, 0.5], [0.5, 1] (yes).
    """
    import uavcert.pieces as pieces
    from uavcert.cells import Piece

    monkeypatch.setattr(pieces, "_posed", lambda sc, p, o: p.lower[0] >= 0 and p.upper[0] - p.lower[0] <= 0.5)
    piece = Piece((-1.0, -10.0, -0.1), (1.0, -8.0, 0.1), "L", 100)
    kept, dropped = pieces.split_unposed(None, [piece], TOY.updated(split_depth=2, cut_depth=None))
    assert sorted((p.lower[0], p.upper[0]) for p in kept) == [(0.0, 0.5), (0.5, 1.0)]
    assert sorted((d[0][0], d[1][0]) for d in dropped) == [(-1.0, -0.5), (-0.5, 0.0)]
    assert all(p.side == "L" and p.lower[1:] == piece.lower[1:] and p.upper[1:] == piece.upper[1:] for p in kept)
    assert sum(p.runs for p in kept) == 50  # a quarter of the runs each
    # depth 1: no half can be posed, so the piece stays (its chain will say why)
    kept1, dropped1 = pieces.split_unposed(None, [piece], TOY.updated(split_depth=1))
    assert kept1 == (piece,) and dropped1 == ()
    assert pieces.split_unposed(None, [piece], TOY.updated(split_depth=None)) == ((piece,), ())


def test_split_unposed_maps_each_level_at_once_with_the_answer_of_one_process(monkeypatch):
    """The rule of the test below: one map per level (the piece, its 2 halves, 4 quarters, 8 cells), any mapper."""
    import uavcert.pieces as pieces
    from uavcert.campaign import process_map
    from uavcert.cells import Piece

    monkeypatch.setattr(pieces, "_posed", lambda sc, p, o: p.upper[0] - p.lower[0] <= 0.5 and (
        p.lower[0] >= 0 or p.lower[2] >= 0))
    piece = Piece((-1.0, -10.0, -0.1), (1.0, -8.0, 0.1), "L", 100)
    opts = TOY.updated(split_depth=2, cut_depth=1, max_pieces=6)
    calls = []

    def counting(fn, jobs):
        calls.append(len(jobs))
        return [fn(j) for j in jobs]

    here = pieces.split_unposed(None, [piece], opts)
    assert pieces.split_unposed(None, [piece], opts, counting) == here
    assert calls == [1, 2, 4, 8]
    assert pieces.split_unposed(None, [piece], opts, process_map(2)) == here  # the workers fork the patched rule


def test_split_unposed_cuts_the_quarters_left_out_into_cells_by_hand(monkeypatch):
    """Posed iff at most 0.5 m wide and either x >= 0 or psi >= 0 (a stand-in rule).

    After two halvings, [-1, -0.5] and [-0.5, 0] cannot be posed; cut once (cut_depth = 1)
    into 2 x 2 cells of 0.25 m by 0.1 rad, the four cells with psi in [0, 0.1] can be: 2 + 4
    pieces, and the four cells with psi in [-0.1, 0] are left out.
    """
    import uavcert.pieces as pieces
    from uavcert.cells import Piece

    monkeypatch.setattr(pieces, "_posed", lambda sc, p, o: p.upper[0] - p.lower[0] <= 0.5 and (
        p.lower[0] >= 0 or p.lower[2] >= 0))
    piece = Piece((-1.0, -10.0, -0.1), (1.0, -8.0, 0.1), "L", 100)
    kept, dropped = pieces.split_unposed(None, [piece], TOY.updated(split_depth=2, cut_depth=1, max_pieces=6))
    assert sorted((p.lower[0], p.upper[0], p.lower[2], p.upper[2]) for p in kept) == [
        (-1.0, -0.75, 0.0, 0.1), (-0.75, -0.5, 0.0, 0.1), (-0.5, -0.25, 0.0, 0.1), (-0.25, 0.0, 0.0, 0.1),
        (0.0, 0.5, -0.1, 0.1), (0.5, 1.0, -0.1, 0.1)]
    assert sorted((d[0][0], d[1][0], d[0][2], d[1][2]) for d in dropped) == [
        (-1.0, -0.75, -0.1, 0.0), (-0.75, -0.5, -0.1, 0.0), (-0.5, -0.25, -0.1, 0.0), (-0.25, 0.0, -0.1, 0.0)]
    vol = sum(p.volume for p in kept) + sum(float(np.prod(np.subtract(hi, lo))) for lo, hi in dropped)
    assert vol == pytest.approx(piece.volume)
    kept4, dropped4 = pieces.split_unposed(None, [piece], TOY.updated(split_depth=2, cut_depth=1, max_pieces=4))
    assert len(kept4) == 4 and len(dropped4) == 6  # the two smallest cells join the left-out boxes
    assert {(p.lower[0], p.upper[0]) for p in kept4} >= {(0.0, 0.5), (0.5, 1.0)}


def test_psi_grid_is_classified_only_where_the_strips_keep_too_little(monkeypatch):
    """A stand-in classifier by hand. forest3's X0 is x [-1, 1] m, psi [-0.1, 0.1] rad, y [-10, -8] m: 0.8.

    Strips that keep 0.76 of it (95 %) are the answer and the grid is never classified;
    strips that keep 0.704 (88 %) or 0.4 make the grid classified: its 0.64 wins over 0.4
    (0.4 < 0.9 * 0.64), and loses to 0.704 (>= 0.9 * 0.76); a grid of 0.42 loses to strips of
    0.4 (0.4 >= 0.9 * 0.42). The winner's pieces come with its own left-out boxes.
    """
    import uavcert.pieces as pieces
    from uavcert.cells import Piece

    sc = load_scenario("forest3")
    assert sc.initial_set.volume == pytest.approx(0.8)
    calls = []

    def stand_in(strip_keep, grid_keep):
        def fake(scenario, opts, box, run=None):
            assert box == (tuple(scenario.initial_set.lower), tuple(scenario.initial_set.upper))  # X0 by default
            calls.append(opts.psi_strips)
            keep = strip_keep if opts.psi_strips == 1 else grid_keep
            box = ((float(opts.psi_strips), 0.0, 0.0), (1.0, 1.0, 1.0))  # names the partition
            return (Piece((-1.0, -10.0, -0.1), (-1.0 + keep / 0.4, -8.0, 0.1), "L"),), (box,)
        return fake

    def answer(strip_keep, grid_keep, opts=TOY):
        calls.clear()
        monkeypatch.setattr(pieces, "_grid_pieces", stand_in(strip_keep, grid_keep))
        got, dropped = pieces.passing_pieces(sc, opts)
        return round(got[0].volume, 9), dropped[0][0][0], list(calls)

    assert answer(0.76, 0.8) == (0.76, 1.0, [1])
    assert answer(0.704, 0.76) == (0.704, 1.0, [1, 4])
    assert answer(0.4, 0.64) == (0.64, 4.0, [1, 4])
    assert answer(0.4, 0.42) == (0.4, 1.0, [1, 4])
    assert answer(0.4, 0.64, TOY.updated(psi_strips=1)) == (0.4, 1.0, [1])


@pytest.mark.slow
def test_split_unposed_drops_the_quarter_whose_flight_turns_sideways():
    """random-k4-s5: X0's piece cannot be posed (its tubes' headings leave [-1.5, 1.5] rad); two of its
    quarters can. Independent evidence: true-loop runs from the dropped quarter turn to about 1.4 rad,
    those from the kept pieces stay below 1 rad. With cuts, the cells of the dropped quarter that are kept
    hold runs that stay inside the guard, and kept and dropped boxes together are the piece."""
    from uavcert.forests import random_forest
    from uavcert.region import passing_pieces, split_unposed
    from uavcert.tubes import _propagate

    sc = random_forest(4, seed=5)
    # x strips only: one piece (the default grid cuts it in psi first); halvings only, no cuts
    opts = CellOptions.paper(psi_strips=1, cut_depth=None)
    pieces, _ = passing_pieces(sc, opts)
    kept, dropped = split_unposed(sc, pieces, opts)
    assert len(pieces) == 1 and kept and dropped and pieces[0] not in kept
    width = pieces[0].upper[0] - pieces[0].lower[0]
    covered = sum(p.upper[0] - p.lower[0] for p in kept) + sum(d[1][0] - d[0][0] for d in dropped)
    assert covered == pytest.approx(width)
    rng = np.random.default_rng(1)

    def turn(lo, hi):
        seen, _ = _propagate(sc, rng.uniform(lo, hi, size=(200, 3)), sc.domain.y[1])
        return float(np.abs(seen[:, 2]).max())

    assert all(turn(p.lower, p.upper) < 1.0 for p in kept)
    assert max(turn(lo, hi) for lo, hi in dropped) > 1.3
    cut, rest = split_unposed(sc, pieces, opts.updated(cut_depth=1))
    assert set(kept) < set(cut)  # the halves as before, and cells of the dropped quarter
    volume = sum(p.volume for p in cut) + sum(float(np.prod(np.subtract(hi, lo))) for lo, hi in rest)
    assert volume == pytest.approx(pieces[0].volume)
    assert all(turn(p.lower, p.upper) < 1.5 for p in cut)


# ----------------------------------------------------------------------------- growth beyond X0


def test_seed_boxes_by_hand():
    """forest3: X0 is x in [-1, 1] m, the domain x in [-12, 12] m; round r seeds the r-th width of 2 m beside X0."""
    from uavcert.region import seed_boxes

    sc = load_scenario("forest3")
    y, psi = tuple(sc.initial_set.y), tuple(sc.initial_set.psi)

    def xs(r):
        return [(lo[0], hi[0]) for lo, hi in seed_boxes(sc, r)]

    assert xs(1) == [(-3.0, -1.0), (1.0, 3.0)]
    assert xs(6) == [(-12.0, -11.0), (11.0, 12.0)]  # clipped to the domain, 1 m >= a quarter of 2 m
    assert xs(7) == []
    (lo, hi), _ = seed_boxes(sc, 2)
    assert (lo[1], hi[1], lo[2], hi[2]) == (y[0], y[1], psi[0], psi[1])


@pytest.fixture(scope="module")
def grown(free):
    """The free toy grown by two rounds of seeds beside X0."""
    from uavcert.region import verify_region

    sc, _ = free
    return sc, verify_region(sc, TOY.updated(domain_rounds=2))


def test_growth_certifies_the_seeds_and_leaves_the_x0_answer_alone(free, grown):
    """No obstacle: every seed beside X0 must be certified whole, and X0's answer must not count the seeds."""
    sc, r = free
    _, g = grown
    ini = sc.initial_set
    seeds = [c for c in g.chains if c.piece.overlap(ini.lower, ini.upper) == 0]
    assert len(g.chains) == len(r.chains) + len(seeds) and seeds
    assert all(c.certified for c in seeds)
    assert (g.status, g.covered_volume, g.coverage) == ("verified", 1.0, 1.0)
    rng = np.random.default_rng(3)
    for lo, hi in [((-5.0, -10.0, -0.1), (-3.0, -8.0, 0.1)), ((1.0, -10.0, -0.1), (3.0, -8.0, 0.1))]:
        assert g.certified_mask(rng.uniform(lo, hi, size=(500, 3))).all()  # round 2 left, round 1 right
    assert g.domain_fraction > r.domain_fraction
    assert g.true_loop_collisions == 0
    assert "seeded beside X0" in str(g)
    for a, b in zip(g.chains[:len(r.chains)], r.chains, strict=True):  # X0's chains come first, as without growth
        assert a.piece == b.piece
        assert all(np.array_equal(x.coefficients, y.coefficients) for x, y in zip(a.barriers, b.barriers, strict=True))


def test_region_figure_names_the_seeded_chains(grown, tmp_path, monkeypatch):
    """The title counts the seeded chains (no overlap with X0) and the legend names their dotted tubes."""
    import uavcert.region_report as rr

    sc, g = grown
    ini = sc.initial_set
    seeded = [c for c in g.chains if c.piece.overlap(ini.lower, ini.upper) == 0]
    seen = {}

    def keep(fig, plt, path):
        ax = fig.axes[0]
        seen["title"] = ax.get_title()
        seen["legend"] = [t.get_text() for t in ax.get_legend().get_texts()]
        seen["dotted"] = sum(line.get_linestyle() == ":" for line in ax.get_lines())
        plt.close(fig)
        return path

    monkeypatch.setattr(rr, "_save", keep)
    rr.plot_region(g, tmp_path / "region.png", grid=15, runs=3)
    proved = sum(c.certified for c in g.chains)
    seeds = f"{sum(c.certified for c in seeded)} of {len(seeded)} seeded beyond X0"
    assert f"{proved} of {len(g.chains)} chains proved ({seeds})" in seen["title"]
    assert "tubes of chains seeded beyond X0" in seen["legend"]
    assert seen["dotted"] == sum(len(c.slabs) for c in seeded) > 0


def test_next_steps_follow_why_the_chains_failed(free):
    """A verified answer suggests nothing; each failure kind of an X0 chain gets its own hint."""
    from dataclasses import replace

    from uavcert.cells import ChainResult

    sc, r = free
    assert r.status == "verified" and r.next_steps() == [] and "next:" not in str(r)
    piece = r.chains[0].piece
    slabs = r.chains[0].slabs  # paper slabs: no band

    def steps(status, method="paper", chains=None, tubes=("joined", "faces", "fitted"), **kw):
        fail = replace(r, status="failed", options=r.options.updated(method=method, tubes=tubes), **kw,
                       chains=(ChainResult(piece, slabs, status),) if chains is None else chains)
        return " | ".join(fail.next_steps())

    assert "--slab-length 1" in steps("infeasible") and "trusted psi' bands" not in steps("infeasible")
    fitted_only = steps("infeasible", tubes=("fitted",))
    assert "--tubes joined faces fitted" in fitted_only and "--slab-length" not in fitted_only
    assert "--tubes joined faces fitted" in steps("infeasible", tubes=("fitted", "faces"))
    assert "other tube shapes" not in steps("infeasible", tubes=("fitted", "joined", "faces"))  # all tried
    assert "trusted psi' bands (up to 0.00 rad/s here)" in steps("infeasible", "trusted")
    assert "--seed" in steps("numerical") and "--slab-length" not in steps("numerical")
    assert "guarded headings" in steps("not posed: slab 3: the tube's headings leave [-1.5, 1.5] rad")
    assert "both sides" in steps("infeasible", chains=())
    assert "max_pieces" in steps("numerical", dropped=(((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)),))
    assert "local models miss" in steps("numerical", true_loop_collisions=3)
    beyond = [tuple(v + 20.0 for v in b) for b in (piece.lower, piece.upper)]  # no overlap with X0: not counted
    seed = replace(piece, lower=beyond[0], upper=beyond[1])
    assert steps("infeasible", chains=(ChainResult(seed, slabs, "infeasible"),)).startswith("every box of X0")


def test_sample_cells_finds_n_states_in_thin_cells(free, monkeypatch):
    """Cells that keep a few per cent of their tubes' draws (fewer than 1 in 4) still give n states, all certified."""
    from uavcert.cells import ChainResult
    from uavcert.region import sample_cells

    sc, r = free
    whole = ChainResult.mask

    def thin(self, scenario, states):
        s = np.asarray(states, dtype=float).reshape(-1, 3)
        return whole(self, scenario, s) & (np.abs(s[:, 2]) < 0.05)  # a thin slice in psi

    monkeypatch.setattr(ChainResult, "mask", thin)
    got = sample_cells(sc, r.chains, 2000, np.random.default_rng(0))
    assert got.shape == (2000, 3)
    assert np.all(np.abs(got[:, 2]) < 0.05) and r.certified_mask(got).all()
    assert len(np.unique(got, axis=0)) == 2000


def test_region_status_by_hand():
    from uavcert.cells import region_status

    assert region_status(1.0, 1.0, "paper", 0) == "verified"
    assert region_status(0.4, 0.45, "paper", 3) == "partial"  # the paper reading notes true-loop collisions only
    assert region_status(0.4, 0.45, "trusted", 1) == "failed"
    assert region_status(0.0, 0.02, "paper", 0) == "partial"  # only a seed's tube reaches into X0
    assert region_status(0.0, 0.0, "trusted", 0) == "failed"


def test_grown_file_is_reproved_and_a_piece_outside_the_domain_is_refused(grown, tmp_path):
    from uavcert.cellcheck import check_region_certificate
    from uavcert.cellfile import write_region_certificate
    from uavcert.tubes import chain_faults

    sc, g = grown
    path = write_region_certificate(g, tmp_path / "certificate.json")
    chk = check_region_certificate(path, samples=2000)
    assert chk.ok, chk.reasons
    seed = next(c for c in g.chains if c.piece.lower[0] >= sc.initial_set.x[1])
    frames = tuple(s.frame for s in seed.slabs)
    lo, hi = seed.piece.box
    assert chain_faults(sc, frames, (lo, hi)) == []
    beyond = (lo + np.array([30.0, 0.0, 0.0]), hi + np.array([30.0, 0.0, 0.0]))
    assert "the piece is not a box inside the domain" in chain_faults(sc, frames, beyond)


@pytest.mark.slow
def test_growth_stops_after_a_round_that_adds_too_little(free):
    """``domain_stop = 1`` (the whole domain) cannot be met by any round: only round 1 is seeded."""
    from uavcert.region import verify_region

    sc, r = free
    said: list[str] = []
    g = verify_region(sc, TOY.updated(domain_rounds=3, domain_stop=1.0), progress=said.append)
    ini = sc.initial_set
    seeds = [c.piece for c in g.chains if c.piece.overlap(ini.lower, ini.upper) == 0]
    assert seeds and all(-3.0 <= p.lower[0] and p.upper[0] <= 3.0 for p in seeds)
    assert any(m.startswith("growth round 1:") for m in said)
    assert not any(m.startswith("growth round 2") for m in said)


@pytest.mark.parametrize("failures", [1, 2])
def test_a_chain_stopped_by_a_numerical_error_is_solved_again(free, monkeypatch, failures):
    """The first solves are made to end "numerical": with refinement next, then Drake's Clarabel; proved."""
    import uavcert._sos as sos
    from uavcert.chain import NUMERICAL_FALLBACK, solve_chain
    from uavcert.chainproof import prove_chain

    sc, r = free
    _, sets, probs = _rebuilt(sc, r.chains[0])
    real, called = sos.solve, []

    def fails_first(prog, name, options=None, *, refine=True):
        called.append((name, refine))
        return (None, "numerical", 0.0) if len(called) <= failures else real(prog, name, options, refine=refine)

    monkeypatch.setattr(sos, "solve", fails_first)
    sol = solve_chain(probs, sets)
    ladder = [("clarabel", False), ("clarabel", True), (NUMERICAL_FALLBACK, True)]
    assert NUMERICAL_FALLBACK == "drake-clarabel"
    assert called == ladder[:failures + 1]
    assert sol.found and sol.solver.count("; then ") == failures
    assert prove_chain(probs, sets, sol.barriers, sol.certificates).ok


def test_growth_stops_at_the_domain_edge_without_solving_anything():
    """A domain 0.25 m wider than X0 on each side: round 1's seeds are narrower than a quarter of X0's width."""
    from uavcert.region import grow_domain, seed_boxes

    sc = _toy([], x=(-1.25, 1.25))
    assert seed_boxes(sc, 1) == []
    said: list[str] = []

    def never(fn, jobs):
        raise AssertionError("no chain may be solved")

    assert grow_domain(sc, (), TOY.updated(domain_rounds=2), never, said.append) == ()
    assert said == ["growth round 1: the seeds reach past the domain's x range; the growth stops"]


def test_chain_programs_go_to_the_solver_without_iterative_refinement(free, monkeypatch):
    """solve_chain hands ITERATIVE_REFINEMENT (off) to the solver; the fast path passes it to Clarabel's settings."""
    import clarabel

    from uavcert import _sos, chain

    sc, r = free
    _, sets, probs = _rebuilt(sc, r.chains[0])
    seen = []
    real = clarabel.DefaultSolver

    def recording(p, q, a, b, cones, settings):  # type: ignore[no-untyped-def]
        seen.append(settings.iterative_refinement_enable)
        return real(p, q, a, b, cones, settings)

    monkeypatch.setattr(clarabel, "DefaultSolver", recording)
    assert chain.ITERATIVE_REFINEMENT is False
    sol = chain.solve_chain(probs, sets)
    assert sol.found and seen == [False]
    # Other programs keep Clarabel's default (on): a one-variable LP through _sos.solve.
    prog_seen = len(seen)
    from pydrake.solvers import MathematicalProgram

    prog = MathematicalProgram()
    (y,) = prog.NewContinuousVariables(1, "y")
    prog.AddLinearConstraint(y >= 1.0)
    prog.AddLinearCost(y)
    _, status, _ = _sos.solve(prog, "clarabel")
    assert status == "solved" and seen[prog_seen:] == [True]


def _almost(monkeypatch, values: str, stop: str = "AlmostSolved"):
    """Make the first solve stop ``stop`` (its values "real", all "zero" or all "nan"); record every call."""
    import uavcert._sos as sos
    from uavcert import _clarabel

    real, called = sos.solve, []

    def first_almost(prog, name, options=None, *, refine=True):
        called.append((name, refine))
        result, status, seconds = real(prog, name, options, refine=refine)
        if len(called) == 1:
            x = {"real": result.get_x_val(), "zero": np.zeros(prog.num_vars()),
                 "nan": np.full(prog.num_vars(), np.nan)}[values]
            said = "solved" if stop == "Solved" else "numerical"
            return _clarabel.ConicResult(prog, x, stop, 30, seconds), said, seconds
        return result, status, seconds

    monkeypatch.setattr(sos, "solve", first_almost)
    return called


def test_an_almost_solved_chain_is_proved_without_solving_again(free, monkeypatch):
    from uavcert.region import certify_piece

    sc, r = free
    called = _almost(monkeypatch, "real")
    ch = certify_piece((sc, r.chains[0].piece, TOY))
    assert called == [("clarabel", False)]
    assert ch.certified and "AlmostSolved" in ch.solver


@pytest.mark.parametrize("values", ["zero", "nan"])
def test_an_almost_solved_chain_the_proof_refuses_is_solved_again(free, monkeypatch, values):
    """All-zero values (B = 0 breaks the initial condition) are refused by the proof, NaN ones are not
    candidates at all; either way the next rung (refinement on) solves it."""
    from uavcert.region import certify_piece

    sc, r = free
    called = _almost(monkeypatch, values)
    ch = certify_piece((sc, r.chains[0].piece, TOY))
    assert called == [("clarabel", False), ("clarabel", True)]
    refused = "refused by the exact proof; then " in ch.solver
    assert ch.certified and "; then " in ch.solver and refused == (values == "zero")


def test_a_solution_without_refinement_that_the_proof_refuses_is_solved_again(free, monkeypatch):
    """A "Solved" answer of the first (unrefined) solve with all-zero values: refused, then solved with refinement."""
    from uavcert.region import certify_piece

    sc, r = free
    called = _almost(monkeypatch, "zero", stop="Solved")
    ch = certify_piece((sc, r.chains[0].piece, TOY))
    assert called == [("clarabel", False), ("clarabel", True)]
    assert ch.certified and "without refinement, refused by the exact proof; then " in ch.solver
