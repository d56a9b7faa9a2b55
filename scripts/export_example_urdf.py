#!/usr/bin/env python3
"""Regenerates the paper example's URDFs and closure sidecars in the repository's ``urdf/``.

    python scripts/export_example_urdf.py            # writes urdf/paper_biped*.{urdf,closures.json}
    python scripts/export_example_urdf.py --out DIR  # somewhere else

Headless; replaces only files that biped_pin generated (or any with ``--force``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from biped_pin.errors import BipedPinError  # noqa: E402
from biped_pin.mechanism.design import paper_design  # noqa: E402
from biped_pin.model.urdf import write_model_files  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "urdf", help="output folder (default: urdf/)")
    parser.add_argument("--force", action="store_true", help="replace files biped_pin did not write")
    args = parser.parse_args(argv)
    try:
        paths = write_model_files(paper_design(), args.out, force=args.force)
    except BipedPinError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    for path in paths.values():
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
