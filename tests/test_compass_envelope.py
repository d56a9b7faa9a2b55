"""The compass gait's walking envelope (its period-one gaits over slopes, by continuation) against
direct computations at three slopes: an analysis from its own warm-up walk, and the independent
closed-form model (its return map fixes the envelope's point; its Jacobian gives the same eigenvalues)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from compass_closed_form import ClosedFormCompassGait

from biped_pin.errors import StabilityError
from biped_pin.stability.certificate import analyse_compass_gait
from biped_pin.stability.compass_envelope import compass_envelope

SLOPES = (1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0)


@pytest.fixture(scope="module")
def envelope():
    return compass_envelope(SLOPES)


def _closed_form_jacobian(model: ClosedFormCompassGait, z: np.ndarray, h: float = 1e-6) -> np.ndarray:
    return np.column_stack([(model.step(z + h * e) - model.step(z - h * e)) / (2 * h) for e in np.eye(3)])


@pytest.mark.parametrize("slope", [1.0, 1.5, 3.0])  # where the warm-up walk alone finds the cycle
def test_the_envelope_point_equals_the_direct_computation_at_its_slope(envelope, slope):
    point = envelope.at(slope)
    assert point.slope_deg == slope and point.stable, point
    direct = analyse_compass_gait(slope_deg=slope)  # its own warm-up walk, no continuation
    assert direct.verdict == "stable"
    np.testing.assert_allclose(point.z, direct.fixed_point.z, atol=1e-8)
    assert point.spectral_radius == pytest.approx(direct.fixed_point.spectral_radius, abs=1e-8)
    step = direct.orbit.steps[0]
    assert point.step_time == pytest.approx(step.duration, abs=1e-8)
    assert point.step_length == pytest.approx(2.0 * math.sin(-0.5 * point.z[0]), abs=1e-9)  # chord of two legs
    # The independent closed-form model: its return map fixes z, its Jacobian has the spectral radius.
    model = ClosedFormCompassGait(math.radians(slope))
    z = np.asarray(point.z)
    assert np.abs(model.step(z) - z).max() <= 1e-8
    radius = np.abs(np.linalg.eigvals(_closed_form_jacobian(model, z))).max()
    assert radius == pytest.approx(point.spectral_radius, abs=1e-5)  # central differences


def test_the_stable_run_ends_where_an_eigenvalue_leaves_the_unit_circle(envelope):
    lo, hi = envelope.slope_range()
    assert lo == SLOPES[0] and SLOPES[0] < hi < SLOPES[-1]
    good, bad = envelope.boundary
    assert good.stable and not bad.stable and bad.limit == "instability"
    assert hi <= good.slope_deg < bad.slope_deg <= hi + 0.5 and bad.slope_deg - good.slope_deg <= 0.5 / 2**4 + 1e-12
    for point in envelope.points:  # every traced slope is a fixed point of the closed form too
        if point.z:
            assert (
                np.abs(ClosedFormCompassGait(math.radians(point.slope_deg)).step(np.asarray(point.z)) - point.z).max()
                <= 1e-8
            )
    for point, inside in ((good, True), (bad, False)):  # the closed form agrees on each side
        model = ClosedFormCompassGait(math.radians(point.slope_deg))
        z = np.asarray(point.z)
        assert np.abs(model.step(z) - z).max() <= 1e-8
        eigenvalues = np.linalg.eigvals(_closed_form_jacobian(model, z))
        assert (np.abs(eigenvalues).max() < 1.0) == inside
        dominant = eigenvalues[np.argmax(np.abs(eigenvalues))]  # a period doubling: real, through -1
        assert abs(dominant.imag) < 1e-9 and dominant.real == pytest.approx(-1.0, abs=0.05)
    # along the stable run the gait lengthens with the slope (the steeper, the longer and faster)
    run = [p for p in envelope.points if p.stable]
    assert all(
        a.step_length < b.step_length and a.walking_rate < b.walking_rate for a, b in zip(run, run[1:], strict=False)
    )


@pytest.mark.parametrize(
    ("slopes", "message"),
    [
        ((), "need at least one slope"),
        ((3.0, 2.0), "must increase"),
        ((0.0, 2.0), "each must be in"),
        ((1.0, math.nan), "each must be in"),
        (("steep",), "need numbers of degrees"),
    ],
)
def test_bad_slopes_are_named_errors(slopes, message):
    with pytest.raises(StabilityError, match=message):
        compass_envelope(slopes)
