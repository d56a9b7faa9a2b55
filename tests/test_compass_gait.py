r"""Compass-gait walker against the textbook closed forms (Goswami et al. 1996; Spong), derived here.

The closed forms below are written out from Lagrange's equations in this file and import
nothing from :mod:`biped_pin.model.compass_gait` except the object under test.

Geometry (stance foot at the origin, (x, z) plane, angles counter-clockwise from +x, every leg
angle is the hip -> foot direction, ``e(t) = (cos t, sin t)``, ``n(t) = (-sin t, cos t)``)::

    th_s = q_m            stance leg angle      (~ -pi/2 when vertical)
    th_w = q_m + q_i      swing leg angle       (q_i = th_w - th_s, the actuated relative angle)
    hip          H   = -l e(th_s)
    stance mass  r_s = -a e(th_s)               (a from the foot)
    swing mass   r_w = -l e(th_s) + b e(th_w)   (b from the hip)
    swing foot   P   = -l e(th_s) + l e(th_w)

Velocities: dH = -l dth_s n(th_s), dr_s = -a dth_s n(th_s), dr_w = dH + b dth_w n(th_w), and
n(x) . n(y) = cos(x - y). Kinetic energy in (th_s, th_w):

    T = 1/2 [(m a^2 + (m_h + m) l^2) dth_s^2 - 2 m l b cos(q_i) dth_s dth_w + m b^2 dth_w^2]

With (dth_s, dth_w) = (dq_m, dq_m + dq_i) and c = cos q_i, s = sin q_i, this is 1/2 dq^T D dq:

    D = [[m b^2,              m b^2 - m l b c                             ],
         [m b^2 - m l b c,    m a^2 + (m_h + m) l^2 + m b^2 - 2 m l b c   ]]

D depends on q_i only (q_m is cyclic), dD/dq_i = m l b s [[0, 1], [1, 2]] and dD/dq_m = 0. The
Christoffel symbols C_kj = sum_i 1/2 (d_i D_kj + d_j D_ki - d_k D_ij) dq_i give, with
h = m l b sin q_i,

    C = h [[0,             -dq_m],
           [dq_i + dq_m,    dq_i]]

(check: dD/dt - 2 C = h (dq_i + 2 dq_m) [[0, 1], [-1, 0]] is skew). Potential energy (z up):

    V = g [-(m a + (m_h + m) l) sin q_m + m b sin(q_m + q_i)]
    G = dV/dq = g [m b cos(q_m + q_i),  -(m a + (m_h + m) l) cos q_m + m b cos(q_m + q_i)]

Input: the hip motor torque u acts on the joint ``hip = theta_b - theta_a``. For stance a,
q_i = hip so B = [1, 0]; for stance b, q_i = -hip so B = [-1, 0] (same u, same physics).

Plastic impact at the swing foot P (old stance foot released, Goswami's assumptions). Two
conservation laws, with s = th_s, w = th_w, c = cos(w - s) = cos q_i, pre-impact rates
(ds, dw), post-impact rates W1 (new stance leg = old swing leg, angle w) and W2 (new swing leg
= old stance leg, angle s):

1. angular momentum of the whole robot about P (the only impulse acts at P):
   L_P^- = (m_h l^2 c + 2 m a l c - m a b) ds - m a b dw,
   L_P^+ = (m_h l^2 + m a^2 + m l^2 - m l b c) W1 + (m b^2 - m l b c) W2;
2. angular momentum of the old stance leg (its mass m) about the hip (it only feels the hip
   impulse):  L_H^- = -m a b ds,  L_H^+ = -m l b c W1 + m b^2 W2.

so Q^+ (W1, W2) = Q^- (ds, dw) — Goswami's Q matrices in these coordinates. Relabelled:
q_i^+ = s - w = -q_i, q_m^+ = w = q_m + q_i, dq_m^+ = W1, dq_i^+ = W2 - W1. The ground impulse
is the change of linear momentum m_h dH + m dr_s + m dr_w.

Tolerances (all stated per check): closed form vs Pinocchio / the generic layers, absolute
1e-10 for D [kg m^2], C [kg m^2/s], C dq, G, B [N m], post-impact rates [rad/s] and impulses
[N s] (observed ~1e-13); foot positions 1e-12 m; round-trip angles 1e-12 rad; the
finite-difference Coriolis matrix of :func:`biped_pin.dynamics.reduced.coriolis_matrix` 1e-6
(central differences, step 1e-5).
"""

