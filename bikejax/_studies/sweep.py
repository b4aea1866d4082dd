"""Batched sweeps: the critical speeds of many variants of one bicycle in one jitted vmap.
Conventions, validity and the influence index: `docs/studies.md`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, Sharding
from jaxtyping import ArrayLike

from .._core.precision import as_float64
from .runner import run_variants
from .variants import Bike, kind_of, variant_rows


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Sweep:
    """Critical speeds of a batch of variants (host NumPy arrays, one entry per variant).

    `values`: the swept parameters {name: (n,)}; `weave`, `capsize`: speeds [m/s], NaN
    where absent or the variant is invalid, capsize = inf where the band is open above
    (no capsize speed); `valid`, `stable`: flags (module docstring);
    `speeds` (n_speeds,) [m/s] and `eigenvalues` (n, n_speeds, 4) [1/s], columns by
    `bikejax.MODES`, when `sweep` was given speeds.
    """

    values: dict[str, np.ndarray]
    weave: np.ndarray
    capsize: np.ndarray
    valid: np.ndarray
    stable: np.ndarray
    speeds: np.ndarray | None = None
    eigenvalues: np.ndarray | None = None

    @property
    def width(self) -> np.ndarray:
        """Width of the self-stable band v_c - v_w [m/s], NaN where there is none."""
        return np.where(self.stable, self.capsize - self.weave, np.nan)

    def rows(self) -> list[dict[str, Any]]:
        """One record per variant: swept values, speeds, width, flags."""
        columns = {**self.values, "weave": self.weave, "capsize": self.capsize, "width": self.width}
        columns |= {"valid": self.valid, "stable": self.stable}
        return [{k: v[i].item() for k, v in columns.items()} for i in range(len(self.weave))]


def sweep(
    bike: Bike,
    name: str | Mapping[str, ArrayLike],
    values: ArrayLike | None = None,
    *,
    speeds: ArrayLike | None = None,
    sharding: Sharding | Mesh | None = None,
    chunk_size: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Sweep:
    """Critical speeds of many variants of one bicycle in one jitted, vmapped call.

    `sweep(mb, "R_f", np.linspace(0.3, 0.45, 31))` varies one parameter;
    `sweep(mb, {"R_f": r, "m_2": m})` varies several together, variant i taking r[i] and
    m[i] (random samples, or a Cartesian product from `grid`). Names are the fields of the
    bicycle's class (`Multibody` or `Benchmark`), and for a `Bicycle` its parts' as
    "slot.field" (`sweep(bike, "arms.stiffness", k)`, `bikejax.parameter_names`); see the module docstring for the
    Multibody conventions and the validity flags.

    **Arguments:**

    - `bike`: the base bicycle (a single `Multibody`, `Benchmark` or `Bicycle`).
    - `name`, `values`: a field name and its values, or a mapping {name: values}.
    - `speeds`: optional speed grid [m/s]; eigenvalues at every speed are returned too.
    - `sharding`: a `jax.sharding.Sharding` (e.g. `batch_sharding()`) or a `Mesh` whose first
      axis splits the batch over devices (and hosts under `jax.distributed`). The batch is
      padded to a multiple of the device count; results do not depend on it.
    - `chunk_size`: evaluate at most this many variants per call (one compiled shape;
      bounds memory and lets `progress(done, total)` report after each chunk).

    **Returns:** a `Sweep`. Never raises for bad variant values: they come back NaN and
    flagged `valid=False`. Raises `ValueError` for unknown or unsweepable names and for
    empty values.
    """
    changes = {name: values} if isinstance(name, str) else dict(name)
    bike, changes, speeds = as_float64((bike, changes, speeds), "sweep: bike, values, speeds")
    rows, swept = variant_rows(bike, changes)  # type: ignore[arg-type]
    if rows.shape[0] == 0:
        raise ValueError(f"sweep: nothing to evaluate, no values given for {', '.join(swept)}")
    out = run_variants(kind_of(bike), rows, speeds, sharding, chunk_size, progress)
    grid_speeds = None if speeds is None else np.atleast_1d(np.asarray(speeds, dtype=np.float64))
    return Sweep(swept, out["weave"], out["capsize"], out["valid"], out["stable"], grid_speeds, out.get("eigenvalues"))
