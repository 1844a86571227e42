"""Obstructions found before any SOS program (uavcert.obstruction), with hand-computed answers."""

import dataclasses
import json

import numpy as np
import pytest
from conftest import SQUARE, make

from uavcert import load_scenario, obstruction, stages
from uavcert.certificate import certificate_dict
from uavcert.obstruction import initial_samples, model_collisions, split_search, split_sides
from uavcert.options import VerifyOptions, true_loop_options
from uavcert.pipeline import verify
from uavcert.problem import SearchStatus
from uavcert.report import plot_split
from uavcert.simulate import Outcome, simulate


class StraightUp:
    """A stand-in model: x' = 0, y' = 10 m/s, psi' = 0 everywhere."""

    def field(self, states):
        s = np.asarray(states, dtype=float).reshape(-1, 3)
        return np.tile([0.0, 10.0, 0.0], (len(s), 1))


def test_model_collisions_times_of_straight_flight_into_the_square_and_its_collar():
    scene = make([SQUARE])  # square x in [-1, 1], y in [4, 6]
    starts = np.array([[0.0, -8.0, 0.0], [3.0, -8.0, 0.0], [-11.0, -8.0, 0.0]])
    bare = model_collisions(scene, StraightUp(), starts, dt=0.01)
    # (0, -8) reaches y = 4 after 12 m at 10 m/s; the others pass beside it.
    assert bare.obstacle.tolist() == [0, -1, -1]
    assert bare.time[0] == pytest.approx(1.2, abs=0.011)
    assert bare.n_collided == 1 and "obstacle 0" in bare.reason()
    # A 2.5 m collar moves the edges out to x = 3.5 and y = 1.5: both first starts now hit at 0.95 s.
    grown = model_collisions(scene, StraightUp(), starts, collar=2.5, dt=0.01)
    assert grown.obstacle.tolist() == [0, 0, -1]
    assert grown.time[:2] == pytest.approx([0.95, 0.95], abs=0.011)
    assert model_collisions(scene, StraightUp(), starts[1:], dt=0.01).reason() is None


def test_split_sides_sees_mirror_starts_pass_the_square_on_opposite_sides():
    scene = make([SQUARE])
    pair = np.array([[-0.5, -9.0, 0.0], [0.5, -9.0, 0.0]])
    sides = split_sides(scene, pair)
    # The reactive law is odd under x -> -x: the start left of the centre passes left.
    assert (sides.left.tolist(), sides.right.tolist(), sides.missed.tolist()) == ([1], [1], [0])
    assert sides.straddled() == [0] and "obstacle 0 (1 pass left, 1 right)" in sides.reason()
    one_side = split_sides(scene, np.array([[-0.5, -9.0, 0.0], [-0.7, -9.0, 0.0]]))
    assert one_side.straddled() == [] and one_side.reason() is None
    # Clearance is a distance reached along the runs: never more than at the start (13 m below the square).
    assert 0.0 < sides.clearance[0] < 13.0
    assert sides.collar_reason(13.0) is not None and sides.collar_reason(0.0) is None


def test_split_search_finds_the_head_on_crash_between_mirror_starts():
    # Between two mirror starts the segment's midpoint (0, -9, 0) flies straight at the
    # square's centre: every ray pair is mirrored, so the yaw rate is 0 and it hits y = 4.
    scene = make([SQUARE])
    pair = np.array([[-0.5, -9.0, 0.0], [0.5, -9.0, 0.0]])
    found = split_search(scene, split_sides(scene, pair), pair)
    assert found is not None and found.crash is not None and found.crash_obstacle == 0
    assert found.obstacles == (0,) and "the initial set is not safe" in found.reason()
    # The counterexample, checked independently: on the segment, and its own true run collides.
    assert found.crash[1:] == pytest.approx([-9.0, 0.0]) and -0.5 < found.crash[0] < 0.5
    alone = simulate(scene, found.crash[None, :])
    assert alone.outcome[0] == Outcome.COLLIDED and alone.obstacle[0] == 0
    assert alone.end_time[0] == pytest.approx(found.crash_time)
    # The first round's middle point is the midpoint itself: 13 m of straight flight to y = 4 at 10 m/s.
    assert found.crash[0] == 0.0 and found.crash_time == pytest.approx(1.3, abs=0.011)


