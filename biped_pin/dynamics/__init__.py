"""Dynamics layer: reduced single-support dynamics (eq. 1), ground reaction, impact map, tabulated fast model."""
