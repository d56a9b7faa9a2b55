"""A sweep's folder under faults: no NaN in its tables, torn and damaged journals, two clients,
a killed client, an edited or missing [base] design file.

The sweeps run :func:`biped_pin.studies.toy_point.toy_point` (closed form, milliseconds a point)
serially in this process, or in a subprocess where a client must die or hold the lock.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from biped_pin.app.cli.main import main
from biped_pin.errors import SweepFolderBusyError, SweepJournalError, SweepSpecError
from biped_pin.output import stamped_origin
from biped_pin.studies.engine import run_sweep
from biped_pin.studies.journal import LOCK_NAME
from biped_pin.studies.spec import parse_spec
from biped_pin.studies.toy_point import toy_point

#: 12 points; mu 1.2 is infeasible for the toy point (sum x^2 > 1), and fail_on=2 fails mu 2.0.
SPEC = {
    "sweep": {"name": "j"},
    "parameters": {"mu": {"values": [0.1, 0.5, 1.2, 2.0]}, "walking_rate": {"values": [0.1, 0.3, 0.6]}},
}
FAILING = functools.partial(toy_point, fail_on=2)

#: A NaN, Infinity or inf token as a CSV cell or a JSON value.
NON_FINITE = re.compile(r"(?i)(?<![a-z])(nan|-?inf(inity)?)(?![a-z])")


def _strict(path: Path) -> list[dict]:
    """Every journal line parsed as strict JSON (a NaN/Infinity token fails the test)."""

    def refuse(token: str) -> None:
        raise AssertionError(f"{path}: non-JSON token {token}")

    return [json.loads(line, parse_constant=refuse) for line in path.read_text(encoding="utf-8").splitlines()]


def _csv(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(ln for ln in path.read_text().splitlines() if not ln.startswith("#")))


def _design_file(tmp_path: Path) -> Path:
    from biped_pin.io.design_toml import design_to_toml
    from biped_pin.mechanism.design import paper_design

    path = tmp_path / "design.toml"
    path.write_text(design_to_toml(paper_design()))
    return path


def _done(tmp_path: Path, base: dict | None = None) -> tuple[object, Path]:
    spec = parse_spec({**SPEC, "base": base or {}})
    out = tmp_path / "out"
    run_sweep(spec, out, FAILING, "serial")
    return spec, out


def test_tables_of_failed_and_infeasible_points_hold_no_nan(tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    spec, out = _done(tmp_path)
    rows = _csv(out / "j.csv")
    assert {r["status"] for r in rows} == {"stable", "unstable", "infeasible", "failed"}
    text = (out / "j.csv").read_text()
    assert not NON_FINITE.search(text), NON_FINITE.search(text)
    failed = [r for r in rows if r["status"] == "failed"]
    assert failed and all(r["spectral_radius"] == "" and r["reason"].startswith("ValueError") for r in failed)
    table = pq.read_table(out / "rows.parquet").to_pydict()
    floats = [v for column in table.values() for v in column if isinstance(v, float)]
    assert floats and all(math.isfinite(v) for v in floats)
    assert table["spectral_radius"].count(None) == len(failed)
    lines = _strict(out / "rows.jsonl")
    assert len(lines) == spec.size() and all(r["reason"] for r in lines if r["status"] == "failed")
    assert all(r["spectral_radius"] is None for r in lines if r["status"] == "failed")
    assert stamped_origin((out / "sweep.json").read_bytes())[0] == "sweep"  # stamped like every JSON output
    # in memory a missing number is NaN again, on the first run and on a resume alike
    again = run_sweep(spec, out, FAILING, "serial")
    assert again.computed == 0
    assert all(math.isnan(r["spectral_radius"]) for r in again.rows.values() if r["status"] == "failed")


def test_an_old_journal_with_nan_tokens_and_an_unstamped_record_resume(tmp_path: Path) -> None:
    """A folder of the previous version (NaN tokens, sweep.json without stamp or inputs) resumes;
    its record is rewritten with the design's hash and the lines appended now are strict."""
    design = _design_file(tmp_path)
    spec, out = _done(tmp_path, {"design": str(design)})
    rows = _strict(out / "rows.jsonl")
    old = [{k: math.nan if v is None else v for k, v in r.items()} for r in rows[:-1]]  # the last one is lost
    (out / "rows.jsonl").write_text("".join(json.dumps(r) + "\n" for r in old))
    assert "NaN" in (out / "rows.jsonl").read_text()
    record = {"name": spec.name, "fingerprint": spec.fingerprint(), "points": spec.size(), "source": spec.source}
    (out / "sweep.json").write_text(json.dumps(record, indent=2) + "\n")
    resumed = run_sweep(spec, out, FAILING, "serial")
    assert resumed.computed == 1 and len(resumed.rows) == spec.size()
    appended = (out / "rows.jsonl").read_text().splitlines()[-1]  # the old lines keep their NaN tokens
    assert json.loads(appended)["point"] == rows[-1]["point"] and not NON_FINITE.search(appended)
    assert not NON_FINITE.search((out / "j.csv").read_text())
    now = json.loads((out / "sweep.json").read_text())
    assert stamped_origin((out / "sweep.json").read_bytes())[0] == "sweep"
    import hashlib

    assert now["inputs"]["design"]["sha256"] == hashlib.sha256(design.read_bytes()).hexdigest()
    assert run_sweep(spec, out, FAILING, "serial").computed == 0  # and it resumes again as recorded


