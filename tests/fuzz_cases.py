"""Fuzz cases of issue 12, shared by ``tests/test_fuzz.py`` (a few hundred examples, CI) and
``scripts/fuzz.py`` (>= 10,000): Hypothesis strategies and one checker per family.

Every checker returns ``"valid"`` (the input was accepted and the result passed the physics or
format checks) or ``"named error"`` (a :class:`~biped_pin.errors.BipedPinError` that names the
offending field, file or option) and fails with an AssertionError on anything else: another
exception type, a NaN in a result, a traceback on stderr, an exit code outside 0/1/2, or output
left behind by a failed command. :data:`OUTCOMES` counts the outcomes per family.
"""

from __future__ import annotations

import contextlib
import io
import math
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np
from hypothesis import strategies as st

from biped_pin import paper
from biped_pin.errors import BipedPinError
from biped_pin.io.design_toml import design_from_dict, design_to_toml, load_design
from biped_pin.io.gait_toml import default_gait, gait_from_dict, gait_to_toml, load_gait
from biped_pin.mechanism.design import paper_design
from biped_pin.mechanism.inertia import LINK_NAMES

#: family -> outcome -> count (filled by the checkers).
OUTCOMES: dict[str, Counter] = {}
#: Error type -> count of the designs that passed the file layer but failed later in the pipeline.
ERRORS: Counter = Counter()

_GEOMETRY_KEYS = tuple(paper.GEOMETRY)
_LENGTH_KEYS = tuple(k for k in _GEOMETRY_KEYS if not k.endswith("branch") and k != "alpha_mech")
_MASS_KEYS = tuple(paper.MASSES)
_FIELD_WORDS = (*_GEOMETRY_KEYS, *_MASS_KEYS, "gravity", "name", "format", "inertials", "loop", "geometry", "masses")


def _count(family: str, outcome: str) -> str:
    OUTCOMES.setdefault(family, Counter())[outcome] += 1
    return outcome


# --------------------------------------------------------------------------- values

#: Anything a user might type where a number belongs.
WILD = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.sampled_from([0, -1, 1e-320, 1e308, -0.0, True, "0.1", None, [0.1], {"a": 1}]),
)


def _scaled(value: float, low: float, high: float) -> st.SearchStrategy:
    """``value`` times a log-uniform factor in [low, high]."""
    return st.floats(math.log(low), math.log(high)).map(lambda x: value * math.exp(x))


@st.composite
def design_dicts(draw) -> dict:
    """Parsed-TOML design tables: near the paper's linkage (many assemble), far, or wild."""
    mode = draw(st.sampled_from(["near", "near", "near", "far", "wild"]))
    scale = draw(_scaled(1.0, 0.5, 2.0)) if mode != "wild" else 1.0
    geometry: dict = {}
    for key in _LENGTH_KEYS:
        base = paper.GEOMETRY[key] * scale
        value = draw(_scaled(base, 0.95, 1.05) if mode == "near" else _scaled(base, 0.3, 3.0))
        geometry[key] = draw(WILD) if mode == "wild" and draw(st.booleans()) else value
    geometry["alpha_mech"] = paper.GEOMETRY["alpha_mech"] + draw(st.floats(-0.3, 0.3))
    for key in ("femur_branch", "tibia_branch"):
        geometry[key] = draw(st.sampled_from([1, -1])) if mode != "wild" else draw(st.sampled_from([1, -1, 0, 2, True]))
    masses = {
        k: (draw(WILD) if mode == "wild" and draw(st.booleans()) else draw(_scaled(v, 0.2, 5.0)))
        for k, v in paper.MASSES.items()
    }
    data: dict = {"format": "biped_pin.design/1", "name": "fuzz", "geometry": geometry, "masses": masses}
    if draw(st.integers(0, 4)) == 0:
        data["gravity"] = draw(st.one_of(st.floats(0.05, 200.0), WILD))
    if draw(st.integers(0, 3)) == 0:  # an [inertials] override of all six links
        data["inertials"] = {
            link: {
                "mass": draw(st.one_of(_scaled(0.3, 0.1, 10.0), WILD))
                if mode == "wild"
                else draw(_scaled(0.3, 0.1, 10.0)),
                "com": [draw(st.floats(-0.2, 0.2)), draw(st.floats(-0.05, 0.05))],
                "inertia": draw(st.floats(0.0, 0.02)),
            }
            for link in LINK_NAMES
        }
    if mode == "wild" and draw(st.booleans()):
        data.pop(draw(st.sampled_from(sorted(data))))
    return data


