"""`bikejax recovery`: the largest roll-rate kick from which the nonlinear bicycle recovers, per speed."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from .arguments import CommandError, add_bike_argument, bike_from_argument, finite, integer_in, speed_grid
from .output import add_outputs, save_plot, write_tables

__all__ = ["add_parser", "run"]

MAX_RECOVERY_SPEEDS = 10_000  # --speeds count: speeds x --members runs per bisection round
MAX_MEMBERS = 64  # --members: the bracket narrows (members + 1)-fold a round
MAX_ROUNDS = 60  # --rounds: 3^60 narrows any bracket past float64 resolution
LEAST_STEPS = 4  # --t-final / --dt: the last quarter of a run must hold a sample


def add_parser(commands: Any) -> None:
    parser = commands.add_parser(
        "recovery",
        help="the largest roll-rate kick from which the nonlinear bicycle recovers, per speed",
        description="Find, at every speed, the largest initial roll rate from which the nonlinear multibody "
        "bicycle returns to upright straight running (batched bisection; see docs/recovery.md).",
    )
    add_bike_argument(parser)
    parser.add_argument("--speeds", default="1:10:19", help="speed grid start:stop:count in m/s (default: 1:10:19)")
    parser.add_argument("--mode", choices=("driven", "coast"), default="driven", help="(default: driven)")
    parser.add_argument("--kick-min", type=float, default=0.01, help="smallest kick in rad/s (default: 0.01)")
    parser.add_argument("--kick-max", type=float, default=5.0, help="largest kick in rad/s (default: 5)")
    parser.add_argument("--rounds", type=int, default=6, help=f"bisection rounds, 1 to {MAX_ROUNDS} (default: 6)")
    parser.add_argument(
        "--members", type=int, default=3, help=f"trial kicks per speed and round, 2 to {MAX_MEMBERS} (default: 3)"
    )
    parser.add_argument("--t-final", type=float, default=10.0, help="duration of each run in s (default: 10)")
    parser.add_argument("--dt", type=float, default=0.01, help="time step in s (default: 0.01)")
    add_outputs(
        parser,
        plot="the boundary beside the stable band",
        json="the boundary and brackets",
        csv="the boundary and brackets, one row per speed",
        exclusive=True,
    )
    parser.set_defaults(run=run)


def _check_duration(t_final: float, dt: float) -> None:
    """--t-final a whole number of at least LEAST_STEPS steps of --dt."""
    finite("--dt", dt, positive=True)
    finite("--t-final", t_final, positive=True)
    steps = t_final / dt
    if round(steps) < LEAST_STEPS:
        raise CommandError(
            f"--t-final must be at least {LEAST_STEPS} steps of --dt ({LEAST_STEPS * dt:g} s), got {t_final:g} s"
        )
    if abs(steps - round(steps)) > 1e-9 * steps:
        raise CommandError(f"--t-final must be a whole number of steps of --dt ({dt:g} s), got {t_final:g} s")


def run(args: argparse.Namespace) -> None:
    """`bikejax recovery`: the largest roll-rate kick that recovers, per speed."""
    from tqdm import tqdm

    from .._studies.recovery import recovery_boundary

    bike = bike_from_argument(args.bike)
    speeds = speed_grid(args.speeds, max_count=MAX_RECOVERY_SPEEDS)
    integer_in("--members", args.members, 2, MAX_MEMBERS)
    integer_in("--rounds", args.rounds, 1, MAX_ROUNDS)
    _check_duration(args.t_final, args.dt)
    args.size = f"{speeds.count * args.members} runs a round (--speeds count x --members)"
    with tqdm(total=args.rounds, desc="bisection rounds", unit="round", file=sys.stderr) as bar:
        result = recovery_boundary(
            bike, speeds.values(), kick_range=(args.kick_min, args.kick_max), rounds=args.rounds,
            members=args.members, mode=args.mode, t_final=args.t_final, dt=args.dt,
            progress=lambda done, _: bar.update(done - bar.n),
        )  # fmt: skip
    print(f"bicycle  {args.bike}   mode {args.mode}   roll-rate kicks {args.kick_min:g} ... {args.kick_max:g} rad/s")
    print(f"{'speed':>7} {'boundary':>10} {'lower':>10} {'upper':>10}  note")
    for row in result.rows():
        note = "largest kick recovered" if row["all_recover"] else ""
        note = "smallest kick did not recover" if row["none_recover"] else note
        print(f"{row['speed']:7.3f} {row['boundary']:10.4g} {row['lower']:10.4g} {row['upper']:10.4g}  {note}")
    write_tables(args, result)
    if args.plot:
        from ..plot.recovery import recovery_map

        title = f"Basin of recovery: {args.bike}, {args.mode}"
        save_plot(args, lambda: recovery_map(bike, result, title=title)[0])
