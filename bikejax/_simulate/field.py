"""The integrated vector field: `reduced.derivative` with the torques, the constraint
projection after a step, and the initial state.

The state is an array `y = (x, y, yaw, lean, steer, pitch, rear_spin, front_spin,
lean_rate, steer_rate[, rear_spin_rate][, rider_lean, rider_lean_rate])` (`reduced`'s
partitioned coordinates; the rider's lean with a leaning rider, `reduced.Upper`), with
slipping tyres followed by `reduced.SLIP_STATES` (the layout of `reduced`'s docstring, "State").
Torques (`bikejax/_core/torques.py`): `roll_torque` acts between the ground and the rear frame about the roll (lean)
coordinate, `steer_torque` between the rear and front frames about the steer axis
(Meijaard's T_phi, T_delta), `lean_torque` between the rear frame and the rider's upper body
about the lean axis (T_theta, positive leaning the upper body to the right).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax.numpy as jnp
from jaxtyping import Array

from .._core.checks import Mode
from .._core.torques import torque_value
from .._multibody import reduced as reduced
from .._multibody.composed import SteerTerms
from .._multibody.pitch import upright_pitch

__all__ = [
    "Drive",
    "applied_torques",
    "control_state",
    "initial_state",
    "observed",
    "project",
    "state_size",
    "vector_field",
]


NEWTON = 2  # Newton iterations of the pitch per projection (quadratic from a close guess)
PROJECTION_TOL = 1e-9  # [m] front contact height before the last Newton iteration


class Drive(NamedTuple):
    """What the vector field needs besides the state (traced values and static specs)."""

    rig: reduced.Rig
    spin_rate: Array  # [rad/s] rear-wheel spin relative to the frame (held in mode "driven")
    torques: Array  # (2,) constant roll and steer torques [N m] where the specs say "constant"
    mode: Mode
    roll_torque: Any  # "constant" or f(t, x)
    steer_torque: Any
    controller: Any = None  # a bound controller (`bikejax/_control/controllers.py`): its states follow the bicycle's
    arms: SteerTerms | None = None  # the parts' steer stiffness and damping (`_multibody/composed.py`)
    lean_torque: Any = "constant"  # the rider's lean torque: "constant" (`lean_value`) or f(t, x)
    lean_value: Array | float = 0.0  # [N m]


def state_size(drive: Drive) -> int:
    """The bicycle's state's length (`reduced.state_size`; the controller's states follow)."""
    return reduced.state_size(drive.mode, drive.rig.upper is not None, reduced.slipping(drive.rig))


def observed(y: Array, rider: bool = False, slip: bool = False) -> Array:
    """`x = (roll, steer, roll_rate, steer_rate)`, with a leaning rider (`rider`: the
    bicycle's state y ends in its lean and lean rate, before slipping tyres' states with
    `slip`) `(..., lean, lean_rate)`: what torque functions see."""
    x = [y[reduced.LEAN], y[reduced.STEER], y[reduced.LEAN_RATE], y[reduced.STEER_RATE]]
    if rider:
        n = y.shape[0] - (len(reduced.SLIP_STATES) if slip else 0)
        x += [y[n - 2], y[n - 1]]
    return jnp.stack(x)


def control_state(drive: Drive, y: Array) -> Array:
    """The bicycle's state as a controller sees it (`CONTROL_STATE`, Meijaard's conventions)."""
    spin = y[reduced.REAR_SPIN_RATE] if drive.mode == "coast" else drive.spin_rate
    return jnp.stack(
        [*observed(y), -y[reduced.YAW], y[reduced.X], -y[reduced.Y], drive.rig.radii[0] * spin * jnp.ones(())]
    )


def applied_torques(drive: Drive, t: Array, y: Array) -> tuple[Array, ...]:
    """The roll and steer torques [N m] at (t, y), y the bicycle's state: the run's torques
    and the parts' steer terms (a controller's apart), with a leaning rider its lean torque."""
    rider = drive.rig.upper is not None
    x = observed(y, rider, reduced.slipping(drive.rig))
    roll = torque_value("roll_torque", drive.roll_torque, drive.torques[0], t, x)
    steer = torque_value("steer_torque", drive.steer_torque, drive.torques[1], t, x)
    if drive.arms is not None:
        steer = steer + drive.arms.torque(x[1], x[3])
    if not rider:
        return roll, steer
    return roll, steer, torque_value("lean_torque", drive.lean_torque, jnp.asarray(drive.lean_value), t, x)


def vector_field(drive: Drive) -> Callable[[Array, Array], Array]:
    """f(t, y) = y' (an array) of the equations of motion (`reduced.derivative`), with a
    controller's state rates after the bicycle's and its torques added to the others."""
    n = state_size(drive)

    def rhs(t: Array, y: Array) -> Array:
        tau = applied_torques(drive, t, y[:n])
        rates = y[n:]
        if drive.controller is not None:
            state, z = control_state(drive, y), y[n:]
            roll_c, steer_c = drive.controller.torques(t, state, z)
            tau = (tau[0] + roll_c, tau[1] + steer_c, *tau[2:])
            rates = jnp.asarray(drive.controller.rates(t, state, z), jnp.float64).reshape(z.shape)
        q = tuple(y[i] for i in range(n))
        return jnp.concatenate([reduced.derivative(drive.rig, q, drive.spin_rate, tau, drive.mode), rates])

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


def initial_state(
    r: reduced.Rig, roll, steer, roll_rate, steer_rate, spin_rate, mode: Mode, lean=0.0, lean_rate=0.0
) -> Array:
    """The state at t = 0: positions, yaw and wheel angles zero, the pitch solved from
    upright (`_multibody.pitch.upright_pitch`); a leaning rider's `lean` [rad] and
    `lean_rate` [rad/s] next (ignored without one); slipping tyres start with no slip
    velocity and no lateral load."""
    zero = jnp.zeros((), jnp.float64)
    pitch, _ = upright_pitch(r, roll, steer)
    rates = (roll_rate, steer_rate, spin_rate)[: reduced.state_size(mode) - 8]
    rider = (lean, lean_rate) if r.upper is not None else ()
    tyres = (zero,) * len(reduced.SLIP_STATES) if reduced.slipping(r) else ()
    values = (zero, zero, zero, roll, steer, pitch, zero, zero, *rates, *rider, *tyres)
    return jnp.stack(jnp.broadcast_arrays(*values)).astype(jnp.float64)
