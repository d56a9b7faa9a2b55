"""The ranges table and the code agree: each bound is accepted and one value beyond it refused.

Tried through the reader that uses each range: the design file, the gait file, the command
line's option type. A value at a bound may still fail later for another reason (a 10 m link
that does not assemble): that error must not be the range's. A link made of several masses is
checked against the link mass range at design load, naming the user's keys.
"""

from __future__ import annotations

import argparse
import re
from dataclasses import replace

import pytest

from biped_pin import ranges
from biped_pin.app.cli._args import in_range
from biped_pin.errors import BipedPinError
from biped_pin.io.design_toml import design_to_toml, load_design
from biped_pin.io.gait_toml import default_gait, gait_to_toml, load_gait
from biped_pin.mechanism.design import paper_design

OUTSIDE = "outside the accepted range"


def _beyond(r: ranges.Range) -> tuple[float, float]:
    """One value below ``low`` and one above ``high`` (the next integer, or 0.1 % / 1e-9 away)."""
    if r.integer:
        return r.low - 1, r.high + 1
    return r.low - max(abs(r.low) * 1e-3, 1e-9), r.high + max(abs(r.high) * 1e-3, 1e-9)


def _edited(text: str, section: str, key: str, value: float) -> str:
    """TOML ``text`` with ``key`` of ``[section]`` ("" for the top level) set to ``value``."""
    current, lines, done = "", [], False
    for line in text.splitlines():
        if line.startswith("["):
            current = line.strip("[] ")
        elif current == section and line.split("=")[0].strip() == key:
            line, done = f"{key} = {value!r}", True
        lines.append(line)
    assert done, f"no {key} in [{section}]"
    return "\n".join(lines) + "\n"


def _outcome(load, path, text: str) -> str:
    path.write_text(text)
    try:
        load(path)
    except BipedPinError as e:
        return str(e)
    return ""


_DESIGN_KEYS = [
    ("geometry", "femur_length", ranges.LENGTH),
    ("geometry", "crank_length", ranges.LENGTH),
    ("geometry", "alpha_mech", ranges.ANGLE),
    ("masses", "femur", ranges.MASS),
    ("", "gravity", ranges.GRAVITY),
    ("inertials.femur", "mass", ranges.MASS),
    ("inertials.femur", "inertia", ranges.INERTIA),
]
_GAIT_KEYS = [
    ("", "step_length", ranges.STEP_LENGTH),
    ("controller", "kp", ranges.GAIN_KP),
    ("controller", "kd", ranges.GAIN_KD),
    ("initial", "theta_dot", ranges.JOINT_VELOCITY),
]


def _design_text() -> str:
    design = paper_design()
    return design_to_toml(replace(design, inertials=design.leg_inertials()))


def _gait_text() -> str:
    return gait_to_toml(default_gait()) + "\n[initial]\ntheta_dot = 1.0\n"


@pytest.mark.parametrize(
    ("load", "text", "section", "key", "accepted"),
    [(load_design, _design_text, *k) for k in _DESIGN_KEYS] + [(load_gait, _gait_text, *k) for k in _GAIT_KEYS],
    ids=[f"design {s or 'top'}.{k}" for s, k, _ in _DESIGN_KEYS] + [f"gait {s or 'top'}.{k}" for s, k, _ in _GAIT_KEYS],
)
def test_a_file_key_takes_its_bounds_and_refuses_one_value_beyond(tmp_path, load, text, section, key, accepted):
    base, path = text(), tmp_path / "input.toml"
    for bound in (accepted.low, accepted.high):
        error = _outcome(load, path, _edited(base, section, key, bound))
        assert OUTSIDE not in error, f"{key} = {bound!r} (a bound of {accepted.text()}): {error}"
    for beyond in _beyond(accepted):
        error = _outcome(load, path, _edited(base, section, key, beyond))
        assert OUTSIDE in error and key in error and accepted.text() in error, f"{key} = {beyond!r}: {error!r}"


@pytest.mark.parametrize("name", list(ranges.ALL))
def test_a_command_line_option_takes_its_bounds_and_refuses_one_value_beyond(name):
    accepted = ranges.ALL[name]
    parse = in_range(accepted)
    for bound in (accepted.low, accepted.high):
        text = str(int(bound)) if accepted.integer else repr(float(bound))
        assert parse(text) == bound
    for beyond in _beyond(accepted):
        text = str(int(beyond)) if accepted.integer else repr(float(beyond))
        with pytest.raises(argparse.ArgumentTypeError, match=re.escape(accepted.text())):
            parse(text)


@pytest.mark.parametrize(
    ("keys", "masses"),
    [
        ("masses.crank + masses.crank_arm + masses.crank_web", dict.fromkeys(("crank", "crank_arm", "crank_web"), 4e2)),
        ("masses.body", {"body": 600.0}),
    ],
)
def test_a_link_made_of_several_masses_is_refused_at_design_load_naming_the_keys(tmp_path, keys, masses):
    """Each mass is inside [0.0001, 1000] kg; the rigid link they make is not (it failed at export)."""
    text = design_to_toml(paper_design())
    for key, value in masses.items():
        text = _edited(text, "masses", key, value)
    path = tmp_path / "heavy.toml"
    path.write_text(text)
    with pytest.raises(BipedPinError, match=rf"{re.escape(keys)}: .* kg, above the link mass range \[0.0001, 1000\]"):
        load_design(path)
