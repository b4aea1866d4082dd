"""The bicycle's equations of motion in partitioned coordinates, for the integrator.

This is the constrained four-body system of `_bicycle` (24 coordinates, 22 constraints
driven, 21 coasting), reduced by generalized coordinate partitioning and the null-space
method, and written in scalar form (`_vectors`) so that XLA fuses it into a few kernels.

**Coordinates.** `y = (x, y, yaw, lean, steer, pitch, rear_spin, front_spin, lean_rate,
steer_rate[, rear_spin_rate])`: the rear contact point (x, y) [m] in the global axes of
`_bicycle` (X forward, Y left, Z up); the rear frame's Z-X-Y angles (yaw, lean, pitch)
[rad]; the steer angle about the downward steer axis; the wheels' rotations relative to
their frames; then the independent rates [rad/s]. `coordinates` maps them to
the 24 coordinates q, satisfying every holonomic constraint but the front contact height
`h(lean, steer, pitch) = 0` (`front_height`), which fixes the pitch.

**Velocities.** The angular velocities follow from the angles' rates (yaw about Z, lean
about the yawed X, pitch about the rear axle, steer about the steer axis, the spins about
the axles). Every body velocity is that of a chain rolling on the rear contact point:
a rate turns its bodies about an axis through a pivot (yaw, lean and pitch: all bodies
about the rear contact; steer: the front frame and wheel about the head point; the front
spin: the front wheel about its centre), except the rear spin, which rolls the rear wheel
about its contact and so translates the other bodies. The front wheel's material point
at the contact must not move (two no-slip conditions and the rate of `h`): three linear
equations that give the dependent rates `(yaw', pitch', front_spin')` from the independent
ones by Cramer's rule. The rear contact point moves along the heading at
`R_r (pitch' + rear_spin')`. So the velocity constraints hold exactly at every evaluation.

**Dynamics.** With `V_k`, `W_k` the mass-centre and angular velocities per unit
independent rate k (the columns of the null-space basis N, `A N = 0`), the index-1
equations `[[M, A^T], [A, 0]] [q''; nu] = [Q; gamma]` projected on N are Kane's equations

    sum_b m_b V_kb . V_lb + W_kb . J_b W_lb  u_l' = sum_b V_kb . m_b (g - a_b)
                                                  - W_kb . (J_b alpha_b + w_b x J_b w_b) + tau_k,

with `a_b`, `alpha_b` the accelerations at u' = 0 (a forward-mode derivative of the
velocities along the rates), `J_b` the inertia tensors in global axes. The reduced mass
matrix is 2x2 driven, 3x3 coasting. `tests/test_integrate.py` checks the resulting q''
against the augmented solve of `_bicycle.accelerations`.

**Derivatives.** `derivative` and `rates` carry custom JVPs computed by an array form of
the same equations (end of the module), because XLA compiles the reverse pass of the
scalar graphs pathologically slowly; `solve_pitch` is differentiated implicitly. The two
forms are tested equal.
"""

from __future__ import annotations

import functools
from typing import Any, Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .._core.rotations import axis_rotation, rot_x, rot_y, rot_z
from .._parameters.multibody import Multibody, inertia_tensors, joint_points, mass_centres, reference_orientations
from . import vectors as v3

Mode = Literal["driven", "coast"]
State = tuple[Any, ...]  # scalars, see the module docstring

X, Y, YAW, LEAN, STEER, PITCH, REAR_SPIN, FRONT_SPIN, LEAN_RATE, STEER_RATE, REAR_SPIN_RATE = range(11)
_DEPENDENT = (0, 3, 5)  # yaw, pitch, front spin among the six angle rates (yaw, lean, steer, pitch, rear, front)


def state_size(mode: Mode) -> int:
    return 11 if mode == "coast" else 10


def _independent(mode: Mode) -> tuple[int, ...]:
    """Indices of the independent rates among the six angle rates."""
    return (1, 2, 4) if mode == "coast" else (1, 2)


class Rig(NamedTuple):
    """A Multibody's data in the reference configuration's global axes."""

    mass: Array  # (4,) [kg]
    inertia: Array  # (4, 3, 3) [kg m^2] about the mass centres, reference global axes
    radii: Array  # (R_r, R_f) [m]
    steer_axis: Array  # (3,) unit, downward
    rear_axle_to_g2: Array  # (3,) [m] rear frame mass centre from the rear axle
    g2_to_head: Array  # head point C (steer axis) from the rear frame mass centre
    head_to_g3: Array  # front frame mass centre from C
    g3_to_front_axle: Array  # front axle from the front frame mass centre
    g: Array  # [m/s^2]


