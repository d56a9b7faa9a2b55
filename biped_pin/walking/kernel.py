r"""Compiled closed-loop right-hand side, ground reaction, event functions and impact map.

The hot inner loop of every study ("simulate one closed-loop step") evaluated without Python:
numba ``njit`` functions over plain arrays packed once per model and gait (:func:`pack`; the kernels take them as one
:class:`Tables`), cached on disk where a folder is writable (see :mod:`biped_pin.walking._kernel_cache`). They
implement the same equations as the reference route they are tested against (:mod:`biped_pin.dynamics.tabulated`,
:mod:`biped_pin.walking.control`, :mod:`biped_pin.walking.virtual_constraint`, and for the impact
:mod:`biped_pin.dynamics.impact`, route ``"reduced"``), term by term:

* the tabulated D, dD/dq_i, B, first moment of mass ``M w_com``, swing foot and base as
  Fourier series in q_i (values and two derivatives by the angle-addition recurrence);
* :math:`C\dot q = \dot q_i D'\dot q - \tfrac12 e_1 \dot q^T D'\dot q`,
  :math:`G = -(g\cdot R w_{com}', g\cdot R J w_{com}) M`;
* the Bezier h_d and its two derivatives, the output y (wrapped to [-pi, pi)), computed torque
  or PD, :math:`\ddot q = a_0 + b u`;
* the ground reaction :math:`F = M(\ddot c - g_{vec})`;
* the plastic impact (in :mod:`biped_pin.walking.kernel_impact`, with the push) in the extended
  coordinates (q_i, q_m, x, z) built from the same tables
  (:math:`D_e = [[D, M A^T], [M A, M I]]`, A the CoM Jacobian; J_e the swing foot's), and the
  relabelling from tabulated cos/sin of the new coordinates and the velocity map
  :math:`H = P_{new} S`.

Status codes returned by the kernels are the ``ST_*`` constants.

Why numba: the right-hand side is a few hundred flops on a 4-state system with branches
(events, controller switch, angle wrapping); numba compiles that plain-array code to machine
code with no per-call overhead, keeps the DOP853 integrator of today's route step for step (so
the compiled walk reproduces the reference one to round-off rather than to a tolerance), and
needs no symbolic re-modelling. CasADi would give exact sensitivities for free but needs the
tabulated model, controller and events rebuilt as an expression graph and its integrators do
not reproduce scipy's DOP853 events; its per-call overhead from Python is also larger than
this RHS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from math import comb
from typing import NamedTuple

import numpy as np
from numba import njit

from biped_pin.dynamics.tabulated import TabulatedModel
from biped_pin.walking._kernel_cache import configure
from biped_pin.walking.control import ComputedTorque, Controller, Passive, PDControl
from biped_pin.walking.trajectory import SimulationOptions
from biped_pin.walking.virtual_constraint import VirtualConstraint

#: True when the kernels are cached on disk, False when compiled in memory (no writable folder; see _kernel_cache).
CACHE = configure()

TWO_PI = 2.0 * math.pi

#: Rows of the packed tables: 11 dynamics rows (see dynamics.tabulated), then 8 relabel rows.
N_DYN = 11
R_COSA, R_SINA, R_COSB, R_SINB, R_H00, R_H01, R_H10, R_H11 = range(11, 19)
N_ROWS = 19

# Indices of the parameter vector.
P_MASS, P_GX, P_GZ, P_MU = 0, 1, 2, 3
P_ARM_S, P_SWING_AHEAD, P_IGNORE_PASS, P_MIN_BASE, P_CHECK = 4, 5, 6, 7, 8
P_RTOL, P_ATOL, P_MAX_T, P_CTRL, P_KP, P_KD = 9, 10, 11, 12, 13, 14
P_TPLUS, P_TMINUS, P_HAS_VC, P_MAX_STEPS = 15, 16, 17, 18
#: Height of the ground at the touchdown point above the stance foot's [m] (0: level ground; a
#: rollout's step up or down, :mod:`biped_pin.walking.rollout`).
P_GROUND = 19
#: 1 when the computed torque uses its own model (stance indices + NOMINAL_OFFSET of the tables):
#: model error, the controller built from the nominal design and the plant from another.
P_NOMINAL = 20
#: A push of the step (:mod:`biped_pin.walking.disturbances`): its time after the step's start [s] and
#: its impulse (x, z) at the base origin, ground frame [N s] (0, 0: no push).
P_PUSH_T, P_PUSH_X, P_PUSH_Z = 21, 22, 23
N_PAR = 24

#: Offset of the controller's own tables' stance indices (after the plant's two legs).
NOMINAL_OFFSET = 2

CTRL_PASSIVE, CTRL_PD, CTRL_CT = 0, 1, 2

#: Status codes of the kernels.
ST_OK, ST_CONTROL, ST_NONFINITE = 0, 1, 2


class Tables(NamedTuple):
    """The model as the kernels take it, one argument (a numba named tuple) for the five arrays of a
    :class:`Packed` (meanings there); the per-evaluation functions (:func:`closed_loop`) take them unpacked."""

    re: np.ndarray
    im: np.ndarray
    par: np.ndarray
    alphas: np.ndarray
    binom: np.ndarray


@dataclass(frozen=True)
class Packed:
    """One model + gait as the arrays the kernels read.

    Attributes:
        re: Real parts of the Fourier coefficients (2, 19, K), stance index first; (4, 19, K)
            with the controller's own model (``ComputedTorque.model``) at stance indices 2, 3.
        im: Imaginary parts, shaped like ``re``.
        par: Scalar parameters (24,) at the ``P_*`` indices.
        alphas: Bezier coefficients (M + 1,) [rad] (one zero for a passive walker).
        binom: Binomial rows (3, M + 1): C(M, k), C(M - 1, k), C(M - 2, k).
        legs: Stance leg names in index order.
    """

    re: np.ndarray
    im: np.ndarray
    par: np.ndarray
    alphas: np.ndarray
    binom: np.ndarray
    legs: tuple[str, ...]

    def stance_index(self, stance: str) -> int:
        """Index of the stance leg ``stance`` in the tables."""
        return self.legs.index(stance)

    @cached_property
    def tables(self) -> Tables:
        """The five arrays as the kernels' first argument (built once per pack)."""
        return Tables(self.re, self.im, self.par, self.alphas, self.binom)

    @property
    def table_shape(self) -> tuple[int, ...]:
        """Shape of the Fourier tables ``re`` and ``im`` (a direction of a complex step has it)."""
        return tuple(self.re.shape)


