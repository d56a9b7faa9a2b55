"""The sweep engine: spec checks, warm-start schedule, executors agree, faults, resume.

The execution tests run on :func:`biped_pin.studies.toy_point.toy_point` (closed form, a few
ms per point); one slow test runs real gait points through the CLI. Dask runs on a
``distributed.LocalCluster`` bound to 127.0.0.1.
"""

from __future__ import annotations

import csv
import functools
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from biped_pin.app.cli.main import main
from biped_pin.errors import SchedulerError, SweepSpecError
from biped_pin.studies.engine import run_sweep
from biped_pin.studies.schedule import NearestSolved, levels, scaled_coordinates
from biped_pin.studies.spec import parse_spec
from biped_pin.studies.speed_band import limit_of, speed_band
from biped_pin.studies.table import RUN_COLUMNS
from biped_pin.studies.toy_point import toy_point

#: A 4 x 3 grid crossed with 2 seeded random samples: 24 points.
TOY_SPEC = {
    "sweep": {"name": "toy", "seed": 7, "samples": 2},
    "parameters": {
        "mu": {"grid": {"start": 0.1, "stop": 0.9, "num": 4}},
        "walking_rate": {"values": [0.1, 0.5, 0.8]},
        "steps_per_s": {"random": {"low": 0.1, "high": 0.5}},
    },
}


def _same_rows(a: dict, b: dict) -> None:
    assert sorted(a) == sorted(b)
    for i in a:
        for col, va in a[i].items():
            if col in RUN_COLUMNS:
                continue
            vb = b[i][col]
            if isinstance(va, float) and isinstance(vb, float):
                assert (math.isnan(va) and math.isnan(vb)) or va == pytest.approx(vb, rel=1e-12, abs=1e-12), (i, col)
            else:
                assert va == vb, (i, col, va, vb)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"parameters": {"speed": {"values": [1.0]}}}, "parameters.speed: unknown parameter"),
        ({"parameters": {"mu": {"grid": {"start": 0.7, "stop": 0.3, "num": 3}}}}, "empty or inverted range"),
        ({"parameters": {"mu": {"values": []}}}, "non-empty list"),
        ({"parameters": {"mu": {"grid": {"start": 0.7, "stop": 0.3, "num": 1}}}}, "empty or inverted range"),
        ({"parameters": {"mu": {"grid": {"start": 0.5, "stop": 0.5, "num": 4}}}}, "empty or inverted range"),
        ({"parameters": {"mu": {"random": {"low": 0.5, "high": 0.5}}}, "sweep": {"samples": 3}}, "inverted range"),
        ({"parameters": {"mu": {"random": {"low": 0.1, "high": 0.5}}}}, "need [sweep] samples"),
        ({"parameters": {"mu": {"values": [0.5]}}, "base": {"speed": 1.0}}, "base.speed: unknown setting"),
        ({"parameters": {"rotor_inertia": {"values": [0.01, -0.002]}}}, "outside the accepted range [0, 1] kg m^2"),
        ({}, "no [parameters.NAME] table"),
        ({"parameters": {"walking_rate": {"values": [0.4, -0.1]}}}, "-0.1 is outside the accepted range [0.001, 10]"),
        ({"parameters": {"geometry.femur_length": {"grid": {"start": 0.0, "stop": 0.3, "num": 3}}}}, "[0.001, 10] m"),
    ],
)
def test_bad_specs_are_one_line_errors(data: dict, message: str) -> None:
    with pytest.raises(SweepSpecError, match=None) as info:
        parse_spec(data)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_grid_over_max_points_is_refused() -> None:
    data = {"parameters": {"mu": {"grid": {"start": 0.1, "stop": 1.0, "num": 101}}}}
    with pytest.raises(SweepSpecError, match="num = 101 is more than --max-points 100"):
        parse_spec(data, max_points=100)
    assert parse_spec(data, max_points=101).size() == 101
    product = {"parameters": {"mu": {"values": [0.1, 0.2, 0.3]}, "walking_rate": {"values": [0.4, 0.5]}}}
    with pytest.raises(SweepSpecError, match="6 points is more than --max-points 5"):
        parse_spec(product, max_points=5)
    huge = {"parameters": {"mu": {"grid": {"start": 0.1, "stop": 1.0, "num": 10**12}}}}
    with pytest.raises(SweepSpecError, match="grid.num = 1000000000000 is more than --max-points 100"):
        parse_spec(huge, max_points=100)  # refused before a 10**12-value grid is built


