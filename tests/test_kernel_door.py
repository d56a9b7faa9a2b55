"""The typed doors into the compiled kernel (walking/kernel_door.py): the only callers of the packed buffers."""

from __future__ import annotations

import ast
import math
import re
from pathlib import Path

import numpy as np
import pytest

from biped_pin.walking import kernel as kn
from biped_pin.walking import kernel_door as door
from biped_pin.walking import kernel_impact
from biped_pin.walking import kernel_sensitivity as ksens
from biped_pin.walking import kernel_step as kstep
from biped_pin.walking.compiled_simulation import packed_for
from biped_pin.walking.control import Passive
from biped_pin.walking.trajectory import SimulationOptions

PACKAGE = Path(__file__).resolve().parents[1] / "biped_pin"
#: Reads of the packed buffers or of a kernel argument list (the issue's grep).
RAW = re.compile(r"packed\.re|\.alphas, |\.binom|p\.re, ")
# The passive compass gait's post-impact state near its 3 deg limit cycle (as in test_hybrid).
X0 = np.array([-0.54205736, -math.pi / 2 + 0.27, 0.71500964, -1.09238359])
OPTIONS = SimulationOptions(steps=1, min_swing_ahead=0.05, ignore_ground_pass=True, check_contact=False)


@pytest.fixture(scope="module")
def packed(compass_models):
    _, model = compass_models
    return packed_for(model, None, Passive(), OPTIONS, X0)


def test_no_module_outside_walking_reads_the_packed_buffers():
    hits = [
        f"{path.relative_to(PACKAGE)}:{n}"
        for path in sorted(PACKAGE.rglob("*.py"))
        if "walking" not in path.relative_to(PACKAGE).parts[:1]
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if RAW.search(line)
    ]
    assert hits == []


def test_walk_step_sample_and_heights_equal_the_raw_kernel(packed):
    st = packed.stance_index("a")
    raw = kstep.walk_step(packed.tables, st, 0.0, X0)
    step = door.walk_step(packed, "a", 0.0, X0)
    assert step.outcome == kstep.OUT_TOUCHDOWN == raw[0]
    assert step.n_seg == raw[4].n > 0 and step.n_first == raw[4].n_first
    assert abs(step.t_end - raw[1]) <= 1e-12
    assert np.abs(step.impact - raw[3]).max() <= 1e-12
    times = np.linspace(0.0, step.t_end, 7)[:-1]
    segs = (step.seg_t, step.seg_h, step.seg_y, step.seg_f, step.n_seg, step.n_first)
    states, u, grf = door.sample(packed, "a", times, *segs, step.x_end)
    ref = kstep.sample(packed.tables, st, times, raw[4], raw[2])
    for got, want in zip((states, u, grf), ref, strict=True):
        assert np.abs(got - want).max() <= 1e-12
    heights = door.touchdown_heights(packed, "a", states)
    assert np.abs(heights - ksens.touchdown_heights(packed.re, packed.im, st, states)).max() <= 1e-12
    assert abs(heights[-1]) <= 1e-9  # the step ends at the swing foot's touchdown


def test_the_step_door_gets_a_plain_tuple_from_the_kernel(packed):
    """A named tuple returned to Python is boxed by running its class's __new__: a signal's exception
    there crashed the process (SIGSEGV on SIGTERM during a long simulate, under load). The entry
    point the door calls returns the segments as a plain tuple, with the named walk_step's values."""
    st = packed.stance_index("a")
    flat = kstep.walk_step_plain(packed.tables, st, 0.0, X0)
    assert type(flat[4]) is tuple and not hasattr(flat[4], "_fields")
    named = kstep.walk_step(packed.tables, st, 0.0, X0)
    assert flat[0] == named[0] and flat[1] == named[1]
    n = named[4].n
    assert flat[4][4:] == (n, named[4].n_first)
    for a, b in zip(flat[4][:4], named[4][:4], strict=True):
        assert np.array_equal(a[:n], b[:n])  # the rows used (the buffers' tails are not written)


