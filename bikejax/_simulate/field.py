"""The integrated vector field: `reduced.derivative` with the torques, the constraint
projection after a step, and the initial state.

The state is an array `y = (x, y, yaw, lean, steer, pitch, rear_spin, front_spin,
lean_rate, steer_rate[, rear_spin_rate])` (`reduced`'s partitioned coordinates).
Torques: `roll_torque` acts between the ground and the rear frame about the roll (lean)
coordinate, `steer_torque` between the rear and front frames about the steer axis
(Meijaard's T_phi, T_delta). Each is None (zero), a number (traced: changing it does not
recompile) or a function `f(t, x)` of time [s] and `x = (roll, steer, roll_rate,
steer_rate)` returning a real scalar [N m] (static: a new function compiles anew; its
output is checked when traced).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax.numpy as jnp
from jaxtyping import Array

from .._multibody import reduced as reduced
from .._multibody.pitch import upright_pitch

__all__ = ["Drive", "initial_state", "observed", "project", "vector_field"]

Mode = reduced.Mode  # "driven" or "coast"

NEWTON = 2  # Newton iterations of the pitch per projection (quadratic from a close guess)
PROJECTION_TOL = 1e-9  # [m] front contact height before the last Newton iteration


class Drive(NamedTuple):
    """What the vector field needs besides the state (traced values and static specs)."""

    rig: reduced.Rig
    spin_rate: Array  # [rad/s] rear-wheel spin relative to the frame (held in mode "driven")
    torques: Array  # (2,) constant roll and steer torques [N m] where the specs say "constant"
    mode: str
    roll_torque: Any  # "constant" or f(t, x)
    steer_torque: Any


def observed(y: Array) -> Array:
    """`x = (roll, steer, roll_rate, steer_rate)`: what torque functions see."""
    return jnp.stack([y[reduced.LEAN], y[reduced.STEER], y[reduced.LEAN_RATE], y[reduced.STEER_RATE]])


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


def vector_field(drive: Drive) -> Callable[[Array, Array], Array]:
    """f(t, y) = y' (an array) of the equations of motion (`reduced.derivative`)."""

    def rhs(t: Array, y: Array) -> Array:
        x = observed(y)
        tau = (
            torque_value("roll_torque", drive.roll_torque, drive.torques[0], t, x),
            torque_value("steer_torque", drive.steer_torque, drive.torques[1], t, x),
        )
        return reduced.derivative(drive.rig, tuple(y[i] for i in range(y.shape[0])), drive.spin_rate, tau, drive.mode)

    return rhs


def project(drive: Drive, t: Array, y: Array) -> tuple[Array, Array]:
    """(y on the constraint manifold, |h| [m] before the last Newton iteration): the pitch
    by `NEWTON` Newton iterations on the front contact height from its integrated value,
    and in mode "driven" the rear wheel angle reset to `spin_rate t`."""
    pitch, gap = reduced.solve_pitch(drive.rig, y[reduced.LEAN], y[reduced.STEER], y[reduced.PITCH], NEWTON)
    y = y.at[reduced.PITCH].set(pitch)
    if drive.mode == "driven":
        y = y.at[reduced.REAR_SPIN].set(drive.spin_rate * t)
    return y, gap


def initial_state(r: reduced.Rig, roll, steer, roll_rate, steer_rate, spin_rate, mode: Mode) -> Array:
    """The state at t = 0: positions, yaw and wheel angles zero, the pitch solved from
    upright (`_multibody.pitch.upright_pitch`)."""
    zero = jnp.zeros((), jnp.float64)
    pitch, _ = upright_pitch(r, roll, steer)
    rates = (roll_rate, steer_rate, spin_rate)[: reduced.state_size(mode) - 8]
    return jnp.stack(jnp.broadcast_arrays(zero, zero, zero, roll, steer, pitch, zero, zero, *rates)).astype(jnp.float64)
