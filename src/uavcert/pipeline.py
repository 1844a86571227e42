"""The verification pipeline: :func:`verify`, the stages of :mod:`uavcert.stages` in order.

fit p/q -> obstruction tests -> one SOS barrier per obstacle (and heading guard), checked
in floats and exactly -> true-loop runs from the certified set -> (refit on
counterexamples, certify again) -> certified volume -> empirical safe set -> status.

The status is ``VERIFIED`` only when every obstacle has a barrier and every check after
the solve passed (:mod:`uavcert.check`, :mod:`uavcert.exact`). Its meaning: every state
with ``max_i B_i(z(s)) <= 0`` is safe until it leaves the domain, for the fitted model
(the paper's method) or for every field within the stated error bands (the trusted
method). How the certificate fares against the true ray-casting loop is measured
separately (``Verification.true_loop``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from uavcert.model import sparse_names
from uavcert.options import VerifyOptions, resolve
from uavcert.results import Clock, Verification, VerifyStatus
from uavcert.scenario import Scenario
from uavcert.stages import Mapper, certified_volume, fit, judge, obstructions, refine, safe_set

__all__ = ["verify"]


def _serial_map(fn: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
    return [fn(x) for x in items]


def verify(
    scenario: Scenario,
    options: VerifyOptions | None = None,
    *,
    progress: Callable[[str], None] | None = None,
    mapper: Mapper | None = None,
) -> Verification:
    """Verify a scenario and check the result independently.

    Parameters
    ----------
    scenario
        The scenario.
    options
        :class:`~uavcert.options.VerifyOptions` (default: the trusted preset, as ``uavcert verify``).
    progress
        Called with a short message as each stage starts.
    mapper
        How the per-barrier SOS programs are run: ``mapper(fn, jobs)`` like ``map``
        (default: one after the other in this process); ``uavcert.campaign.process_map``
        solves them in worker processes.
    """
    clock, run, say = Clock(), mapper or _serial_map, progress or (lambda msg: None)
    opts = resolve(scenario, options or VerifyOptions())
    axes = opts.fit.invariant_variables
    say("fitting the closed loop" + (f" (the field does not depend on {sparse_names(axes)[1]}: sparse bases)"
                                     if axes else ""))
    with clock("fit"):
        model, report = fit(scenario, opts)
    obs = obstructions(scenario, opts, clock)
    done = refine(scenario, opts, (model, report), obs, run, say, clock)
    cert, loop, nz = done.certification, done.true_loop, done.model.normalization
    say("certified volume")
    with clock("volume"):
        fraction, interval = certified_volume(cert.barriers, nz, scenario, opts)
    safe = None
    if opts.sampling.safe_set is not None:
        say("empirical safe set")
        with clock("safe_set"):
            safe = safe_set(scenario, opts)
    clock.add("total", clock.elapsed())
    failures, notes = judge(opts, cert, loop, obs, len(scenario.obstacles))
    return Verification(
        status=VerifyStatus.FAILED if failures else VerifyStatus.VERIFIED, failures=failures, notes=notes,
        scenario=scenario, options=opts, model=done.model, fit_report=done.report, obstacles=cert.results,
        guards=cert.guards, q_check=cert.q_check, certified_fraction=fraction, certified_interval=interval, safe=safe,
        tightness=fraction / safe.fraction if safe is not None and safe.fraction > 0 else None, true_loop=loop,
        seconds=clock.seconds, rounds=done.rounds, exact=cert.exact, exact_q=cert.exact_q, split=obs.split,
        split_search=obs.search,
    )