def test_a_torn_last_line_is_cut_before_the_next_row_is_appended(tmp_path: Path) -> None:
    spec = parse_spec(SPEC)
    out = tmp_path / "out"

    def stop_after_four(done: int, *_: object) -> None:
        if done == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, out, FAILING, "serial", progress=stop_after_four)
    with open(out / "rows.jsonl", "a") as f:
        f.write('{"point": 7, "status": "sta')  # a client killed mid-write
    resumed = run_sweep(spec, out, FAILING, "serial")
    assert resumed.computed == spec.size() - 4
    lines = _strict(out / "rows.jsonl")  # every line is a row again
    assert sorted(r["point"] for r in lines) == list(range(spec.size()))


@pytest.mark.parametrize(
    ("line", "what"),
    [
        (b"garbage", "not JSON"),
        (b'{"point": 3, "status": "st', "not JSON"),
        (b"[1, 2]", "a JSON list, not a row"),
        (b'{"status": "stable"}', "integer 'point', got None"),
        (b'{"point": "3", "status": "stable"}', "integer 'point', got '3'"),
        (b'{"point": 99, "status": "stable"}', "point 99 is not one of the sweep's 12 points"),
        (b'{"point": 3}', "text 'status'"),
        (b'"\xff\xfe"', "not UTF-8"),
    ],
)
@pytest.mark.parametrize("where", [1, 12])
def test_a_journal_line_that_is_no_row_is_a_named_error(tmp_path: Path, line: bytes, what: str, where: int) -> None:
    spec, out = _done(tmp_path)
    lines = (out / "rows.jsonl").read_bytes().splitlines(keepends=True)
    lines.insert(where, line + b"\n")
    damaged = b"".join(lines)
    (out / "rows.jsonl").write_bytes(damaged)
    with pytest.raises(SweepJournalError) as info:
        run_sweep(spec, out, FAILING, "serial")
    message = str(info.value)
    assert f"rows.jsonl line {where + 1}: " in message and what in message and "\n" not in message, message
    assert info.value.line == where + 1
    assert (out / "rows.jsonl").read_bytes() == damaged  # left as it was
    assert not (out / LOCK_NAME).exists()  # the lock went with the error


def test_a_second_client_into_the_folder_is_refused_naming_the_first(tmp_path: Path) -> None:
    spec = parse_spec(SPEC)
    out = tmp_path / "out"
    refused: list[SweepFolderBusyError] = []

    def second_client(done: int, *_: object) -> None:
        if done == 2:
            with pytest.raises(SweepFolderBusyError) as info:
                run_sweep(spec, out, FAILING, "serial")
            refused.append(info.value)

    first = run_sweep(spec, out, FAILING, "serial", progress=second_client)
    assert len(first.rows) == spec.size() and len(refused) == 1
    message = str(refused[0])
    assert f"pid {os.getpid()})" in message and "choose another --out" in message and "\n" not in message
    assert refused[0].pid == os.getpid()
    assert len(_strict(out / "rows.jsonl")) == spec.size()  # one line per point: nobody else wrote
    assert not (out / LOCK_NAME).exists()


def _python(code: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", code, *args], stdout=subprocess.PIPE, text=True, start_new_session=True
    )


def _wait_for(predicate, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.02)