def test_points_are_the_product_and_the_samples_are_seeded() -> None:
    spec = parse_spec(TOY_SPEC)
    points = spec.points()
    assert len(points) == spec.size() == 24
    assert sorted({p["mu"] for p in points}) == pytest.approx([0.1, 0.1 + 0.8 / 3, 0.9 - 0.8 / 3, 0.9])
    again = parse_spec(TOY_SPEC).points()
    assert points == again  # same seed, same samples
    other = parse_spec({**TOY_SPEC, "sweep": {"name": "toy", "seed": 8, "samples": 2}}).points()
    assert [p["steps_per_s"] for p in points] != [p["steps_per_s"] for p in other]
    assert all(0.1 <= p["steps_per_s"] <= 0.5 for p in points)


def test_levels_and_the_nearest_solved_coarser_point() -> None:
    points = [{"mu": float(v)} for v in range(9)]
    assert levels(points) == (1, 3, 2, 3, 0, 3, 2, 3, 1)  # middle, ends, then bisection
    nearest = NearestSolved(scaled_coordinates(points), [0, 4])  # the solved ones
    assert [nearest(i) for i in (1, 3, 5, 8)] == [0, 4, 4, 4]
    assert NearestSolved(scaled_coordinates(points), [])(3) is None


def test_local_cluster_gives_the_serial_rows(tmp_path: Path) -> None:
    spec = parse_spec(TOY_SPEC)
    fn = functools.partial(toy_point, work=0.01)
    warmed: list[str] = []  # the warm-up runs in this process before any local worker starts

    def warmup(label: str):
        return lambda base: warmed.append(label)

    serial = run_sweep(spec, tmp_path / "serial", fn, executor="serial", warmup=warmup("serial"))
    dask = run_sweep(spec, tmp_path / "dask", fn, executor="dask", workers=2, warmup=warmup("dask"))
    assert len({r["worker"] for r in dask.rows.values()}) == 2  # both workers took points
    assert sum(bool(r["warm_from"]) for r in serial.rows.values()) == 23  # all but the root warm-started
    _same_rows(serial.rows, dask.rows)
    pool = run_sweep(spec, tmp_path / "pool", fn, executor="processes", workers=2, warmup=warmup("pool"))
    _same_rows(serial.rows, pool.rows)
    # a local cluster's spawned workers find the warmed kernels in numba's cache; serial needs none
    assert warmed == ["dask", "pool"]


@pytest.mark.parametrize("executor", ["dask", "processes"])
def test_a_worker_killed_mid_sweep_has_its_point_rerun(tmp_path: Path, executor: str) -> None:
    spec = parse_spec(TOY_SPEC)
    marker = tmp_path / "died"
    fn = functools.partial(toy_point, work=0.01, die_once=str(marker))
    result = run_sweep(spec, tmp_path / "out", fn, executor=executor, workers=2)
    assert marker.exists()  # a worker process did die
    assert len(result.rows) == 24
    assert not [r for r in result.rows.values() if r["status"] in ("failed", "worker died")]
    reference = run_sweep(spec, tmp_path / "ref", functools.partial(toy_point), executor="serial")
    _same_rows(reference.rows, result.rows)


