"""The motor in the gait problem: reflected rotor inertia on the crank, motor mass at O.

Independent references: Pinocchio's ``crba`` on :func:`biped_pin.model.walker.with_motor`'s
walker (the armature adds exactly J on the crank joint's diagonal), the design's mass sum, and
today's motor-free evaluation.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from biped_pin.errors import OptimizationError
from biped_pin.model.walker import with_motor
from biped_pin.model.walker_build import paper_walker
from biped_pin.optimization.problem import GaitProblem
from biped_pin.optimization.shooting import base_models, evaluate, scaled_models
from biped_pin.optimization.shooting_gradients import OUTPUTS, shooting_gradients
from biped_pin.optimization.start import default_start

J, M = 0.004, 0.3
PROBLEM = GaitProblem(rtol=1e-12, atol=1e-12)
MOTOR = GaitProblem(rtol=1e-12, atol=1e-12, rotor_inertia=J, motor_mass=M)


@pytest.mark.parametrize("name", ["rotor_inertia", "motor_mass"])
@pytest.mark.parametrize("value", [-1e-3, float("nan"), float("inf"), "0.1", True])
def test_motor_numbers_must_be_finite_and_not_negative(name, value):
    with pytest.raises(OptimizationError, match=f"{name}: must be a finite number >= 0"):
        GaitProblem(**{name: value})


def test_zero_motor_reproduces_the_motor_free_evaluation():
    point = default_start(PROBLEM)
    bare = evaluate(PROBLEM, point)
    zero = evaluate(GaitProblem(rtol=1e-12, atol=1e-12, rotor_inertia=0.0, motor_mass=0.0), point)
    assert zero.cost == pytest.approx(bare.cost, rel=1e-12)
    for name, value in bare.residuals.items():
        assert zero.residuals[name] == pytest.approx(value, rel=1e-12, abs=1e-12)


def test_rotor_inertia_adds_exactly_j_to_the_crank_diagonal_of_the_mass_matrix():
    """Reference: crba of the with_motor walker minus crba of the bare one is J at the crank only,
    and the tabulated reduced matrix's crank diagonal D_ii rises by J (its other entries stay)."""
    point = default_start(MOTOR)
    walker, _ = scaled_models(MOTOR, point)
    bare_walker, _ = scaled_models(PROBLEM, point)
    ref = with_motor(bare_walker, J, 0.0)  # the armature alone
    q = bare_walker.configuration(0.3, 0.0, "right", (0.0, 0.0))
    bare = bare_walker.model
    diff = pin.crba(ref.model, ref.model.createData(), q) - pin.crba(bare, bare.createData(), q)
    crank = ref.model.joints[ref.model.getJointId(ref.actuated_joint)].idx_v
    expected = np.zeros_like(diff)
    expected[crank, crank] = J
    assert np.abs(np.triu(diff) - np.triu(expected)).max() < 1e-12
    assert np.array_equal(walker.model.armature, ref.model.armature)
    assert np.array_equal(with_motor(paper_walker(PROBLEM.design), J, M).model.armature, walker.model.armature)
    _, mass_only = base_models(MOTOR.design, MOTOR.samples, 0.0, M)  # the same motor mass, no rotor
    _, with_rotor = base_models(MOTOR.design, MOTOR.samples, J, M)
    for q_i in (0.0, 1.0, 2.5, 4.0):
        d, d_bare = (m.tables["right"].evaluate(q_i).mass_matrix for m in (with_rotor, mass_only))
        assert d - d_bare == pytest.approx(np.array([[J, 0.0], [0.0, 0.0]]), abs=1e-12)


def test_motor_mass_adds_exactly_m_to_the_total_mass_and_its_weight_to_the_scales():
    _, model = base_models(MOTOR.design, MOTOR.samples, J, M)
    _, bare = base_models(PROBLEM.design, PROBLEM.samples)
    assert model.total_mass - bare.total_mass == pytest.approx(M, abs=1e-12)
    assert MOTOR.total_mass == pytest.approx(PROBLEM.design.total_mass() + M, abs=1e-12)
    g = PROBLEM.design.gravity
    assert MOTOR.scales()["normal_force"] - PROBLEM.scales()["normal_force"] == pytest.approx(M * g, rel=1e-12)


def test_motor_changes_the_step_and_its_exact_gradients_match_central_differences():
    point = default_start(MOTOR)
    bare, motor = evaluate(PROBLEM, point), evaluate(MOTOR, point)
    assert motor.step_time != pytest.approx(bare.step_time, rel=1e-6)  # the motor is in the step
    values, jac = shooting_gradients(MOTOR, point)
    rows = [k for k, name in enumerate(OUTPUTS) if name != "power"]
    x = point.vector(MOTOR)

    def outputs(v):
        ev = evaluate(MOTOR, v)
        merged = {"cost": ev.cost, **ev.residuals, **ev.margins}
        return np.array([merged[OUTPUTS[k]] for k in rows])

    assert np.abs(values[rows] - outputs(x)).max() <= 1e-9 * max(1.0, np.abs(outputs(x)).max())
    for j in range(x.size):
        h = 1e-5 * max(abs(x[j]), 0.1)
        e = np.zeros(x.size)
        e[j] = h
        fd = (outputs(x + e) - outputs(x - e)) / (2 * h)
        scale = np.abs(jac[rows]).max(axis=1)
        assert np.all(np.abs(jac[rows, j] - fd) <= 1e-6 * np.maximum(scale, 1e-12)), j


