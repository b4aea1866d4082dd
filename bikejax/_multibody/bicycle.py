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

A leaning rider (a `Bicycle` whose rider slot holds a `LeaningRider`) adds, by the same method,
a body and a joint: body 5, the upper body (coordinates q[24:30], body axes those of the
wheels in the reference configuration), and after C6 the revolute joint C7 between the rear
frame and the upper body at the lean axis (a line along X through the hinge point
(0, 0, -axis_z) of the reference configuration). The lean angle is the rotation of the upper
body relative to the rear frame about that axis (`lean_angle`, positive to the right), and
the passive torque -(stiffness lean + damping lean rate) is a generalized force
`-(k lean + c lean') d(lean)/dq` (`lean_torque_force`), its spring energy k lean^2 / 2 in
`energy`. So 30 coordinates, 5 more constraints, one more degree of freedom.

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
* `roll_steer(mb, q)` (roll, steer[, lean]) in Meijaard's convention; `energy(mb, q, qdot)` T + U.

Every function taking `mb` also takes a `Bicycle` (its base as a `Multibody`, and a
`LeaningRider` in the rider slot as above); other parts are not in this model yet.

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
from .._parameters.composed import Bicycle, base_of, parts_of
from .._parameters.leaning_rider import LeaningRider
from .._parameters.multibody import (
    Multibody,
    as_multibody,
    inertia_tensors,
    joint_points,
    mass_centres,
    reference_orientations,
)
from .._parameters.parameter_set import Value
from .._parameters.wheels import ToroidalWheels
from . import bodies as mbd
from . import reduced as reduced
from .composed import crowns_of
from .pitch import upright_pitch

__all__ = [
    "accelerations",
    "applied_forces",
    "constraint_acceleration_term",
    "energy",
    "holonomic_residual",
    "lean_angle",
    "lean_torque_force",
    "mass_matrix",
    "reference_state",
    "roll_steer",
    "state",
    "velocity_constraint_matrix",
    "velocity_constraint_residual",
]

Vector24 = Float[Array, "24"]

ITERATIONS_DEPRECATION = Deprecation(
    old="bicycle.state(..., iterations=)",
    new="leave it out: the pitch is solved by the one rule of `_multibody.pitch.upright_pitch`",
    since="2026-12-17, 0.2.0",
    removed_in="0.3.0",
)

_EX, _EY, _EZ = np.eye(3)
_FLIP = np.diag([1.0, -1.0, -1.0])  # Meijaard's axes from ours and back
_UPRIGHT = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # the wheels' reference attitude
_UP = _EZ
_HORIZONTAL = np.stack([_EX, _EY])
_ZERO3 = np.zeros(3)


Model = Multibody | Bicycle


class Lean(NamedTuple):
    """The lean joint C7 (rear frame i, upper body j) and its passive torque, from a `LeaningRider`."""

    local_frame: Array  # the hinge point in rear-frame axes, from its mass centre
    normals_frame: Array  # (2, 3) rear-frame vectors normal to the lean axis
    local_upper: Array  # the hinge point in upper-body axes, from its mass centre
    axis_upper: Array  # the lean axis in upper-body axes
    stiffness: Array  # [N m/rad]
    damping: Array  # [N m s/rad]


class Parts(NamedTuple):
    """The bicycle's bodies and joint data in body axes (derived from a Multibody, and a
    leaning rider's upper body and joint when there is one)."""

    bodies: mbd.RigidBody  # the bodies stacked (leading axis 4, or 5 with a leaning rider)
    radii: Array  # (R_r, R_f)
    crowns: Array  # toroidal crown radii (t_R, t_F), zero for knife edges
    joints: tuple[Array, ...]  # the three revolute joints stacked (see _holonomic)
    steer_axis: Array  # steer axis (down) in global axes, reference configuration
    lean: Lean | None = None  # the lean joint, with a leaning rider


def multibody_of(model: Model) -> Multibody:
    """The base of a model as a `Multibody`."""
    return as_multibody(base_of(model))


def _rider(model: Model) -> LeaningRider | None:
    """The model's leaning rider, if any; raises for parts this model does not hold."""
    extra = parts_of(model)
    held = {"rider": LeaningRider, "wheels": ToroidalWheels}
    unsupported = {slot: part for slot, part in extra.items() if not isinstance(part, held.get(slot, ()))}
    if unsupported:
        slot, part = next(iter(unsupported.items()))
        raise NotImplementedError(f"bicycle: the {slot} part {type(part).__name__} is not in the multibody model yet")
    return extra.get("rider")


