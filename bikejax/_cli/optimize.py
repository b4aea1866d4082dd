"""`bikejax optimize`: gradient-based design of chosen parameters for a named objective."""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np

from .._core.results import RESULTS
from .._linear.stability import critical_speeds
from .._parameters.composed import Bicycle
from .._parameters.multibody import as_benchmark
from .._studies.objectives import OBJECTIVES
from .._studies.optimize import CONSTRAINTS
from .arguments import CommandError, add_bike_argument, bike_from_argument, finite, integer_in
from .output import write_output

__all__ = ["add_parser", "run"]


def add_parser(commands: Any) -> None:
    parser = commands.add_parser(
        "optimize",
        help="gradient-based design: optimize chosen parameters for an objective",
        description="Optimize the free parameters of a bicycle for an objective with optax (Adam on a bounded "
        "reparameterization; every iterate a valid bicycle), print the path and write the optimized bicycle "
        "as a BicycleParameters file. Objectives: " + "; ".join(f"{name}: {text}" for name, text in OBJECTIVES.items()),
    )
    add_bike_argument(parser)
    parser.add_argument("--objective", required=True, choices=list(OBJECTIVES), help="what to optimize")
    parser.add_argument("--free", required=True, help="comma-separated parameter names, e.g. c,IFyy")
    parser.add_argument(
        "--bounds", action="append", default=[], metavar="NAME=LO:HI[,...]", help="bounds, e.g. c=0.02:0.15"
    )
    parser.add_argument(
        "--constraint", action="append", default=[], choices=list(CONSTRAINTS), help="hold a quantity fixed"
    )
    parser.add_argument("--steps", type=int, default=200, help="optimizer steps (default: 200)")
    parser.add_argument("--learning-rate", type=float, default=0.05, help="Adam learning rate (default: 0.05)")
    parser.add_argument(
        "--speed", type=float, default=5.0, help="m/s, for weave-damping, roll-gain, handling (default: 5)"
    )
    parser.add_argument("--frequency", type=float, default=0.0, help="rad/s, for roll-gain (default: 0, static)")
    parser.add_argument("--target", type=float, default=3.0, help="m/s, for weave-speed (default: 3)")
    parser.add_argument("--sense", choices=("min", "max"), help="override the objective's default sense")
    parser.add_argument("--every", type=int, default=0, help="print every N-th step (default: about 10 rows)")
    parser.add_argument(
        "--output", default="OptimizedBenchmark.txt", metavar="FILE", help="where to write the optimized bicycle"
    )
    parser.set_defaults(run=run)


def _bounds(texts: list[str]) -> dict[str, tuple[float, float]]:
    """--bounds 'name=lo:hi[,...]' (repeatable) -> {name: (lo, hi)}."""
    bounds: dict[str, tuple[float, float]] = {}
    for item in filter(None, (text.strip() for text in ",".join(texts).split(","))):
        name, sep, interval = item.partition("=")
        lo, colon, hi = interval.partition(":")
        try:
            if not (sep and colon) or np.isnan(float(lo)) or np.isnan(float(hi)):
                raise ValueError
            bounds[name.strip()] = (float(lo), float(hi))
        except ValueError:
            raise CommandError(f"--bounds must be name=lo:hi such as c=0.02:0.15, got {item!r}") from None
    return bounds


def run(args: argparse.Namespace) -> None:
    import optax

    from .._handling.quality import handling_bounds
    from .._parameters.io import save
    from .._studies.objectives import named_objective
    from .._studies.optimize import optimize

    bike = bike_from_argument(args.bike)
    finite("--learning-rate", args.learning_rate, positive=True)
    for option in ("--speed", "--frequency", "--target"):
        finite(option, getattr(args, option[2:]))
    integer_in("--steps", args.steps, 0)
    integer_in("--every", args.every, 0)
    free = [name.strip() for name in args.free.split(",") if name.strip()]
    bounds = _bounds(args.bounds)
    objective, maximize = named_objective(
        args.objective, speed=args.speed, frequency=args.frequency, target=args.target
    )
    if args.sense:
        maximize = args.sense == "max"
    if args.objective.startswith("handling"):  # the published bounds where none are given
        bounds = handling_bounds(bike, tuple(free)) | bounds
    if args.objective.startswith("largest-stable-roll"):  # the region and its implicit tangent: one long compile
        print("bikejax: compiling the step (the turn region and its derivative): minutes on a CPU, once, then "
              "kept between runs", file=sys.stderr)  # fmt: skip
    result = optimize(
        bike, objective, free, bounds=bounds, constraints=args.constraint, steps=args.steps,
        optimizer=optax.adam(args.learning_rate), maximize=maximize,
    )  # fmt: skip
    history = result.history
    print(f"bicycle    {args.bike}")
    print(f"objective  {args.objective} ({'maximize' if maximize else 'minimize'})")
    print(f"{'step':>6}  {'objective':>14}  " + "  ".join(f"{name:>12}" for name in free))
    every = args.every or max(1, result.steps // 10)
    shown = sorted({*range(0, result.steps + 1, every), result.steps})
    for k in shown:
        row = "  ".join(f"{history.parameters[name][k]:12.6g}" for name in free)
        print(f"{k:6d}  {history.objective[k]:14.8g}  {row}")
    print(f"status     {result.status.name} after {result.steps} steps, gradient norm {result.grad_norm:.3g}")
    if result.status is RESULTS.non_finite:
        raise CommandError(
            f"--objective {args.objective} must stay finite, got {result.value} at step {result.steps}; "
            f"{args.output} not written"
        )
    for label, b in (("before", bike), ("after", result.bike)):
        weave, capsize = (float(x) for x in critical_speeds(b))
        print(f"{label:<6}     weave {weave:.6g} m/s, capsize {capsize:.6g} m/s")
    description = f"bikejax optimize --objective {args.objective} --free {args.free}"
    optimized = result.bike
    assert not isinstance(optimized, Bicycle)  # the command optimizes a bare bicycle
    write_output(args, "output", lambda path: save(as_benchmark(optimized), path, description=description))
