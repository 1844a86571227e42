"""The stages of :func:`uavcert.pipeline.verify`, each a function returning a frozen result.

fit -> obstructions -> refine: certify (precheck, SOS search, alternation, float and exact
checks) and check on the true loop, refit on its counterexamples and certify again ->
certified volume -> safe set -> judge.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uavcert.barrier import alternate_barrier, search_barrier
from uavcert.check import check_barrier, check_positive
from uavcert.exact import exact_check_barrier, exact_check_positive
from uavcert.fit import fit_closed_loop
from uavcert.model import FitReport, RationalModel
from uavcert.obstruction import initial_samples, model_collisions, split_search, split_sides
from uavcert.options import VerifyOptions, true_loop_options
from uavcert.polynomial import Normalization, Polynomial
from uavcert.precheck import sampled_feasibility
from uavcert.problem import BarrierProblem, BarrierSolution, SearchStatus
from uavcert.programs import barrier_sets, model_problems, sample_barrier_sets
from uavcert.results import (
    BarrierId,
    Certification,
    Clock,
    ObstacleResult,
    Obstructions,
    PositivityCheck,
    Refinement,
    RoundRecord,
    TrueLoopCheck,
    certified_mask,
    proved_barrier,
)
from uavcert.samples import translated_variants
from uavcert.scenario import Scenario
from uavcert.simulate import Outcome, SafeSetEstimate, estimate_safe_fraction, simulate, wilson_interval

__all__ = ["Mapper", "certified_volume", "certify", "fit", "judge", "obstructions", "refine", "refit_states",
           "safe_set", "true_loop_check"]

FloatArray = NDArray[np.float64]

Mapper = Callable[[Callable[[Any], Any], Sequence[Any]], Sequence[Any]]
"""A function like the builtin ``map`` (``mapper(fn, items) -> results in order``); the
campaign module supplies one backed by worker processes."""

Say = Callable[[str], None]


def fit(scenario: Scenario, opts: VerifyOptions, extra: FloatArray | None = None) -> tuple[RationalModel, FitReport]:
    """The rational model of the true closed loop (:func:`uavcert.fit.fit_closed_loop`).

    ``extra``: counterexample states added to the fit with weight ``opts.refine.weight``.
    The fit leaves out the collar around the obstacles, where the certificate does not use it.
    """
    if extra is None or opts.refine is None:
        return fit_closed_loop(scenario, opts.fit, collar=opts.collar)
    return fit_closed_loop(scenario, opts.fit, extra_states=extra, extra_weight=opts.refine.weight,
                           collar=opts.collar)


def obstructions(scenario: Scenario, opts: VerifyOptions, clock: Clock) -> Obstructions:
    """The true loop from sampled initial states: how it passes each obstacle, and the bisection across splits."""
    n = opts.sampling.obstruction
    if n is None:
        return Obstructions()
    starts = initial_samples(scenario, n, opts.sampling.seed)
    if not scenario.obstacles:
        return Obstructions(starts)
    sim = true_loop_options(opts)
    with clock("split_sides"):
        sides = split_sides(scenario, starts, sim)
    with clock("split_search"):
        search = split_search(scenario, sides, starts, sim)
    return Obstructions(starts, sides, search)


def _skipped(problem: BarrierProblem, status: SearchStatus, solver: str, why: str) -> BarrierSolution:
    return BarrierSolution(status, problem, None, (), solver, why, 0.0)


def _settle(
    scenario: Scenario, model: RationalModel, opts: VerifyOptions, problems: Sequence[tuple[BarrierId, BarrierProblem]],
    points: Sequence[dict[str, FloatArray]], starts: FloatArray | None, clock: Clock, say: Say,
) -> tuple[list[BarrierSolution | None], list[str]]:
    """Barriers settled before any SOS program: by the model's obstruction test, then the LP precheck."""
    solutions: list[BarrierSolution | None] = [None] * len(problems)
    if starts is not None:
        with clock("obstruction"):
            hits = model_collisions(scenario, model, starts, collar=opts.collar, dt=opts.simulate.dt,
                                    horizon=opts.simulate.horizon, exit_through_heading=opts.guards is None)
        why = hits.reason()
        if why is not None:
            say(why)
            return [_skipped(p, SearchStatus.OBSTRUCTED, "obstruction", "skipped (see the reasons)")
                    for _, p in problems], [why]
    if opts.precheck is None or not problems:
        return solutions, []
    def obstacle_lost() -> bool:
        return any(s is not None for (bid, _), s in zip(problems, solutions, strict=True) if not bid.is_guard)

    with clock("precheck"):
        for i, (bid, problem) in enumerate(problems):
            if bid.is_guard and obstacle_lost():
                break  # the guards are skipped below
            test = sampled_feasibility(problem, {k: v[: opts.precheck.samples] for k, v in points[i].items()},
                                       time_limit=opts.precheck.seconds)
            if not test.feasible_on_samples:
                solutions[i] = _skipped(problem, SearchStatus.INFEASIBLE, "lp-precheck",
                                        f"no degree-{problem.degree} barrier{_form(problem)} exists even on "
                                        f"{sum(test.n.values())} sampled states (LP margin {test.margin:.2g})")
    if obstacle_lost():
        # An obstacle is already lost: the heading guards cannot make the certificate whole.
        for i, (bid, problem) in enumerate(problems):
            if bid.is_guard and solutions[i] is None:
                solutions[i] = _skipped(problem, SearchStatus.ERROR, "skipped", "skipped: an obstacle has no barrier")
    return solutions, []


