"""The local engine's worker processes: they die with their parent, and Ctrl-C stops cleanly, twice at once.

Each test runs a small script in a subprocess that starts a real pool (``execute``) of two
workers on tasks that sleep, and kills or interrupts that script.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from uavcert.campaign._engine import STOP_MESSAGE

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc; fork start method")

SCRIPT = textwrap.dedent(
    """
    import os, sys, time
    import uavcert.campaign._engine as engine

    def task(arg):
        folder, seconds, i = arg
        open(os.path.join(folder, f"{i}-{os.getpid()}"), "w").close()  # started
        time.sleep(seconds)
        return i

    if __name__ == "__main__":
        folder, mode, n, seconds = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
        if mode == "watchdog":  # the fallback of other systems, on Linux
            real = engine._die_with_parent
            engine._die_with_parent = lambda parent, prctl=True: real(parent, prctl=False)
        try:
            for i, result, error in engine.execute(task, [(folder, seconds, i) for i in range(n)], workers=2):
                print("done", i, type(error).__name__ if error else "ok", flush=True)
        except KeyboardInterrupt:
            print("interrupted", flush=True)
            sys.exit(130)
        print("finished", flush=True)
    """
)


def start(tmp_path: Path, mode: str, n: int, seconds: float) -> tuple[subprocess.Popen[str], Path]:
    script = tmp_path / "parent.py"
    script.write_text(SCRIPT)
    folder = tmp_path / "started"
    folder.mkdir()
    proc = subprocess.Popen(
        [sys.executable, str(script), str(folder), mode, str(n), str(seconds)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )
    return proc, folder


def started(folder: Path) -> list[tuple[int, int]]:
    """(task index, worker pid) of every task that started."""
    return sorted(tuple(int(x) for x in p.name.split("-")) for p in folder.iterdir())  # type: ignore[misc]


def wait_for_starts(proc: subprocess.Popen[str], folder: Path, count: int, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while len(started(folder)) < count:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the workers did not start their tasks"
        time.sleep(0.02)


def stat(pid: int) -> tuple[str, int] | None:
    """(state, parent pid) of a process, None once it is gone (a zombie counts as gone)."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    state, ppid = text.rsplit(")", 1)[1].split()[:2]
    return None if state in ("Z", "X") else (state, int(ppid))


def wait_gone(pids: set[int], timeout: float) -> tuple[set[int], float]:
    t0 = time.monotonic()
    alive = set(pids)
    while alive and time.monotonic() - t0 < timeout:
        alive = {p for p in alive if stat(p) is not None}
        time.sleep(0.02)
    return alive, time.monotonic() - t0


def kill_all(pids: set[int]) -> None:
    for pid in pids:  # clean up after a failure; only the workers this test started
        if stat(pid) is not None:
            os.kill(pid, signal.SIGKILL)


@pytest.mark.parametrize("mode", ["pdeathsig", "watchdog"])
def test_workers_die_when_the_parent_is_killed(tmp_path, mode):
    proc, folder = start(tmp_path, mode, n=4, seconds=60.0)
    pids: set[int] = set()
    try:
        wait_for_starts(proc, folder, 2)
        pids = {pid for _, pid in started(folder)}
        assert len(pids) == 2 and proc.pid not in pids
        assert all(stat(p) is not None and stat(p)[1] == proc.pid for p in pids)  # type: ignore[index]
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        alive, seconds = wait_gone(pids, timeout=5.0)
        assert not alive, f"workers {alive} outlived their killed parent"
        assert seconds < (2.0 if mode == "pdeathsig" else 3.0)  # not the 60 s of the task
    finally:
        kill_all(pids)
        if proc.poll() is None:
            proc.kill()
        proc.communicate()


def test_first_ctrl_c_lets_the_running_tasks_finish_and_starts_no_more(tmp_path):
    proc, folder = start(tmp_path, "pdeathsig", n=6, seconds=1.0)
    try:
        wait_for_starts(proc, folder, 2)
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal does: the parent and its workers
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    ran = started(folder)
    done = [line.split() for line in out.splitlines() if line.startswith("done")]
    # Every task that started finished and was reported (the workers ignore Ctrl-C: no errors);
    # at most one more than the workers was already handed to them, the rest never started.
    assert sorted(int(i) for _, i, _ in done) == [i for i, _ in ran] and 2 <= len(ran) <= 3
    assert {e for _, _, e in done} == {"ok"}
    assert out.splitlines()[-1] == "interrupted" and proc.returncode == 130
    assert STOP_MESSAGE in err and "Traceback" not in err


def test_second_ctrl_c_stops_at_once_and_kills_the_workers(tmp_path):
    proc, folder = start(tmp_path, "pdeathsig", n=4, seconds=60.0)
    pids: set[int] = set()
    try:
        wait_for_starts(proc, folder, 2)
        pids = {pid for _, pid in started(folder)}
        os.killpg(proc.pid, signal.SIGINT)
        time.sleep(0.3)
        assert proc.poll() is None  # the first one waits for the running tasks
        t0 = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=10)
        assert time.monotonic() - t0 < 5.0  # not the 60 s of the tasks
        assert out.splitlines() == ["interrupted"] and proc.returncode == 130
        assert err.count(STOP_MESSAGE) == 1 and "Traceback" not in err
        alive, _ = wait_gone(pids, timeout=2.0)
        assert not alive
    finally:
        kill_all(pids)
        if proc.poll() is None:
            proc.kill()


