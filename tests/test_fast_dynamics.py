"""The analytical fast path of the exact dynamics against the general (reference) route it replaces.

``reduced_dynamics`` of the paper biped takes q, S and gamma from the closed-form kinematics
(scalar, complex step for gamma) instead of ``walker.configuration`` and the constraint
Jacobians' linear solves; ``reduced_dynamics_reference`` keeps the general route.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from biped_pin.dynamics.reduced import reduced_dynamics, reduced_dynamics_reference
from biped_pin.dynamics.tabulated import tabulate
from biped_pin.mechanism.joint_map import biped_joint_coordinates_scalar, joint_coordinates
from biped_pin.mechanism.kinematics import leg_kinematics
from biped_pin.mechanism.kinematics_scalar import leg_kinematics_scalar
from biped_pin.model.walker import tangent_basis, tangent_map, with_motor
from biped_pin.model.walker_tangent import analytical_tangent, analytical_tangent_grid

FIELDS = ("mass_matrix", "coriolis", "gravity", "input_matrix", "q_full", "v_full", "tangent", "gamma")
TOL = 1e-12


def _random_states(n: int, seed: int):
    rng = np.random.default_rng(seed)
    for k in range(n):
        stance = ("right", "left")[k % 2]
        q = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(-0.6, 0.6)])
        qd = rng.normal(size=2) * 4.0
        foot = (float(rng.normal()), float(rng.normal()))
        yield stance, q, qd, foot


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(1.0, float(np.max(np.abs(b)))))


def test_scalar_leg_kinematics_equals_the_vectorised_one(walker):
    g = walker.design.geometry
    for q in np.linspace(-np.pi, np.pi, 37):
        ref, fast = leg_kinematics(g, q), leg_kinematics_scalar(g, q)
        for name in ("femur", "femur_coupler", "tibia", "tibia_coupler"):
            assert abs(getattr(fast, name).real - float(ref.angles[name])) < TOL
            assert abs(getattr(fast, f"{name}_rate").real - float(ref.angle_rates[name])) < TOL
        assert _relative([z.real for z in fast.foot], ref.points["P"]) < TOL
        assert _relative([z.real for z in fast.foot_rate], ref.point_rates["P"]) < TOL


def test_complex_step_of_the_scalar_kinematics_is_the_derivative(walker):
    """Im f(q + i h)/h of the angles equals their closed-form rates."""
    g = walker.design.geometry
    for q in np.linspace(-3.0, 3.0, 13):
        fast = leg_kinematics_scalar(g, complex(q, 1e-30))
        for name in ("femur", "femur_coupler", "tibia", "tibia_coupler"):
            assert abs(getattr(fast, name).imag / 1e-30 - getattr(fast, f"{name}_rate").real) < 1e-11


def test_scalar_joint_map_equals_joint_coordinates(walker):
    g = walker.design.geometry
    for stance, q, _, foot in _random_states(12, 1):
        values, rates = joint_coordinates(g, q[0], q[1], stance=stance, stance_foot=foot)
        fast = biped_joint_coordinates_scalar(g, q[0], q[1], stance, foot)
        assert fast.regular
        assert set(fast.values) == set(values)
        for name, value in values.items():
            got = complex(fast.values[name]).real
            if name in ("base_x", "base_z"):
                assert abs(got - float(value)) < TOL, name
            else:  # angles: joint_coordinates wraps them, the scalar map does not
                assert abs(np.exp(1j * got) - np.exp(1j * float(value))) < TOL, name
            assert _relative([complex(r).real for r in fast.rates[name]], rates[name]) < TOL, name


def test_fast_reduced_dynamics_equals_the_reference_route(walker):
    """D, C qd, G, B, q, v, S and gamma at 40 random states of both stance legs, to 1e-12."""
    for stance, q, qd, foot in _random_states(40, 2):
        assert analytical_tangent(walker, q, qd, stance, foot) is not None
        fast = reduced_dynamics(walker, q, qd, stance, foot)
        ref = reduced_dynamics_reference(walker, q, qd, stance, foot)
        for name in FIELDS:
            assert _relative(getattr(fast, name), getattr(ref, name)) < TOL, (stance, q, qd, name)


def test_fast_gamma_equals_the_constraint_solve(walker):
    """gamma from the complex step equals tangent_map's [J_c; P] solve at the same configuration."""
    for stance, q, qd, foot in _random_states(10, 3):
        q_full, s, v, gamma = analytical_tangent(walker, q, qd, stance, foot)
        s_ref, v_ref, gamma_ref = tangent_map(walker, q_full, qd, stance)
        assert _relative(s, s_ref) < TOL and _relative(v, v_ref) < TOL and _relative(gamma, gamma_ref) < TOL


def test_fast_path_follows_model_changes_and_declines_other_coordinates(walker):
    """A motor (armature, point mass) changes the dynamics on both routes alike; a walker whose
    q_m is read off another link is not the paper biped's map, so it takes the reference route."""
    motor = with_motor(walker, 0.01, 0.3)
    q, qd = np.array([0.4, 0.1]), np.array([2.0, -1.0])
    fast, ref = reduced_dynamics(motor, q, qd, "left"), reduced_dynamics_reference(motor, q, qd, "left")
    for name in FIELDS:
        assert _relative(getattr(fast, name), getattr(ref, name)) < TOL
    assert _relative(fast.mass_matrix, reduced_dynamics(walker, q, qd, "left").mass_matrix) > 1e-4
    coords = dict(walker.coordinates)
    coords["right"] = dataclasses.replace(coords["right"], stance_link="right_tibia")
    other = dataclasses.replace(walker, coordinates=coords)
    assert analytical_tangent(other, q, qd, "right") is None
    no_design = dataclasses.replace(walker, design=None)
    assert analytical_tangent(no_design, q, qd, "right") is None


def test_analytical_tangent_grid_equals_the_per_sample_route(walker):
    grid = np.linspace(0.0, 2.0 * np.pi, 24, endpoint=False)
    for stance in walker.legs:
        qs, s = analytical_tangent_grid(walker, grid, 0.0, stance)
        for k, q_i in enumerate(grid):
            q_ref = walker.configuration(float(q_i), 0.0, stance)
            assert _relative(qs[k], q_ref) < TOL
            assert _relative(s[k], tangent_basis(walker, q_ref, stance)) < TOL


def test_tabulation_fast_path_equals_the_reference_route(walker):
    """The same Fourier tables (dynamics and relabelling) with and without the analytical path
    (a walker without its design takes the per-sample constraint solves), to 1e-12 of each row."""
    fast = tabulate(walker, samples=32)
    ref = tabulate(dataclasses.replace(walker, design=None), samples=32)
    for stance in walker.legs:
        for tables in ("tables", "relabel"):
            a, b = getattr(fast, tables)[stance].coefficients, getattr(ref, tables)[stance].coefficients
            scale = np.maximum(1.0, np.abs(b).max(axis=1, keepdims=True))
            assert a.shape == b.shape and np.max(np.abs(a - b) / scale) < TOL