def pack(
    model: TabulatedModel,
    constraint: VirtualConstraint | None,
    controller: Controller,
    options=None,
) -> Packed:
    """Packs a tabulated model (with its relabel tables), h_d, controller and options.

    Args:
        model: From :func:`biped_pin.dynamics.tabulated.tabulate` (must carry ``relabel`` tables).
        constraint: h_d, or None (passive).
        controller: ComputedTorque, PDControl or Passive.
        options: :class:`biped_pin.walking.simulation.SimulationOptions` (None: defaults).

    Raises:
        ValueError: the model has no relabel tables (not made by :func:`tabulate`).
    """
    opts = options or SimulationOptions()
    legs = tuple(model.tables)
    if set(model.relabel) != set(legs):
        raise ValueError(f"{model.name}: the model has no relabel tables; build it with dynamics.tabulated.tabulate")
    k = model.tables[legs[0]].coefficients.shape[1]
    nominal = controller.model if isinstance(controller, ComputedTorque) and constraint is not None else None
    if nominal is not None and (tuple(nominal.tables) != legs or nominal.tables[legs[0]].coefficients.shape[1] != k):
        raise ValueError(
            f"controller.model {nominal.name}: its legs {tuple(nominal.tables)} and harmonics must be the plant's "
            f"{legs} (tabulate both walkers with the same samples)"
        )
    coef = np.zeros((len(legs) * (1 if nominal is None else 2), N_ROWS, k), dtype=complex)
    for n, leg in enumerate(legs):
        coef[n, :N_DYN] = model.tables[leg].coefficients
        coef[n, N_DYN:] = model.relabel[leg].coefficients
        if nominal is not None:
            coef[NOMINAL_OFFSET + n, :N_DYN] = nominal.tables[leg].coefficients
    par = np.zeros(N_PAR)
    par[P_NOMINAL] = float(nominal is not None)
    g_vec = model.gravity_vector
    par[P_MASS], par[P_GX], par[P_GZ] = model.total_mass, g_vec[0], g_vec[1]
    par[P_MU], par[P_ARM_S], par[P_SWING_AHEAD] = opts.mu, opts.touchdown_after_s, opts.min_swing_ahead
    par[P_IGNORE_PASS], par[P_MIN_BASE] = float(opts.ignore_ground_pass), opts.min_base_height
    par[P_CHECK], par[P_RTOL], par[P_ATOL] = float(opts.check_contact), opts.rtol, opts.atol
    par[P_MAX_T], par[P_MAX_STEPS] = opts.max_step_time, float(getattr(opts, "max_integrator_steps", 20000))
    if constraint is None or isinstance(controller, Passive):
        par[P_CTRL] = CTRL_PASSIVE
    elif isinstance(controller, PDControl):
        par[P_CTRL] = CTRL_PD
    elif isinstance(controller, ComputedTorque):
        par[P_CTRL] = CTRL_CT
    else:
        raise ValueError(f"unknown controller {controller!r}")
    if not isinstance(controller, Passive):
        par[P_KP], par[P_KD] = controller.kp, controller.kd
    if constraint is not None:
        par[P_TPLUS], par[P_TMINUS], par[P_HAS_VC] = constraint.theta_plus, constraint.theta_minus, 1.0
        alphas = np.array(constraint.coefficients, dtype=float)
    else:
        alphas = np.zeros(2)
    m = alphas.size - 1
    binom = np.zeros((3, m + 1))
    for row in range(3):
        for j in range(m + 1 - row):
            binom[row, j] = comb(m - row, j)
    re = np.ascontiguousarray(coef.real)
    im = np.ascontiguousarray(coef.imag)
    return Packed(re, im, par, alphas, binom, legs)