CAMPAIGN_SCRIPT = textwrap.dedent(
    """
    import os, sys, time
    import uavcert.campaign._tasks as tasks
    from uavcert.cli import main

    real = tasks._run_one

    def slow(payload, row):
        name = f"{payload['env_index']}{len(payload['controller'])}-{os.getpid()}"  # reactive 8, nearest 7
        open(os.path.join(sys.argv[3], name), "w").close()
        time.sleep(1.0)
        real(payload, row)

    tasks._run_one = slow
    sys.exit(main(["campaign", sys.argv[1], "--out", sys.argv[2], "--workers", "2", "--no-progress", "--no-figures"]))
    """
)


@pytest.mark.e2e  # a whole `uavcert campaign` run in a subprocess, interrupted and resumed
def test_a_campaign_stopped_by_ctrl_c_keeps_its_rows_and_resumes(tmp_path):
    from uavcert.campaign import load_campaign, read_results, run_campaign

    cfg = tmp_path / "c.toml"
    cfg.write_text('format = "uavcert.campaign/1"\nname = "stop"\n[environments]\ncount = 3\nobstacles = [1, 1]\n'
                   '[[controllers]]\nkind = "reactive"\n[[controllers]]\nkind = "nearest"\n'
                   '[verify]\nenabled = false\nsafe_set_samples = 16\n')
    script = tmp_path / "campaign.py"
    script.write_text(CAMPAIGN_SCRIPT)
    folder, out = tmp_path / "started", tmp_path / "out"
    folder.mkdir()
    proc = subprocess.Popen([sys.executable, str(script), str(cfg), str(out), str(folder)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        wait_for_starts(proc, folder, 2)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1 and err.splitlines()[-1] == "interrupted" and STOP_MESSAGE in err
    n_started = len(started(folder))
    damaged: list = []
    kept = read_results(out / "results.csv", damaged)
    assert damaged == [] and len(kept) == n_started and 2 <= n_started <= 3  # each started task: one row
    assert {r["status"] for r in kept} == {"simulated"}
    resumed = run_campaign(load_campaign(cfg), out, workers=1, progress=False)
    assert (resumed.ran, resumed.skipped, len(resumed.rows)) == (6 - n_started, n_started, 6)
    assert len(read_results(out / "results.csv")) == 6 and len({r["key"] for r in resumed.rows}) == 6


def _interrupt_self(times: int) -> int:
    for _ in range(times):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)  # the handler runs in the main thread, at the next bytecode
    return times


def test_in_process_the_first_ctrl_c_stops_between_tasks_and_the_second_in_the_task(capsys):
    from uavcert.campaign import execute

    before = signal.getsignal(signal.SIGINT)
    got = []
    with pytest.raises(KeyboardInterrupt):
        for i, result, error in execute(_interrupt_self, [1, 0, 0], workers=1):
            got.append((i, result, error))
    assert got == [(0, 1, None)]  # the task that got the Ctrl-C finished and was kept; no other started
    assert capsys.readouterr().err.strip() == STOP_MESSAGE
    got.clear()
    with pytest.raises(KeyboardInterrupt):
        for i, result, error in execute(_interrupt_self, [0, 2, 0], workers=1):
            got.append((i, result, error))
    assert got == [(0, 0, None)]  # the second Ctrl-C interrupted task 1 itself
    # Finishing the last task after a Ctrl-C leaves nothing out: no KeyboardInterrupt.
    assert [r for _, r, _ in execute(_interrupt_self, [0, 1], workers=1)] == [0, 1]
    assert signal.getsignal(signal.SIGINT) is before  # the handler is put back


def test_the_excepthook_drops_only_a_manager_threads_cancelled_future_error(monkeypatch):
    """Python 3.11's pool manager calls set_exception on futures a first Ctrl-C cancelled: only that is quiet."""
    import concurrent.futures
    import concurrent.futures.process as cfp
    import threading

    from uavcert.campaign import _engine

    seen: list = []
    monkeypatch.setattr(_engine, "_EXCEPTHOOK", seen.append)
    manager, other = object.__new__(cfp._ExecutorManagerThread), threading.Thread()
    cancelled = concurrent.futures.InvalidStateError("CANCELLED: <Future at 0x0 state=cancelled>")
    for exc, thread in ((cancelled, manager), (cancelled, other), (ValueError("x"), manager)):
        _engine._quiet_cancelled(threading.ExceptHookArgs([type(exc), exc, None, thread]))
    assert [(type(a.exc_value), a.thread) for a in seen] == [(concurrent.futures.InvalidStateError, other),
                                                               (ValueError, manager)]
