"""The ``uavcert`` command: a thin shell over the library.

Exit codes (FORMATS.md section 4): 0 success (for ``verify``: verified), 1 ran but no
certificate or the run failed, 2 bad input or usage. Errors print as one line.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from uavcert.errors import CertificateError, ScenarioError, UavcertError
from uavcert.fit import SOLVERS, FitOptions
from uavcert.pipeline import VerifyOptions
from uavcert.scenario import builtin_names, load_scenario, random_forest, write_scenario
from uavcert.simulate import (
    Outcome,
    SimulateOptions,
    estimate_safe_fraction,
    in_any_obstacle,
    simulate,
)

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


def _default(cls: type, name: str) -> Any:
    """A dataclass field's default, so that CLI defaults follow the library's."""
    return {f.name: f.default for f in dataclasses.fields(cls)}[name]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _nonneg_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value > 0 and np.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``uavcert`` command."""
    p = _Parser(prog="uavcert", description="Safety verification of reactive UAV controllers.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sim = sub.add_parser("simulate", help="simulate the true (ray-casting) closed loop")
    sim.add_argument("scenario", help="scenario TOML file or built-in name")
    sim.add_argument("--n", type=_positive_int, default=2000, help="Monte Carlo samples of the domain (default 2000)")
    sim.add_argument("--seed", type=_nonneg_int, default=0, help="random seed (default 0)")
    sim.add_argument("--out", type=Path, default=None, help="folder for the figure simulate.png")
    sim.add_argument("--dt", type=_positive_float, default=_default(SimulateOptions, "dt"), help="RK4 step [s]")
    sim.add_argument("--trajectories", type=_nonneg_int, default=30, help="trajectories drawn in the figure")
    sim.add_argument("--no-progress", action="store_true", help="no progress bar")

    ver = sub.add_parser("verify", help="fit the closed loop, search SOS barriers, check, write a certificate")
    ver.add_argument("scenario", help="scenario TOML file or built-in name")
    ver.add_argument("--out", type=Path, default=None, help="output folder (default out/<scenario name>)")
    ver.add_argument("--degree", type=_positive_int, default=_default(VerifyOptions, "barrier_degree"),
                     help="barrier degree (even; default %(default)s)")
    ver.add_argument("--p-degree", type=_nonneg_int, default=_default(FitOptions, "p_degree"),
                     help="numerator degree of the fit (default %(default)s)")
    ver.add_argument("--q-degree", type=_nonneg_int, default=_default(FitOptions, "q_degree"),
                     help="denominator degree of the fit (even; default %(default)s)")
    ver.add_argument("--samples", type=_positive_int, default=_default(FitOptions, "samples"),
                     help="samples of the true field for the fit (default %(default)s)")
    ver.add_argument("--seed", type=_nonneg_int, default=0, help="random seed (default 0)")
    ver.add_argument("--solver", choices=SOLVERS, default=None, help="SDP solver (default clarabel)")
    ver.add_argument("--true-loop", type=_nonneg_int, default=_default(VerifyOptions, "true_loop_samples"),
                     help="true-loop simulations from the certified set (default %(default)s)")
    ver.add_argument("--safe-samples", type=_nonneg_int, default=_default(VerifyOptions, "safe_set_samples"),
                     help="Monte Carlo states for the empirical safe fraction (0: skip; default %(default)s)")
    ver.add_argument("--no-figures", action="store_true", help="write only certificate.json")
    ver.add_argument("--workers", type=_positive_int, default=None,
                     help="worker processes for the per-obstacle SOS programs (default: all cores)")

    chk = sub.add_parser("check", help="re-run the independent checks of a certificate file")
    chk.add_argument("certificate", type=Path, help="certificate.json")

    sub.add_parser("scenarios", help="list the built-in scenarios")

    sc = sub.add_parser("scenario", help="make scenarios")
    sc_sub = sc.add_subparsers(dest="scenario_command", required=True, parser_class=_Parser)
    rnd = sc_sub.add_parser("random", help="write a random forest of convex obstacles")
    rnd.add_argument("--obstacles", type=_nonneg_int, required=True, help="number of obstacles K")
    rnd.add_argument("--seed", type=_nonneg_int, required=True, help="random seed")
    rnd.add_argument("--out", type=Path, default=None, help="TOML file to write (default: print)")
    return p


def _progress_bar(total: int, desc: str, disable: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="traj", disable=disable or total < 200, file=sys.stderr, leave=False)


def _cmd_simulate(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    opts = SimulateOptions(dt=args.dt)
    with _progress_bar(args.n, "simulating", args.no_progress) as bar:
        est = estimate_safe_fraction(scenario, n=args.n, seed=args.seed, options=opts, progress=bar.update)
    c = est.result.counts
    lo, hi = est.interval
    print(f"scenario {scenario.name}: {args.n} states drawn uniformly in the domain (seed {args.seed})")
    print(f"  exited {c['exited']}, collided {c['collided']} ({est.n_in_obstacles} started inside an obstacle), "
          f"horizon {c['horizon']}")
    print(f"  safe fraction of the domain: {est.fraction:.3f}  (95% interval {lo:.3f} - {hi:.3f})")
    print(f"  safe fraction of the free space: {est.fraction_of_free:.3f}")
    if args.out is not None:
        from uavcert.report import plot_simulation

        rng = np.random.default_rng(args.seed + 1)
        k = args.trajectories
        from_x0 = scenario.initial_set.sample(rng, k // 3)
        pool = scenario.domain.sample(rng, 4 * k + 10)
        pool = pool[~in_any_obstacle(scenario, pool)][: k - k // 3]
        res = est.result
        crashes = res.starts[(res.outcome == Outcome.COLLIDED) & (res.end_time > 0)][:5]
        starts = np.concatenate([from_x0, pool, crashes])
        rec = simulate(scenario, starts, dataclasses.replace(opts, record=True))
        path = plot_simulation(scenario, rec, args.out / "simulate.png")
        crashed = int(np.sum(rec.outcome == Outcome.COLLIDED))
        print(f"  figure: {path} ({len(starts)} trajectories drawn, {crashed} collide)")
    return EXIT_OK


def _cmd_verify(args: argparse.Namespace) -> int:
    from uavcert.certificate import write_certificate

    scenario = load_scenario(args.scenario)
    try:
        opts = VerifyOptions(
            fit=FitOptions(samples=args.samples, seed=args.seed, p_degree=args.p_degree, q_degree=args.q_degree,
                           solver=args.solver),
            barrier_degree=args.degree,
            solver=args.solver,
            seed=args.seed,
            true_loop_samples=args.true_loop,
            safe_set_samples=args.safe_samples,
        )
    except ValueError as exc:
        print(f"uavcert verify: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    out = args.out if args.out is not None else Path("out") / scenario.name
    from uavcert.campaign import process_map
    from uavcert.pipeline import verify

    v = verify(
        scenario,
        opts,
        progress=lambda msg: print(f"  .. {msg}", file=sys.stderr, flush=True),
        mapper=process_map(args.workers),
    )
    path = write_certificate(v, out / "certificate.json")
    fr = v.fit_report
    print(f"scenario {scenario.name}: {len(scenario.obstacles)} obstacles; fit p{opts.fit.p_degree}/"
          f"q{opts.fit.q_degree} on {opts.fit.samples} samples, psi' RMS error {fr.rms[2]:.3f} rad/s "
          f"(signal {fr.signal_rms[2]:.3f})")
    q_rep = v.q_check[1]
    print(f"  q > 0 on the domain: {'proved' if q_rep['ok'] else 'NOT proved'} (q >= {q_rep['lower_bound']:.3g})")
    for o in v.obstacles:
        word = "certified" if o.certified else "NOT certified"
        why = "" if o.certified else f" - {'; '.join(o.check.reasons)[:200]}"
        print(f"  obstacle {o.obstacle}: {word} (degree {opts.barrier_degree}, {o.solution.solver}: "
              f"{o.solution.solver_status}, {o.solution.seconds:.1f} s){why}")
    lo, hi = v.certified_interval
    print(f"  certified fraction of the domain: {v.certified_fraction:.3f} (95% {lo:.3f} - {hi:.3f})")
    if v.safe is not None:
        tight = "n/a" if v.tightness is None else f"{v.tightness:.3f}"
        print(f"  empirical safe fraction (true loop): {v.safe.fraction:.3f}; tightness {tight}")
    tl = v.true_loop
    if tl["n"]:
        print(f"  true ray-casting loop from the certified set: {tl['collisions']} of {tl['n']} simulations "
              "collided (the certificate is a proof about the fitted model p/q, which only approximates the true loop)")
    print("  time [s]: " + ", ".join(f"{k} {t:.2f}" for k, t in v.seconds.items()))
    if not args.no_figures:
        from uavcert.report import write_report

        figs = write_report(v, out)
        print(f"  report: {figs['html']}")
    print(f"  certificate: {path}")
    why = "" if v.verified else f" ({'; '.join(v.reasons)[:300]})"
    print(f"status: {'verified' if v.verified else 'failed'}{why}")
    return EXIT_OK if v.verified else EXIT_FAILED


def _cmd_check(args: argparse.Namespace) -> int:
    from uavcert.certificate import check_certificate

    res = check_certificate(args.certificate)
    print(f"{args.certificate}: file says {res.stated_status!r}; re-checked in {res.seconds:.2f} s")
    for idx, chk in sorted(res.obstacles.items()):
        print(f"  obstacle {idx}: {'proved' if chk.ok else 'NOT proved'}")
    if res.ok:
        print("status: verified (every SOS identity and q > 0 re-proved from the file)")
        return EXIT_OK
    print(f"status: failed ({'; '.join(res.reasons)[:500]})")
    return EXIT_FAILED


def _cmd_scenarios(args: argparse.Namespace) -> int:
    for name in builtin_names():
        s = load_scenario(name)
        d = s.domain
        print(f"{name:10s} {len(s.obstacles)} obstacles, domain x {list(d.x)} y {list(d.y)} psi {list(d.psi)}")
    return EXIT_OK


def _cmd_scenario(args: argparse.Namespace) -> int:
    try:
        forest = random_forest(args.obstacles, seed=args.seed)
    except ValueError as exc:
        raise ScenarioError("scenario random", "--obstacles", str(exc)) from None
    if args.out is None:
        from uavcert.scenario import dump_scenario_toml

        sys.stdout.write(dump_scenario_toml(forest))
    else:
        print(f"wrote {write_scenario(forest, args.out)}")
    return EXIT_OK


COMMANDS = {
    "verify": _cmd_verify,
    "check": _cmd_check,
    "simulate": _cmd_simulate,
    "scenarios": _cmd_scenarios,
    "scenario": _cmd_scenario,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (also used as the console entry point)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except (ScenarioError, CertificateError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except UavcertError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_FAILED
    except Exception as exc:  # never a traceback for the user; UAVCERT_DEBUG=1 shows it
        if os.environ.get("UAVCERT_DEBUG"):
            raise
        print(f"internal error: {type(exc).__name__}: {exc} (set UAVCERT_DEBUG=1 for the traceback)", file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
