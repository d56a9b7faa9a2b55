"""The speed tables of docs/speed.md: written by the benchmark scripts between named markers, never typed.

A table is a block::

    <!-- speed-table NAME: written by scripts/SCRIPT.py -->
    Measured by `python scripts/SCRIPT.py ARGS` on DATE UTC: CPU, N cores, load average L1 L5 L15, Python X.
    (a blank line)
    | column | ... |
    |---|...|
    | value | ... |
    <!-- end speed-table NAME -->

:func:`block` makes it, :func:`replaced` puts it into a page (the page must already hold the
markers: a new table is placed by hand once, its numbers never), :func:`parse` reads it back
(``tests/test_speed_tables.py`` checks that every block of docs/speed.md has this form and that
:func:`parse` inverts :func:`block`), and :func:`write` replaces the page completely or not at all.
"""

from __future__ import annotations

import datetime
import os
import platform
import re
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

#: The page the benchmark scripts write into.
SPEED_PAGE = Path(__file__).resolve().parent.parent / "docs" / "speed.md"

_BEGIN = "<!-- speed-table {name}: written by scripts/{script}.py -->"
_END = "<!-- end speed-table {name} -->"
_BEGIN_RE = re.compile(r"<!-- speed-table ([\w-]+): written by scripts/([\w-]+)\.py -->")
_MACHINE_RE = re.compile(r"^Measured by `python scripts/[\w-]+\.py[^`]*` on \d{4}-\d\d-\d\d \d\d:\d\d UTC: .+\.$")


def cpu_name() -> str:
    """The processor's model name (from /proc/cpuinfo on Linux), else what ``platform`` says."""
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8").splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_line(command: str, load: Sequence[float] | None = None) -> str:
    """``Measured by `command` on <date> UTC: <CPU>, <n> cores, load average ..., Python X.``

    ``load`` is the load average at the start of the measurement (default: now).
    """
    one, five, fifteen = load if load is not None else os.getloadavg()
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M")
    python = ".".join(str(v) for v in sys.version_info[:3])
    return (
        f"Measured by `{command}` on {now} UTC: {cpu_name()}, {os.cpu_count()} cores, "
        f"load average {one:.2f} {five:.2f} {fifteen:.2f}, Python {python}."
    )


@dataclass(frozen=True)
class Table:
    """One speed table: the machine line, the header and the rows (cells as written)."""

    name: str
    script: str
    machine: str
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]


def block(table: Table) -> str:
    """The markdown block of ``table``, markers included."""
    if any(len(row) != len(table.header) for row in table.rows):
        raise ValueError(f"speed table {table.name}: every row needs {len(table.header)} cells")
    lines = [
        _BEGIN.format(name=table.name, script=table.script),
        table.machine,
        "",
        "| " + " | ".join(table.header) + " |",
        "|" + "---|" * len(table.header),
        *("| " + " | ".join(row) + " |" for row in table.rows),
        _END.format(name=table.name),
    ]
    return "\n".join(lines)


def _cells(line: str) -> tuple[str, ...]:
    if not (line.startswith("| ") and line.endswith(" |")):
        raise ValueError(f"not a table row: {line!r}")
    return tuple(c.strip() for c in line[2:-2].split(" | "))


def parse(page: str, name: str) -> Table:
    """The table ``name`` of ``page``.

    Raises:
        ValueError: no such block, or it does not have the form :func:`block` writes.
    """
    match = next((m for m in _BEGIN_RE.finditer(page) if m.group(1) == name), None)
    end = _END.format(name=name)
    if match is None or end not in page[match.end() :]:
        raise ValueError(f"no speed table {name!r} (markers {_BEGIN_RE.pattern!r} ... {end!r})")
    lines = page[match.end() : page.index(end, match.end())].strip("\n").split("\n")
    if len(lines) < 4 or lines[1] != "" or not _MACHINE_RE.match(lines[0]):
        raise ValueError(f"speed table {name!r}: expected the machine line, a blank line and a table")
    header = _cells(lines[2])
    if lines[3] != "|" + "---|" * len(header):
        raise ValueError(f"speed table {name!r}: the second table line must be the separator")
    rows = tuple(_cells(line) for line in lines[4:])
    if any(len(row) != len(header) for row in rows):
        raise ValueError(f"speed table {name!r}: a row does not have {len(header)} cells")
    return Table(name, match.group(2), lines[0], header, rows)


def names(page: str) -> tuple[str, ...]:
    """The names of the speed tables in ``page``, in order."""
    return tuple(m.group(1) for m in _BEGIN_RE.finditer(page))


def replaced(page: str, table: Table) -> str:
    """``page`` with the block of ``table.name`` replaced by ``table``'s.

    Raises:
        ValueError: the page has no block of that name.
    """
    old = parse(page, table.name)
    begin = _BEGIN.format(name=old.name, script=old.script)
    end = _END.format(name=table.name)
    head, rest = page.split(begin, 1)
    _, tail = rest.split(end, 1)
    return head + block(table) + tail


def write(table: Table, path: Path = SPEED_PAGE) -> None:
    """Replaces ``table``'s block in the page at ``path`` (the whole file at once, or nothing)."""
    text = replaced(path.read_text(encoding="utf-8"), table)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
