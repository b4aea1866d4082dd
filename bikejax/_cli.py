"""The `bikejax` command line.

    bikejax stability --bike benchmark --plot map.png --json eigenvalues.json

Every subcommand prints its main figures and writes files on request. Errors are one
line on standard error, `bikejax: error: ...`, with exit status 2.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ._benchmark import Benchmark, benchmark, riderless
from ._io import load
from ._stability import MODES, critical_speeds, eigenvalues

BUILTIN_BIKES: dict[str, Callable[[], Benchmark]] = {"benchmark": benchmark, "riderless": riderless}


class CommandError(Exception):
    """A user error reported as one line with exit status 2."""


def bike_from_argument(text: str) -> Benchmark:
    """A built-in bicycle by name, or a BicycleParameters file by path."""
    if text in BUILTIN_BIKES:
        return BUILTIN_BIKES[text]()
    path = Path(text)
    if not path.exists():
        raise CommandError(f"--bike: {text!r} is neither {' nor '.join(BUILTIN_BIKES)} nor an existing file")
    return load(path, strict=False)


def speed_grid(text: str) -> np.ndarray:
    """'start:stop:count' -> an evenly spaced grid of speeds [m/s]."""
    try:
        start, stop, count = text.split(":")
        grid = np.linspace(float(start), float(stop), int(count))
    except ValueError:
        raise CommandError(f"--speeds: expected start:stop:count such as 0:10:201, got {text!r}") from None
    if grid.size < 2 or not np.all(np.isfinite(grid)):
        raise CommandError(f"--speeds: need at least 2 finite speeds, got {text!r}")
    return grid


def _mode_columns() -> list[str]:
    names = ["weave_1", "weave_2", "capsize", "castor"]
    assert [n.split("_")[0] for n in names] == list(MODES)
    return names


def _stability(args: argparse.Namespace) -> None:
    bike = bike_from_argument(args.bike)
    speeds = speed_grid(args.speeds)
    weave, capsize = (float(x) for x in critical_speeds(bike))
    eigs = np.asarray(eigenvalues(bike, speeds))
    print(f"bicycle        {args.bike}")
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
    columns = _mode_columns()
    if args.json:
        payload = {
            "bike": args.bike,
            "parameters": {k: float(v) for k, v in bike.to_dict().items()},
            "critical_speeds": {"weave": _json_number(weave), "capsize": _json_number(capsize)},
            "modes": columns,
            "speeds": speeds.tolist(),
            "eigenvalues": {
                c: {"real": eigs[:, i].real.tolist(), "imag": eigs[:, i].imag.tolist()} for i, c in enumerate(columns)
            },
        }
        Path(args.json).write_text(json.dumps(payload, indent=1))
        print(f"wrote {args.json}")
    if args.csv:
        with open(args.csv, "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(["speed"] + [f"{c}_{part}" for c in columns for part in ("real", "imag")])
            for v, row in zip(speeds, eigs):
                writer.writerow([repr(float(v))] + [repr(float(x)) for z in row for x in (z.real, z.imag)])
        print(f"wrote {args.csv}")
    if args.plot:
        _save_plot(lambda: _stability_plot(bike, speeds, args.bike), args.plot)


def _json_number(x: float) -> float | None:
    return x if np.isfinite(x) else None


def _stability_plot(bike: Benchmark, speeds: np.ndarray, name: str) -> Any:
    from .plot import stability_map

    fig, _ = stability_map(bike, speeds, title=f"Stability map: {name}")
    return fig


def _save_plot(make_figure: Callable[[], Any], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = make_figure()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    print(f"wrote {path}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bikejax",
        description="Dynamics of the Whipple-Carvallo bicycle: linear stability, critical speeds, plots.",
        epilog="Bicycles: 'benchmark' (Meijaard et al. 2007), 'riderless' (Kooijman et al. 2008), or the path "
        "of a BicycleParameters <Name>Benchmark.txt or YAML parameter set. Units SI, angles in rad.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    stability = commands.add_parser(
        "stability",
        help="eigenvalues against speed, weave and capsize speeds, stability map",
        description="Print the weave and capsize speeds of a bicycle (exact roots of the characteristic "
        "polynomial) and write its eigenvalues against speed, columns by mode (weave, weave, capsize, castor).",
    )
    stability.add_argument("--bike", default="benchmark", help="benchmark, riderless or PATH (default: benchmark)")
    stability.add_argument(
        "--speeds", default="0:10:201", help="speed grid start:stop:count in m/s (default: 0:10:201)"
    )
    stability.add_argument("--plot", metavar="FILE", help="write the stability map (PNG, PDF, SVG by extension)")
    output = stability.add_mutually_exclusive_group()
    output.add_argument("--json", metavar="FILE", help="write critical speeds and eigenvalues as JSON")
    output.add_argument("--csv", metavar="FILE", help="write eigenvalues as CSV, one row per speed")
    stability.set_defaults(run=_stability)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            args.run(args)
        for warning in caught:
            print(f"bikejax: warning: {warning.message}", file=sys.stderr)
    except (CommandError, ValueError, OSError) as error:
        print(f"bikejax: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
