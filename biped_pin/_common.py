"""Small private helpers shared by several pipeline modules (no physics here)."""

from __future__ import annotations

import os
import re
import stat
import tomllib
from pathlib import Path
from typing import Any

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


#: Largest user file biped_pin reads (design, gait, spec, target gait, model files) [bytes].
MAX_INPUT_BYTES = 64 * 2**20
#: Largest TOML input (design, gait, sweep spec) [bytes].
MAX_TOML_BYTES = 16 * 2**20
#: Deepest nesting of arrays and inline tables in a TOML input (real files need 3).
MAX_TOML_DEPTH = 32

#: Strings and comments of TOML text (their brackets do not nest), multi-line forms first.
_TOML_NOT_BRACKETS = re.compile(
    r'"""(?:[^\\]|\\.)*?"""|\'\'\'.*?\'\'\'|"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\'|#[^\n]*', re.DOTALL
)


def read_text(
    path: str | Path, error: type[Exception], what: str, encoding: str = "utf-8", max_bytes: int = MAX_INPUT_BYTES
) -> str:
    """Text of ``path``; ``error`` naming the file when it cannot be read or is not UTF-8 text.

    The one reader of every user file (design, gait, spec, target gait, model files), so that an
    unreadable, binary, endless (``/dev/zero``, a pipe) or huge file is a one-line error
    everywhere: only a regular file of at most ``max_bytes`` bytes is read.
    """
    path = Path(path)
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            raise error(f"{path}: {what} is not a regular file (a device, pipe or folder); give a file")
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as e:
        raise error(f"{path}: cannot read {what} ({e.strerror or e}); check the path") from e
    if len(data) > max_bytes:
        raise error(f"{path}: {what} is larger than {max_bytes // 2**20} MiB; this is not a {what}")
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as e:
        raise error(
            f"{path}: {what} is not UTF-8 text (byte {e.start} is 0x{data[e.start]:02x}); save it as UTF-8"
        ) from e


def toml_depth(text: str) -> int:
    """Deepest nesting of ``[`` and ``{`` in TOML text outside strings and comments (a pre-scan, no parse)."""
    brackets = re.sub(r"[^\[\]{}]", "", _TOML_NOT_BRACKETS.sub("", text)).encode("ascii")
    if not brackets:
        return 0
    steps = np.frombuffer(brackets, np.uint8)
    return int(np.cumsum(np.where((steps == ord("[")) | (steps == ord("{")), 1, -1)).max())


def parse_toml(text: str, where: str, error: type[Exception]) -> dict[str, Any]:
    """Parsed TOML ``text`` (the one TOML parser); ``error`` naming ``where`` when it is not TOML.

    Nesting deeper than :data:`MAX_TOML_DEPTH` is refused before :mod:`tomllib`, which recurses
    once per level (100,000 nested brackets would end in a RecursionError).
    """
    few = text.count("[") + text.count("{") <= MAX_TOML_DEPTH  # cannot nest deeper than it has brackets
    depth = 0 if few else toml_depth(text)
    if depth > MAX_TOML_DEPTH:
        raise error(f"{where}: arrays or tables nested {depth} deep (at most {MAX_TOML_DEPTH}); not a biped_pin file")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise error(f"{where}: not valid TOML: {e}") from e
    except RecursionError as e:  # the pre-scan missed a nesting (it does not parse): same named error
        too_deep = f"arrays or tables nested too deep (at most {MAX_TOML_DEPTH})"
        raise error(f"{where}: {too_deep}; not a biped_pin file") from e


def read_toml(path: str | Path, error: type[Exception], what: str) -> dict[str, Any]:
    """Parsed TOML of ``path``; ``error`` (naming the file) when it is unreadable, too big, too deep or not TOML."""
    return parse_toml(read_text(path, error, what, max_bytes=MAX_TOML_BYTES), str(path), error)
