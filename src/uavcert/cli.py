"""The ``uavcert`` command: a thin shell over the library.

Exit codes (docs/format-additions.md): 0 success (for ``verify``: verified), 1 ran but no
certificate or the run failed, 2 bad input or usage. Errors print as one line. Every
argument is checked before any work starts: counts against
:data:`uavcert.cliargs.COUNT_LIMITS`, output paths (:func:`prepare_out_dir`,
:func:`prepare_out_file`) and the solver's availability.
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

from uavcert.cells import CellOptions
from uavcert.cliargs import (
    _collar,
    _count,
    _dt,
    _even_degree,
    _headings,
    _nonneg_int,
    _positive_int,
    _slab_length,
    _solver,
)
from uavcert.errors import CertificateError, ScenarioError, UavcertError, UsageError
from uavcert.forests import random_forest
from uavcert.options import PRESETS, VerifyOptions
from uavcert.results import clip
from uavcert.scenario import Scenario, builtin_names, load_scenario, output_folder_name, write_scenario
from uavcert.simulate import (
    Outcome,
    SimulateOptions,
    default_horizon,
    estimate_safe_fraction,
    in_any_obstacle,
    simulate,
)
from uavcert.solvers import SOLVERS
from uavcert.tubes import TUBE_SHAPES

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2

def _default(cls: type, name: str) -> Any:
    """A dataclass field's default, so that CLI defaults follow the library's."""
    return {f.name: f.default for f in dataclasses.fields(cls)}[name]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        """One line on stderr, naming the command and pointing to its help, and exit 2."""
        print(f"{self.prog}: error: {message} (see '{self.prog} --help')", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def _why(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def _writable(folder: Path) -> bool:
    return os.access(folder, os.W_OK | os.X_OK)


def prepare_out_dir(path: Path, option: str = "--out") -> Path:
    """Make the output folder ``path`` (and its parents) now, before any work; UsageError if it cannot be.

    Refused: an existing non-folder, a folder that cannot be created, a folder that is not
    writable.
    """
    if path.exists() and not path.is_dir():
        raise UsageError(option, str(path), "exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(option, str(path), f"cannot create the folder ({_why(exc)})") from None
    if not _writable(path):
        raise UsageError(option, str(path), "folder is not writable")
    return path


def prepare_out_file(path: Path, option: str = "--out") -> Path:
    """Check that the file ``path`` can be written (its folder is made now); UsageError if not."""
    if path.is_dir():
        raise UsageError(option, str(path), "is a folder, not a file")
    if path.exists() and not path.is_file():
        raise UsageError(option, str(path), "exists and is not a regular file")
    parent = path.parent
    if parent.exists() and not parent.is_dir():
        raise UsageError(option, str(path), f"{parent} is not a folder")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(option, str(path), f"cannot create its folder ({_why(exc)})") from None
    if not _writable(parent) or (path.exists() and not os.access(path, os.W_OK)):
        raise UsageError(option, str(path), "is not writable")
    return path


def _check_not_folder(path: Path, option: str) -> None:
    """A file the command will write must not be an existing folder."""
    if path.is_dir():
        raise UsageError(option, str(path.parent), f"{path.name} in it is a folder")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``uavcert`` command."""
    p = _Parser(prog="uavcert", description="Safety verification of reactive UAV controllers.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sim = sub.add_parser("simulate", help="simulate the true (ray-casting) closed loop")
    sim.add_argument("scenario", help="scenario TOML file or built-in name")
    sim.add_argument("--n", type=_positive_int, default=2000, help="Monte Carlo samples of the domain (default 2000)")
    sim.add_argument("--seed", type=_count("seed", 0), default=0, help="random seed (default 0)")
    sim.add_argument("--out", type=Path, default=None, help="folder for the figure simulate.png")
    sim.add_argument("--dt", type=_dt, default=_default(SimulateOptions, "dt"), help="RK4 step [s]")
    sim.add_argument("--trajectories", type=_count("trajectories", 0), default=30,
                     help="trajectories drawn in the figure")
    sim.add_argument("--no-progress", action="store_true", help="no progress bar")

    ver = sub.add_parser("verify", help="fit the closed loop, search SOS barriers, check, write a certificate")
    ver.add_argument("scenario", help="scenario TOML file or built-in name")
    ver.add_argument("--out", type=Path, default=None, help="output folder (default out/<scenario name>)")
    ver.add_argument("--method", choices=PRESETS, default="trusted",
                     help="trusted (default): exact kinematics, error bands, heading guards, refinement; "
                          "paper: the seed paper's method")
    _add_verify_settings(ver)
    ver.add_argument("--no-figures", action="store_true", help="write only certificate.json")
    ver.add_argument("--psi-slices", type=_headings, default=(0.0,), metavar="PSI[,PSI...]",
                     help="headings [rad] of the level-set figures, comma-separated (default 0; write "
                          "--psi-slices=-0.4,0.4 when the list starts with a minus sign)")
    ver.add_argument("--workers", type=_count("workers"), default=None,
                     help="worker processes for the per-obstacle SOS programs (default: all cores)")
    ver.add_argument("--cells", action="store_true",
                     help="region certificate made of slab chains, one per passing class of X0 (format "
                          "uavcert.certificate/2; --method picks paper: about per-slab models, or trusted: "
                          "within per-slab psi' bands). Its defaults: --degree 6, --true-loop 10000, --collar "
                          "0 (paper) or 1.5 (trusted)")
    ver.add_argument("--slab-length", type=_slab_length, default=None,
                     help=f"with --cells: slab length along y [m] (default {CellOptions().slab_length:g})")
    ver.add_argument("--tubes", nargs="+", choices=TUBE_SHAPES, default=None, metavar="SHAPE",
                     help=f"with --cells: tube shapes ({', '.join(TUBE_SHAPES)}), tried in this order per piece "
                          f"until its chain is proved; fitted: each slab's runs plus the margins, faces: those "
                          f"widened so that each tube holds the face of the one below, joined: centre lines "
                          f"continuous across the faces and widths that never shrink (default "
                          f"{' '.join(CellOptions().tubes)})")
    ver.add_argument("--grow-domain", type=_count("grow_rounds"), default=None, metavar="ROUNDS",
                     help="with --cells: grow the certified set beyond X0, up to ROUNDS rounds of chains seeded "
                          "from boxes of X0's size beside it (each round 2 seeds, 1-3 min per chain); stops when "
                          "a round adds less than 0.1 %% of the domain")

    ver.add_argument("--cut-failed", type=_count("cut_depth", lowest=0), default=None, metavar="DEPTH",
                     help=f"with --cells: cut each piece of X0 whose chain is not proved into 2 x 2 cells in x and "
                          f"psi and chain them, cutting cells not proved again, up to DEPTH times; 0: never "
                          f"(default {CellOptions().cut_depth or 0}; up to 4 more chains per cut piece)")
    ver.add_argument("--side-cells", type=_count("side_cells", lowest=0), default=None, metavar="N",
                     help=f"with --cells: for each passing class that no piece of X0 has (the other side of a "
                          f"straddled obstacle), chain up to N cells of the boxes left out, cut in x, y and psi; "
                          f"0: never (default {CellOptions().side_cells or 0})")

    ver.add_argument("--no-join", action="store_true",
                     help="with --cells: chain every box of a passing class on its own (default: touching boxes of "
                          "one class are joined into one chain where its tubes can be posed)")

    chk = sub.add_parser("check", help="re-run the independent checks of a certificate file")
    chk.add_argument("certificate", type=Path, help="certificate.json")
    chk.add_argument("--seed", type=_nonneg_int, default=None,
                     help="seed of the statistical re-test of the psi' band (default: a fresh one, printed)")
    chk.add_argument("--workers", type=_count("workers"), default=None,
                     help="worker processes that re-prove a region file's chains side by side (default: all "
                          "cores; the answer is the same with any number)")

    sub.add_parser("scenarios", help="list the built-in scenarios")

    sc = sub.add_parser("scenario", help="make scenarios")
    sc_sub = sc.add_subparsers(dest="scenario_command", required=True, parser_class=_Parser)
    rnd = sc_sub.add_parser("random", help="write a random forest of convex obstacles")
    rnd.add_argument("--obstacles", type=_count("obstacles", 0), required=True, help="number of obstacles K")
    rnd.add_argument("--seed", type=_count("seed", 0), required=True, help="random seed")
    rnd.add_argument("--out", type=Path, default=None, help="TOML file to write (default: print)")
    _add_campaign_parsers(sub)
    return p


def _both(key: str) -> str:
    """``"trusted: X, paper: Y"`` (or one value where they agree): a flat setting's preset defaults."""
    t, p = (VerifyOptions.preset(m).flat()[key] for m in ("trusted", "paper"))
    return f"{t}" if t == p else f"trusted: {t}, paper: {p}"


def _add_verify_settings(ver: argparse.ArgumentParser) -> None:
    """``uavcert verify``'s settings; the defaults shown come from the presets (:mod:`uavcert.options`)."""
    trusted, paper = VerifyOptions.trusted(), VerifyOptions.paper()
    sparse = trusted.sparse or paper.sparse
    ver.add_argument("--degree", type=_even_degree, default=None,
                     help=f"barrier degree (even; default {_both('barrier_degree')})")
    ver.add_argument("--p-degree", type=_count("degree", 0), default=None,
                     help=f"numerator degree of the fit (default {trusted.fit.p_degree})")
    ver.add_argument("--q-degree", type=_count("degree", 0), default=None,
                     help=f"denominator degree of the fit (even; default trusted: {trusted.fit.q_degree}, paper: "
                          f"{paper.fit.q_degree}, trusted with the sparse bases: {sparse.q_degree if sparse else '-'})")
    ver.add_argument("--samples", type=_positive_int, default=None,
                     help=f"samples of the true field for the fit (default {trusted.fit.samples})")
    ver.add_argument("--seed", type=_count("seed", 0), default=None, help=f"random seed (default {_both('seed')})")
    ver.add_argument("--collar", type=_collar, default=None,
                     help=f"clearance around obstacles [m] (default {_both('collar')}; trusted with the sparse "
                          f"bases of --invariance auto: {sparse.collar if sparse else '-'})")
    ver.add_argument("--refine", type=_count("rounds", 0), default=None,
                     help=f"rounds of counterexample-guided refitting (0: none; default {_both('refine_rounds')})")
    ver.add_argument("--alternate", type=_count("rounds", 0), default=None,
                     help="rounds of B / multiplier alternation that grow each certified set (0: the convex "
                          f"program; default {_both('alternation_rounds')})")
    ver.add_argument("--invariance", choices=("auto", "none"), default=None,
                     help="auto: leave x or y out of the model and the barriers' sparse bases where the true field "
                          f"does not depend on it (an infinite corridor); none: always all three (default "
                          f"{_both('invariance')})")
    ver.add_argument("--solver", type=_solver, default=None, metavar="{" + ",".join(SOLVERS) + "}",
                     help="SDP solver (default clarabel); one that is not usable here (MOSEK without a licence) "
                          "is refused at once")
    ver.add_argument("--true-loop", type=_nonneg_int, default=None,
                     help=f"true-loop simulations from the certified set (default {_both('true_loop_samples')})")
    ver.add_argument("--safe-samples", type=_nonneg_int, default=None,
                     help=f"Monte Carlo states for the empirical safe fraction (0: skip; default "
                          f"{_both('safe_set_samples')})")


def _add_campaign_parsers(sub: Any) -> None:
    """The ``campaign`` and ``tune`` subcommands."""
    cam = sub.add_parser("campaign", help="verify many (environment, controller) pairs and compare the controllers")
    cam.add_argument("config", type=Path, help="campaign TOML file (format uavcert.campaign/1)")
    cam.add_argument("--out", type=Path, required=True, help="output folder (results.csv, summary.html); resumable")
    cam.add_argument("--scheduler", default=None,
                     help="Dask distributed scheduler address (e.g. tcp://host:8786); default: local processes")
    cam.add_argument("--workers", type=_positive_int, default=None,
                     help="local worker processes (default: all cores; 1: in this process)")
    cam.add_argument("--retry-errors", action="store_true", help="run the tasks that recorded an error again")
    cam.add_argument("--no-figures", action="store_true", help="no campaign.png")
    cam.add_argument("--no-progress", action="store_true", help="no progress bar")

    tun = sub.add_parser("tune", help="search controller gains for the largest mean certified fraction")
    tun.add_argument("config", type=Path, help="campaign TOML file with a [tune] table")
    tun.add_argument("--out", type=Path, required=True, help="scenario TOML file to write with the best gains")
    tun.add_argument("--scheduler", default=None, help="Dask distributed scheduler address")
    tun.add_argument("--workers", type=_positive_int, default=None, help="local worker processes (default: all cores)")


def _progress_bar(total: int, desc: str, disable: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="traj", disable=disable or total < 200, file=sys.stderr, leave=False)


def _cmd_simulate(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    opts = SimulateOptions(dt=args.dt)
    if args.out is not None:
        prepare_out_dir(args.out)
        _check_not_folder(args.out / "simulate.png", "--out")
    with _progress_bar(args.n, "simulating", args.no_progress) as bar:
        est = estimate_safe_fraction(scenario, n=args.n, seed=args.seed, options=opts, progress=bar.update)
    c = est.result.counts
    lo, hi = est.interval
    print(f"scenario {scenario.name}: {args.n} states drawn uniformly in the domain (seed {args.seed})")
    horizon = opts.horizon or default_horizon(scenario)
    print(f"  exited {c['exited']}, collided {c['collided']} ({est.n_in_obstacles} started inside an obstacle), "
          f"horizon {c['horizon']} (still flying in the domain after {horizon:.3g} s)")
    print(f"  safe fraction of the domain: {est.fraction:.3f}  (95% interval {lo:.3f} - {hi:.3f})")
    print(f"  safe fraction of the free space: {est.fraction_of_free:.3f}")
    if args.out is not None:
        from uavcert.figures import plot_simulation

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


def _cmd_verify_cells(args: argparse.Namespace, scenario: Scenario) -> int:
    """``uavcert verify --cells``: the region pipeline (:func:`uavcert.region.verify_region`)."""
    unused = [flag for flag, v in (("--p-degree", args.p_degree), ("--q-degree", args.q_degree),
                                   ("--samples", args.samples), ("--refine", args.refine),
                                   ("--alternate", args.alternate), ("--invariance", args.invariance),
                                   ("--solver", args.solver), ("--safe-samples", args.safe_samples)) if v is not None]
    if unused or args.psi_slices != (0.0,):
        print(f"uavcert verify: error: {', '.join(unused or ['--psi-slices'])} does not apply with --cells "
              "(its settings: --method, --degree, --seed, --collar, --true-loop, --slab-length, --tubes, "
              "--cut-failed, --side-cells, --no-join, --grow-domain, --workers)",
              file=sys.stderr)
        return EXIT_USAGE
    changes = {k: v for k, v in (("slab_length", args.slab_length), ("degree", args.degree), ("seed", args.seed),
                                 ("collar", args.collar), ("true_loop", args.true_loop),
                                 ("tubes", args.tubes and tuple(args.tubes)), ("domain_rounds", args.grow_domain),
                                 ("cut_depth", args.cut_failed), ("side_cells", args.side_cells),
                                 ("join", False if args.no_join else None))
               if v is not None}
    try:
        opts = CellOptions.preset(args.method, **changes)
    except ValueError as exc:
        print(f"uavcert verify: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    out = prepare_out_dir(args.out if args.out is not None else Path("out") / output_folder_name(scenario))
    _check_not_folder(out / "certificate.json", "--out")
    from uavcert.campaign import process_imap
    from uavcert.cellfile import write_region_certificate
    from uavcert.region import verify_region

    try:
        r = verify_region(scenario, opts, mapper=process_imap(args.workers),
                          progress=lambda msg: print(f"  .. {msg}", file=sys.stderr, flush=True))
    except ValueError as exc:
        print(f"uavcert verify: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    path = write_region_certificate(r, out / "certificate.json")
    if not args.no_figures:
        from uavcert.region_report import plot_region

        print(f"  figure: {plot_region(r, out / 'region.png', mapper=process_imap(args.workers))}")
    print(f"  certificate: {path}")
    for line in r.summary_lines():
        print(line if line.startswith(("status:", "region", "X0", "certified", "true loop")) else "  " + line)
    return EXIT_OK if r.status == "verified" else EXIT_FAILED


def _cmd_verify(args: argparse.Namespace) -> int:
    from uavcert.certificate import write_certificate

    scenario = load_scenario(args.scenario)
    if args.cells:
        return _cmd_verify_cells(args, scenario)
    only_cells = [f for f, v in (("--slab-length", args.slab_length), ("--tubes", args.tubes),
                                 ("--grow-domain", args.grow_domain), ("--cut-failed", args.cut_failed),
                                 ("--side-cells", args.side_cells), ("--no-join", args.no_join or None))
                  if v is not None]
    if only_cells:
        print(f"uavcert verify: error: {', '.join(only_cells)} apply only with --cells", file=sys.stderr)
        return EXIT_USAGE
    try:
        fit_changes = {k: v for k, v in (("samples", args.samples), ("seed", args.seed), ("p_degree", args.p_degree),
                                         ("q_degree", args.q_degree), ("solver", args.solver)) if v is not None}
        changes = {k: v for k, v in (("barrier_degree", args.degree), ("solver", args.solver), ("seed", args.seed),
                                     ("true_loop_samples", args.true_loop), ("safe_set_samples", args.safe_samples),
                                     ("collar", args.collar), ("refine_rounds", args.refine),
                                     ("alternation_rounds", args.alternate),
                                     ("invariance", args.invariance)) if v is not None}
        opts = VerifyOptions.preset(args.method, fit_changes=fit_changes, **changes)
    except ValueError as exc:
        print(f"uavcert verify: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    from uavcert.report import check_psi_slices

    try:
        check_psi_slices(args.psi_slices, scenario.domain.psi)
    except ValueError as exc:
        print(f"uavcert verify: error: --psi-slices: {exc} (scenario {args.scenario})", file=sys.stderr)
        return EXIT_USAGE
    out = prepare_out_dir(args.out if args.out is not None else Path("out") / output_folder_name(scenario))
    _check_not_folder(out / "certificate.json", "--out")
    from uavcert.campaign import process_map
    from uavcert.pipeline import verify

    v = verify(
        scenario,
        opts,
        progress=lambda msg: print(f"  .. {msg}", file=sys.stderr, flush=True),
        mapper=process_map(args.workers),
    )
    path = write_certificate(v, out / "certificate.json")
    for line in v.summary_lines(args.method):
        print(line)
    if not args.no_figures:
        from uavcert.report import write_report

        figs = write_report(v, out, psi_slices=args.psi_slices)
        print(f"  report: {figs['html']}")
    print(f"  certificate: {path}")
    for line in v.outcome_lines():
        print(line if line.startswith("status:") else "  " + line)
    return EXIT_OK if v.verified else EXIT_FAILED


def _cmd_check_region(args: argparse.Namespace) -> int:
    """``uavcert check`` of a ``uavcert.certificate/2`` region file: exit 0 only when verified and all passes."""
    from uavcert.campaign import process_imap
    from uavcert.cellcheck import check_region_certificate

    seed = args.seed if args.seed is not None else int(np.random.SeedSequence().entropy % 2**32)  # type: ignore[operator]
    res = check_region_certificate(args.certificate, seed=seed, mapper=process_imap(args.workers),
                                   progress=lambda msg: print(f"  .. {msg}", file=sys.stderr, flush=True))
    print(f"{args.certificate}: region file says {res.stated_status!r}; re-checked in {res.seconds:.2f} s "
          f"(seed {seed})")
    for line in res.summary_lines():
        print("  " + line)
    if res.verified:
        print("status: verified (every chain re-proved exactly from the file's scenario, every cell inside a proved "
              "one, the coverage re-estimated)")
        return EXIT_OK
    if res.ok:
        print(f"status: {res.stated_status} (every check passed; the certified part of X0 is "
              f"about {res.coverage:.3f})")
        return EXIT_FAILED
    print(f"status: failed ({clip('; '.join(res.reasons), 500)})")
    return EXIT_FAILED


def _cmd_check(args: argparse.Namespace) -> int:
    from uavcert.cellfile import FORMAT as REGION_FORMAT
    from uavcert.cellfile import REGION_MAX_FILE_BYTES, leading_format
    from uavcert.certificate import FORMAT as GLOBAL_FORMAT
    from uavcert.certificate import read_json_bounded
    from uavcert.recheck import check_certificate

    if args.certificate.is_dir():
        raise CertificateError(str(args.certificate), "", f"is a folder; give the file, e.g. "
                               f"{args.certificate / 'certificate.json'}")
    fmt = leading_format(args.certificate) or read_json_bounded(args.certificate, REGION_MAX_FILE_BYTES).get("format")
    if fmt not in (REGION_FORMAT, GLOBAL_FORMAT):
        raise CertificateError(str(args.certificate), "format", f"expected {GLOBAL_FORMAT!r} or {REGION_FORMAT!r}, "
                               f"got {fmt!r}")
    if fmt == REGION_FORMAT:
        return _cmd_check_region(args)
    res = check_certificate(args.certificate, band_seed=args.seed)
    print(f"{args.certificate}: file says {res.stated_status!r}; re-checked in {res.seconds:.2f} s")
    for line in res.summary_lines():
        print("  " + line)
    if res.ok:
        print("status: verified (every SOS identity and q > 0 re-proved from the file, in floats and exactly; "
              "for a trusted file also its kinematics and, statistically, its psi' band from its scenario)")
        return EXIT_OK
    print(f"status: failed ({clip('; '.join(res.reasons), 500)})")
    return EXIT_FAILED


def _cmd_campaign(args: argparse.Namespace) -> int:
    from uavcert.campaign import campaign_statistics, format_statistics, load_campaign, run_campaign, write_summary

    config = load_campaign(args.config)
    prepare_out_dir(args.out)
    n_tasks = config.environments.count * len(config.controllers) * len(config.sensors)
    where = f"Dask scheduler {args.scheduler}" if args.scheduler else f"{args.workers or 'all'} local workers"
    print(f"campaign {config.name}: {config.environments.count} environments x {len(config.controllers)} "
          f"controllers x {len(config.sensors)} sensors = {n_tasks} tasks on {where}", file=sys.stderr, flush=True)
    run = run_campaign(config, args.out, workers=args.workers, scheduler=args.scheduler,
                       retry_errors=args.retry_errors, progress=not args.no_progress)
    paths = write_summary(config, args.out, run.rows, figures=not args.no_figures)
    print(f"campaign {config.name}: ran {run.ran} tasks, skipped {run.skipped} already in {run.results}, "
          f"{run.errors} with errors, {run.seconds:.1f} s")
    for line in format_statistics(campaign_statistics(run.rows)):
        print("  " + line)
    print(f"  summary: {paths['html']}")
    return EXIT_OK if run.errors == 0 else EXIT_FAILED


def _cmd_tune(args: argparse.Namespace) -> int:
    from uavcert.campaign import load_campaign, tune, write_tuned

    config = load_campaign(args.config)
    if config.tune is None:
        raise ScenarioError(config.source, "tune", "missing table (uavcert tune needs [tune])")
    prepare_out_file(args.out)
    res = tune(config, workers=args.workers, scheduler=args.scheduler,
               progress=lambda msg: print(f"  .. {msg}", file=sys.stderr, flush=True))
    scenario_path, report = write_tuned(config, res, args.out)

    def ci(t: Any) -> str:
        return "-" if not t else f"{t[0]:.4f} [{t[1]:.4f}, {t[2]:.4f}]"

    print(f"tune {config.name}: {res.controller.kind}, {len(res.trials)} candidates on "
          f"{len(res.train['environments'])} training environments, {res.seconds:.1f} s")
    print(f"  start gains {res.start.gain_values}")
    print(f"  best gains  {res.controller.gain_values}")
    print(f"  training: mean certified fraction {res.train['certified_fraction']:.4f}, "
          f"safe fraction of the free space {res.train['safe_fraction_of_free']:.4f}")
    if res.test["environments"]:
        for label in ("start", "best"):
            t = res.test[label]
            print(f"  held-out ({len(res.test['environments'])} environments), {label}: certified fraction "
                  f"{ci(t['certified_fraction'])}, safe fraction of the free space {ci(t['safe_fraction_of_free'])}")
    print(f"  wrote {scenario_path} and {report}")
    return EXIT_OK


def _cmd_scenarios(args: argparse.Namespace) -> int:
    names = builtin_names()
    width = max(map(len, names))
    for name in names:
        s = load_scenario(name)
        d = s.domain
        print(f"{name:{width}s}  {len(s.obstacles)} obstacles, domain x {list(d.x)} y {list(d.y)} psi {list(d.psi)}")
    return EXIT_OK


def _cmd_scenario(args: argparse.Namespace) -> int:
    if args.out is not None:
        prepare_out_file(args.out)
    try:
        forest = random_forest(args.obstacles, seed=args.seed)
    except ValueError as exc:
        raise ScenarioError("scenario random", "--obstacles", str(exc)) from None
    if args.out is None:
        from uavcert.scenario import dump_scenario_toml

        sys.stdout.write(dump_scenario_toml(forest))
    else:
        try:
            path = write_scenario(forest, args.out)
        except OSError as exc:
            raise UsageError("--out", str(args.out), f"cannot write ({_why(exc)})") from None
        print(f"wrote {path}")
    return EXIT_OK


COMMANDS = {
    "verify": _cmd_verify,
    "check": _cmd_check,
    "simulate": _cmd_simulate,
    "scenarios": _cmd_scenarios,
    "scenario": _cmd_scenario,
    "campaign": _cmd_campaign,
    "tune": _cmd_tune,
}


def _innermost(parser: argparse.ArgumentParser, args: argparse.Namespace) -> argparse.ArgumentParser:
    """The parser of the (nested) subcommand that ``args`` selected."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            sub = action.choices.get(getattr(args, action.dest, None) or "")
            if sub is not None:
                return _innermost(sub, args)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (also used as the console entry point)."""
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # named by the (sub)command that was given them, not by the top level
        _innermost(parser, args).error(f"unrecognized arguments: {' '.join(extra)}")
    try:
        return COMMANDS[args.command](args)
    except UsageError as exc:
        prog = _innermost(parser, args).prog
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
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