# --------------------------------------------------------------------------- designs through the pipeline


def _names_a_field(message: str) -> bool:
    return any(word in message for word in _FIELD_WORDS)


def check_design_pipeline(data: dict, crank_angle: float, theta: float, rates: tuple[float, float]) -> str:
    """design -> kinematics -> URDF + sidecar -> Pinocchio -> dynamics -> impact, or a named error."""
    from biped_pin.dynamics.impact import impact_map
    from biped_pin.dynamics.reduced import ground_reaction, reduced_dynamics
    from biped_pin.mechanism.composition import design_double_support, step_length
    from biped_pin.model.robot import closure_residuals
    from biped_pin.model.robot_build import load_robot_model
    from biped_pin.model.urdf import write_model_files
    from biped_pin.model.walker_build import walker_from_robot

    try:
        design = design_from_dict(data, "<fuzz>")
    except BipedPinError as e:
        assert _names_a_field(str(e)), f"the error names no field: {e}"
        return _count("design", "named error")
    longest = float(np.max(step_length(design.geometry, np.linspace(0.0, 2.0 * math.pi, 181))))
    step = 0.6 * longest  # a step the linkage can make (the paper's 0.245 m fits only designs near it)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            paths = write_model_files(design, tmp, step_length=step)
            robot = load_robot_model(paths["urdf"], paths["closures"])
            walker = walker_from_robot(robot)
            dyn = reduced_dynamics(walker, [crank_angle, theta], rates)
            q_full = walker.configuration(crank_angle, theta, walker.legs[0], (0.0, 0.0))
            support = design_double_support(design.geometry, step)
            hit = impact_map(walker, [support.crank_angle_minus, support.theta_minus], [-6.0, -1.0])
    except BipedPinError as e:
        assert str(e), "an empty error message"
        ERRORS[str(e)[:90]] += 1
        return _count("design", "named error")
    closures = closure_residuals(robot, q_full)
    assert max(closures.values()) <= 1e-10, f"closures open: {closures}"
    d = dyn.mass_matrix
    assert np.allclose(d, d.T, rtol=1e-9, atol=1e-12), f"D not symmetric: {d}"
    assert np.all(np.linalg.eigvalsh(0.5 * (d + d.T)) > 0.0), f"D not positive definite: {d}"
    grf = ground_reaction(walker, dyn, 0.0)
    assert math.isfinite(grf.tangential) and math.isfinite(grf.normal), f"GRF not finite: {grf}"
    assert np.all(np.isfinite(dyn.coriolis)) and np.all(np.isfinite(dyn.gravity))
    assert np.all(np.isfinite(hit.qd_after)) and np.all(np.isfinite(hit.impulse)), "impact not finite"
    return _count("design", "valid")


# --------------------------------------------------------------------------- gaits