def test_interrupted_sweep_resumes_without_recomputing(tmp_path: Path) -> None:
    spec = parse_spec(TOY_SPEC)
    log1, log2 = tmp_path / "log1", tmp_path / "log2"
    log1.mkdir()
    log2.mkdir()

    def stop_after_five(done: int, *_: object) -> None:
        if done == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(
            spec, tmp_path / "out", functools.partial(toy_point, log_dir=str(log1)), "serial", progress=stop_after_five
        )
    csv_lines = [ln for ln in (tmp_path / "out" / "toy.csv").read_text().splitlines() if not ln.startswith("#")]
    assert len(csv_lines) == 1 + 5  # the finished points are on disk
    import pyarrow.parquet as pq

    assert pq.read_table(tmp_path / "out" / "rows.parquet").num_rows == 5  # the Parquet file too
    resumed = run_sweep(spec, tmp_path / "out", functools.partial(toy_point, log_dir=str(log2)), "serial")
    assert resumed.computed == 19 and len(resumed.rows) == 24
    first = {json.dumps(json.loads(p.read_text()), sort_keys=True) for p in log1.iterdir()}
    second = {json.dumps(json.loads(p.read_text()), sort_keys=True) for p in log2.iterdir()}
    assert len(first) == 5 and len(second) == 19 and not first & second
    _same_rows(run_sweep(spec, tmp_path / "ref", toy_point, "serial").rows, resumed.rows)
    again = run_sweep(spec, tmp_path / "out", toy_point, "serial")
    assert again.computed == 0


def test_failures_and_timeouts_are_rows(tmp_path: Path) -> None:
    spec = parse_spec({"sweep": {"name": "f"}, "parameters": {"mu": {"values": [0.5, 1.0, 2.0]}}})
    result = run_sweep(spec, tmp_path / "a", functools.partial(toy_point, fail_on=2), "serial")
    assert result.rows[2]["status"] == "failed" and "ValueError: toy failure at 2.0" in result.rows[2]["reason"]
    assert result.rows[0]["status"] == "stable"
    slow = run_sweep(spec, tmp_path / "b", functools.partial(toy_point, work=30.0), "serial", point_timeout=0.2)
    assert [r["status"] for r in slow.rows.values()] == ["timeout"] * 3
    assert all(r["elapsed_s"] < 5.0 for r in slow.rows.values())


def test_other_spec_in_the_folder_and_unreachable_scheduler(tmp_path: Path) -> None:
    spec = parse_spec(TOY_SPEC)
    run_sweep(spec, tmp_path / "out", toy_point, "serial")
    other = parse_spec({"parameters": {"mu": {"values": [0.1]}}})
    with pytest.raises(SweepSpecError, match="holds the rows of another sweep"):
        run_sweep(other, tmp_path / "out", toy_point, "serial")
    with pytest.raises(SchedulerError, match="cannot reach the Dask scheduler at tcp://127.0.0.1:9"):
        run_sweep(other, tmp_path / "new", toy_point, "dask", scheduler="tcp://127.0.0.1:9")
    assert not (tmp_path / "new").exists()  # refused before any work


def test_cli_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = tmp_path / "s.toml"
    spec.write_text("[parameters.walking_rate]\ngrid = { start = 0.6, stop = 0.4, num = 3 }\n")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "inverted range" in err
    spec.write_text("[parameters.walking_rate]\nvalues = [0.5]\n")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:9"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "cannot reach the Dask scheduler" in err
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--scheduler", "127.0.0.1:8786"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "expected tcp://HOST:PORT" in err
    spec.write_text("[parameters.leg_length]\nvalues = [0.5]\n")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "parameters.leg_length: unknown parameter" in err
    spec.write_text("[parameters.mu]\ngrid = { start = 0.3, stop = 0.9, num = 20 }\n")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--max-points", "10"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "more than --max-points 10" in err
    assert not (tmp_path / "o").exists()  # nothing was started


