"""The public API checks its arguments at the door (``biped_pin.__all__``'s functions).

A wrong object type is a ``TypeError`` naming the function, the parameter and the expected
type (not an AttributeError from inside); a count is an integer in the command line's range;
numpy scalars are numbers like any other.
"""

from __future__ import annotations

import inspect
from pathlib import Path

import numpy as np
import pytest

import biped_pin
from biped_pin import ranges
from biped_pin.errors import ArgumentError


class Foreign:
    """An object of no type the API takes."""


def _functions() -> list[str]:
    return sorted(n for n in biped_pin.__all__ if n != "__version__" and inspect.isfunction(getattr(biped_pin, n)))


#: Arguments of a first call that the door reaches before any work (placeholders for the rest).
WRONG_TYPES: list[tuple[str, dict, str, str]] = [
    ("load_design", {"path": 5}, "path", "a path"),
    ("save_design", {"design": "x", "path": "d.toml"}, "design", "BipedDesign"),
    ("replace_geometry", {"design": Foreign()}, "design", "BipedDesign"),
    ("load_target_csv", {"path": None}, "path", "a path"),
    ("synthesize", {"target": "gait.csv"}, "target", "TargetGait"),
    ("design_double_support", {"geometry": None, "length": 0.2}, "geometry", "LegGeometry"),
    ("write_model_files", {"design": "paper", "out_dir": "x"}, "design", "BipedDesign or None"),
    ("write_mjcf", {"design": Foreign(), "path": "x.xml"}, "design", "BipedDesign or None"),
    ("build_robot_model", {"design": 3}, "design", "BipedDesign or None"),
    ("paper_walker", {"design": "paper"}, "design", "BipedDesign or None"),
    ("walker_from_files", {"urdf_path": 1, "closures_path": "c.json"}, "urdf_path", "a path"),
    ("reduced_dynamics", {"walker": None, "q": (0.0, 0.0)}, "walker", "Walker"),
    ("ground_reaction", {"walker": Foreign(), "dyn": None}, "walker", "Walker"),
    ("mass_properties", {"walker": "w", "q_full": ()}, "walker", "Walker"),
    ("impact_map", {"walker": None, "q": (0, 0), "qd": (0, 0)}, "walker", "Walker"),
    ("tabulate", {"walker": Foreign()}, "walker", "Walker"),
    ("load_gait", {"path": b"gait.toml"}, "path", "a path"),
    ("save_gait", {"gait": None, "path": "g.toml"}, "gait", "Gait"),
    ("simulate", {"walker": None, "model": None, "constraint": None, "controller": None, "x0": ()}, "walker", "Walker"),
    ("rollout", {"model": "m", "constraint": None, "controller": None, "x0": (), "stance": "right"}, "model", "Tabul"),
    ("zero_dynamics", {"walker": None, "model": None, "constraint": None}, "walker", "Walker"),
    ("analyse_gait", {"design": "x", "gait": None, "steps": 1}, "design", "BipedDesign"),
    ("stability_report", {"analysis": {}}, "analysis", "GaitAnalysis"),
    ("initial_state", {"model": None, "constraint": None, "gait_or_theta_dot": 1.0, "stance": "right"}, "model", "Tab"),
    ("optimize", {"problem": "paper"}, "problem", "GaitProblem"),
    ("verify", {"result": None}, "result", "OptimizationResult"),
    ("walking_envelope", {"problem": "paper"}, "problem", "GaitProblem"),
    ("compass_envelope", {"slopes_deg": [1.0], "bisections": 1.5}, "bisections", "an integer"),
    ("solve_in_envelope", {"envelope": None, "problem": None}, "envelope", "Envelope"),
]


def test_every_public_function_with_parameters_is_in_the_table_above():
    with_parameters = [n for n in _functions() if inspect.signature(getattr(biped_pin, n)).parameters]
    assert sorted(name for name, *_ in WRONG_TYPES) == with_parameters


@pytest.mark.parametrize(("name", "kwargs", "parameter", "expected"), WRONG_TYPES, ids=[w[0] for w in WRONG_TYPES])
def test_a_wrong_type_is_a_type_error_naming_the_parameter_and_the_type(name, kwargs, parameter, expected):
    with pytest.raises(TypeError, match=rf"^{name}\(\): {parameter} must be {expected}"):
        getattr(biped_pin, name)(**kwargs)


@pytest.fixture(scope="module")
def paper():
    return biped_pin.paper_design(), biped_pin.default_gait()


@pytest.mark.parametrize("wrong", ["x", None, "design"], ids=["a string", "None", "a design"])
def test_analyse_gait_refuses_what_is_not_a_gait(paper, wrong):
    design, gait = paper
    with pytest.raises(TypeError, match="analyse_gait\\(\\): gait must be Gait, got"):
        biped_pin.analyse_gait(design, design if wrong == "design" else wrong, 1)
    with pytest.raises(TypeError, match="analyse_gait\\(\\): design must be BipedDesign, got"):
        biped_pin.analyse_gait(gait if wrong == "design" else wrong, gait, 1)


@pytest.mark.parametrize("steps", [2.5, "3", True, np.float64(3.0), None])
def test_a_count_of_another_type_is_a_type_error(paper, steps):
    with pytest.raises(TypeError, match=r"steps must be an integer in \[1, 1000\]"):
        biped_pin.analyse_gait(*paper, steps)


@pytest.mark.parametrize("steps", [0, -1, 1001, 10**9])
def test_a_count_outside_the_command_lines_range_is_refused_before_any_walk(paper, steps):
    assert not ranges.STEPS.contains(steps)
    with pytest.raises(ArgumentError, match=r"steps .*outside the accepted range \[1, 1000\]"):
        biped_pin.analyse_gait(*paper, steps)


@pytest.mark.parametrize("count", [("max_iter", 0), ("starts", 101), ("seed", -1), ("seed", 2**32)])
def test_optimize_counts_are_in_the_command_lines_ranges(count):
    from biped_pin.optimization.problem import GaitProblem

    name, value = count
    with pytest.raises(ArgumentError, match=rf"optimize\(\): {name} "):
        biped_pin.optimize(GaitProblem(), **{name: value})


def test_a_numpy_integer_count_passes_the_door(paper, monkeypatch):
    """np.int64(2) is a count like 2 (the walk itself is replaced: only the door is tested)."""
    from biped_pin.stability import certificate

    def past_the_door(design):
        raise RuntimeError("past the door")

    monkeypatch.setattr(certificate, "paper_walker", past_the_door)
    with pytest.raises(RuntimeError, match="past the door"):
        biped_pin.analyse_gait(*paper, np.int64(2))


@pytest.mark.parametrize("scalar", [np.float32, np.float64, np.float16, float], ids=lambda t: t.__name__)
def test_a_numpy_float_length_is_a_length_like_any_other(paper, scalar):
    design = paper[0]
    length = design.geometry.femur_length
    changed = biped_pin.replace_geometry(design, femur_length=scalar(length))
    assert type(changed.geometry.femur_length) is float
    assert changed.geometry.femur_length == pytest.approx(length, abs=1e-4)  # float16's rounding: < 0.1 mm here


def test_a_numpy_bool_is_no_number_but_is_a_flag(tmp_path, paper):
    design = paper[0]
    with pytest.raises(biped_pin.BipedPinError, match="must be a number"):
        biped_pin.replace_geometry(design, femur_length=np.bool_(True))
    path = biped_pin.save_design(design, tmp_path / "d.toml", force=np.bool_(False))
    assert Path(path).is_file()
