"""Optimisation layer: the u^4 gait optimisation (eq. 18) and its full-order verification."""
