"""The SLSQP objective of eq. (18): cached evaluations and gradients in unit-box variables."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from biped_pin.errors import BipedPinError
from biped_pin.optimization.evaluation import Evaluation
from biped_pin.optimization.problem import EQUALITIES, INEQUALITIES, GaitProblem
from biped_pin.optimization.push_scenarios import scenario_names
from biped_pin.optimization.shooting import evaluate
from biped_pin.optimization.shooting_gradients import output_names, shooting_gradients

FloatArray = NDArray[np.float64]

#: Scaled margins and residuals handed to SLSQP are clipped to +-this (a failed step reports
#: -inf; SLSQP needs finite numbers).
_CLIP: float = 10.0

#: Margins that are the variables' own bounds (SLSQP enforces them as bounds, not constraints).
_BOUND_MARGINS: frozenset[str] = frozenset({"femur_mass", "tibia_mass", "theta_dot", "monotonicity"})


class _Objective:
    """Cached evaluations in the unit-box variables z = (x - lo) / (hi - lo), with gradients."""

    def __init__(self, problem: GaitProblem, cost_scale: float, exact: bool = False) -> None:
        self.problem = problem
        self.exact = exact
        self.lo, self.hi = problem.bounds()
        self.scales = problem.scales()
        self.cost_scale = cost_scale
        self.cache: dict[bytes, Evaluation] = {}
        self.grads: dict[bytes, tuple[FloatArray, FloatArray, FloatArray]] = {}
        #: The unscaled shooting Jacobians (independent of ``cost_scale``: kept when it changes).
        self.jacobians: dict[bytes, FloatArray] = {}
        self.evaluations = 0
        self.ineq_names = [
            n for n in INEQUALITIES if n not in _BOUND_MARGINS and not (n == "power" and problem.max_power is None)
        ] + list(scenario_names(problem.push_scenarios))
        self.n_progress = problem.degree - 1
        self.first_progress = 0 if problem.fixed_masses is not None else 2

    def x(self, z: np.ndarray) -> FloatArray:
        result: FloatArray = self.lo + np.clip(z, 0.0, 1.0) * (self.hi - self.lo)
        return result

    def z(self, x: np.ndarray) -> FloatArray:
        result: FloatArray = (np.asarray(x, float) - self.lo) / (self.hi - self.lo)
        return result

    def evaluation(self, z: np.ndarray) -> Evaluation:
        key = np.asarray(z, float).tobytes()
        if key not in self.cache:
            self.evaluations += 1
            self.cache[key] = evaluate(self.problem, self.x(z))
        return self.cache[key]

    def values(self, z: np.ndarray) -> tuple[float, FloatArray, FloatArray]:
        """(scaled cost, scaled equality residuals, scaled inequality margins)."""
        ev = self.evaluation(z)
        cost = ev.cost / self.cost_scale if math.isfinite(ev.cost) else _CLIP * 10.0
        eq = np.array([ev.residuals[n] / self.scales[n] for n in EQUALITIES])
        eq = np.clip(np.nan_to_num(eq, nan=_CLIP), -_CLIP, _CLIP)
        ineq = np.array([ev.margins[n] / self.scales[n] for n in self.ineq_names])
        ineq = np.clip(np.nan_to_num(ineq, nan=-_CLIP), -_CLIP, _CLIP)
        return cost, eq, np.concatenate([ineq, self._gaps(z)])

    def _gaps(self, z: np.ndarray) -> FloatArray:
        """Monotonicity between consecutive free crank_progress values (linear in z)."""
        x = self.x(z)
        f = x[self.first_progress : self.first_progress + self.n_progress]
        return np.diff(f) - self.problem.min_progress_gap

    def _exact_gradients(self, z: np.ndarray) -> tuple[FloatArray, FloatArray, FloatArray] | None:
        """(cost, eq, ineq) gradients from :mod:`biped_pin.optimization.shooting_gradients`, scaled
        and clipped like :meth:`values`; None where they do not apply (a failed or clipped evaluation)."""
        ev = self.evaluation(z)
        if ev.failure is not None or not math.isfinite(ev.cost):
            return None
        key = np.asarray(z, float).tobytes()
        if key not in self.jacobians:
            try:
                self.jacobians[key] = shooting_gradients(self.problem, ev.point)[1]
            except (BipedPinError, ValueError):
                return None
        jac = self.jacobians[key]
        dxdz = self.hi - self.lo
        rows = {name: jac[row] * dxdz for row, name in enumerate(output_names(self.problem))}
        _, eq, ineq = self.values(z)
        g_eq = np.array([rows[n] / self.scales[n] for n in EQUALITIES])
        g_in = np.array([rows[n] / self.scales[n] for n in self.ineq_names])
        n_in = len(self.ineq_names)
        if np.any(np.abs(eq) >= _CLIP) or np.any(np.abs(ineq[:n_in]) >= _CLIP):
            return None  # a clipped value: its derivative is not the formula's
        gaps = np.zeros((max(self.n_progress - 1, 0), z.size))
        for k in range(self.n_progress - 1):
            gaps[k, self.first_progress + k + 1] = dxdz[self.first_progress + k + 1]
            gaps[k, self.first_progress + k] = -dxdz[self.first_progress + k]
        return rows["cost"] / self.cost_scale, g_eq, np.vstack([g_in, gaps]) if gaps.size else g_in

    def gradients(self, z: np.ndarray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Exact gradients (``exact``) where they apply, else forward differences of (cost, eq,
        ineq) with step ``fd_step`` (backward at the upper bound)."""
        z = np.asarray(z, float)
        key = z.tobytes()
        if key not in self.grads and self.exact:
            exact = self._exact_gradients(z)
            if exact is not None:
                self.grads[key] = exact
        if key not in self.grads:
            c0, e0, i0 = self.values(z)
            n = z.size
            gc, ge, gi = np.zeros(n), np.zeros((e0.size, n)), np.zeros((i0.size, n))
            for k in range(n):
                h = self.problem.fd_step if z[k] + self.problem.fd_step <= 1.0 else -self.problem.fd_step
                zk = z.copy()
                zk[k] += h
                c1, e1, i1 = self.values(zk)
                gc[k], ge[:, k], gi[:, k] = (c1 - c0) / h, (e1 - e0) / h, (i1 - i0) / h
            self.grads[key] = (gc, ge, gi)
        return self.grads[key]

    def best(self) -> Evaluation:
        """The cheapest feasible evaluation so far, else the least violating one."""
        evs = list(self.cache.values())
        feasible = [e for e in evs if e.feasible(self.problem) and math.isfinite(e.cost)]
        if feasible:
            return min(feasible, key=lambda e: e.cost)
        return min(evs, key=lambda e: (e.max_violation(self.problem), e.cost if math.isfinite(e.cost) else math.inf))