def _form(problem: BarrierProblem) -> str:
    """`` of the sparse form (...)`` for a problem with invariant variables, else empty."""
    inv = problem.invariant_variables
    if not inv:
        return ""
    names = problem.variables
    kept = ", ".join(n for j, n in enumerate(names) if j not in inv)
    return f" of the sparse form (a polynomial in {kept} plus {' + '.join(f'c {names[j]}' for j in inv)})"


def _search(job: tuple[BarrierProblem, str | None]) -> BarrierSolution:
    return search_barrier(job[0], solver=job[1])


def certify(
    scenario: Scenario, model: RationalModel, opts: VerifyOptions, run: Mapper, rng: np.random.Generator,
    say: Say, clock: Clock, starts: FloatArray | None = None,
) -> Certification:
    """Search and check every barrier of one model.

    ``starts``: initial states for the model's obstruction test (None: no test). Each
    barrier found is checked in floats (:mod:`uavcert.check`) and, if that passes, exactly
    (:mod:`uavcert.exact`); only barriers that pass both count.
    """
    nz = model.normalization
    cube = rng.uniform(-1, 1, size=(max(opts.sampling.check, 1), 3))
    q_check = PositivityCheck.of(check_positive("q", model.q, model.q_gram, model.q_basis, cube))
    failures = [] if q_check.ok else [f"q > 0 not proved (lower bound {q_check.lower_bound:.3g})"]
    problems = model_problems(scenario, model, opts)
    # Sample points of every problem's sets: for the LP precheck and for the sample checks.
    points = [sample_barrier_sets(scenario, nz, bid, opts.sampling.check, rng, p) for bid, p in problems]
    solutions, why = _settle(scenario, model, opts, problems, points, starts, clock, say)
    failures += why
    todo = [i for i, s in enumerate(solutions) if s is None]
    n_obs = len(scenario.obstacles)
    say(f"barriers: {n_obs} obstacles" + (" + 2 heading guards" if opts.guards is not None else "")
        + (f" ({len(problems) - len(todo)} settled before the SOS programs)" if len(todo) < len(problems) else ""))
    with clock("barriers_wall"):
        for i, sol in zip(todo, run(_search, [(problems[i][1], opts.solver) for i in todo]), strict=True):
            solutions[i] = sol
    found = [s for s in solutions if s is not None]
    history: tuple[float, ...] = ()
    if opts.alternation is not None and len(found) == len(solutions) and all(s.barrier is not None for s in found):
        with clock("alternation_wall"):
            grown, history = _grow([p for _, p in problems], found, opts, run, say)
        solutions = list(grown)
    done = [s for s in solutions if s is not None]
    for (bid, _), solution in zip(problems, done, strict=True):
        clock.add(f"barrier[{bid.index}]" if not bid.is_guard else f"guard[{bid.face}]", solution.seconds)
    results: list[ObstacleResult] = []
    for (bid, problem), solution, pts in zip(problems, done, points, strict=True):
        start = clock.elapsed()
        with clock("checks"):
            chk = check_barrier(solution, pts)
        results.append(ObstacleResult(bid, problem, solution, chk, clock.elapsed() - start))
        if not chk.ok:
            failures.append(f"{bid.label}: " + "; ".join(chk.reasons))
    with clock("exact"):
        exact_q = exact_check_positive(model.q, model.q_gram, model.q_basis)
        if not exact_q.ok:
            failures.append(f"q > 0 not proved exactly: {exact_q.reason}")
        exact = {r.id: exact_check_barrier(r.solution, barrier_sets(scenario, nz, r.id, opts))
                 for r in results if r.check.ok}
    failures += [f"{bid.label}: exact proof failed: " + "; ".join(ex.reasons) for bid, ex in exact.items()
                 if not ex.ok]
    barriers = tuple(proved_barrier(r, exact) for r in results)
    return Certification(
        results=tuple(r for r in results if not r.id.is_guard), guards=tuple(r for r in results if r.id.is_guard),
        q_check=q_check, exact_q=exact_q, exact=exact, failures=tuple(failures), barriers=barriers,
        alternation=history,
    )


