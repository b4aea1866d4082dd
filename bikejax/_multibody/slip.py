"""The bicycle with laterally slipping tyres: the linear model by exact linearization of the
absolute-coordinate multibody model with the lateral no-slip constraints removed and tyre
forces applied (`docs/tyres.md`).

The multibody model (`_multibody/bicycle.py`, mode "driven") keeps its holonomic
constraints and, at each wheel, the longitudinal no-slip condition along the wheel's
heading `f = unit(up x a)` (a the axle); the lateral condition along `l = up x f` is
replaced by a lateral force F_y along l at the wheel's material contact point and a moment
M_z about the vertical on the wheel, both in Meijaard's axes here (y right, z down: F_y
positive to the right, M_z positive turning the wheel to the right). Their power is
`F_y v_y + M_z w_z`, so the generalized tyre forces are the transposed Jacobians of the
contact point's lateral velocity v_y and the wheel's yaw rate w_z (never written by hand).

Tyre kinematics (the tyre laws' convention, `_parameters/tyres.py`, read in Meijaard's
axes): slip angle `alpha = -atan(v_y / v_x)`, v_y the lateral velocity of the wheel's
material point at the contact (the velocity the no-slip constraint sets to zero), v_x the
wheel centre's forward speed; camber `gamma = asin(down . a)`, positive when the wheel's
top leans to the right (rear wheel: gamma = roll). The forces follow the first-order law
`(sigma / |v|) F' + F = F_steady(F_z, alpha, gamma)`.

Normal loads: the static load distribution, the rigid vertical contact's constraint force
at upright straight running (F_z front = m g x_G / w). Straight running has no load
transfer, and in the linear model a change of load multiplies the zero nominal slip and
camber, so it does not enter: the normal loads are exact to first order (a vertical
spring and damper, as in mechmotum/bicycle-kickplate-model, matters only beyond it).

Linearization (the method of `_multibody/linearize.py`): with rho(q) = (roll, steer,
lateral position of the rear contact, yaw) in Meijaard's convention and B = [A; rho_q]
square (A: 18 holonomic rows, 2 longitudinal no-slip rows), dq' = N dq_r' + W dq, and
projecting onto N gives `M q_r'' + v C1 q_r' + (g K0 + v^2 K2) q_r = G f + F u`,
q_r = (roll, steer, y, psi), f = (F_y rear, F_y front, M_z rear, M_z front). The lateral
velocity of each contact is `v_y = S q_r' + v T q_r`, so alpha = -(S q_r' / v + T q_r);
the camber is `Gamma q_r`. Everything is exact by `jax.jacfwd`.

State space: the equations are invariant under a rigid change of heading, so y and psi
enter only through the lateral velocity `u = y' - v psi` of the rear contact in the
heading's frame: the state is x = (roll, steer, roll rate, steer rate, u, yaw rate,
F_y rear, F_y front, M_z rear, M_z front) (y and psi are integrals of it).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._core import small_linalg
from .._parameters.benchmark import Benchmark
from .._parameters.composed import Bicycle, base_of
from .._parameters.multibody import Multibody, as_multibody
from .._parameters.tyres import LinearTyre, MagicFormula89
from .._parameters.wheels import ToroidalWheels, static_loads
from . import bicycle
from . import bodies as mbd

__all__ = ["STATES", "SlipModel", "Tyres", "slip_model", "slip_state_space", "wheel_kinematics"]

STATES: tuple[str, ...] = (
    "roll",
    "steer",
    "roll rate",
    "steer rate",
    "lateral velocity",
    "yaw rate",
    "rear lateral force",
    "front lateral force",
    "rear aligning moment",
    "front aligning moment",
)
"""The states of the linear model with slipping tyres (module docstring), Meijaard's signs:
[rad, rad, rad/s, rad/s, m/s, rad/s, N, N, N m, N m]."""

_UP = np.array([0.0, 0.0, 1.0])
_AXLE = np.array([0.0, 0.0, 1.0])  # the wheels' body z axis, to the right along the axle
_WHEELS = (0, 3)
Pair = Float[Array, "2"]


class SlipModel(NamedTuple):
    """The linear model of the bicycle with its lateral no-slip constraints removed
    (module docstring): coordinates q_r = (roll, steer, y, psi) [rad, rad, m, rad], tyre
    loads f = (F_y rear, F_y front, M_z rear, M_z front) [N, N, N m, N m]."""

    M: Float[Array, "4 4"]
    C1: Float[Array, "4 4"]
    K0: Float[Array, "4 4"]
    K2: Float[Array, "4 4"]
    forces: Float[Array, "4 4"]  # G: generalized forces of unit tyre loads
    slip_rate: Float[Array, "2 4"]  # S: lateral contact velocity per q_r' [m/s per unit rate]
    slip_angle: Float[Array, "2 4"]  # T: lateral contact velocity per v q_r
    camber: Float[Array, "2 4"]  # Gamma: camber angles per q_r
    loads: Pair  # static normal loads (rear, front) [N]
    g: Float[Array, ""]


def wheel_kinematics(p: bicycle.Parts, q: Array, qdot: Array) -> Array:
    """Per wheel (rear, front), in Meijaard's axes: (forward velocity of the material
    contact point, its lateral velocity v_y, the wheel's yaw rate w_z about down, camber,
    the wheel centre's forward speed); shape (2, 5)."""
    up = jnp.asarray(_UP)
    qs, vs = q[:24].reshape(4, 6), qdot[:24].reshape(4, 6)  # a leaning rider's upper body (a fifth) is not a wheel

    def one(index: int) -> Array:
        body = bicycle.body(p, index)
        wheel = 0 if index == 0 else 1
        attitude = mbd.attitude(body, qs[index, 3:])
        axle = attitude @ jnp.asarray(_AXLE)
        contact = mbd.disc_contact_point(qs[index, :3], axle, p.radii[wheel], up, p.crowns[wheel])
        omega = attitude @ mbd.angular_velocity(body, qs[index, 3:], vs[index, 3:])
        material = vs[index, :3] + jnp.cross(omega, contact - qs[index, :3])
        forward = jnp.cross(up, axle)
        forward = forward / jnp.sqrt(forward @ forward)
        left = jnp.cross(up, forward)
        camber = jnp.arcsin(-(up @ axle))  # leaning right (down . a > 0) is positive
        return jnp.stack([forward @ material, -(left @ material), -(up @ omega), camber, forward @ vs[index, :3]])

    return jnp.stack([one(i) for i in _WHEELS])


