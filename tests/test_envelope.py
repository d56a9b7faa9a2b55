"""The walking envelope: its queries, table and figure (synthetic envelopes), bad input, and the
paper design's envelope against optimize (slow)."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace
from pathlib import Path

import pytest

from biped_pin.app.cli.main import main
from biped_pin.app.envelope_outputs import PARAMETERS, envelope_csv, envelope_from_csv, envelope_rows, plot_envelope
from biped_pin.errors import EnvelopeError, NoFeasibleGaitError, OptimizationError
from biped_pin.io.design_toml import design_to_toml
from biped_pin.mechanism.design import paper_design
from biped_pin.optimization.discovery import with_design_bounds
from biped_pin.optimization.envelope import (
    Envelope,
    EnvelopePoint,
    EnvelopeSettings,
    walking_envelope,
)
from biped_pin.optimization.envelope_cells import certified_point, solve_cell
from biped_pin.optimization.envelope_request import outside_message, solve_in_envelope
from biped_pin.optimization.global_search import Coverage, GlobalSearch, SearchSpace
from biped_pin.optimization.problem import GaitPoint, GaitProblem
from biped_pin.optimization.solve import optimize
from biped_pin.optimization.transport_cost import MotorModel, electrical_cost_of_transport, mechanical_cost_of_transport
from biped_pin.optimization.verify import verify


def _point(length: float, rate: float, ok: bool, limit: str = "", **kw: object) -> EnvelopePoint:
    gait = GaitPoint(0.3, 0.2, (0.3, 0.5, 0.7), -2.0) if ok else None
    return EnvelopePoint(length, rate, ok, limit, point=gait, cost_of_transport=0.2 if ok else math.nan, **kw)


def _synthetic() -> Envelope:
    """Two rows: 0.24 m certified at 1-3 steps/s with a hole at 2; 0.25 m certified at 1.5-2.5."""
    points = (
        _point(0.24, 1.0, True), _point(0.24, 1.5, True), _point(0.24, 2.0, False, "friction"),
        _point(0.24, 3.0, True), _point(0.24, 4.0, False, "friction"),
        _point(0.25, 1.5, True), _point(0.25, 2.5, True),
        _point(0.24, 3.0, True, "friction", kind="boundary", side="fast", beyond_rate=4.0),
        _point(0.24, 1.0, True, "step time", kind="boundary", side="slow"),
    )  # fmt: skip
    search = GlobalSearch((0.24, 0.25), 0.256, (), Coverage(10, 10, 0.05, 0, 10, 0.0))
    return Envelope(GaitProblem(), search, points, 1.0)


def test_contains_needs_two_certified_neighbours_on_the_nearest_row() -> None:
    env = _synthetic()
    assert env.contains(0.24 * 1.2, 1.2)
    assert not env.contains(0.24 * 1.8, 1.8)  # between a certified cell and a failing one
    assert not env.contains(0.24 * 3.5, 3.5)
    assert env.contains(0.25 * 2.0, 2.0)
    assert not env.contains(0.10 * 2.0, 2.0)  # no row near a 0.1 m step
    assert env.band(0.241) == (1.0, 3.0)


def test_nearest_is_a_boundary_point_with_its_limit() -> None:
    env = _synthetic()
    near = env.nearest(0.24 * 4.5, 4.5)
    assert (near.side, near.limit, near.step_rate) == ("fast", "friction", 3.0)
    message = outside_message(env, replace(GaitProblem(), walking_rate=0.24 * 4.5, steps_per_s=4.5))
    assert "outside this design's walking envelope" in message and "friction" in message and "3 steps/s" in message


def test_start_for_takes_the_nearest_certified_gait_into_the_problem() -> None:
    env = _synthetic()
    problem = GaitProblem(walking_rate=0.245 * 2.5, steps_per_s=2.5, degree=3, fixed_masses=(1.0, 0.5))
    start = env.start_for(problem)
    assert start is not None
    assert (start.femur_mass, start.tibia_mass) == (1.0, 0.5)
    assert len(start.crank_progress) == 2 and start.theta_dot_minus == -2.0


def test_the_table_has_a_row_per_point_in_the_sweep_format(tmp_path: Path) -> None:
    env = _synthetic()
    text = envelope_csv(env, "synthetic")
    rows = list(csv.DictReader(line for line in text.splitlines() if not line.startswith("#")))
    assert len(rows) == len(env.points) == len(envelope_rows(env))
    assert set(PARAMETERS) <= set(rows[0])
    fast = next(r for r in rows if r["side"] == "fast")
    assert (fast["limit"], float(fast["beyond_steps_per_s"]), fast["status"]) == ("friction", 4.0, "stable")
    hole = rows[2]
    assert (hole["status"], hole["cost_of_transport_mech"], hole["limit"]) == ("infeasible", "", "friction")
    assert float(rows[0]["walking_rate_mps"]) == pytest.approx(0.24)
    out = plot_envelope(env, tmp_path / "envelope.png", title="synthetic")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


class _Orbit:
    def __init__(self, power: float = -3.0, torque: float = 1.5) -> None:
        import numpy as np

        self.t = np.linspace(0.0, 0.5, 101)
        self.power = power * np.ones(101)  # |u dq| = 3 W over 0.5 s: 1.5 J
        self.u = torque * np.ones(101)


class _Result:
    problem = GaitProblem()

    def design(self):  # noqa: ANN201 - a stand-in for OptimizationResult.design
        return self.problem.design


def test_cost_of_transport_is_the_positive_work_over_weight_times_distance() -> None:
    problem = _Result.problem
    weight_distance = problem.design.total_mass() * problem.design.gravity * problem.step_length
    assert mechanical_cost_of_transport(_Result(), _Orbit()) == pytest.approx(1.5 / weight_distance, rel=1e-12)
    # electrical: shaft power plus the copper loss R (u / (N k_t))^2, spent only where positive
    motor = MotorModel(torque_constant=0.05, resistance=0.5, gear_ratio=50.0)
    loss = 0.5 * (1.5 / (50.0 * 0.05)) ** 2  # 0.18 W
    for power, spent in ((3.0, 3.0 + loss), (-3.0, 0.0), (-0.1, loss - 0.1)):
        got = electrical_cost_of_transport(_Result(), _Orbit(power), motor)
        assert got == pytest.approx(0.5 * spent / weight_distance, rel=1e-12, abs=1e-15), power
    assert math.isnan(electrical_cost_of_transport(_Result(), None, motor))


@pytest.mark.parametrize("field", ["torque_constant", "resistance", "gear_ratio"])
def test_a_motor_with_a_nonpositive_figure_is_a_named_error(field: str) -> None:
    with pytest.raises(OptimizationError, match=f"motor.{field}: must be a finite number > 0"):
        MotorModel(**{field: 0.0})


@pytest.mark.parametrize(
    ("setting", "message"),
    [
        ({"step_range": (0.25, 0.2)}, "step_range: need 0 < low < high"),
        ({"rate_range": (2.0, 2.0)}, "rate_range: need 0 < low < high"),
        ({"rate_range": (1.0,)}, "rate_range: must be two numbers"),
        ({"rate_cells": 1}, "envelope.rate_cells"),
    ],
)
def test_an_empty_or_inverted_range_is_a_named_error(setting: dict, message: str) -> None:
    with pytest.raises(EnvelopeError, match=message):
        EnvelopeSettings(**setting)


def _broken_design_toml() -> str:
    """The paper's design with a femur coupler three times too long (the femur loop opens)."""
    text = design_to_toml(paper_design())
    assert "femur_coupler_length = 0.108" in text
    return text.replace("femur_coupler_length = 0.108", "femur_coupler_length = 0.324")


