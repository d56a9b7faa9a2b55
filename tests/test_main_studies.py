"""The main job's studies: plumbing on the analytic toy point, and one real main job (slow).

The toy point (:func:`biped_pin.studies.toy_point.toy_point`) is stable where sum(x^2) <= 1 and
sum(x) < 1 over its parameters, so its bands have known edges: walking_rate alone is stable in
(-1, 1); with femur_mass = tibia_mass = 0.1 also fixed, in [-sqrt(0.98), 0.8).
"""

from __future__ import annotations

import dataclasses
import json
import math

import pytest
from _docs_blocks import assert_blocks_in_sync

from biped_pin.app.main_studies import PendingStudies, StudyPlan, log_grid
from biped_pin.app.report import report_html, report_markdown
from biped_pin.app.study_figures import STUDY_FIGURES, write_study_figures
from biped_pin.app.study_pool import PointPool
from biped_pin.studies.toy_point import toy_point

TOL = 0.01
PLAN = StudyPlan(
    base={},
    rate=0.0,
    solution=(0.1, 0.1, 0.5, 1.0),  # the warm start; the toy's cost adds 1e-3 sum(warm)
    bounds=(-2.0, 2.0),
    tol=TOL,
    motors=((0.0, 0.0), (0.3, 0.3), (0.6, 0.5)),
    femur_grid=log_grid((0.2, 0.8), 2),
    tibia_grid=log_grid((0.2, 0.8), 2),
    marked={"paper": (0.9, 0.6), "optimised": (0.1, 0.1)},
)


@pytest.fixture(scope="module")
def toy_studies():
    pool = PointPool(toy_point, workers=0)
    try:
        return PendingStudies(pool, PLAN, clock=iter(range(100)).__next__).collect(design_stable=True)
    finally:
        pool.close()


def test_log_grid_is_log_spaced_with_both_ends():
    assert log_grid((0.2, 2.0), 3) == pytest.approx((0.2, math.sqrt(0.4), 2.0), rel=1e-12)


def test_bisection_finds_the_known_edges_of_both_bands_to_the_tolerance(toy_studies):
    fixed, free = toy_studies.bands
    assert fixed.masses == "fixed" and free.masses == "optimised"
    for band, low, high in ((fixed, -math.sqrt(0.98), 0.8), (free, -1.0, 1.0)):
        assert abs(band.lower.rate - low) <= TOL and abs(band.upper.rate - high) <= TOL
        assert band.lower.failing_rate <= low <= band.lower.stable_rate  # the edge is bracketed
        assert band.upper.stable_rate <= high <= band.upper.failing_rate
    # what ends the band: past the fixed band's upper edge sum(x) >= 1 (unstable), below the lower
    # edges r2 > 1 (infeasible)
    assert fixed.upper.row["status"] == "unstable"
    assert fixed.lower.row["status"] == free.lower.row["status"] == "infeasible"
    assert free.lower.limit.startswith("infeasible: r2 by")


def test_motor_and_map_rows_carry_their_parameters_and_outcome(toy_studies):
    motor = toy_studies.motor
    assert [(r["rotor_inertia"], r["motor_mass"]) for r in motor] == list(PLAN.motors)
    shift = 1e-3 * sum(PLAN.solution)  # the toy's cost r2 + 1e-3 sum(warm); every case warm-starts from it
    assert motor[0]["cost_vs_bare"] == 1.0
    assert motor[1]["cost_vs_bare"] == pytest.approx((0.3**2 + 0.3**2 + shift) / shift, rel=1e-12)
    roles = [r["role"] for r in toy_studies.mass_map]
    assert roles == ["grid"] * 4 + ["paper", "optimised"]
    by_role = {r["role"]: r for r in toy_studies.mass_map}
    assert by_role["optimised"]["status"] == "stable" and by_role["optimised"]["limit"] == ""
    assert by_role["paper"]["status"] == "infeasible" and by_role["paper"]["limit"]  # 0.81 + 0.36 > 1


def test_results_sections_report_and_figures(toy_studies, tmp_path):
    results = {**_core_results(), **toy_studies.as_dict()}
    results = json.loads(json.dumps(results))  # what results.json holds
    assert set(results["speed_band"]) >= {"masses_fixed", "masses_optimised", "tol_mps", "search_bounds_mps"}
    timing = results["studies"]
    assert timing["points"] == len(toy_studies.point_seconds) > 0
    assert timing["point_seconds_sum"] == pytest.approx(sum(toy_studies.point_seconds))
    md = report_markdown(results)
    for title in ("stable speed band", "motor and gearhead", "femur x tibia mass map", "how the studies ran"):
        assert f"## Beyond the paper: {title}" in md
    assert f"upper end {results['speed_band']['masses_fixed']['upper']['rate_mps']:.4g} m/s" in md
    assert "paper masses 0.9/0.6 kg: fails, infeasible" in md and "optimised masses 0.1/0.1 kg: passes" in md
    written = write_study_figures(results, tmp_path)
    assert [p.name for p in written] == [name for name, _ in STUDY_FIGURES]
    assert all(p.stat().st_size > 1000 for p in written)
    assert report_html(results, tmp_path).count("data:image/png;base64,") == len(STUDY_FIGURES)


