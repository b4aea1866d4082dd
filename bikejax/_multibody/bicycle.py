"""The Whipple-Carvallo bicycle as a constrained four-body system (Pappalardo et al. 2021, Section 2).

Bodies (Pappalardo et al. 2021, Fig. 1): 1 rear wheel, 2 rear frame with rider, 3 front frame (fork and
handlebar), 4 front wheel; inertial data from a `Multibody` (see `_multibody_parameters`).

Coordinates: `q` has 24 entries, `q[6i:6i+6] = (X, Y, Z, yaw, lean, pitch)` of body i+1:
its mass centre in Pappalardo et al.'s global axes (X forward, Y left, Z up, ground Z = 0) and
Z-X-Y rotation angles with attitude `Rz(yaw) Rx(lean) Ry(pitch) A0_i` (`_multibody`). All
four bodies have their Y axis along the axles, so the wheels spin in their pitch angle and
the only singularity is a wheel lying flat (|lean| = 90 degrees); yaw is unbounded, so the
model works at any heading (departure from Pappalardo et al.'s X-Y-Z angles, which lock at 90
degrees heading). Forward rolling has a positive wheel pitch rate. The reference
configuration (Pappalardo et al. 2021, Table 1 with r_B added to R_2, R_3, R_4, which the table omits) has
all angles zero and the mass centres at the `Multibody` positions.

Constraints, in the order of Pappalardo et al.'s Eqs. 38 and 43:

* C1 rear contact: height of the rear wheel's lowest rim point is zero (replaces Eq. 31,
  exact at any attitude).
* C2 drive, mode "driven" only: pitch_1 - pitch_2 = spin_rate t, the rear wheel's rotation
  relative to the rear frame (Eq. 32 constrains the absolute wheel angle instead; both agree
  to first order about straight running).
* C3 revolute rear frame - rear wheel at the rear axle B (Eq. 33 with the bodies of Table 2
  swapped so that the normals belong to the frame and the wheel's spin does not enter).
* C4 revolute rear frame - front frame at C about the steer axis (Eq. 33, as Table 2).
* C5 revolute front frame - front wheel at the front axle E (Eq. 33; Pappalardo et al.'s Eq. 36
  omits the fork offset: u_3(E) = (b_f, H_f - c_f, 0) when beta = epsilon).
* C6 front contact height (replaces Eq. 37).
* D1, D2 rear and front no-slip: global X and Y velocity of the wheel's material point at
  the contact (Eqs. 39-42 generalized to any attitude).

So 18 holonomic (17 in mode "coast") and 4 nonholonomic constraints, 24 - 22 = 2 degrees
of freedom of velocity when driven (roll and steer rates), 3 when coasting.

Functions for an integrator on the index-1 form `[[M, A^T], [A, 0]] [qdd; nu] =
[Q_b; gamma]` with projection onto the constraints; all are pure, take `mb` first, accept
traced inputs and use `mode` ("driven" or "coast") as a static option:

* `reference_state(mb, speed)` -> (q, qdot) of upright straight running at `speed` [m/s].
* `state(mb, yaw=, roll=, steer=, roll_rate=, steer_rate=, rear_spin_rate=, ...)` -> (q, qdot)
  consistent with every constraint (rear frame pitch by Newton iteration).
* `mass_matrix(mb, q)` (24, 24), block diagonal; `applied_forces(mb, q, qdot)` = Q_b
  (gravity plus quadratic velocity vector).
* `holonomic_residual(mb, q, t, mode=, spin_rate=)` C(q, t); `velocity_constraint_matrix(mb,
  q, mode=)` A = [C_q; D]; `velocity_constraint_residual(mb, q, qdot, t, mode=, spin_rate=)`
  = A qdot + C_t; `constraint_acceleration_term(mb, q, qdot, mode=)` gamma = -(dA/dt) qdot.
* `accelerations(mb, q, qdot, mode=)` -> (qdd, nu).
* `roll_steer(mb, q)` (roll, steer) in Meijaard's convention; `energy(mb, q, qdot)` T + U.

Conventions for roll and steer (Pappalardo et al. 2021, Eqs. 48-53, which give the same angles with steer of
opposite sign and unsigned arctangents): roll is the lean angle of the rear frame (positive
to the right: Meijaard's roll exactly, since Meijaard's axes are ours rotated by pi about
X); steer is the rotation angle of the front frame relative to the rear frame about the
downward steer axis (positive: front wheel turns right), from the relative rotation matrix,
smooth for any angle.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._core import rotations
from .._core.checks import Mode, check_mode
from .._core.deprecations import Deprecation, warn_deprecated
from .._parameters.multibody import (
    Multibody,
    inertia_tensors,
    joint_points,
    mass_centres,
    reference_orientations,
)
from .._parameters.parameter_set import Value
from . import bodies as mbd
from . import reduced as reduced
from .pitch import upright_pitch

__all__ = [
    "accelerations",
    "applied_forces",
    "constraint_acceleration_term",
    "energy",
    "holonomic_residual",
    "mass_matrix",
    "reference_state",
    "roll_steer",
    "state",
    "velocity_constraint_matrix",
    "velocity_constraint_residual",
]

Vector24 = Float[Array, "24"]
Vector2 = Float[Array, "2"]

ITERATIONS_DEPRECATION = Deprecation(
    old="bicycle.state(..., iterations=)",
    new="leave it out: the pitch is solved by the one rule of `_multibody.pitch.upright_pitch`",
    since="2026-12-17, 0.2.0",
    removed_in="0.3.0",
)

_EX, _EY, _EZ = np.eye(3)
_UP = _EZ
_HORIZONTAL = np.stack([_EX, _EY])
_ZERO3 = np.zeros(3)


class Parts(NamedTuple):
    """The bicycle's bodies and joint data in body axes (derived from a Multibody)."""

    bodies: mbd.RigidBody  # the four bodies stacked (leading axis 4)
    radii: Array  # (R_r, R_f)
    crowns: Array  # toroidal crown radii (t_R, t_F), zero for knife edges
    joints: tuple[Array, ...]  # the three revolute joints stacked (see _holonomic)
    steer_axis: Array  # steer axis (down) in global axes, reference configuration