def _coordinates(p: bicycle.Parts, mb: Multibody, q: Array) -> Array:
    """rho(q) = (roll, steer, y, psi): Meijaard's roll and steer, the rear contact point's
    lateral position (right) and the rear frame's yaw (right)."""
    qs = q.reshape(4, 6)
    up = jnp.asarray(_UP)
    axle = mbd.attitude(bicycle.body(p, 0), qs[0, 3:]) @ jnp.asarray(_AXLE)
    contact = mbd.disc_contact_point(qs[0, :3], axle, p.radii[0], up, p.crowns[0])
    return jnp.concatenate([bicycle.roll_steer(mb, q), jnp.stack([-contact[1], -qs[1, 3]])])


def _constraints(p: bicycle.Parts):
    """(holonomic(q), nonholonomic(q, qdot)): the driven bicycle's holonomic constraints
    and the longitudinal no-slip condition of each wheel."""
    holonomic, _ = bicycle.constraint_functions(p, "driven")
    return holonomic, lambda q, qdot: wheel_kinematics(p, q, qdot)[:, 0]


def _reduced(p: bicycle.Parts, mb: Multibody, speed: ArrayLike, g: Array):
    """(M_r, C_r, K_r, G, S, T at this speed, Gamma) in q_r at one (speed, g) (module
    docstring): the reduction of `_multibody/linearize.py` with dense Jacobians."""
    q, qdot = bicycle.reference_state(mb, speed)
    holonomic, nonholonomic = _constraints(p)
    a = mbd.velocity_constraint_matrix(holonomic, nonholonomic, q)
    rho = lambda x: _coordinates(p, mb, x)  # noqa: E731
    inverse = small_linalg.inverse(jnp.concatenate([a, jax.jacfwd(rho)(q)]))
    n = a.shape[0]
    basis = inverse[:, n:]

    def rates(x):
        return jnp.concatenate(
            [jax.jvp(holonomic, (x,), (qdot,))[1], nonholonomic(x, qdot), jax.jvp(rho, (x,), (qdot,))[1]]
        )

    w = -inverse @ jax.jacfwd(rates)(q)
    mass = mbd.block_diagonal(bicycle.mass_blocks(p, q))
    applied = lambda x, v: bicycle.parts_applied_forces(p, x, v, g)  # noqa: E731
    f0 = applied(q, qdot)
    nu = (f0 @ inverse)[:n]  # B^T nu = Q_b at q'' = 0
    reactions = jax.jacfwd(lambda x: jax.grad(lambda y: nu[:-2] @ holonomic(y))(x))(q)
    reactions = reactions + jax.jacfwd(lambda x: jax.grad(lambda u: nu[-2:] @ nonholonomic(x, u))(jnp.zeros(24)))(q)
    stiffness = reactions - jax.jacfwd(applied, argnums=0)(q, qdot)
    damping = -jax.jacfwd(applied, argnums=1)(q, qdot)
    wn = w @ basis
    M = basis.T @ mass @ basis
    C = basis.T @ (mass @ wn + damping @ basis)
    K = basis.T @ (mass @ w @ wn + damping @ wn + stiffness @ basis)
    kinematics = lambda x, v: wheel_kinematics(p, x, v)  # noqa: E731
    lateral_qdot = jax.jacfwd(lambda v: kinematics(q, v)[:, 1])(qdot)
    lateral_q = jax.jacfwd(lambda x: kinematics(x, qdot)[:, 1])(q)
    yaw_qdot = jax.jacfwd(lambda v: kinematics(q, v)[:, 2])(qdot)
    camber = jax.jacfwd(lambda x: kinematics(x, qdot)[:, 3])(q)
    generalized = basis.T @ jnp.concatenate([lateral_qdot, yaw_qdot]).T
    return M, C, K, generalized, lateral_qdot @ basis, (lateral_qdot @ w + lateral_q) @ basis, camber @ basis


