"""Faults injected into running commands: signals at seeded random times, ``kill -9``, a port that is not Dask.

Every case ends with: exit code 128 + signal within :data:`STOP_WITHIN` seconds of the signal
(the promise is 2 s; the margin is for this loaded 2-core machine; the stop line may be the
watchdog's forced one, see :mod:`biped_pin.app.cli.main`), nothing journaled for an
interrupted point (every journaled row is a computed result, never ``failed`` by the signal),
no process of the command left, no staged folder left, and a rerun that resumes. The sweeps
run the real engine with the cheap point of :mod:`biped_pin.studies.toy_point` (a numba-compiled
spin: a signal there mostly comes back wrapped in numba's ``SystemError``) from a small script,
under the command line's own signal handling (:func:`biped_pin.app.cli.main.run_command`).
"""

from __future__ import annotations

import functools
import json
import os
import random
import signal
import socket
import sys
import threading
import time
from pathlib import Path

import pytest
from process_helpers import alive, descendants, finish, kill_session, start, wait_for, wait_gone

from biped_pin.studies.engine import run_sweep
from biped_pin.studies.executors import run_point
from biped_pin.studies.spec import parse_spec
from biped_pin.studies.toy_point import toy_point

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")

#: Seconds from a signal to the exit accepted here (promise: 2 s; margin for a loaded machine).
STOP_WITHIN = 5.0

_SWEEP_SCRIPT = """
import functools, json, sys
from biped_pin.app.cli.main import run_command
from biped_pin.studies.engine import run_sweep
from biped_pin.studies.spec import parse_spec
from biped_pin.studies.toy_point import toy_point

if __name__ == "__main__":
    out, executor, points = sys.argv[1], sys.argv[2], int(sys.argv[3])
    spin, work = float(sys.argv[4]), float(sys.argv[5])
    spec = parse_spec({"sweep": {"name": "toy"},
                       "parameters": {"mu": {"grid": {"start": 0.1, "stop": 0.9, "num": points}}}})
    toy_point({"mu": 0.0}, {}, None, lambda: None, spin=1e-3)  # compiled before any worker forks

    def sweep() -> int:
        result = run_sweep(spec, out, functools.partial(toy_point, spin=spin, work=work), executor, workers=2,
                           progress=lambda *done: print("row", *done, flush=True))
        print(json.dumps({"computed": result.computed, "rows": len(result.rows)}), flush=True)
        return 0

    print("ready", flush=True)
    sys.exit(run_command("sweep", sweep))
"""

_GOOD = {"stable", "unstable", "infeasible"}


def _sweep(tmp_path: Path, executor: str, points: int, spin: float, work: float = 0.0):
    script = tmp_path / "toy_sweep.py"
    script.write_text(_SWEEP_SCRIPT)
    return start([str(script), str(tmp_path / "out"), executor, str(points), str(spin), str(work)], tmp_path, cli=False)


def _long_points(tmp_path: Path, executor: str):
    """A sweep of 4 points of 60 s each: in compiled code locally, in Python (cooperative) on Dask."""
    spin, work = (60.0, 0.0) if executor == "processes" else (0.0, 60.0)
    return _sweep(tmp_path, executor, 4, spin, work)


def _cpu_seconds(pid: int) -> float:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError):
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


def _running_workers(process) -> list[int]:
    """The processes below ``process`` once two exist and one has computed for a while (a point
    runs; the first level of the sweep is one point, so the other worker may idle)."""
    wait_for(process, "stdout", "ready")
    deadline = time.monotonic() + 90.0
    workers: list[int] = []
    while time.monotonic() < deadline:
        workers = descendants(process.pid)
        if len(workers) >= 2 and max(_cpu_seconds(pid) for pid in workers) > 3.0:
            return workers
        time.sleep(0.2)
    kill_session(process)
    pytest.fail(f"no busy worker within 90 s: {workers}")


def _journal(tmp_path: Path) -> dict[int, dict]:
    """The journal's complete lines by point (read here, independently of the engine's reader)."""
    path = tmp_path / "out" / "rows.jsonl"
    rows: dict[int, dict] = {}
    for line in path.read_text(encoding="utf-8").splitlines(keepends=True) if path.exists() else []:
        if line.endswith("\n"):  # a killed client may leave a torn last line: not a row
            row = json.loads(line)
            rows[int(row["point"])] = row
    return rows


def _no_staging_left(tmp_path: Path) -> None:
    left = [p.name for p in tmp_path.rglob(".*") if p.name != ".pytest_cache"]
    assert left == [], f"staged or temporary files left: {left}"


# --- a point's timeout and an interrupted point (in-process) -------------------------------------------------


def test_an_interrupted_point_is_no_row_even_when_numba_wraps_the_interrupt() -> None:
    """SIGINT while the point spins in compiled code comes back as numba's SystemError most times;
    run_point must raise it (the point is not done), never return a "failed" row. 20 seeded times."""
    rng = random.Random(23)
    fn = functools.partial(toy_point, spin=30.0)
    toy_point({"mu": 0.0}, {}, None, lambda: None, spin=1e-3)  # compiled
    previous = signal.signal(signal.SIGALRM, signal.default_int_handler)
    try:
        for trial in range(20):
            signal.setitimer(signal.ITIMER_REAL, rng.uniform(0.02, 0.1))
            with pytest.raises(KeyboardInterrupt):
                row = run_point(fn, trial, {"mu": 0.5}, {}, None, None)
                pytest.fail(f"trial {trial}: the interrupt became a row: {row['status']} {row['reason']}")
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