def _crowns(model: Model) -> Array:
    """The wheels' crown radii (t_R, t_F) [m]: a `ToroidalWheels` part's, or zero."""
    crowns = crowns_of(model)
    return jnp.zeros(2) if crowns is None else crowns


def _upper_centre(rider: LeaningRider) -> Array:
    """The upper body's reference mass centre in global axes (Meijaard's z flipped)."""
    return jnp.stack([jnp.asarray(rider.x, jnp.float64), 0.0, -jnp.asarray(rider.z, jnp.float64)])


def _centres(model: Model) -> Array:
    """Reference mass centres (global axes) of every body, (4 or 5, 3)."""
    centres = mass_centres(multibody_of(model))
    rider = _rider(model)
    return centres if rider is None else jnp.concatenate([centres, _upper_centre(rider)[None]])


# Revolute joints C3, C4, C5: (body i with the normals, body j with the axis) (Pappalardo et al. 2021, Table 2).
_JOINT_I, _JOINT_J = np.array([1, 1, 2]), np.array([0, 2, 3])
_WHEELS = np.array([0, 3])


def parts(model: Model) -> Parts:
    """The bodies and joints of a model: the base's four bodies, the wheels' toroidal crowns
    (t_R, t_F) [m] from a `ToroidalWheels` part (zero: knife edges), and a leaning rider's
    upper body and lean joint."""
    mb = multibody_of(model)
    crowns = _crowns(model)
    axes = reference_orientations(mb.beta, mb.epsilon)
    centres = mass_centres(mb)
    masses = jnp.stack([jnp.asarray(m, jnp.float64) for m in (mb.m_1, mb.m_2, mb.m_3, mb.m_4)])
    b, c, e = joint_points(mb)
    gamma = mb.epsilon - mb.beta  # the steer axis in body-2 axes is (sin gamma, -cos gamma, 0)
    wheel_normals = jnp.stack([_EX, _EY])
    steer_normals = jnp.stack([jnp.stack([jnp.cos(gamma), jnp.sin(gamma), 0.0]), _EZ])
    local_i = jnp.stack([axes[1].T @ (b - centres[1]), axes[1].T @ (c - centres[1]), axes[2].T @ (e - centres[2])])
    local_j = jnp.stack([_ZERO3, axes[2].T @ (c - centres[2]), _ZERO3])  # wheel centres at mass centres
    whipple = Parts(
        bodies=mbd.RigidBody(masses, inertia_tensors(mb), axes),
        radii=jnp.stack([jnp.asarray(mb.R_r, jnp.float64), jnp.asarray(mb.R_f, jnp.float64)]),
        crowns=jnp.asarray(crowns, jnp.float64),
        joints=(local_i, jnp.stack([wheel_normals, steer_normals, wheel_normals]), local_j, jnp.stack([_EZ, _EX, _EZ])),
        steer_axis=jnp.stack([jnp.sin(mb.epsilon), 0.0, -jnp.cos(mb.epsilon)]),
    )
    rider = _rider(model)
    return whipple if rider is None else _with_upper_body(whipple, centres[1], rider)


def _with_upper_body(p: Parts, frame_centre: Array, rider: LeaningRider) -> Parts:
    """`p` with the upper body (body 5) and the lean joint C7 (module docstring)."""
    orientation = jnp.asarray(_UPRIGHT)
    xx, yy, zz, xz = rider.Ixx, rider.Iyy, rider.Izz, rider.Ixz
    meijaard = jnp.array([[xx, 0.0, xz], [0.0, yy, 0.0], [xz, 0.0, zz]], dtype=jnp.float64)
    flip = jnp.asarray(_FLIP)
    inertia = orientation.T @ flip @ meijaard @ flip @ orientation
    centre = _upper_centre(rider)
    hinge = jnp.stack([0.0, 0.0, -jnp.asarray(rider.axis_z, jnp.float64)])
    frame_axes = p.bodies.orientation[1]
    upper = mbd.RigidBody(jnp.asarray(rider.mass, jnp.float64), inertia, orientation)
    lean = Lean(
        local_frame=frame_axes.T @ (hinge - frame_centre),
        normals_frame=jnp.stack([frame_axes.T @ _EY, frame_axes.T @ _EZ]),
        local_upper=orientation.T @ (hinge - centre),
        axis_upper=orientation.T @ _EX,
        stiffness=jnp.asarray(rider.stiffness, jnp.float64),
        damping=jnp.asarray(rider.damping, jnp.float64),
    )
    bodies = jax.tree.map(lambda stack, one: jnp.concatenate([stack, one[None]]), p.bodies, upper)
    return p._replace(bodies=bodies, lean=lean)


