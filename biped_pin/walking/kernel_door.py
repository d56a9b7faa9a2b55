"""The compiled kernel's doors for one step: typed Python wrappers over the njit entry points.

Callers outside :mod:`biped_pin.walking` pass a packed model (:class:`~biped_pin.walking.kernel.Packed`)
and a stance leg's name and get typed results back; they never unpack the packed buffers
(``re, im, par, alphas, binom``, which the kernels take as one :class:`~biped_pin.walking.kernel.Tables`)
nor look up stance indices themselves. Shapes are checked here, once
per call, before the compiled code runs (the kernels themselves check nothing).

* :func:`walk_step`: one closed-loop step (:class:`StepResult`);
* :func:`sample`: states, torque and GRF of a step at given times, from its dense output;
* :func:`impact_of`: the impact map's outputs at a pre-impact state;
* :func:`impact_velocity_map`: the impact's velocity map (2, 2) and post-impact angles;
* :func:`touchdown_heights`: the swing foot's height at many states;
* :func:`complex_pack` and :func:`step_derivative`: the complex step through the kernel
  (a pack whose tables, parameters and Bezier coefficients are perturbed along ``i eps d``);
* :func:`push_jump_of`: a state after the velocity jump of a push at the base origin (real or complex step).

The pack's arrays may be complex (a :func:`complex_pack`); every wrapper then returns complex arrays.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from biped_pin.walking import kernel_impact as _impact
from biped_pin.walking import kernel_sensitivity as _ks
from biped_pin.walking import kernel_step as _step
from biped_pin.walking.kernel import P_PUSH_X, P_PUSH_Z, Packed, Tables
from biped_pin.walking.kernel_dop853 import Segments

FloatArray = NDArray[np.float64]
Array = NDArray[np.inexact]


class StepResult(NamedTuple):
    """One step of :func:`walk_step` (fields in the kernel's order, so ``result[k]`` still reads them).

    Attributes:
        outcome: ``kernel_step.OUT_*`` code (``OUT_TOUCHDOWN``: the step ended in a touchdown).
        t_end: Time at the end of the step [s].
        x_end: State at the end (4,) (pre-impact at a touchdown).
        impact: :func:`biped_pin.walking.kernel_impact.impact`'s outputs (10,), NaN unless touchdown.
        seg_t, seg_h, seg_y, seg_f: The integrator's accepted steps (start time, size, start
            state, dense-output coefficients); the first ``n_seg`` rows are used.
        n_seg: Number of accepted steps.
        n_first: How many of them belong to the phase before touchdown was armed.
    """

    outcome: int
    t_end: float
    x_end: FloatArray
    impact: FloatArray
    seg_t: FloatArray
    seg_h: FloatArray
    seg_y: FloatArray
    seg_f: FloatArray
    n_seg: int
    n_first: int


def _state(name: str, x: Array, rows: bool = False) -> Array:
    """``x`` as a contiguous state (4,) (``rows``: (n, 4)), real or complex; ValueError otherwise."""
    arr = np.ascontiguousarray(x)
    if not np.issubdtype(arr.dtype, np.complexfloating):
        arr = arr.astype(float, copy=False)
    want = 2 if rows else 1
    if arr.ndim != want or arr.shape[-1] != 4:
        raise ValueError(f"{name} must be {'(n, 4)' if rows else '(4,)'} states, got shape {arr.shape}")
    return arr


def walk_step(packed: Packed, stance: str, t0: float, x0: Array) -> StepResult:
    """One closed-loop step from the post-impact state ``x0`` (4,) at ``t0`` [s], ``stance`` on the ground."""
    x = _state("walk_step: x0", x0)
    code, t_end, x_end, imp, segs = _step.walk_step_plain(packed.tables, packed.stance_index(stance), float(t0), x)
    seg_t, seg_h, seg_y, seg_f, n_seg, n_first = segs
    return StepResult(int(code), float(t_end), x_end, imp, seg_t, seg_h, seg_y, seg_f, int(n_seg), int(n_first))


def sample(
    packed: Packed,
    stance: str,
    times: FloatArray,
    seg_t: FloatArray,
    seg_h: FloatArray,
    seg_y: Array,
    seg_f: Array,
    n_seg: int,
    n_first: int,
    x_end: Array,
) -> tuple[Array, Array, Array]:
    """States (n + 1, 4), torque (n + 1,) and GRF (n + 1, 2) of a step at ``times`` (n,) and then at ``x_end``.

    The segments are a :class:`StepResult`'s (or, for a complex step, :func:`step_derivative`'s
    ``seg_y``, ``seg_f`` with the real step's ``seg_t``, ``seg_h``).
    """
    times = np.ascontiguousarray(times, dtype=float)
    if times.ndim != 1:
        raise ValueError(f"sample: times must be (n,), got shape {times.shape}")
    segs = Segments(seg_t, seg_h, seg_y, seg_f, int(n_seg), int(n_first))
    result: tuple[Array, Array, Array] = _step.sample(
        packed.tables, packed.stance_index(stance), times, segs, _state("sample: x_end", x_end)
    )
    return result


def impact_of(packed: Packed, stance: str, state: Array) -> Array:
    """:func:`biped_pin.walking.kernel_impact.impact`'s outputs (10,) at the pre-impact ``state`` (4,), ``stance``
    the leg on the ground before the impact (complex when the pack or the state is)."""
    x = _state("impact_of: state", state)
    dtype = np.result_type(x.dtype, packed.re.dtype, packed.par.dtype)
    out = np.empty(10, dtype=dtype)
    _impact.impact(packed.re, packed.im, packed.par, packed.stance_index(stance), x.astype(dtype, copy=False), out)
    return out


def impact_velocity_map(packed: Packed, stance: str, q_minus: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The impact at the pre-impact angles ``q_minus`` (2,): its velocity map (2, 2) (post-impact
    (dq_i, dq_m) = map @ pre-impact) and the post-impact angles (2,)."""
    q = np.asarray(q_minus, dtype=float)
    if q.shape != (2,):
        raise ValueError(f"impact_velocity_map: q_minus must be (2,) angles, got shape {q.shape}")
    out = np.empty(10)
    cols = []
    for e in np.eye(2):
        _impact.impact(packed.re, packed.im, packed.par, packed.stance_index(stance), np.concatenate([q, e]), out)
        cols.append(out[2:4].copy())
    return np.column_stack(cols), out[:2].copy()