def rig(mb: Multibody) -> Rig:
    rear_axle, head, front_axle = joint_points(mb)
    centres = mass_centres(mb)
    axes = reference_orientations(mb.beta, mb.epsilon)
    f64 = lambda x: jnp.asarray(x, jnp.float64)  # noqa: E731
    return Rig(
        mass=jnp.stack([f64(m) for m in (mb.m_1, mb.m_2, mb.m_3, mb.m_4)]),
        inertia=axes @ inertia_tensors(mb) @ jnp.swapaxes(axes, -1, -2),
        radii=jnp.stack([f64(mb.R_r), f64(mb.R_f)]),
        steer_axis=jnp.stack([jnp.sin(f64(mb.epsilon)), 0.0, -jnp.cos(f64(mb.epsilon))]),
        rear_axle_to_g2=centres[1] - rear_axle,
        g2_to_head=head - centres[1],
        head_to_g3=centres[2] - head,
        g3_to_front_axle=front_axle - centres[2],
        g=f64(mb.g),
    )


class _Pose(NamedTuple):
    """Points relative to the rear contact, axes and attitudes (all `_vectors` tuples)."""

    centres: tuple[v3.Vec, ...]  # mass centres of the 4 bodies (the wheels' are their centres)
    front_contact: v3.Vec
    head: v3.Vec
    lean_axis: v3.Vec
    rear_axle: v3.Vec
    steer_axis: v3.Vec
    front_axle: v3.Vec
    rear_frame: v3.Mat  # rotation from the reference configuration
    front_frame: v3.Mat


def _pose(r: Rig, yaw, lean, steer, pitch) -> _Pose:
    yawed = v3.rot_z(jnp.cos(yaw), jnp.sin(yaw))
    leaned = v3.matmul(yawed, v3.rot_x(jnp.cos(lean), jnp.sin(lean)))
    rear = v3.matmul(leaned, v3.rot_y(jnp.cos(pitch), jnp.sin(pitch)))
    rear_centre = v3.scale(r.radii[0], v3.column(leaned, 2))  # the lift of a disc on the ground
    g2 = v3.add(rear_centre, v3.matvec(rear, v3.vec(r.rear_axle_to_g2)))
    head = v3.add(g2, v3.matvec(rear, v3.vec(r.g2_to_head)))
    front = v3.matmul(rear, v3.axis_rotation(v3.vec(r.steer_axis), steer))
    g3 = v3.add(head, v3.matvec(front, v3.vec(r.head_to_g3)))
    front_centre = v3.add(g3, v3.matvec(front, v3.vec(r.g3_to_front_axle)))
    front_axle = v3.column(front, 1)
    lift = v3.sub(v3.EZ, v3.scale(front_axle[2], front_axle))
    contact = v3.sub(front_centre, v3.scale(r.radii[1] * jax.lax.rsqrt(v3.dot(lift, lift)), lift))
    return _Pose(
        centres=(rear_centre, g2, g3, front_centre),
        front_contact=contact,
        head=head,
        lean_axis=v3.column(yawed, 0),
        rear_axle=v3.column(leaned, 1),
        steer_axis=v3.matvec(rear, v3.vec(r.steer_axis)),
        front_axle=front_axle,
        rear_frame=rear,
        front_frame=front,
    )


def coordinates(r: Rig, p: Array) -> Array:
    """The 24 coordinates q of `_bicycle` from `p = (x, y, yaw, lean, steer, pitch,
    rear_spin, front_spin)`: every holonomic constraint holds but the front contact height
    (`front_height`), which the pitch must make zero. The front frame's Z-X-Y angles are
    those of its rotation relative to the yawed axes, plus the yaw (regular at any heading)."""
    x, y, yaw, lean, steer, pitch, rear_spin, front_spin = (p[i] for i in range(8))
    pose = _pose(r, 0.0, lean, steer, pitch)  # at zero yaw, then turned by the yaw
    yawed = v3.rot_z(jnp.cos(yaw), jnp.sin(yaw))
    m = pose.front_frame
    # sqrt, not jnp.hypot: jit(vmap) of hypot's derivative in this fusion gave wrong values (XLA CPU)
    front = (jnp.arctan2(-m[0][1], m[1][1]) + yaw, jnp.arctan2(m[2][1], jnp.sqrt(m[0][1] ** 2 + m[1][1] ** 2)))
    front_pitch = jnp.arctan2(-m[2][0], m[2][2])
    angles = (
        (yaw, lean, pitch + rear_spin),
        (yaw, lean, pitch),
        (*front, front_pitch),
        (*front, front_pitch + front_spin),
    )
    blocks = [v3.add((x, y, 0.0), v3.matvec(yawed, centre)) + a for centre, a in zip(pose.centres, angles)]
    return jnp.stack(jnp.broadcast_arrays(*(c for block in blocks for c in block)))


