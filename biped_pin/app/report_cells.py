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
