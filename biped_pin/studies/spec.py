"""The sweep spec (SPEC.toml): named parameters as grids, lists or seeded random samples.

A spec has three tables (a commented example: ``scripts/sweep_example.toml``)::

    [sweep]
    name = "speed"        # names the figure and the CSV: a plain file name (1-100 characters, no
                          # / or \\, no control characters, not starting with "." or "-")
    seed = 0              # seed of the random samples, 0 .. 2**32 - 1
    samples = 8           # number of random samples (only with random parameters)

    [base]                # settings of every point (defaults: the paper's request)
    walking_rate = 0.49   # [m/s]
    steps_per_s = 2.0     # [1/s]; when walking_rate is swept and steps_per_s is not, the
                          # step length walking_rate / steps_per_s of [base] is kept
    mu = 0.65
    max_power = 40.0      # [W]; omit for no limit
    masses = "fixed"      # "fixed" (the design's femur/tibia masses) or "free" (optimised)
    design = "design.toml"  # optional; default the paper's design (a path relative to the spec)
    max_iter = 10         # SLSQP iterations per point
    degree = 4            # Bezier degree of h_d
    verify_steps = 2      # steps of the full-order verification walk
    continuation = false  # true: continuations when the starts find no gait (slower, measured bounds)
    robustness = false    # true: a reduced robustness certificate of every stable point (seconds a point)

    [parameters.walking_rate]
    grid = { start = 0.40, stop = 0.60, num = 5 }   # num points, both ends included
    [parameters.femur_mass]
    values = [0.4, 0.8, 1.478]                      # a list
    [parameters."geometry.femur_lever_length"]
    random = { low = 0.06, high = 0.09 }             # uniform, seeded, [sweep] samples of them

Grid and list parameters form a Cartesian product; the random parameters are drawn jointly
``samples`` times and crossed with that product. Parameter names
(:mod:`biped_pin.studies.parameters`): ``SCALAR_PARAMETERS`` and ``geometry.<LegGeometry field>`` /
``masses.<LinkMasses field>`` of the design.
Every [base] number is checked against the range the same setting has as a parameter
(``parameter_range``; ``max_iter``, ``degree``, ``verify_steps`` against
:data:`~biped_pin.ranges.ITERATIONS`, :data:`~biped_pin.ranges.DEGREE`, :data:`~biped_pin.ranges.STEPS`).
Every check runs before any point is computed (:class:`~biped_pin.errors.SweepSpecError`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, overload

import numpy as np

from biped_pin import ranges
from biped_pin._common import read_toml
from biped_pin.errors import SweepSpecError
from biped_pin.output import stem_violation
from biped_pin.studies.memory_budget import BYTES_PER_POINT, available_memory, memory_violation
from biped_pin.studies.parameters import (
    SCALAR_PARAMETERS,
    _check_range,
    design_parameters,
    known_parameters,
    parameter_range,
)

_BASE_KEYS = {
    "walking_rate": float,
    "steps_per_s": float,
    "mu": float,
    "max_power": float,
    "masses": str,
    "design": str,
    "max_iter": int,
    "degree": int,
    "verify_steps": int,
    "continuation": bool,
    "robustness": bool,
}


#: Ranges of the whole-number [base] settings.
_INT_RANGES: Mapping[str, ranges.Range] = {
    "max_iter": ranges.ITERATIONS,
    "degree": ranges.DEGREE,
    "verify_steps": ranges.STEPS,
}


@dataclass(frozen=True)
class Axis:
    """One swept parameter.

    Attributes:
        name: Parameter name.
        kind: ``"grid"``, ``"values"`` or ``"random"``.
        values: The grid or list values (empty for random) [SI].
        low: Lower end of a random parameter (or of the grid/list) [SI].
        high: Upper end [SI].
    """

    name: str
    kind: str
    values: tuple[float, ...]
    low: float
    high: float


@dataclass(frozen=True)
class SweepSpec:
    """A parsed, validated sweep spec.

    Attributes:
        name: Study name.
        seed: Seed of the random samples.
        samples: Number of random samples (1 without random parameters).
        base: The [base] table (settings of every point).
        axes: The swept parameters, in the file's order.
        source: Where the spec came from (a path or ``"<dict>"``).
    """

    name: str
    seed: int
    samples: int
    base: Mapping[str, Any]
    axes: tuple[Axis, ...]
    source: str = "<dict>"

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the swept parameters."""
        return tuple(a.name for a in self.axes)

    def size(self) -> int:
        """Number of points."""
        grid = math.prod(len(a.values) for a in self.axes if a.kind != "random")
        return grid * self.samples

    def __post_init__(self) -> None:
        reason = stem_violation(self.name)
        if reason is not None:  # parse_spec names the file; this guards specs built in Python
            raise SweepSpecError(f"{self.source}: [sweep] name {reason}")

    def points(self) -> Points:
        """The points: dicts parameter -> value, in a fixed order (grid product x samples), made on demand."""
        return Points(self)

    def fingerprint(self) -> str:
        """SHA-256 of what defines the points and their settings (resume checks it)."""
        body = {
            "seed": self.seed,
            "samples": self.samples,
            "base": dict(self.base),
            "axes": [vars(a) for a in self.axes],
        }
        return hashlib.sha256(json.dumps(body, sort_keys=True, default=str).encode()).hexdigest()


