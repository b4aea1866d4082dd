"""Parametric studies: batched sweeps, the stability influence index and elasticities.

Every study here is a batch of *variants* of one bicycle, each a full row of parameter
values, evaluated by one jitted `jax.vmap` over the rows (`sweep`). Multibody variants go
through `to_benchmark` and the exact closed-form `critical_speeds`: the constant-coefficient
linear model about upright straight running is the same as `linearize` gives (tested), at
a tiny fraction of the cost.

Conventions for `Multibody` variants:

* The wheel mass centres stay at their axles: z_G1 = R_r, x_G4 = W_b, z_G4 = R_f in every
  variant (they are not independent parameters; varying them is an error).
* Fields that break the bicycle's left-right symmetry (y_G1..4, I_xz1..4, I_yz1..4) or
  a wheel's symmetry about its axle (I_xy1, I_xy4) cannot be swept: straight upright
  running is then no longer an equilibrium (or the linear model has periodic
  coefficients), so the upright linear model does not describe them (ValueError). A
  wheel's diametral inertia is I_xx1 (I_xx4); varying I_yy1 (I_yy4) alone has no effect
  on the constant-coefficient linear model (`to_benchmark` reads I_xx, as Meijaard's
  axisymmetric wheel has I_zz = I_xx in his axes).
* The triangle inequality of inertia is not required (the seed's sweeps break it, e.g.
  I_zz4 = 0.42 kg m^2 in Figure 14).

Validity (`valid`): finite values; R_r, R_f, W_b, g and the masses > 0; |epsilon| < pi/2
and cos(beta - epsilon) > 0; the geometry closes (L_r > 0, L_f > 0, seed Eq. 13); every
inertia tensor positive definite (Sylvester's leading minors). For `Benchmark` variants:
finite; w, g, rR, rF and the masses > 0; 0 < lam < pi/2; inertia positive definite.
`stable`: valid with a self-stable band, weave speed < v < capsize speed; the capsize
speed is +inf where the bicycle stays stable above its weave speed (no real root turns
unstable). Invalid variants, and speeds that do not exist, are NaN with a False flag,
never an exception inside the batch.

The stability influence index (seed Eqs. 54-55) of parameter b_h is

    s_e^h = 1 - min_k (v_c - v_w)(kappa_k b_h) / max_k (v_c - v_w)(kappa_k b_h),

over a grid of scale factors kappa (kappa = 1 is the benchmark). Interpretations (the
seed states neither): the varied value is kappa b_h (the seed's Delta b_h = kappa b_h of
Eq. 54 is the varied value, kappa = 1 giving the benchmark); a variant without a
self-stable band counts as width 0, an open one as width inf (either gives s_e = 1);
invalid variants are left out (and flagged).
Classes (seed Section 3.4): low s_e <= 0.3 < medium < 0.5 <= high.

References: Pappalardo, Lettieri, Guida (2021), Section 3.4, Eqs. 54-56, Table 7.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec, Sharding
from jaxtyping import Array, ArrayLike

from ._benchmark import Benchmark
from ._multibody_parameters import (
    Multibody,
    _benchmark_inertias,
    _frame_lengths,
    as_benchmark,
    inertia_tensors,
)
from ._stability import critical_speeds, eigenvalues

__all__ = [
    "FIGURE_STUDIES",
    "KAPPA",
    "TABLE7",
    "TABLE7_CLASSES",
    "Elasticities",
    "InfluenceIndex",
    "Sweep",
    "batch_sharding",
    "classify",
    "elasticities",
    "grid",
    "influence_index",
    "simulate_sweep",
    "spearman",
    "sweep",
    "write_csv",
    "write_json",
]

Bike = Multibody | Benchmark

TABLE7: dict[str, float] = {
    "R_r": 0.1327, "R_f": 0.9424, "W_b": 0.4979, "H_f": 0.7659, "beta": 0.2167, "epsilon": 0.8712,
    "x_G2": 0.7527, "z_G2": 0.3320, "x_G3": 0.2644, "z_G3": 0.2657,
    "m_1": 0.0281, "m_2": 0.5039, "m_3": 0.2536, "m_4": 0.3224,
    "I_xx1": 0.0056, "I_yy1": 0.0056, "I_zz1": 0.2150,
    "I_xx2": 0.3627, "I_yy2": 0.3439, "I_zz2": 0.0, "I_xy2": 0.4056,
    "I_xx3": 0.0225, "I_yy3": 0.0056, "I_zz3": 0.0, "I_xy3": 0.0112,
    "I_xx4": 0.3568, "I_yy4": 0.3568, "I_zz4": 0.7117,
}  # fmt: skip
"""The seed's Table 7: stability influence index of 28 parameters (Multibody names)."""