def front_height(r: Rig, lean, steer, pitch):
    """Height [m] of the front wheel's lowest point: the holonomic condition on the pitch."""
    return _pose(r, 0.0, lean, steer, pitch).front_contact[2]


@functools.partial(jax.custom_jvp, nondiff_argnums=(4,))
def solve_pitch(r: Rig, lean, steer, pitch, iterations: int):
    """(the pitch on `front_height = 0` by `iterations` Newton steps from `pitch`, |h|
    before the last step). Differentiated implicitly (the tangent of the converged root,
    -h_x x' / h_pitch; none through the iterations or the initial guess)."""
    gap = jnp.zeros_like(pitch)
    for _ in range(iterations):  # unrolled: a handful of fused kernels per iteration
        value, slope = jax.jvp(lambda s: front_height(r, lean, steer, s), (pitch,), (jnp.ones_like(pitch),))
        pitch, gap = pitch - value / slope, jnp.abs(value)
    return pitch, gap


@solve_pitch.defjvp
def _solve_pitch_jvp(iterations, primals, tangents):
    r, lean, steer, _ = primals
    pitch, gap = solve_pitch(*primals, iterations)
    height = lambda *args: _front_height_arrays(*args)  # noqa: E731
    zero_r = jax.tree.map(jnp.zeros_like, r)
    _, change = jax.jvp(height, (r, lean, steer, pitch), (*tangents[:3], jnp.zeros_like(pitch)))
    _, slope = jax.jvp(
        height, (r, lean, steer, pitch), (zero_r, jnp.zeros_like(lean), jnp.zeros_like(steer), jnp.ones_like(pitch))
    )
    return (pitch, gap), (-change / slope, jnp.zeros_like(gap))


def _partial_velocities(pose: _Pose) -> tuple[tuple[tuple[v3.Vec, ...], tuple[v3.Vec, ...]], ...]:
    """For each of the six angle rates: (velocities of the 4 mass centres and of the front
    wheel's material point at its contact, angular velocities of the 4 bodies) per unit rate."""
    points = (*pose.centres, pose.front_contact)

    def turn(axis, pivot, bodies):  # rotation of `bodies` about `axis` through `pivot`
        vel = tuple(v3.cross(axis, v3.sub(p, pivot)) if i in bodies else v3.ZERO for i, p in enumerate(points))
        return vel, tuple(axis if i in bodies else v3.ZERO for i in range(4))

    everything = (0, 1, 2, 3, 4)  # point 4, the front contact, moves with the front wheel
    rolling = v3.cross(pose.rear_axle, pose.centres[0])  # rear wheel rolling: the rest translates
    rear_spin = ((rolling,) * 5, (pose.rear_axle, v3.ZERO, v3.ZERO, v3.ZERO))
    return (
        turn(v3.EZ, v3.ZERO, everything),  # yaw
        turn(pose.lean_axis, v3.ZERO, everything),  # lean
        turn(pose.steer_axis, pose.head, (2, 3, 4)),  # steer
        turn(pose.rear_axle, v3.ZERO, everything),  # pitch
        rear_spin,
        turn(pose.front_axle, pose.centres[3], (3, 4)),  # front spin: the front wheel about its centre
    )


def _combine(partials, weights) -> tuple[tuple[v3.Vec, ...], tuple[v3.Vec, ...]]:
    """Body velocities (4 mass centres) and angular velocities for the six angle rates."""
    vel = tuple(v3.add(*(v3.scale(w, p[0][b]) for w, p in zip(weights, partials))) for b in range(4))
    omega = tuple(v3.add(*(v3.scale(w, p[1][b]) for w, p in zip(weights, partials))) for b in range(4))
    return vel, omega


