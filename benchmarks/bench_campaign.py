"""Campaign engine: 1 vs 2 local workers, a Dask LocalCluster with 2 workers, per-task overhead.

The campaign has 40 tasks (20 random forests with 3-6 obstacles x the reactive and the
optical-flow controller). To keep the benchmark to a few minutes each task is
**simulation only** (``[verify] enabled = false``): the empirical safe set from
``--samples`` true closed-loop runs (default 300, about 1 s per task on this machine).
That is the same task path as a verifying campaign (payload -> worker -> row appended to
results.csv); only the work inside the task is smaller. Every time is the wall time of
``run_campaign`` into a fresh folder, so writing rows is included.

- baseline: 1 worker (in this process, no pool);
- local pool, 2 workers (forked processes);
- Dask ``LocalCluster(n_workers=2, threads_per_worker=1)`` (worker processes), timed
  after the cluster has started and each worker has run one warm-up task (imports and
  numba compilation; that start-up is printed separately);
- per-task overhead: 400 tasks that do nothing, through the local pool (2 workers) and
  through the Dask cluster: wall time / tasks;
- the machine's parallelism at the time: 8 pure-Python CPU-bound jobs on 2 processes
  vs 1, before and after (about 2.0 on an idle 2-core machine; the speed-ups above can
  only be read against it when other work shares the machine).

Targets (issue 6): 2 local workers >= 1.8x the 1-worker baseline; Dask within 15 % of
the local pool; overhead per do-nothing task < 50 ms.

Run:  OPENBLAS_NUM_THREADS=1 python benchmarks/bench_campaign.py [--samples 300] [--no-dask]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from uavcert.campaign import campaign_from_dict, execute, make_tasks, run_campaign, run_task  # noqa: E402


def noop(x: int) -> int:
    return x


def burn(n: int) -> int:
    total = 0
    for i in range(n):
        total += i * i
    return total


def machine_parallelism() -> float:
    """Speed-up of 8 pure-Python CPU-bound jobs on 2 processes over 1: what the machine gives right now."""
    jobs = [2_000_000] * 8
    t = time.perf_counter()
    list(execute(burn, jobs, workers=1))
    one = time.perf_counter() - t
    t = time.perf_counter()
    list(execute(burn, jobs, workers=2))
    return one / (time.perf_counter() - t)


def config(samples: int):
    return campaign_from_dict({
        "format": "uavcert.campaign/1",
        "name": "bench",
        "environments": {"count": 20, "obstacles": [3, 6], "seed": 100},
        "controllers": [{"kind": "reactive"}, {"kind": "optical_flow"}],
        "verify": {"enabled": False, "safe_set_samples": samples},
    })


def timed_campaign(cfg, **engine) -> tuple[float, list]:
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        run = run_campaign(cfg, d, progress=False, **engine)
        wall = time.perf_counter() - t
    assert run.ran == 40 and run.errors == 0, [r["error"] for r in run.rows if r["error"]][:3]
    return wall, run.rows


def busy(rows, wall: float) -> float:
    """Sum of the time measured inside the tasks over the wall time: the workers kept busy."""
    return sum(r["seconds_total"] for r in rows) / wall


def overhead(n: int, **engine) -> float:
    t = time.perf_counter()
    out = list(execute(noop, list(range(n)), **engine))
    assert len(out) == n and all(e is None for _, _, e in out)
    return (time.perf_counter() - t) / n


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=300)
    ap.add_argument("--no-dask", action="store_true")
    args = ap.parse_args()
    cfg = config(args.samples)
    print(f"40 tasks (20 forests x 2 controllers), simulation only, {args.samples} true-loop runs per task; "
          f"{os.cpu_count()} cores")
    run_task(make_tasks(cfg)[0].payload)  # warm this process up (numba kernels), as the forks inherit it
    before = machine_parallelism()
    base, rows_1 = timed_campaign(cfg, workers=1)
    print(f"{'engine':34s} {'wall [s]':>9s} {'x baseline':>11s} {'task s / wall':>14s}")
    print(f"{'1 worker, in process (baseline)':34s} {base:9.2f} {1.0:11.2f} {busy(rows_1, base):14.2f}")
    pool, rows_2 = timed_campaign(cfg, workers=2)
    print(f"{'local process pool, 2 workers':34s} {pool:9.2f} {base / pool:11.2f} {busy(rows_2, pool):14.2f}")
    assert [r["crash_rate"] for r in rows_1] == [r["crash_rate"] for r in rows_2]
    ov_local = overhead(400, workers=2)
    results = {"speedup_2_workers": base / pool, "overhead_local_ms": 1e3 * ov_local}
    if not args.no_dask:
        from distributed import Client, LocalCluster

        t = time.perf_counter()
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
            with Client(cluster) as client:
                payload = make_tasks(cfg)[0].payload
                client.run(run_task, payload)  # imports + numba compilation on every worker
            start = time.perf_counter() - t
            dask, rows_d = timed_campaign(cfg, scheduler=cluster.scheduler_address)
            assert [r["crash_rate"] for r in rows_1] == [r["crash_rate"] for r in rows_d]
            print(f"{'Dask LocalCluster, 2 workers':34s} {dask:9.2f} {base / dask:11.2f} {busy(rows_d, dask):14.2f}   "
                  f"(cluster start + warm-up {start:.1f} s, not included; {dask / pool:.2f}x the local pool's time)")
            ov_dask = overhead(400, scheduler=cluster.scheduler_address)
        results.update(dask_over_pool=dask / pool, overhead_dask_ms=1e3 * ov_dask)
    after = machine_parallelism()
    print(f"machine parallelism (pure-Python jobs, 2 processes vs 1) before / after: {before:.2f}x / {after:.2f}x "
          "(about 2 on an idle 2-core machine; less when other work shares the cores)")
    print(f"per-task overhead of a do-nothing task: local pool {results['overhead_local_ms']:.2f} ms"
          + (f", Dask {results['overhead_dask_ms']:.2f} ms" if "overhead_dask_ms" in results else ""))
    ok = results["speedup_2_workers"] >= 1.8 and results["overhead_local_ms"] < 50
    if "dask_over_pool" in results:
        ok &= results["dask_over_pool"] <= 1.15 and results["overhead_dask_ms"] < 50
    print("targets (>= 1.8x, Dask within 15 %, overhead < 50 ms): " + ("met" if ok else "NOT met"))


if __name__ == "__main__":
    main()