def body(p: Parts, index) -> mbd.RigidBody:
    return jax.tree.map(lambda x: x[index], p.bodies)


def _holonomic(p: Parts, q: Vector24, drive_angle: ArrayLike | None) -> Array:
    """C(q) in the order of Pappalardo et al. 2021, Eq. 38; the drive row C2 only when `drive_angle` is given.

    The two wheel contacts and the three joints are each evaluated by one `vmap`."""
    qs = q.reshape(-1, 6)
    height = jax.vmap(mbd.disc_height, in_axes=(0, 0, None, 0, None, 0))
    contacts = height(body(p, _WHEELS), qs[_WHEELS], jnp.asarray(_EZ), p.radii, jnp.asarray(_UP), p.crowns)
    local_i, normals_i, local_j, axis_j = p.joints
    joints = jax.vmap(mbd.revolute)(
        body(p, _JOINT_I), qs[_JOINT_I], local_i, normals_i, body(p, _JOINT_J), qs[_JOINT_J], local_j, axis_j
    )
    drive = [] if drive_angle is None else [mbd.prescribed_rotation(qs[0], qs[1], drive_angle)[None]]
    rows = [contacts[:1], *drive, joints.reshape(15), contacts[1:]]
    if p.lean is not None:  # C7, the lean joint
        lean = p.lean
        rows.append(
            mbd.revolute(
                body(p, 1), qs[1], lean.local_frame, lean.normals_frame, body(p, 4), qs[4], lean.local_upper,
                lean.axis_upper,
            )
        )  # fmt: skip
    return jnp.concatenate(rows)


def _nonholonomic(p: Parts, q: Vector24, qdot: Vector24) -> Array:
    """D(q) qdot (Pappalardo et al. 2021, Eq. 43): X, Y slip velocities of the rear, then the front contact."""
    slip = jax.vmap(mbd.disc_slip, in_axes=(0, 0, 0, None, 0, None, 0))
    wheels = body(p, _WHEELS)
    axle, horizontal = jnp.asarray(_EZ), jnp.asarray(_HORIZONTAL)
    qs, vs = q.reshape(-1, 6)[_WHEELS], qdot.reshape(-1, 6)[_WHEELS]
    return slip(wheels, qs, vs, axle, p.radii, horizontal, p.crowns).reshape(4)


def constraint_functions(p: Parts, mode: Mode) -> tuple[mbd.Holonomic, mbd.Nonholonomic]:
    """(holonomic(q), nonholonomic(q, qdot)) at t = 0 for the assembly helpers."""
    check_mode("bicycle", mode)
    drive = 0.0 if mode == "driven" else None
    return (lambda q: _holonomic(p, q, drive)), (lambda q, qdot: _nonholonomic(p, q, qdot))


def mass_blocks(p: Parts, q: Vector24) -> Float[Array, "n 6 6"]:
    return jax.vmap(mbd.mass_matrix)(p.bodies, q.reshape(-1, 6))


def parts_applied_forces(p: Parts, q: Vector24, qdot: Vector24, g: Value) -> Vector24:
    """`applied_forces` from the bodies already derived (`parts`), gravity g [m/s^2]."""
    gravity = jnp.stack([0.0, 0.0, -g])

    def body_forces(body, qi, vi):
        return mbd.quadratic_velocity(body, qi, vi) + mbd.gravity_force(body, qi, gravity)

    forces = jax.vmap(body_forces)(p.bodies, q.reshape(-1, 6), qdot.reshape(-1, 6)).reshape(-1)
    return forces if p.lean is None else forces + lean_torque_force(p, q, qdot)


def lean_angle(q: Array) -> Array:
    """The lean angle [rad] of the upper body (body 5) relative to the rear frame about the
    lean axis (X in the reference configuration), positive to the right, from
    Q = R_2^T R_5 = Rot(X, lean): atan2(X . vee(Q), (tr Q - 1) / 2)."""
    qs = q.reshape(-1, 6)
    relative = rotations.rotation(qs[1, 3:]).T @ rotations.rotation(qs[4, 3:])
    return jnp.arctan2(mbd.vee(relative)[0], 0.5 * (jnp.trace(relative) - 1.0))


def lean_torque_force(p: Parts, q: Array, qdot: Array) -> Array:
    """The generalized force of the passive lean torque, -(k lean + c lean') d(lean)/dq (the
    torque on the upper body and its reaction on the rear frame)."""
    lean = p.lean
    if lean is None:
        raise ValueError("lean_torque_force: the bicycle has no leaning rider")
    angle, gradient = jax.value_and_grad(lean_angle)(q)
    return -(lean.stiffness * angle + lean.damping * (gradient @ qdot)) * gradient


