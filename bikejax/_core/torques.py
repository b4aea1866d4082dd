"""Applied torques as the integrators take them: None (zero), a number (traced: changing it
does not recompile) or a function `f(t, x)` of time [s] and `x = (roll, steer, roll_rate,
steer_rate)` returning a real scalar [N m] (static: a new function compiles anew; its
output is checked when traced). Used by the multibody runs and the linear model's."""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
from jaxtyping import Array

from .checks import real_scalar

__all__ = ["CONTROL_STATE", "Torque", "torque_spec", "torque_value"]

CONTROL_STATE: tuple[str, ...] = ("roll", "steer", "roll_rate", "steer_rate", "heading", "forward", "lateral", "speed")
"""The bicycle's state as a controller sees it in a nonlinear run: roll, steer [rad] and their
rates [rad/s] (the `x` of the torque functions), the heading [rad] (rear frame yaw), the rear
contact's forward and lateral position [m] and the forward speed [m/s] (R_r times the rear
wheel's spin rate); Meijaard's conventions, angles and lateral position positive to the right."""

Torque = float | Any | None


def torque_spec(caller: str, name: str, torque: Any) -> tuple[Any, Array]:
    """(static spec, traced value): "constant" with its value, or the function with 0."""
    if callable(torque):
        return torque, jnp.zeros((), jnp.float64)
    if torque is None:
        return "constant", jnp.zeros((), jnp.float64)
    if isinstance(torque, (str, bytes)):
        raise ValueError(f"{caller}: {name} must be None, a number or a function f(t, x), got {torque!r}")
    return "constant", real_scalar(caller, name, torque)


def torque_value(name: str, spec: Any, value: Array, t: Array, x: Array) -> Array:
    """A torque [N m]: `spec` "constant" (the traced `value`) or f(t, x), whose output is
    checked here, at trace time: a real scalar (a number or a 0-d array)."""
    if not callable(spec):
        return value
    out = spec(t, x)
    if isinstance(out, (str, bytes)) or out is None:
        raise TypeError(f"{name}: the torque function must return a real scalar [N m], got {out!r}")
    try:
        array = jnp.asarray(out)
    except TypeError:
        raise TypeError(f"{name}: the torque function must return a real scalar [N m], got {out!r}") from None
    if array.shape != ():
        raise ValueError(f"{name}: the torque function must return a scalar, got shape {array.shape}")
    if not (jnp.issubdtype(array.dtype, jnp.floating) or jnp.issubdtype(array.dtype, jnp.integer)):
        raise TypeError(f"{name}: the torque function must return a real number, got dtype {array.dtype}")
    return array.astype(jnp.float64)
