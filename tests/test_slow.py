"""Slow checks (run with: bash scripts/check.sh -m slow)."""

import pytest

from uavcert import load_scenario
from uavcert.campaign import process_map
from uavcert.certificate import write_certificate
from uavcert.options import VerifyOptions
from uavcert.pipeline import verify
from uavcert.problem import SearchStatus
from uavcert.recheck import check_certificate


@pytest.mark.slow
def test_trusted_corridor_certificate_survives_10000_true_loop_runs(tmp_path):
    """The trust issue's figure: 0 collisions in 10,000 runs started in the certified set."""
    v = verify(load_scenario("corridor"), VerifyOptions.trusted(true_loop_samples=10_000, safe_set_samples=0),
               mapper=process_map())
    assert v.verified, v.reasons
    assert v.true_loop.n == 10_000 and v.true_loop.collisions == 0
    assert check_certificate(write_certificate(v, tmp_path / "certificate.json")).ok


@pytest.mark.slow
def test_forest3_fails_honestly_and_fast():
    """forest3 has no trusted certificate, and verify says so in seconds, without an SOS program.

    Since the obstruction tests, the trusted model's own trajectories from the initial set
    reach a grown obstacle (267 of 500), so every barrier is OBSTRUCTED before the sampled
    LP test would run; without them the LP test settles every obstacle instead.
    """
    v = verify(load_scenario("forest3"), VerifyOptions.trusted(safe_set_samples=0), mapper=process_map())
    assert not v.verified and v.certified_fraction == 0.0
    assert all(o.solution.status is SearchStatus.OBSTRUCTED for o in v.obstacles)
    assert v.seconds["total"] < 60
    off = verify(load_scenario("forest3"), VerifyOptions.trusted(safe_set_samples=0, obstruction_samples=0),
                 mapper=process_map())
    assert not off.verified and all(o.solution.solver == "lp-precheck" for o in off.obstacles)
    assert off.seconds["total"] < 60