def test_the_command_refuses_bad_input_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "broken.toml"
    path.write_text(_broken_design_toml())
    for argv, text in (
        (["--design", str(path)], "femur loop cannot close"),
        (["--rate-range", "3", "1"], "rate_range: need 0 < low < high"),
    ):
        assert main(["envelope", "--out", str(tmp_path / "out"), *argv]) == 1
        err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
        assert len(err) == 1 and text in err[0] and "Traceback" not in err[0], err
        assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_a_request_inside_the_paper_designs_envelope_is_certified_and_one_outside_is_diagnosed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    problem = with_design_bounds(GaitProblem())
    settings = EnvelopeSettings(
        search=SearchSpace(step_lengths=2, shortest_step=0.9, cubic_points=13, samples_per_degree=8),
        rate_cells=3, bisections=1, workers=0, step_range=(0.244, 0.246), rate_range=(1.0, 3.0),
    )  # fmt: skip
    env = walking_envelope(problem, settings)
    band = env.band(0.245)
    assert band is not None, env.points
    inside = math.sqrt(band[0] * band[1])  # a step rate between two certified points of the row
    assert env.contains(0.245 * inside, inside), env.points
    answer = solve_in_envelope(env, replace(problem, walking_rate=0.245 * inside, steps_per_s=inside), max_iter=20)
    assert answer.certified, answer.result.violations
    outside = 3.0 * band[1]
    with pytest.raises(NoFeasibleGaitError, match="outside this design's walking envelope; nearest envelope point"):
        solve_in_envelope(env, replace(problem, walking_rate=0.245 * outside, steps_per_s=outside))
    # the command line: optimize --envelope at the same request starts from the envelope's gait, certified
    table = tmp_path / "envelope.csv"
    table.write_text(envelope_csv(env, "paper"))
    out = tmp_path / "opt"
    request = ["--rate", f"{0.245 * inside:.6f}", "--steps-per-s", f"{inside:.6f}", "--max-iter", "20"]
    assert main(["-q", "optimize", "--out", str(out), "--envelope", str(table), *request]) == 0
    summary = json.loads((out / "optimization.json").read_text())
    assert summary["verification"]["verdict"] == "stable"
    capsys.readouterr()


