"""The sweep's real point goes through gait discovery: an infeasible point is a row, never a traceback.

References: the paper leg's largest level step (0.2565 m, README) against a 0.3 m step, and the
sweep's reason convention (the violations, largest first, then the one-line diagnosis) read
by :func:`biped_pin.studies.speed_band.limit_of`.
"""

from __future__ import annotations

import math

import pytest

from biped_pin.studies.gait_point import gait_point
from biped_pin.studies.speed_band import limit_of
from biped_pin.studies.table import OUTCOME_COLUMNS

INTERNAL_TEXT = ("Traceback", "LSQ", "Singular matrix", "Iteration limit", "Positive directional derivative")


def _assert_clean_infeasible_row(row: dict) -> str:
    assert row["status"] == "infeasible" and row["feasible"] is False and row["stable"] is False
    assert set(OUTCOME_COLUMNS) <= set(row) | {"warm_from"}  # warm_from: the engine, set(OUTCOME_COLUMNS) - set(row)
    reason = row["reason"]
    assert reason.startswith("infeasible: ") and "\n" not in reason, reason
    assert not any(t in reason for t in INTERNAL_TEXT), reason
    return reason


def test_a_step_beyond_reach_is_an_infeasible_row_naming_the_largest_level_step():
    row = gait_point({"walking_rate": 0.6, "steps_per_s": 2.0}, {"max_iter": 2}, None, lambda: None)
    reason = _assert_clean_infeasible_row(row)
    assert "step length 0.3 m" in reason and "largest level step 0.2565 m" in reason, reason
    assert math.isnan(row["cost_int_u4"]) and row["solution"] == ""


@pytest.mark.slow
def test_a_point_without_a_gait_names_the_constraint_and_amount_then_the_diagnosis():
    """mu = 0.05: the paper leg's gaits need far more friction (measured: mu >= ~1.1 at the best point)."""
    row = gait_point({"mu": 0.05}, {"max_iter": 3, "continuation": True}, None, lambda: None)
    reason = _assert_clean_infeasible_row(row)
    listed, diagnosis = reason.removeprefix("infeasible: ").split("; ", 1)
    first = listed.split(",")[0]
    assert " by " in first and float(first.split(" by ")[1]) > 0.0, listed
    assert "no feasible gait for 0.49 m/s at 2 steps/s with mu 0.05" in diagnosis
    assert "binding constraint" in diagnosis and "continuation from" in diagnosis, diagnosis
    assert "friction needs mu >=" in diagnosis
    assert limit_of(row) != f"infeasible: {reason}"  # the sweep's limit classes still read it
    assert math.isfinite(row["step_time_s"])  # the best point's measured columns are kept


def test_a_sweep_runs_the_continuations_only_when_its_spec_asks():
    from biped_pin.errors import SweepSpecError
    from biped_pin.studies.spec import parse_spec

    base = {"sweep": {"name": "s"}, "parameters": {"mu": {"values": [0.05]}}}
    spec = parse_spec(base | {"base": {"max_iter": 2}})
    assert "continuation" not in spec.base  # off by default
    assert parse_spec(base | {"base": {"continuation": True}}).base["continuation"] is True
    with pytest.raises(SweepSpecError, match="base.continuation: must be true or false"):
        parse_spec(base | {"base": {"continuation": "no"}})
    row = gait_point({"mu": 0.05}, spec.base, None, lambda: None)
    reason = _assert_clean_infeasible_row(row)
    assert "continuation from" not in reason and "binding constraint" in reason, reason
