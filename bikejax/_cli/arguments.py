"""Arguments every command shares: the bicycle, grids, angles and value checks.

A bad value is a `CommandError`, one line worded as the library's checks are:
"<option> must be ..., got ...".
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .._multibody.slip import Tyres
from .._parameters.arms import LITERATURE_ARMS, PassiveArms
from .._parameters.benchmark import Benchmark, benchmark, riderless
from .._parameters.composed import Bicycle
from .._parameters.io import load, load_bicycle
from .._parameters.leaning_rider import LeaningRider
from .._parameters.tyres import SCHWALBE_T03_PRESSURES, LinearTyre, MagicFormula89, schwalbe_t03
from .._parameters.wheels import OBD_CROWNS, ToroidalWheels

__all__ = [
    "BUILTIN_BIKES",
    "MAX_SPEED",
    "MAX_SPEEDS",
    "CommandError",
    "Grid",
    "add_arms_argument",
    "add_bike_argument",
    "add_rider_argument",
    "add_tyre_argument",
    "angle",
    "bike_from_argument",
    "finite",
    "integer_in",
    "json_number",
    "kappa_grid",
    "model_from_arguments",
    "model_name",
    "parse_grid",
    "speed_grid",
    "with_arms",
    "with_tyre",
]

BUILTIN_BIKES: dict[str, Callable[[], Benchmark]] = {"benchmark": benchmark, "riderless": riderless}
MAX_SPEED = 1e6  # [m/s] the closed-form roots are checked against numpy's eig to 1e-11 up to here
MAX_SPEEDS = 10_000_000  # --speeds count: with --csv, streamed chunk by chunk
MAX_KAPPA = 10_001  # --kappa count: 28 parameters x count variants, built in memory


class CommandError(Exception):
    """A user error reported as one line with exit status 2."""


def bike_from_argument(text: str) -> Benchmark:
    """A built-in bicycle by name, or a BicycleParameters file by path."""
    if text in BUILTIN_BIKES:
        return BUILTIN_BIKES[text]()
    path = Path(text)
    if not path.exists():
        raise CommandError(f"--bike must be {' or '.join(BUILTIN_BIKES)} or an existing file, got {text!r}")
    try:
        return load(path, strict=False)
    except (OSError, ValueError) as error:
        raise CommandError(f"--bike: {error}") from error


def add_bike_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bike", default="benchmark", help="benchmark, riderless or PATH (default: benchmark)")


def add_arms_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--arms",
        metavar="K,C,I",
        help="passive arms on the handlebar: stiffness N m/rad, damping N m s/rad, inertia kg m^2 (e.g. 5,0.9,0), "
        f"or a measured set: {', '.join(LITERATURE_ARMS)}",
    )


def with_arms(bike: Benchmark | Bicycle, text: str | None) -> Benchmark | Bicycle:
    """`bike`, or with `--arms` a `Bicycle` of it with `PassiveArms`."""
    if text is None:
        return bike
    if text in LITERATURE_ARMS:
        arms = PassiveArms.literature(text)
    else:
        try:
            k, c, inertia = (float(x) for x in text.split(","))
        except ValueError:
            raise CommandError(
                f"--arms must be K,C,I (three numbers) or one of {', '.join(LITERATURE_ARMS)}, got {text!r}"
            ) from None
        try:
            arms = PassiveArms(stiffness=k, damping=c, inertia=inertia)
        except ValueError as error:
            raise CommandError(f"--arms: {error}") from error
    return bike.replace(arms=arms) if isinstance(bike, Bicycle) else Bicycle(bike, arms=arms)


def add_rider_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--rider",
        metavar="FILE",
        help="a bicycle with a leaning rider, instead of --bike: a BicycleParameters YAML file in Moore's 2012 "
        "lean parameterization (MooreRiderLean2012, as ParameterSet.to_yaml writes it; docs/rider.md)",
    )


def model_from_arguments(args: argparse.Namespace) -> Benchmark | Bicycle:
    """The bicycle of `--bike` or `--rider`, with the arms of `--arms`, the wheels of `--wheels` and the tyres of
    `--tyre` (options a command lacks count as absent)."""
    rider = getattr(args, "rider", None)
    if rider is None:
        bike: Benchmark | Bicycle = bike_from_argument(args.bike)
    elif args.bike != "benchmark":
        raise CommandError(f"--rider gives the whole bicycle (Moore 2012's parameters); drop --bike {args.bike}")
    else:
        path = Path(rider)
        if not path.exists():
            raise CommandError(f"--rider must be an existing file, got {rider!r}")
        try:
            bike = load_bicycle(path, strict=False)
        except (OSError, ValueError) as error:
            raise CommandError(f"--rider: {error}") from error
        if not isinstance(bike.rider, LeaningRider):
            raise CommandError(f"--rider must be a MooreRiderLean2012 file (a leaning rider), got {rider!r}")
    bike = with_wheels(with_arms(bike, getattr(args, "arms", None)), getattr(args, "wheels", None))
    return with_tyre(bike, getattr(args, "tyre", None))


def model_name(args: argparse.Namespace) -> str:
    """The bicycle as the user named it: the `--rider` file, else `--bike`."""
    rider = getattr(args, "rider", None)
    return args.bike if rider is None else rider


def add_wheels_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--wheels",
        metavar="T_R,T_F",
        help="toroidal wheels: the rear and front crown radii in m (e.g. 0.0115,0.0125), or toroidal for those "
        "of OBD's toroidal benchmark (docs/tyres.md)",
    )


def with_wheels(bike: Benchmark | Bicycle, text: str | None) -> Benchmark | Bicycle:
    """`bike`, or with `--wheels` a `Bicycle` of it with `ToroidalWheels`."""
    if text is None:
        return bike
    try:
        rear, front = OBD_CROWNS if text == "toroidal" else (float(x) for x in text.split(","))
    except ValueError:
        raise CommandError(f"--wheels must be T_R,T_F (two crown radii in m) or toroidal, got {text!r}") from None
    try:
        wheels = ToroidalWheels(rear=rear, front=front)
    except ValueError as error:
        raise CommandError(f"--wheels: {error}") from error
    return bike.replace(wheels=wheels) if isinstance(bike, Bicycle) else Bicycle(bike, wheels=wheels)


TYRES = ("linear", *(f"schwalbe-{p}" for p in SCHWALBE_T03_PRESSURES))


def add_tyre_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--tyre",
        choices=TYRES,
        help="slipping tyres on both wheels (docs/tyres.md): linear (the kickplate model's cornering 11.46 /rad, "
        "camber 0.573 /rad, relaxation 0.175 m) or schwalbe-P (the measured Schwalbe T03 at P kPa)",
    )


def with_tyre(bike: Benchmark | Bicycle, text: str | None) -> Benchmark | Bicycle:
    """`bike`, or with `--tyre` on that tyre's `Tyres`."""
    if text is None:
        return bike
    law: LinearTyre | MagicFormula89
    if text == "linear":
        law = LinearTyre(cornering=11.46, camber=0.573, aligning=0.0, relaxation=0.175)
    else:
        law = schwalbe_t03(int(text.removeprefix("schwalbe-")))
    if isinstance(bike, Bicycle):  # the linear slip model takes crowned wheels (`--wheels`), not yet the other parts
        others = [slot for slot in bike.parts() if slot != "wheels"]
        if others:
            raise CommandError(f"--tyre does not combine with the {', '.join(others)} part(s) yet, got --tyre {text}")
        return bike.replace(tyres=Tyres(law))
    return Bicycle(bike, tyres=Tyres(law))


