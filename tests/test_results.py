"""Result types: barrier identities, the stage clock, the status decision (failures apart from notes)."""

import time
from types import SimpleNamespace

import numpy as np
import pytest

from uavcert.options import VerifyOptions
from uavcert.results import BarrierId, Clock, Obstructions, TrueLoopCheck
from uavcert.stages import judge


def test_barrier_ids_name_obstacles_and_faces_and_keep_the_set_functions_index():
    ids = [BarrierId.of_obstacle(0), BarrierId.of_obstacle(3), BarrierId.of_face("psi_max"),
           BarrierId.of_face("psi_min")]
    assert [b.index for b in ids] == [0, 3, -1, -2]
    assert [BarrierId.from_index(b.index) for b in ids] == ids
    assert [b.label for b in ids] == ["obstacle 0", "obstacle 3", "heading guard psi_max", "heading guard psi_min"]
    assert [b.is_guard for b in ids] == [False, False, True, True]
    assert len({*ids, BarrierId.of_obstacle(0)}) == 4  # hashable, equal by value


@pytest.mark.parametrize("bad", [{}, {"obstacle": 1, "face": "psi_max"}, {"face": "x_max"}])
def test_a_barrier_guards_exactly_one_thing(bad):
    with pytest.raises(ValueError, match="one obstacle index or one face"):
        BarrierId(**bad)


def test_the_clock_adds_up_repeated_stages_in_first_use_order():
    clock = Clock()
    with clock("fit"):
        time.sleep(0.01)
    clock.add("barrier[0]", 2.0)
    with clock("fit"):
        time.sleep(0.01)
    assert list(clock.seconds) == ["fit", "barrier[0]"]
    assert clock.seconds["fit"] >= 0.02 and clock.seconds["barrier[0]"] == 2.0
    assert clock.elapsed() >= 0.02


def test_true_loop_check_writes_the_keys_of_the_certificate():
    loop = TrueLoopCheck(3, 1, np.array([[0.0, 1.0, 0.1]]), np.array([[0.5, 4.0]]), "note")
    assert loop.to_dict() == {"n": 3, "collisions": 1, "counterexamples": [[0.0, 1.0, 0.1]],
                              "hit_points": [[0.5, 4.0]], "note": "note"}
    assert list(TrueLoopCheck.none("nothing").to_dict()) == ["n", "collisions", "counterexamples", "note"]


class _Sides:
    """A stand-in for SplitSides whose sentences are given."""

    def __init__(self, crash=None, too_close=None, split=None):
        self._crash, self._close, self._split = crash, too_close, split

    def crash_reason(self):
        return self._crash

    def collar_reason(self, collar):
        return self._close if collar > 0 else None

    def reason(self):
        return self._split


def _cert(*failures):
    return SimpleNamespace(failures=tuple(failures))


def _loop(collisions):
    return TrueLoopCheck(10, collisions, np.zeros((collisions, 3)), None, "")


def test_a_clean_run_has_no_failures_and_no_notes():
    assert judge(VerifyOptions.trusted(), _cert(), _loop(0), Obstructions(), 2) == ((), ())


def test_true_loop_collisions_refute_a_trusted_certificate_but_not_a_paper_one():
    fails, _ = judge(VerifyOptions.trusted(), _cert(), _loop(2), Obstructions(), 1)
    assert fails == ("band assumption refuted: 2 of 10 true-loop runs from the certified set collided",)
    assert judge(VerifyOptions.paper(), _cert(), _loop(2), Obstructions(), 1) == ((), ())


def test_a_colliding_start_fails_the_trusted_method_and_only_explains_a_paper_failure():
    obs = Obstructions(split=_Sides(crash="start crashes"))
    assert judge(VerifyOptions.trusted(), _cert(), _loop(0), obs, 1) == (("start crashes",), ())
    assert judge(VerifyOptions.paper(), _cert(), _loop(0), obs, 1) == ((), ())  # the model's proof stands
    assert judge(VerifyOptions.paper(), _cert("obstacle 0: no"), _loop(0), obs, 1) == (
        ("obstacle 0: no",), ("start crashes",))


def test_the_straddle_is_a_note_and_the_collar_a_failure():
    obs = Obstructions(split=_Sides(too_close="too close", split="straddled"))
    fails, notes = judge(VerifyOptions.trusted(), _cert(), _loop(0), obs, 1)
    assert fails == ("too close",) and notes == ("straddled",)
    assert judge(VerifyOptions.paper(), _cert(), _loop(0), Obstructions(split=_Sides(split="straddled")), 1) == (
        (), ())  # nothing failed, so nothing to explain


def test_no_obstacles_is_a_failure():
    fails, _ = judge(VerifyOptions.paper(), _cert(), _loop(0), Obstructions(), 0)
    assert fails == ("the scenario has no obstacles: nothing to certify",)


def test_clip_cuts_at_a_word_and_says_so():
    from uavcert.results import clip

    text = "obstacle 0: no candidate to check: not searched: no barrier exists, the fitted model's own trajectories"
    assert clip(text, len(text)) == text
    for most in (20, 37, 60, 99):
        out = clip(text, most)
        assert len(out) <= most and out.endswith(" ...")
        assert text.startswith(out[:-4])
        assert text[len(out) - 4] in " ,;"  # the cut falls between words (after the punctuation it drops)


def test_a_failed_global_certificate_points_to_region_certificates(corridor_paper):
    import dataclasses

    from uavcert.results import VerifyStatus

    v, _ = corridor_paper
    assert v.verified and v.next_steps() == [] and not any(x.startswith("next:") for x in v.outcome_lines())
    failed = dataclasses.replace(v, status=VerifyStatus.FAILED)
    steps = failed.next_steps()
    assert len(steps) == 1 and "--cells" in steps[0]  # the corridor's fit is good: no word about the model
    signal = float(v.fit_report.signal_rms[2])
    poor = dataclasses.replace(failed, fit_report=dataclasses.replace(
        v.fit_report, rms=np.array([0.0, 0.0, 0.85 * signal])))
    assert len(poor.next_steps()) == 2 and f"{0.85 * signal:.2f} of a {signal:.2f}" in poor.next_steps()[0]
    lines = poor.outcome_lines()
    assert lines[-1].startswith("status: failed") and [x[6:] for x in lines if x.startswith("next: ")] == \
        poor.next_steps()