def touchdown_heights(packed: Packed, stance: str, states: Array) -> Array:
    """The swing foot's height [m] at each row of ``states`` (n, 4), real or complex-step, ``stance`` on the ground."""
    result: Array = _ks.touchdown_heights(
        packed.re, packed.im, packed.stance_index(stance), _state("touchdown_heights: states", states, rows=True)
    )
    return result


def complex_pack(
    packed: Packed,
    eps: float,
    d_re: FloatArray | None = None,
    d_im: FloatArray | None = None,
    d_par: FloatArray | None = None,
    d_alphas: FloatArray | None = None,
) -> Packed:
    """``packed`` moved along ``i eps d`` (tables ``d_re``, ``d_im``, parameters ``d_par``, Bezier
    coefficients ``d_alphas``; None: not moved), every array complex: the complex step's pack."""

    def moved(base: np.ndarray, d: np.ndarray | None) -> np.ndarray:
        if d is not None and np.shape(d) != base.shape:
            raise ValueError(f"complex_pack: a direction has shape {np.shape(d)}, the pack's array {base.shape}")
        result: np.ndarray = base + 1j * eps * (d if d is not None else 0.0)
        return result

    return Packed(
        moved(packed.re, d_re),
        moved(packed.im, d_im),
        moved(packed.par, d_par),
        moved(packed.alphas, d_alphas),
        packed.binom.astype(complex),
        packed.legs,
    )


def step_derivative(
    packed: Packed,
    stance: str,
    x0: Array,
    seg_t: FloatArray,
    seg_h: FloatArray,
    n_seg: int,
    n_first: int,
    t_end: float,
    eps: float,
    keep: bool = False,
) -> tuple[Array, Array, float, Array, Array]:
    """One complex-step direction of the one-step map through the real step's accepted steps
    (:func:`biped_pin.walking.kernel_sensitivity.step_derivative`): (impact output (10,), corrected
    pre-impact state (4,), d t_e, and with ``keep`` the complex dense output (seg_y, seg_f))."""
    x = np.asarray(_state("step_derivative: x0", x0), dtype=complex)
    tables: Tables = packed.tables
    if not np.iscomplexobj(tables.binom):
        tables = tables._replace(binom=tables.binom.astype(complex))
    out, xe, dt, seg_y, seg_f = _ks.step_derivative(
        tables,
        packed.stance_index(stance),
        x,
        _ks.recorded_steps(seg_t, seg_h, n_seg, n_first),
        float(t_end),
        float(eps),
        keep,
    )
    return out, xe, float(dt), seg_y, seg_f


def push_jump_of(packed: Packed, stance: str, state: Array, impulse: tuple[float, float]) -> Array:
    """``state`` (4,) after the velocity jump of ``impulse`` (x, z) [N s] at the base origin, ``stance`` pinned
    (:func:`biped_pin.walking.kernel_impact.push_jump`; complex for a complex pack or state: the
    complex step's extension of the jump)."""
    x = _state("push_jump_of: state", state)
    dtype = np.result_type(x.dtype, packed.re.dtype, packed.par.dtype)
    par = packed.par.astype(dtype, copy=True)
    par[P_PUSH_X], par[P_PUSH_Z] = float(impulse[0]), float(impulse[1])
    out = x.astype(dtype, copy=True)
    _impact.push_jump(packed.re.astype(dtype, copy=False), packed.im.astype(dtype, copy=False), par,
                      packed.stance_index(stance), out)  # fmt: skip
    return out


__all__ = [
    "StepResult",
    "complex_pack",
    "impact_of",
    "impact_velocity_map",
    "push_jump_of",
    "sample",
    "step_derivative",
    "touchdown_heights",
    "walk_step",
]