class _Record:
    """The two fields of a SimulationResult that split_search reads."""

    def __init__(self, n):
        self.outcome = np.full(n, int(Outcome.EXITED), dtype=np.int8)
        self.obstacle = np.full(n, -1)
        self.end_time = np.full(n, np.nan)


def test_split_search_batches_several_obstacles_with_known_jumps(monkeypatch):
    # A stand-in true loop: obstacle k is passed left when x < jump[k], right otherwise;
    # obstacle 2 is passed on neither side for x in (0.45, 0.55), around its jump, so its
    # search must stop with that gap inside its last pair.
    jump = np.array([-0.3, 0.1, 0.5])

    def fake(scenario, z, options):
        z = np.asarray(z, dtype=float).reshape(-1, 3)
        side = np.where(z[:, :1] < jump[None, :], -1, 1).astype(np.int8)
        side[(z[:, 0] > 0.45) & (z[:, 0] < 0.55), 2] = 0
        return side, np.abs(z[:, :1] - jump[None, :]), _Record(len(z))

    monkeypatch.setattr(obstruction, "_passes", fake)
    scene = make([SQUARE, [[5.0, 4.0], [7.0, 4.0], [7.0, 6.0]], [[-7.0, 4.0], [-5.0, 4.0], [-6.0, 6.0]]])
    starts = np.array([[-0.9, -9.0, 0.0], [0.9, -9.0, 0.0]])
    sides = split_sides(scene, starts)
    assert sides.straddled() == [0, 1, 2]
    found = split_search(scene, sides, starts)
    assert found is not None and found.crash is None and found.stop == ("closed", "closed", "neither side")
    for i in (0, 1):  # each pair closes on its own jump, to the tolerance (the box's x half-width is 1 m)
        a, b = found.brackets[i]
        assert a[0] < jump[i] <= b[0] and b[0] - a[0] <= 1e-12
        assert found.clearance[i] < 1e-11
    a, b = found.brackets[2]  # obstacle 2's pair stops with the gap between its ends
    assert a[0] <= 0.45 and b[0] >= 0.55 and found.width[2] > 0.1
    assert "runs between pass neither side" in found.summary()
    with pytest.raises(ValueError, match="same starts"):
        split_search(scene, sides, starts[:1])
    with pytest.raises(ValueError, match="points"):
        split_search(scene, sides, starts, points=0)


@pytest.mark.slow
def test_verify_fails_the_trusted_method_on_a_colliding_start_of_the_initial_set():
    # A thin initial set across the head-on square's tie (x = 0, psi = 0): starts near the
    # tie fly into the square, so no certificate of the true loop exists.
    scene = make([SQUARE], initial_set={"x": [-1.0, 1.0], "y": [-9.0, -8.999], "psi": [-1e-9, 1e-9]})
    v = verify(scene, VerifyOptions.trusted(true_loop_samples=0, safe_set_samples=0, volume_samples=1000))
    assert not v.verified
    crash = [r for r in v.reasons if r.startswith("the initial set is not safe")]
    assert len(crash) == 1 and "np.float64" not in crash[0]
    assert v.obstruction == "crash"
    start = v.split.crash if v.split.crash is not None else v.split_search.crash
    # Independently: the start is in the initial set, its true run collides, and the printed
    # coordinates reproduce it exactly.
    assert bool(scene.initial_set.contains(start[None, :])[0])
    assert simulate(scene, start[None, :], true_loop_options(v.options)).outcome[0] == Outcome.COLLIDED
    printed = [float(t.split("=")[1]) for t in crash[0].split(" rad")[0].split("from ")[1].split(" m, ")]
    assert printed == start.tolist()
    # The certificate file records the same counterexample, in plain JSON numbers.
    rec = json.loads(json.dumps(certificate_dict(v)["checks"]["initial_set"]))
    hit = rec["collision"] or rec["bisection"]["collision"]
    assert hit["start"] == start.tolist() and hit["obstacle"] == 0 and hit["time"] > 0
    assert rec["runs"] == v.options.sampling.obstruction
    assert rec["left"][0] + rec["right"][0] + rec["missed"][0] == rec["runs"]


