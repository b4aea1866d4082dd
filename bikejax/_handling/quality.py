"""Handling quality of a bicycle under the compensatory rider model (Moore, Hubbard, Hess 2016).

With the rider's delta, phi' and phi loops closed (gains `rider_gains`) and phi_c the input,

    HQM(omega) = |400 / ((j w)^2 + 40 j w + 400)| |(phi' + delta / k_phidot) / phi_c (j w)| / |k_phi|,

the form of the published code (reference file `moore2016_handling.md`). Below 5 the handling is
level 1 (good), 5 to 8 level 2, above 8 level 3.

* `handling_quality(bike, speed, omega)`: the curve, its peak, the level, the gains, the closed
  loop's eigenvalues and whether it is stable.
* `peak_hqm(bike, speed)`: max over omega >= 0 of HQM, by continuous maximization (grid seeds and
  safeguarded Newton, `_rider`); its derivative holds the maximizing frequency fixed (envelope
  theorem: dHQM/domega = 0 there), and the gains' derivatives come from the implicit function
  theorem, so `jax.grad` of it is exact.
* `worst_peak_hqm(bike, speeds)`: a smooth maximum of the peaks over several speeds, for design.

Method and departures from the reference: docs/handling.md.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from .._core.batching import tree_batch_shape
from .._core.checks import is_traced, real_array, real_scalar
from .._core.precision import require_float64
from .._parameters.benchmark import Benchmark
from .._parameters.multibody import Multibody, as_benchmark
from .hqm import hqm_response
from .rider import NEUROMUSCULAR, RiderGains, closed_loop_matrix, handling_arguments, refuse_single, rider_choice

__all__ = [
    "LEVELS",
    "HandlingQuality",
    "handling_bounds",
    "handling_level",
    "handling_quality",
    "peak_hqm",
    "worst_peak_hqm",
]

Bike = Benchmark | Multibody
LEVELS = (5.0, 8.0)  # HQM below the first: level 1; up to the second: level 2; above: level 3
OMEGA = np.linspace(0.01, 40.0, 100)  # [rad/s] the published frequency grid


class HandlingQuality(NamedTuple):
    """What `handling_quality` returns (leading batch axes of bicycles and speeds).

    `omega` (n,) [rad/s]; `hqm` (..., n) |HQM(j omega)| [-]; `peak` [-] and `peak_frequency`
    [rad/s] of the continuous maximum; `level` 1, 2 or 3 (`handling_level`); `gains`
    (`RiderGains`); `eigenvalues` (..., 8) [1/s] of the whole closed loop (state phi, delta,
    phi', delta', steer torque and its rate, heading, lateral position); `stable` all of them in
    the open left half-plane. Where no gain set is admissible (`gains.admissible` False) the
    numbers are NaN, `peak` is inf, `level` 3 and `stable` False.
    """

    omega: Array
    hqm: Array
    peak: Array
    peak_frequency: Array
    level: Array
    gains: RiderGains
    eigenvalues: Array
    stable: Array


def handling_level(hqm: ArrayLike) -> Array:
    """The handling level of an HQM value: 1 below 5, 2 from 5 to 8, 3 above 8 (0 for NaN)."""
    h = real_array("handling_level", "hqm", hqm, check_values=False)
    return jnp.where(jnp.isnan(h), 0, 1 + (h >= LEVELS[0]).astype(jnp.int32) + (h > LEVELS[1]).astype(jnp.int32))


@jax.jit
def _quality(bike: Benchmark, speed: Array) -> tuple[Any, ...]:
    """Everything of `HandlingQuality` but the curve, and the roll loop's polynomials for it:
    independent of the frequencies, so a new `omega` does not recompile it."""

    def one(b, v):
        slot, gains = rider_choice(b, v)
        safe = jax.tree.map(lambda x: jnp.where(slot.valid, x, 0.0), gains)
        eigenvalues = jnp.linalg.eigvals(closed_loop_matrix(b, v, safe))
        eigenvalues = jnp.where(slot.valid, eigenvalues, jnp.nan)
        stable = slot.valid & jnp.all(jnp.real(eigenvalues) < 0)
        curve = (slot.k_delta * NEUROMUSCULAR[0] ** 2, slot.U, slot.P, slot.valid)
        return curve, slot.peak, jnp.where(slot.valid, slot.peak_frequency, jnp.nan), gains, eigenvalues, stable

    return jax.vmap(one)(bike, speed)


@jax.jit
def _curve(gain: Array, U: Array, P: Array, valid: Array, omega: Array) -> Array:
    """|HQM| of every member at `omega` (NaN where not admissible): a small program."""
    hqm = jax.vmap(hqm_response, (0, 0, 0, None))(gain, U, P, omega)
    return jnp.where(valid[:, None], hqm, jnp.nan)


def handling_quality(bike: Bike, speed: ArrayLike, omega: ArrayLike | None = None) -> HandlingQuality:
    """The handling quality metric of `bike` at `speed` [m/s] at the frequencies `omega` [rad/s]
    (default: the published grid linspace(0.01, 40, 100)), with its peak, level, the rider's
    gains and the closed loop's eigenvalues. Batched over bicycles and speeds like `rider_gains`;
    a single bicycle at a single speed without admissible gains raises ValueError. A new
    number of frequencies compiles only the small program of the curve.
    """
    caller = "handling_quality"
    flat, v, shape = handling_arguments(caller, bike, speed)
    w = real_array(caller, "omega", OMEGA if omega is None else omega, nonnegative=True).reshape(-1)
    curve, peak, peak_frequency, gains, eigenvalues, stable = _quality(flat, v)
    unflat = lambda x: x.reshape(*shape, *x.shape[1:])  # noqa: E731
    gains = jax.tree.map(unflat, gains)
    refuse_single(caller, (flat, v), shape, gains.admissible, v)
    peak = unflat(peak)
    return HandlingQuality(
        omega=w, hqm=unflat(_curve(*curve, w)), peak=peak, peak_frequency=unflat(peak_frequency),
        level=handling_level(peak), gains=gains, eigenvalues=unflat(eigenvalues), stable=unflat(stable),
    )  # fmt: skip


@jax.jit
def _peaks(bike: Benchmark, speed: Array) -> tuple[Array, Array]:
    """(peak HQM, admissible) for flattened bicycles and speeds."""

    def one(b, v):
        slot, _ = rider_choice(b, v)
        return slot.peak, slot.valid

    return jax.vmap(one)(bike, speed)


def peak_hqm(bike: Bike, speed: ArrayLike) -> Array:
    """The peak over frequency of the handling quality metric (dimensionless) at `speed` [m/s].

    A continuous maximum over omega >= 0 (not a grid), differentiable: the maximizing frequency
    is held fixed (envelope theorem) and the gains are differentiated through their roots.
    Batched like `rider_gains`; where no gain set is admissible it is +inf (zero gradient), and a
    single bicycle at a single concrete speed without one raises ValueError.
    """
    flat, v, shape = handling_arguments("peak_hqm", bike, speed)
    peak, valid = _peaks(flat, v)
    refuse_single("peak_hqm", (flat, v), shape, valid, v)
    return peak.reshape(shape)


def worst_peak_hqm(
    bike: Bike, speeds: ArrayLike | Sequence[float] = (3.0, 4.0, 5.0, 6.0, 7.0, 8.0), *, p: float = 40.0
) -> Array:
    """A smooth maximum over `speeds` [m/s] of the peaks h_i = `peak_hqm` of a single bicycle:
    the p-norm (sum h_i^p)^(1/p), between max h_i and n^(1/p) max h_i (at most 4.6 % above for
    6 speeds and p = 40). It is log-sum-exp of log h_i at temperature 1/p: smooth where the
    largest peak changes speed (the exact max has a kink there, on which gradient steps
    zigzag) and independent of the scale of h. +inf where some speed has no admissible gains.
    `p` >= 1 (a norm); `speeds` a non-empty list; `bike` one bicycle (ValueError otherwise)."""
    caller = "worst_peak_hqm"
    power = real_scalar(caller, "p", p)
    if not is_traced(power) and not float(power) >= 1:
        raise ValueError(f"{caller}: p must be >= 1 (a p-norm of the peaks), got {float(power)!r}")
    if np.size(speeds) == 0:
        raise ValueError(f"{caller}: speeds must not be empty, got {speeds!r}")
    if isinstance(bike, (Benchmark, Multibody)) and tree_batch_shape(bike) != ():
        raise ValueError(
            f"{caller}: bike must be a single bicycle (jax.vmap over a batch), got batch shape {tree_batch_shape(bike)}"
        )
    flat, v, _ = handling_arguments(caller, bike, real_array(caller, "speeds", speeds).reshape(-1), "speeds")
    h, _ = _peaks(flat, v)
    top = jax.lax.stop_gradient(jnp.max(h))
    finite = jnp.isfinite(top)
    safe = jnp.where(jnp.isfinite(h) & finite, h, 1.0) / jnp.where(finite, top, 1.0)
    return jnp.where(finite, top * jnp.sum(safe**power) ** (1.0 / power), jnp.inf)


def handling_bounds(bike: Bike, free: tuple[str, ...] = ("c", "w", "lam", "rF")) -> dict[str, tuple[float, float]]:
    """The bounds of the published optimal-handling design (Moore, Hubbard, Hess 2016) for the
    free `Benchmark` parameters among c, w, lam, rF: the wheelbase at least the x of the mass
    centre of the rear and front frames, w >= (mH xH + mB xB) / (mH + mB) [m] (the rider sits
    ahead of the rear contact), lam in (0, pi/2) and rF > 0 (the published design space: a steer axis tilted
    backwards, though `Benchmark` accepts |lam| < pi/2); trail c free. `bike` a `Benchmark` or
    `Multibody` (converted)."""
    require_float64("handling_bounds")
    if not isinstance(bike, (Benchmark, Multibody)):
        raise ValueError(f"handling_bounds: bike must be a Benchmark or a Multibody, got {type(bike).__name__}")
    b = as_benchmark(bike)
    w_min = float((np.asarray(b.mH) * b.xH + np.asarray(b.mB) * b.xB) / (b.mH + b.mB))
    table = {"w": (w_min, math.inf), "lam": (0.0, math.pi / 2), "rF": (0.0, math.inf), "c": (-math.inf, math.inf)}
    return {name: table[name] for name in free if name in table}
