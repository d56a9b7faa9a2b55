r"""Fast single-support model: the reduced dynamics tabulated as Fourier series in q_i.

Rotating the whole robot about the stance foot changes neither its kinetic energy nor its
shape, so for any planar walker whose q_m is an absolute angle and q_i a relative one

* ``D`` and ``B`` depend on q_i only (q_m is cyclic);
* every point's position relative to the stance foot is ``R(q_m) w(q_i)`` with ``w`` the
  position at ``q_m = 0`` and ``R`` the planar rotation.

D, B and the first moment of mass ``M w_com`` are *linear in the link inertias* (uniform rods:
inertia proportional to mass at a fixed centre of mass), so a mass group's contribution can
be tabulated once and rescaled freely (:meth:`TabulatedModel.with_mass_scale`), which the gait
optimisation uses for the femur and tibia masses.

:func:`tabulate` samples ``D``, ``B``, the centre of mass ``w_com``, the swing foot
``w_swing`` and the base origin ``w_base`` on an equispaced q_i grid through Pinocchio (the
exact route of :mod:`biped_pin.dynamics.reduced`) and keeps their Fourier series. The functions are
analytic and 2 pi-periodic in q_i, so the series converge geometrically: with 128 samples the
tabulated D, C qd, G and GRF match the exact route to ~1e-12 (a test checks 1e-10 at random
states). Then, with the Christoffel symbols of a q_i-only D,

.. math:: C(q,\dot q)\dot q = \dot q_i D'(q_i)\dot q - \tfrac12 e_1\,\dot q^T D'(q_i)\dot q,
          \qquad V = -M\,g_{vec}\cdot R(q_m) w_{com}(q_i),

and the ground reaction is Newton's law for the whole robot,
:math:`F = M(\ddot c - g_{vec})`. The frame is the *ground* frame: x along the ground
(downhill for a slope ``gamma > 0``), z normal to it; gravity is
``g_vec = g (sin gamma, -cos gamma)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from biped_pin._checks import INTEGER, NUMBER, door
from biped_pin.conventions import rotate
from biped_pin.model.walker import Walker, mass_matrix, tangent_basis
from biped_pin.model.walker_tangent import analytical_tangent_grid

FloatArray = NDArray[np.float64]

#: Default number of q_i samples of the tabulation (even).
DEFAULT_SAMPLES: int = 128

# Rows of the coefficient table.
_D11, _D12, _D22, _B1, _B2, _CX, _CZ, _SX, _SZ, _OX, _OZ = range(11)


def _perp(v: np.ndarray) -> np.ndarray:
    """J v: v turned by +90 deg."""
    return np.array([-v[1], v[0]])


@dataclass(frozen=True)
class Sample:
    """Tabulated functions of q_i and their first two derivatives at one crank angle."""

    mass_matrix: FloatArray  # D (2, 2)
    mass_matrix_rate: FloatArray  # dD/dq_i (2, 2)
    input_matrix: FloatArray  # B (2,)
    first_moment: FloatArray  # M w_com and derivatives: (3, 2) rows value, d/dq_i, d2/dq_i2 [kg m]
    swing_foot: FloatArray  # (3, 2)
    base: FloatArray  # (3, 2)


@dataclass(frozen=True)
class StanceTable:
    """Fourier coefficients (11, K) of one stance leg's functions of q_i."""

    coefficients: np.ndarray
    orders: np.ndarray

    def evaluate(self, q_i: float) -> Sample:
        """Values and derivatives at ``q_i`` [rad]."""
        e = np.exp(1j * self.orders * q_i)
        ik = 1j * self.orders
        v0 = (self.coefficients @ e).real
        v1 = (self.coefficients @ (ik * e)).real
        v2 = (self.coefficients @ (ik * ik * e)).real
        d = np.array([[v0[_D11], v0[_D12]], [v0[_D12], v0[_D22]]])
        dd = np.array([[v1[_D11], v1[_D12]], [v1[_D12], v1[_D22]]])

        def pts(ix: int, iz: int) -> np.ndarray:
            return np.array([[v0[ix], v0[iz]], [v1[ix], v1[iz]], [v2[ix], v2[iz]]])

        return Sample(d, dd, np.array([v0[_B1], v0[_B2]]), pts(_CX, _CZ), pts(_SX, _SZ), pts(_OX, _OZ))


class Terms(NamedTuple):
    """The terms of eq. (1) at one state (unpacks as ``sample, coriolis, gravity, input_matrix``).

    Attributes:
        sample: The table at q_i (``mass_matrix`` D (2, 2), its rates, first moment, points).
        coriolis: C(q, qd) qd (2,) [N m].
        gravity: G(q) (2,) [N m].
        input_matrix: B (2,) [-].
    """

    sample: Sample
    coriolis: FloatArray
    gravity: FloatArray
    input_matrix: FloatArray