class Grid(NamedTuple):
    """An evenly spaced grid `np.linspace(start, stop, count)`, made a chunk at a time."""

    start: float
    stop: float
    count: int  # type: ignore[assignment]  # shadows tuple.count, as the grid's size

    def values(self, begin: int = 0, end: int | None = None) -> np.ndarray:
        """`np.linspace(start, stop, count)[begin:end]`, bit for bit, without the rest."""
        end = self.count if end is None else min(end, self.count)
        step = (self.stop - self.start) / (self.count - 1)
        values = np.arange(begin, end) * step + self.start
        if end == self.count and end > begin:
            values[-1] = self.stop
        return values

    def chunks(self, size: int) -> Iterator[np.ndarray]:
        for begin in range(0, self.count, size):
            yield self.values(begin, begin + size)


def parse_grid(text: str, option: str, example: str, *, max_count: int) -> Grid:
    """'start:stop:count' -> a `Grid` of at least 2 and at most `max_count` finite values."""
    try:
        start_text, stop_text, count_text = text.split(":")
        start, stop, count_value = float(start_text), float(stop_text), float(count_text)
        if not count_value.is_integer():
            raise ValueError
        count = int(count_value)
    except (ValueError, OverflowError):
        raise CommandError(f"{option} must be start:stop:count such as {example}, got {text!r}") from None
    if not (np.isfinite(start) and np.isfinite(stop)):
        raise CommandError(f"{option} must have a finite start and stop, got {text!r}")
    if count < 2:
        raise CommandError(f"{option} must have a count of at least 2, got {text!r}")
    if count > max_count:
        raise CommandError(f"{option} must have a count of at most {max_count}, got {count}")
    return Grid(start, stop, count)


