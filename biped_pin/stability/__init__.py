"""Stability layer: zero dynamics, full-order Poincare map and the gait certificate."""
