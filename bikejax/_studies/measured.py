"""The weave and capsize speeds of every measured bicycle in a folder of BicycleParameters
files, with and without a rider, in one batched call.

A folder such as BicycleParameters' `Parameters` folders (or this repository's copy,
`tests/data/bicycleparameters/`) holds `<Bike>Benchmark.txt` parameter sets and
`<Rider><Bike>Benchmark.txt` rider files (only the rider's mass, mass centre and inertia
in benchmark axes). A rider is lumped into the rear frame B: total mass, combined mass
centre, inertias moved to it by the parallel axis theorem.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._linear.stability import critical_speeds
from .._parameters.benchmark import Benchmark
from .._parameters.io import load, read_values
from .._parameters.validity import InvalidParameterError

__all__ = ["RIDER_FIELDS", "MeasuredSpeeds", "measured_bicycles", "measured_speeds", "with_rider"]

RIDER_FIELDS: tuple[str, ...] = ("mB", "xB", "zB", "IBxx", "IByy", "IBzz", "IBxz")
"""What a rider file gives: the rider's mass [kg], mass centre [m] and central inertia [kg m^2] (benchmark axes)."""

_SUFFIX = "Benchmark.txt"


def with_rider(bike: Benchmark, rider: Mapping[str, float]) -> Benchmark:
    """`bike` with a rigid rider (`RIDER_FIELDS`, benchmark axes) lumped into its rear frame B."""
    missing = [n for n in RIDER_FIELDS if n not in rider]
    if missing:
        raise InvalidParameterError(f"with_rider: the rider lacks {', '.join(missing)}")
    bodies = [{n: jnp.asarray(getattr(bike, n), jnp.float64) for n in RIDER_FIELDS}]
    bodies.append({n: jnp.asarray(rider[n], jnp.float64) for n in RIDER_FIELDS})
    m = bodies[0]["mB"] + bodies[1]["mB"]
    x = sum(b["mB"] * b["xB"] for b in bodies) / m
    z = sum(b["mB"] * b["zB"] for b in bodies) / m
    inertia: dict[str, Any] = dict.fromkeys(("IBxx", "IByy", "IBzz", "IBxz"), 0.0)
    for b in bodies:  # parallel axes to the common mass centre (IBxz the tensor entry, -sum m x z)
        dx, dz = b["xB"] - x, b["zB"] - z
        shift = {"IBxx": dz * dz, "IByy": dx * dx + dz * dz, "IBzz": dx * dx, "IBxz": -dx * dz}
        inertia = {k: inertia[k] + b[k] + b["mB"] * shift[k] for k in inertia}
    return bike.replace(mB=m, xB=x, zB=z, **inertia)


def measured_bicycles(folder: str | os.PathLike) -> dict[str, Benchmark]:
    """Every bicycle of a folder of BicycleParameters files, by name: each complete,
    physically valid `<Bike>Benchmark.txt` ("Browser"), and each bicycle a rider file
    seats a rider on ("Browser + Jason"). Files that are not a valid bicycle (BicycleParameters'
    synthetic "Tms" has massless wheels) are left out. The entries load ignores and the
    measured bicycles' small breaks of the triangle inequality (within measurement error) do
    not warn here."""
    folder = Path(folder)
    if not folder.is_dir():
        raise NotADirectoryError(f"measured_bicycles: {folder} is not a folder")
    bikes: dict[str, Benchmark] = {}
    riders: dict[str, dict[str, float]] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        for path in sorted(folder.glob(f"*{_SUFFIX}")):
            name = path.name.removesuffix(_SUFFIX)
            values = read_values(path)
            if all(n in values for n in Benchmark.names()):
                try:
                    bikes[name] = load(path, strict=False)
                except InvalidParameterError:
                    continue
            elif set(RIDER_FIELDS) <= set(values):
                riders[name] = values
    out = dict(bikes)
    for seated, rider in riders.items():
        bike = next((b for b in sorted(bikes, key=len, reverse=True) if seated.endswith(b) and seated != b), None)
        if bike is not None:
            out[f"{bike} + {seated.removesuffix(bike)}"] = with_rider(bikes[bike], rider)
    if not out:
        raise FileNotFoundError(f"measured_bicycles: no *{_SUFFIX} bicycle in {folder}")
    return dict(sorted(out.items()))


class MeasuredSpeeds(NamedTuple):
    """The critical speeds [m/s] of named bicycles (NaN: none), in the order of `names`."""

    names: tuple[str, ...]
    weave: np.ndarray
    capsize: np.ndarray

    def rows(self) -> list[dict[str, object]]:
        """One row per bicycle: name, weave and capsize speeds [m/s] (as `write_csv` writes them)."""
        return [
            {"bicycle": n, "weave_speed": float(w), "capsize_speed": float(c)}
            for n, w, c in zip(self.names, self.weave, self.capsize)
        ]


def measured_speeds(bikes: Mapping[str, Benchmark]) -> MeasuredSpeeds:
    """The weave and capsize speeds of every bicycle of `bikes` (e.g. `measured_bicycles`),
    by one `critical_speeds` call on the stacked batch."""
    if not bikes:
        raise ValueError("measured_speeds: bikes must name at least one bicycle")
    fields = Benchmark.names()
    stacked = jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x, jnp.float64) for x in xs]), *bikes.values())
    if not isinstance(stacked, Benchmark) or any(jnp.ndim(getattr(stacked, n)) != 1 for n in fields):
        raise ValueError("measured_speeds: every bicycle must be a single (unbatched) Benchmark")
    speeds = critical_speeds(stacked)
    return MeasuredSpeeds(tuple(bikes), np.asarray(speeds.weave), np.asarray(speeds.capsize))
