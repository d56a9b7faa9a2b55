"""``biped-pin view`` and ``biped-pin animate``: watch a gait walk (meshcat).

:func:`register` adds the two subcommands to the ``biped-pin`` parser (``biped_pin.app.cli.main`` calls it
with its subparsers and its ``add(name, func, help, example)`` helper). Both simulate the gait
with :func:`biped_pin.walking.simulation.simulate` from its start state on the zero-dynamics surface and
show what was simulated; when the walker stops early they say so on stderr and exit with 1
(as ``biped-pin simulate`` does), after showing or writing the partial walk.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from biped_pin.errors import BipedPinError

log = logging.getLogger("biped_pin")

#: Steps walked when ``--steps`` is not given.
DEFAULT_VIEW_STEPS: int = 4

AddFn = Callable[[str, Callable[[argparse.Namespace], int], str, str], argparse.ArgumentParser]


def _steps(text: str) -> int:
    from biped_pin.app.cli.main import _positive_int  # the CLI's own argument type (cli imports this module lazily)

    return _positive_int(text)


def _port(text: str) -> int:
    value = _steps(text)
    if value > 65535:
        raise argparse.ArgumentTypeError(f"a port is at most 65535, got {text!r}")
    return value


def register(sub: Any, add: AddFn) -> None:
    """Adds ``view`` and ``animate`` to the ``biped-pin`` parser.

    Args:
        sub: The subparsers action of ``biped-pin`` (unused: ``add`` creates the parsers).
        add: ``add(name, func, help, example)`` returning the new subcommand's parser.
    """
    del sub
    p = add(
        "view",
        _cmd_view,
        "walk a gait in a live meshcat viewer on 127.0.0.1 (loops until Ctrl-C)",
        "biped-pin view --steps 4 --port 7000",
    )
    _common_arguments(p)
    p.add_argument("--port", type=_port, help="web port of the viewer (default: meshcat picks a free one from 7000)")
    p.add_argument("--open", action="store_true", help="also open the viewer in the default browser")

    p = add(
        "animate",
        _cmd_animate,
        "write the walk of a gait as a self-contained HTML animation (meshcat; opens offline)",
        "biped-pin animate --out gait.html --steps 4",
    )
    p.add_argument("--out", required=True, help="HTML file to write")
    _common_arguments(p)
    p.add_argument("--force", action="store_true", help="replace a file biped_pin did not write")


def _common_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--design", help="design TOML (default: the paper's example)")
    p.add_argument("--gait", help="gait TOML (default: the package's paper_gait.toml)")
    p.add_argument(
        "--steps", type=_steps, default=DEFAULT_VIEW_STEPS, help=f"steps to walk (default {DEFAULT_VIEW_STEPS})"
    )


def _inputs(args: argparse.Namespace) -> tuple[Any, Any]:
    from biped_pin.io.design_toml import load_design
    from biped_pin.mechanism.design import paper_design
    from biped_pin.walking.gait import default_gait, load_gait

    design = paper_design() if args.design is None else load_design(args.design)
    gait = default_gait() if args.gait is None else load_gait(args.gait)
    return design, gait


def gait_start_state(design: Any, gait: Any, walker: Any, model: Any, stance: str = "right") -> np.ndarray:
    r"""Post-impact start state (q_i, q_m, dq_i, dq_m) on the surface y = 0 at theta^+.

    :math:`q = (h_d(\theta^+), \theta^+)`, :math:`\dot q = (h_d'(\theta^+), 1)\,\dot\theta` with
    :math:`\dot\theta` from the gait file, or else from the zero dynamics' fixed point:
    :math:`\dot\theta = \sigma_2 / (D_{21} h_d' + D_{22})` (paper eq. (5)).

    Raises:
        BipedPinError: the gait gives no theta_dot and the zero dynamics have no fixed point.
    """
    constraint = gait.virtual_constraint(design.geometry)
    h, dh, _ = constraint.evaluate(constraint.theta_plus)
    theta_dot = gait.initial_theta_dot
    if theta_dot is None:
        from biped_pin.stability.zero_dynamics import zero_dynamics

        zd = zero_dynamics(model, walker, constraint, stance)
        if not zd.condition_11:
            raise BipedPinError(
                f"gait {gait.name!r}: the zero dynamics have no fixed point (condition (11) fails), so there is no "
                "start speed to take; set [initial] theta_dot in the gait file"
            )
        q = np.array([h, constraint.theta_plus])
        d = model.terms(q, np.zeros(2), stance)[0].mass_matrix
        theta_dot = float(zd.sigma2()[0] / (d[1, 0] * dh + d[1, 1]))
    if not math.isfinite(theta_dot):
        raise BipedPinError(f"gait {gait.name!r}: start speed theta_dot = {theta_dot!r} is not finite")
    return np.array([h, constraint.theta_plus, dh * theta_dot, theta_dot])


def simulate_gait(design: Any, gait: Any, steps: int) -> Any:
    """The hybrid simulation of ``steps`` steps of ``gait`` on ``design`` (a Trajectory)."""
    from biped_pin.dynamics.tabulated import tabulate
    from biped_pin.model.walker import paper_walker
    from biped_pin.walking.simulation import SimulationOptions, simulate

    walker = paper_walker(design)
    model = tabulate(walker)
    x0 = gait_start_state(design, gait, walker, model)
    constraint = gait.virtual_constraint(design.geometry)
    return simulate(walker, model, constraint, gait.controller, x0, "right", SimulationOptions(steps=steps))


def _walk(args: argparse.Namespace) -> tuple[Any, Any]:
    design, gait = _inputs(args)
    log.info("simulating %d step(s) of gait %s on design %s", args.steps, gait.name, design.name)
    trajectory = simulate_gait(design, gait, args.steps)
    if not trajectory.completed:
        walked = len(trajectory.post_impact_states)
        print(
            f"biped-pin {args.command}: the walker stopped after {walked} of {args.steps} step(s): "
            f"{trajectory.reason.value} ({trajectory.detail}); showing the {float(trajectory.t[-1]):.3g} s "
            "that were simulated",
            file=sys.stderr,
        )
    return design, trajectory


def _cmd_view(args: argparse.Namespace) -> int:
    from biped_pin.app.viewer import serve

    design, trajectory = _walk(args)
    serve(design, trajectory, port=args.port, open_browser=args.open)
    return 0 if trajectory.completed else 1


def _cmd_animate(args: argparse.Namespace) -> int:
    from biped_pin.app.viewer import write_static_html
    from biped_pin.output import check_writable

    out = Path(args.out)
    check_writable(out, args.force)  # before the simulation: fail fast on a user's file
    design, trajectory = _walk(args)
    print(write_static_html(design, trajectory, out, force=args.force))
    return 0 if trajectory.completed else 1
