"""General rigid-body multibody core: bodies in absolute coordinates, forces, constraints.

Nothing here is bicycle specific (the bicycle is `_multibody/bicycle.py`). Conventions:

* Global axes: any right-handed inertial frame with `up` the unit vector opposite to
  gravity (the bicycle uses Pappalardo et al.'s X forward, Y left, Z up).
* Body coordinates (Pappalardo et al. 2021, Eqs. 1-2): `q_i = (R_i, theta_i)`, six numbers per body, with
  `R_i` the global position of the body's **mass centre** [m] (so Pappalardo et al.'s offset
  u_i(G_i) of Eqs. 19-24 is zero) and `theta_i = (yaw, lean, pitch)` [rad].
* Rotation coordinates (departure from Pappalardo et al.'s X-Y-Z angles, Eqs. 3-5 and 8, which lock
  at a 90 degree heading of the bicycle): the body's attitude is
  `A_i = Rz(yaw) Rx(lean) Ry(pitch) A0_i`, with `A0_i` the constant attitude of the body
  axes in the reference configuration (`RigidBody.orientation`). The Z-X-Y angles are
  singular only at |lean| = 90 degrees (the body's Y axis vertical); yaw is unbounded.
* The body-frame angular velocity is `w_i = A0_i^T G(theta_i) thetadot_i` (Pappalardo et al. 2021, Eqs. 7-8),
  G in closed form for the Z-X-Y angles (`rate_matrix`; the tests check skew(w) = A^T dA/dt).

Dynamics (Pappalardo et al. 2021, Eqs. 19-28, derived by autodiff from the kinetic energy, never by hand):

* kinetic energy `T_i = m/2 |dR/dt|^2 + w^T I w / 2` (Eq. 19, with u(G) = 0),
* mass matrix `M_i = d^2 T_i / dqdot^2` (Eq. 22: blockdiag(m I, G^T I G)),
* quadratic velocity vector `Q_v = dT/dq - (d/dq dT/dqdot) qdot` (Eq. 23),
* gravity `Q_e = -dU/dq`, `U_i = -m_i g . R_i` (Eqs. 20, 24-25).

Constraint library (each returns residuals; Jacobians and quadratic terms come from
autodiff in `velocity_constraint_matrix` and `constraint_acceleration_term`):

* `revolute` (Eq. 33): a common point and two orthogonality conditions between two
  vectors normal to the joint axis on body i and the axis on body j (5 equations).
* `prescribed_rotation` (Eq. 32): the pitch coordinate of body i minus that of body j
  (relative rotation about a common Y axis) equals a given function of time; Pappalardo et al.'s
  form constrains an absolute angle.
* knife-edge disc on the ground plane (departure from Eqs. 31, 37, 40, 42, which hold only
  at zero heading): the contact point is the lowest rim point
  `P = c - r unit(up - (up.a) a)` for centre c, axle unit vector a, radius r (with a
  toroidal crown of radius t: `P = c - (r - t) unit(up - (up.a) a) - t up`, below the
  centre of the crown circle; t = 0 is the knife edge);
  `disc_height` is the holonomic condition `up . P = 0`, exact for any attitude, and
  `disc_slip` gives the two horizontal components of the velocity of the disc's material
  point at P (rolling without slipping: both zero). The vertical component is the time
  derivative of `disc_height`, so it is not repeated.

Equations of motion (index-3 DAE): `M qdd + A^T nu = Q_b`, `C(q, t) = 0`, `D(q) qdot = 0`,
with `A = [dC/dq; D]`. Differentiating the constraints twice gives the index-1 form solved
by `index1_accelerations`: `A qdd = gamma`, `gamma = -d(A)/dt qdot` (time terms vanish for
constraints linear in t).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .._core.rotations import rotation

__all__ = [
    "RigidBody",
    "angular_velocity",
    "attitude",
    "block_diagonal",
    "constraint_acceleration_term",
    "disc_contact_point",
    "disc_height",
    "disc_slip",
    "gravity_force",
    "index1_accelerations",
    "kinetic_energy",
    "mass_matrix",
    "point",
    "potential_energy",
    "prescribed_rotation",
    "quadratic_velocity",
    "rate_matrix",
    "revolute",
    "rotation_angles",
    "vee",
    "velocity_constraint_matrix",
]

Vector3 = Float[Array, "3"]
Vector2 = Float[Array, "2"]
Vector5 = Float[Array, "5"]
Matrix3 = Float[Array, "3 3"]
Coordinates = Float[Array, "6"]


def vee(matrix: Matrix3) -> Vector3:
    """Axial vector of the skew-symmetric part of `matrix`: (W21, W02, W10) of (W - W^T)/2."""
    w = 0.5 * (matrix - matrix.T)
    return jnp.stack([w[2, 1], w[0, 2], w[1, 0]])


def rotation_angles(matrix: Matrix3) -> Vector3:
    """Inverse of `rotation` for |lean| < 90 degrees: (yaw, lean, pitch) in (-pi, pi]."""
    yaw = jnp.arctan2(-matrix[0, 1], matrix[1, 1])
    lean = jnp.arctan2(matrix[2, 1], jnp.hypot(matrix[0, 1], matrix[1, 1]))
    pitch = jnp.arctan2(-matrix[2, 0], matrix[2, 2])
    return jnp.stack([yaw, lean, pitch])


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class RigidBody:
    """Inertial data of a rigid body (a pytree; every field is an array leaf).

    `mass` [kg]; `inertia` [kg m^2]: 3x3 tensor about the mass centre in body axes;
    `orientation`: 3x3 attitude A0 of the body axes (columns: body axes in global axes)
    when the rotation coordinates are zero.
    """

    mass: Array
    inertia: Array
    orientation: Array


def attitude(body: RigidBody, theta: Vector3) -> Matrix3:
    """Rotation matrix A (body axes to global axes) at rotation coordinates `theta`."""
    return rotation(theta) @ body.orientation


def rate_matrix(theta: Vector3) -> Matrix3:
    """G of `w = G thetadot` for `rotation(theta)` (Pappalardo et al. 2021, Eq. 8 for our Z-X-Y angles), the
    angular velocity in the rotated axes; singular only at cos(lean) = 0."""
    _, lean, pitch = theta[0], theta[1], theta[2]
    cl, sl, cp, sp = jnp.cos(lean), jnp.sin(lean), jnp.cos(pitch), jnp.sin(pitch)
    zero = jnp.zeros_like(cl)
    return jnp.stack(
        [jnp.stack([-sp * cl, cp, zero]), jnp.stack([sl, zero, jnp.ones_like(cl)]), jnp.stack([cp * cl, sp, zero])]
    )


def angular_velocity(body: RigidBody, theta: Vector3, thetadot: Vector3) -> Vector3:
    """Body-frame angular velocity `w = A0^T G(theta) thetadot` [rad/s] (Pappalardo et al. 2021, Eq. 7)."""
    return body.orientation.T @ (rate_matrix(theta) @ thetadot)


def point(body: RigidBody, q: Coordinates, local: Vector3) -> Vector3:
    """Global position of the body point with body-frame offset `local` from the mass
    centre (Pappalardo et al. 2021, Eq. 6)."""
    return q[:3] + attitude(body, q[3:]) @ local


def kinetic_energy(body: RigidBody, q: Coordinates, qdot: Coordinates) -> Array:
    """Kinetic energy [J] (Pappalardo et al. 2021, Eq. 19 with the reference point at the mass centre)."""
    w = angular_velocity(body, q[3:], qdot[3:])
    return 0.5 * body.mass * (qdot[:3] @ qdot[:3]) + 0.5 * w @ body.inertia @ w


def potential_energy(body: RigidBody, q: Coordinates, gravity: Vector3) -> Array:
    """Gravitational potential energy [J] for the acceleration vector `gravity` (Eq. 20)."""
    return -body.mass * (gravity @ q[:3])


def mass_matrix(body: RigidBody, q: Coordinates) -> Float[Array, "6 6"]:
    """Body mass matrix, the Hessian of T in qdot (Pappalardo et al. 2021, Eq. 22), by autodiff (symmetrized
    to remove rounding asymmetry)."""
    hessian = jax.hessian(kinetic_energy, argnums=2)(body, q, jnp.zeros_like(q))
    return 0.5 * (hessian + hessian.T)


def quadratic_velocity(body: RigidBody, q: Coordinates, qdot: Coordinates) -> Coordinates:
    """Quadratic velocity vector `Q_v = dT/dq - (d/dq dT/dqdot) qdot` (Pappalardo et al. 2021, Eq. 23)."""
    grad_q = jax.grad(kinetic_energy, argnums=1)(body, q, qdot)
    momentum = lambda x: jax.grad(kinetic_energy, argnums=2)(body, x, qdot)  # noqa: E731
    return grad_q - jax.jvp(momentum, (q,), (qdot,))[1]


def gravity_force(body: RigidBody, q: Coordinates, gravity: Vector3) -> Coordinates:
    """Generalized gravity force `-dU/dq` (Pappalardo et al. 2021, Eq. 24) for the acceleration `gravity`."""
    return -jax.grad(potential_energy, argnums=1)(body, q, gravity)


def revolute(
    body_i: RigidBody,
    q_i: Coordinates,
    local_i: Vector3,
    normals_i: Float[Array, "2 3"],
    body_j: RigidBody,
    q_j: Coordinates,
    local_j: Vector3,
    axis_j: Vector3,
) -> Vector5:
    """Revolute joint (Pappalardo et al. 2021, Eq. 33): `[r_i(P) - r_j(P); v2_i . v1_j; v3_i . v1_j]`.

    `local_i`, `local_j`: the joint point in each body's axes (from its mass centre);
    `normals_i`: two body-i vectors normal to the joint axis; `axis_j`: the axis in body j.
    """
    a_i, a_j = attitude(body_i, q_i[3:]), attitude(body_j, q_j[3:])
    gap = q_i[:3] + a_i @ local_i - q_j[:3] - a_j @ local_j
    return jnp.concatenate([gap, (a_i @ normals_i.T).T @ (a_j @ axis_j)])


def prescribed_rotation(q_i: Coordinates, q_j: Coordinates, angle: ArrayLike) -> Array:
    """Prescribed relative rotation (Pappalardo et al. 2021, Eq. 32, relative form): pitch_i - pitch_j - angle.

    Exact as a relative rotation when bodies i and j share yaw and lean (a revolute
    joint about their common Y axis, e.g. a wheel on its axle).
    """
    return q_i[5] - q_j[5] - angle


def disc_contact_point(
    centre: Vector3, axle: Vector3, radius: ArrayLike, up: Vector3, crown: float | Array = 0.0
) -> Vector3:
    """Lowest point of a disc with a toroidal crown: `c - (r - t) unit(up - (up . a) a) - t up`,
    the point below the centre of the crown circle (radius `crown` t, in the plane through
    the axle and up); `radius` r is the distance from the centre to that point when the
    axle is horizontal, and t = 0 is the knife edge exactly.

    `axle` must be a unit vector; singular only when the disc lies flat (a parallel to up).
    """
    towards_up = up - (up @ axle) * axle
    return centre - (jnp.asarray(radius) - crown) * towards_up / jnp.sqrt(towards_up @ towards_up) - crown * up


def disc_height(
    body: RigidBody, q: Coordinates, axle: Vector3, radius: ArrayLike, up: Vector3, crown: float | Array = 0.0
) -> Array:
    """Holonomic contact condition: height of the disc's lowest point above the plane
    through the origin normal to `up` [m] (`axle` in body axes; disc centred at the mass
    centre; `crown` as `disc_contact_point`). Exact for any attitude (replaces Pappalardo
    et al.'s Eqs. 31 and 37)."""
    a = attitude(body, q[3:]) @ axle
    return up @ q[:3] - (jnp.asarray(radius) - crown) * jnp.sqrt(1.0 - (up @ a) ** 2) - crown


def disc_slip(
    body: RigidBody,
    q: Coordinates,
    qdot: Coordinates,
    axle: Vector3,
    radius: ArrayLike,
    horizontal: Float[Array, "2 3"],
    crown: float | Array = 0.0,
) -> Vector2:
    """Velocity [m/s] of the disc's material point at the contact along the two
    `horizontal` unit vectors (no slip: both zero). Linear in `qdot`. Generalizes the
    Pappalardo et al.'s Eqs. 39-42 to any attitude; `crown` as `disc_contact_point`."""
    a = attitude(body, q[3:])
    up = jnp.cross(horizontal[0], horizontal[1])
    contact = disc_contact_point(q[:3], a @ axle, radius, up, crown)
    omega = a @ angular_velocity(body, q[3:], qdot[3:])
    return horizontal @ (qdot[:3] + jnp.cross(omega, contact - q[:3]))


def block_diagonal(blocks: Float[Array, "n k k"]) -> Float[Array, "nk nk"]:
    """Dense block-diagonal matrix from a stack of square blocks (Pappalardo et al. 2021, Eq. 28)."""
    n, k, _ = blocks.shape
    eye = jnp.eye(n, dtype=blocks.dtype)
    return (eye[:, None, :, None] * blocks[:, :, None, :]).reshape(n * k, n * k)


Holonomic = Callable[[Array], Array]
Nonholonomic = Callable[[Array, Array], Array]


def velocity_constraint_matrix(holonomic: Holonomic, nonholonomic: Nonholonomic, q: Array) -> Array:
    """`A = [dC/dq; D]`: the holonomic Jacobian stacked on the nonholonomic matrix.

    `holonomic(q)` returns C (its explicit time dependence is irrelevant here);
    `nonholonomic(q, qdot)` returns `D(q) qdot` (linear in qdot). Both by `jax.jacfwd`.
    """
    jac_c = jax.jacfwd(holonomic)(q)
    jac_d = jax.jacfwd(nonholonomic, argnums=1)(q, jnp.zeros_like(q))
    return jnp.concatenate([jac_c, jac_d])


def constraint_acceleration_term(holonomic: Holonomic, nonholonomic: Nonholonomic, q: Array, qdot: Array) -> Array:
    """`gamma = -(dA/dt) qdot` so that `A qdd = gamma` (holonomic rows: -C_qq(qdot, qdot);
    nonholonomic rows: -(d(D qdot)/dq) qdot). Valid when C is linear in time."""
    rate = lambda x: jax.jvp(holonomic, (x,), (qdot,))[1]  # noqa: E731
    gamma_c = jax.jvp(rate, (q,), (qdot,))[1]
    gamma_d = jax.jvp(lambda x: nonholonomic(x, qdot), (q,), (qdot,))[1]
    return -jnp.concatenate([gamma_c, gamma_d])


def index1_accelerations(
    mass_blocks: Float[Array, "n 6 6"], a: Array, forces: Array, gamma: Array
) -> tuple[Array, Array]:
    """Solve `[[M, A^T], [A, 0]] [qdd; nu] = [Q_b; gamma]` for a block-diagonal M.

    Uses the Schur complement `A M^-1 A^T nu = A M^-1 Q_b - gamma` with M inverted block by
    block. Returns `(qdd, nu)`; nu are the Lagrange multipliers (Pappalardo et al.'s sign: M qdd + A^T nu
    = Q_b).
    """
    n = mass_blocks.shape[0]
    rhs = jnp.concatenate([forces.reshape(n, 6, 1), a.T.reshape(n, 6, -1)], axis=-1)
    solved = jnp.linalg.solve(mass_blocks, rhs)
    minv_q, minv_at = solved[..., 0].reshape(-1), solved[..., 1:].reshape(6 * n, -1)
    nu = jnp.linalg.solve(a @ minv_at, a @ minv_q - gamma)
    return minv_q - minv_at @ nu, nu