@pytest.mark.parametrize(
    "executor, spin, work, timeout",
    [
        ("serial", 30.0, 0.0, 0.1),  # the hard timeout (SIGALRM) lands in compiled code, wrapped
        ("processes", 30.0, 0.0, 1.0),
        pytest.param("dask", 0.0, 30.0, 1.0, marks=pytest.mark.slow),  # cooperative: check() raises
    ],
)
def test_a_point_timeout_is_timeout_on_every_executor(tmp_path, executor, spin, work, timeout) -> None:
    toy_point({"mu": 0.0}, {}, None, lambda: None, spin=1e-3)  # compiled before a fork
    points = 12  # before: about a third of the serial timeouts came back "failed" (SystemError)
    grid = {"grid": {"start": 0.1, "stop": 0.9, "num": points}}
    spec = parse_spec({"sweep": {"name": "t"}, "parameters": {"mu": grid}})
    fn = functools.partial(toy_point, spin=spin, work=work)
    result = run_sweep(spec, tmp_path / "out", fn, executor, workers=2, point_timeout=timeout)
    reasons = [(r["status"], r["reason"]) for r in result.rows.values()]
    assert len(reasons) == points
    assert all(status == "timeout" for status, _ in reasons), reasons


# --- signals into sweeps at random times ----------------------------------------------------------------------


@pytest.mark.parametrize(
    "executor, seed",
    [("serial", 1), ("serial", 2), ("processes", 3), pytest.param("dask", 4, marks=pytest.mark.slow)],
)
def test_a_signal_at_a_random_time_stops_a_sweep_and_a_rerun_resumes(tmp_path, executor, seed) -> None:
    rng = random.Random(seed)
    signum = rng.choice([signal.SIGINT, signal.SIGTERM])
    process = _sweep(tmp_path, executor, 12, 0.4)
    wait_for(process, "stdout", "ready" if executor != "dask" else "row")  # Dask: once its cluster runs
    time.sleep(rng.uniform(0.2, 2.0))
    workers = descendants(process.pid)
    _, elapsed = finish(process, signum)
    assert elapsed < STOP_WITHIN, f"{executor}: {elapsed:.1f} s from {signal.Signals(signum).name} to the exit"
    assert wait_gone(workers, 2.0) == [], f"{executor}: processes left after the stop"
    done = _journal(tmp_path)
    assert all(r["status"] in _GOOD for r in done.values()), [(r["status"], r["reason"]) for r in done.values()]
    _no_staging_left(tmp_path)
    rerun = _sweep(tmp_path, executor, 12, 0.01)
    out, err = rerun.communicate(timeout=120)
    assert rerun.returncode == 0, err[-2000:]
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary == {"computed": 12 - len(done), "rows": 12}, (summary, len(done))


@pytest.mark.parametrize("executor", ["processes", pytest.param("dask", marks=pytest.mark.slow)])
def test_a_signal_with_long_points_in_flight_ends_the_client_and_its_workers(tmp_path, executor) -> None:
    process = _long_points(tmp_path, executor)
    workers = _running_workers(process)
    _, elapsed = finish(process, signal.SIGTERM, within=40.0)
    assert elapsed < STOP_WITHIN, f"{elapsed:.1f} s from SIGTERM to the exit"
    assert wait_gone(workers, 2.0) == [], "workers outlived their client"
    assert _journal(tmp_path) == {}


@pytest.mark.parametrize("executor", ["processes", pytest.param("dask", marks=pytest.mark.slow)])
def test_the_workers_of_a_killed_sweep_client_exit_and_a_rerun_resumes(tmp_path, executor) -> None:
    process = _long_points(tmp_path, executor)
    workers = _running_workers(process)
    process.kill()  # kill -9: no handler runs
    process.communicate(timeout=30)
    try:
        assert wait_gone(workers, STOP_WITHIN) == [], "workers outlived their killed client"
    finally:
        for pid in workers:  # never leave them to the machine
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
    rerun = _sweep(tmp_path, executor, 4, 0.01)
    out, err = rerun.communicate(timeout=120)
    assert rerun.returncode == 0, err[-2000:]
    assert json.loads(out.strip().splitlines()[-1]) == {"computed": 4, "rows": 4}


# --- signals into the other commands ----------------------------------------------------------------------------

_CALLBACK_SCRIPT = """
import ctypes, os, signal, sys, time
from biped_pin.app.cli.main import run_command


def inside_a_callback():  # like llvmlite's object-cache callback while numba compiles a kernel
    os.kill(os.getpid(), signal.SIGTERM)
    for _ in range(100000):  # the handler runs here: its exception is only printed, "ignored"
        pass


def command() -> int:
    callback = ctypes.CFUNCTYPE(None)(inside_a_callback)
    print("ready", flush=True)
    callback()
    end = time.monotonic() + 30.0  # compiling on, in Python code
    while time.monotonic() < end:
        pass
    return 0


sys.exit(run_command("compile", command))
"""


