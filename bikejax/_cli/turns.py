"""`bikejax turns`: the region of stable steady turns at constant steer torque."""

from __future__ import annotations

import argparse
import csv
import json
import math
from typing import Any

from .._linear.stability import critical_speeds
from .arguments import CommandError, add_bike_argument, angle, bike_from_argument, json_number
from .output import add_outputs, save_plot, write_output

__all__ = ["add_parser", "run"]

CURVE_COLUMNS = ("component", "branch", "curve", "speed", "roll", "steer", "steer_torque")  # rows of `region_summary`


def add_parser(commands: Any) -> None:
    parser = commands.add_parser(
        "turns",
        help="the region of stable steady turns: every stable component, the tongue's Hopf and fold curves",
        description="Map the steady turns of the nonlinear bicycle on both steer branches and trace every stable "
        "component of the region of stable turns at constant steer torque (the tongue from the upright band by "
        "continuation to its Bogdanov-Takens point), print its key numbers and write the boundaries.",
    )
    add_bike_argument(parser)
    parser.add_argument("--mode", choices=("coast", "driven"), default="coast", help="rear wheel free or driven")
    parser.add_argument(
        "--roll",
        metavar="ANGLE",
        help="also print the stable speed intervals of every component at this roll, in rad, or in degrees "
        "with a deg suffix (5deg); a negative roll (a left turn, --roll=-0.1) mirrors the right turn",
    )
    add_outputs(
        parser,
        plot="the region over the map",
        json="the key numbers and every component's boundary",
        csv="every component's boundary, one row per point",
        exclusive=True,
    )
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> None:
    from .._turns.region import region_summary, turn_region

    bike = bike_from_argument(args.bike)
    roll = None if args.roll is None else angle("--roll", args.roll)
    weave = float(critical_speeds(bike).weave)
    if not math.isfinite(weave):  # the curves start from the upright self-stable band
        raise CommandError(
            f"--bike must have a self-stable speed band (the region of stable turns grows from it), got {args.bike!r}, "
            "whose weave never turns stable"
        )
    summary, rows = region_summary(turn_region(bike, args.mode), None if roll is None else abs(roll))
    print(f"bicycle  {args.bike} ({args.mode})")
    if roll is not None and roll < 0:
        print(f"roll {roll:.6g} rad: a left turn, the mirror of the right turn at {-roll:.6g} rad (the same speeds)")
    for key, value in summary.items():
        print(f"{key:<34} {value:.6g}")
    if args.json:
        payload = {"bike": args.bike, "mode": args.mode, **{k: json_number(v) for k, v in summary.items()}}
        if roll is not None:
            payload["roll [rad]"] = roll
        text = json.dumps(payload | {"curves": rows}, indent=1)
        write_output(args, "json", lambda path: path.write_text(text))
    if args.csv:

        def write_csv(path):
            with open(path, "w", newline="") as handle:
                writer = csv.DictWriter(handle, fieldnames=CURVE_COLUMNS)
                writer.writeheader()
                writer.writerows(rows)

        write_output(args, "csv", write_csv)
    if args.plot:
        from ..plot.turns import turn_region_map

        save_plot(args, lambda: turn_region_map(bike, [args.bike], mode=args.mode)[0])
