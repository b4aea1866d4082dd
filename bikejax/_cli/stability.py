"""`bikejax stability`: eigenvalues against speed, the weave and capsize speeds, the stability map."""

from __future__ import annotations

import argparse
import csv
import json
from collections.abc import Iterator
from typing import Any

import jax
import numpy as np

from .._linear.general import stable_range
from .._linear.stability import critical_speeds, eigenvalues, mode_labels
from .._parameters.benchmark import Benchmark
from .._parameters.composed import Bicycle, get_parameter, parameter_names
from .arguments import (
    CommandError,
    Grid,
    add_arms_argument,
    add_bike_argument,
    add_rider_argument,
    add_tyre_argument,
    add_wheels_argument,
    json_number,
    model_from_arguments,
    model_name,
    speed_grid,
)
from .experiment import add_all_bikes_argument, all_bikes_command
from .output import add_outputs, save_plot, write_output

__all__ = ["add_parser", "grid_eigenvalues", "run"]

MAX_HELD_SPEEDS = 100_000  # with --json or --plot, where every eigenvalue is held in memory
SPEED_CHUNK = 65_536  # speeds per compiled eigenvalue call (one shape, bounded memory)
CROSSING = ("a real root", "a complex pair")  # what crosses the imaginary axis: a_0 or H_{N-1} vanishes


def mode_columns(labels: tuple[str, ...]) -> list[str]:
    """Column names of the modes: a label held by several columns numbered (weave_1, weave_2)."""
    seen: dict[str, int] = {}
    names = []
    for label in labels:
        seen[label] = seen.get(label, 0) + 1
        many = labels.count(label) > 1
        names.append(f"{label.replace(' ', '_')}_{seen[label]}" if many else label.replace(" ", "_"))
    return names


def add_parser(commands: Any) -> None:
    parser = commands.add_parser(
        "stability",
        help="eigenvalues against speed, weave and capsize speeds, stability map",
        description="Print the weave and capsize speeds of a bicycle (exact roots of the characteristic "
        "polynomial) and write its eigenvalues against speed, columns by mode (weave, weave, capsize, castor).",
    )
    add_bike_argument(parser)
    add_rider_argument(parser)
    add_arms_argument(parser)
    add_wheels_argument(parser)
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
    bike = model_from_arguments(args)
    grid = speed_grid(args.speeds)
    if (args.json or args.plot) and grid.count > MAX_HELD_SPEEDS:
        raise CommandError(
            f"--speeds must have a count of at most {MAX_HELD_SPEEDS} for --json or --plot (held in memory; "
            f"--csv streams), got {grid.count}"
        )
    args.size = f"eigenvalues at {grid.count} speeds (--speeds)"
    ends = jax.jit(stable_range)(bike) if isinstance(bike, Bicycle) and bike.parts() else None
    weave, capsize = (float(x) for x in (critical_speeds(bike) if ends is None else ends[:2]))
    print(f"bicycle        {model_name(args)}" + (", leaning rider" if args.rider else ""))
    if args.arms is not None:
        print(f"arms           {args.arms} (stiffness N m/rad, damping N m s/rad, inertia kg m^2)")
    if args.wheels is not None:
        print(f"wheels         {args.wheels} (toroidal crown radii t_R, t_F in m)")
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
    columns = mode_columns(mode_labels(bike))
    if ends is not None and (np.isfinite(weave) or np.isfinite(capsize)):
        named = (("weave", ends.weave_kind, weave), ("capsize", ends.capsize_kind, capsize))
        crossings = [f"{CROSSING[int(k)]} at the {n} speed" for n, k, v in named if np.isfinite(v)]
        print("crossing       " + ", ".join(crossings))
    if args.json:
        parts = list(grid_eigenvalues(bike, grid))
        speeds, eigs = np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
        payload = {
            "bike": model_name(args),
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
                    table = np.empty((speeds.size, 1 + 2 * len(columns)))
                    table[:, 0], table[:, 1::2], table[:, 2::2] = speeds, eigs.real, eigs.imag
                    writer.writerows([repr(x) for x in row] for row in table.tolist())

        write_output(args, "csv", write_csv)
    if args.plot:
        from ..plot import stability_map

        save_plot(args, lambda: stability_map(bike, grid.values(), title=f"Stability map: {args.bike}")[0])