# Revolute joints C3, C4, C5: (body i with the normals, body j with the axis) (Pappalardo et al. 2021, Table 2).
_JOINT_I, _JOINT_J = np.array([1, 1, 2]), np.array([0, 2, 3])
_WHEELS = np.array([0, 3])


def parts(mb: Multibody, crowns: ArrayLike | tuple[float, float] = (0.0, 0.0)) -> Parts:
    """The bodies and joints of `mb`, with the wheels' toroidal `crowns` (t_R, t_F) [m]."""
    axes = reference_orientations(mb.beta, mb.epsilon)
    centres = mass_centres(mb)
    masses = jnp.stack([jnp.asarray(m, jnp.float64) for m in (mb.m_1, mb.m_2, mb.m_3, mb.m_4)])
    b, c, e = joint_points(mb)
    gamma = mb.epsilon - mb.beta  # the steer axis in body-2 axes is (sin gamma, -cos gamma, 0)
    wheel_normals = jnp.stack([_EX, _EY])
    steer_normals = jnp.stack([jnp.stack([jnp.cos(gamma), jnp.sin(gamma), 0.0]), _EZ])
    local_i = jnp.stack([axes[1].T @ (b - centres[1]), axes[1].T @ (c - centres[1]), axes[2].T @ (e - centres[2])])
    local_j = jnp.stack([_ZERO3, axes[2].T @ (c - centres[2]), _ZERO3])  # wheel centres at mass centres
    return Parts(
        bodies=mbd.RigidBody(masses, inertia_tensors(mb), axes),
        radii=jnp.stack([jnp.asarray(mb.R_r, jnp.float64), jnp.asarray(mb.R_f, jnp.float64)]),
        crowns=jnp.asarray(crowns, jnp.float64),
        joints=(local_i, jnp.stack([wheel_normals, steer_normals, wheel_normals]), local_j, jnp.stack([_EZ, _EX, _EZ])),
        steer_axis=jnp.stack([jnp.sin(mb.epsilon), 0.0, -jnp.cos(mb.epsilon)]),
    )


def body(p: Parts, index) -> mbd.RigidBody:
    return jax.tree.map(lambda x: x[index], p.bodies)