FIGURE_STUDIES: dict[str, tuple[float, float, float]] = {
    "R_f": (0.30, 0.35, 0.45),
    "epsilon": (0.157, 0.314, 0.628),
    "H_f": (0.0160, 0.0321, 0.0641),
    "x_G2": (0.15, 0.30, 0.45),
    "I_zz4": (0.224, 0.28, 0.42),
    "m_2": (75.0, 85.0, 95.0),
}
"""The six high-influence parameters (seed Eq. 56, in its order) and the three values of
each in the seed's Figures 10-15 (SI units; the middle value is the benchmark's)."""

KAPPA: np.ndarray = np.linspace(0.5, 1.5, 101)
"""The default scale factors of `influence_index`: 0.5 ... 1.5 in steps of 0.01."""
KAPPA.setflags(write=False)

_TIED = ("x_G1", "y_G1", "z_G1", "x_G4", "y_G4", "z_G4")
_ASYMMETRIC = tuple(f"y_G{i}" for i in (2, 3)) + tuple(
    f"I_{a}{i}" for i in range(1, 5) for a in ("xz", "yz")
) + ("I_xy1", "I_xy4")  # fmt: skip


def classify(index: ArrayLike) -> tuple[str, ...]:
    """Influence classes of the seed (Section 3.4): "low" (s_e <= 0.3), "medium"
    (0.3 < s_e < 0.5), "high" (s_e >= 0.5); "n/a" where the index is NaN."""
    values = np.atleast_1d(np.asarray(index, dtype=float))
    return tuple(
        "n/a" if not np.isfinite(s) else "low" if s <= 0.3 else "medium" if s < 0.5 else "high" for s in values
    )


TABLE7_CLASSES: dict[str, str] = dict(zip(TABLE7, classify(list(TABLE7.values())))) | {"m_3": "medium"}
"""The class the seed's Table 7 ticks for each parameter: its thresholds, except m_3,
ticked "medium" at s_e = 0.2536 (low by the thresholds)."""


# --- variants -------------------------------------------------------------------------


def _base_row(bike: Bike) -> np.ndarray:
    if not isinstance(bike, (Multibody, Benchmark)):
        raise TypeError(f"expected a Multibody or Benchmark, got {type(bike).__name__}")
    leaves = [np.asarray(x, dtype=np.float64) for x in jax.tree.leaves(bike)]
    if any(x.ndim for x in leaves):
        raise ValueError("the base bicycle must be a single bicycle (scalar fields), not a batch")
    return np.array(leaves)


def _check_names(kind: type, names: Sequence[str]) -> list[int]:
    fields = kind.names()
    unknown = [n for n in names if n not in fields]
    if unknown:
        raise ValueError(f"unknown {kind.__name__} parameter(s) {', '.join(unknown)}")
    if kind is Multibody:
        tied = [n for n in names if n in _TIED]
        if tied:
            raise ValueError(f"{', '.join(tied)}: the wheel mass centres follow their axles; vary R_r, R_f or W_b")
        asymmetric = [n for n in names if n in _ASYMMETRIC]
        if asymmetric:
            raise ValueError(
                f"{', '.join(asymmetric)}: break the symmetry the upright linear model assumes "
                "(left-right, or a wheel's about its axle); they cannot be swept"
            )
    return [fields.index(n) for n in names]


