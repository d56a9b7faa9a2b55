"""How the report writes one value in a table cell (shared by the report's sections)."""

from __future__ import annotations

import math


def cell(value: object, digits: int = 4) -> str:
    """``value`` as report text: ``-`` for None and non-finite numbers, yes/no, ``digits`` significant digits."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if not math.isfinite(value):
            return "-"
        return f"{value:.{digits}g}"
    return str(value)


def decade_bound(value: float | None) -> str:
    """A round-off-sized difference as the decade above it (``below 1e-08`` for 6.1e-09): its digits
    differ between machines and runs, its order of magnitude does not."""
    if value is None or not math.isfinite(value):
        return "-"
    if value <= 0.0:
        return "0"
    return f"below {10.0 ** math.ceil(math.log10(value)):.0e}"
