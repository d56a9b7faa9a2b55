"""What every ``biped-pin`` subcommand shares: argument types, default inputs, JSON, progress."""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from biped_pin import paper
from biped_pin.errors import NonFiniteResultError
from biped_pin.ranges import Range

if TYPE_CHECKING:  # annotations only: the command line imports the library when a command runs
    from biped_pin.mechanism.design import BipedDesign
    from biped_pin.walking.gait import Gait

#: ``add(name, func, help, example)``: creates a subcommand's parser (see :func:`~biped_pin.app.cli.main.build_parser`).
AddFn = Callable[[str, Callable[[argparse.Namespace], int], str, str], argparse.ArgumentParser]


log = logging.getLogger("biped_pin")


#: The paper's step length (0.49 m/s at 2 steps/s) [m]: a reference, used as a default target.
PAPER_STEP_LENGTH: float = paper.STEP_LENGTH


def load_design_or_paper(path: str | None) -> BipedDesign:
    from biped_pin.io.design_toml import load_design
    from biped_pin.mechanism.design import paper_design

    return paper_design() if path is None else load_design(path)


class ProgressBar:
    """A one-line text progress bar on stderr (only on a terminal, and not with -q)."""

    def __init__(self, label: str, enabled: bool = True, width: int = 30) -> None:
        self.label, self.width = label, width
        self.enabled = enabled and sys.stderr.isatty() and log.isEnabledFor(logging.INFO)

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled or total <= 0:
            return
        filled = int(self.width * done / total)
        sys.stderr.write(f"\r{self.label} [{'#' * filled}{'.' * (self.width - filled)}] {done}/{total}")
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def finite(text: str) -> float:
    """argparse type: a finite float."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def in_range(accepted: Range) -> Callable[[str], float]:
    """argparse type: a number (or whole number) inside ``accepted`` (the message states the range)."""

    def parse(text: str) -> float:
        if accepted.integer:
            try:
                value: float = int(text.strip())
            except ValueError:
                raise argparse.ArgumentTypeError(
                    f"expected a whole number in the range {accepted.text()}, got {text!r}"
                ) from None
        else:
            value = finite(text)
        reason = accepted.violation(value)
        if reason is not None:
            raise argparse.ArgumentTypeError(f"{reason} ({accepted.what})")
        return value

    parse.__name__ = accepted.what  # argparse names the type in "invalid <name> value"
    return parse


def number_list(accepted: Range) -> Callable[[str], tuple[float, ...]]:
    """argparse type: comma-separated numbers, each inside ``accepted``."""
    one = in_range(accepted)

    def parse(text: str) -> tuple[float, ...]:
        values = tuple(one(part) for part in text.split(",") if part.strip())
        if not values:
            raise argparse.ArgumentTypeError(f"expected comma-separated numbers in the range {accepted.text()}")
        return values

    return parse


def jsonable(value: object, unavailable: dict[str, str] | None = None, where: str = "") -> object:
    """``value`` as plain JSON data, every NaN or infinity replaced by None (strict JSON).

    Args:
        value: Nested dicts, lists, tuples, numbers (numpy scalars and arrays too), strings.
        unavailable: Collects ``path -> reason`` of every number replaced by None.
        where: Path of ``value`` (``a.b[0]``) in the document.
    """
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        if math.isfinite(value):
            return value
        if unavailable is not None:
            unavailable[where] = f"not a finite number ({value!r}): not computable here"
        return None
    if isinstance(value, dict):
        return {k: jsonable(v, unavailable, f"{where}.{k}" if where else str(k)) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v, unavailable, f"{where}[{k}]") for k, v in enumerate(value)]
    return value


def json_dump(data: object) -> str:
    """Strict JSON text of ``data`` (no bare NaN/Infinity): the one writer of every JSON output.

    A number that is not finite is written as ``null`` and listed with its reason under the
    top-level key ``"unavailable"`` (path -> reason).
    """
    unavailable: dict[str, str] = {}
    clean = jsonable(data, unavailable)
    if unavailable and isinstance(clean, dict):
        clean["unavailable"] = unavailable
    return json.dumps(clean, indent=2, sort_keys=False, allow_nan=False) + "\n"


def require_finite(what: str, values: dict[str, object]) -> None:
    """The finite-number guard of text output: NonFiniteResultError naming what is not finite.

    Args:
        what: The result, e.g. ``"the dynamics at q = (2, -1.6)"``.
        values: Printed quantity -> number or array.
    """
    bad = [name for name, v in values.items() if not np.all(np.isfinite(np.asarray(v, dtype=float)))]
    if bad:
        raise NonFiniteResultError(
            f"{what}: {', '.join(bad)} not finite (the state is outside what the model can evaluate); "
            "use --json to see which numbers are available, or change the state"
        )


def load_gait_for(path: str | None, design: BipedDesign, design_path: str | None) -> Gait:
    """The gait to walk on ``design``: the file given, else one made for this design.

    A gait file records the content hash of the design it was made for; a given gait made for
    another design is used with a warning. Without ``--gait``: the package's default gait when
    ``design`` is the design it was made for (the paper's), else the ``gait.toml`` next to the
    design file when it was made for it (``optimize`` and ``reproduce`` write both).

    Raises:
        GaitNeededError: no gait of this design; the message says which command makes one.
    """
    from pathlib import Path

    from biped_pin.errors import GaitNeededError
    from biped_pin.io.design_toml import design_hash
    from biped_pin.io.gait_toml import default_gait, load_gait

    made_for = design_hash(design)
    if path is not None:
        gait = load_gait(path)
        if gait.design_hash is not None and gait.design_hash != made_for:
            log.warning(
                "warning: gait %s was made for another design (hash %.12s, this design's %.12s); it may not walk: "
                "`biped-pin optimize --design DESIGN --out DIR` makes one for this design",
                path,
                gait.design_hash,
                made_for,
            )
        return gait
    gait = default_gait()
    if gait.design_hash == made_for:
        return gait
    if design_path is not None:
        sibling = Path(design_path).parent / "gait.toml"
        if sibling.is_file():
            own = load_gait(sibling)
            if own.design_hash == made_for:
                log.info("using %s, the gait made for this design", sibling)
                return own
    where = design_path or getattr(design, "name", "this design")
    raise GaitNeededError(
        f"design {where} has no gait of its own (the default gait is the paper design's): "
        f"make one with `biped-pin optimize --design {where} --out DIR`, then pass --gait DIR/gait.toml"
    )


def floats(values: object) -> list[float]:
    """A plain list of floats (for JSON) of an array or sequence."""
    return [float(x) for x in values]  # type: ignore[attr-defined]


def json_file(data: object, kind: str) -> str:
    """The text of a JSON output file: :func:`json_dump` with biped_pin's stamp as ``"_generated"``."""
    from biped_pin.output import current_command, generator_version, stamp_json

    return stamp_json(json_dump(data), f"biped_pin {generator_version()} {current_command()}", kind=kind)


def model_file_kinds(name: str, folder: str = "") -> list[tuple[str, str]]:
    """(path under the output folder, kind) of the URDFs, sidecars and MJCF of design ``name``.

    The files :func:`~biped_pin.model.urdf.write_model_files` and
    :func:`~biped_pin.model.mjcf.write_mjcf` write, for checking them before any work.
    """
    prefix = f"{folder}/" if folder else ""
    files = [
        (f"{name}{leg}.{ext}", kind)
        for leg in ("", "_leg")
        for ext, kind in (("urdf", "urdf"), ("closures.json", "closures"))
    ]
    return [(prefix + fname, kind) for fname, kind in [*files, (f"{name}.xml", "mjcf")]]
