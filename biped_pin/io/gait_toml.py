"""Gait files: TOML text of a :class:`~biped_pin.walking.gait.Gait` (read, written, the default).

Gait files are TOML (``format = "biped_pin.gait/1"``)::

    format = "biped_pin.gait/1"
    name = "my_gait"
    step_length = 0.245          # [m] selects the level double support (theta+, theta-, q_i+)
    design_hash = "3f9c..."      # optional: content hash of the design the gait was made for
                                 # (biped_pin.io.design_toml.design_hash); a mismatch warns

    [virtual_constraint]         # h_d as a Bezier polynomial in s (biped_pin.walking.virtual_constraint)
    crank_progress = [0.1, 0.66] # interior control points: fraction of the step's crank turn (pi)
                                 # done at alpha_1 .. alpha_{M-1}; strictly increasing in (0, 1)

    [controller]
    type = "computed_torque"     # or "pd" (kp [N m/rad], kd [N m s/rad]) or "passive"
    kp = 400.0                   # computed torque: [1/s^2]
    kd = 40.0                    # computed torque: [1/s]

    [initial]                    # the state at the start of the first step, on the surface y = 0
    theta_dot = -2.6             # [rad/s]; or omit [initial] to start on the zero-dynamics fixed point

The endpoints of h_d are not in the file: they follow from the design's double support.
"""

from __future__ import annotations

import math
import re
from importlib import resources
from pathlib import Path
from typing import Any

from biped_pin import __version__, ranges
from biped_pin._checks import FLAG, PATH, door
from biped_pin._common import parse_toml, read_toml
from biped_pin.errors import BipedPinError, GaitFileError
from biped_pin.output import stamp, write_text_atomic
from biped_pin.ranges import Range
from biped_pin.walking.control import ComputedTorque, Controller, Passive, PDControl
from biped_pin.walking.gait import Gait

FORMAT = "biped_pin.gait/1"

#: The default gait of the paper's design, shipped with the package.
DEFAULT_GAIT_RESOURCE = "paper_gait.toml"