@dataclass(frozen=True)
class TabulatedModel:
    """Tabulated single-support dynamics of a walker (see the module docstring).

    Attributes:
        name: The walker's name.
        total_mass: [kg].
        gravity: |g| [m/s^2].
        slope: Ground slope gamma [rad] (> 0: walking downhill along +x).
        tables: Stance leg -> its Fourier table.
        samples: Number of q_i samples used.
        groups: Mass group -> its contribution to each stance table (see ``with_mass_scale``).
        group_mass: Mass group -> its mass [kg].
        relabel: Stance leg -> Fourier table (8, K) of the relabelling at touchdown, kinematic
            (independent of the masses): cos and sin of the new q_i, cos and sin of the new
            ``q_m - q_m_old``, and the velocity map ``H = P_new S`` (2, 2) row-major, all at
            q_m = 0 (used by :mod:`biped_pin.walking.kernel`).
    """

    name: str
    total_mass: float
    gravity: float
    slope: float
    tables: dict[str, StanceTable] = field(repr=False)
    samples: int = DEFAULT_SAMPLES
    groups: dict[str, dict[str, StanceTable]] = field(default_factory=dict, repr=False)
    group_mass: dict[str, float] = field(default_factory=dict)
    relabel: dict[str, StanceTable] = field(default_factory=dict, repr=False)

    @property
    def gravity_vector(self) -> FloatArray:
        """g_vec in the ground frame (x along the ground, z normal) [m/s^2]."""
        return np.array([self.gravity * math.sin(self.slope), -self.gravity * math.cos(self.slope)])

    def with_slope(self, slope: float) -> TabulatedModel:
        """The same walker on a ground of slope ``slope`` [rad]."""
        return replace(self, slope=float(slope))

    def with_mass_scale(self, **factors: float) -> TabulatedModel:
        """The model with each named mass group's inertias multiplied by its factor (exact: linear).

        Raises:
            KeyError: an unknown group.
        """
        tables = {stance: t.coefficients.copy() for stance, t in self.tables.items()}
        total = self.total_mass
        group_mass = dict(self.group_mass)
        groups = {}
        for name, factor in factors.items():
            if name not in self.groups:
                raise KeyError(f"no mass group {name!r}; groups: {', '.join(self.groups) or 'none'}")
            for stance, contribution in self.groups[name].items():
                tables[stance] = tables[stance] + (factor - 1.0) * contribution.coefficients
            total += (factor - 1.0) * self.group_mass[name]
            group_mass[name] = factor * self.group_mass[name]
        for name, per_stance in self.groups.items():
            f = factors.get(name, 1.0)
            groups[name] = {
                s: StanceTable(readonly_complex(f * t.coefficients), t.orders) for s, t in per_stance.items()
            }
        new_tables = {s: StanceTable(readonly_complex(c), self.tables[s].orders) for s, c in tables.items()}
        return replace(self, tables=new_tables, total_mass=total, groups=groups, group_mass=group_mass)

    # -- dynamics ---------------------------------------------------------------------------
    def terms(self, q: np.ndarray, qd: np.ndarray, stance: str) -> Terms:
        """The terms of eq. (1) at the state (q, qd): the table sample (D, ...), C qd, G, B [SI]."""
        t = self.tables[stance].evaluate(float(q[0]))
        dd = t.mass_matrix_rate
        c_qd = qd[0] * (dd @ qd)
        c_qd[0] -= 0.5 * float(qd @ dd @ qd)
        g_vec = self.gravity_vector
        w, w1 = t.first_moment[0], t.first_moment[1]
        grav = -np.array([g_vec @ rotate(q[1], w1), g_vec @ rotate(q[1], _perp(w))])
        return Terms(t, c_qd, grav, t.input_matrix)

    def acceleration(self, q: np.ndarray, qd: np.ndarray, u: float, stance: str) -> np.ndarray:
        """qdd (2,) of eq. (1) for motor torque ``u`` [N m]."""
        t, c_qd, grav, b = self.terms(q, qd, stance)
        return np.linalg.solve(t.mass_matrix, b * u - c_qd - grav)

    def com_from_foot(self, q: np.ndarray, stance: str) -> FloatArray:
        """Centre of mass relative to the stance foot, ground frame (2,) [m]."""
        result: FloatArray = rotate(q[1], self.tables[stance].evaluate(float(q[0])).first_moment[0]) / self.total_mass
        return result

    def point_state(
        self, which: str, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray | None, stance: str
    ) -> tuple[np.ndarray, ...]:
        """Position, velocity (and acceleration when ``qdd`` is given) of ``"com"``,
        ``"swing_foot"`` or ``"base"`` relative to the stance foot, ground frame."""
        t = self.tables[stance].evaluate(float(q[0]))
        if which == "com":
            return tuple(v / self.total_mass for v in _point_kinematics(t.first_moment, q, qd, qdd))
        w = {"swing_foot": t.swing_foot, "base": t.base}[which]
        return _point_kinematics(w, q, qd, qdd)

    def ground_reaction(
        self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, stance: str, sample: Sample | None = None
    ) -> FloatArray:
        """Force of the ground on the stance foot (F_T, F_N), ground frame [N]: M (c'' - g).

        ``sample`` is the table at q_i when the caller has it already (e.g. from :meth:`terms`).
        """
        t = self.tables[stance].evaluate(float(q[0])) if sample is None else sample
        _, _, first_moment_acc = _point_kinematics(t.first_moment, q, qd, qdd)
        result: FloatArray = first_moment_acc - self.total_mass * self.gravity_vector
        return result

    def angular_momentum(self, q: np.ndarray, qd: np.ndarray, stance: str) -> float:
        """sigma_2 = dL/d qd_m = D_21 qd_i + D_22 qd_m: angular momentum about the stance foot."""
        d = self.tables[stance].evaluate(float(q[0])).mass_matrix
        return float(d[1] @ qd)