def _variant_rows(bike: Bike, changes: Mapping[str, ArrayLike]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(n, n_fields) rows of parameter values: the base bicycle with `changes` applied."""
    if not changes:
        raise ValueError("nothing to sweep: give at least one parameter and its values")
    columns = _check_names(type(bike), list(changes))
    values = {n: np.atleast_1d(np.asarray(v, dtype=np.float64)) for n, v in changes.items()}
    shapes = {n: v.shape for n, v in values.items()}
    if any(len(s) != 1 for s in shapes.values()) or len(set(shapes.values())) != 1:
        raise ValueError(f"the values of the swept parameters must be 1-D arrays of one length, got {shapes}")
    rows = np.tile(_base_row(bike), (len(next(iter(values.values()))), 1))
    rows[:, columns] = np.stack(list(values.values()), axis=-1)
    return rows, values


def grid(axes: Mapping[str, ArrayLike]) -> dict[str, np.ndarray]:
    """The Cartesian product of 1-D value arrays, flattened for `sweep` (first name slowest):
    `sweep(mb, grid({"R_f": r, "epsilon": e}))` evaluates every (R_f, epsilon) pair."""
    mesh = np.meshgrid(*(np.asarray(v, dtype=np.float64) for v in axes.values()), indexing="ij")
    return {n: m.ravel() for n, m in zip(axes, mesh)}


def _unchecked(kind: type, values: Sequence[Array]) -> Bike:
    """A parameter set from traced values (inside jit no validation runs)."""
    fields = dict(zip(kind.names(), values))
    if kind is Multibody:
        fields |= {"x_G1": 0.0 * fields["R_r"], "y_G1": 0.0 * fields["R_r"], "z_G1": fields["R_r"]}
        fields |= {"x_G4": fields["W_b"], "y_G4": 0.0 * fields["W_b"], "z_G4": fields["R_f"]}
    return kind(**fields)


def _positive_definite(tensors: Array) -> Array:
    """Sylvester's criterion on (..., 3, 3) symmetric tensors."""
    t = tensors
    minor2 = t[..., 0, 0] * t[..., 1, 1] - t[..., 0, 1] * t[..., 1, 0]
    return jnp.all((t[..., 0, 0] > 0) & (minor2 > 0) & (jnp.linalg.det(t) > 0), axis=-1)


def _valid(bike: Bike) -> Array:
    """Whether a (traced) variant is a physical bicycle (module docstring)."""
    finite = jnp.all(jnp.isfinite(jnp.stack(jax.tree.leaves(bike))))
    if isinstance(bike, Multibody):
        b = bike
        positive = jnp.stack([b.R_r, b.R_f, b.W_b, b.g, b.m_1, b.m_2, b.m_3, b.m_4])
        lengths = jnp.stack(_frame_lengths(b.R_r, b.R_f, b.W_b, b.H_f, b.beta, b.epsilon))
        angles = (jnp.abs(b.epsilon) < math.pi / 2) & (jnp.cos(b.beta - b.epsilon) > 0)
        shape = angles & jnp.all(lengths > 0)
        tensors = inertia_tensors(b)
    else:
        b = bike
        positive = jnp.stack([b.w, b.g, b.rR, b.rF, b.mR, b.mB, b.mH, b.mF])
        shape = (b.lam > 0) & (b.lam < math.pi / 2)
        tensors = _benchmark_inertias(b)
    return finite & jnp.all(positive > 0) & shape & _positive_definite(tensors)


def _evaluate(kind: type, row: Array, speeds: Array | None) -> dict[str, Array]:
    """Critical speeds (and eigenvalues at `speeds`) of one variant, with its flags."""
    bike = _unchecked(kind, list(row))
    bench = as_benchmark(bike)
    valid = _valid(bike)
    weave, capsize = critical_speeds(bench)
    # no capsize speed above the weave speed: the band is open (capsize = inf) if the
    # bicycle is stable just above the weave speed, else there is none
    above = jnp.where(jnp.isfinite(weave), weave, 1.0) * (1 + 1e-6)
    stable_above = jnp.all(eigenvalues(bench, above[None]).real < 0)
    open_band = jnp.isfinite(weave) & jnp.isnan(capsize) & stable_above
    capsize = jnp.where(open_band, jnp.inf, capsize)
    stable = valid & jnp.isfinite(weave) & (capsize > weave)
    out = {
        "weave": jnp.where(valid, weave, jnp.nan),
        "capsize": jnp.where(valid, capsize, jnp.nan),
        "valid": valid,
        "stable": stable,
    }
    if speeds is not None:
        out["eigenvalues"] = jnp.where(valid, eigenvalues(bench, speeds), jnp.nan)
    return out


@functools.partial(jax.jit, static_argnums=0)
def _batched(kind: type, rows: Array, speeds: Array | None) -> dict[str, Array]:
    return jax.vmap(lambda row: _evaluate(kind, row, speeds))(rows)


# --- batching, sharding, chunks -------------------------------------------------------


def batch_sharding(devices: Sequence[jax.Device] | None = None) -> NamedSharding:
    """A sharding of the variant batch over `devices` (default: all devices, over every
    host under `jax.distributed`): `Mesh(devices, ("batch",))`, `PartitionSpec("batch")`."""
    mesh = Mesh(np.asarray(jax.devices() if devices is None else devices), ("batch",))
    return NamedSharding(mesh, PartitionSpec("batch"))


def _as_sharding(sharding: Sharding | Mesh | None) -> Sharding | None:
    if isinstance(sharding, Mesh):
        return NamedSharding(sharding, PartitionSpec(sharding.axis_names[0]))
    return sharding


def _to_host(x: Array) -> np.ndarray:
    if getattr(x, "is_fully_addressable", True):
        return np.asarray(x)
    from jax.experimental import multihost_utils

    return np.asarray(multihost_utils.process_allgather(x, tiled=True))


def _run(
    kind: type,
    rows: np.ndarray,
    speeds: ArrayLike | None,
    sharding: Sharding | Mesh | None,
    chunk_size: int | None,
    progress: Callable[[int, int], None] | None,
) -> dict[str, np.ndarray]:
    """Evaluate every row in chunks of one shape (one compilation), padded with copies of
    the first row to a multiple of the device count, placed with `sharding`."""
    sharding = _as_sharding(sharding)
    n = rows.shape[0]
    multiple = 1 if sharding is None else sharding.num_devices
    size = n if chunk_size is None else min(n, int(chunk_size))
    if size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    size = -(-size // multiple) * multiple
    n_chunks = -(-n // size)
    padded = np.concatenate([rows, np.repeat(rows[:1], n_chunks * size - n, axis=0)])
    grid_speeds = None if speeds is None else jnp.atleast_1d(jnp.asarray(speeds, dtype=jnp.float64))
    parts = []
    for k in range(n_chunks):
        chunk = padded[k * size : (k + 1) * size]
        if sharding is None:
            placed = jnp.asarray(chunk)
        else:
            placed = jax.make_array_from_callback(chunk.shape, sharding, lambda index, c=chunk: c[index])
        parts.append({key: _to_host(v) for key, v in _batched(kind, placed, grid_speeds).items()})
        if progress is not None:
            progress(min((k + 1) * size, n), n)
    return {key: np.concatenate([p[key] for p in parts])[:n] for key in parts[0]}


# --- sweep ----------------------------------------------------------------------------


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
    bicycle's class (`Multibody` or `Benchmark`); see the module docstring for the
    Multibody conventions and the validity flags.

    **Arguments:**

    - `bike`: the base bicycle (a single `Multibody` or `Benchmark`).
    - `name`, `values`: a field name and its values, or a mapping {name: values}.
    - `speeds`: optional speed grid [m/s]; eigenvalues at every speed are returned too.
    - `sharding`: a `jax.sharding.Sharding` (e.g. `batch_sharding()`) or a `Mesh` whose first
      axis splits the batch over devices (and hosts under `jax.distributed`). The batch is
      padded to a multiple of the device count; results do not depend on it.
    - `chunk_size`: evaluate at most this many variants per call (one compiled shape;
      bounds memory and lets `progress(done, total)` report after each chunk).

    **Returns:** a `Sweep`. Never raises for bad variant values: they come back NaN and
    flagged `valid=False`. Raises `ValueError` for unknown or unsweepable names.
    """
    changes = {name: values} if isinstance(name, str) else dict(name)
    rows, swept = _variant_rows(bike, changes)
    out = _run(type(bike), rows, speeds, sharding, chunk_size, progress)
    grid_speeds = None if speeds is None else np.atleast_1d(np.asarray(speeds, dtype=np.float64))
    return Sweep(swept, out["weave"], out["capsize"], out["valid"], out["stable"], grid_speeds, out.get("eigenvalues"))


# --- influence index ------------------------------------------------------------------


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class InfluenceIndex:
    """The stability influence index (seed Eq. 55) of each parameter, with its curves.

    `names` (the swept fields), `kappa` (n_kappa,), `base` (n_names,) the benchmark
    values, `index` (n_names,), and per (name, kappa): `weave`, `capsize` [m/s], `valid`,
    `stable`. `values` = kappa b_h; `width` the band width (0 where none, NaN if invalid);
    `classes` the seed's qualitative class of each index.
    """

    names: tuple[str, ...] = dataclasses.field(metadata={"static": True})
    kappa: np.ndarray
    base: np.ndarray
    index: np.ndarray
    weave: np.ndarray
    capsize: np.ndarray
    valid: np.ndarray
    stable: np.ndarray

    @property
    def values(self) -> np.ndarray:
        return self.base[:, None] * self.kappa[None, :]

    @property
    def width(self) -> np.ndarray:
        return _band_width(self.weave, self.capsize, self.valid, self.stable)

    @property
    def classes(self) -> tuple[str, ...]:
        return classify(self.index)

    def rows(self) -> list[dict[str, Any]]:
        """One record per parameter: index and class, ours and the seed's Table 7."""
        return [
            {
                "name": n,
                "base": float(self.base[h]),
                "index": float(self.index[h]),
                "class": self.classes[h],
                "seed_index": TABLE7.get(n),
                "seed_class": TABLE7_CLASSES.get(n),
                "invalid_variants": int(np.sum(~self.valid[h])),
                "unstable_variants": int(np.sum(self.valid[h] & ~self.stable[h])),
            }
            for h, n in enumerate(self.names)
        ]


def _band_width(weave, capsize, valid, stable):
    return np.where(valid, np.where(stable, capsize - weave, 0.0), np.nan)


def influence_index(
    mb: Bike,
    names: Sequence[str] = tuple(TABLE7),
    *,
    kappa: ArrayLike = KAPPA,
    sharding: Sharding | Mesh | None = None,
    chunk_size: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> InfluenceIndex:
    """The stability influence index s_e of seed Eq. 55 for each parameter in `names`.

    Each parameter b_h is scaled by every kappa (the others at their base values), all
    len(names) x len(kappa) variants in one batched call (see `sweep` for `sharding`,
    `chunk_size`, `progress`), and s_e^h = 1 - min(v_c - v_w) / max(v_c - v_w) over kappa.
    Default: the seed's 28 parameters of Table 7 and kappa = 0.5 ... 1.5 (101 values),
    i.e. +-50% about the benchmark (the seed does not state its ranges). A variant
    without a self-stable band has width 0; invalid variants are ignored. Parameters that
    do not enter the linear model give exactly 0.
    """
    names = tuple(names)
    kappa = np.atleast_1d(np.asarray(kappa, dtype=np.float64))
    if kappa.ndim != 1 or kappa.size < 2:
        raise ValueError(f"kappa must be a 1-D array of at least 2 scale factors, got shape {kappa.shape}")
    columns = _check_names(type(mb), names)
    base_row = _base_row(mb)
    rows = np.tile(base_row, (len(names), kappa.size, 1))
    rows[np.arange(len(names)), :, columns] = base_row[columns][:, None] * kappa[None, :]
    out = _run(type(mb), rows.reshape(-1, base_row.size), None, sharding, chunk_size, progress)
    shaped = {k: v.reshape(len(names), kappa.size) for k, v in out.items()}
    width = _band_width(shaped["weave"], shaped["capsize"], shaped["valid"], shaped["stable"])
    with np.errstate(invalid="ignore", divide="ignore"):
        index = 1.0 - np.nanmin(width, axis=1) / np.nanmax(width, axis=1)
    return InfluenceIndex(
        names, kappa, base_row[columns], index, shaped["weave"], shaped["capsize"], shaped["valid"], shaped["stable"]
    )


def spearman(a: ArrayLike, b: ArrayLike) -> float:
    """Spearman rank correlation of two 1-D arrays (average ranks for ties)."""

    def ranks(x):
        x = np.asarray(x, dtype=float)
        order = np.argsort(x, kind="stable")
        r = np.empty(x.size)
        r[order] = np.arange(x.size, dtype=float)
        for value in np.unique(x):  # average the ranks of ties
            r[x == value] = r[x == value].mean()
        return r

    return float(np.corrcoef(ranks(a), ranks(b))[0, 1])


# --- elasticities ---------------------------------------------------------------------


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Elasticities:
    """Local sensitivities of the self-stable band at the base bicycle.

    `names` (every field but g), `values` the base values, `gradient` d(v_c - v_w)/db
    [m/s per unit of b], `elasticity` = gradient * b / (v_c - v_w) (dimensionless: the
    relative change of the band width per relative change of b), `width` [m/s].
    """

    names: tuple[str, ...] = dataclasses.field(metadata={"static": True})
    values: np.ndarray
    gradient: np.ndarray
    elasticity: np.ndarray
    width: np.ndarray

    def rows(self) -> list[dict[str, Any]]:
        return [
            {"name": n, "value": float(v), "gradient": float(d), "elasticity": float(e)}
            for n, v, d, e in zip(self.names, self.values, self.gradient, self.elasticity)
        ]


def _width(kind: type, row: Array) -> Array:
    weave, capsize = critical_speeds(as_benchmark(_unchecked(kind, list(row))))
    return capsize - weave


@functools.partial(jax.jit, static_argnums=0)
def _width_and_gradient(kind: type, row: Array) -> tuple[Array, Array]:
    return jax.value_and_grad(lambda r: _width(kind, r))(row)


def elasticities(bike: Bike) -> Elasticities:
    """Elasticities of the band width v_c - v_w with respect to every parameter but g
    (46 for a `Multibody`), from one `jax.value_and_grad` of the exact critical speeds.

    e_b = (d(v_c - v_w)/db) b / (v_c - v_w). Multibody fields the linear model does not
    see (module docstring: wheel mass centres tied to the axles, symmetry-breaking entries,
    I_yy of the wheels) have e_b = 0; at a symmetric bicycle the symmetry-breaking ones
    have zero first derivative in any model (a mirrored bicycle has the same eigenvalues).
    NaN if the base bicycle has no self-stable band.
    """
    row = _base_row(bike)
    width, gradient = (np.asarray(x) for x in _width_and_gradient(type(bike), jnp.asarray(row)))
    keep = [i for i, n in enumerate(type(bike).names()) if n != "g"]
    elasticity = gradient[keep] * row[keep] / width
    names = tuple(type(bike).names()[i] for i in keep)
    return Elasticities(names, row[keep], gradient[keep], elasticity, width)


# --- nonlinear studies (seed Figures 10-15) -------------------------------------------


def simulate_sweep(
    mb: Multibody,
    name: str,
    values: ArrayLike,
    *,
    speed: float = 5.5,
    roll_rate: float = 0.5,
    t_final: float = 5.0,
    dt: float = 1e-3,
) -> Any:
    """Nonlinear runs of variants of `mb` with `name` set to each of `values` [SI], as one
    vmapped `bikejax.simulate` (seed Figures 10-15: forward speed 5.5 m/s, initial roll
    rate 0.5 rad/s, Meijaard's signs). Returns the batched trajectory (leading axis: the
    variants); compiles once per number of variants, `t_final` [s] and `dt` [s]."""
    rows, _ = _variant_rows(mb, {name: values})
    return _simulate_rows(jnp.asarray(rows), speed, roll_rate, t_final, dt)


@functools.partial(jax.jit, static_argnames=("t_final", "dt"))
def _simulate_rows(rows: Array, speed: ArrayLike, roll_rate: ArrayLike, t_final: float, dt: float) -> Any:
    from . import simulate  # the nonlinear integrator (issue 4)

    def one(row):
        return simulate(_unchecked(Multibody, list(row)), speed, t_final, dt, roll_rate=roll_rate)

    return jax.vmap(one)(rows)


# --- tables ---------------------------------------------------------------------------


def _plain(value: Any) -> Any:
    """JSON-safe value: NaN and infinities become null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_csv(result: Sweep | InfluenceIndex | Elasticities, path: str | Path) -> None:
    """Write `result.rows()` as CSV (one row per variant or parameter; NaN as "nan")."""
    records = result.rows()
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(records[0]))
        writer.writeheader()
        writer.writerows(records)


def write_json(result: Sweep | InfluenceIndex | Elasticities, path: str | Path) -> None:
    """Write `result.rows()` as JSON (NaN as null); an InfluenceIndex also writes its
    curves: {"kappa": [...], "curves": {name: {"weave": [...], "capsize": [...]}}}."""
    payload: dict[str, Any] = {"rows": [{k: _plain(v) for k, v in r.items()} for r in result.rows()]}
    if isinstance(result, InfluenceIndex):
        payload["kappa"] = result.kappa.tolist()
        payload["curves"] = {
            n: {key: [_plain(float(x)) for x in getattr(result, key)[h]] for key in ("weave", "capsize")}
            for h, n in enumerate(result.names)
        }
    Path(path).write_text(json.dumps(payload, indent=1))