#: LLVM flags of :func:`fourier` only: reassociation lets its sums over the harmonics use SIMD lanes
#: (2.1x for real, 2.6x for complex-step arguments, measured); no flag touches infinities or NaNs.
FOURIER_FASTMATH = frozenset({"reassoc", "contract", "nsz", "arcp"})


@njit(cache=CACHE, fastmath=set(FOURIER_FASTMATH))
def fourier(re, im, row0, nrows, q, out):
    """Values, d/dq and d2/dq2 of rows ``row0..row0+nrows`` of a Fourier table at q -> out (3, nrows):
    cos(kq), sin(kq) by the angle-addition recurrence, then one sum over k per row and derivative,
    reassociated (``FOURIER_FASTMATH``: the last bits depend on the CPU's vector width)."""
    k_max = re.shape[1]
    c1, s1 = np.cos(q), np.sin(q)
    cs = np.zeros(k_max) + 0.0 * c1  # complex for a complex-step q
    ss = np.zeros(k_max) + 0.0 * s1
    ck, sk = c1 * 0.0 + 1.0, s1 * 0.0
    for k in range(k_max):
        cs[k] = ck
        ss[k] = sk
        ck, sk = ck * c1 - sk * s1, sk * c1 + ck * s1
    for r in range(nrows):
        a = re[row0 + r]
        b = im[row0 + r]
        v0 = v1 = v2 = cs[0] * 0.0
        for k in range(k_max):
            v = a[k] * cs[k] - b[k] * ss[k]
            d = a[k] * ss[k] + b[k] * cs[k]
            v0 += v
            v1 -= k * d
            v2 -= k * k * v
        out[0, r] = v0
        out[1, r] = v1
        out[2, r] = v2


@njit(cache=CACHE)
def wrap_angle(x):
    """x wrapped to [-pi, pi] (math.remainder(x, 2 pi) up to ties); complex x: by its real part."""
    return x - TWO_PI * math.floor(x.real / TWO_PI + 0.5)


@njit(cache=CACHE)
def _ipow(z, n):
    """z**n by repeated products (exact for the complex step, unlike exp(n log z) past the
    branch cut when z < 0, i.e. s > 1 at the end of a step)."""
    r = z * 0.0 + 1.0
    for _ in range(n):
        r = r * z
    return r


