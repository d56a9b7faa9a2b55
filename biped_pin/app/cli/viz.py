"""``biped-pin view`` and ``biped-pin animate``: watch a gait walk (meshcat).

:func:`register` adds the two subcommands to the ``biped-pin`` parser (``biped_pin.app.cli.main`` calls it
with its subparsers and its ``add(name, func, help, example)`` helper). Both simulate the gait
with :func:`biped_pin.walking.simulation.simulate` from its start state on the zero-dynamics surface and
show what was simulated; when the walker stops early they say so on stderr and exit with 1
(as ``biped-pin simulate`` does), after showing or writing the partial walk.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from biped_pin import ranges
from biped_pin.app.cli._args import AddFn, in_range, load_design_or_paper, load_gait_for, log

#: Steps walked when ``--steps`` is not given.
DEFAULT_VIEW_STEPS: int = 4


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
    p.add_argument(
        "--port",
        type=in_range(ranges.PORT),
        help="web port of the viewer (default: meshcat picks a free one from 7000)",
    )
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
        "--steps",
        type=in_range(ranges.STEPS),
        default=DEFAULT_VIEW_STEPS,
        help=f"steps to walk (default {DEFAULT_VIEW_STEPS})",
    )


def _inputs(args: argparse.Namespace) -> tuple[Any, Any]:
    design = load_design_or_paper(args.design)
    return design, load_gait_for(args.gait, design, args.design)


def simulate_gait(design: Any, gait: Any, steps: int) -> Any:
    """The hybrid simulation of ``steps`` steps of ``gait`` on ``design`` (a Trajectory).

    The same walk as ``biped-pin simulate``: :func:`~biped_pin.stability.certificate.analyse_gait`
    from the gait's start state (its theta_dot, else the zero dynamics' fixed point).
    """
    from biped_pin.stability.certificate import analyse_gait

    return analyse_gait(design, gait, steps, fixed_point=False).trajectory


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
    check_writable(out, args.force, kind="animation")  # before the simulation: fail fast on a user's file
    design, trajectory = _walk(args)
    print(write_static_html(design, trajectory, out, force=args.force))
    return 0 if trajectory.completed else 1
