"""Design files: load and save a :class:`~biped_pin.mechanism.design.BipedDesign` as TOML.

Format (``format = "biped_pin.design/1"``), SI units (m, kg, rad)::

    format = "biped_pin.design/1"
    name = "my_biped"
    gravity = 9.81            # [m/s^2], optional

    [geometry]                # every key required; names as in LegGeometry
    body_length = 0.080       # r_b, crank pivot O -> hip pivot B [m]
    ...
    femur_branch = 1          # +1 or -1, see biped_pin.conventions
    tibia_branch = -1

    [masses]                  # per mechanism [kg]; the body counts once per mechanism
    body = 0.500              # m_b
    ...

    [inertials.femur]         # optional override of the slender-rod model, per link:
    mass = 1.478              # body, crank, femur_coupler, femur, tibia_coupler, tibia
    com = [0.124, 0.0]        # in the link frame [m]
    inertia = 0.00757         # about the centre of mass [kg m^2]

An override must list all six links. Unknown keys are errors (a typo must not be ignored).
"""

from __future__ import annotations

import difflib
import hashlib
import math
from pathlib import Path
from typing import Any

from biped_pin import __version__
from biped_pin._checks import FLAG, PATH, door
from biped_pin._common import read_toml
from biped_pin.conventions import GRAVITY
from biped_pin.errors import BipedPinError, DesignError, DesignFileError
from biped_pin.mechanism.design import BipedDesign
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.mechanism.inertia import LINK_NAMES, MASS_SYMBOLS, LegInertials, LinkInertial, LinkMasses
from biped_pin.output import stamp, write_text_atomic

FORMAT = "biped_pin.design/1"

_GEOMETRY_NOTES = {
    "body_length": "r_b, crank pivot O -> hip pivot B [m]",
    "crank_length": "r_i, O -> C on the driving link [m]",
    "crank_arm_length": "r_5, O -> E on the driving link [m]",
    "alpha_mech": "internal angle of the driving link, theta_5 = theta_i + alpha_mech [rad]",
    "femur_coupler_length": "r_3, C -> D [m]",
    "femur_lever_length": "r_4, B -> D on the femur [m]",
    "femur_length": "r_m, B -> knee K [m]",
    "tibia_coupler_length": "r_6, E -> F [m]",
    "tibia_lever_length": "r_7, F -> K on the tibia [m]",
    "tibia_length": "r_9, K -> foot P [m]",
    "femur_branch": "assembly branch of D: +1 or -1",
    "tibia_branch": "assembly branch of F: +1 or -1",
}

_MASS_NOTES = {
    "body": "m_b, body share of one mechanism [kg]",
    "crank": "m_i, arm O-C [kg]",
    "crank_arm": "m_5, arm O-E [kg]",
    "crank_web": "m_8, web C-E [kg]",
    "femur_coupler": "m_3 [kg]",
    "femur": "m_m, femur B-D-K [kg]",
    "tibia_coupler": "m_6 [kg]",
    "tibia": "m_9, tibia F-K-P [kg]",
}


def _fmt(value: float) -> str:
    return repr(float(value))


def design_to_toml(design: BipedDesign) -> str:
    """TOML text of ``design`` with a comment per key (units and paper symbol)."""
    body = f'format = "{FORMAT}"\nname = "{design.name}"\n' + _physical_body(design)
    return stamp(body, "#", f"biped_pin {__version__} design file; edit freely (SI units: m, kg, rad)", kind="design")


def design_hash(design: BipedDesign) -> str:
    """The design's content hash: SHA-256 (hex) of its TOML text without the name and comments.

    Two designs with the same gravity, geometry, masses and inertials have the same hash
    whatever their names; any change of a number changes it (floats are written by ``repr``,
    which round-trips exactly). Gait files record it (:mod:`biped_pin.io.gait_toml`).
    """
    lines = [line.split("#", 1)[0].rstrip() for line in _physical_body(design).splitlines()]
    return hashlib.sha256("\n".join(line for line in lines if line).encode("utf-8")).hexdigest()


def _physical_body(design: BipedDesign) -> str:
    """The TOML lines after the name: gravity, geometry, masses, inertials (with comments)."""
    lines = [
        f"gravity = {_fmt(design.gravity)}  # [m/s^2]",
        "",
        "[geometry]",
    ]
    g = design.geometry
    for key, note in _GEOMETRY_NOTES.items():
        value = getattr(g, key)
        text = str(int(value)) if key.endswith("branch") else _fmt(value)
        lines.append(f"{key} = {text}  # {note}")
    lines += ["", "[masses]"]
    for key, note in _MASS_NOTES.items():
        lines.append(f"{key} = {_fmt(getattr(design.masses, key))}  # {note}")
    if design.inertials is not None:
        for link in LINK_NAMES:
            part: LinkInertial = getattr(design.inertials, link)
            lines += [
                "",
                f"[inertials.{link}]",
                f"mass = {_fmt(part.mass)}  # [kg]",
                f"com = [{_fmt(part.com[0])}, {_fmt(part.com[1])}]  # in the link frame [m]",
                f"inertia = {_fmt(part.inertia)}  # about the centre of mass [kg m^2]",
            ]
    return "\n".join(lines) + "\n"


