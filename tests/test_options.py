"""VerifyOptions: presets, flat keys, None for off, and the one place scenario-forced settings are resolved."""

import dataclasses

import pytest

from uavcert.options import (
    FLAT_KEYS,
    AlternationOptions,
    GuardOptions,
    RefineOptions,
    SamplingOptions,
    VerifyOptions,
    resolve,
    true_loop_options,
)
from uavcert.scenario import load_scenario


def test_the_default_is_the_trusted_preset_and_has_at_most_twelve_fields():
    assert VerifyOptions() == VerifyOptions.trusted() == VerifyOptions.preset("trusted")
    assert len(dataclasses.fields(VerifyOptions)) <= 12


def test_the_presets_differ_as_documented():
    t, p = VerifyOptions.trusted(), VerifyOptions.paper()
    # trusted: exact kinematics with a q of degree 2, bands, guards, refinement, alternation, sparse bases
    assert (t.fit.kinematics, t.fit.q_degree, t.robust, t.collar) == ("exact", 2, True, 1.5)
    assert t.guards == GuardOptions(region="outside") and t.barrier.region == "outside"
    assert t.refine == RefineOptions(rounds=2) and t.alternation == AlternationOptions(rounds=2)
    assert t.sparse is not None and (t.sparse.q_degree, t.sparse.collar) == (4, 0.5)
    # paper: p5/q4 fitted, dB/dt <= 0 on the box, every optional part off but the precheck
    assert (p.fit.kinematics, p.fit.p_degree, p.fit.q_degree, p.robust, p.collar) == ("fitted", 5, 4, False, 0.0)
    assert p.barrier.region == "box"
    assert (p.guards, p.refine, p.alternation, p.sparse) == (None, None, None, None)
    assert p.precheck is not None


@pytest.mark.parametrize("key", ["refine_rounds", "alternation_rounds"])
@pytest.mark.parametrize("off", [0, None])
def test_a_count_of_zero_or_none_switches_its_part_off(key, off):
    o = VerifyOptions.trusted(**{key: off})
    assert getattr(o, FLAT_KEYS[key][0]) is None
    assert o.flat()[key] == 0


@pytest.mark.parametrize(("key", "off", "part"), [("guard_heading", False, "guards"), ("precheck", False, "precheck"),
                                                  ("invariance", "none", "sparse")])
def test_switches_spelled_as_words_turn_parts_off_and_on(key, off, part):
    assert getattr(VerifyOptions.trusted(**{key: off}), part) is None
    on = VerifyOptions.paper().flat()[key] if part == "precheck" else VerifyOptions.trusted().flat()[key]
    assert getattr(VerifyOptions.paper(**{key: on}), part) is not None


def test_sample_counts_of_zero_mean_skip():
    o = VerifyOptions.paper(safe_set_samples=0, obstruction_samples=0, check_samples=10)
    assert o.sampling == SamplingOptions(check=10, safe_set=None, obstruction=None)
    assert (o.flat()["safe_set_samples"], o.flat()["obstruction_samples"]) == (0, 0)


def test_flat_keys_round_trip_through_updated():
    for o in (VerifyOptions.trusted(barrier_degree=6, heading_slab=0.1, refine_samples=7),
              VerifyOptions.paper(guard_heading=True, guard_region="outside", collar=0.25)):
        base = VerifyOptions.paper(fit=o.fit, simulate=o.simulate)
        assert base.updated(**o.flat()) == o


def test_a_setting_of_a_part_that_is_off_is_an_error_unless_switched_off_in_the_same_call():
    with pytest.raises(ValueError, match="refine_samples sets refine, which is off"):
        VerifyOptions.paper(refine_samples=10)
    assert VerifyOptions.trusted(refine_rounds=0, refine_samples=10).refine is None
    assert VerifyOptions.paper(refine_rounds=3, refine_samples=10).refine == RefineOptions(rounds=3, samples=10)


@pytest.mark.parametrize(("changes", "match"), [
    ({"barrier_degree": 3}, "barrier_degree must be an even integer"),
    ({"collar": -1.0}, "collar must be a number >= 0"),
    ({"derivative_region": "inside"}, "derivative_region must be 'box' or 'outside'"),
    ({"precheck_seconds": 0.0}, "precheck_seconds must be a positive number"),
    ({"obstruction_samples": -1}, "obstruction_samples must be an integer >= 1 or None"),
    ({"invariance": "maybe"}, "invariance must be 'auto' or 'none'"),
    ({"no_such_key": 1}, "unknown option"),
])
def test_bad_settings_are_one_line_errors_naming_the_key(changes, match):
    with pytest.raises(ValueError, match=match):
        VerifyOptions.trusted(**changes)


def test_an_explicit_collar_or_fit_degree_also_holds_where_the_sparse_bases_apply():
    o = VerifyOptions.trusted(collar=2.0, fit_changes={"q_degree": 2})
    assert o.sparse is not None and (o.sparse.collar, o.sparse.q_degree) == (2.0, 2)
    o = VerifyOptions.trusted(collar=2.0, invariant_collar=0.75)
    assert (o.collar, o.sparse.collar) == (2.0, 0.75)


def test_resolve_applies_the_sparse_settings_only_where_the_field_is_invariant():
    o = VerifyOptions.trusted()
    corridor = resolve(load_scenario("corridor"), o)  # two infinite walls parallel to y
    assert corridor.fit.invariant_variables == (1,)
    assert (corridor.fit.q_degree, corridor.collar) == (4, 0.5)
    forest = resolve(load_scenario("forest3"), o)
    assert forest.fit.invariant_variables == () and (forest.fit.q_degree, forest.collar) == (2, 1.5)
    off = resolve(load_scenario("corridor"), VerifyOptions.trusted(invariance="none"))
    assert off.fit.invariant_variables == () and off.collar == 1.5


def test_guards_change_what_counts_as_leaving_the_domain():
    assert true_loop_options(VerifyOptions.trusted()).exit_through_heading is False
    assert true_loop_options(VerifyOptions.paper()).exit_through_heading is True


def test_a_part_given_whole_or_a_bad_solver():
    from uavcert.options import PrecheckOptions

    assert VerifyOptions.paper(precheck=PrecheckOptions(samples=10)).precheck == PrecheckOptions(samples=10)
    assert VerifyOptions.trusted(alternation=None, guards=None).alternation is None
    with pytest.raises(ValueError, match="solver must be one of"):
        VerifyOptions.trusted(solver="bogus")