@st.composite
def gait_dicts(draw) -> dict:
    """Parsed-TOML gait tables: mostly plausible, some wild."""
    wild = draw(st.integers(0, 3)) == 0
    value = (lambda s: draw(st.one_of(s, WILD))) if wild else draw
    progress = sorted(draw(st.lists(st.floats(0.01, 0.99), max_size=6, unique=True)))
    kind = draw(st.sampled_from(["computed_torque", "pd", "passive"] + (["cubic", 3] if wild else [])))
    controller: dict = {"type": kind}
    if kind != "passive":
        controller |= {"kp": value(st.floats(1.0, 5000.0)), "kd": value(st.floats(0.0, 200.0))}
    data = {
        "format": "biped_pin.gait/1",
        "name": draw(st.text(min_size=0, max_size=12)) if wild else "fuzz",
        "step_length": value(st.floats(0.05, 0.3)),
        "virtual_constraint": {"crank_progress": [value(st.just(f)) for f in progress]},
        "controller": controller,
    }
    if draw(st.booleans()):
        data["initial"] = {"theta_dot": value(st.floats(-5.0, 0.0))}
    if wild and draw(st.booleans()):
        data.pop(draw(st.sampled_from(sorted(data))))
    return data


_PAPER_GEOMETRY = paper_design().geometry
_GAIT_WORDS = ("<fuzz>", "step_length", "step length", "crank_progress", "controller", "theta_dot", "h_d")


def check_gait(data: dict) -> str:
    """A gait table is accepted (its h_d on the paper's design is finite) or a named error."""
    try:
        gait = gait_from_dict(data, "<fuzz>")
        vc = gait.virtual_constraint(_PAPER_GEOMETRY)
    except BipedPinError as e:
        assert any(word in str(e) for word in _GAIT_WORDS), f"the error names no field: {e}"
        return _count("gait", "named error")
    theta = np.linspace(vc.theta_plus, vc.theta_minus, 11)
    assert np.all(np.isfinite(vc.values(theta))), "h_d not finite"
    return _count("gait", "valid")


# --------------------------------------------------------------------------- file bytes


def _target_csv_bytes() -> bytes:
    from biped_pin.mechanism.target_gait_csv import save_target_csv, winter_target

    with tempfile.TemporaryDirectory() as tmp:
        return save_target_csv(winter_target(), Path(tmp) / "t.csv").read_bytes()


#: Valid files whose mutations are fuzzed: kind -> bytes.
SEEDS: dict[str, bytes] = {
    "design": design_to_toml(paper_design()).encode(),
    "gait": gait_to_toml(default_gait()).encode(),
    "target": _target_csv_bytes(),
}

_NUMBERS = [b"1e308", b"-1e308", b"1e-320", b"nan", b"inf", b"-0", b"0", b"99999999999999999999999", b"-1", b"1e6"]


@st.composite
def mutations(draw) -> tuple[str, bytes]:
    """(kind, bytes): a valid design, gait or target file truncated, bit-flipped, re-encoded, ..."""
    kind = draw(st.sampled_from(sorted(SEEDS)))
    data = bytearray(SEEDS[kind])
    for _ in range(draw(st.integers(1, 3))):
        how = draw(st.sampled_from(["truncate", "flip", "number", "encoding", "insert", "delete_line"]))
        if how == "truncate" and data:
            del data[draw(st.integers(0, len(data) - 1)) :]
        elif how == "flip" and data:
            k = draw(st.integers(0, len(data) - 1))
            data[k] ^= 1 << draw(st.integers(0, 7))
        elif how == "number":
            text = bytes(data)
            spots = [k for k in range(len(text) - 1) if text[k : k + 1] == b"=" or text[k : k + 1] == b","]
            if spots:
                k = draw(st.sampled_from(spots)) + 1
                end = k
                while end < len(text) and text[end : end + 1] not in (b",", b"\n", b"#", b"]"):
                    end += 1
                data = bytearray(text[:k] + b" " + draw(st.sampled_from(_NUMBERS)) + text[end:])
        elif how == "encoding":
            data = bytearray(
                bytes(data)
                .decode("utf-8", "replace")
                .encode(draw(st.sampled_from(["utf-16", "utf-32", "cp1252"])), "replace")
            )
        elif how == "insert":
            k = draw(st.integers(0, len(data)))
            data[k:k] = draw(st.binary(min_size=1, max_size=8))
        elif how == "delete_line":
            lines = bytes(data).split(b"\n")
            if len(lines) > 1:
                del lines[draw(st.integers(0, len(lines) - 1))]
            data = bytearray(b"\n".join(lines))
    return kind, bytes(data)


