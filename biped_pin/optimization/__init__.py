r"""Optimisation layer (paper Sec. III-F, IV-B, eq. (18)): masses, h_d and speed for a cheap, valid gait.

.. math:: \min_{m_m,\ m_9,\ \alpha,\ \dot\theta^-} J = \int_0^T u(t)^4\,dt \qquad (18)

subject to EQ1 (walking rate at the step rate: the level double support of
``rate / steps_per_s`` fixes the step length, and the step time must be ``1 / steps_per_s``),
EQ2 (periodicity), IN1 (normal ground reaction > F_min and |F_T/F_N| <= mu along the step),
IN2 (peak mechanical power |u dq_i| <= P_max, optional), IN3 (bounds on m_m, m_9), a strictly
monotonic h_d (crank_progress strictly increasing), swing-foot clearance and a valid impact
(normal impulse > 0, inside the friction cone, old stance foot lifting off).

Inner evaluation: one-step shooting. The zero-dynamics surface is *not* impact-invariant for
this design (the impact reverses the crank velocity), so the zero dynamics alone do not give
the closed-loop orbit. From the pre-impact state on the surface,
``x^- = (h_d(theta^-), theta^-, h_d'(theta^-) thetadot^-, thetadot^-)``, the impact map (Pinocchio,
on the walker with the scaled femur/tibia inertias) gives ``x^+``; one step is simulated under
the controller (exact computed torque by default) with the contact checks off, so every limit
is a continuous margin, up to the next touchdown ``x^-'``. EQ2 is the scalar residual
``thetadot^-' - thetadot^-``; the output error left at the next impact (y, dy/dt ~
exp(-k_d T / 2) of the post-impact transient) is reported, and :func:`~biped_pin.optimization.verify.verify` confirms
the result on the full-order Poincare map (:mod:`biped_pin.stability.poincare`).

Masses enter through :meth:`TabulatedModel.with_mass_scale` (exact: D, C, G and the first moment
are linear in the link inertias) and :func:`~biped_pin.dynamics.tabulated.scaled_inertias` for the
impact. The model of a design is tabulated once (a small memo keyed by the design).

Sign convention: every inequality margin is >= 0 when satisfied; equality residuals are 0 when
satisfied. Margins are in SI units; the optimiser and the feasibility test use them divided by
the per-constraint scales of :meth:`GaitProblem.scales`.

Modules: :mod:`~biped_pin.optimization.problem` (the problem and its decision vector),
:mod:`~biped_pin.optimization.shooting` (one-step shooting),
:mod:`~biped_pin.optimization.start` (the default start),
:mod:`~biped_pin.optimization.shooting_gradients` (its exact gradients, complex step),
:mod:`~biped_pin.optimization.objective` (SLSQP's cached unit-box objective),
:mod:`~biped_pin.optimization.solve` (SLSQP, restarts), :mod:`~biped_pin.optimization.verify`
(the full-order check of the result), :mod:`~biped_pin.optimization.discovery` (a start from the
zero-dynamics family), :mod:`~biped_pin.optimization.diagnosis` (why no gait exists) and
:mod:`~biped_pin.optimization.find_gait` (the one entry point that chains them).
"""