def mass_matrix(mb: Model, q: Vector24) -> Float[Array, "24 24"]:
    """System mass matrix (Pappalardo et al. 2021, Eq. 28) [kg, kg m, kg m^2], block diagonal, by autodiff."""
    return mbd.block_diagonal(mass_blocks(parts(mb), q))


def applied_forces(mb: Model, q: Vector24, qdot: Vector24) -> Vector24:
    """Q_b = Q_v + Q_e (Pappalardo et al. 2021, Eq. 26): quadratic velocity vector plus gravity (-Z, mb.g)
    (and the passive lean torque with a leaning rider)."""
    return parts_applied_forces(parts(mb), q, qdot, multibody_of(mb).g)


def energy(mb: Model, q: Vector24, qdot: Vector24) -> Array:
    """Total energy T + U [J], U = sum m_i g Z_i (Pappalardo et al. 2021, Eq. 27), plus the lean
    spring's k lean^2 / 2 with a leaning rider."""
    return parts_energy(parts(mb), multibody_of(mb).g, q, qdot)


def parts_energy(p: Parts, g: ArrayLike, q: Vector24, qdot: Vector24) -> Array:
    """`energy` from the bodies already derived (`parts`), gravity g [m/s^2]."""
    gravity = jnp.stack([0.0, 0.0, -jnp.asarray(g, jnp.float64)])

    def body_energy(body, qi, vi):
        return mbd.kinetic_energy(body, qi, vi) + mbd.potential_energy(body, qi, gravity)

    total = jnp.sum(jax.vmap(body_energy)(p.bodies, q.reshape(-1, 6), qdot.reshape(-1, 6)))
    return total if p.lean is None else total + 0.5 * p.lean.stiffness * lean_angle(q) ** 2