from __future__ import annotations

import dataclasses
import io
import math

import numpy as np
import pinocchio as pin
import pytest

from biped_pin.errors import DesignError
from biped_pin.model.compass_gait import CompassGait, compass_gait_sidecar, compass_gait_urdf, compass_gait_walker
from biped_pin.model.walker import tangent_map
from biped_pin.output import was_generated, write_text_atomic

TOL = 1e-10  # closed form vs Pinocchio / generic layers (see module docstring)

#: Default parameters (a = b hides a/b swaps) and an asymmetric set that does not.
PARAMS = {
    "textbook": CompassGait(),
    "asymmetric": CompassGait(leg_length=0.9, a=0.35, b=0.55, leg_mass=3.0, hip_mass=7.5, gravity=9.5),
}

#: (q_i, q_m, dq_i, dq_m): legs apart, crossed, nearly closed, far from the ground, pre-impact-like.
STATES = [
    (0.4, -0.5 * math.pi - 0.2, 0.0, 0.0),
    (0.4, -0.5 * math.pi - 0.2, -1.3, 0.9),
    (-0.6, -1.2, 2.1, -0.4),
    (1.1, -2.3, 0.7, 1.7),
    (2.5, -0.4, -3.0, 0.2),
    (0.05, -1.6, 4.0, -2.5),
    (-0.5, -0.5 * math.pi + 0.25, -0.8, -1.1),  # swing foot on the ground ahead (level contact)
]


def _label(p: CompassGait, state, stance: str) -> str:
    q_i, q_m, dq_i, dq_m = state
    return (
        f"{p.leg_length=}, {p.a=}, {p.b=}, stance {stance!r}, q = ({q_i:.3f}, {q_m:.3f}), qd = ({dq_i:.3f}, {dq_m:.3f})"
    )


# --------------------------------------------------------------------------- closed forms


def closed_D(p: CompassGait, q_i: float) -> np.ndarray:
    """D(q) (2, 2) of the module docstring [kg m^2]."""
    ell, a, b, m, m_h = p.leg_length, p.a, p.b, p.leg_mass, p.hip_mass
    c = math.cos(q_i)
    d12 = m * b**2 - m * ell * b * c
    return np.array([[m * b**2, d12], [d12, m * a**2 + (m_h + m) * ell**2 + m * b**2 - 2.0 * m * ell * b * c]])


def closed_C(p: CompassGait, q_i: float, dq_i: float, dq_m: float) -> np.ndarray:
    """Christoffel Coriolis matrix C(q, qd) (2, 2) of the module docstring [kg m^2/s]."""
    h = p.leg_mass * p.leg_length * p.b * math.sin(q_i)
    return h * np.array([[0.0, -dq_m], [dq_i + dq_m, dq_i]])


def closed_G(p: CompassGait, q_i: float, q_m: float) -> np.ndarray:
    """G(q) = dV/dq (2,) of the module docstring [N m]."""
    ell, a, b, m, m_h, g = p.leg_length, p.a, p.b, p.leg_mass, p.hip_mass, p.gravity
    swing = g * m * b * math.cos(q_m + q_i)
    return np.array([swing, -g * (m * a + (m_h + m) * ell) * math.cos(q_m) + swing])