def check_file(kind: str, data: bytes) -> str:
    """The loader of ``kind`` accepts the bytes (a valid object) or names the file."""
    from biped_pin.mechanism.target_gait_csv import load_target_csv

    loader = {"design": load_design, "gait": load_gait, "target": load_target_csv}[kind]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"fuzz.{'csv' if kind == 'target' else 'toml'}"
        path.write_bytes(data)
        try:
            result = loader(path)
        except BipedPinError as e:
            assert str(path) in str(e), f"the error does not name the file: {e}"
            assert str(e).count(str(path)) == 1, f"the file is named twice: {e}"
            return _count(f"{kind} file", "named error")
    if kind == "target":
        assert np.all(np.isfinite(result.femur)) and np.all(np.isfinite(result.tibia))
    return _count(f"{kind} file", "valid")


# --------------------------------------------------------------------------- command lines

#: Cheap commands (they may run to the end) and expensive ones (only with a bad option).
CHEAP = ("export", "dynamics", "impact")
EXPENSIVE = ("synth", "simulate", "stability", "optimize", "reproduce", "view", "animate")

_NUMBER_TEXT = st.one_of(
    st.sampled_from(
        ["0", "-1", "1e200", "nan", "inf", "-inf", "", "abc", "0x10", "1,2", "1e-400", "2", "0.3", "-6.28"]
    ),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**12), 10**12).map(str),
)

_OPTIONS = {
    "export": ["--design"],
    "dynamics": ["--q-i", "--q-m", "--qd-i", "--qd-m", "--design", "--stance", "--json"],
    "impact": ["--step-length", "--step-time", "--qd-i", "--qd-m", "--mu", "--method", "--json", "--design"],
    "synth": ["--seed", "--window", "--target"],
    "simulate": ["--steps", "--mu", "--design", "--gait"],
    "stability": ["--steps", "--mu", "--slope-deg", "--model", "--design", "--gait"],
    "optimize": ["--rate", "--steps-per-s", "--mu", "--max-power", "--degree", "--max-iter", "--starts", "--seed"],
    "reproduce": [
        "--rate",
        "--steps-per-s",
        "--mu",
        "--max-power",
        "--speed-bounds",
        "--rotor-inertias",
        "--motor-mass",
    ],
    "view": ["--steps", "--port", "--design", "--gait"],
    "animate": ["--steps", "--design", "--gait"],
}
#: An option value that is always refused (makes an expensive command fail before its work).
_ALWAYS_BAD = {
    "synth": ["--seed", "-1"],
    "simulate": ["--steps", "0"],
    "stability": ["--mu", "nan"],
    "optimize": ["--rate", "-0.49"],
    "reproduce": ["--speed-bounds=-0.45"],
    "view": ["--port", "70000"],
    "animate": ["--steps", "1e9"],
}
_OUT = {"export": "dir", "synth": "dir", "simulate": "dir", "optimize": "dir", "reproduce": "dir", "animate": "file"}