def _alternate(job: tuple[BarrierProblem, BarrierSolution, FloatArray, int, str | None]) -> BarrierSolution:
    """One round of the B / multiplier alternation for one barrier, from its current solution."""
    problem, start, points, mult_degree, solver = job
    alt = alternate_barrier(problem, points, rounds=1, multiplier_degree=mult_degree, solver=solver, start=start)
    return alt.solution


def _grow(
    problems: Sequence[BarrierProblem], solutions: list[BarrierSolution], opts: VerifyOptions, run: Mapper, say: Say,
) -> tuple[list[BarrierSolution], tuple[float, ...]]:
    """Grow the certified set by rounds of the bilinear alternation (``opts.alternation``).

    In each round every barrier does one multiplier step and one B-step (in parallel
    through ``run``), its surrogate and volume taken over the samples of the domain box
    where all the other barriers are <= 0: so each barrier grows where the certified set
    (the intersection) can grow. Stops when the certified volume grows by less than 1 %;
    returns the best round's solutions and the certified volume after each round.
    """
    assert opts.alternation is not None
    cube = np.random.default_rng([opts.sampling.seed, 4]).uniform(-1.0, 1.0, size=(20_000, 3))

    def values(sols: Sequence[BarrierSolution]) -> FloatArray:
        return np.stack([s.barrier.evaluate(cube) for s in sols if s.barrier is not None])

    current = list(solutions)
    vals = values(current)
    history = [float(np.mean(np.all(vals <= 0, axis=0)))]
    for r in range(opts.alternation.rounds):
        jobs = []
        for i in range(len(current)):
            others = np.all(np.delete(vals, i, axis=0) <= 0, axis=0) if len(current) > 1 else np.ones(len(cube), bool)
            pts = cube[others] if others.sum() >= 200 else cube
            jobs.append((problems[i], current[i], pts, opts.alternation.multiplier_degree, opts.solver))
        new = [s if s.barrier is not None else old for s, old in zip(run(_alternate, jobs), current, strict=True)]
        new_vals = values(new)
        vol = float(np.mean(np.all(new_vals <= 0, axis=0)))
        say(f"alternation round {r + 1}: certified volume {history[-1]:.3f} -> {vol:.3f} (sampled)")
        history.append(vol)
        if vol <= history[-2]:
            break
        gain = vol / max(history[-2], 1e-12) - 1.0
        current, vals = new, new_vals
        if gain < 0.01:
            break
    return current, tuple(history)