def test_a_signal_swallowed_by_a_ctypes_callback_still_stops_the_command(tmp_path) -> None:
    """The first compilation's trap, deterministic: the stop raised inside a ctypes callback is
    swallowed by ctypes; it must be delivered again (before: the command ran on, deaf to signals)."""
    script = tmp_path / "callback.py"
    script.write_text(_CALLBACK_SCRIPT)
    process = start([str(script)], tmp_path, cli=False)
    wait_for(process, "stdout", "ready")
    t0 = time.monotonic()
    try:
        _, err = process.communicate(timeout=20)
    except Exception:
        kill_session(process)
        raise
    assert time.monotonic() - t0 < STOP_WITHIN, "the swallowed stop was not delivered again"
    assert process.returncode == 128 + signal.SIGTERM, err
    assert err.strip().splitlines()[-1] == "biped-pin compile: stopped by SIGTERM", err
    assert "Exception ignored" not in err, err


@pytest.mark.parametrize(
    "argv, marker, window, seed",
    [
        (["simulate", "--steps", "1000", "--out", "out"], "simulating 1000 step(s)", 2.0, 5),
        (["optimize", "--out", "out", "--max-iter", "200"], "optimising the gait", 0.5, 6),  # done in ~1 s
        pytest.param(["reproduce", "--no-studies", "--out", "out"], "synthesis", 2.0, 7, marks=pytest.mark.slow),
    ],
)
def test_a_signal_at_a_random_time_stops_a_command_leaving_nothing(tmp_path, argv, marker, window, seed) -> None:
    """Warm caches; the signal at a seeded time within ``window`` seconds of the marker line."""
    rng = random.Random(seed)
    signum = rng.choice([signal.SIGINT, signal.SIGTERM])
    process = start(argv, tmp_path)
    wait_for(process, "stderr", marker)
    time.sleep(rng.uniform(0.0, window))
    assert process.poll() is None, "the command ended before the signal: the case did not happen"
    children = descendants(process.pid)
    _, elapsed = finish(process, signum)
    assert elapsed < STOP_WITHIN, f"{elapsed:.1f} s from {signal.Signals(signum).name} to the exit"
    assert wait_gone(children, 2.0) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == [], "partial or temporary output left behind"


@pytest.mark.slow
def test_a_signal_during_the_first_compilation_stops_the_command(tmp_path) -> None:
    """A cold numba cache (NUMBA_CACHE_DIR empty): SIGTERM at a seeded time while the kernels compile."""
    cache = tmp_path / "numba-cache"
    cache.mkdir()
    work = tmp_path / "work"
    work.mkdir()
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    process = start(["simulate", "--steps", "3", "--out", "out"], work, env=env)
    wait_for(process, "stderr", "simulating 3 step(s)")
    time.sleep(random.Random(8).uniform(1.0, 8.0))
    assert process.poll() is None, "compiled before the signal: the case did not happen"
    _, elapsed = finish(process, signal.SIGTERM, within=30.0)
    assert elapsed < STOP_WITHIN, f"{elapsed:.1f} s from SIGTERM to the exit"
    assert sorted(p.name for p in work.iterdir()) == [], "partial or temporary output left behind"


@pytest.mark.slow
def test_the_study_workers_of_a_killed_reproduce_exit(tmp_path) -> None:
    process = start(["reproduce", "--out", "out"], tmp_path)
    wait_for(process, "stderr", "studies:")
    time.sleep(1.0)
    workers = descendants(process.pid)
    assert workers, "no study worker found"
    process.kill()
    process.communicate(timeout=30)
    try:
        assert wait_gone(workers, STOP_WITHIN) == [], "study workers outlived their killed client"
    finally:
        for pid in workers:
            if alive(pid):
                os.kill(pid, signal.SIGKILL)


# --- a port that is not Dask ------------------------------------------------------------------------------------


def test_a_scheduler_port_that_is_not_dask_is_a_one_line_error_creating_nothing(tmp_path) -> None:
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen()
    accepted: list[socket.socket] = []
    threading.Thread(target=lambda: accepted.append(listener.accept()[0]), daemon=True).start()
    spec = Path(__file__).resolve().parents[1] / "scripts" / "sweep_example.toml"
    address = f"tcp://127.0.0.1:{listener.getsockname()[1]}"
    t0 = time.monotonic()
    process = start(["sweep", str(spec), "--scheduler", address, "--out", "out"], tmp_path)
    try:
        _, err = process.communicate(timeout=40)
    except Exception:
        kill_session(process)
        raise
    finally:
        listener.close()
        for conn in accepted:
            conn.close()
    assert time.monotonic() - t0 < 25.0  # 10 s of handshake, and the start of the command
    assert process.returncode == 1, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "no Dask scheduler answered" in lines[0] and address in lines[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == [], "the output folder was created"
