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


def read_text(path: str | Path, error: type[Exception], what: str, encoding: str = "utf-8") -> str:
    """Text of ``path``; ``error`` naming the file when it cannot be read or is not UTF-8 text.

    The one reader of every user file (design, gait, target gait, model files), so that an
    unreadable or binary file is a one-line error everywhere.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise error(f"{path}: cannot read {what} ({e.strerror or e}); check the path") from e
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as e:
        raise error(
            f"{path}: {what} is not UTF-8 text (byte {e.start} is 0x{data[e.start]:02x}); save it as UTF-8"
        ) from e


def read_toml(path: str | Path, error: type[Exception], what: str) -> dict:
    """Parsed TOML of ``path``; ``error`` (naming the file) when it is unreadable or not TOML."""
    text = read_text(path, error, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise error(f"{path}: not valid TOML: {e}") from e
