"""The stability influence index (Pappalardo et al. 2021, Eqs. 54-55) and elasticities."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, Sharding
from jaxtyping import Array, ArrayLike

from .._core.precision import as_float64
from .._linear.stability import critical_speeds
from .._parameters.composed import as_linear
from ..pappalardo2021 import KAPPA, TABLE7, TABLE7_CLASSES, classify
from .runner import run_variants
from .variants import Bike, Kind, base_row, check_names, kind_of, unchecked


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class InfluenceIndex:
    """The stability influence index (Pappalardo et al. 2021, Eq. 55) of each parameter, with its curves.

    `names` (the swept fields), `kappa` (n_kappa,), `base` (n_names,) the benchmark
    values, `index` (n_names,), and per (name, kappa): `weave`, `capsize` [m/s], `valid`,
    `stable`. `values` = kappa b_h; `width` the band width (0 where none, NaN if invalid);
    `classes` Pappalardo et al.'s qualitative class of each index; `reasons` why an index
    is NaN ("" where it is not): fewer than two valid variants, or no self-stable band.
    """

    names: tuple[str, ...] = dataclasses.field(metadata={"static": True})
    kappa: np.ndarray
    base: np.ndarray
    index: np.ndarray
    weave: np.ndarray
    capsize: np.ndarray
    valid: np.ndarray
    stable: np.ndarray
    reasons: tuple[str, ...] = dataclasses.field(default=(), metadata={"static": True})

    @property
    def values(self) -> np.ndarray:
        return self.base[:, None] * self.kappa[None, :]

    @property
    def width(self) -> np.ndarray:
        return band_width(self.weave, self.capsize, self.valid, self.stable)

    @property
    def classes(self) -> tuple[str, ...]:
        return classify(self.index)

    def rows(self) -> list[dict[str, Any]]:
        """One record per parameter: index and class, ours and Pappalardo et al.'s Table 7."""
        return [
            {
                "name": n,
                "base": float(self.base[h]),
                "index": float(self.index[h]),
                "class": self.classes[h],
                "paper_index": TABLE7.get(n),
                "paper_class": TABLE7_CLASSES.get(n),
                "invalid_variants": int(np.sum(~self.valid[h])),
                "unstable_variants": int(np.sum(self.valid[h] & ~self.stable[h])),
                "reason": self.reasons[h] if self.reasons else "",
            }
            for h, n in enumerate(self.names)
        ]


def band_width(weave, capsize, valid, stable):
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
    """The stability influence index s_e of Pappalardo et al. 2021, Eq. 55 for each parameter in `names`.

    Each parameter b_h is scaled by every kappa (the others at their base values), all
    len(names) x len(kappa) variants in one batched call (see `sweep` for `sharding`,
    `chunk_size`, `progress`), and s_e^h = 1 - min(v_c - v_w) / max(v_c - v_w) over kappa.
    Default: Pappalardo et al.'s 28 parameters of Table 7 and kappa = 0.5 ... 1.5 (101 values),
    i.e. +-50% about the benchmark (Pappalardo et al. 2021 does not state its ranges). A variant
    without a self-stable band has width 0; invalid variants are ignored, and a parameter
    with fewer than two valid variants, or none with a band, gets index NaN with its reason
    in `reasons`. Parameters that do not enter the linear model give exactly 0. Raises
    ValueError for scale factors that are not finite and > 0 (kappa b_h <= 0 flips or
    removes the parameter rather than varying it).
    """
    names = tuple(names)
    mb = as_float64(mb, "influence_index: mb")
    kappa = np.atleast_1d(np.asarray(as_float64(kappa, "influence_index: kappa"), dtype=np.float64))
    if kappa.ndim != 1 or kappa.size < 2:
        raise ValueError(f"kappa must be a 1-D array of at least 2 scale factors, got shape {kappa.shape}")
    bad = kappa[~(np.isfinite(kappa) & (kappa > 0))]
    if bad.size:
        shown = ", ".join(f"{x:g}" for x in bad[:5]) + (", ..." if bad.size > 5 else "")
        raise ValueError(f"kappa: scale factors must be finite and > 0, got {shown}")
    columns = check_names(kind_of(mb), names)
    base = base_row(mb)
    rows = np.tile(base, (len(names), kappa.size, 1))
    rows[np.arange(len(names)), :, columns] = base[columns][:, None] * kappa[None, :]
    out = run_variants(
        kind_of(mb), rows.reshape(-1, base.size), None, sharding, chunk_size, progress, caller="influence_index"
    )
    shaped = {k: v.reshape(len(names), kappa.size) for k, v in out.items()}
    width = band_width(shaped["weave"], shaped["capsize"], shaped["valid"], shaped["stable"])
    n_valid = np.sum(shaped["valid"], axis=1)
    safe = np.where(shaped["valid"], width, 0.0)  # NaN-free, so that no reduction warns
    widest, narrowest = np.max(safe, axis=1), np.min(np.where(shaped["valid"], width, np.inf), axis=1)
    reasons = tuple(
        f"only {k} of {kappa.size} variants are valid bicycles (need 2)" if k < 2
        else "no valid variant has a self-stable band" if top <= 0
        else ""
        for k, top in zip(n_valid, widest)
    )  # fmt: skip
    with np.errstate(invalid="ignore", divide="ignore"):
        index = np.where([r == "" for r in reasons], 1.0 - narrowest / widest, np.nan)
    return InfluenceIndex(
        names, kappa, base[columns], index, shaped["weave"], shaped["capsize"], shaped["valid"], shaped["stable"],
        reasons,
    )  # fmt: skip


def rank_correlation(a: ArrayLike, b: ArrayLike) -> float:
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


def _width(kind: Kind, row: Array) -> Array:
    weave, capsize = critical_speeds(as_linear(unchecked(kind, list(row))))
    return capsize - weave


@functools.partial(jax.jit, static_argnums=0)
def _width_and_gradient(kind: Kind, row: Array) -> tuple[Array, Array]:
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
    row = base_row(as_float64(bike, "elasticities: bike"))
    width, gradient = (np.asarray(x) for x in _width_and_gradient(kind_of(bike), jnp.asarray(row)))
    keep = [i for i, n in enumerate(kind_of(bike).names()) if n != "g"]
    elasticity = gradient[keep] * row[keep] / width
    names = tuple(kind_of(bike).names()[i] for i in keep)
    return Elasticities(names, row[keep], gradient[keep], elasticity, width)