def test_split_search_needs_a_straddle():
    scene = make([SQUARE])
    one_side = np.array([[-0.5, -9.0, 0.0], [-0.7, -9.0, 0.0]])
    assert split_search(scene, split_sides(scene, one_side), one_side) is None


@pytest.mark.slow
def test_split_search_on_forest3_straddled_closes_in_on_a_jump_of_the_true_loop():
    # forest3-straddled's initial set (the old forest3 layout) passes obstacle 0 on both sides.
    # The search shrinks the pair to two starts 1e-12 apart that still pass on opposite sides,
    # none colliding: the true loop is discontinuous in its start there.
    scene = load_scenario("forest3-straddled")
    starts = initial_samples(scene, 60, 0)
    sim = true_loop_options(VerifyOptions.trusted())  # psi faces are not exits (the guards' reading)
    sides = split_sides(scene, starts, sim)
    assert 0 in sides.straddled()
    found = split_search(scene, sides, starts, sim)
    assert found is not None and found.crash is None and found.reason() is None
    k = found.obstacles.index(0)
    a, b = found.brackets[k]
    assert np.max(np.abs(a - b)) < 1e-10 and found.width[k] <= 1e-12
    # Re-simulated on their own: one passes left, the other right, and neither collides.
    again = split_sides(scene, found.brackets[k], sim)
    assert (again.left[0], again.right[0], again.missed[0]) == (1, 1, 0)
    assert not np.any(simulate(scene, found.brackets[k], sim).outcome == Outcome.COLLIDED)
    assert 0.0 < found.clearance[k] < 5.0 and "no colliding start" in found.summary()


def test_forest3_is_not_straddled_every_run_passes_each_obstacle_on_one_side():
    # The built-in forest3 is laid out so that its initial set can be certified whole (as in
    # the seed paper's Fig. 3): true-loop runs from 300 starts pass every obstacle, all on the
    # left, none colliding, and they steer around obstacle 1 (within 4 m of it) with room to spare.
    scene = load_scenario("forest3")
    sides = split_sides(scene, initial_samples(scene, 300, 0))
    assert sides.straddled() == [] and sides.crash is None and sides.reason() is None
    for k in range(len(scene.obstacles)):
        assert sides.missed[k] == 0 and min(sides.left[k], sides.right[k]) == 0
    assert list(sides.left) == [300, 300, 300]
    assert np.all(sides.clearance >= 1.0) and sides.clearance.min() < 4.0


def test_forest3_straddled_is_straddled_at_obstacle_0():
    # The old forest3 layout, kept as forest3-straddled: runs from its initial set pass
    # obstacle 0 on both sides.
    scene = load_scenario("forest3-straddled")
    sides = split_sides(scene, initial_samples(scene, 300, 0))
    assert 0 in sides.straddled() and sides.left[0] > 0 and sides.right[0] > 0
    assert sides.reason() is not None and "obstacle 0" in sides.reason()