class Points(Sequence[dict[str, float]]):
    """The points of a spec as a read-only sequence: point ``i`` is computed when asked for.

    Point ``i`` is grid combination ``i // samples`` (the last grid or list parameter varies
    fastest, as in :func:`itertools.product`) with random sample ``i % samples``; the samples
    are drawn once, jointly, from the spec's seed. A 10-million-point spec costs its draws, not
    10 million dicts.
    """

    def __init__(self, spec: SweepSpec) -> None:
        self._names = spec.parameter_names
        self._fixed = [a for a in spec.axes if a.kind != "random"]
        self._rand = [a for a in spec.axes if a.kind == "random"]
        self._samples = spec.samples
        self._size = spec.size()
        rng = np.random.default_rng(spec.seed)
        self._draws = rng.uniform(
            [a.low for a in self._rand], [a.high for a in self._rand], size=(spec.samples, len(self._rand))
        )

    def __len__(self) -> int:
        return self._size

    @overload
    def __getitem__(self, i: int) -> dict[str, float]: ...

    @overload
    def __getitem__(self, i: slice) -> list[dict[str, float]]: ...

    def __getitem__(self, i: int | slice) -> dict[str, float] | list[dict[str, float]]:
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(self._size))]
        i = int(i) + (self._size if i < 0 else 0)
        if not 0 <= i < self._size:
            raise IndexError(f"point {i} of {self._size}")
        combo, sample = divmod(i, self._samples)
        point: dict[str, float] = {}
        for axis in reversed(self._fixed):
            combo, k = divmod(combo, len(axis.values))
            point[axis.name] = float(axis.values[k])
        point.update({a.name: float(v) for a, v in zip(self._rand, self._draws[sample], strict=True)})
        return {n: point[n] for n in self._names}

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Sequence) or len(self) != len(other):
            return False
        return all(a == b for a, b in zip(self, other, strict=True))

    __hash__ = None  # type: ignore[assignment]


