r"""Full-order Poincare return map of the closed-loop hybrid walker, its fixed point and eigenvalues.

Section: the post-impact states (start of a step). After every impact the new swing foot (the
old stance foot) is on the ground, so the post-impact state has three free coordinates; here
``z = (q_i, dq_i, dq_m)`` and q_m follows from the swing-foot height ``R(q_m) w_swing(q_i)``
being zero (closed form). ``P(z)`` simulates one step and returns the next post-impact ``z``.

The fixed point solves ``P(z) = z`` by Newton's method with the exact Jacobian (the kernel's
sensitivities; central differences off the compiled route); its eigenvalues at the fixed point
decide orbital stability (all inside the unit circle: stable). On an impact-invariant
zero-dynamics surface under exact computed torque, one eigenvalue equals delta_zero^2 and the
others are transverse (shrinking with higher gains).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from biped_pin._common import readonly
from biped_pin.dynamics.tabulated import TabulatedModel
from biped_pin.errors import PoincareError
from biped_pin.model.walker import Walker
from biped_pin.walking import kernel_door as door
from biped_pin.walking import kernel_step as ks
from biped_pin.walking.compiled_simulation import KERNEL_STOP_REASON, impact_valid, packed_for
from biped_pin.walking.control import Controller
from biped_pin.walking.kernel import Packed
from biped_pin.walking.kernel_sensitivity import directional_derivatives
from biped_pin.walking.simulation import simulate
from biped_pin.walking.trajectory import SimulationOptions, StopReason
from biped_pin.walking.virtual_constraint import VirtualConstraint

FloatArray = NDArray[np.float64]


def section_q_m(model: TabulatedModel, q_i: float, stance: str, near: float) -> float:
    """q_m putting the swing foot on the ground at crank angle q_i, nearest ``near`` [rad].

    Height of the swing foot: sin(q_m) w_x + cos(q_m) w_z = 0, so q_m = atan2(-w_z, w_x) + k pi.
    """
    w = model.tables[stance].evaluate(float(q_i)).swing_foot[0]
    base = math.atan2(-w[1], w[0])
    candidates = [base + k * math.pi for k in range(-3, 4)]
    return min(candidates, key=lambda c: abs(c - near))


@dataclass(frozen=True)
class ReturnMap:
    """P(z) for one walker, controller and gait (see the module docstring)."""

    walker: Walker
    model: TabulatedModel
    constraint: VirtualConstraint | None
    controller: Controller
    stance: str
    options: SimulationOptions
    q_m_reference: float

    def state(self, z: np.ndarray) -> FloatArray:
        """The post-impact state (q_i, q_m, dq_i, dq_m) of section coordinates z."""
        q_m = section_q_m(self.model, float(z[0]), self.stance, self.q_m_reference)
        return np.array([z[0], q_m, z[1], z[2]])

    def _packed(self, x0: np.ndarray) -> Packed | None:
        """The compiled kernel's arrays when the compiled route applies (see SimulationOptions), else None."""
        opts = self.options
        if opts.backend != "compiled" or opts.method != "DOP853" or set(self.model.relabel) != set(self.model.tables):
            return None
        return packed_for(self.model, self.constraint, self.controller, opts, x0)

    def _kernel_step(
        self, z: np.ndarray, packed: Packed
    ) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, int, int, float]]:
        """(next post-impact state, step record) on the kernel; raises PoincareError when the step fails."""
        x0 = self.state(z)
        out = door.walk_step(packed, self.stance, 0.0, x0)
        code, imp = out.outcome, out.impact
        if code != ks.OUT_TOUCHDOWN or not impact_valid(imp, self.options.mu):
            reason = StopReason.INVALID_IMPACT if code == ks.OUT_TOUCHDOWN else KERNEL_STOP_REASON[code]
            raise PoincareError(
                f"the step from z = {np.array2string(np.asarray(z), precision=6)} failed: {reason.value} "
                f"(step 0 at t = {out.t_end:.4f} s, state {np.array2string(out.x_end, precision=4)})"
            )
        return np.array(imp[:4]), (out.seg_t, out.seg_h, out.n_seg, out.n_first, out.t_end)

    def __call__(self, z: np.ndarray) -> FloatArray:
        """The next post-impact z; raises PoincareError when the step fails."""
        z = np.asarray(z, float)
        packed = self._packed(self.state(z))
        if packed is not None:
            x = self._kernel_step(z, packed)[0]
            return np.array([x[0], x[2], x[3]])
        x0 = self.state(z)
        traj = simulate(
            self.walker, self.model, self.constraint, self.controller, x0, self.stance, replace(self.options, steps=1)
        )
        if traj.reason is not StopReason.COMPLETED or len(traj.post_impact_states) == 0:
            raise PoincareError(
                f"the step from z = {np.array2string(np.asarray(z), precision=6)} failed: "
                f"{traj.reason.value} ({traj.detail})"
            )
        x = traj.post_impact_states[0]
        return np.array([x[0], x[2], x[3]])

    def residual(self, z: np.ndarray) -> FloatArray:
        """P(z) - z with the angle difference wrapped."""
        p = self(z)
        r = p - z
        r[0] = math.remainder(r[0], 2.0 * math.pi)
        result: FloatArray = r
        return result

    def jacobian(self, z: np.ndarray, step: float = 1e-6, method: str = "auto") -> FloatArray:
        """dP/dz (3, 3).

        Args:
            z: Section coordinates.
            step: Central-difference step, relative to max(1, |z_k|) (method "central").
            method: ``"sensitivity"``: exact, from the kernel's complex-step sensitivities of the
                one-step map with the event-time (saltation) correction
                (:mod:`biped_pin.walking.kernel_sensitivity`) and the section's dq_m/dq_i;
                ``"central"``: central differences; ``"auto"``: sensitivity on the compiled
                route, else central.
        """
        z = np.asarray(z, float)
        if method not in ("auto", "sensitivity", "central"):
            raise ValueError(f"method must be 'auto', 'sensitivity' or 'central', got {method!r}")
        packed = self._packed(self.state(z)) if method != "central" else None
        if method == "sensitivity" and packed is None:
            raise ValueError("method='sensitivity' needs the compiled route (options.backend='compiled', DOP853)")
        if packed is not None:
            x0 = self.state(z)
            _, record = self._kernel_step(z, packed)
            w = self.model.tables[self.stance].evaluate(float(z[0])).swing_foot
            dqm = (w[0, 1] * w[1, 0] - w[0, 0] * w[1, 1]) / (w[0, 0] ** 2 + w[0, 1] ** 2)
            dx0_dz = np.array([[1.0, 0.0, 0.0], [dqm, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
            out, _ = directional_derivatives(packed, x0, packed.stance_index(self.stance), dx0_dz, record)
            return out[[0, 2, 3], :]
        jac = np.zeros((3, 3))
        for k in range(3):
            h = step * max(1.0, abs(z[k]))
            e = np.zeros(3)
            e[k] = h
            plus, minus = self(z + e), self(z - e)
            d = plus - minus
            d[0] = math.remainder(d[0], 2.0 * math.pi)
            jac[:, k] = d / (2.0 * h)
        return jac


@dataclass(frozen=True)
class FixedPoint:
    """The return map's fixed point and its certificate.

    Attributes:
        z: Fixed point (q_i, dq_i, dq_m) [rad, rad/s, rad/s].
        state: Full post-impact state (q_i, q_m, dq_i, dq_m).
        residual: max |P(z) - z|.
        jacobian: dP/dz at z (3, 3).
        eigenvalues: Its eigenvalues (3,), complex.
        iterations: Newton iterations used.
        converged: residual <= the tolerance asked.
    """

    z: FloatArray
    state: FloatArray
    residual: float
    jacobian: FloatArray
    eigenvalues: np.ndarray
    iterations: int
    converged: bool

    @property
    def spectral_radius(self) -> float:
        """max |eigenvalue|."""
        return float(np.max(np.abs(self.eigenvalues)))

    @property
    def verdict(self) -> str:
        """ "stable", "unstable" or "no fixed point"."""
        if not self.converged:
            return "no fixed point"
        return "stable" if self.spectral_radius < 1.0 else "unstable"

    def eigenvalue_pairs(self) -> list[list[float]]:
        """Eigenvalues as [re, im] pairs, largest magnitude first."""
        order = np.argsort(-np.abs(self.eigenvalues))
        return [[float(self.eigenvalues[k].real), float(self.eigenvalues[k].imag)] for k in order]


#: A full Newton step that shrinks max |P(z) - z| at least this much keeps its Jacobian for the
#: next step (the Jacobian changes by O(|dz|), so near the fixed point a chord step converges
#: about as fast as a fresh one); else the next step recomputes it.
_CHORD_CONTRACTION: float = 1e-2


def find_fixed_point(
    return_map: ReturnMap, z0: np.ndarray, tol: float = 1e-10, max_iter: int = 20, fd_step: float = 1e-6
) -> FixedPoint:
    """Newton's method on P(z) - z = 0 from z0; the Jacobian's eigenvalues at the solution.

    A step reuses the previous Jacobian while full steps shrink the residual by
    :data:`_CHORD_CONTRACTION` or more; the eigenvalues are always those of a Jacobian
    computed at the returned z.

    Raises:
        PoincareError: a step fails during the iteration (the map is undefined there).
    """
    z = np.array(z0, dtype=float)
    res = return_map.residual(z)
    k = 0
    jac = None  # reused while it keeps the residual shrinking fast (a chord step), else recomputed
    while np.max(np.abs(res)) > tol and k < max_iter:
        before = float(np.max(np.abs(res)))
        if jac is None:
            jac = return_map.jacobian(z, fd_step)
        dz = np.linalg.solve(jac - np.eye(3), -res)
        # Damped step: halve until the residual decreases (or give up halving).
        step, current = 1.0, float(np.max(np.abs(res)))
        last_error = ""
        while True:
            trial = z + step * dz
            try:
                r_trial = return_map.residual(trial)
            except PoincareError as e:
                r_trial, last_error = None, str(e)
            if r_trial is not None and float(np.max(np.abs(r_trial))) < current:
                break
            step *= 0.5
            if step < 1e-3:
                if r_trial is None:
                    raise PoincareError(f"Newton step left the map's domain near z = {z}: {last_error}")
                break
        z, res = trial, r_trial
        k += 1
        if not (step == 1.0 and float(np.max(np.abs(res))) <= _CHORD_CONTRACTION * before):
            jac = None
    jac = return_map.jacobian(z, fd_step)  # the eigenvalues are those at the fixed point itself
    residual = float(np.max(np.abs(res)))
    return FixedPoint(
        z=readonly(z),
        state=readonly(return_map.state(z)),
        residual=residual,
        jacobian=readonly(jac),
        eigenvalues=np.linalg.eigvals(jac),
        iterations=k,
        converged=residual <= tol,
    )
