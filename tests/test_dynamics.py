"""Reduced single-support dynamics of the paper's biped, checked by independent physics."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from biped_pin.dynamics.reduced import (
    constrained_dynamics,
    coriolis_matrix,
    ground_reaction,
    mass_properties,
    reduced_dynamics,
)
from biped_pin.model.robot import closure_residuals
from biped_pin.model.robot_build import build_robot_model


def _random_states(n: int, seed: int = 7):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(-2.0, -1.1)])
        qd = rng.normal(0.0, 3.0, size=2)
        yield q, qd, rng.choice(["right", "left"]), rng.normal(0.0, 2.0)


def test_mass_matrix_is_spd_over_the_crank_turn_and_independent_of_q_m(walker):
    for q_i in np.linspace(-np.pi, np.pi, 36, endpoint=False):
        d1 = reduced_dynamics(walker, [q_i, -1.3]).mass_matrix
        d2 = reduced_dynamics(walker, [q_i, -1.9]).mass_matrix
        assert np.array_equal(d1, d1.T), f"D not symmetric at q_i = {q_i:.3f}"
        assert np.linalg.eigvalsh(d1).min() > 0.0, f"D not positive definite at q_i = {q_i:.3f}"
        # q_m is cyclic: D depends on q_i only (relative 1e-12: round-off of two assemblies).
        assert np.allclose(d1, d2, rtol=1e-12, atol=1e-14), f"D depends on q_m at q_i = {q_i:.3f}"


def test_d_dot_minus_2c_is_skew_symmetric(walker):
    step = 1e-5
    for q, qd, stance, _ in _random_states(5):
        c = coriolis_matrix(walker, q, qd, stance)
        d_dot = (
            reduced_dynamics(walker, q + step * qd, stance=stance).mass_matrix
            - reduced_dynamics(walker, q - step * qd, stance=stance).mass_matrix
        ) / (2 * step)
        n = d_dot - 2 * c
        assert np.abs(n + n.T).max() <= 1e-7 * max(1.0, np.abs(d_dot).max()), f"at q = {q}, qd = {qd}"
        # The Christoffel C reproduces the projected velocity term C qd (two routes).
        dyn = reduced_dynamics(walker, q, qd, stance)
        assert c @ qd == pytest.approx(dyn.coriolis, rel=1e-6, abs=1e-8), f"at q = {q}, qd = {qd}"


def test_gravity_is_the_gradient_of_the_potential_energy(walker):
    h = 1e-6
    for q, _, stance, _ in _random_states(6, seed=3):
        dyn = reduced_dynamics(walker, q, stance=stance)
        grad = np.zeros(2)
        for j in range(2):
            e = np.zeros(2)
            e[j] = h
            vp = mass_properties(walker, walker.configuration(*(q + e), stance)).potential_energy
            vm = mass_properties(walker, walker.configuration(*(q - e), stance)).potential_energy
            grad[j] = (vp - vm) / (2 * h)
        assert dyn.gravity == pytest.approx(grad, rel=1e-7, abs=1e-8), f"at q = {q}, stance {stance}"


def test_input_matrix_is_unit_on_the_crank(walker):
    for q, _, stance, _ in _random_states(4):
        assert reduced_dynamics(walker, q, stance=stance).input_matrix == pytest.approx([1.0, 0.0], abs=1e-12)


def test_reduced_and_full_constrained_accelerations_agree(walker):
    """Two routes: S^T-projected ODE vs pin.constraintDynamics on the full tree (rel 1e-8)."""
    for q, qd, stance, u in _random_states(12):
        dyn = reduced_dynamics(walker, q, qd, stance)
        full = constrained_dynamics(walker, dyn, u)
        reduced = dyn.acceleration(u)
        scale = np.abs(reduced).max()
        assert np.abs(full.qdd - reduced).max() <= 1e-8 * scale, f"q = {q}, qd = {qd}, u = {u}, {stance}"
        assert full.closure_acceleration_residual <= 1e-8 * max(1.0, scale)
        grf = ground_reaction(walker, dyn, u)
        assert grf.normal == pytest.approx(full.ground_reaction.normal, rel=1e-8)
        assert grf.tangential == pytest.approx(full.ground_reaction.tangential, rel=1e-8, abs=1e-8)


def test_static_ground_reaction_carries_the_weight(walker):
    """At rest with the crank held (u balancing gravity on q_i), the GRF's vertical part is
    m g minus the CoM's vertical acceleration times m: check with the computed acceleration."""
    dyn = reduced_dynamics(walker, [0.5, -1.57])
    u = float(dyn.gravity[0])  # holds q_i: qdd_i is not zero in general, so check Newton's law
    grf = ground_reaction(walker, dyn, u)
    props = mass_properties(walker, dyn.q_full)
    qdd = dyn.acceleration(u)
    h = 1e-5

    def com(t: float) -> np.ndarray:
        """CoM along q(t) = q + qdd t^2 / 2 (at rest: the CoM acceleration at t = 0 is exact)."""
        return mass_properties(walker, walker.configuration(*(dyn.q + 0.5 * t**2 * qdd), "right")).com_world

    com_acc = (com(h) - 2 * com(0.0) + com(-h)) / h**2
    assert grf.normal == pytest.approx(props.total_mass * (9.81 + com_acc[1]), rel=1e-4)
    assert grf.tangential == pytest.approx(props.total_mass * com_acc[0], abs=1e-3)


def _simulate(walker, q0, qd0, t_end, stance="right"):
    def rhs(_, x):
        dyn = reduced_dynamics(walker, x[:2], x[2:], stance)
        return np.concatenate([x[2:], dyn.acceleration(0.0)])

    return solve_ivp(
        rhs,
        (0.0, t_end),
        np.concatenate([q0, qd0]),
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
        dense_output=False,
        t_eval=np.linspace(0.0, t_end, 11),
    )


@pytest.mark.slow
def test_passive_single_support_conserves_energy_and_keeps_loops_closed(walker):
    q0, qd0 = np.array([1.0, -1.45]), np.array([-4.0, -0.8])
    sol = _simulate(walker, q0, qd0, 0.5)
    assert sol.success, sol.message
    energies = []
    robot = build_robot_model()
    for x in sol.y.T:
        dyn = reduced_dynamics(walker, x[:2], x[2:])
        energies.append(mass_properties(walker, dyn.q_full, dyn.v_full).energy)
        assert max(closure_residuals(robot, dyn.q_full).values()) <= 1e-10
    energies = np.array(energies)
    assert np.abs(energies - energies[0]).max() <= 1e-8 * abs(energies[0]), energies - energies[0]


def test_unassemblable_or_bad_state_is_a_clear_error(walker):
    with pytest.raises(ValueError, match="finite"):
        reduced_dynamics(walker, [np.nan, -1.5])
    with pytest.raises(ValueError, match="shape"):
        reduced_dynamics(walker, [0.1, -1.5, 0.0])