@njit(cache=CACHE)
def bezier(alphas, binom, s):
    """(h, dh/ds, d2h/ds2) of a Bezier polynomial (same Bernstein sums as virtual_constraint)."""
    m = alphas.size - 1
    h = 0.0
    for j in range(m + 1):
        h += binom[0, j] * _ipow(s, j) * _ipow(1.0 - s, m - j) * alphas[j]
    dh = 0.0
    if m >= 1:
        for j in range(m):
            dh += binom[1, j] * _ipow(s, j) * _ipow(1.0 - s, m - 1 - j) * (m * (alphas[j + 1] - alphas[j]))
    ddh = 0.0
    if m >= 2:
        for j in range(m - 1):
            d2 = m * (m - 1) * (alphas[j + 2] - 2.0 * alphas[j + 1] + alphas[j])
            ddh += binom[2, j] * _ipow(s, j) * _ipow(1.0 - s, m - 2 - j) * d2
    return h, dh, ddh


@njit(cache=CACHE)
def _affine(re, im, par, st, x, work):
    """qdd = a + b u at the state x from the tables of stance index ``st`` (sampled into ``work``)."""
    fourier(re[st], im[st], 0, N_DYN, x[0], work)
    d11, d12, d22 = work[0, 0], work[0, 1], work[0, 2]
    e11, e12, e22 = work[1, 0], work[1, 1], work[1, 2]
    b1, b2 = work[0, 3], work[0, 4]
    w0x, w0z, w1x, w1z = work[0, 5], work[0, 6], work[1, 5], work[1, 6]
    qm, v0, v1 = x[1], x[2], x[3]
    c0 = e11 * v0 + e12 * v1
    c1 = e12 * v0 + e22 * v1
    quad = v0 * c0 + v1 * c1
    cq0 = v0 * c0 - 0.5 * quad
    cq1 = v0 * c1
    cm, sm = np.cos(qm), np.sin(qm)
    gx, gz = par[P_GX], par[P_GZ]
    # G = -(g . R w', g . R J w): R v = (c v_x - s v_z, s v_x + c v_z), J w = (-w_z, w_x).
    g0 = -(gx * (cm * w1x - sm * w1z) + gz * (sm * w1x + cm * w1z))
    g1 = -(gx * (cm * -w0z - sm * w0x) + gz * (sm * -w0z + cm * w0x))
    det = d11 * d22 - d12 * d12
    i11, i12, i22 = d22 / det, -d12 / det, d11 / det
    r0, r1 = cq0 + g0, cq1 + g1
    a0 = -(i11 * r0 + i12 * r1)
    a1 = -(i12 * r0 + i22 * r1)
    bu0 = i11 * b1 + i12 * b2
    bu1 = i12 * b1 + i22 * b2
    return a0, a1, bu0, bu1


