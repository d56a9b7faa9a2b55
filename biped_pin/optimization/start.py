"""The default start of the gait optimisation: masses from a zero-dynamics scan, fitted crank_progress, eq. (12)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from biped_pin.errors import BipedPinError
from biped_pin.optimization.problem import GaitPoint, GaitProblem
from biped_pin.optimization.shooting import scaled_models
from biped_pin.stability.zero_dynamics import zero_dynamics
from biped_pin.walking.virtual_constraint import bernstein, crank_progress_constraint

#: Start of the default optimisation, from a zero-dynamics scan: light legs reach the speed.
#: (m_m [kg], m_9 [kg], cubic crank_progress); m_9 is clipped into the problem's bounds.
_SCAN_START: tuple[float, float, tuple[float, ...]] = (0.44, 0.14, (0.05, 0.3))


def fit_progress(progress: Sequence[float], degree: int, gap: float) -> tuple[float, ...]:
    """crank_progress of degree ``degree`` closest (least squares in s) to the Bezier ``progress``.

    Exact (degree elevation) when ``degree`` >= the reference degree; the result is clipped to
    strictly increasing values with steps >= ``gap``.
    """
    ref = np.array([0.0, *progress, 1.0])
    s = np.linspace(0.0, 1.0, 201)
    target = bernstein(ref.size - 1, s) @ ref
    if degree < 2:
        return ()
    basis = bernstein(degree, s)
    rhs = target - basis[:, -1]  # c_0 = 0, c_M = 1
    inner, *_ = np.linalg.lstsq(basis[:, 1:-1], rhs, rcond=None)
    out: list[float] = []
    for k, f in enumerate(inner):
        low = gap * (k + 1) if not out else out[-1] + gap
        out.append(float(min(max(f, low), 1.0 - gap * (degree - 1 - k))))
    return tuple(out)


def zero_dynamics_theta_dot(
    problem: GaitProblem, m_m: float, m_9: float, progress: tuple[float, ...], fallback: float
) -> float:
    """thetadot^- of the zero-dynamics fixed point (eq. (12)) of a gait, clipped into the bounds;
    ``fallback`` when it has none (condition (11) fails) or cannot be evaluated."""
    theta_dot = fallback
    try:
        constraint = crank_progress_constraint(problem.double_support(), progress)
        walker, model = scaled_models(problem, GaitPoint(m_m, m_9, progress, fallback))
        zd = zero_dynamics(walker, model, constraint, walker.other(problem.stance), samples=501)
        if zd.condition_11:
            theta_dot = zd.theta_dot_minus
    except (BipedPinError, ValueError, RuntimeError, np.linalg.LinAlgError):
        pass
    return float(np.clip(theta_dot, *problem.theta_dot_bounds))


def default_start(problem: GaitProblem) -> GaitPoint:
    """The start of the default optimisation (from a zero-dynamics scan).

    m_m = 0.44 kg, m_9 = 0.14 kg (clipped into the bounds; the problem's fixed masses if it has
    them), crank_progress fitted to the cubic (0.05, 0.3) at the problem's degree, and
    thetadot^- of the zero-dynamics fixed point of that gait (eq. (12)); -1.9 rad/s clipped into
    the bounds when the zero dynamics has no fixed point or cannot be evaluated.
    """
    if problem.fixed_masses is not None:
        m_m, m_9 = problem.fixed_masses
    else:
        m_m = float(np.clip(_SCAN_START[0], *problem.femur_mass_bounds))
        m_9 = float(np.clip(_SCAN_START[1], *problem.tibia_mass_bounds))
    progress = fit_progress(_SCAN_START[2], problem.degree, problem.min_progress_gap)
    return GaitPoint(m_m, m_9, progress, zero_dynamics_theta_dot(problem, m_m, m_9, progress, -1.9))
