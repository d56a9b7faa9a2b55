"""An independent closed-form compass gait (Goswami et al., 1996), written from scratch for the tests:
textbook point-mass equations of motion and the angular-momentum impact, scipy's DOP853 for the flight."""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp


def e(angle: float) -> np.ndarray:
    return np.array([math.cos(angle), math.sin(angle)])


def de(angle: float) -> np.ndarray:
    return np.array([-math.sin(angle), math.cos(angle)])


def _cross(p: np.ndarray, v: np.ndarray) -> float:
    return float(p[0] * v[1] - p[1] * v[0])


class ClosedFormCompassGait:
    """Goswami et al. (1996) compass gait in absolute leg angles (th_s, th_w), CCW from +x, with
    +x along hip -> foot (a vertical leg is -pi/2); ground frame, g_vec = g (sin gamma, -cos gamma).
    Points relative to the stance foot are A e(th_s) + B e(th_w)."""

    def __init__(self, slope: float, leg: float = 1.0, a: float = 0.5, b: float = 0.5, m: float = 5.0, mh: float = 10):
        self.l, self.a, self.b = leg, a, b
        self.g_vec = 9.81 * np.array([math.sin(slope), -math.cos(slope)])
        # (mass, A, B): stance-leg mass, hip, swing-leg mass.
        self.points = [(m, -a, 0.0), (mh, -leg, 0.0), (m, -leg, b)]

    def rhs(self, _t: float, x: np.ndarray) -> np.ndarray:
        ts, tw, dts, dtw = x
        c = sum(m * A * B for m, A, B in self.points)
        delta = ts - tw
        mass = np.array(
            [
                [sum(m * A * A for m, A, _ in self.points), c * math.cos(delta)],
                [c * math.cos(delta), sum(m * B * B for m, _, B in self.points)],
            ]
        )
        # V = -sum m g_vec . (A e(th_s) + B e(th_w)); Lagrange's equations of this L.
        dv = np.array(
            [
                -sum(m * A for m, A, _ in self.points) * float(self.g_vec @ de(ts)),
                -sum(m * B for m, _, B in self.points) * float(self.g_vec @ de(tw)),
            ]
        )
        coriolis = np.array([c * math.sin(delta) * dtw**2, -c * math.sin(delta) * dts**2])
        acc = np.linalg.solve(mass, -coriolis - dv)
        return np.array([dts, dtw, acc[0], acc[1]])

    def swing_foot(self, ts: float, tw: float) -> np.ndarray:
        return -self.l * e(ts) + self.l * e(tw)

    def impact(self, x: np.ndarray) -> np.ndarray:
        """Angular momentum of the whole walker about the new stance foot and of the new swing
        leg about the hip are conserved; legs swap roles. Returns (th_s, th_w, dth_s, dth_w)+."""
        ts, tw, dts, dtw = x
        foot = self.swing_foot(ts, tw)
        leg_mass = self.points[0][0]

        def pre_velocity(A: float, B: float) -> np.ndarray:
            return A * de(ts) * dts + B * de(tw) * dtw

        def post_velocity(A: float, B: float, rates: np.ndarray) -> np.ndarray:
            # After the swap the stance leg is the old swing leg (angle tw) and vice versa.
            return A * de(tw) * rates[0] + B * de(ts) * rates[1]

        def momenta(velocity) -> np.ndarray:
            positions = [foot + A * e(tw) + B * e(ts) for _, A, B in self.points]  # post labels
            total = sum(
                m * _cross(p - foot, v) for (m, _, _), p, v in zip(self.points, positions, velocity, strict=True)
            )
            hip = -self.l * e(ts)
            old_stance_mass = hip + self.b * e(ts)
            return np.array([total, leg_mass * _cross(old_stance_mass - hip, velocity[2])])

        # Pre-impact velocities of the same physical points, in post-impact order
        # (new stance-leg mass = old swing mass, hip, new swing-leg mass = old stance mass).
        pre = [pre_velocity(-self.l, self.b), pre_velocity(-self.l, 0.0), pre_velocity(-self.a, 0.0)]
        target = momenta(pre)
        columns = [momenta([post_velocity(A, B, e) for _, A, B in self.points]) for e in np.eye(2)]
        rates = np.linalg.solve(np.column_stack(columns), target)
        return np.array([tw, ts, rates[0], rates[1]])

    def step(self, z: np.ndarray, min_swing_ahead: float = 0.05) -> np.ndarray:
        """The return map on z = (q_i, dq_i, dq_m), q_i = th_w - th_s, q_m = th_s (code's coordinates)."""
        q_i, dq_i, dq_m = z
        ts = -0.5 * (math.pi + q_i)  # swing foot on the ground: sin th_w = sin th_s, legs apart
        x0 = np.array([ts, ts + q_i, dq_m, dq_m + dq_i])

        def touchdown(_t, x):
            return float(self.swing_foot(x[0], x[1])[1])

        touchdown.direction = -1.0
        sol = solve_ivp(self.rhs, (0.0, 2.0), x0, method="DOP853", rtol=1e-12, atol=1e-12, events=touchdown)
        hits = [y for y in sol.y_events[0] if self.swing_foot(y[0], y[1])[0] >= min_swing_ahead]
        assert hits, "closed-form compass gait: no touchdown ahead of the stance foot"
        ts, tw, dts, dtw = self.impact(hits[0])
        return np.array([tw - ts, dtw - dts, dts])
