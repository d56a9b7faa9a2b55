"""Small private helpers shared by several pipeline modules (no physics here)."""

from __future__ import annotations

import tomllib
from pathlib import Path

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


def read_toml(path: str | Path, error: type[Exception], what: str) -> dict:
    """Parsed TOML of ``path``; ``error`` (naming the file) when it is unreadable or not TOML."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise error(f"{path}: cannot read {what} ({e.strerror})") from e
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise error(f"{path}: not valid TOML: {e}") from e