@st.composite
def argvs(draw) -> tuple[str, list[str], str]:
    """(command, argv with {tmp} placeholders, output kind)."""
    command = draw(st.sampled_from(CHEAP + EXPENSIVE))
    argv = [command]
    if command == "dynamics":
        argv += ["--q-i", draw(st.sampled_from(["2", "0.5", "-1"])), "--q-m", draw(st.sampled_from(["-1.6", "-1.2"]))]
    for option in draw(st.lists(st.sampled_from(_OPTIONS[command]), max_size=4, unique=True)):
        if option == "--json":
            argv.append(option)
        elif option in ("--design", "--gait", "--target"):
            argv += [
                option,
                draw(st.sampled_from(["{tmp}/missing.toml", "{tmp}/bad.toml", "{tmp}/empty.toml", "{tmp}"])),
            ]
        elif option in ("--stance", "--method", "--window", "--model"):
            argv += [option, draw(st.sampled_from(["right", "left", "reduced", "stance", "biped", "x"]))]
        else:
            argv.append(f"{option}={draw(_NUMBER_TEXT)}")
    if command in EXPENSIVE:
        argv += _ALWAYS_BAD[command]
    kind = _OUT.get(command, "")
    if kind:
        where = draw(st.sampled_from(["{tmp}/out", "{tmp}/afile/out", "{tmp}/out"]))
        argv += ["--out", where + (".html" if kind == "file" else "")]
    if draw(st.booleans()):
        argv.insert(0, "-q")
    return command, argv, kind


def check_cli(command: str, argv: list[str]) -> str:
    """``biped-pin argv`` in-process: exit 0/1/2, no traceback, nothing left behind on failure."""
    from biped_pin.app.cli.main import main

    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "bad.toml").write_bytes(b'format = "\xff"\n')
        (Path(tmp) / "empty.toml").write_text("")
        (Path(tmp) / "afile").write_text("a file, not a folder\n")
        before = sorted(p.name for p in Path(tmp).iterdir())
        args = [a.replace("{tmp}", tmp) for a in argv]
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(args)
            except SystemExit as e:
                code = e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
        text = err.getvalue()
        assert code in (0, 1, 2), f"exit code {code}: {text}"
        assert "Traceback" not in text, text
        assert "nan" not in out.getvalue().lower().replace("nan_", ""), out.getvalue()
        if code != 0:
            assert sorted(p.name for p in Path(tmp).iterdir()) == before, "a failed command left output"
            assert "afile" in before and (Path(tmp) / "afile").read_text() == "a file, not a folder\n"
    return _count("cli", {0: "valid", 1: "named error", 2: "usage error"}[code])


# --------------------------------------------------------------------------- sweep specs

#: Names a spec may give its sweep: plain, hostile (paths, NUL, controls, long), or random text.
_SPEC_NAMES = st.one_of(
    st.sampled_from(
        [
            "speed",
            "femur x tibia",
            "vitesse_é",
            "a" * 100,
            "../escaped",
            "/tmp/biped_pin_fuzz",
            "..",
            ".",
            "-rf",
            "a/b",
            "a\\b",
            "nul\0",
            "tab\t",
            "rtl\u202e",
            "",
            "x" * 101,
            "é" * 101,
            "sweep.json",
        ]
    ),
    st.text(max_size=120),
    st.integers(-5, 5),
)
_SPEC_NUMBER = st.one_of(st.floats(0.05, 2.0), st.floats(-1e3, 1e3), WILD)
_SPEC_PARAMETERS = (
    "walking_rate",
    "steps_per_s",
    "mu",
    "max_power",
    "femur_mass",
    "rotor_inertia",
    "geometry.femur_length",
    "geometry.alpha_mech",
    "masses.femur",
    "leg_length",
)


def _toml_value(value: object) -> str:
    """TOML text of a parsed value (the fuzz writes specs as a user would, then reads them back)."""
    import json

    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(v)}" for k, v in value.items()) + "}"
    return '"None"'