def _holonomic(p: Parts, q: Vector24, drive_angle: ArrayLike | None) -> Array:
    """C(q) in the order of Pappalardo et al. 2021, Eq. 38; the drive row C2 only when `drive_angle` is given.

    The two wheel contacts and the three joints are each evaluated by one `vmap`."""
    qs = q.reshape(4, 6)
    height = jax.vmap(mbd.disc_height, in_axes=(0, 0, None, 0, None, 0))
    contacts = height(body(p, _WHEELS), qs[_WHEELS], jnp.asarray(_EZ), p.radii, jnp.asarray(_UP), p.crowns)
    local_i, normals_i, local_j, axis_j = p.joints
    joints = jax.vmap(mbd.revolute)(
        body(p, _JOINT_I), qs[_JOINT_I], local_i, normals_i, body(p, _JOINT_J), qs[_JOINT_J], local_j, axis_j
    )
    drive = [] if drive_angle is None else [mbd.prescribed_rotation(qs[0], qs[1], drive_angle)[None]]
    return jnp.concatenate([contacts[:1], *drive, joints.reshape(15), contacts[1:]])


def _nonholonomic(p: Parts, q: Vector24, qdot: Vector24) -> Array:
    """D(q) qdot (Pappalardo et al. 2021, Eq. 43): X, Y slip velocities of the rear, then the front contact."""
    slip = jax.vmap(mbd.disc_slip, in_axes=(0, 0, 0, None, 0, None, 0))
    wheels = body(p, _WHEELS)
    axle, horizontal = jnp.asarray(_EZ), jnp.asarray(_HORIZONTAL)
    qs, vs = q.reshape(4, 6)[_WHEELS], qdot.reshape(4, 6)[_WHEELS]
    return slip(wheels, qs, vs, axle, p.radii, horizontal, p.crowns).reshape(4)


def constraint_functions(p: Parts, mode: Mode) -> tuple[mbd.Holonomic, mbd.Nonholonomic]:
    """(holonomic(q), nonholonomic(q, qdot)) at t = 0 for the assembly helpers."""
    check_mode("bicycle", mode)
    drive = 0.0 if mode == "driven" else None
    return (lambda q: _holonomic(p, q, drive)), (lambda q, qdot: _nonholonomic(p, q, qdot))


def mass_blocks(p: Parts, q: Vector24) -> Float[Array, "4 6 6"]:
    return jax.vmap(mbd.mass_matrix)(p.bodies, q.reshape(4, 6))


def parts_applied_forces(p: Parts, q: Vector24, qdot: Vector24, g: Value) -> Vector24:
    """`applied_forces` from the bodies already derived (`parts`), gravity g [m/s^2]."""
    gravity = jnp.stack([0.0, 0.0, -g])

    def body_forces(body, qi, vi):
        return mbd.quadratic_velocity(body, qi, vi) + mbd.gravity_force(body, qi, gravity)

    return jax.vmap(body_forces)(p.bodies, q.reshape(4, 6), qdot.reshape(4, 6)).reshape(24)


def mass_matrix(mb: Multibody, q: Vector24) -> Float[Array, "24 24"]:
    """System mass matrix (Pappalardo et al. 2021, Eq. 28) [kg, kg m, kg m^2], block diagonal, by autodiff."""
    return mbd.block_diagonal(mass_blocks(parts(mb), q))


def applied_forces(mb: Multibody, q: Vector24, qdot: Vector24) -> Vector24:
    """Q_b = Q_v + Q_e (Pappalardo et al. 2021, Eq. 26): quadratic velocity vector plus gravity (-Z, mb.g)."""
    return parts_applied_forces(parts(mb), q, qdot, mb.g)


def energy(mb: Multibody, q: Vector24, qdot: Vector24) -> Array:
    """Total energy T + U [J], U = sum m_i g Z_i (Pappalardo et al. 2021, Eq. 27)."""
    return parts_energy(parts(mb), mb.g, q, qdot)


