"""Command-line pieces of the animation and the measured bicycles, for the `bikejax` command:
`bikejax simulate ... --animate run.gif` and `bikejax stability --all-bikes FOLDER`.

`add_animate_argument` and `add_all_bikes_argument` add the options to a subcommand's
parser; `write_animation` and `all_bikes_command` do the work.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np

from .._parameters.benchmark import Benchmark
from .._parameters.multibody import Multibody
from .._studies.measured import measured_bicycles, measured_speeds
from .._studies.tables import write_csv
from ..plot.animate import animate, save_animation
from .output import write_output, write_whole

__all__ = [
    "ANIMATION_SUFFIXES",
    "add_all_bikes_argument",
    "add_animate_argument",
    "all_bikes_command",
    "check_animation",
    "write_animation",
]

ANIMATION_SUFFIXES = (".gif", ".mp4")


def add_animate_argument(parser: argparse.ArgumentParser) -> None:
    """`--animate FILE` (GIF or MP4), `--fps` and `--slow-motion` on a `simulate` parser."""
    parser.add_argument("--animate", metavar="FILE", help="write an animation of the run (.gif, or .mp4 with ffmpeg)")
    parser.add_argument("--fps", type=float, default=25.0, help="animation frames per second (default: 25)")
    parser.add_argument(
        "--slow-motion", type=float, default=1.0, help="seconds of animation per second of the run (default: 1)"
    )


def check_animation(path: str | Path, *, fps: float = 25.0, slow_motion: float = 1.0) -> Path:
    """The `--animate` file and options, checked before the run (ValueError naming the option)."""
    path = Path(path)
    if path.suffix.lower() not in ANIMATION_SUFFIXES:
        raise ValueError(f"--animate must be a file ending in .gif or .mp4, got {path.name!r}")
    for option, value in (("--fps", fps), ("--slow-motion", slow_motion)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{option} must be a finite number > 0, got {value!r}")
    return path


def write_animation(
    run: Any, bike: Benchmark | Multibody, path: str | Path, *, fps: float = 25.0, slow_motion: float = 1.0
) -> Path:
    """Animate `run` of `bike` (`bikejax.plot.animate`, the view following the bicycle) into
    `path` (.gif by Pillow, .mp4 by ffmpeg), written whole or not at all; prints and returns the path."""
    path = check_animation(path, fps=fps, slow_motion=slow_motion)
    animation = animate(run, bike, fps=fps, slow_motion=slow_motion)
    write_whole(path, lambda part: save_animation(animation, part, fps=fps))
    print(f"wrote {path}")
    return path


def add_all_bikes_argument(parser: argparse.ArgumentParser) -> None:
    """`--all-bikes FOLDER` on a `stability` parser."""
    parser.add_argument(
        "--all-bikes",
        metavar="FOLDER",
        help="instead of one bicycle: the weave and capsize speeds of every bicycle in a folder of "
        "BicycleParameters <Bike>Benchmark.txt files, with the riders of its <Rider><Bike>Benchmark.txt "
        "files (e.g. tests/data/bicycleparameters); --csv writes the table",
    )


def all_bikes_command(args: argparse.Namespace) -> None:
    """Print (and with `args.csv` write) the critical speeds of every bicycle in `args.all_bikes`."""
    bikes = measured_bicycles(args.all_bikes)
    table = measured_speeds(bikes)
    width = max(len(n) for n in table.names)
    print(f"{'bicycle':<{width}}  weave [m/s]  capsize [m/s]")
    for name, weave, capsize in zip(table.names, table.weave, table.capsize):
        cells = [f"{x:11.4f}" if np.isfinite(x) else f"{'none':>11}" for x in (weave, capsize)]
        print(f"{name:<{width}}  {cells[0]}  {cells[1]:>13}")
    if getattr(args, "csv", None):
        write_output(args, "csv", lambda path: write_csv(table, path))