def _slip_free(model: Benchmark | Multibody | Bicycle) -> Multibody | Bicycle:
    """The model without its tyres part (a bare base as a `Multibody`); raises for the parts
    the slip model does not hold (only `ToroidalWheels` combine with slip)."""
    if not isinstance(model, Bicycle):
        return as_multibody(model)
    others = [slot for slot in model.parts() if slot not in ("wheels", "tyres")]
    if others:
        raise NotImplementedError(f"slip_model: the {', '.join(others)} part(s) are not in the slip model yet")
    return model.replace(tyres=None)


@jax.jit
def slip_model(model: Benchmark | Multibody | Bicycle) -> SlipModel:
    """The `SlipModel` of a bicycle's base, with the crowns of its `ToroidalWheels` if it
    has them (its only part), by exact linearization (module docstring): the speed terms at
    (v, g) = (1, 0), the gravity terms at (0, 1)."""
    model = _slip_free(model)
    mb = bicycle.multibody_of(model)
    p = bicycle.parts(model)
    points = jnp.array([[1.0, 0.0], [0.0, 1.0]])  # (v, g): speed terms, then gravity terms
    M, C, K, forces, slip_rate, slip_angle, camber = jax.vmap(lambda vg: _reduced(p, mb, vg[0], vg[1]))(points)
    return SlipModel(
        M[0], C[0], K[1], K[0], forces[0], slip_rate[0], slip_angle[0], camber[0], static_loads(mb), jnp.asarray(mb.g)
    )


def _assemble(s: SlipModel, rear: LinearTyre, front: LinearTyre, v: Array) -> tuple[Array, Array]:
    """(A, B) at one speed v [m/s] (module docstring), states `STATES`."""
    eye4 = jnp.eye(4)
    Minv = jnp.linalg.inv(s.M)
    stiffness = s.g * s.K0 + v * v * s.K2
    damping = v * s.C1
    loads = s.loads
    cornering = jnp.stack([rear.cornering, front.cornering]) * loads
    camber = jnp.stack([rear.camber, front.camber]) * loads
    aligning = jnp.stack([rear.aligning, front.aligning]) * loads
    relaxation = jnp.stack([rear.relaxation, front.relaxation])
    # slip = -(S q' / v + T q), camber = Gamma q: the steady loads f = H_q q + H_qd q'
    slip_q, slip_qd = -s.slip_angle, -s.slip_rate / v
    steady_q = jnp.concatenate([cornering[:, None] * slip_q + camber[:, None] * s.camber, -aligning[:, None] * slip_q])
    steady_qd = jnp.concatenate([cornering[:, None] * slip_qd, -aligning[:, None] * slip_qd])
    rate = (jnp.abs(v) / jnp.concatenate([relaxation, relaxation]))[:, None]
    zero = jnp.zeros((4, 4))
    A = jnp.concatenate(
        [
            jnp.concatenate([zero, eye4, zero], 1),
            jnp.concatenate([-Minv @ stiffness, -Minv @ damping, Minv @ s.forces], 1),
            jnp.concatenate([rate * steady_q, rate * steady_qd, -rate * eye4], 1),
        ]
    )
    B = jnp.concatenate([jnp.zeros((4, 2)), Minv[:, :2], jnp.zeros((4, 2))])
    # x = (roll, steer, y, psi, rates, f) -> (roll, steer, roll rate, steer rate, u = y' - v psi, r, f | y, psi)
    P = jnp.zeros((12, 12))
    order = [0, 1, 4, 5, 6, 7, 8, 9, 10, 11, 2, 3]
    P = P.at[jnp.arange(12), jnp.array(order)].set(1.0).at[4, 3].set(-v)
    Pinv = jnp.linalg.inv(P)
    return (P @ A @ Pinv)[:10, :10], (P @ B)[:10]