def _number(where: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
        raise SweepSpecError(f"{where}: must be a finite number, got {value!r}")
    return float(value)


def _axis(name: str, table: object, max_points: int | None = None, memory: int | None = None) -> Axis:
    where = f"parameters.{name}"
    if name not in known_parameters():
        raise SweepSpecError(f"{where}: unknown parameter; use one of {', '.join(known_parameters())}")
    if not isinstance(table, Mapping) or len(set(table) & {"grid", "values", "random"}) != 1 or len(table) != 1:
        raise SweepSpecError(
            f"{where}: give exactly one of grid = {{start, stop, num}}, values = [...], random = {{low, high}}"
        )
    kind, body = next(iter(table.items()))
    if kind == "values":
        if not isinstance(body, list) or not body:
            raise SweepSpecError(f"{where}.values: must be a non-empty list of numbers, got {body!r}")
        values = tuple(_number(f"{where}.values", v) for v in body)
        _check_range(f"{where}.values", name, values)
        return Axis(name, kind, values, min(values), max(values))
    keys = {"grid": {"start", "stop", "num"}, "random": {"low", "high"}}[kind]
    if not isinstance(body, Mapping) or set(body) != keys:
        raise SweepSpecError(f"{where}.{kind}: needs exactly the keys {sorted(keys)}, got {body!r}")
    if kind == "random":
        low, high = _number(f"{where}.random.low", body["low"]), _number(f"{where}.random.high", body["high"])
        if not low < high:
            raise SweepSpecError(
                f"{where}.random: empty or inverted range low = {low:g} >= high = {high:g}; need low < high"
            )
        _check_range(f"{where}.random", name, (low, high))
        return Axis(name, kind, (), low, high)
    start, stop = _number(f"{where}.grid.start", body["start"]), _number(f"{where}.grid.stop", body["stop"])
    num = body["num"]
    if isinstance(num, bool) or not isinstance(num, int) or num < 1:
        raise SweepSpecError(f"{where}.grid.num: must be an integer >= 1, got {num!r}")
    if max_points is not None and num > max_points:  # before the grid is built: num = 10**12 is no MemoryError
        raise SweepSpecError(
            f"{where}.grid.num = {num} is more than --max-points {max_points}; coarsen the grid or raise --max-points"
        )
    too_big = memory_violation(num, memory)
    if too_big is not None:
        raise SweepSpecError(f"{where}.grid.num = {num}: {too_big}")
    if start > stop or (num > 1 and start == stop):
        raise SweepSpecError(
            f"{where}.grid: empty or inverted range start = {start:g} >= stop = {stop:g}; "
            "need start < stop (start = stop only with num = 1)"
        )
    _check_range(f"{where}.grid", name, (start, stop))
    values = tuple(float(v) for v in np.linspace(start, stop, num))
    return Axis(name, kind, values, min(values), max(values))


def _base(table: object) -> dict[str, Any]:
    """The [base] table, every number inside the range the same setting has as a parameter."""
    if not isinstance(table, Mapping):
        raise SweepSpecError(f"base: must be a table, got {table!r}")
    out: dict[str, Any] = {}
    for key, value in table.items():
        if key not in _BASE_KEYS:
            raise SweepSpecError(f"base.{key}: unknown setting; use one of {', '.join(_BASE_KEYS)}")
        kind = _BASE_KEYS[key]
        if kind is float:
            value = _number(f"base.{key}", value)
            _check_range(f"base.{key}", key, (value,))
        elif kind is int:
            accepted = _INT_RANGES[key]
            whole = isinstance(value, int) and not isinstance(value, bool)
            reason = accepted.violation(value) if whole else f"must be a whole number, got {value!r}"
            if reason is not None:
                raise SweepSpecError(f"base.{key}: {reason} ({accepted.what})")
        elif kind is str and not isinstance(value, str):
            raise SweepSpecError(f"base.{key}: must be a string, got {value!r}")
        elif kind is bool and not isinstance(value, bool):
            raise SweepSpecError(f"base.{key}: must be true or false, got {value!r}")
        out[key] = value
    if out.get("masses", "fixed") not in ("fixed", "free"):
        raise SweepSpecError(f'base.masses: must be "fixed" or "free", got {out["masses"]!r}')
    return out


def parse_spec(
    data: Mapping[str, Any], source: str = "<dict>", max_points: int | None = None, memory: int | None = None
) -> SweepSpec:
    """Validates a spec given as nested dicts (the TOML's tables).

    Args:
        data: The tables.
        source: Where they came from (named in the errors).
        max_points: Refuse more points than this (``--max-points``).
        memory: Bytes the sweep may use (:func:`available_memory`): refuse more points than
            fit at :data:`BYTES_PER_POINT` each, before anything of that size is built.

    Raises:
        SweepSpecError: unknown table, parameter or setting; empty or inverted range; random
            parameters without ``samples``; more points than ``max_points`` or than fit in
            ``memory``; a seed outside :data:`~biped_pin.ranges.SEED`; a ``[sweep] name`` that
            is not a safe file name (:func:`~biped_pin.output.stem_violation`); a [base] value
            outside its range.
    """
    unknown = set(data) - {"sweep", "base", "parameters"}
    if unknown:
        raise SweepSpecError(
            f"{source}: unknown table(s) {sorted(unknown)}; a spec has [sweep], [base], [parameters.*]"
        )
    sweep = data.get("sweep", {})
    if not isinstance(sweep, Mapping) or set(sweep) - {"name", "seed", "samples"}:
        raise SweepSpecError(f"{source}: [sweep] takes name, seed, samples; got {sweep!r}")
    params = data.get("parameters", {})
    if not isinstance(params, Mapping) or not params:
        raise SweepSpecError(
            f"{source}: no [parameters.NAME] table; name at least one of {', '.join(known_parameters())}"
        )
    axes = tuple(_axis(str(n), t, max_points, memory) for n, t in params.items())
    has_random = any(a.kind == "random" for a in axes)
    samples = sweep.get("samples", 1 if not has_random else None)
    if has_random and (isinstance(samples, bool) or not isinstance(samples, int) or samples < 1):
        raise SweepSpecError(f"{source}: random parameters need [sweep] samples = N (an integer >= 1), got {samples!r}")
    if not has_random and samples != 1:
        raise SweepSpecError(
            f"{source}: [sweep] samples is only for random parameters; remove it or add random = {{low, high}}"
        )
    seed = sweep.get("seed", 0)
    reason = ranges.SEED.violation(seed) if isinstance(seed, int) else f"must be a whole number, got {seed!r}"
    if reason is not None:
        raise SweepSpecError(f"{source}: [sweep] seed {reason} ({ranges.SEED.what})")
    name = sweep.get("name", "sweep")
    reason = stem_violation(name)
    if reason is not None:  # it names the CSV and the figure in --out: a file name, nothing else
        raise SweepSpecError(f'{source}: [sweep] name {reason}; use a plain name such as "speed_map"')
    spec = SweepSpec(name, seed, int(samples), _base(data.get("base", {})), axes, source)
    if max_points is not None and spec.size() > max_points:
        raise SweepSpecError(
            f"{source}: {spec.size()} points is more than --max-points {max_points}; "
            "coarsen the grid or raise --max-points"
        )
    too_big = memory_violation(spec.size(), memory)
    if too_big is not None:
        raise SweepSpecError(f"{source}: {too_big}")
    return spec


def load_spec(path: str | Path, max_points: int | None = None, memory: int | None = None) -> SweepSpec:
    """Reads and validates a SPEC.toml (see the module docstring and :func:`parse_spec`).

    Raises:
        SweepSpecError: the file is missing, not a regular file, larger than 16 MiB, nested too
            deep, not TOML, or invalid (see :func:`parse_spec`).
    """
    path = Path(path)
    spec = parse_spec(read_toml(path, SweepSpecError, "spec"), str(path), max_points, memory)
    design = spec.base.get("design")
    if design is not None and not Path(design).is_absolute():
        base = dict(spec.base, design=str((path.parent / str(design)).resolve()))
        spec = dataclasses.replace(spec, base=base)
    return spec


#: The parameters' names and ranges (:mod:`biped_pin.studies.parameters`) and the memory budget
#: (:mod:`biped_pin.studies.memory_budget`) are re-exported.
__all__ = [
    "SCALAR_PARAMETERS",
    "Axis",
    "BYTES_PER_POINT",
    "Points",
    "SweepSpec",
    "available_memory",
    "design_parameters",
    "known_parameters",
    "load_spec",
    "parameter_range",
    "parse_spec",
]
