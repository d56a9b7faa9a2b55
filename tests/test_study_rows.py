"""The main job's study rows are typed: every kept column is a field of StudyRow, and only those are kept."""

from __future__ import annotations

import math
import typing

from biped_pin.app.main_studies import trim
from biped_pin.app.study_rows import KEEP, BandEndRow, MassMapRow, MotorRow, SpeedBandRow, StudyRow
from biped_pin.studies.table import empty_outcome


def test_the_row_type_names_every_kept_column_and_limit():
    assert set(typing.get_type_hints(StudyRow)) == {*KEEP, "limit"}
    assert set(typing.get_type_hints(MotorRow)) - set(typing.get_type_hints(StudyRow)) == {"cost_vs_bare"}
    assert set(typing.get_type_hints(MassMapRow)) - set(typing.get_type_hints(StudyRow)) == {"role"}
    assert set(typing.get_type_hints(SpeedBandRow)["lower"].__args__) == {BandEndRow, type(None)}


def test_trim_keeps_the_typed_columns_only_with_nan_as_none():
    row = {**empty_outcome("infeasible", "normal_force = -0.2"), "point": 3, "walking_rate": 0.5, "elapsed_s": 1.5}
    row["worker"] = "host:1"
    out = trim(row)
    assert set(out) <= set(typing.get_type_hints(StudyRow))
    assert out["walking_rate"] == 0.5 and out["compute_s"] == 1.5 and out["status"] == "infeasible"
    assert out["cost_int_u4"] is None and out["limit"] != ""
    assert not any(isinstance(v, float) and not math.isfinite(v) for v in out.values())
    assert trim({**row, "status": "stable"})["limit"] == ""
