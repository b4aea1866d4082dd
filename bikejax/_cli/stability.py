"""`bikejax stability`: eigenvalues against speed, the weave and capsize speeds, the stability map."""

from __future__ import annotations

import argparse
import csv
import json
from collections.abc import Iterator
from typing import Any

import numpy as np

from .._linear.stability import critical_speeds, eigenvalues
from .._parameters.benchmark import Benchmark
from .._parameters.composed import Bicycle, get_parameter, parameter_names
from .arguments import (
    CommandError,
    Grid,
    add_arms_argument,
    add_bike_argument,
    add_tyre_argument,
    bike_from_argument,
    json_number,
    speed_grid,
    with_arms,
    with_tyre,
)
from .experiment import add_all_bikes_argument, all_bikes_command
from .output import add_outputs, save_plot, write_output

__all__ = ["add_parser", "grid_eigenvalues", "run"]

MAX_HELD_SPEEDS = 100_000  # with --json or --plot, where every eigenvalue is held in memory
SPEED_CHUNK = 65_536  # speeds per compiled eigenvalue call (one shape, bounded memory)
MODE_COLUMNS = ["weave_1", "weave_2", "capsize", "castor"]  # the columns of `MODES`, weave numbered


def add_parser(commands: Any) -> None:
    parser = commands.add_parser(
        "stability",
        help="eigenvalues against speed, weave and capsize speeds, stability map",
        description="Print the weave and capsize speeds of a bicycle (exact roots of the characteristic "
        "polynomial) and write its eigenvalues against speed, columns by mode (weave, weave, capsize, castor).",
    )
    add_bike_argument(parser)
    add_arms_argument(parser)
    add_tyre_argument(parser)
    parser.add_argument(
        "--speeds",
        default="0:10:201",
        help="speed grid start:stop:count in m/s (default: 0:10:201); negative speeds ride backwards: "
        "--speeds=-10:0:101",
    )
    add_outputs(
        parser,
        plot="the stability map",
        json="the critical speeds and eigenvalues",
        csv="the eigenvalues, one row per speed",
        exclusive=True,
    )
    add_all_bikes_argument(parser)
    parser.set_defaults(run=run)


def grid_eigenvalues(bike: Benchmark | Bicycle, grid: Grid) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """(speeds, eigenvalues) chunk by chunk: one compiled shape, memory bounded by SPEED_CHUNK."""
    size = min(grid.count, SPEED_CHUNK)
    for speeds in grid.chunks(size):
        padded = np.pad(speeds, (0, size - speeds.size), mode="edge")
        eigs = np.asarray(eigenvalues(bike, padded))[: speeds.size]
        if not np.all(np.isfinite(eigs)):
            bad = speeds[~np.all(np.isfinite(eigs), axis=1)]
            raise CommandError(f"--speeds must give finite eigenvalues, got none at v = {bad[0]:g} m/s")
        yield speeds, eigs


def run(args: argparse.Namespace) -> None:
    if args.all_bikes:
        all_bikes_command(args)
        return
    bike = with_tyre(with_arms(bike_from_argument(args.bike), args.arms), args.tyre)
    grid = speed_grid(args.speeds)
    if (args.json or args.plot) and grid.count > MAX_HELD_SPEEDS:
        raise CommandError(
            f"--speeds must have a count of at most {MAX_HELD_SPEEDS} for --json or --plot (held in memory; "
            f"--csv streams), got {grid.count}"
        )
    args.size = f"eigenvalues at {grid.count} speeds (--speeds)"
    weave, capsize = (float(x) for x in critical_speeds(bike))
    print(f"bicycle        {args.bike}")
    if args.arms is not None:
        print(f"arms           {args.arms} (stiffness N m/rad, damping N m s/rad, inertia kg m^2)")
    if args.tyre is not None:
        print(f"tyres          {args.tyre} (lateral slip, docs/tyres.md)")
    print(
        f"weave speed    {weave:.12g} m/s"
        if np.isfinite(weave)
        else "weave speed    none (the weave never turns stable)"
    )
    if np.isfinite(capsize):
        print(f"capsize speed  {capsize:.12g} m/s")
    else:
        print("capsize speed  none (capsize never turns unstable above the weave speed)")
    if np.isfinite(weave) and np.isfinite(capsize):
        print(f"self-stable    {weave:.4f} < v < {capsize:.4f} m/s")
    columns = MODE_COLUMNS
    if args.json:
        parts = list(grid_eigenvalues(bike, grid))
        speeds, eigs = np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
        payload = {
            "bike": args.bike,
            "parameters": {k: float(get_parameter(bike, k)) for k in parameter_names(bike)},
            "critical_speeds": {"weave": json_number(weave), "capsize": json_number(capsize)},
            "modes": columns,
            "speeds": speeds.tolist(),
            "eigenvalues": {
                c: {"real": eigs[:, i].real.tolist(), "imag": eigs[:, i].imag.tolist()} for i, c in enumerate(columns)
            },
        }
        write_output(args, "json", lambda path: path.write_text(json.dumps(payload, indent=1)))
    if args.csv:

        def write_csv(path):
            with open(path, "w", newline="") as handle:
                writer = csv.writer(handle)
                writer.writerow(["speed"] + [f"{c}_{part}" for c in columns for part in ("real", "imag")])
                for speeds, eigs in grid_eigenvalues(bike, grid):
                    table = np.empty((speeds.size, 9))
                    table[:, 0], table[:, 1::2], table[:, 2::2] = speeds, eigs.real, eigs.imag
                    writer.writerows([repr(x) for x in row] for row in table.tolist())

        write_output(args, "csv", write_csv)
    if args.plot:
        from ..plot import stability_map

        save_plot(args, lambda: stability_map(bike, grid.values(), title=f"Stability map: {args.bike}")[0])