def _rate_solver(partials):
    """f(b) = the dependent rates (yaw', pitch', front_spin') for which the front contact
    velocity is -b (b the contribution of the other rates)."""
    contact = [p[0][4] for p in partials]
    c0, c1, c2 = (contact[i] for i in _DEPENDENT)
    rows = (v3.cross(c1, c2), v3.cross(c2, c0), v3.cross(c0, c1))  # adjugate rows of [c0 c1 c2]
    inverse_det = -1.0 / v3.dot(c0, rows[0])  # one division: the rest fuses (multiplications)
    return contact, lambda b: tuple(v3.dot(row, b) * inverse_det for row in rows)


def _with_dependent(independent_rates: dict[int, Any], dependent: tuple) -> tuple:
    rates = [0.0] * 6
    for i, value in independent_rates.items():
        rates[i] = value
    for i, value in zip(_DEPENDENT, dependent):
        rates[i] = value
    return tuple(rates)


def _angle_rates(partials, u: tuple, spin, mode: Mode) -> tuple:
    """The six angle rates from the independent rates u (and the drive's spin rate)."""
    contact, solve = _rate_solver(partials)
    given = dict(zip(_independent(mode), u))
    if mode == "driven":
        given[4] = spin
    b = v3.add(*(v3.scale(value, contact[i]) for i, value in given.items()))
    return _with_dependent(given, solve(b))


def _motion(r: Rig, angles: tuple, u: tuple, spin, mode: Mode):
    pose = _pose(r, *angles[:4])
    partials = _partial_velocities(pose)
    rates = _angle_rates(partials, u, spin, mode)
    return _combine(partials, rates), (rates, pose, partials)


@functools.partial(jax.custom_jvp, nondiff_argnums=(3,))
def rates(r: Rig, y: State, spin, mode: Mode) -> Array:
    """(x', y', yaw', lean', steer', pitch', rear_spin', front_spin') at the state y."""
    angles, u = y[YAW : FRONT_SPIN + 1], y[LEAN_RATE:]
    partials = _partial_velocities(_pose(r, *angles[:4]))
    angle_rates = _angle_rates(partials, u, spin, mode)
    return _stack(_contact_rates(r, angles[0], angle_rates) + angle_rates)


def _stack(scalars: tuple) -> Array:
    """One array (a single output keeps the custom JVPs' batching consistent)."""
    return jnp.stack(jnp.broadcast_arrays(*scalars))


def _contact_rates(r: Rig, yaw, angle_rates) -> tuple:
    """(x', y') of the rear contact point: rolling along the heading."""
    speed = r.radii[0] * (angle_rates[3] + angle_rates[4])
    return (speed * jnp.cos(yaw), speed * jnp.sin(yaw))


@functools.partial(jax.custom_jvp, nondiff_argnums=(4,))
def derivative(r: Rig, y: State, spin, tau: tuple, mode: Mode) -> Array:
    """y' of the equations of motion; `tau` the roll and steer torques [N m] (generalized
    forces of the lean and steer rates), `spin` the driven rear-wheel spin rate [rad/s]."""
    angles, u = y[YAW : FRONT_SPIN + 1], y[LEAN_RATE:]
    ((_, omega), (angle_rates, pose, partials)), (acc, alpha) = _accelerations(r, angles, u, spin, mode)
    contact, solve = _rate_solver(partials)
    # null-space columns: body velocities per unit independent rate (drive excluded)
    columns = []
    for k in _independent(mode):
        column_rates = _with_dependent({k: 1.0}, solve(contact[k]))
        columns.append(_combine(partials, column_rates))
    rotations = (
        v3.matmul(pose.rear_frame, v3.rot_y(jnp.cos(angles[4]), jnp.sin(angles[4]))),
        pose.rear_frame,
        pose.front_frame,
        v3.matmul(pose.front_frame, v3.rot_y(jnp.cos(angles[5]), jnp.sin(angles[5]))),
    )
    inertia = [v3.congruence(rot, v3.mat(r.inertia[b])) for b, rot in enumerate(rotations)]
    mass = [r.mass[b] for b in range(4)]
    gravity = (0.0, 0.0, -r.g)
    force = [v3.scale(mass[b], v3.sub(gravity, acc[b])) for b in range(4)]
    torque = [
        v3.scale(-1.0, v3.add(v3.matvec(inertia[b], alpha[b]), v3.cross(omega[b], v3.matvec(inertia[b], omega[b]))))
        for b in range(4)
    ]
    spin_w = [[v3.matvec(inertia[b], col[1][b]) for b in range(4)] for col in columns]
    reduced_mass = tuple(
        tuple(
            sum(mass[b] * v3.dot(ck[0][b], cl[0][b]) + v3.dot(ck[1][b], jw[b]) for b in range(4))
            for cl, jw in zip(columns, spin_w)
        )
        for ck in columns
    )
    generalized = tuple(
        sum(v3.dot(ck[0][b], force[b]) + v3.dot(ck[1][b], torque[b]) for b in range(4)) for ck in columns
    )
    generalized = (generalized[0] + tau[0], generalized[1] + tau[1], *generalized[2:])
    u_rates = v3.solve(reduced_mass, generalized)
    return _stack(_contact_rates(r, angles[0], angle_rates) + angle_rates + u_rates)


