"""Staging and temporary folders of a killed run are removed by the next run (biped_pin.scratch)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys

import pytest

from biped_pin import scratch
from biped_pin.output import StagedDirectory, write_text_atomic
from tests.process_helpers import kill_session, start, wait_for


def _dead_pid() -> int:
    """The id of a process that has ended (and been reaped)."""
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait(timeout=30)
    return child.pid


HOST = socket.gethostname()


def _fake_staging(parent, name: str, marker: str | None):
    folder = parent / name
    folder.mkdir()
    (folder / "half_written.csv").write_text("t,q\n")
    if marker is not None:
        (folder / scratch.OWNER_FILE).write_text(marker)
    return folder


def test_the_next_write_removes_only_staging_folders_of_dead_runs(tmp_path) -> None:
    me = os.getpid()
    dead = _fake_staging(tmp_path, ".out.deadrun1", f"{_dead_pid()} 1 {HOST}\n")
    reused = _fake_staging(tmp_path, ".out.reused01", f"{me} 1 {HOST}\n")  # my pid, another start: reused
    alive = _fake_staging(tmp_path, ".out.aliverun", f"{me} {scratch.process_start_time(me)} {HOST}\n")
    foreign = _fake_staging(tmp_path, ".out.nomarker", None)
    garbled = _fake_staging(tmp_path, ".out.garbled", "not a marker\n")
    elsewhere = _fake_staging(tmp_path, ".out.otherhost", f"{_dead_pid()} 1 {HOST}-another-host\n")
    other = _fake_staging(tmp_path, ".other.deadrun", f"{_dead_pid()} 1 {HOST}\n")  # another destination's
    with StagedDirectory(tmp_path / "out") as stage:
        write_text_atomic(stage.path / "a.txt", "a\n")
    assert not dead.exists() and not reused.exists()
    assert all(p.exists() for p in (alive, foreign, garbled, elsewhere, other))
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["a.txt"], "the owner marker was moved in"


def test_an_owned_temporary_folder_names_its_owner_and_goes_away(tmp_path) -> None:
    stale = _fake_staging(tmp_path, "biped_pin_studies_old", f"{_dead_pid()} 1 {HOST}\n")
    with scratch.owned_folder("biped_pin_studies_", tmp_path) as folder:
        assert not stale.exists()
        pid, start_time, host = (folder / scratch.OWNER_FILE).read_text().split()
        assert int(pid) == os.getpid() and start_time == scratch.process_start_time(os.getpid()) and host == HOST
        assert scratch.owner_alive(int(pid), start_time)
    assert not folder.exists()


@pytest.mark.slow
def test_kill_9_during_simulate_then_a_second_run_leaves_no_staging_folder(tmp_path) -> None:
    process = start(["simulate", "--steps", "1000", "--out", "D"], tmp_path)
    try:
        wait_for(process, "stderr", "simulating 1000 step(s)")  # the staging folder exists by now
        assert process.poll() is None, "simulate ended before the kill: the case did not happen"
    finally:
        kill_session(process)
        process.communicate(timeout=30)
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".D.")], "no staging folder to clean"
    done = subprocess.run(
        [sys.executable, "-m", "biped_pin.app.cli.main", "simulate", "--steps", "2", "--out", "D"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        stdin=subprocess.DEVNULL,
    )
    assert done.returncode == 0, done.stderr
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".D.")] == []
    assert scratch.OWNER_FILE not in {p.name for p in (tmp_path / "D").iterdir()}
