<<<<<<< HEAD
"""Batched sweeps: the critical speeds of many variants of one bicycle in one jitted vmap.
Conventions, validity and the influence index: `docs/studies.md`.
=======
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
* The inertia tolerances (the triangle inequality, a zero principal moment) are not
  required (the seed's sweeps break the triangle inequality, e.g. I_zz4 = 0.42 kg m^2 in
  Figure 14).

Validity (`valid`): the class's validity rules (`Multibody.validity`, `Benchmark.validity`,
`bikejax/_parameters/validity.py`), the same the constructors check, as a traced flag:
finite values; radii, wheelbase, g and the masses > 0; the steer axis tilt in
(-pi/2, pi/2), and for a `Multibody` cos(beta - epsilon) > 0 (then the geometry closes,
seed Eq. 13, with L_r and L_f of either sign); no negative principal moment of inertia.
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
>>>>>>> params
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, Sharding
from jaxtyping import ArrayLike

from .runner import run_variants
from .variants import Bike, variant_rows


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
    rows, swept = variant_rows(bike, changes)
    out = run_variants(type(bike), rows, speeds, sharding, chunk_size, progress)
    grid_speeds = None if speeds is None else np.atleast_1d(np.asarray(speeds, dtype=np.float64))
    return Sweep(swept, out["weave"], out["capsize"], out["valid"], out["stable"], grid_speeds, out.get("eigenvalues"))