def closed_V(p: CompassGait, q_i: float, q_m: float) -> float:
    """Potential energy V(q) [J], zero at the stance foot's height."""
    ell, a, b, m, m_h, g = p.leg_length, p.a, p.b, p.leg_mass, p.hip_mass, p.gravity
    return g * (-(m * a + (m_h + m) * ell) * math.sin(q_m) + m * b * math.sin(q_m + q_i))


def closed_impact(p: CompassGait, q_i: float, q_m: float, dq_i: float, dq_m: float):
    """Textbook plastic impact: (q^+, dq^+, ground impulse (x, z)) after relabeling."""
    ell, a, b, m, m_h = p.leg_length, p.a, p.b, p.leg_mass, p.hip_mass
    s, w = q_m, q_m + q_i
    ds, dw = dq_m, dq_m + dq_i
    c = math.cos(w - s)
    q_minus = np.array([[m_h * ell**2 * c + 2.0 * m * a * ell * c - m * a * b, -m * a * b], [-m * a * b, 0.0]])
    q_plus = np.array(
        [
            [m_h * ell**2 + m * a**2 + m * ell**2 - m * ell * b * c, m * b**2 - m * ell * b * c],
            [-m * ell * b * c, m * b**2],
        ]
    )
    w1, w2 = np.linalg.solve(q_plus, q_minus @ np.array([ds, dw]))

    def n(t: float) -> np.ndarray:
        return np.array([-math.sin(t), math.cos(t)])

    # Point velocities before (stance foot at rest) and after (new stance foot at rest).
    dh_minus, dh_plus = -ell * ds * n(s), -ell * w1 * n(w)
    v_minus = {"hip": dh_minus, "old_stance": -a * ds * n(s), "old_swing": dh_minus + b * dw * n(w)}
    v_plus = {"hip": dh_plus, "old_stance": dh_plus + b * w2 * n(s), "old_swing": -a * w1 * n(w)}
    masses = {"hip": m_h, "old_stance": m, "old_swing": m}
    impulse = sum(masses[k] * (v_plus[k] - v_minus[k]) for k in masses)
    return np.array([-q_i, q_m + q_i]), np.array([w2 - w1, w1]), impulse


# --------------------------------------------------------------------------- Pinocchio routes


@pytest.fixture(scope="module", params=list(PARAMS))
def case(request):
    p = PARAMS[request.param]
    return p, compass_gait_walker(p)