def _accelerations(r: Rig, angles, u, spin, mode):
    """(motion, (mass-centre accelerations, angular accelerations)) at u' = 0: the
    derivative of the body velocities along the angle rates."""
    motion = _motion(r, angles, u, spin, mode)
    tangent = tuple(jnp.asarray(rate, jnp.float64) for rate in motion[1][0][:4])
    velocities = lambda pose_angles: _motion(r, pose_angles + angles[4:], u, spin, mode)[0]  # noqa: E731
    _, accelerations = jax.jvp(velocities, (tuple(angles[:4]),), (tangent,))
    return motion, accelerations


# --------------------------------------------------------------------------- array form
#
# The same equations with (..., 3) arrays: the derivatives of `derivative` and `rates`.
# XLA compiles the reverse pass of the scalar graphs above pathologically slowly (the
# gradient of one `derivative` call took 139 s and 4 GB to compile, against 1.3 s for the
# call), and these arrays' in seconds; the scalar form stays the primal (it runs 7-9x
# faster: `benchmarks/simulate.py`). `tests/test_integrate.py` checks that the two forms agree.


def _front_height_arrays(r: Rig, lean, steer, pitch):
    zero = jnp.zeros_like(pitch)
    return _pose_arrays(r, jnp.stack([zero, lean, steer, pitch, zero, zero]))[0][4, 2]


def _pose_arrays(r: Rig, angles: Array):
    """(points (5, 3): mass centres and front contact, their velocities (6, 5, 3) and the
    angular velocities (6, 4, 3) per unit angle rate, attitudes (4, 3, 3))."""
    yaw, lean, steer, pitch, rear_spin, front_spin = (angles[i] for i in range(6))
    yawed = rot_z(yaw)
    leaned = yawed @ rot_x(lean)
    rear = leaned @ rot_y(pitch)
    rear_centre = r.radii[0] * leaned[:, 2]
    g2 = rear_centre + rear @ r.rear_axle_to_g2
    head = g2 + rear @ r.g2_to_head
    front = rear @ axis_rotation(r.steer_axis, steer)
    g3 = head + front @ r.head_to_g3
    front_centre = g3 + front @ r.g3_to_front_axle
    front_axle = front[:, 1]
    lift = jnp.array([0.0, 0.0, 1.0]) - front_axle[2] * front_axle
    contact = front_centre - r.radii[1] * lift / jnp.sqrt(lift @ lift)
    centres = jnp.stack([rear_centre, g2, g3, front_centre])
    points = jnp.concatenate([centres, contact[None]])
    # per rate (yaw, lean, steer, pitch, rear spin, front spin): axis, pivot, moving points / bodies
    axes = jnp.stack(
        [jnp.array([0.0, 0.0, 1.0]), yawed[:, 0], rear @ r.steer_axis, leaned[:, 1], leaned[:, 1], front_axle]
    )
    pivots = jnp.stack([jnp.zeros(3), jnp.zeros(3), head, jnp.zeros(3), jnp.zeros(3), front_centre])
    moving = jnp.array(
        [[1, 1, 1, 1, 1], [1, 1, 1, 1, 1], [0, 0, 1, 1, 1], [1, 1, 1, 1, 1], [1, 0, 0, 0, 0], [0, 0, 0, 1, 1]]
    )
    velocities = jnp.cross(axes[:, None], points[None] - pivots[:, None]) * moving[..., None]  # (6, 5, 3)
    rolling = jnp.cross(leaned[:, 1], rear_centre)  # the rear spin rolls the rest along
    velocities = velocities.at[4].set(jnp.broadcast_to(rolling, (5, 3)))
    omegas = axes[:, None] * moving[:, :4, None]  # (6, 4, 3)
    rotations = jnp.stack([rear @ rot_y(rear_spin), rear, front, front @ rot_y(front_spin)])
    return points, velocities, omegas, rotations