def parts_energy(p: Parts, g: ArrayLike, q: Vector24, qdot: Vector24) -> Array:
    """`energy` from the bodies already derived (`parts`), gravity g [m/s^2]."""
    gravity = jnp.stack([0.0, 0.0, -jnp.asarray(g, jnp.float64)])

    def body_energy(body, qi, vi):
        return mbd.kinetic_energy(body, qi, vi) + mbd.potential_energy(body, qi, gravity)

    return jnp.sum(jax.vmap(body_energy)(p.bodies, q.reshape(4, 6), qdot.reshape(4, 6)))


def holonomic_residual(
    mb: Multibody, q: Vector24, t: ArrayLike = 0.0, *, mode: Mode = "coast", spin_rate: ArrayLike = 0.0
) -> Array:
    """C(q, t) [m and rad]: 18 entries when `mode="driven"` (rear wheel spinning relative to
    the rear frame at `spin_rate` [rad/s] from angle 0 at t = 0), 17 when coasting."""
    return parts_holonomic_residual(parts(mb), q, t, mode=mode, spin_rate=spin_rate)


def parts_holonomic_residual(
    p: Parts, q: Vector24, t: ArrayLike = 0.0, *, mode: Mode = "coast", spin_rate: ArrayLike = 0.0
) -> Array:
    """`holonomic_residual` from the bodies already derived (`parts`)."""
    check_mode("bicycle", mode)
    return _holonomic(p, q, spin_rate * t if mode == "driven" else None)


def velocity_constraint_matrix(mb: Multibody, q: Vector24, *, mode: Mode = "coast") -> Array:
    """A = [C_q; D] (22 x 24 driven, 21 x 24 coasting), both blocks by `jax.jacfwd`."""
    holonomic, nonholonomic = constraint_functions(parts(mb), mode)
    return mbd.velocity_constraint_matrix(holonomic, nonholonomic, q)


def velocity_constraint_residual(
    mb: Multibody,
    q: Vector24,
    qdot: Vector24,
    t: ArrayLike = 0.0,
    *,
    mode: Mode = "coast",
    spin_rate: ArrayLike = 0.0,
) -> Array:
    """A qdot + C_t: the time derivative of C(q, t) stacked on D(q) qdot (zero on the
    constraint manifold)."""
    return parts_velocity_constraint_residual(parts(mb), q, qdot, t, mode=mode, spin_rate=spin_rate)


def parts_velocity_constraint_residual(p: Parts, q: Vector24, qdot: Vector24, t: ArrayLike = 0.0, **drive) -> Array:
    """`velocity_constraint_residual` from the bodies already derived (`parts`); `drive`
    its `mode` and `spin_rate`."""
    mode, spin_rate = drive.get("mode", "coast"), drive.get("spin_rate", 0.0)
    check_mode("bicycle", mode)
    rate = spin_rate if mode == "driven" else None
    holonomic = lambda x, s: _holonomic(p, x, None if rate is None else rate * s)  # noqa: E731
    dc = jax.jvp(holonomic, (q, jnp.asarray(t, jnp.float64)), (qdot, jnp.ones((), jnp.float64)))[1]
    return jnp.concatenate([dc, _nonholonomic(p, q, qdot)])


def constraint_acceleration_term(mb: Multibody, q: Vector24, qdot: Vector24, *, mode: Mode = "coast") -> Array:
    """gamma = -(dA/dt) qdot, so that the constraints hold at acceleration level as
    A qdd = gamma (the drive is linear in t, so it adds no term)."""
    holonomic, nonholonomic = constraint_functions(parts(mb), mode)
    return mbd.constraint_acceleration_term(holonomic, nonholonomic, q, qdot)


def accelerations(mb: Multibody, q: Vector24, qdot: Vector24, *, mode: Mode = "coast") -> tuple[Array, Array]:
    """(qdd, nu) of the index-1 equations `M qdd + A^T nu = Q_b`, `A qdd = gamma`.

    nu are the Lagrange multipliers in the order of A's rows [N, N m, m/s-conjugates].
    """
    p = parts(mb)
    holonomic, nonholonomic = constraint_functions(p, mode)
    a = mbd.velocity_constraint_matrix(holonomic, nonholonomic, q)
    gamma = mbd.constraint_acceleration_term(holonomic, nonholonomic, q, qdot)
    return mbd.index1_accelerations(mass_blocks(p, q), a, parts_applied_forces(p, q, qdot, mb.g), gamma)