@pytest.mark.slow
def test_a_gait_certified_elsewhere_anchors_its_row() -> None:
    """The main job's case: its optimum, certified at the request, is a cell of the request's row
    (the coarse grid alone can miss the band around it), so the envelope contains the request."""
    problem = with_design_bounds(GaitProblem())
    result = optimize(problem, max_iter=30)
    anchor = certified_point(result, verify(result))
    assert (anchor.step_length, anchor.step_rate) == (problem.step_length, problem.steps_per_s)
    settings = EnvelopeSettings(
        search=SearchSpace(step_lengths=2, shortest_step=0.9, cubic_points=7, samples_per_degree=4),
        rate_cells=2, bisections=0, workers=0, step_range=(0.244, 0.246), rate_range=(1.0, 3.0),
    )  # fmt: skip
    env = walking_envelope(problem, settings, (anchor,))
    assert anchor in env.certified and env.contains(problem.walking_rate, problem.steps_per_s), env.points
    with pytest.raises(EnvelopeError, match="is not a row of the envelope"):
        walking_envelope(problem, settings, (replace(anchor, step_length=0.2451),))
    with pytest.raises(EnvelopeError, match="need certified EnvelopePoints"):
        walking_envelope(problem, settings, (replace(anchor, certified=False),))


def test_a_certified_cell_keeps_its_rows_step_length_bit_for_bit() -> None:
    """(L f) / f is not L at f = 2.1 (0.24499999999999997): a cell must carry its row's L exactly,
    or the row's band (matched by ==) loses it."""
    assert (0.245 * 2.1) / 2.1 != 0.245
    problem = with_design_bounds(GaitProblem())
    start = optimize(problem, max_iter=30).point
    cell = solve_cell(problem, 0.245, 2.1, (), EnvelopeSettings(max_iter=20), start, quick=True)
    assert cell.certified, cell
    assert (cell.step_length, cell.step_rate) == (0.245, 2.1)


def test_the_table_reads_back_into_the_same_envelope(tmp_path: Path) -> None:
    env = _synthetic()
    path = tmp_path / "envelope.csv"
    path.write_text(envelope_csv(env, "synthetic"))
    back = envelope_from_csv(path, env.problem)
    assert [(p.step_length, p.step_rate, p.certified, p.limit, p.side) for p in back.points] == [
        (p.step_length, p.step_rate, p.certified, p.limit, p.side) for p in env.points
    ]
    assert back.start_for(env.problem) == env.start_for(env.problem)
    assert back.contains(0.24 * 1.2, 1.2) and not back.contains(0.24 * 1.8, 1.8)