def _pin_terms(walker, q_i, q_m, dq_i, dq_m, stance):
    """D, C (matrix), C qd, G, B from Pinocchio on the tree, projected with the tangent map."""
    model = walker.model
    data = model.createData()
    q = walker.configuration(q_i, q_m, stance)
    qd = np.array([dq_i, dq_m])
    s, v, gamma = tangent_map(walker, q, qd, stance)
    mass = pin.crba(model, data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    g = pin.computeGeneralizedGravity(model, data, q)
    c_qd = s.T @ (mass @ gamma + pin.nonLinearEffects(model, data, q, v) - g)

    # dS/dt as a matrix: gamma(qd) = sum_jk qd_j qd_k d2q/dq_j dq_k, symmetric, so polarise.
    def gam(x):
        return tangent_map(walker, q, np.asarray(x, float), stance)[2]

    hess = {
        (j, k): 0.5 * (gam(np.eye(2)[j] + np.eye(2)[k]) - gam(np.eye(2)[j]) - gam(np.eye(2)[k]))
        for j in range(2)
        for k in range(2)
    }
    s_dot = np.column_stack([sum(qd[j] * hess[(j, k)] for j in range(2)) for k in range(2)])
    c_full = pin.computeCoriolisMatrix(model, data, q, v)
    c_mat = s.T @ (mass @ s_dot + c_full @ s)
    e_hip = np.zeros(model.nv)
    e_hip[model.joints[model.getJointId("hip")].idx_v] = 1.0
    return {"D": s.T @ mass @ s, "C": c_mat, "Cqd": c_qd, "G": s.T @ g, "B": s.T @ e_hip, "q": q, "v": v}


def _kkt_impact(walker, q_i, q_m, dq_i, dq_m, stance):
    """Plastic impact on the tree: [[M, -J^T], [J, 0]] (v+, impulse) = (M v-, 0), relabelled."""
    model = walker.model
    data = model.createData()
    new = walker.other(stance)
    q = walker.configuration(q_i, q_m, stance)
    _, v_minus, _ = tangent_map(walker, q, np.array([dq_i, dq_m]), stance)
    mass = pin.crba(model, data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    jac = pin.getFrameJacobian(model, data, walker.foot_frames[new], pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[[0, 2]]
    nv = model.nv
    kkt = np.block([[mass, -jac.T], [jac, np.zeros((2, 2))]])
    sol = np.linalg.solve(kkt, np.concatenate([mass @ v_minus, np.zeros(2)]))
    v_plus, impulse = sol[:nv], sol[nv:]
    return walker.reduced_coordinates(q, new), walker.coordinate_rows(new) @ v_plus, impulse, jac @ v_plus


# --------------------------------------------------------------------------- tests: model


def test_joint_order_frames_and_zero_inertia(case):
    p, walker = case
    model = walker.model
    names = [model.names[j] for j in range(1, model.njoints)]
    assert names == ["base_x", "base_z", "base_pitch", "hip"]
    assert [model.joints[j].idx_q for j in range(1, model.njoints)] == [0, 1, 2, 3]
    for leg in ("a", "b"):
        assert model.frames[walker.foot_frames[leg]].name == f"leg_{leg}_foot"
    # leg_b is an exact point mass: zero rotational inertia about its centre of mass.
    inertia_b = model.inertias[model.getJointId("hip")]
    assert inertia_b.mass == pytest.approx(p.leg_mass)
    assert np.array_equal(inertia_b.inertia, np.zeros((3, 3)))
    assert np.allclose(inertia_b.lever, [p.b, 0.0, 0.0], atol=1e-15)
    # leg_a: m_h at the hip and m at b: total mass, and I about the hip = m b^2.
    inertia_a = model.inertias[model.getJointId("base_pitch")]
    assert inertia_a.mass == pytest.approx(p.hip_mass + p.leg_mass, rel=1e-15)
    about_hip = inertia_a.inertia[1, 1] + inertia_a.mass * inertia_a.lever[0] ** 2
    assert about_hip == pytest.approx(p.leg_mass * p.b**2, rel=1e-14)
    assert np.allclose(model.gravity.linear, [0.0, 0.0, -p.gravity], atol=0.0)


def test_tree_mass_matrix_is_positive_definite(case):
    p, walker = case
    data = walker.model.createData()
    for state in STATES:
        for stance in ("a", "b"):
            q = walker.configuration(state[0], state[1], stance)
            mass = pin.crba(walker.model, data, q)
            mass = np.triu(mass) + np.triu(mass, 1).T
            assert np.linalg.eigvalsh(mass).min() > 1e-3, _label(p, state, stance)


@pytest.mark.parametrize("stance", ["a", "b"])
def test_assemble_places_feet_and_round_trips(case, stance):
    p, walker = case
    model = walker.model
    data = model.createData()
    swing = walker.other(stance)
    for state in STATES:
        q_i, q_m = state[:2]
        foot = (0.3, -0.1)
        q = walker.configuration(q_i, q_m, stance, foot)
        pin.framesForwardKinematics(model, data, q)
        stance_xyz = data.oMf[walker.foot_frames[stance]].translation
        swing_xyz = data.oMf[walker.foot_frames[swing]].translation
        th_s, th_w = q_m, q_m + q_i
        hip = np.array(foot) - p.leg_length * np.array([math.cos(th_s), math.sin(th_s)])
        expected_swing = hip + p.leg_length * np.array([math.cos(th_w), math.sin(th_w)])
        assert np.allclose(stance_xyz[[0, 2]], foot, atol=1e-12), _label(p, state, stance)
        assert np.allclose(swing_xyz[[0, 2]], expected_swing, atol=1e-12), _label(p, state, stance)
        assert np.allclose(q[:2], hip, atol=1e-12), f"base does not place the hip: {_label(p, state, stance)}"
        back = walker.reduced_coordinates(q, stance)
        err = [math.remainder(back[0] - q_i, 2 * math.pi), math.remainder(back[1] - q_m, 2 * math.pi)]
        assert np.max(np.abs(err)) < 1e-12, f"round trip {back} != ({q_i}, {q_m}): {_label(p, state, stance)}"
        # Read with the other leg as stance, the same pose has q_i -> -q_i, q_m -> th_w.
        other = walker.reduced_coordinates(q, swing)
        err = [math.remainder(other[0] + q_i, 2 * math.pi), math.remainder(other[1] - th_w, 2 * math.pi)]
        assert np.max(np.abs(err)) < 1e-12, _label(p, state, stance)


@pytest.mark.parametrize("stance", ["a", "b"])
def test_newton_fallback_agrees_with_analytical_assemble(case, stance):
    """The generic projection (assemble=None) reaches the same q (1e-10 rad or m)."""
    p, walker = case
    generic = dataclasses.replace(walker, assemble=None)
    for state in STATES[:5]:
        q_an = walker.configuration(state[0], state[1], stance, (0.2, 0.05))
        q_nw = generic.configuration(state[0], state[1], stance, (0.2, 0.05))
        err = np.abs([math.remainder(x, 2 * math.pi) for x in q_an - q_nw])
        assert err.max() < 1e-10, f"Newton vs analytical differ by {err.max():.3g} at {_label(p, state, stance)}"


def test_replace_does_not_share_the_coordinate_row_cache(case):
    """A walker made with dataclasses.replace and other coordinates gets its own rows."""
    _, walker = case
    assert walker.coordinate_rows("a")[0, 3] == 1.0  # fills walker's cache
    flipped = {leg: dataclasses.replace(c, q_i_sign=-c.q_i_sign) for leg, c in walker.coordinates.items()}
    other = dataclasses.replace(walker, coordinates=flipped)
    assert other.coordinate_rows("a")[0, 3] == -1.0
    assert walker.coordinate_rows("a")[0, 3] == 1.0


def test_reference_q_is_a_level_double_support(case):
    p, walker = case
    data = walker.model.createData()
    pin.framesForwardKinematics(walker.model, data, walker.reference_q)
    a, b = (data.oMf[walker.foot_frames[leg]].translation for leg in ("a", "b"))
    assert np.allclose(a, 0.0, atol=1e-12)
    assert abs(b[2]) < 1e-12 and b[0] > 0.1, "reference swing foot should be on the ground ahead"
    assert walker.reference_q.flags.writeable is False


# --------------------------------------------------------------------------- tests: dynamics


@pytest.mark.parametrize("stance", ["a", "b"])
def test_closed_form_dynamics_match_pinocchio(case, stance):
    p, walker = case
    sign = 1.0 if stance == "a" else -1.0
    for state in STATES:
        q_i, q_m, dq_i, dq_m = state
        got = _pin_terms(walker, q_i, q_m, dq_i, dq_m, stance)
        c_mat = closed_C(p, q_i, dq_i, dq_m)
        expected = {
            "D": closed_D(p, q_i),
            "C": c_mat,
            "Cqd": c_mat @ np.array([dq_i, dq_m]),
            "G": closed_G(p, q_i, q_m),
            "B": np.array([sign, 0.0]),
        }
        for key, value in expected.items():
            err = np.max(np.abs(got[key] - value))
            assert err < TOL, f"{key}: |pinocchio - closed form| = {err:.3g} at {_label(p, state, stance)}"
        energy = pin.computePotentialEnergy(walker.model, walker.model.createData(), got["q"])
        assert abs(energy - closed_V(p, q_i, q_m)) < TOL, _label(p, state, stance)


def test_stance_b_has_the_same_reduced_dynamics(case):
    p, walker = case
    for state in STATES:
        a = _pin_terms(walker, *state, "a")
        b = _pin_terms(walker, *state, "b")
        for key in ("D", "C", "Cqd", "G"):
            err = np.max(np.abs(a[key] - b[key]))
            assert err < TOL, f"{key} differs between stances by {err:.3g} at {_label(p, state, 'a/b')}"
        # Two stances are two computations (different tangent maps): 1e-14, not bit for bit.
        assert np.abs(a["B"] + b["B"]).max() <= 1e-14, _label(p, state, "a/b")


def test_closed_form_is_skew_consistent():
    """Self-check of the closed forms: dD/dt - 2C is skew (finite difference of D, 1e-8)."""
    p = PARAMS["asymmetric"]
    for q_i, _, dq_i, dq_m in STATES:
        h = 1e-6
        d_dot = (closed_D(p, q_i + h * dq_i) - closed_D(p, q_i - h * dq_i)) / (2 * h)
        n = d_dot - 2.0 * closed_C(p, q_i, dq_i, dq_m)
        assert np.max(np.abs(n + n.T)) < 1e-8, f"not skew at q_i = {q_i}"


# --------------------------------------------------------------------------- tests: impact


@pytest.mark.parametrize("stance", ["a", "b"])
def test_closed_form_impact_matches_kkt(case, stance):
    p, walker = case
    for state in STATES:
        q_plus, qd_plus, impulse, foot_velocity = _kkt_impact(walker, *state, stance)
        exp_q, exp_qd, exp_impulse = closed_impact(p, *state)
        label = _label(p, state, stance)
        err_q = [math.remainder(x, 2 * math.pi) for x in q_plus - exp_q]
        assert np.max(np.abs(err_q)) < 1e-12, f"post-impact q {q_plus} != {exp_q} at {label}"
        assert np.max(np.abs(qd_plus - exp_qd)) < TOL, f"post-impact qd {qd_plus} != {exp_qd} at {label}"
        assert np.max(np.abs(impulse - exp_impulse)) < TOL, f"impulse {impulse} != {exp_impulse} at {label}"
        assert np.max(np.abs(foot_velocity)) < 1e-12, f"new stance foot still moves at {label}"


# --------------------------------------------------------------------------- tests: generic layers


@pytest.mark.parametrize("stance", ["a", "b"])
def test_generic_dynamics_layer_matches_closed_forms(case, stance):
    from biped_pin.dynamics import reduced as dynamics

    p, walker = case
    sign = 1.0 if stance == "a" else -1.0
    for state in STATES:
        q_i, q_m, dq_i, dq_m = state
        dyn = dynamics.reduced_dynamics(walker, [q_i, q_m], [dq_i, dq_m], stance=stance)
        c_mat = closed_C(p, q_i, dq_i, dq_m)
        label = _label(p, state, stance)
        checks = {
            "D": (dyn.mass_matrix, closed_D(p, q_i)),
            "C qd": (dyn.coriolis, c_mat @ np.array([dq_i, dq_m])),
            "G": (dyn.gravity, closed_G(p, q_i, q_m)),
            "B": (dyn.input_matrix, np.array([sign, 0.0])),
        }
        for key, (got, expected) in checks.items():
            err = np.max(np.abs(np.asarray(got) - expected))
            assert err < TOL, f"{key}: |dynamics - closed form| = {err:.3g} at {label}"
        c_fd = dynamics.coriolis_matrix(walker, [q_i, q_m], [dq_i, dq_m], stance=stance)
        assert np.max(np.abs(c_fd - c_mat)) < 1e-6, f"finite-difference C at {label}"


@pytest.mark.parametrize("method", ["pinocchio", "reduced"])
@pytest.mark.parametrize("stance", ["a", "b"])
def test_generic_impact_layer_matches_closed_form(case, stance, method):
    from biped_pin.dynamics import impact

    p, walker = case
    for state in STATES:
        result = impact.impact_map(walker, state[:2], state[2:], stance=stance, method=method)
        exp_q, exp_qd, exp_impulse = closed_impact(p, *state)
        label = f"{method}: {_label(p, state, stance)}"
        assert result.stance_after == walker.other(stance)
        err_q = [math.remainder(x, 2 * math.pi) for x in np.asarray(result.q_after) - exp_q]
        assert np.max(np.abs(err_q)) < 1e-12, f"post-impact q at {label}"
        assert np.max(np.abs(result.qd_after - exp_qd)) < TOL, (
            f"post-impact qd {result.qd_after} != {exp_qd} at {label}"
        )
        assert np.max(np.abs(result.impulse - exp_impulse)) < TOL, f"impulse at {label}"


# --------------------------------------------------------------------------- tests: files, params


def test_urdf_is_stamped_parses_and_names_the_tree(tmp_path):
    import yourdfpy

    p = PARAMS["asymmetric"]
    text = compass_gait_urdf(p)
    assert text.startswith("<!-- generated by biped_pin") and "<?xml" not in text
    assert text == compass_gait_urdf(p), "URDF text must be deterministic"
    path = write_text_atomic(tmp_path / "cg.urdf", text)
    assert was_generated(path)
    robot = yourdfpy.URDF.load(io.StringIO(text), load_meshes=False).robot
    joints = {j.name: j for j in robot.joints}
    assert {"base_x", "base_z", "base_pitch", "hip", "leg_a_foot_joint", "leg_b_foot_joint"} == set(joints)
    assert (joints["hip"].parent, joints["hip"].child, joints["hip"].type) == ("leg_a", "leg_b", "revolute")
    for name in ("base_pitch", "hip"):
        assert np.array_equal(joints[name].axis, [0.0, -1.0, 0.0]), name
    assert np.array_equal(joints["base_x"].axis, [1.0, 0.0, 0.0])
    assert np.array_equal(joints["base_z"].axis, [0.0, 0.0, 1.0])
    for leg in ("a", "b"):
        assert np.allclose(joints[f"leg_{leg}_foot_joint"].origin[:3, 3], [p.leg_length, 0.0, 0.0], atol=0.0)


def test_sidecar_matches_the_walker():
    p = PARAMS["asymmetric"]
    side = compass_gait_sidecar(p)
    walker = compass_gait_walker(p)
    assert side["closures"] == [] and side["actuated_joint"] == "hip"
    assert set(side["feet"]) == {"a", "b"}
    for leg, foot in side["feet"].items():
        assert walker.model.frames[walker.foot_frames[leg]].name == foot["frame"]
        assert foot["point"] == [p.leg_length, 0.0, 0.0]
    joints = side["reference_configuration"]["joints"]
    q = [joints[walker.model.names[j]] for j in range(1, walker.model.njoints)]
    assert np.array_equal(q, walker.reference_q)
    assert side["parameters"]["b"] == p.b


@pytest.mark.parametrize(
    "field, value",
    [
        ("leg_length", 0.0),
        ("b", 0.0),
        ("a", -0.1),
        ("a", 0.6),  # a + b != leg_length
        ("leg_mass", 0.0),
        ("hip_mass", -1.0),
        ("gravity", math.nan),
        ("gravity", -9.81),
    ],
)
def test_invalid_parameters_name_the_field(field, value):
    with pytest.raises(DesignError) as info:
        dataclasses.replace(CompassGait(), **{field: value})
    assert info.value.field == field
    assert field in str(info.value)