def test_a_sweep_point_carries_the_motor_into_its_gait_problem():
    from biped_pin.studies.gait_point import point_problem
    from biped_pin.studies.spec import parse_spec

    spec = parse_spec({"parameters": {"rotor_inertia": {"values": [0.0, J]}, "motor_mass": {"values": [M]}}})
    problems = [point_problem(p, spec.base) for p in spec.points()]
    assert [(p.rotor_inertia, p.motor_mass) for p in problems] == [(0.0, M), (J, M)]
    assert point_problem({}, {}).rotor_inertia == 0.0 and point_problem({}, {}).motor_mass == 0.0


def test_verify_certifies_a_motored_optimum_on_the_motored_walker():
    """The optimum of the motored problem is a periodic orbit of the motored walker: verify's
    fixed point sits on the optimum's post-impact state; the same gait on the bare walker
    (the motor dropped from the problem) is not periodic there."""
    from dataclasses import replace

    from biped_pin.optimization.solve import optimize
    from biped_pin.optimization.verify import verify

    problem = GaitProblem(fixed_masses=(0.333, 0.2), degree=3, rotor_inertia=0.01, motor_mass=0.3)
    result = optimize(problem, max_iter=30)
    assert result.success
    motored = verify(result, steps=2)
    assert motored.stable and motored.walked
    assert motored.shooting_offset < 1e-3  # the scalar shooting's orbit is the full-order one
    bare = verify(replace(result, problem=replace(problem, rotor_inertia=0.0, motor_mass=0.0)), steps=2)
    assert not (bare.fixed_point is not None and bare.shooting_offset < 1e-2)


def test_a_motored_step_obeys_the_work_energy_theorem():
    """The motor's work over a simulated step, the integral of u dq_i, equals the change of the
    mechanical energy E = KE + PE from Pinocchio's energy functions on the full tree.

    This is independent of the tabulated reduced D(q) that the simulation integrates. It covers
    the rotor, whose kinetic energy Pinocchio counts as 1/2 J v_crank^2 (checked first), and the
    motor mass at O. The discrepancy with J = 0.01 kg m^2 is below 1e-4 J, against about 1.2 J
    of work."""
    from biped_pin.model.walker import tangent_map
    from biped_pin.walking.simulation import simulate
    from biped_pin.walking.trajectory import SimulationOptions
    from biped_pin.walking.virtual_constraint import crank_progress_constraint

    problem = GaitProblem(rtol=1e-12, atol=1e-12, rotor_inertia=0.01, motor_mass=M)
    point = default_start(problem)
    walker, model = scaled_models(problem, point)
    bare, _ = scaled_models(PROBLEM, point)
    constraint = crank_progress_constraint(problem.double_support(), point.crank_progress)
    opts = SimulationOptions(steps=1, mu=1e6, rtol=1e-12, atol=1e-12, sample_dt=0.0005)
    start = evaluate(problem, point).post_impact_state
    walk = simulate(walker, model, constraint, problem.controller, start, problem.stance, opts)
    assert walk.completed
    tree, data = walker.model, walker.model.createData()
    crank = tree.joints[tree.getJointId(walker.actuated_joint)].idx_v
    energy = []
    for k in np.flatnonzero(walk.step == 0):
        q = walker.configuration(walk.q[k, 0], walk.q[k, 1], problem.stance, (walk.stance_foot_x[k], 0.0))
        _, v, _ = tangent_map(walker, q, walk.qd[k], problem.stance)
        if k == 0:  # the rotor's kinetic energy is in Pinocchio's (the armature, 1/2 J v^2)
            with_rotor_only = with_motor(bare, 0.01, 0.0).model
            rotor = pin.computeKineticEnergy(with_rotor_only, with_rotor_only.createData(), q, v)
            rotor -= pin.computeKineticEnergy(bare.model, bare.model.createData(), q, v)
            assert rotor == pytest.approx(0.5 * 0.01 * v[crank] ** 2, rel=1e-12)
        energy.append(pin.computeKineticEnergy(tree, data, q, v) + pin.computePotentialEnergy(tree, data, q))
    sel = walk.step == 0
    t, power = walk.t[sel], walk.power[sel]
    work = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(t))])  # trapezoid
    assert work[-1] > 0.5  # the motor does real work over the step [J]
    assert np.abs(np.asarray(energy) - energy[0] - work).max() < 1e-3 * abs(work[-1])