def test_a_report_without_studies_has_no_study_section():
    md = report_markdown(_core_results())
    assert "Beyond the paper" not in md and "fig_speed_band" not in md


def test_process_pool_gives_the_thread_rows():
    """Two spawned worker processes compute the same toy band as the in-process thread."""
    plan = StudyPlan({}, 0.0, (0.1, 0.1, 0.5, -1.0), (-2.0, 2.0), TOL, ((0.0, 0.0),), (0.2,), (0.2,))
    rows = []
    for workers in (0, 2):
        pool = PointPool(toy_point, workers=workers)
        try:
            study = PendingStudies(pool, plan, clock=iter(range(100)).__next__).collect(True)
        finally:
            pool.close()
        assert study.workers == workers
        rows.append([(e.stable_rate, e.failing_rate) for b in study.bands for e in (b.lower, b.upper)])
    assert rows[0] == rows[1]


def test_unstable_design_speed_reports_no_band():
    pool = PointPool(toy_point, workers=0)
    try:
        study = PendingStudies(pool, PLAN, clock=iter(range(100)).__next__).collect(design_stable=False)
    finally:
        pool.close()
    assert all(b.lower is None and b.upper is None for b in study.bands)
    assert "not certified stable" in study.as_dict()["speed_band"]["note"]


def _core_results() -> dict:
    """The main job's own results.json keys the report reads (values of a plausible run)."""
    return {
        "design": "toy",
        "requested": {"mu": 0.65, "walking_rate_mps": 0.49, "steps_per_s": 2.0, "max_power_W": None},
        "full_order_eigenvalues": [[0.65, 0.0]],
        "fixed_point_residual": 1e-14,
        "walking_rate_mps": 0.49,
        "max_friction_ratio": 0.3,
        "min_normal_grf_N": 20.0,
        "condition_11": True,
        "condition_13": True,
        "delta_zero_sq": 0.65,
        "zeta2_star": 0.65,
        "v_zero_minus": 1.0,
        "impact_invariance_defect": 0.1,
        "verdict": "stable",
        "femur_mass_kg": 0.33,
        "tibia_mass_kg": 0.2,
        "crank_progress": [0.2, 0.5, 0.8],
        "theta_dot_minus_rad_s": -1.5,
        "cost_int_u4": 1.0,
        "synthesis_check": {
            "target": "toy",
            "femur_rms_deg": 1.0,
            "femur_max_deg": 2.0,
            "tibia_rms_deg": 3.0,
            "tibia_max_deg": 4.0,
        },
        "paper": {},
    }


@pytest.mark.slow
def test_the_real_main_job_runs_its_studies(tmp_path, capsys):
    """`biped-pin reproduce` with the studies: what is measured and physically expected.

    The design is certified stable at its own 0.49 m/s, so the masses-fixed band contains it; the
    masses-optimised band contains the masses-fixed one (the fixed masses are one candidate of
    every re-optimisation), within the tolerance; each end names what limits it; the paper's
    masses fail at the design speed and the optimised ones pass; the report embeds 9 figures.
    """
    from biped_pin.app.cli.main import main

    out = tmp_path / "r"
    assert main(["-q", "reproduce", "--out", str(out)]) == 0
    r = json.loads((out / "results.json").read_text())
    assert r["verdict"] == "stable"
    band, tol = r["speed_band"], r["speed_band"]["tol_mps"]
    fixed, free = band["masses_fixed"], band["masses_optimised"]
    assert fixed["lower"]["stable_rate_mps"] <= 0.49 <= fixed["upper"]["stable_rate_mps"]
    assert free["lower"]["rate_mps"] <= fixed["lower"]["rate_mps"] + tol
    assert free["upper"]["rate_mps"] >= fixed["upper"]["rate_mps"] - tol
    for end in (fixed["lower"], fixed["upper"], free["lower"], free["upper"]):
        if end["failing_rate_mps"] is not None:
            assert abs(end["failing_rate_mps"] - end["stable_rate_mps"]) <= 2 * tol + 1e-12
            assert end["limit"] and not end["limit"].startswith("stable")
    motor = r["motor_study"]
    assert [(m["rotor_inertia"], m["motor_mass"]) for m in motor] == [(0.0, 0.0), (0.002, 0.3), (0.01, 0.3)]
    assert motor[0]["cost_vs_bare"] == 1.0 and all(m["status"] for m in motor)
    roles = {p["role"]: p for p in r["mass_map"]["points"]}
    assert roles["paper"]["status"] != "stable" and roles["paper"]["limit"]
    assert roles["optimised"]["status"] == "stable"
    assert len(r["mass_map"]["points"]) == len(r["mass_map"]["femur_mass_kg"]) * len(r["mass_map"]["tibia_mass_kg"]) + 2
    assert r["studies"]["points"] >= 20 and r["studies"]["point_seconds_sum"] > 0
    assert (out / "report.html").read_text().count("data:image/png;base64,") == 9  # 7 + two basin slices
    for name, _ in STUDY_FIGURES:
        assert (out / name).is_file()
    # the docs' study and robustness tables are this run's (scripts/results_table.py writes them)
    assert assert_blocks_in_sync(r) >= 6