def _number(where: str, key: str, value: Any, accepted: Range | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
        raise GaitFileError(f"{where}: '{key}' must be a finite number, got {value!r}")
    reason = None if accepted is None else accepted.violation(value)
    if reason is not None:
        raise GaitFileError(f"{where}: '{key}' {reason}")
    return float(value)


def _check_keys(where: str, table: str, data: dict[str, Any], allowed: tuple[str, ...]) -> None:
    unknown = [k for k in data if k not in allowed]
    if unknown:
        raise GaitFileError(f"{where}: [{table}] has unknown key(s) {', '.join(unknown)}; valid: {', '.join(allowed)}")


def gait_from_dict(data: dict[str, Any], where: str = "<gait>") -> Gait:
    """Builds a gait from parsed TOML; errors name ``where`` and the field."""
    if not isinstance(data, dict):
        raise GaitFileError(f"{where}: a gait must be a table of keys (parsed TOML), got {type(data).__name__}")
    _check_keys(
        where,
        "top level",
        data,
        ("format", "name", "step_length", "design_hash", "virtual_constraint", "controller", "initial"),
    )
    for key in ("format", "name", "step_length", "virtual_constraint", "controller"):
        if key not in data:
            raise GaitFileError(f"{where}: missing '{key}'")
    if data["format"] != FORMAT:
        raise GaitFileError(f"{where}: format = {data['format']!r} is not supported; expected {FORMAT!r}")
    vc = data["virtual_constraint"]
    if not isinstance(vc, dict):
        raise GaitFileError(f"{where}: 'virtual_constraint' must be a table")
    _check_keys(where, "virtual_constraint", vc, ("crank_progress",))
    progress = vc.get("crank_progress", [])
    if not isinstance(progress, list):
        raise GaitFileError(f"{where}: 'virtual_constraint.crank_progress' must be a list of numbers")
    progress = [_number(where, f"virtual_constraint.crank_progress[{k}]", v) for k, v in enumerate(progress)]
    ctl = data["controller"]
    if not isinstance(ctl, dict) or "type" not in ctl:
        raise GaitFileError(f"{where}: [controller] needs 'type' = computed_torque, pd or passive")
    kind = ctl["type"]
    if kind == "passive":
        _check_keys(where, "controller", ctl, ("type",))
        controller: Controller = Passive()
    elif kind in ("computed_torque", "pd"):
        _check_keys(where, "controller", ctl, ("type", "kp", "kd"))
        for key in ("kp", "kd"):
            if key not in ctl:
                raise GaitFileError(f"{where}: [controller] of type {kind!r} needs '{key}'")
        gains = (
            _number(where, "controller.kp", ctl["kp"], ranges.GAIN_KP),
            _number(where, "controller.kd", ctl["kd"], ranges.GAIN_KD),
        )
        try:
            controller = ComputedTorque(*gains) if kind == "computed_torque" else PDControl(*gains)
        except BipedPinError as e:
            raise GaitFileError(f"{where}: {e}") from e
    else:
        raise GaitFileError(f"{where}: controller.type = {kind!r}; use computed_torque, pd or passive")
    theta_dot = None
    if "initial" in data:
        init = data["initial"]
        if not isinstance(init, dict):
            raise GaitFileError(f"{where}: 'initial' must be a table")
        _check_keys(where, "initial", init, ("theta_dot",))
        if "theta_dot" in init:
            theta_dot = _number(where, "initial.theta_dot", init["theta_dot"], ranges.JOINT_VELOCITY)
    name = data["name"]
    if not isinstance(name, str) or not name:
        raise GaitFileError(f"{where}: 'name' must be a non-empty string")
    made_for = data.get("design_hash")
    if made_for is not None and not (isinstance(made_for, str) and re.fullmatch(r"[0-9a-f]{64}", made_for)):
        raise GaitFileError(f"{where}: 'design_hash' must be 64 lowercase hex digits (a SHA-256), got {made_for!r}")
    step_length = _number(where, "step_length", data["step_length"], ranges.STEP_LENGTH)
    try:
        return Gait(name, step_length, tuple(progress), controller, theta_dot, made_for)
    except GaitFileError as e:
        raise GaitFileError(f"{where}: {e}") from e


@door(path=PATH)
def load_gait(path: str | Path) -> Gait:
    """Reads a gait TOML file (errors name the file and the field)."""
    return gait_from_dict(read_toml(path, GaitFileError, "gait file"), str(path))


def default_gait() -> Gait:
    """The default gait of the paper's design (package data ``paper_gait.toml``)."""
    text = resources.files("biped_pin").joinpath("data", DEFAULT_GAIT_RESOURCE).read_text(encoding="utf-8")
    where = f"biped_pin/data/{DEFAULT_GAIT_RESOURCE}"
    return gait_from_dict(parse_toml(text, where, GaitFileError), where)


def gait_to_toml(gait: Gait) -> str:
    """TOML text of ``gait`` (stamped header)."""
    lines = [f'format = "{FORMAT}"', f'name = "{gait.name}"', f"step_length = {gait.step_length!r}  # [m]"]
    if gait.design_hash is not None:
        lines.append(f'design_hash = "{gait.design_hash}"  # the design this gait was made for')
    lines.append("")
    lines += ["[virtual_constraint]", f"crank_progress = [{', '.join(repr(f) for f in gait.crank_progress)}]", ""]
    c = gait.controller
    if isinstance(c, Passive):
        lines += ["[controller]", 'type = "passive"']
    elif isinstance(c, ComputedTorque):
        lines += ["[controller]", 'type = "computed_torque"', f"kp = {c.kp!r}  # [1/s^2]", f"kd = {c.kd!r}  # [1/s]"]
    else:
        lines += ["[controller]", 'type = "pd"', f"kp = {c.kp!r}  # [N m/rad]", f"kd = {c.kd!r}  # [N m s/rad]"]
    if gait.initial_theta_dot is not None:
        lines += ["", "[initial]", f"theta_dot = {gait.initial_theta_dot!r}  # [rad/s]"]
    return stamp("\n".join(lines) + "\n", "#", f"biped_pin {__version__} gait file; edit freely", kind="gait")


@door(gait=Gait, path=PATH, force=FLAG)
def save_gait(gait: Gait, path: str | Path, force: bool = False) -> Path:
    """Writes a gait file (complete or not at all; never replaces a user's file without force)."""
    return write_text_atomic(Path(path), gait_to_toml(gait), force=force)
