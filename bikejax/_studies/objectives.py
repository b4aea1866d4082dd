"""Differentiable design objectives: pure functions of a bicycle (`Benchmark` or
`Multibody`; a `Multibody` is converted exactly with `to_benchmark` for the linear ones)
returning a float64 scalar, so `jax.grad` works on them:

* `band_width(bike)`: width of the self-stable speed band, v_c - v_w [m/s]; defined and
  finite everywhere (where there is no band: minus the `stability_margin` [1/s]).
* `weave_speed(bike)`: the weave speed [m/s] (capped); `weave_speed_error(bike, target)`
  its squared distance to a target [m^2/s^2], e.g. "self-stable from 3 m/s".
* `weave_damping(bike, speed)`: decay rate -Re(lambda_weave) of the weave at a speed [1/s].
* `roll_steer_gain(bike, speed, frequency)`: |H(i omega)| of roll per steer torque
  [rad/(N m)], the handling transfer of the linear model.
* `peak_roll(bike, simulate)`: the largest |roll| [rad] of a run of any simulate-like
  callable (the nonlinear integrator, `bikejax.simulate`, adapted by a lambda).
* by name (`named_objective`, the command line): these, the handling objectives of the
  rider model (`peak_hqm`, `worst_peak_hqm`) and the largest roll of a stable steady turn:
  "largest-stable-roll" that of the tongue (the component of the region of stable turns that
  grows from the upright self-stable band, `turn_region(...).largest_roll`: compiled, its
  derivative exact), "largest-stable-roll-all" that of the whole set of stable turns, every
  component on both steer branches (`overall_largest_roll`: the map runs on the host, about
  10 s an evaluation; its derivative implicit where the maximum sits on a smooth curve).

`optimize` (module `optimize`) optimizes any of them.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, Protocol

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .._handling.quality import peak_hqm, worst_peak_hqm
from .._linear.stability import critical_speeds, eigenvalues, linear_model
from .._parameters.benchmark import Benchmark
from .._parameters.composed import Bicycle, as_linear
from .._parameters.multibody import Multibody
from .._turns.region import overall_largest_roll, turn_region

__all__ = [
    "OBJECTIVES",
    "Bike",
    "Objective",
    "band_width",
    "named_objective",
    "peak_roll",
    "roll_steer_gain",
    "stability_margin",
    "weave_damping",
    "weave_speed",
    "weave_speed_error",
]

Bike = Benchmark | Multibody | Bicycle
Scalar = Float[Array, ""]


class Objective(Protocol):
    """A differentiable function of a bicycle returning a scalar (float64)."""

    def __call__(self, bike: Any, /) -> Scalar: ...


def _capped(speed: Array, v_max: ArrayLike) -> Array:
    """min(speed, v_max), with NaN (no such speed) read as v_max; finite gradients."""
    return jnp.where(jnp.isnan(speed), v_max, jnp.minimum(jnp.where(jnp.isnan(speed), 0.0, speed), v_max))


def weave_speed(bike: Bike, *, v_max: ArrayLike = 10.0) -> Scalar:
    """The weave speed v_w [m/s] (`critical_speeds(...).weave`), capped at `v_max`.

    Where the weave never turns stable (NaN from `critical_speeds`) this returns `v_max`
    with a zero gradient, so it is defined and finite everywhere.
    """
    return _capped(critical_speeds(as_linear(bike)).weave, v_max)


def weave_speed_error(bike: Bike, target: ArrayLike = 3.0, *, v_max: ArrayLike = 10.0) -> Scalar:
    """(v_w - target)^2 [m^2/s^2], with v_w = `weave_speed(bike, v_max=v_max)`: minimize it
    to make a bicycle self-stable from `target` [m/s] (a cargo or child's bicycle)."""
    return (weave_speed(bike, v_max=v_max) - target) ** 2


def stability_margin(bike: Bike, *, v_max: ArrayLike = 10.0, n: int = 401) -> Scalar:
    """min over speeds v in [0, v_max] of max Re(lambda(v)) [1/s]: < 0 where some speed is
    self-stable, > 0 (how far from stable the least unstable speed is) where none is.

    Evaluated on a grid of `n` speeds, then on `n` speeds across the two cells around the
    grid minimum (resolution v_max / (n - 1)^2 / 2). Its gradient is the gradient at the
    minimizing grid speed (which itself is held fixed).
    """
    bench = as_linear(bike)
    cell = v_max / (n - 1)

    def largest_real_part(speeds: Array) -> Array:
        return jnp.max(jnp.real(eigenvalues(bench, speeds)), axis=-1)

    coarse = jnp.linspace(0.0, 1.0, n) * v_max
    centre = jax.lax.stop_gradient(coarse[jnp.argmin(largest_real_part(coarse))])
    fine = jnp.clip(centre + jnp.linspace(-1.0, 1.0, n) * cell, 0.0, v_max)
    return jnp.min(largest_real_part(fine))


def band_width(bike: Bike, *, v_max: ArrayLike = 10.0) -> Scalar:
    """Width of the self-stable speed band: min(v_c, v_max) - v_w [m/s], or, where no speed
    up to v_max is self-stable, -stability_margin(bike) [1/s] (<= 0).

    v_w, v_c are `critical_speeds(bike)`; a capsize speed that does not exist (capsize stable
    above v_w) counts as v_max. "No band" means v_w is NaN (the weave never turns stable) or
    >= v_max. Both pieces are zero where the band closes, so the value is continuous there
    up to the resolution of `stability_margin` (2.5e-4 m/s), it is never NaN, and its
    gradient is finite everywhere; the gradient (and the unit) changes at the edge. Maximize
    it: the negative piece pulls a bicycle without a band towards having one.
    """
    bench = as_linear(bike)
    weave, capsize = critical_speeds(bench)
    has_band = jnp.isfinite(weave) & (weave < v_max)
    width = _capped(capsize, v_max) - jnp.where(has_band, weave, 0.0)
    # the eigenvalue grid of the margin only where there is no band (both under vmap)
    no_band = lambda b: -stability_margin(b, v_max=v_max)  # noqa: E731
    return jax.lax.cond(has_band, lambda _: width, no_band, bench)


def weave_damping(bike: Bike, speed: ArrayLike) -> Scalar:
    """Decay rate of the weave at `speed` [m/s]: -Re(lambda_weave) [1/s], positive when the
    weave is damped (column 0 of `eigenvalues`, see `bikejax.MODES`). Maximize it."""
    return -jnp.real(eigenvalues(as_linear(bike), jnp.reshape(jnp.asarray(speed, jnp.float64), (1,)))[0, 0])


def roll_steer_gain(bike: Bike, speed: ArrayLike, frequency: ArrayLike = 0.0) -> Scalar:
    """|H(i omega)| [rad/(N m)]: amplitude of roll per unit steer torque at `speed` [m/s]
    and angular frequency `frequency` = omega [rad/s] (0: the static gain).

    H(s) = [(M s^2 + v C1 s + g K0 + v^2 K2)^-1]_(roll, steer) = -A_12(s) / det A(s) of the
    linear model, roll and steer torque both positive to the right. Infinite where det A = 0
    (a steady turn at the capsize speed for omega = 0, an undamped mode at omega).
    """
    M, C1, K0, K2, g = linear_model(as_linear(bike))
    v = jnp.asarray(speed, dtype=jnp.float64)
    s = 1j * jnp.asarray(frequency, dtype=jnp.float64)
    a = M * s**2 + v * C1 * s + g * K0 + v**2 * K2
    det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    return jnp.abs(a[0, 1]) / jnp.abs(det)


def peak_roll(bike: Bike, simulate: Callable[[Bike], ArrayLike]) -> Scalar:
    """max |roll| [rad] over a run: `simulate(bike)` returns the roll angles of a
    trajectory (any array; e.g. `lambda mb: bikejax.simulate(mb, 5.0, 3.0,
    solver=bikejax.RK4(dt=0.01), roll_rate=0.5).roll`, after a lateral push as the initial
    roll rate). Differentiable when `simulate` is (fixed-step RK4, a `lax.scan`, is in reverse mode)."""
    return jnp.max(jnp.abs(jnp.asarray(simulate(bike))))


OBJECTIVES: dict[str, str] = {
    "band-width": "maximize band_width, v_c - v_w [m/s]",
    "weave-speed": "minimize weave_speed_error, (v_w - target)^2 [m^2/s^2]",
    "weave-damping": "maximize weave_damping at speed, -Re(lambda_weave) [1/s]",
    "roll-gain": "maximize roll_steer_gain at speed and frequency, |roll / steer torque| [rad/(N m)]",
    "handling": "minimize peak_hqm at speed, the peak handling quality metric of the rider model [-]",
    "handling-range": "minimize worst_peak_hqm, a smooth max of peak_hqm over 3-8 m/s [-]",
    "largest-stable-roll": "maximize the largest roll of a stable steady turn of the tongue from upright, coasting "
    "(turn_region(...).largest_roll) [rad]",
    "largest-stable-roll-all": "maximize the largest roll of any stable steady turn up to 20 m/s (the map's "
    "speed edge), every component, coasting (overall_largest_roll) [rad]",
}
"""The objectives by name (command line), each with its default sense."""


@functools.cache  # the same function for the same arguments: a compiled step is reused
def named_objective(
    name: str, *, speed: float = 5.0, frequency: float = 0.0, target: float = 3.0
) -> tuple[Objective, bool]:
    """(objective, maximize) for a name of `OBJECTIVES`; `speed` [m/s] and `frequency`
    [rad/s] parameterize weave-damping, roll-gain and handling, `target` [m/s] weave-speed."""
    table: dict[str, tuple[Objective, bool]] = {
        "band-width": (band_width, True),
        "weave-speed": (lambda bike: weave_speed_error(bike, target), False),
        "weave-damping": (lambda bike: weave_damping(bike, speed), True),
        "roll-gain": (lambda bike: roll_steer_gain(bike, speed, frequency), True),
        "handling": (lambda bike: peak_hqm(bike, speed), False),
        "handling-range": (worst_peak_hqm, False),
        "largest-stable-roll": (lambda bike: turn_region(bike, whole=False).largest_roll, True),
        "largest-stable-roll-all": (overall_largest_roll, True),
    }
    if name not in table:
        raise ValueError(f"unknown objective {name!r}; known: {', '.join(OBJECTIVES)}")
    return table[name]