@pytest.mark.slow
def test_small_real_sweep_through_the_cli(tmp_path: Path) -> None:
    """One real point (masses optimised, 10 SLSQP iterations; a few seconds with the kernel): row, CSV, figure.

    The warm-start chain is checked on the toy point (test_local_cluster_gives_the_serial_rows).
    """
    spec = tmp_path / "real.toml"
    spec.write_text(
        '[sweep]\nname = "real"\n[base]\nmasses = "free"\nmax_iter = 10\n[parameters.walking_rate]\nvalues = [0.49]\n'
    )
    out = tmp_path / "out"
    assert main(["-q", "sweep", str(spec), "--out", str(out), "--serial"]) == 0
    lines = [ln for ln in (out / "real.csv").read_text().splitlines() if not ln.startswith("#")]
    rows = list(csv.DictReader(lines))
    assert [float(r["walking_rate"]) for r in rows] == [0.49]
    assert (out / "real.png").stat().st_size > 10_000
    assert rows[0]["warm_from"] == ""  # the root of the warm-start tree
    for r in rows:
        assert r["status"] in ("stable", "unstable", "infeasible"), r["reason"]
        if r["status"] == "stable":
            # the row's own numbers must satisfy what "stable" claims (EQ1 measured on the orbit, IN1)
            assert float(r["spectral_radius"]) < 1.0
            assert float(r["max_friction_ratio"]) <= 0.65 + 1e-6
            assert float(r["walking_rate_mps"]) == pytest.approx(float(r["walking_rate"]), abs=2e-3)
        else:
            assert r["reason"]
    assert any(r["status"] == "stable" for r in rows)


def test_speed_band_ends_by_bisection_match_the_closed_form() -> None:
    """Toy point over (mu, walking_rate) with mu = 0.5: stable iff mu^2 + v^2 <= 1 and mu + v < 1,
    so the band is (-sqrt(0.75), 0.5): the lower end is infeasible, the upper one unstable."""
    start, lower, upper = speed_band(toy_point, {}, 0.0, -2.0, 2.0, tol=0.01, params={"mu": 0.5})
    assert start["status"] == "stable"
    assert lower.failing_rate <= -math.sqrt(0.75) <= lower.stable_rate
    assert lower.rate == pytest.approx(-math.sqrt(0.75), abs=0.01)
    assert upper.stable_rate < 0.5 <= upper.failing_rate
    assert upper.rate == pytest.approx(0.5, abs=0.01)
    assert upper.limit.startswith("instability") and lower.row["status"] == "infeasible"
    assert limit_of({"status": "infeasible", "reason": "infeasible: friction by 0.1, power by 2"}) == "friction (IN1)"
    slip = "no full-order fixed point: the step from z = [1 2 3] failed: CG3: |F_T / F_N| exceeded mu"
    assert limit_of({"status": "unstable", "reason": slip}).startswith("friction (CG3")
    wide = speed_band(toy_point, {}, 0.0, -0.5, 0.4, params={"mu": 0.5})[2]
    assert wide.failing_rate is None and wide.rate == 0.4


def test_figures_of_one_and_two_parameters(tmp_path: Path) -> None:
    from biped_pin.app.sweep_figure import plot_sweep

    spec = parse_spec(
        {"sweep": {"name": "m"}, "parameters": TOY_SPEC["parameters"] | {"steps_per_s": {"values": [0.1]}}}
    )
    rows = list(run_sweep(spec, tmp_path / "out", toy_point, "serial").rows.values())
    two = plot_sweep(rows, ["mu", "walking_rate"], tmp_path / "map.png", marks=[(0.5, 0.5, "here")])
    one = plot_sweep([r for r in rows if r["walking_rate"] == 0.5], ["mu"], tmp_path / "line.png")
    for path in (one, two):
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000
    table = (tmp_path / "out" / "m.csv").read_text().splitlines()
    assert table[0].startswith("# generated by biped_pin") and len(list(csv.DictReader(table[1:]))) == 12


def test_a_fixed_mass_point_keeps_its_masses_when_warm_started() -> None:
    """A neighbour's solution carries its own masses: only its h_d and thetadot^- may be reused."""
    from biped_pin.studies.gait_point import gait_point

    warm = (0.33, 0.2, 0.05, 0.3, 0.6, -2.0)  # (m_m, m_9, crank_progress x3, thetadot^-) of another point
    row = gait_point({"femur_mass": 1.1, "tibia_mass": 0.468}, {"max_iter": 1}, warm, lambda: None)
    assert row["femur_mass_kg"] == pytest.approx(1.1, abs=1e-12)
    assert row["tibia_mass_kg"] == pytest.approx(0.468, abs=1e-12)