def slip_state_space(
    model: Benchmark | Multibody | Bicycle, rear: LinearTyre, front: LinearTyre, speed: ArrayLike
) -> tuple[Array, Array]:
    """(A, B) of `x' = A x + B u` of the bicycle's base on tyres with the linear laws
    `rear`, `front` at `speed` [m/s] (any shape, nonzero), states `STATES`, inputs (roll
    torque, steer torque) [N m]. Its `ToroidalWheels`, if any, enter the contact geometry."""
    base, wheels = base_of(model), (model.wheels if isinstance(model, Bicycle) else None)
    s = slip_model(base if wheels is None else Bicycle(base, wheels=wheels))
    return _assemble_speeds(s, rear, front, jnp.asarray(speed, jnp.float64))


@jax.jit
def _assemble_speeds(s: SlipModel, rear: LinearTyre, front: LinearTyre, speed: Array) -> tuple[Array, Array]:
    """`_assemble` at every speed of an array of any shape."""
    assemble = jnp.vectorize(lambda v: _assemble(s, rear, front, v), signature="()->(n,n),(n,m)")
    return assemble(speed)


Law = LinearTyre | MagicFormula89


class Tyres:
    """The tyre part (slot `tyres`): lateral slip at both wheels, with the lateral no-slip
    constraints replaced by the tyre forces of the laws `rear` and `front` (a `LinearTyre`
    or a `MagicFormula89`, linearized at the static normal load for the linear model;
    `front` defaults to `rear`). Its states and signs: `STATES` and the module docstring.
    In the linear model it combines with `ToroidalWheels` in the wheels slot, not yet with
    other parts; `simulate` runs the nonlinear model on these laws (`reduced.Rig.tyres`,
    `docs/tyres.md`).

        bike = bikejax.Bicycle(bikejax.benchmark(), tyres=bikejax.Tyres(bikejax.schwalbe_t03(400)))
        A, B = bikejax.state_space(bike, 5.0)  # 10 x 10, 10 x 2
    """

    slot = "tyres"

    def __init__(self, rear: Law, front: Law | None = None) -> None:
        front = rear if front is None else front
        for name, law in (("rear", rear), ("front", front)):
            if not isinstance(law, (LinearTyre, MagicFormula89)):
                raise TypeError(f"Tyres: {name} must be a LinearTyre or a MagicFormula89, got {type(law).__name__}")
        self.rear, self.front = rear, front

    def linear_laws(self, model: Benchmark | Multibody | Bicycle) -> tuple[LinearTyre, LinearTyre]:
        """The linear laws (rear, front) at the static normal loads of `model`."""
        loads = static_loads(model)
        return self.rear.linearized(loads[0]), self.front.linearized(loads[1])

    def state_space_terms(self, bike: Bicycle, speed: Array, A: Array, B: Array) -> tuple[Array, Array]:
        """The first-order model with slip (`slip_state_space`), in place of the no-slip
        one (`A`, `B`)."""
        del A, B
        others = [slot for slot in bike.parts() if slot not in ("wheels", "tyres", "controller")]
        if bike.wheels is not None and not isinstance(bike.wheels, ToroidalWheels):
            others.append("wheels")
        if others:
            raise NotImplementedError(
                f"state_space: the tyres part Tyres does not yet combine with the {', '.join(others)} part(s)"
            )
        return slip_state_space(bike, *self.linear_laws(bike), speed)

    def valid(self) -> Array:
        """Whether both laws are physical (a `MagicFormula89` always is), traceable."""
        flags = [law.valid() for law in (self.rear, self.front) if isinstance(law, LinearTyre)]
        return jnp.all(jnp.stack(flags)) if flags else jnp.asarray(True)

    def __repr__(self) -> str:
        return f"Tyres(rear={self.rear!r}, front={self.front!r})"


def _unflatten_tyres(_: Any, children: Any) -> Tyres:
    tyres = object.__new__(Tyres)
    tyres.rear, tyres.front = children
    return tyres


jax.tree_util.register_pytree_node(Tyres, lambda t: ((t.rear, t.front), None), _unflatten_tyres)