@pytest.mark.parametrize(
    ("bounds", "message"),
    [
        ("0.5,0.4", "need 0 < low < high"),
        ("0.3,0.4,0.7", "need 0 < low < high"),
        ("0.5,0.7", "must contain the walking rate 0.49"),
    ],
)
def test_a_bad_speed_bracket_is_a_one_line_error_before_any_work(tmp_path, capsys, bounds, message):
    from biped_pin.app.cli.main import main

    out = tmp_path / "r"
    assert main(["-q", "reproduce", "--out", str(out), "--speed-bounds", bounds]) == 1
    err = capsys.readouterr().err.strip()
    assert message in err and "speed_bounds" in err and "\n" not in err
    assert not out.exists()


def test_a_point_whose_worker_dies_is_a_row_saying_so(tmp_path):
    import functools

    pool = PointPool(functools.partial(toy_point, die_once=str(tmp_path / "died")), workers=1)
    try:
        row = pool.row(pool.submit({"walking_rate": 0.1}, {}, None))
    finally:
        pool.close()
    assert row["status"] == "worker died" and "BrokenProcessPool" in row["reason"]
    assert (tmp_path / "died").is_file()


@pytest.mark.slow
def test_the_main_job_benchmark_script_runs_headless():
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "scripts" / "benchmark_main_job.py"
    done = subprocess.run(
        [sys.executable, str(script), "--no-studies"], capture_output=True, text=True, timeout=600, check=False
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "main job wall time over 1 run(s)" in done.stdout and "verdict stable" in done.stdout
    assert "CPU over all runs" in done.stdout and "studies (last run)" not in done.stdout


def test_the_masses_optimised_band_searches_its_own_bracket():
    plan = dataclasses.replace(PLAN, free_bounds=(-1.5, 1.5))
    pool = PointPool(toy_point, workers=0)
    try:
        study = PendingStudies(pool, plan, clock=iter(range(100)).__next__).collect(design_stable=True)
    finally:
        pool.close()
    bands = {b.masses: b.as_dict() for b in study.bands}
    assert bands["fixed"]["search_bounds_mps"] == [-2.0, 2.0]
    assert bands["optimised"]["search_bounds_mps"] == [-1.5, 1.5]
    rates = [r["walking_rate"] for r in bands["optimised"]["points"]]
    assert rates and all(-1.5 <= r <= 1.5 for r in rates) and min(rates) == -1.5  # the bound is evaluated
    assert min(r["walking_rate"] for r in bands["fixed"]["points"]) == -2.0


def test_a_free_band_bracket_without_the_walking_rate_is_refused(tmp_path, capsys):
    from biped_pin.app.cli.main import main

    out = tmp_path / "r"
    assert main(["-q", "reproduce", "--out", str(out), "--free-speed-bounds", "0.5,0.9"]) == 1
    err = capsys.readouterr().err.strip()
    assert "free_speed_bounds" in err and "--free-speed-bounds" in err and "\n" not in err
    assert not out.exists()


def test_the_report_states_the_requests_own_friction_limit():
    results = _core_results()
    assert "IN1 limit 0.65 (the request's mu); not active" in report_markdown(results)
    results = {**results, "requested": {**results["requested"], "mu": 0.3}, "max_friction_ratio": 0.2999999}
    md = report_markdown(results)
    assert "IN1 limit 0.3 (the request's mu); active" in md and "0.65" not in md.split("IN1 limit")[1][:20]