def test_a_users_files_in_the_folder_are_refused_and_left_untouched(tmp_path: Path) -> None:
    spec = parse_spec(TOY_SPEC)
    users_files = (("sweep.json", "my notes, not JSON\n"), ("sweep.json", '["a", "list"]\n'), ("rows.jsonl", "x\n"))
    for name, text in users_files:
        out = tmp_path / f"{name}-{len(text)}"
        out.mkdir()
        (out / name).write_text(text)
        with pytest.raises(SweepSpecError, match="choose another --out"):
            run_sweep(spec, out, toy_point, "serial")
        assert (out / name).read_text() == text
        assert sorted(p.name for p in out.iterdir()) == [name]


def _csv_rows(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(ln for ln in path.read_text().splitlines() if not ln.startswith("#")))


def test_parquet_has_the_csv_columns_types_and_values(tmp_path: Path) -> None:
    """rows.parquet read back with pyarrow equals the CSV parsed here (floats exactly: the CSV
    writes repr(float), which round-trips, so no tolerance is needed), and a resumed sweep
    rewrites it (its stamp verifies)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from biped_pin.output import stamped_origin

    spec = parse_spec(TOY_SPEC)
    out = tmp_path / "out"
    run_sweep(spec, out, functools.partial(toy_point, fail_on=1), "serial")
    table = pq.read_table(out / "rows.parquet")
    text = _csv_rows(out / "toy.csv")
    assert table.column_names == list(text[0]) and table.num_rows == len(text) == 24
    expected = {"point": pa.int64(), "attempts": pa.int64(), "feasible": pa.bool_(), "stable": pa.bool_()}
    expected |= dict.fromkeys(("status", "reason", "warm_from", "solution", "worker"), pa.string())
    for name in table.column_names:
        assert table.schema.field(name).type == expected.get(name, pa.float64()), name
    parse = {pa.int64(): int, pa.bool_(): lambda s: {"True": True, "False": False}[s], pa.float64(): float}
    for name in table.column_names:
        kind = table.schema.field(name).type
        for got, cell in zip(table.column(name).to_pylist(), (r[name] for r in text), strict=True):
            if kind == pa.string():
                assert got == cell, name
            elif cell == "":  # a missing number: an empty cell, a null
                assert got is None and kind == pa.float64(), name
            else:
                assert got == parse[kind](cell), (name, got, cell)
    assert {r["status"] for r in text} >= {"failed", "stable"}  # missing numbers and numbers both covered
    assert stamped_origin((out / "rows.parquet").read_bytes())[0] == "sweep"
    data = bytearray((out / "rows.parquet").read_bytes())
    data[10] ^= 0xFF  # an edited file is no longer biped_pin's: never replaced without force
    assert stamped_origin(bytes(data)) is None
    run_sweep(spec, out, toy_point, "serial")  # resumed: nothing computed, both tables rewritten
    assert pq.read_table(out / "rows.parquet").num_rows == 24


def test_without_pyarrow_only_the_csv_is_written(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from biped_pin.studies import table

    monkeypatch.setattr(table, "parquet_available", lambda: False)
    run_sweep(parse_spec(TOY_SPEC), tmp_path / "out", toy_point, "serial")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["rows.jsonl", "sweep.json", "toy.csv"]
    assert len(_csv_rows(tmp_path / "out" / "toy.csv")) == 24


_FORK_SCRIPT = """
import json, os, sys
from biped_pin.studies.engine import run_sweep
from biped_pin.studies.executors import start_method
from biped_pin.studies.spec import parse_spec

WARM = {}


def warm(base):
    WARM["pid"] = os.getpid()


def point(params, base, warm_start, check):
    return {"status": "stable", "reason": str(WARM.get("pid", "cold"))}


def broken(base):
    raise RuntimeError("a warm-up that fails")


spec = parse_spec({"sweep": {"name": "w"}, "parameters": {"mu": {"values": [0.2, 0.4, 0.6, 0.8]}}})
before = start_method()
a = run_sweep(spec, sys.argv[1] + "/a", point, "processes", workers=2, warmup=warm)
after = start_method()  # the first pool was joined: the second sweep forks again
b = run_sweep(spec, sys.argv[1] + "/b", point, "processes", workers=2, warmup=broken)
print(json.dumps({"pid": os.getpid(), "methods": [before, after], "a": list(a.rows.values()),
                  "b": [r["status"] for r in b.rows.values()]}))