def test_optimize_outside_the_envelope_is_refused_naming_its_nearest_point(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "envelope.csv"
    path.write_text(envelope_csv(_synthetic(), "synthetic"))
    argv = [
        "optimize",
        "--out",
        str(tmp_path / "opt"),
        "--envelope",
        str(path),
        "--rate",
        "1.08",
        "--steps-per-s",
        "4.5",
    ]
    assert main(argv) == 1
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "nearest envelope point: step 0.24 m at 3 steps/s" in err[0], err
    assert "limited beyond by friction" in err[0] and not (tmp_path / "opt").exists()


def _script():  # noqa: ANN202 - the module of scripts/envelope.py
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "scripts" / "envelope.py"
    spec = importlib.util.spec_from_file_location("envelope_script", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_scripts_table_has_a_row_per_step_length_with_its_band_and_limits() -> None:
    script = _script()
    table = script.envelope_table(_synthetic(), "synthetic")
    assert "| 0.240 | 1-3 | 0.24-0.72 | step time | friction | 0.2 |" in table
    assert "| 0.250 | 1.5-2.5 |" in table
    page = f"a\n{script.BEGIN}\nold\n{script.END}\nb"
    assert script.replaced(page, "new") == f"a\n{script.BEGIN}\nnew\n{script.END}\nb"


def test_the_docs_page_holds_the_scripts_tables() -> None:
    script = _script()
    page = (Path(__file__).resolve().parents[1] / "docs" / "envelope.md").read_text(encoding="utf-8")
    generated = page.split(script.BEGIN, 1)[1].split(script.END, 1)[0]
    assert generated.count("| step [m] | step rates [1/s] |") == 3, "run scripts/envelope.py --write docs/envelope.md"


def test_the_bands_comparison_quotes_the_main_job_pages_bands() -> None:
    """docs/envelope.md's envelope-vs-bands block and docs/main-job.md's speed-band block come from
    the same main job: the band ends the first quotes are the second's stable ends."""
    import re

    docs = Path(__file__).resolve().parents[1] / "docs"
    bands = docs.joinpath("envelope.md").read_text(encoding="utf-8")
    block = bands.split("<!-- envelope-vs-bands:", 1)[1].split("<!-- end envelope-vs-bands -->", 1)[0]
    quoted = [float(v) for m in re.findall(r"\| (?:fixed|free) \| ([0-9.]+)-([0-9.]+) \|", block) for v in m]
    main_job = docs.joinpath("main-job.md").read_text(encoding="utf-8")
    speed_band = main_job.split("<!-- speed-band:", 1)[1].split("<!-- end speed-band -->", 1)[0]
    stable = [float(v) for v in re.findall(r"stable at ([0-9.]+)", speed_band)]
    assert len(quoted) == 4 and len(stable) == 4, (quoted, stable)
    assert quoted == pytest.approx(stable, rel=1e-3), (
        "run scripts/envelope.py --write docs/envelope.md --studies R/results.json"
    )


def test_a_step_range_outside_the_grid_is_refused_before_the_search() -> None:
    with pytest.raises(EnvelopeError, match="step range 0.01-0.02 m holds no step length"):
        walking_envelope(GaitProblem(), EnvelopeSettings(step_range=(0.01, 0.02)))


@pytest.mark.slow
def test_the_envelope_command_writes_the_table_and_the_figure(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "env"
    argv = ["envelope", "--out", str(out), "--step-range", "0.244", "0.246", "--rate-range", "1.8", "2.4"]
    assert main([*argv, "--rate-cells", "2", "--workers", "0", "--json"]) == 0
    rows = list(csv.DictReader(line for line in (out / "envelope.csv").read_text().splitlines() if line[:1] != "#"))
    assert rows and {float(r["step_length_m"]) for r in rows} == {0.245}
    assert (out / "envelope.png").read_bytes()[:4] == b"\x89PNG"
    assert '"certified_points"' in capsys.readouterr().out