@pytest.mark.slow
def test_verify_stops_before_the_sos_programs_when_the_model_collides_from_the_initial_set(tmp_path, monkeypatch):
    # The square sits dead ahead of the middle of the initial set: by continuity a fitted
    # (continuous) model flies some start into it.
    scene = make([SQUARE])
    opts = VerifyOptions.paper(true_loop_samples=0, safe_set_samples=0, volume_samples=1000)
    v = verify(scene, opts)
    assert not v.verified
    assert v.reasons[0].startswith("no certificate of this model exists")
    assert all(o.solution.status is SearchStatus.OBSTRUCTED for o in v.obstacles)
    assert v.split is not None and v.split.straddled() == [0]
    assert any("straddles the split in front of obstacle 0" in r for r in v.reasons)
    assert v.obstruction == "straddled"  # before "model": it rules out every continuous model
    # The search across the split ran; its last pair, re-simulated, passes on opposite sides.
    found = v.split_search
    assert found is not None and found.obstacles == (0,) and found.runs > 0
    again = split_sides(scene, found.brackets[0], true_loop_options(opts))
    assert (again.left[0], again.right[0]) == (1, 1)
    # The certificate records the straddle and the last pair (which passes on opposite sides).
    rec = certificate_dict(v)["checks"]["initial_set"]
    assert rec["straddled"] == [0] and rec["left"][0] > 0 and rec["right"][0] > 0
    assert rec["bisection"]["obstacles"][0]["last_pair"] == found.brackets[0].tolist()
    # ... and is drawn; a verification with nothing straddled draws nothing.
    import uavcert.report as report

    seen, save = {}, report._save

    def keep(fig, plt, path, dpi=120):
        legend = fig.axes[0].get_legend()
        seen["labels"] = [t.get_text() for t in legend.get_texts()]
        seen["numbers"] = sorted(t.get_text() for t in fig.axes[0].texts)
        return save(fig, plt, path, dpi)

    monkeypatch.setattr(report, "_save", keep)
    png = plot_split(v, tmp_path / "split.png")
    assert png is not None and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert seen["labels"][:2] == ["passes obstacle 0 on the left", "passes obstacle 0 on the right"]
    assert "initial set X0" in seen["labels"] and seen["numbers"] == ["0"]
    assert plot_split(dataclasses.replace(v, split_search=None), tmp_path / "none.png") is None
    assert not (tmp_path / "none.png").exists()
    # The counterexample is checked independently: its start is in the initial set.
    starts = initial_samples(scene, opts.sampling.obstruction, opts.sampling.seed)
    hits = model_collisions(scene, v.model, starts)
    s = starts[hits.obstacle >= 0][0]
    assert -1.0 <= s[0] <= 1.0 and -10.0 <= s[1] <= -8.0 and -0.1 <= s[2] <= 0.1


def test_obstruction_samples_is_validated():
    with pytest.raises(ValueError, match="obstruction_samples must be an integer >= 1 or None"):
        VerifyOptions.paper(obstruction_samples=-1)


@pytest.mark.slow
def test_the_precheck_lp_runs_under_its_time_limit(monkeypatch):
    seen = []
    real = stages.sampled_feasibility

    def spy(*args, **kwargs):
        seen.append(kwargs.get("time_limit"))
        return real(*args, **kwargs)

    monkeypatch.setattr(stages, "sampled_feasibility", spy)
    scene = make([SQUARE], initial_set={"x": [-9.0, -8.0], "y": [-9.0, -8.0], "psi": [-0.1, 0.1]})
    opts = VerifyOptions.paper(true_loop_samples=0, safe_set_samples=0, volume_samples=200, check_samples=200,
                          precheck_seconds=7.5)
    v = verify(scene, opts)
    assert seen == [7.5]
    # Far left of the square, flying straight up: nothing rules a certificate out.
    assert v.verified and v.obstruction == "none"
    # The classes in their order, on hand-made test results: a crash before a straddle
    # before the model's own hits before the collar.

    def sides(left, right, clearance, crash=None):
        return obstruction.SplitSides(left=np.array([left]), right=np.array([right]), missed=np.array([0]),
                                      clearance=np.array([clearance]), crash=crash)

    hit = tuple(dataclasses.replace(o, solution=dataclasses.replace(o.solution, status=SearchStatus.OBSTRUCTED))
                for o in v.obstacles)
    collar = dataclasses.replace(v.options, collar=1.5)
    cases = [
        (dict(split=sides(3, 2, 0.3, crash=np.array([0.0, -9.0, 0.0])), obstacles=hit), "crash"),
        (dict(split=sides(3, 2, 0.3), obstacles=hit), "straddled"),
        (dict(split=sides(5, 0, 0.3), obstacles=hit, options=collar), "model"),
        (dict(split=sides(5, 0, 0.3), options=collar), "collar"),
        (dict(split=sides(5, 0, 0.3)), "none"),  # no collar promised
        (dict(split=sides(5, 0, 2.0), options=collar), "none"),
    ]
    for change, word in cases:
        assert dataclasses.replace(v, **change).obstruction == word, word
    with pytest.raises(ValueError, match="precheck_seconds must be a positive number"):
        VerifyOptions.paper(precheck_seconds=0.0)