def test_a_lock_held_by_another_process_is_refused_and_freed_when_it_dies(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    code = "import sys, time\nfrom biped_pin.studies.journal import FolderLock\nFolderLock(sys.argv[1]).acquire()\n"
    holder = _python(code + "print('locked', flush=True)\ntime.sleep(60)\n", str(out))
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        spec = parse_spec(SPEC)
        with pytest.raises(SweepFolderBusyError, match=rf"in use by another sweep client \(pid {holder.pid}\)"):
            run_sweep(spec, out, FAILING, "serial")
        assert not (out / "sweep.json").exists()  # refused before anything was written
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(holder.pid, signal.SIGKILL)
        holder.wait(10)
    assert (out / LOCK_NAME).exists()  # left by the killed holder, and taken over
    assert len(run_sweep(spec, out, FAILING, "serial").rows) == spec.size()


_CLIENT = """
import functools, json, sys
from biped_pin.studies.engine import run_sweep
from biped_pin.studies.spec import parse_spec
from biped_pin.studies.toy_point import toy_point
spec = parse_spec(json.loads(sys.argv[1]))
run_sweep(spec, sys.argv[2], functools.partial(toy_point, work=0.4, log_dir=sys.argv[3]), "processes", workers=2)
"""


def _lock_descriptors(pid: int, lock: Path) -> list[str]:
    fds = Path(f"/proc/{pid}/fd")
    found = []
    for fd in fds.iterdir():
        try:
            if os.readlink(fd) == str(lock):
                found.append(fd.name)
        except OSError:  # closed meanwhile
            pass
    return found


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="reads /proc")
def test_a_killed_client_with_forked_workers_leaves_a_folder_that_resumes(tmp_path: Path) -> None:
    """kill -9 of a client whose forked workers live on: they never held its lock, so a new
    client resumes at once, recomputing no finished point."""
    out, log = tmp_path / "out", tmp_path / "log"
    log.mkdir()
    client = _python(_CLIENT, json.dumps(SPEC), str(out), str(log))
    try:
        _wait_for(lambda: len(list(log.iterdir())) >= 2, 60.0, "both workers to start points")
        lock = (out / LOCK_NAME).resolve()
        workers = {int(p.name.split("-")[0]) for p in log.iterdir()}
        assert _lock_descriptors(client.pid, lock)  # the client holds it ...
        assert not any(_lock_descriptors(w, lock) for w in workers)  # ... its forked workers do not
        _wait_for(lambda: (out / "rows.jsonl").exists(), 60.0, "a first row")
        os.kill(client.pid, signal.SIGKILL)
        client.wait(10)
        complete = (out / "rows.jsonl").read_text().split("\n")[:-1]  # a line torn by the kill is recomputed
        done = {json.loads(line)["point"] for line in complete}
        spec = parse_spec(SPEC)
        resumed = run_sweep(spec, out, toy_point, "serial")  # the client's point function, without the work
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(client.pid, signal.SIGKILL)  # the orphaned workers
    assert resumed.computed == spec.size() - len(done) and len(resumed.rows) == spec.size()
    assert sorted(r["point"] for r in _strict(out / "rows.jsonl")) == list(range(spec.size()))


def test_a_design_file_edited_between_runs_is_refused(tmp_path: Path) -> None:
    design = _design_file(tmp_path)
    spec, out = _done(tmp_path, {"design": str(design)})
    original = design.read_text()
    design.write_text(original.replace("gravity = 9.81", "gravity = 9.8"))
    journal = (out / "rows.jsonl").read_bytes()
    with pytest.raises(SweepSpecError, match="design file .*design.toml changed since") as info:
        run_sweep(spec, out, FAILING, "serial")
    assert "restore the file, or choose another --out" in str(info.value) and "\n" not in str(info.value)
    assert (out / "rows.jsonl").read_bytes() == journal
    design.write_text(original)
    assert run_sweep(spec, out, FAILING, "serial").computed == 0


@pytest.mark.parametrize(("content", "what"), [(None, "cannot read design file"), ("x = 1\n", "unknown key")])
def test_a_missing_or_broken_design_file_is_an_error_before_the_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str | None, what: str
) -> None:
    design = tmp_path / "design.toml"
    if content is not None:
        design.write_text(content)
    spec = parse_spec({**SPEC, "base": {"design": str(design)}})
    with pytest.raises(SweepSpecError, match=f"base\\] design: .*design.toml: .*{what}"):
        run_sweep(spec, tmp_path / "out", FAILING, "serial")
    assert not (tmp_path / "out").exists()
    spec_file = tmp_path / "spec.toml"
    spec_file.write_text('[base]\ndesign = "design.toml"\n[parameters.mu]\nvalues = [0.5]\n')
    assert main(["-q", "sweep", str(spec_file), "--out", str(tmp_path / "cli"), "--serial"]) == 1
    err = capsys.readouterr().err.strip()
    assert what in err and "\n" not in err
    assert not (tmp_path / "cli").exists()