@st.composite
def spec_texts(draw) -> str:
    """SPEC.toml text: near-valid specs, hostile names, odd [base] values, deep nesting, garbage."""
    mode = draw(st.sampled_from(["valid", "valid", "name", "base", "deep", "garbage"]))
    if mode == "deep":
        depth = draw(st.sampled_from([1, 5, 31, 33, 200, 5000, 100_000]))
        opener, closer = draw(st.sampled_from([("[", "]"), ("{a = ", "}")]))
        return "[parameters.mu]\nvalues = [0.5]\n[sweep]\nname = " + opener * depth + "1" + closer * depth + "\n"
    if mode == "garbage":
        return draw(st.text(alphabet=st.sampled_from(list("[]{}=\"'#.\n abc01")), max_size=200))
    sane = mode in ("valid", "name")  # numbers inside every parameter's range, non-empty ranges
    number = st.floats(0.1, 0.9) if sane else _SPEC_NUMBER
    sweep: dict = {}
    if mode == "name" or draw(st.booleans()):
        sweep["name"] = draw(_SPEC_NAMES)
    if draw(st.integers(0, 3)) == 0:
        sweep["seed"] = draw(st.one_of(st.integers(0, 2**32 - 1), st.integers(-(2**70), 2**70), WILD))
    base: dict = {}
    if mode == "base" or draw(st.integers(0, 3)) == 0:
        keys = ["walking_rate", "steps_per_s", "mu", "max_power", "max_iter", "degree", "verify_steps", "masses"]
        for key in draw(st.lists(st.sampled_from([*keys, "continuation", "speed"]), max_size=4, unique=True)):
            base[key] = draw(st.one_of(_SPEC_NUMBER, st.integers(-3, 20_000), st.sampled_from(["fixed", "free", True])))
    names = _SPEC_PARAMETERS[:-1] if sane else _SPEC_PARAMETERS
    params: dict = {}
    for name in draw(st.lists(st.sampled_from(names), min_size=1 if sane else 0, max_size=3, unique=True)):
        low, high = draw(number), draw(number)
        if sane:
            low, high = min(low, high), max(low, high) + 0.05
        num = draw(st.integers(1, 12) if sane else st.one_of(st.integers(1, 12), st.integers(-2, 10**9)))
        params[name] = draw(
            st.sampled_from(
                [
                    {"values": [low, high]},
                    {"grid": {"start": low, "stop": high, "num": num}},
                    {"random": {"low": low, "high": high}},
                ]
            )
        )
    if any("random" in p for p in params.values()) and draw(st.integers(0, 4)) > 0:
        sweep["samples"] = draw(st.integers(1, 6) if sane else st.one_of(st.integers(1, 6), st.integers(-1, 10**7)))
    lines = []
    for table, body in (("sweep", sweep), ("base", base)):
        if body:
            lines += [f"[{table}]", *(f"{k} = {_toml_value(v)}" for k, v in body.items())]
    for name, body in params.items():
        lines += [f'[parameters."{name}"]', *(f"{k} = {_toml_value(v)}" for k, v in body.items())]
    return "\n".join(lines) + "\n"


def check_spec(text: str) -> str:
    """A spec is a valid spec (sane points; a tiny one sweeps with nothing outside --out) or one line."""
    from biped_pin.errors import SweepSpecError
    from biped_pin.output import path_inside, stem_violation
    from biped_pin.studies.engine import run_sweep
    from biped_pin.studies.spec import load_spec, parameter_range
    from biped_pin.studies.toy_point import toy_point

    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp) / "work"
        work.mkdir()
        path = work / "spec.toml"
        path.write_text(text, encoding="utf-8", errors="surrogatepass")
        try:
            spec = load_spec(path, max_points=2000, memory=2**30)
        except SweepSpecError as e:
            assert str(e) and "\n" not in str(e), f"not one line: {e!r}"
            return _count("sweep spec", "named error")
        assert stem_violation(spec.name) is None and 1 <= spec.size() <= 2000, spec
        points = spec.points()
        for point in (points[0], points[-1]):
            for name, value in point.items():
                assert parameter_range(name).contains(value), f"{name} = {value} outside its range"
        if spec.size() <= 3:  # an end-to-end sweep: every file inside --out
            out = path_inside(work, "out")
            run_sweep(spec, out, toy_point, "serial")
            outside = {p.name for p in work.iterdir()} - {"spec.toml", "out"}
            assert not outside and not Path("/tmp/biped_pin_fuzz.csv").exists(), f"written outside --out: {outside}"
    return _count("sweep spec", "valid")