def _point_kinematics(w: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray | None) -> tuple[np.ndarray, ...]:
    r"""p = R(q_m) w(q_i) and its time derivatives (J turns by +90 deg, R' = R J)."""
    qm = float(q[1])
    w0, w1, w2 = w[0], w[1], w[2]
    pos = rotate(qm, w0)
    vel = rotate(qm, w1 * qd[0] + _perp(w0) * qd[1])
    if qdd is None:
        return pos, vel
    acc_local = w2 * qd[0] ** 2 + w1 * qdd[0] + 2.0 * _perp(w1) * qd[0] * qd[1] + _perp(w0) * qdd[1] - w0 * qd[1] ** 2
    return pos, vel, rotate(qm, acc_local)


def _sample_stance(walker: Walker, stance: str, grid: np.ndarray) -> np.ndarray:
    model = walker.model
    data = model.createData()
    base_joint = model.getJointId(walker.coordinates[stance].actuated_joint)
    # The base origin: the frame of the planar base's last joint (the body / first leg link).
    base_frame = _base_frame(walker)
    swing = walker.other(stance)
    rows_new = walker.coordinate_rows(swing)
    e_act = np.zeros(model.nv)
    e_act[model.joints[base_joint].idx_v] = 1.0
    rows = np.zeros((19, grid.size))
    fast = analytical_tangent_grid(walker, grid, 0.0, stance)
    configurations = _configurations(walker, grid, stance) if fast is None else fast[0]
    for k, q in enumerate(configurations):
        s = tangent_basis(walker, q, stance, data) if fast is None else fast[1][k]
        m = mass_matrix(model, data, q)
        d = s.T @ m @ s
        b = s.T @ e_act
        com = pin.centerOfMass(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        foot = data.oMf[walker.foot_frames[stance]].translation
        sw = data.oMf[walker.foot_frames[swing]].translation - foot
        base = data.oMf[base_frame].translation - foot
        c = data.mass[0] * (com - foot)  # first moment of mass: linear in the link masses
        rows[:11, k] = [d[0, 0], d[0, 1], d[1, 1], b[0], b[1], c[0], c[2], sw[0], sw[2], base[0], base[2]]
        # Relabelling at touchdown (kinematic): new coordinates and their velocity map.
        new_q = walker.reduced_coordinates(q, swing, data)  # data: forward kinematics of q above
        h = rows_new @ s
        rows[11:, k] = [math.cos(new_q[0]), math.sin(new_q[0]), math.cos(new_q[1]), math.sin(new_q[1])] + [
            h[0, 0],
            h[0, 1],
            h[1, 0],
            h[1, 1],
        ]
    return rows


def _configurations(walker: Walker, grid: np.ndarray, stance: str) -> np.ndarray:
    """Tree configurations (n, nq) at q_m = 0 over the q_i grid: one vectorised call of the
    walker's analytical assembly when it takes arrays, else one call per sample."""
    try:
        qs = np.asarray(walker.configuration(grid, 0.0, stance, (0.0, 0.0)), dtype=np.float64)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        qs = None
    if qs is None or qs.shape != (grid.size, walker.model.nq):
        qs = np.array([walker.configuration(float(q_i), 0.0, stance, (0.0, 0.0)) for q_i in grid])
    return qs


def _base_frame(walker: Walker) -> int:
    """Body frame of the child link of the walker's body joint (the planar base's pitch joint)."""
    model = walker.model
    names = list(model.names)
    jid = model.getJointId(walker.body_joint) if walker.body_joint is not None else 1
    for fid, f in enumerate(model.frames):
        if f.type == pin.FrameType.BODY and f.parentJoint == jid and np.allclose(f.placement.translation, 0.0):
            return fid
    raise ValueError(f"{walker.name}: no body frame at the origin of joint {names[jid]!r}")


def _spectra(walker: Walker, samples: int) -> dict[str, np.ndarray]:
    """Full complex Fourier spectra (11, samples/2 + 1) per stance leg."""
    grid = np.arange(samples) * (2.0 * math.pi / samples)
    out = {}
    for stance in walker.legs:
        rows = _sample_stance(walker, stance, grid)
        spec = np.fft.rfft(rows, axis=1) / samples
        spec[:, 1:] *= 2.0
        spec[:, -1] /= 2.0  # Nyquist term counted once (samples is even)
        out[stance] = spec
    return out


def _truncation(spec: np.ndarray) -> int:
    """Number of orders to keep: the last one above round-off in any row, plus a margin."""
    scale = np.abs(spec).max(axis=1, keepdims=True)
    significant = np.flatnonzero((np.abs(spec) > 1e-16 * scale).any(axis=0))
    return min(spec.shape[1], int(significant[-1]) + 4) if significant.size else 1


@door(walker=Walker, samples=INTEGER, slope=NUMBER)
def tabulate(
    walker: Walker,
    samples: int = DEFAULT_SAMPLES,
    slope: float = 0.0,
    mass_groups: Mapping[str, tuple[str, ...]] | None = None,
) -> TabulatedModel:
    """Builds the :class:`TabulatedModel` of ``walker`` from ``samples`` exact evaluations per stance.

    Args:
        walker: The robot.
        samples: q_i samples per stance leg (even, >= 16).
        slope: Ground slope [rad].
        mass_groups: Optional name -> joints whose child-link inertias form a group that
            :meth:`TabulatedModel.with_mass_scale` can rescale (e.g. ``{"femur": ("right_hip",
            "left_hip")}``); each group costs one more tabulation.

    Raises:
        ValueError: ``samples`` is not an even number >= 16, or a group names an unknown joint.
    """
    if samples < 16 or samples % 2:
        raise ValueError(f"samples must be an even number >= 16, got {samples}")
    full = _spectra(walker, samples)
    keep = max(_truncation(spec[:11]) for spec in full.values())
    orders = np.arange(samples // 2 + 1)[:keep]
    tables = {stance: StanceTable(readonly_complex(spec[:11, :keep]), orders) for stance, spec in full.items()}
    relabel = {stance: StanceTable(readonly_complex(spec[11:, :keep]), orders) for stance, spec in full.items()}
    groups: dict[str, dict[str, StanceTable]] = {}
    group_mass: dict[str, float] = {}
    for name, joints in (mass_groups or {}).items():
        zeroed = scaled_inertias(walker, {joint: 0.0 for joint in joints})
        rest = _spectra(zeroed, samples)
        groups[name] = {
            stance: StanceTable(readonly_complex((full[stance] - rest[stance])[:11, :keep]), orders) for stance in full
        }
        group_mass[name] = float(sum(walker.model.inertias[walker.model.getJointId(j)].mass for j in joints))
    data = walker.model.createData()
    pin.computeTotalMass(walker.model, data)
    gravity = float(np.linalg.norm(walker.model.gravity.linear))
    return TabulatedModel(
        walker.name, float(data.mass[0]), gravity, float(slope), tables, samples, groups, group_mass, relabel
    )


def scaled_inertias(walker: Walker, scales: Mapping[str, float]) -> Walker:
    """A copy of ``walker`` whose joints' child-link inertias are multiplied by ``scales[joint]``.

    Scaling a uniform rod's inertia scales its mass at a fixed centre of mass, so this changes
    link masses the way the paper's optimisation does (m_m, m_9).

    Raises:
        ValueError: an unknown joint or a negative scale.
    """
    model = walker.model.copy()
    for joint, factor in scales.items():
        if not model.existJointName(joint):
            raise ValueError(f"{walker.name}: no joint {joint!r}; joints: {', '.join(model.names[1:])}")
        if not (math.isfinite(factor) and factor >= 0.0):
            raise ValueError(f"inertia scale of {joint!r} must be >= 0, got {factor!r}")
        jid = model.getJointId(joint)
        inertia = model.inertias[jid]
        model.inertias[jid] = pin.Inertia(inertia.mass * factor, inertia.lever.copy(), inertia.inertia * factor)
    return replace(walker, model=model)


def readonly_complex(a: np.ndarray) -> np.ndarray:
    """Read-only complex copy."""
    out = np.array(a, dtype=complex, copy=True)
    out.setflags(write=False)
    return out


__all__ = ["TabulatedModel", "StanceTable", "Sample", "tabulate"]