@njit(cache=CACHE)
def closed_loop(re, im, par, alphas, binom, st, x, work, out):
    """Closed-loop dynamics at the state x (4,) of stance index ``st``.

    Writes ``out`` (5,): qdd_i, qdd_m [rad/s^2], u [N m], F_T, F_N [N] (ground frame); ``work``
    (3, 11) receives the plant's table sample (rows of dynamics.tabulated). With ``par[P_NOMINAL]``
    the computed torque cancels the controller's own tables (stance index ``st + NOMINAL_OFFSET``)
    instead of the plant's. Returns a status code. The model comes as the five arrays of :class:`Tables`,
    unpacked: the one kernel over 8 parameters, the per-evaluation form the RHS benchmark and tests call.
    """
    a0, a1, bu0, bu1 = _affine(re, im, par, st, x, work)
    w0x, w0z, w1x, w1z, w2x, w2z = work[0, 5], work[0, 6], work[1, 5], work[1, 6], work[2, 5], work[2, 6]
    qm, v0, v1 = x[1], x[2], x[3]
    cm, sm = np.cos(qm), np.sin(qm)
    gx, gz = par[P_GX], par[P_GZ]
    ctrl = int(par[P_CTRL].real)
    u = 0.0
    status = ST_OK
    if ctrl != CTRL_PASSIVE:  # (the real part: complex-step runs keep the real control law)
        span = par[P_TMINUS] - par[P_TPLUS]
        s = (qm - par[P_TPLUS]) / span
        h, dh, ddh = bezier(alphas, binom, s)
        dh /= span
        ddh /= span * span
        y = wrap_angle(x[0] - h)
        yd = v0 - dh * v1
        if ctrl == CTRL_PD:
            u = -par[P_KP] * y - par[P_KD] * yd
        else:
            ca0, ca1, cbu0, cbu1 = a0, a1, bu0, bu1
            if par[P_NOMINAL].real > 0.5:  # model error: the controller's own model
                ca0, ca1, cbu0, cbu1 = _affine(re, im, par, st + NOMINAL_OFFSET, x, np.empty_like(work))
            lg = cbu0 - dh * cbu1
            if abs(lg) < 1e-12:
                status = ST_CONTROL
            else:
                lf = ca0 - dh * ca1 - ddh * v1 * v1
                u = (-par[P_KP] * y - par[P_KD] * yd - lf) / lg
    qdd0 = a0 + bu0 * u
    qdd1 = a1 + bu1 * u
    # a_local = w'' v0^2 + w' qdd0 + 2 J w' v0 v1 + J w qdd1 - w v1^2; F = R a_local - M g.
    ax = w2x * v0 * v0 + w1x * qdd0 - 2.0 * w1z * v0 * v1 - w0z * qdd1 - w0x * v1 * v1
    az = w2z * v0 * v0 + w1z * qdd0 + 2.0 * w1x * v0 * v1 + w0x * qdd1 - w0z * v1 * v1
    out[0] = qdd0
    out[1] = qdd1
    out[2] = u
    out[3] = cm * ax - sm * az - par[P_MASS] * gx
    out[4] = sm * ax + cm * az - par[P_MASS] * gz
    if status == ST_OK:
        for j in range(5):
            if not np.isfinite(out[j]):
                status = ST_NONFINITE
    return status


@njit(cache=CACHE)
def point_height(work, row, qm):
    """Ground-frame (x, z) of a tabulated point (rows ``row``, ``row + 1`` of ``work``) at q_m."""
    cm, sm = np.cos(qm), np.sin(qm)
    wx, wz = work[0, row], work[0, row + 1]
    return cm * wx - sm * wz, sm * wx + cm * wz


# Event indices (the order of the reference route's dictionaries) and their directions.
EV_ARMED, EV_SCUFF, EV_TOUCHDOWN, EV_THETA, EV_NORMAL, EV_FRICTION, EV_BASE = range(7)
N_EVENTS = 7


@njit(cache=CACHE)
def events(tables, st, x, min_base, direction, work, out5, g):
    """All seven event functions at x -> g (7,) (``min_base`` [m] the base's lowest height, ``direction``
    the sign of theta's progress); returns the closed-loop status there (its outputs -> ``out5``).

    Same definitions as :func:`biped_pin.walking.simulation._integrate_step`: armed (s, swing ahead,
    swing above ground), scuff, touchdown, theta reversal, normal force, friction, base height.
    """
    re, im, par, alphas, binom = tables
    status = closed_loop(re, im, par, alphas, binom, st, x, work, out5)
    swx, swz = point_height(work, 7, x[1])
    _, bz = point_height(work, 9, x[1])
    if par[P_HAS_VC] > 0.5:
        s = (x[1] - par[P_TPLUS]) / (par[P_TMINUS] - par[P_TPLUS])
    else:
        s = 1.0
    ground = par[P_GROUND]  # touchdown height (0 on level ground; scuff stays on the stance foot's ground)
    g[EV_ARMED] = min(s - par[P_ARM_S], min(swx - par[P_SWING_AHEAD], swz - ground))
    g[EV_SCUFF] = 1.0 if par[P_IGNORE_PASS] > 0.5 else swz + 1e-9
    g[EV_TOUCHDOWN] = swz - ground
    g[EV_THETA] = direction * x[3]
    if par[P_CHECK] > 0.5:
        if status == ST_OK:
            g[EV_NORMAL] = out5[4]
            g[EV_FRICTION] = par[P_MU] * out5[4] - abs(out5[3])
        else:
            g[EV_NORMAL] = -1.0
            g[EV_FRICTION] = -1.0
    else:
        g[EV_NORMAL] = 1.0
        g[EV_FRICTION] = 1.0
    g[EV_BASE] = bz - min_base
    return status
