"""Writes docs/api.md: one mkdocstrings entry per name of ``biped_pin.__all__``, grouped as in the package.

    python scripts/write_api_page.py          # rewrite docs/api.md
    python scripts/write_api_page.py --check  # exit 1 when docs/api.md is not what this writes

The groups and their order are the comments of ``biped_pin._API``; ``tests/test_docs.py`` runs the check.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "api.md"

HEADER = """# API reference

`import biped_pin as bp` gives these names (`bp.__all__`); each loads its module on first use, so
`import biped_pin` stays light. This page is generated from the docstrings by
`scripts/write_api_page.py` (Google style: arguments, returns, raises; units in brackets, array
shapes in parentheses). Conventions are on [the mechanism page](mechanism.md).
"""


def api_page() -> str:
    """The page's text, from the ``_API`` table of ``biped_pin/__init__.py`` (read as text: no import)."""
    source = (ROOT / "biped_pin" / "__init__.py").read_text()
    table = source.split("_API: dict[str, str] = {", 1)[1].split("\n}", 1)[0]
    parts = [HEADER]
    for line in table.strip().splitlines():
        line = line.strip()
        if line.startswith("#"):
            title = line.lstrip("# ")
            parts.append(f"\n## {title[0].upper()}{title[1:]}\n")
        elif match := re.fullmatch(r'"(\w+)": "([\w.]+)",', line):
            name, module = match.groups()
            parts.append(f"\n::: {module}.{name}\n")
    return "".join(parts)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare instead of writing")
    args = parser.parse_args(argv)
    text = api_page()
    if args.check:
        if PAGE.read_text() != text:
            print(f"{PAGE} is out of date: run python scripts/write_api_page.py", file=sys.stderr)
            return 1
        return 0
    PAGE.write_text(text)
    print(f"wrote {PAGE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
