"""Small private helpers shared by several pipeline modules (no physics here)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def readonly(values: ArrayLike) -> NDArray[np.float64]:
    """A float copy of ``values`` that cannot be written to (results are immutable)."""
    out = np.array(values, dtype=float, copy=True)
    out.setflags(write=False)
    return out


def xml_number(x: float) -> str:
    """Shortest round-trip decimal of ``x`` (parsed values are bit-exact), no ``-0``."""
    x = float(x)
    if x == 0.0:
        return "0"
    text = repr(x)
    return text[:-2] if text.endswith(".0") else text