def holonomic_residual(
    mb: Model, q: Vector24, t: ArrayLike = 0.0, *, mode: Mode = "coast", spin_rate: ArrayLike = 0.0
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


def velocity_constraint_matrix(mb: Model, q: Vector24, *, mode: Mode = "coast") -> Array:
    """A = [C_q; D] (22 x 24 driven, 21 x 24 coasting), both blocks by `jax.jacfwd`."""
    holonomic, nonholonomic = constraint_functions(parts(mb), mode)
    return mbd.velocity_constraint_matrix(holonomic, nonholonomic, q)


def velocity_constraint_residual(
    mb: Model,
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


def constraint_acceleration_term(mb: Model, q: Vector24, qdot: Vector24, *, mode: Mode = "coast") -> Array:
    """gamma = -(dA/dt) qdot, so that the constraints hold at acceleration level as
    A qdd = gamma (the drive is linear in t, so it adds no term)."""
    holonomic, nonholonomic = constraint_functions(parts(mb), mode)
    return mbd.constraint_acceleration_term(holonomic, nonholonomic, q, qdot)


def accelerations(mb: Model, q: Vector24, qdot: Vector24, *, mode: Mode = "coast") -> tuple[Array, Array]:
    """(qdd, nu) of the index-1 equations `M qdd + A^T nu = Q_b`, `A qdd = gamma`.

    nu are the Lagrange multipliers in the order of A's rows [N, N m, m/s-conjugates].
    """
    p = parts(mb)
    holonomic, nonholonomic = constraint_functions(p, mode)
    a = mbd.velocity_constraint_matrix(holonomic, nonholonomic, q)
    gamma = mbd.constraint_acceleration_term(holonomic, nonholonomic, q, qdot)
    return mbd.index1_accelerations(mass_blocks(p, q), a, parts_applied_forces(p, q, qdot, multibody_of(mb).g), gamma)


def roll_steer(mb: Model, q: Vector24) -> Array:
    """(roll, steer) [rad] in Meijaard's convention (both positive to the right), then the
    `lean_angle` when q holds a leaning rider's upper body (30 coordinates).

    Roll: lean angle of the rear frame. Steer: angle of the front frame's rotation relative
    to the rear frame about the downward steer axis s, from Q = R_2^T R_3 = Rot(s, steer):
    atan2(s . vee(Q), (tr Q - 1) / 2).
    """
    qs = q.reshape(-1, 6)
    relative = rotations.rotation(qs[1, 3:]).T @ rotations.rotation(qs[2, 3:])
    epsilon = multibody_of(mb).epsilon
    axis = jnp.stack([jnp.sin(epsilon), 0.0, -jnp.cos(epsilon)])
    steer = jnp.arctan2(axis @ mbd.vee(relative), 0.5 * (jnp.trace(relative) - 1.0))
    angles = [qs[1, 4], steer] + ([lean_angle(q)] if qs.shape[0] > 4 else [])
    return jnp.stack(angles)


def _upper_body_coordinates(p: Parts, rider: LeaningRider, q: Array, lean: ArrayLike) -> Array:
    """The upper body's 6 coordinates at lean angle `lean` on the rear frame at q[6:12]:
    attitude R_2 Rot(X, lean) (`lean_angle`), mass centre turned with it about the hinge."""
    frame = q[6:12]
    turn = rotations.rotation(frame[3:]) @ rotations.rotation(jnp.stack([0.0, jnp.asarray(lean, jnp.float64), 0.0]))
    hinge = mbd.point(body(p, 1), frame, jnp.asarray(p.lean.local_frame))  # type: ignore[union-attr]
    offset = _upper_centre(rider) - jnp.stack([0.0, 0.0, -jnp.asarray(rider.axis_z, jnp.float64)])
    return jnp.concatenate([hinge + turn @ offset, mbd.rotation_angles(turn)])


def reference_state(mb: Model, speed: ArrayLike) -> tuple[Vector24, Vector24]:
    """(q, qdot) of upright straight running along +X at `speed` [m/s] through the
    reference configuration at t = 0 (Pappalardo et al. 2021, Table 1, run forward)."""
    centres = _centres(mb)
    n = centres.shape[0]
    q = jnp.concatenate([centres, jnp.zeros((n, 3))], axis=1).reshape(6 * n)
    v = jnp.asarray(speed, jnp.float64)
    zero = jnp.zeros_like(v)
    base = multibody_of(mb)
    spins = (v / base.R_r, zero, zero, v / base.R_f, zero)[:n]
    qdot = jnp.stack([jnp.stack([v, zero, zero, zero, zero, s]) for s in spins]).reshape(6 * n)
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
    lean: ArrayLike = 0.0,
    lean_rate: ArrayLike = 0.0,
    iterations: int | None = None,
) -> tuple[Vector24, Vector24]:
    """(q, qdot) satisfying every constraint, from Meijaard-convention angles.

    `yaw` [rad]: heading of the rear frame, positive turning right (about Meijaard's z,
    down); `roll`, `steer` [rad] and their rates [rad/s] as in `roll_steer`;
    `rear_spin_rate` [rad/s]: rear wheel rotation rate relative to the rear frame, positive
    rolling forward (the opposite of Meijaard's right-handed wheel rates); `x`, `y` [m]:
    rear contact point (our axes, Y left); `rear_spin`, `front_spin` [rad]: wheel rotations
    relative to their frames. The rear frame's pitch solves the front contact condition
    (`_multibody.pitch.upright_pitch`). With a leaning rider, `lean` [rad] and `lean_rate`
    [rad/s] place the upper body (`lean_angle`); without one they must be left at zero.
    Returns coordinates in our axes.
    """
    p = parts(mb)
    r = reduced.rig(multibody_of(mb), crowns_of(mb))
    zero = jnp.zeros((), jnp.float64)
    if iterations is None:
        pitch, _ = upright_pitch(r, zero + roll, zero + steer)
    else:
        warn_deprecated(ITERATIONS_DEPRECATION)
        pitch, _ = reduced.solve_pitch(r, zero + roll, zero + steer, zero, iterations)
    coordinates = (x, y, -yaw, roll, steer, pitch, rear_spin, front_spin)
    q = reduced.coordinates(r, jnp.stack([jnp.asarray(a, jnp.float64) for a in coordinates]))
    lean_rates = []
    rider = _rider(mb)
    if rider is not None:
        q = jnp.concatenate([q, _upper_body_coordinates(p, rider, q, lean)])
        lean_rates = [lean_rate]
    holonomic, nonholonomic = constraint_functions(p, "coast")
    a = mbd.velocity_constraint_matrix(holonomic, nonholonomic, q)
    spin = jnp.zeros(q.shape[0]).at[5].set(1.0).at[11].set(-1.0)
    rows = jnp.concatenate([a, jax.jacfwd(lambda x_: roll_steer(mb, x_))(q), spin[None]])
    rates = jnp.stack([roll_rate, steer_rate, *lean_rates, rear_spin_rate]).astype(jnp.float64)
    return q, jnp.linalg.solve(rows, jnp.concatenate([jnp.zeros(a.shape[0]), rates]))