def roll_steer(mb: Multibody, q: Vector24) -> Vector2:
    """(roll, steer) [rad] in Meijaard's convention (both positive to the right).

    Roll: lean angle of the rear frame. Steer: angle of the front frame's rotation relative
    to the rear frame about the downward steer axis s, from Q = R_2^T R_3 = Rot(s, steer):
    atan2(s . vee(Q), (tr Q - 1) / 2).
    """
    qs = q.reshape(4, 6)
    relative = rotations.rotation(qs[1, 3:]).T @ rotations.rotation(qs[2, 3:])
    axis = jnp.stack([jnp.sin(mb.epsilon), 0.0, -jnp.cos(mb.epsilon)])
    steer = jnp.arctan2(axis @ mbd.vee(relative), 0.5 * (jnp.trace(relative) - 1.0))
    return jnp.stack([qs[1, 4], steer])


def reference_state(mb: Multibody, speed: ArrayLike) -> tuple[Vector24, Vector24]:
    """(q, qdot) of upright straight running along +X at `speed` [m/s] through the
    reference configuration at t = 0 (Pappalardo et al. 2021, Table 1, run forward)."""
    centres = mass_centres(mb)
    q = jnp.concatenate([centres, jnp.zeros((4, 3))], axis=1).reshape(24)
    v = jnp.asarray(speed, jnp.float64)
    zero = jnp.zeros_like(v)
    spins = (v / mb.R_r, zero, zero, v / mb.R_f)
    qdot = jnp.stack([jnp.stack([v, zero, zero, zero, zero, s]) for s in spins]).reshape(24)
    return q, qdot


def state(
    mb: Multibody,
    *,
    yaw: Value = 0.0,
    roll: ArrayLike = 0.0,
    steer: ArrayLike = 0.0,
    roll_rate: ArrayLike = 0.0,
    steer_rate: ArrayLike = 0.0,
    rear_spin_rate: ArrayLike = 0.0,
    x: ArrayLike = 0.0,
    y: ArrayLike = 0.0,
    rear_spin: ArrayLike = 0.0,
    front_spin: ArrayLike = 0.0,
    iterations: int | None = None,
) -> tuple[Vector24, Vector24]:
    """(q, qdot) satisfying every constraint, from Meijaard-convention angles.

    `yaw` [rad]: heading of the rear frame, positive turning right (about Meijaard's z,
    down); `roll`, `steer` [rad] and their rates [rad/s] as in `roll_steer`;
    `rear_spin_rate` [rad/s]: rear wheel rotation rate relative to the rear frame, positive
    rolling forward (the opposite of Meijaard's right-handed wheel rates); `x`, `y` [m]:
    rear contact point (our axes, Y left); `rear_spin`, `front_spin` [rad]: wheel rotations
    relative to their frames. The rear frame's pitch solves the front contact condition
    (`_multibody.pitch.upright_pitch`). Returns coordinates in our axes.
    """
    p = parts(mb)
    r = reduced.rig(mb)
    zero = jnp.zeros((), jnp.float64)
    if iterations is None:
        pitch, _ = upright_pitch(r, zero + roll, zero + steer)
    else:
        warn_deprecated(ITERATIONS_DEPRECATION)
        pitch, _ = reduced.solve_pitch(r, zero + roll, zero + steer, zero, iterations)
    coordinates = (x, y, -yaw, roll, steer, pitch, rear_spin, front_spin)
    q = reduced.coordinates(r, jnp.stack([jnp.asarray(a, jnp.float64) for a in coordinates]))
    holonomic, nonholonomic = constraint_functions(p, "coast")
    a = mbd.velocity_constraint_matrix(holonomic, nonholonomic, q)
    spin = jnp.zeros(24).at[5].set(1.0).at[11].set(-1.0)
    rows = jnp.concatenate([a, jax.jacfwd(lambda x_: roll_steer(mb, x_))(q), spin[None]])
    rates = jnp.stack([roll_rate, steer_rate, rear_spin_rate]).astype(jnp.float64)
    return q, jnp.linalg.solve(rows, jnp.concatenate([jnp.zeros(a.shape[0]), rates]))