@door(design=BipedDesign, path=PATH, force=FLAG)
def save_design(design: BipedDesign, path: str | Path, force: bool = False) -> Path:
    """Writes ``design`` to ``path`` (complete or not at all; never clobbers a user's file)."""
    return write_text_atomic(Path(path), design_to_toml(design), force=force)


def _number(where: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise DesignFileError(f"{where}: key '{key}' must be a number, got {value!r}")
    if not math.isfinite(float(value)):
        raise DesignFileError(f"{where}: key '{key}' must be finite, got {value!r}")
    return float(value)


def _table(where: str, data: dict[str, Any], key: str, required: bool = True) -> dict[str, Any]:
    if key not in data:
        if required:
            raise DesignFileError(f"{where}: missing table [{key}]")
        return {}
    value = data[key]
    if not isinstance(value, dict):
        raise DesignFileError(f"{where}: '{key}' must be a table [{key}], got {type(value).__name__}")
    return value


def _check_keys(
    where: str, table: str, data: dict[str, Any], expected: list[str] | tuple[str, ...], optional: tuple[str, ...] = ()
) -> None:
    valid = list(expected) + list(optional)
    unknown = [k for k in data if k not in valid]
    if unknown:
        hints = []
        for k in unknown:
            close = difflib.get_close_matches(k, valid, n=1)
            hints.append(f"'{k}'" + (f" (did you mean '{close[0]}'?)" if close else ""))
        raise DesignFileError(
            f"{where}: [{table}] has unknown key(s) {', '.join(hints)}; valid keys: {', '.join(valid)}"
        )
    missing = [k for k in expected if k not in data]
    if missing:
        raise DesignFileError(f"{where}: [{table}] is missing key(s) {', '.join(missing)}")


def design_from_dict(data: dict[str, Any], where: str = "<design>") -> BipedDesign:
    """Builds a design from parsed TOML, with errors naming ``where`` and the key."""
    if not isinstance(data, dict):
        raise DesignFileError(f"{where}: a design must be a table of keys (parsed TOML), got {type(data).__name__}")
    _check_keys(where, "top level", data, ["format", "name", "geometry", "masses"], ("gravity", "inertials"))
    if data["format"] != FORMAT:
        raise DesignFileError(f"{where}: format = {data['format']!r} is not supported; expected {FORMAT!r}")
    geometry = _table(where, data, "geometry")
    _check_keys(where, "geometry", geometry, list(_GEOMETRY_NOTES))
    geo_kwargs: dict[str, Any] = {}
    for key in _GEOMETRY_NOTES:
        if key.endswith("branch"):
            value = geometry[key]
            if isinstance(value, bool) or value not in (1, -1):
                raise DesignFileError(f"{where}: key 'geometry.{key}' must be 1 or -1, got {value!r}")
            geo_kwargs[key] = int(value)
        else:
            geo_kwargs[key] = _number(where, f"geometry.{key}", geometry[key])
    masses = _table(where, data, "masses")
    _check_keys(where, "masses", masses, list(MASS_SYMBOLS))
    mass_kwargs = {k: _number(where, f"masses.{k}", masses[k]) for k in MASS_SYMBOLS}
    inertials = None
    table = _table(where, data, "inertials", required=False)
    if table:
        _check_keys(where, "inertials", table, list(LINK_NAMES))
        parts = {}
        for link in LINK_NAMES:
            entry = _table(where, table, link)
            _check_keys(where, f"inertials.{link}", entry, ["mass", "com", "inertia"])
            com = entry["com"]
            if not isinstance(com, list) or len(com) != 2:
                raise DesignFileError(f"{where}: key 'inertials.{link}.com' must be [x, y], got {com!r}")
            try:
                parts[link] = LinkInertial(
                    _number(where, f"inertials.{link}.mass", entry["mass"]),
                    (_number(where, f"inertials.{link}.com", com[0]), _number(where, f"inertials.{link}.com", com[1])),
                    _number(where, f"inertials.{link}.inertia", entry["inertia"]),
                )
            except DesignError as e:  # the link part does not know its link: name it here
                key = e.field.replace("inertial.", f"inertials.{link}.", 1)
                raise DesignFileError(f"{where}: key '{key}' {e.reason}") from e
        inertials = LegInertials(**parts)
    name = data["name"]
    if not isinstance(name, str):
        raise DesignFileError(f"{where}: key 'name' must be a string, got {name!r}")
    gravity = _number(where, "gravity", data.get("gravity", GRAVITY))
    try:
        return BipedDesign(
            geometry=LegGeometry(**geo_kwargs),
            masses=LinkMasses(**mass_kwargs),
            name=name,
            inertials=inertials,
            gravity=gravity,
        )
    except BipedPinError as e:
        raise DesignFileError(f"{where}: {e}") from e


@door(path=PATH)
def load_design(path: str | Path) -> BipedDesign:
    """Reads a design TOML file.

    Raises:
        DesignFileError: The file is missing, not TOML, or a key is missing, unknown or invalid
            (the message names the file and the key); also when the linkage cannot assemble.
    """
    return design_from_dict(read_toml(path, DesignFileError, "design file"), where=str(path))