def test_impact_of_and_the_complex_step_equal_the_raw_kernel(packed):
    step = door.walk_step(packed, "a", 0.0, X0)
    raw = np.empty(10)
    kernel_impact.impact(packed.re, packed.im, packed.par, packed.stance_index("a"), step.x_end, raw)
    assert np.abs(door.impact_of(packed, "a", step.x_end) - raw).max() <= 1e-12
    # d(impact)/d(mass) by the complex step of the total mass alone, against central differences.
    d_par = np.zeros_like(packed.par)
    d_par[kn.P_MASS] = 1.0
    cplx = door.impact_of(door.complex_pack(packed, 1e-30, d_par=d_par), "a", step.x_end)
    assert cplx.dtype == complex
    h = 1e-6
    plus, minus = (
        door.impact_of(
            kn.Packed(packed.re, packed.im, packed.par + s * h * d_par, packed.alphas, packed.binom, packed.legs),
            "a",
            step.x_end,
        )
        for s in (1.0, -1.0)
    )
    fd = (plus - minus) / (2 * h)
    assert np.abs(cplx.imag / 1e-30 - fd).max() <= 1e-6 * max(1.0, np.abs(fd).max())


def test_the_doors_refuse_a_wrong_shape_in_one_line(packed):
    with pytest.raises(ValueError, match=r"x0 must be \(4,\)"):
        door.walk_step(packed, "a", 0.0, X0[:3])
    with pytest.raises(ValueError, match=r"states must be \(n, 4\)"):
        door.touchdown_heights(packed, "a", X0)
    with pytest.raises(ValueError, match="direction has shape"):
        door.complex_pack(packed, 1e-30, d_par=np.zeros(3))


def test_a_pack_builds_the_kernels_tables_once(packed):
    tables = packed.tables
    assert tables is packed.tables and isinstance(tables, kn.Tables)
    arrays = (packed.re, packed.im, packed.par, packed.alphas, packed.binom)
    assert all(a is b for a, b in zip(tables, arrays, strict=True))
    cplx = door.complex_pack(packed, 1e-30).tables
    assert all(np.iscomplexobj(a) for a in cplx)


#: The most parameters an njit function in biped_pin/walking takes: the model is one ``kernel.Tables``,
#: the integrator's buffers one ``kernel_dop853.Segments`` (the batch's inputs and outputs likewise).
MAX_KERNEL_PARAMETERS = 8

#: njit functions allowed more, with why.
MANY_PARAMETERS: dict[str, str] = {
    # The right-hand side, run at every integrator stage: it takes the model's five arrays unpacked (its
    # callers unpack the Tables), the form scripts/benchmark.py and test_kernel.py time and test it in.
    "kernel.py:closed_loop": "the closed-loop right-hand side, per evaluation",
}


def _kernel_parameters() -> dict[str, int]:
    """The number of parameters of every njit function in biped_pin/walking, by ``module.py:name``."""
    counts: dict[str, int] = {}
    for path in sorted((PACKAGE / "walking").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef) and any("njit" in ast.unparse(d) for d in node.decorator_list):
                a = node.args
                extra = (a.vararg is not None) + (a.kwarg is not None)
                counts[f"{path.name}:{node.name}"] = len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) + extra
    return counts


def test_no_kernel_function_takes_more_than_a_few_parameters():
    counts = _kernel_parameters()
    assert len(counts) > 20  # the scan sees the kernels
    over = {name: n for name, n in counts.items() if n > MAX_KERNEL_PARAMETERS and name not in MANY_PARAMETERS}
    assert over == {}, f"bundle these kernels' arguments (named tuples, <= {MAX_KERNEL_PARAMETERS} parameters)"
    assert {name for name in MANY_PARAMETERS if counts.get(name, 0) <= MAX_KERNEL_PARAMETERS} == set()  # none stale