"""


@pytest.mark.skipif(sys.platform == "win32", reason="Windows has no fork: its workers are spawned (checked above)")
def test_forked_workers_start_from_the_warmed_parent(tmp_path: Path) -> None:
    """In a fresh single-threaded process the pool forks after warmup(base): every worker sees what
    the warm-up loaded in the parent; a warm-up that raises does not stop the sweep."""
    script = tmp_path / "fork_check.py"
    script.write_text(_FORK_SCRIPT)
    done = subprocess.run([sys.executable, str(script), str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["methods"] == ["fork", "fork"]
    rows = out["a"]
    assert [r["reason"] for r in rows] == [str(out["pid"])] * 4  # the parent's warm state, in the workers
    workers = {r["worker"].rsplit(":", 1)[1] for r in rows}
    assert str(out["pid"]) not in workers and len(workers) >= 1  # computed in child processes
    assert all(r["peak_rss_mb"] > 1.0 for r in rows)
    assert out["b"] == ["stable"] * 4


def test_settled_parents_are_the_parents_whatever_the_pending_points_give() -> None:
    """Brute force: for every way the pending coarser points may end (solved or not), the
    nearest solved coarser point is the settled parent; and on a grid some parents do settle."""
    import itertools

    import numpy as np

    from biped_pin.studies.schedule import settled_parents

    spec = parse_spec(
        {
            "parameters": {
                "mu": {"grid": {"start": 0.1, "stop": 0.9, "num": 9}},
                "walking_rate": {"grid": {"start": 0.2, "stop": 0.6, "num": 5}},
            }
        }
    )
    points = spec.points()
    level, scaled = levels(points), scaled_coordinates(points)
    rng = np.random.default_rng(3)
    settled_any = 0
    for lev in (1, 2, 3):
        coarser = [i for i in range(len(points)) if level[i] < lev]
        nxt = [i for i in range(len(points)) if level[i] == lev]
        for _ in range(20):
            pending = sorted(rng.choice(coarser, size=min(3, len(coarser) - 1), replace=False).tolist())
            done = [i for i in coarser if i not in pending]
            solved = sorted(i for i in done if rng.random() < 0.8)
            settled = settled_parents(scaled, nxt, solved, pending)
            settled_any += len(settled)
            for outcome in itertools.product((False, True), repeat=len(pending)):
                final = sorted(solved + [p for p, ok in zip(pending, outcome, strict=True) if ok])
                nearest = NearestSolved(scaled, final)
                for i, parent in settled.items():
                    assert nearest(i) == parent, (lev, i, parent, final)
    assert settled_any > 50  # not vacuous: many points may start before their level


_SIGNATURES_SCRIPT = """
import json, numba
from biped_pin.walking import kernel, kernel_step, kernel_sensitivity
def signatures():
    return {f"{m.__name__}.{n}": len(getattr(m, n).signatures) for m in (kernel, kernel_step, kernel_sensitivity)
            for n in dir(m) if isinstance(getattr(m, n), numba.core.registry.CPUDispatcher)}
from biped_pin.studies.gait_point import gait_point
from biped_pin.studies.gait_warmup import warm_gait_point
warm_gait_point({"masses": "fixed"})
before = signatures()
row = gait_point({"femur_mass": 0.329213815951631, "tibia_mass": 0.2}, {"masses": "fixed", "max_iter": 10}, None,
                 lambda: None)
print(json.dumps({"status": row["status"], "before": before, "after": signatures()}))
"""


def test_the_warm_up_compiles_every_kernel_signature_a_certified_point_uses():
    """After the warm-up, a point that is optimised and certified (gradients and the full-order
    return map's Jacobian) needs no new numba signature: forked workers never compile, so two of
    them never write numba's on-disk cache at once (numba#4807: not safe for concurrent writers)."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", _SIGNATURES_SCRIPT], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["status"] == "stable"  # the point went through the verification
    assert out["after"] == out["before"]
