"""Where does an infeasible chain break? Bisection over the chain's first k slabs (issue 16).

A diagnostic, not a certificate: for the first piece of a forest (the preset's tubes and
models, the draws of ``region.certify_piece``), the joint SOS program of slabs 0..k-1 is
solved with the last slab's top face *not* unsafe (the flight after slab k-1 is not
asked about; this relaxation is what makes a prefix meaningful, and no claim rests on
it). A prefix that is infeasible makes the whole chain infeasible, so the smallest
infeasible k names the slab where the chain breaks: printed with that slab's y range,
its tube (r_x [m], r_psi [rad], heading range [rad]), the obstacles its unsafe sets hold,
how far the model's own flow from the true runs' entry states reaches in that tube (the
largest |u| and |v|, 1 being the tube's wall), and the solve times against the one-slab program in the same process.

``--tubes`` reshapes the fitted tubes (``plan_frames``' default: each slab's box fitted to
its runs, plus the margins) before the models are fitted: ``fitted`` keeps them;
``nonshrinking`` (measured, not built): r_x and r_psi never smaller than the slab below's;
``faces``: each tube's lower face holds the slab below's upper face, in x and in psi, so
its widths also grow by the mismatch of the two centre lines there
(``uavcert.tubes.hold_faces``). Both only widen tubes. ``joined``: tubes whose centre lines
are continuous across the faces (fitted to every slab's runs at once) and whose widths
never shrink (``plan_frames(shape="joined")``). The pieces are those of fitted tubes.

Run:  PYTHONPATH=src OPENBLAS_NUM_THREADS=1 python benchmarks/bench_chain_prefix.py [--only 3:1 5:3 6:8]
        [--method paper] [--margin 0.3 0.1] [--tubes fitted|nonshrinking|faces|joined]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from _common import FITTED, add_margin, first_piece, margin, scenario  # noqa: E402

from uavcert.cells import CellOptions  # noqa: E402
from uavcert.chain import solve_chain  # noqa: E402
from uavcert.scenario import Scenario  # noqa: E402
from uavcert.tubes import (  # noqa: E402
    Frame,
    _propagate,
    chain_faults,
    fit_slab,
    heading_range,
    piece_corners,
    plan_tubes,
    slab_problem,
    slab_sets,
)

TOP = "top face (the chain ends below the domain's top)"


def prefix_status(sc: Scenario, frames: tuple, slabs: list, box: tuple, opts: CellOptions, k: int) -> tuple[str, float]:
    """Solve the joint program of slabs 0..k-1, the top of slab k-1 a free exit."""
    sets = [slab_sets(sc, frames[:k], j, box, opts.collar) for j in range(k)]
    last = sets[-1]
    keep = [i for i, label in enumerate(last["labels"]) if label != TOP]  # type: ignore[union-attr]
    last["unsafe"] = [last["unsafe"][i] for i in keep]  # type: ignore[index]
    last["labels"] = [last["labels"][i] for i in keep]  # type: ignore[index]
    probs = [slab_problem(sc, slabs[j], sets[j], opts.degree, opts.trig_degrees, opts.gram_margin) for j in range(k)]
    t0 = time.perf_counter()
    sol = solve_chain(probs, sets)
    return sol.status, time.perf_counter() - t0


def nonshrinking(frames: tuple[Frame, ...]) -> tuple[Frame, ...]:
    """The fitted tubes with r_x and r_psi never below the slab beneath's (``--tubes nonshrinking``)."""
    out = list(frames[:1])
    for f in frames[1:]:
        a = [list(r) for r in f.A]
        a[0][0], a[2][2] = max(a[0][0], out[-1].A[0][0]), max(a[2][2], out[-1].A[2][2])
        out.append(Frame(tuple(tuple(r) for r in a), f.c))
    return tuple(out)


def plan(sc: Scenario, box: tuple, opts: CellOptions, tubes: str) -> tuple[tuple[Frame, ...], list]:
    """``region.plan_piece``'s tubes (its draws), reshaped by ``tubes``, and each slab's model fitted to them."""
    rng = np.random.default_rng([opts.seed, 11])
    shapes = plan_tubes(sc, box, opts.slab_length, opts.margin, opts.runs, rng)
    frames = nonshrinking(shapes["fitted"]) if tubes == "nonshrinking" else shapes[tubes]
    slabs = [fit_slab(sc, f, opts.model_degree, opts.samples, opts.collar, rng, opts.method == "trusted")
             for f in frames]
    return frames, slabs


