"""Target gait: the Winter stride, the user CSV format, interpolation and malformed files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from biped_pin.errors import TargetGaitError
from biped_pin.mechanism.target_gait import MIN_SAMPLES, TargetGait
from biped_pin.mechanism.target_gait_csv import load_target_csv, parse_target_csv, save_target_csv, winter_target

WINTER_CSV = Path(__file__).resolve().parents[1] / "biped_pin" / "data" / "winter2009_walking_stride.csv"


def _user_csv(rows: list[str], header: str = "phase,femur_deg,tibia_deg") -> str:
    return "\n".join([header, *rows]) + "\n"


def _good_rows(n: int = 12) -> list[str]:
    return [
        f"{k / n!r},{-90 + 20 * math.cos(2 * math.pi * k / n)!r},{-100 + 30 * math.sin(2 * math.pi * k / n)!r}"
        for k in range(n)
    ]


# ----------------------------------------------------------------------------- Winter data


def test_winter_stride_is_hcr28_to_hcr97() -> None:
    gait = winter_target()
    # Frames 28..96 (69 samples), T = t(97) - t(28) = 1.373 - 0.386 s.
    assert gait.phase.size == 69
    assert gait.stride_time == pytest.approx(0.987, abs=1e-9)
    assert gait.phase[0] == 0.0
    assert gait.phase[-1] == pytest.approx((1.358 - 0.386) / 0.987, abs=1e-12)
    # Frame 28: thigh 109.6, shank 110.2 deg; frame 96: thigh 110.8, shank 113.1 deg.
    assert gait.femur[0] == pytest.approx(math.radians(109.6 - 180.0), abs=1e-12)
    assert gait.tibia[0] == pytest.approx(math.radians(110.2 - 180.0), abs=1e-12)
    assert gait.femur[-1] == pytest.approx(math.radians(110.8 - 180.0), abs=1e-12)
    assert gait.tibia[-1] == pytest.approx(math.radians(113.1 - 180.0), abs=1e-12)
    assert "winter2009_walking_stride.csv" in gait.source


def test_winter_ranges_are_human_like() -> None:
    gait = winter_target()
    femur_deg, tibia_deg = np.degrees(gait.femur), np.degrees(gait.tibia)
    # Thigh 73.1 .. 115.7 deg and shank 30.9 .. 113.9 deg over frames 28-96 (Winter, Table A.3).
    assert femur_deg.min() == pytest.approx(73.1 - 180.0, abs=1e-9)
    assert femur_deg.max() == pytest.approx(115.7 - 180.0, abs=1e-9)
    assert tibia_deg.min() == pytest.approx(30.9 - 180.0, abs=1e-9)
    assert tibia_deg.max() == pytest.approx(113.9 - 180.0, abs=1e-9)


def test_winter_file_loads_through_the_user_loader() -> None:
    from_file = load_target_csv(WINTER_CSV)
    packaged = winter_target()
    # Bit for bit on purpose: the same text through the same parser (determinism, not two computations).
    np.testing.assert_array_equal(from_file.phase, packaged.phase)
    np.testing.assert_array_equal(from_file.femur, packaged.femur)
    np.testing.assert_array_equal(from_file.tibia, packaged.tibia)
    assert from_file.stride_time == packaged.stride_time


def test_arrays_are_read_only() -> None:
    gait = winter_target()
    for name in ("phase", "femur", "tibia"):
        with pytest.raises(ValueError):
            getattr(gait, name)[0] = 0.0


# ----------------------------------------------------------------------------- interpolation


def test_interpolation_is_periodic_and_through_the_samples() -> None:
    gait = winter_target()
    np.testing.assert_allclose(gait.femur_at(gait.phase), gait.femur, atol=1e-12)
    np.testing.assert_allclose(gait.tibia_at(gait.phase), gait.tibia, atol=1e-12)
    p = np.linspace(0.0, 1.0, 37)
    np.testing.assert_allclose(gait.femur_at(p + 1.0), gait.femur_at(p), atol=1e-12)
    np.testing.assert_allclose(gait.tibia_at(p - 3.0), gait.tibia_at(p), atol=1e-12)
    # Closed on the first sample: continuous (and smooth) across phase 1 -> 0.
    eps = 1e-7
    assert abs(gait.femur_at(1.0 - eps) - gait.femur[0]) < 1e-5
    d_left, d_right = gait.femur_at(1.0 - eps, 1), gait.femur_at(eps, 1)
    assert abs(d_left - d_right) < 1e-3 * (1.0 + abs(d_right))


def test_interpolation_derivative_matches_finite_differences() -> None:
    gait = winter_target()
    p = np.linspace(0.03, 0.97, 23)
    h = 1e-6
    fd = (gait.tibia_at(p + h) - gait.tibia_at(p - h)) / (2 * h)
    np.testing.assert_allclose(gait.tibia_at(p, 1), fd, rtol=1e-6, atol=1e-6)


def test_step_targets_stance_then_swing_uniform_in_time() -> None:
    gait = winter_target()
    steps = gait.step_targets(51)
    s = steps.s
    assert s[0] == 0.0 and s[-1] == 1.0
    np.testing.assert_allclose(steps.stance_femur, gait.femur_at(0.5 * s), atol=1e-12)
    np.testing.assert_allclose(steps.swing_tibia, gait.tibia_at(0.5 + 0.5 * s), atol=1e-12)
    # Same leg: the stance step ends where the swing starts, and the swing ends at touchdown.
    assert steps.stance_femur[-1] == pytest.approx(steps.swing_femur[0], abs=1e-12)
    assert steps.swing_tibia[-1] == pytest.approx(steps.stance_tibia[0], abs=1e-12)


@settings(max_examples=30, deadline=None)
@given(
    n=st.integers(min_value=MIN_SAMPLES, max_value=40),
    seed=st.integers(min_value=0, max_value=2**31 - 1),
)
def test_any_valid_target_interpolates_its_samples(n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    phase = np.sort(rng.choice(np.arange(1000), size=n, replace=False)) / 1000.0
    femur = rng.uniform(-2.0, -1.0, n)
    tibia = rng.uniform(-2.5, -1.0, n)
    gait = TargetGait(phase, femur, tibia, source="random")
    np.testing.assert_allclose(gait.femur_at(phase), femur, atol=1e-10)
    np.testing.assert_allclose(gait.tibia_at(phase + 2.0), tibia, atol=1e-10)


# ----------------------------------------------------------------------------- user CSV


def test_user_csv_round_trip(tmp_path: Path) -> None:
    gait = winter_target()
    path = save_target_csv(gait, tmp_path / "target.csv")
    assert path.read_text().splitlines()[1] == "phase,femur_deg,tibia_deg"
    again = load_target_csv(path)
    np.testing.assert_allclose(again.phase, gait.phase, atol=1e-15)
    np.testing.assert_allclose(again.femur, gait.femur, atol=1e-14)
    np.testing.assert_allclose(again.tibia, gait.tibia, atol=1e-14)
    assert again.source == str(path)


def test_user_csv_accepts_comments_blank_lines_and_extra_columns(tmp_path: Path) -> None:
    rows = [r + ",x" for r in _good_rows()]
    text = "# my gait\n\n" + _user_csv(rows, header="phase,femur_deg,tibia_deg,note")
    path = tmp_path / "mine.csv"
    path.write_text(text)
    gait = load_target_csv(path)
    assert gait.phase.size == 12
    assert gait.femur[0] == pytest.approx(math.radians(-70.0), abs=1e-12)
    assert gait.stride_time is None


MALFORMED = {
    # name: (file text, 1-based line number the message must name, or None, words it must contain)
    "missing column": (_user_csv(["0.0,-90"] * 10, header="phase,femur_deg"), 1, "tibia_deg"),
    "non-numeric cell": (_user_csv(_good_rows()[:4] + ["0.4,abc,-100"] + _good_rows()[5:]), 6, "abc"),
    "nan cell": (_user_csv(_good_rows()[:2] + ["0.2,nan,-100"] + _good_rows()[3:]), 4, "finite"),
    "non-monotonic phase": (_user_csv(_good_rows()[:7] + ["0.1,-80,-100"] + _good_rows()[8:]), 9, "increasing"),
    "phase repeats 1": (_user_csv(_good_rows() + ["1.0,-70,-100"]), 14, "[0, 1)"),
    "ragged row": (_user_csv(_good_rows()[:3] + ["0.3,-80"] + _good_rows()[4:]), 5, "cells"),
    "too few rows": (_user_csv(_good_rows(5)), None, f"at least {MIN_SAMPLES}"),
    "empty file": ("", None, "empty"),
    "winter with one HCR": (
        "frame,time_s,event,thigh_deg,shank_deg\n"
        + "".join(f"{k},{0.01 * k},{'HCR' if k == 1 else ''},100,90\n" for k in range(1, 20)),
        None,
        "HCR",
    ),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_csv_names_file_and_row(tmp_path: Path, case: str) -> None:
    text, row, words = MALFORMED[case]
    path = tmp_path / f"{case.replace(' ', '_')}.csv"
    path.write_text(text)
    with pytest.raises(TargetGaitError) as info:
        load_target_csv(path)
    message = str(info.value)
    assert str(path) in message, message
    if row is not None:
        assert f"row {row}:" in message, message
    assert words in message, message
    # The message tells the user what to do (a sentence after the problem), not a numpy trace.
    assert message.rstrip().endswith("."), message
    assert "Traceback" not in message


def test_missing_file_raises_target_gait_error(tmp_path: Path) -> None:
    with pytest.raises(TargetGaitError, match="cannot read"):
        load_target_csv(tmp_path / "nope.csv")


def test_parse_names_the_source() -> None:
    with pytest.raises(TargetGaitError, match=r"^mysrc, row 3: column 'tibia_deg'"):
        parse_target_csv(_user_csv(["0.0,-90,-100", "0.1,-90,x"]), source="mysrc")


@pytest.mark.parametrize(
    ("phase", "femur", "tibia", "words"),
    [
        (np.linspace(0, 0.9, 10), np.zeros(10), np.zeros(9), "same length"),
        (np.linspace(0, 0.9, 10), np.full(10, np.nan), np.zeros(10), "not finite"),
        (np.linspace(0.9, 0, 10), np.zeros(10), np.zeros(10), "strictly increasing"),
        (np.linspace(0, 1.0, 10), np.zeros(10), np.zeros(10), "[0, 1)"),
        (np.linspace(0, 0.9, 4), np.zeros(4), np.zeros(4), "at least"),
    ],
)
def test_target_gait_validation(phase: np.ndarray, femur: np.ndarray, tibia: np.ndarray, words: str) -> None:
    with pytest.raises(TargetGaitError) as info:
        TargetGait(phase, femur, tibia, source="arrays")
    assert words in str(info.value)
    assert "arrays" in str(info.value)