def _starts_in(
    barriers: Sequence[Polynomial | None], nz: Normalization, scenario: Scenario, n: int, rng: np.random.Generator
) -> FloatArray:
    """Up to ``n`` states uniform in the certified set ``{max_i B_i <= 0}`` (rejection from the domain box)."""
    starts = np.zeros((0, 3))
    for _ in range(200):
        cand = scenario.domain.sample(rng, 20 * n)
        starts = np.concatenate([starts, cand[certified_mask(barriers, nz, cand)]])
        if len(starts) >= n:
            break
    return starts[:n]


def true_loop_check(
    barriers: Sequence[Polynomial | None], nz: Normalization, scenario: Scenario, opts: VerifyOptions, n: int,
) -> TrueLoopCheck:
    """Simulate the true ray-casting loop from ``n`` states sampled in the certified set."""
    if n == 0 or not barriers or any(b is None for b in barriers):
        return TrueLoopCheck.none("no certified set to sample")
    rng = np.random.default_rng([opts.sampling.seed, 3])
    starts = _starts_in(barriers, nz, scenario, n, rng)
    if len(starts) == 0:
        return TrueLoopCheck.none("certified set too small to sample")
    sim = true_loop_options(opts)
    uncertain = any(o.position_uncertainty for o in scenario.obstacles)
    if uncertain:
        # Every translation must be safe: spread the runs over random translated environments.
        envs = translated_variants(scenario, 5, rng)
        chunks = np.array_split(starts, len(envs))
        results = [simulate(env, part, sim) for env, part in zip(envs, chunks, strict=True) if len(part)]
        bad = np.concatenate([r.outcome == Outcome.COLLIDED for r in results])
        hits = np.concatenate([r.hit_point for r in results])
    else:
        res = simulate(scenario, starts, sim)
        bad, hits = res.outcome == Outcome.COLLIDED, res.hit_point
    note = ("true ray-casting closed loop simulated from states sampled uniformly in {max_i B_i <= 0}"
            + ("; a run ends only on leaving the x-y box" if not sim.exit_through_heading else "")
            + ("; obstacles translated at random within their position uncertainty (5 environments)" if uncertain
               else ""))
    return TrueLoopCheck(int(len(starts)), int(bad.sum()), starts[bad], hits[bad], note)


def refine(
    scenario: Scenario, opts: VerifyOptions, fitted: tuple[RationalModel, FitReport], obs: Obstructions, run: Mapper,
    say: Say, clock: Clock,
) -> Refinement:
    """Certify the fitted model; while true-loop runs from its certified set collide, refit with them and again.

    At most ``opts.refine.rounds`` refits (none when ``opts.refine`` is None), stopping
    early when no run collides or after ``opts.refine.seconds`` [s] since the clock started.
    The rounds' true-loop checks use ``refine.samples`` runs; the final one is redone at
    ``sampling.true_loop`` runs (never fewer than the last round's when that one collided).
    """
    model, report = fitted
    rng = np.random.default_rng([opts.sampling.seed, 1])
    rounds: list[RoundRecord] = []
    extra = np.zeros((0, 3))
    while True:
        cert = certify(scenario, model, opts, run, rng, say, clock, obs.starts)
        with clock("true_loop"):
            loop = true_loop_check(cert.barriers, model.normalization, scenario, opts,
                                   opts.refine.samples if opts.refine else opts.sampling.true_loop)
        rounds.append(RoundRecord(len(rounds), tuple(r.check.ok for r in cert.results + cert.guards),
                                  loop.collisions, loop.n, float(report.rms[2]), len(extra), cert.alternation))
        say(rounds[-1].summary())
        if (opts.refine is None or loop.collisions == 0 or len(rounds) > opts.refine.rounds
                or clock.elapsed() > opts.refine.seconds):
            break
        extra = np.concatenate([extra, refit_states(scenario, loop, opts)])
        say(f"refitting with {len(extra)} counterexample and upstream states (weight {opts.refine.weight:g})")
        with clock("fit"):
            model, report = fit(scenario, opts, extra)
    if opts.refine and opts.sampling.true_loop != loop.n and cert.complete:
        # The starts come from one seeded stream, so n runs are the first n of any larger
        # check: a collision the last round saw must not vanish in a smaller final check.
        n = max(opts.sampling.true_loop, loop.n) if loop.collisions else opts.sampling.true_loop
        with clock("true_loop"):
            loop = true_loop_check(cert.barriers, model.normalization, scenario, opts, n)
    return Refinement(model, report, cert, loop, tuple(rounds))