def speed_grid(text: str, *, max_count: int = MAX_SPEEDS) -> Grid:
    """--speeds 'start:stop:count' [m/s]; |v| <= MAX_SPEED, negative speeds ride backwards."""
    grid = parse_grid(text, "--speeds", "0:10:201", max_count=max_count)
    if max(abs(grid.start), abs(grid.stop)) > MAX_SPEED:
        raise CommandError(
            f"--speeds must lie within +-{MAX_SPEED:g} m/s (float64 loses the eigenvalues beyond), got {text!r}"
        )
    return grid


def kappa_grid(text: str) -> np.ndarray:
    """--kappa 'start:stop:count': scale factors, finite and > 0."""
    grid = parse_grid(text, "--kappa", "0.5:1.5:101", max_count=MAX_KAPPA)
    if min(grid.start, grid.stop) <= 0:
        raise CommandError(f"--kappa must be > 0 (kappa multiplies each parameter), got {text!r}")
    return grid.values()


def integer_in(option: str, value: int, least: int = 1, most: int | None = None) -> int:
    """`value` if least <= value (<= most)."""
    if value < least or (most is not None and value > most):
        rule = f"an integer >= {least}" if most is None else f"an integer from {least} to {most}"
        raise CommandError(f"{option} must be {rule}, got {value}")
    return value


def finite(
    option: str, value: float, *, positive: bool = False, within: tuple[float, float] | None = None, unit: str = ""
) -> float:
    """`value` if finite (and > 0, and within [lo, hi] `unit`)."""
    if not math.isfinite(value):
        raise CommandError(f"{option} must be finite, got {value}")
    if positive and value <= 0:
        raise CommandError(f"{option} must be > 0, got {value:g}")
    if within is not None and not within[0] <= value <= within[1]:
        raise CommandError(f"{option} must lie within {within[0]:g} to {within[1]:g} {unit}, got {value:g}".rstrip())
    return value


def angle(option: str, text: str, *, below: float = math.pi / 2) -> float:
    """An angle option [rad]: radians, or degrees with a 'deg' suffix ('0.1', '5deg');
    finite and |angle| < `below` [rad]."""
    number = text.strip().lower()
    degrees = number.endswith("deg")
    try:
        value = float(number.removesuffix("deg"))
    except ValueError:
        raise CommandError(f"{option} must be an angle in rad, or in degrees as 5deg, got {text!r}") from None
    if not math.isfinite(value):
        raise CommandError(f"{option} must be finite, got {text!r}")
    value = math.radians(value) if degrees else value
    if not abs(value) < below:
        raise CommandError(f"{option} must lie within +-{below:.6g} rad (+-{math.degrees(below):.6g}deg), got {text!r}")
    return value


def json_number(x: float) -> float | None:
    """`x`, or None (JSON null) where it is NaN or infinite."""
    return x if math.isfinite(x) else None