def model_flow_extent(sc: Scenario, frames: tuple, slabs: list, box: tuple, k: int,
                      n: int = 400) -> tuple[float, float]:
    """Largest |u|, |v| in slab k of the model's flow (exact kinematics, the slab's psi' model) from the true
    runs' entry states at its bottom face (the true loop carried there from ``n`` uniform starts of the piece)."""
    lo, hi = box
    starts = np.concatenate([np.random.default_rng(5).uniform(lo, hi, size=(n, 3)), piece_corners((lo, hi))])
    f, model, v = frames[k], slabs[k].model, sc.aircraft.speed
    s = starts if k == 0 else _propagate(sc, starts, f.center[1] - f.matrix[1, 1])[1]
    done = np.zeros(len(s), dtype=bool)
    reach = np.zeros(3)
    for _ in range(5000):  # Euler steps of 2 ms until every run leaves the tube
        w = f.to_w(s)
        reach = np.maximum(reach, np.abs(w[~done]).max(axis=0, initial=0.0))
        done |= np.any(np.abs(w) >= 1, axis=1)
        if done.all():
            break
        rate = np.column_stack([-v * np.sin(s[:, 2]), v * np.cos(s[:, 2]), model.evaluate(w)])
        s = np.where(done[:, None], s, s + 0.002 * rate)
    return float(reach[0]), float(reach[2])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="+", default=["3:1", "5:3", "6:8"])
    ap.add_argument("--method", default="paper", choices=["paper", "trusted"])
    ap.add_argument("--tubes", default="fitted", choices=["fitted", "nonshrinking", "faces", "joined"],
                    help="tube shapes (module docstring)")
    add_margin(ap)
    args = ap.parse_args()
    opts = CellOptions.preset(args.method, tubes=FITTED, **margin(args))
    print("| forest | method | tubes | slabs | feasible prefix | breaks at slab | its y [m] | r_x [m] / r_psi [rad] | "
          "heading range [rad] | obstacles in its sets | band [rad/s] | model flow max abs u / v "
          "| solves (k: status, s) | one slab [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name in args.only:
        sc = scenario(name)
        piece = first_piece(sc, opts)
        if piece is None:
            print(f"| {sc.name} | {args.method} | {args.tubes} | no piece |" + " - |" * 10)
            continue
        box = piece.box
        frames, slabs = plan(sc, box, opts, args.tubes)
        total, log = len(frames), []
        posed = [int(f.split()[1].rstrip(":")) for f in chain_faults(sc, frames, box) if f.startswith("slab ")]
        if posed:  # the slabs below the first tube that cannot be posed are bisected
            frames, slabs = frames[:min(posed)], slabs[:min(posed)]
            log.append(f"slab {min(posed)} not posed")
        if not frames:
            print(f"| {sc.name} | {args.method} | {args.tubes} | {total} | 0 | 0 (not posed) |" + " - |" * 8)
            continue
        lo, hi = 0, len(frames)  # prefix lo feasible (empty), prefix hi assumed infeasible (the whole chain)
        status, sec = prefix_status(sc, frames, slabs, box, opts, hi)
        log.append(f"{hi}: {status}, {sec:.0f}")
        one = prefix_status(sc, frames, slabs, box, opts, 1)
        log.append(f"1: {one[0]}, {one[1]:.0f}")
        if status == "solved":
            lo = hi
        elif one[0] != "solved":
            hi = 1
        else:
            lo = 1
            while hi - lo > 1:
                mid = (lo + hi) // 2
                status, sec = prefix_status(sc, frames, slabs, box, opts, mid)
                log.append(f"{mid}: {status}, {sec:.0f}")
                lo, hi = (mid, hi) if status == "solved" else (lo, mid)
        if lo == len(frames):
            cut = "-" if lo == total else f"{lo} (not posed)"
            row = (sc.name, args.method, args.tubes, str(total), str(lo), cut, "-", "-", "-", "-", "-", "-")
        else:
            f = frames[hi - 1]
            y0, y1 = f.center[1] - f.matrix[1, 1], f.center[1] + f.matrix[1, 1]
            ph = heading_range(f)
            labels = slab_sets(sc, frames, hi - 1, box, opts.collar)["labels"]
            obst = ",".join(lb.split()[1] for lb in labels if lb.startswith("obstacle")) or "none"  # type: ignore
            reach = model_flow_extent(sc, frames, slabs, box, hi - 1)
            row = (sc.name, args.method, args.tubes, str(total), str(lo), str(hi - 1), f"{y0:.1f} to {y1:.1f}",
                   f"{f.matrix[0, 0]:.2f} / {f.matrix[2, 2]:.3f}", f"[{ph[0]:.2f}, {ph[1]:.2f}]", obst,
                   f"{slabs[hi - 1].band:.2f}", f"{reach[0]:.2f} / {reach[1]:.2f}")
        print("| " + " | ".join(row) + f" | {'; '.join(log)} | {one[1]:.1f} |", flush=True)


if __name__ == "__main__":
    main()