def refit_states(scenario: Scenario, loop: TrueLoopCheck, opts: VerifyOptions) -> FloatArray:
    """Counterexample starts and states along their true trajectories up to the collision."""
    assert opts.refine is not None
    starts = loop.counterexamples
    if len(starts) == 0:
        return np.zeros((0, 3))
    rec = simulate(scenario, starts[: opts.refine.max_counterexamples],
                   dataclasses.replace(true_loop_options(opts), record=True))
    assert rec.trajectories is not None
    pts = [starts]
    stride = max(1, rec.trajectories.shape[1] // 40)
    for traj in rec.trajectories:
        t = traj[np.isfinite(traj[:, 0])]
        pts.append(t[::stride])
    return np.concatenate(pts)


def certified_volume(
    barriers: Sequence[Polynomial | None], nz: Normalization, scenario: Scenario, opts: VerifyOptions
) -> tuple[float, tuple[float, float]]:
    """Fraction of the domain box in the certified set (Monte Carlo) and its 95 % interval; 0 without a certificate."""
    n = opts.sampling.volume
    if not barriers or any(b is None for b in barriers):
        return 0.0, (0.0, 0.0)  # no certificate: the certified set is empty
    if n == 0:
        return float("nan"), (0.0, 1.0)
    rng = np.random.default_rng([opts.sampling.seed, 2])
    inside = 0
    for a in range(0, n, 50_000):
        m = min(50_000, n - a)
        inside += int(np.sum(certified_mask(barriers, nz, scenario.domain.sample(rng, m))))
    return inside / n, wilson_interval(inside, n)


def safe_set(scenario: Scenario, opts: VerifyOptions) -> SafeSetEstimate | None:
    """The true loop's empirical safe fraction of the domain (None when ``sampling.safe_set`` is off)."""
    if opts.sampling.safe_set is None:
        return None
    sim = dataclasses.replace(true_loop_options(opts), track_clearance=opts.collar > 0)
    return estimate_safe_fraction(scenario, opts.sampling.safe_set, opts.sampling.seed, sim)


def judge(
    opts: VerifyOptions, cert: Certification, loop: TrueLoopCheck, obs: Obstructions, n_obstacles: int
) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The failures that decide the status, and the notes that only explain.

    A refuted band (true-loop collisions from the certified set of a robust certificate),
    a colliding start of the initial set (for a certificate of the true loop) or runs
    from the initial set closer than the collar each fail; a straddled obstacle or a
    colliding start under the paper's method (a proof about the model) only explain.
    """
    failures, notes = list(cert.failures), []
    if opts.robust and loop.collisions:
        failures.append(f"band assumption refuted: {loop.collisions} of {loop.n} true-loop runs from the "
                        "certified set collided")
    sides, search = obs.split, obs.search
    if sides is not None:
        too_close, split = sides.collar_reason(opts.collar), sides.reason()
        crash = sides.crash_reason() or (search.reason() if search is not None else None)
        if crash is not None and opts.robust:
            failures.append(crash)
        elif crash is not None and failures:
            notes.append(crash)
        if too_close is not None:
            failures.append(too_close)
        if split is not None and failures:
            notes.append(split)
    if not n_obstacles:
        failures.append("the scenario has no obstacles: nothing to certify")
    return tuple(failures), tuple(notes)