def _rate_map_arrays(velocities: Array, mode: Mode) -> tuple[Array, Array]:
    """(basis (6, nu), drive (6,)): angle rates = basis u + drive spin."""
    contact = velocities[:, 4]
    dependent = jnp.stack([contact[i] for i in _DEPENDENT], 1)  # (3, 3) columns
    independent = _independent(mode) + ((4,) if mode == "driven" else ())
    solved = -jnp.linalg.solve(dependent, contact[np.array(independent)].T)  # (3, n)
    full = jnp.zeros((6, len(independent))).at[np.array(_DEPENDENT)].set(solved)
    full = full.at[np.array(independent), np.arange(len(independent))].set(1.0)
    nu = len(_independent(mode))
    return full[:, :nu], full[:, nu] if mode == "driven" else jnp.zeros(6)


def _motion_arrays(r: Rig, angles: Array, u: Array, spin, mode: Mode):
    _, velocities, omegas, rotations = _pose_arrays(r, angles)
    basis, drive = _rate_map_arrays(velocities, mode)
    angle_rates = basis @ u + drive * spin
    body = (
        jnp.einsum("j,jbi->bi", angle_rates, velocities[:, :4]),
        jnp.einsum("j,jbi->bi", angle_rates, omegas),
    )
    return body, (angle_rates, velocities, omegas, rotations, basis)


def _rates_arrays(r: Rig, y: Array, spin, mode: Mode) -> Array:
    _, (angle_rates, *_) = _motion_arrays(r, y[YAW : FRONT_SPIN + 1], y[LEAN_RATE:], spin, mode)
    speed = r.radii[0] * (angle_rates[3] + angle_rates[4])
    return jnp.concatenate([speed * jnp.stack([jnp.cos(y[YAW]), jnp.sin(y[YAW])]), angle_rates])


def _derivative_arrays(r: Rig, y: Array, spin, tau: Array, mode: Mode) -> Array:
    angles, u = y[YAW : FRONT_SPIN + 1], y[LEAN_RATE:]
    ((_, omega), (angle_rates, velocities, omegas, rotations, basis)) = _motion_arrays(r, angles, u, spin, mode)
    tangent = angle_rates.at[4:].set(0.0)  # the velocities do not depend on the wheel angles
    _, (acc, alpha) = jax.jvp(lambda a: _motion_arrays(r, a, u, spin, mode)[0], (angles,), (tangent,))
    v_k = jnp.einsum("jbi,jk->kbi", velocities[:, :4], basis)  # (nu, 4, 3)
    w_k = jnp.einsum("jbi,jk->kbi", omegas, basis)
    inertia = rotations @ r.inertia @ jnp.swapaxes(rotations, 1, 2)
    reduced_mass = jnp.einsum("b,kbi,lbi->kl", r.mass, v_k, v_k) + jnp.einsum("kbi,bij,lbj->kl", w_k, inertia, w_k)
    force = r.mass[:, None] * (jnp.array([0.0, 0.0, -1.0]) * r.g - acc)
    torque = -(jnp.einsum("bij,bj->bi", inertia, alpha) + jnp.cross(omega, jnp.einsum("bij,bj->bi", inertia, omega)))
    generalized = jnp.einsum("kbi,bi->k", v_k, force) + jnp.einsum("kbi,bi->k", w_k, torque)
    generalized = generalized.at[:2].add(tau)
    speed = r.radii[0] * (angle_rates[3] + angle_rates[4])
    contact = speed * jnp.stack([jnp.cos(y[YAW]), jnp.sin(y[YAW])])
    return jnp.concatenate([contact, angle_rates, jnp.linalg.solve(reduced_mass, generalized)])


def _array_jvp(scalar_form, array_form):
    """The JVP rule of a scalar-form function: its value, and the array form's tangent."""

    def rule(mode, primals, tangents):
        arrays = lambda args: [jnp.stack(a) if type(a) is tuple else a for a in args]  # noqa: E731  (not the Rig)
        _, out_tangent = jax.jvp(lambda *a: array_form(*a, mode), arrays(primals), arrays(tangents))
        return scalar_form(*primals, mode), out_tangent

    return rule


rates.defjvp(_array_jvp(rates, _rates_arrays))
derivative.defjvp(_array_jvp(derivative, _derivative_arrays))
