"""Nonlinear runs of the multibody bicycle (seed Section 3.3, Figures 5-8).

A jitted, fixed-step integrator for the constrained equations of motion of `_bicycle`
(24 absolute coordinates, 22 constraints driven / 21 coasting) in the spirit of the seed's
robust generalized coordinate partitioning:

* **Index-1 accelerations by the null-space method.** The index-1 system
  `[[M, A^T], [A, 0]] [q''; nu] = [Q_b + Q_tau; gamma]` is solved through a basis `N` of
  the admissible velocities (`A N = 0`): `q'' = N u' + b` with `A b = gamma`, and
  `(N^T M N) u' = N^T (Q_b + Q_tau - M b)`, the same q'' as the augmented solve (tested
  against `_bicycle.accelerations` to 1e-10). The independent velocities are
  `u = (roll rate, steer rate[, rear-wheel spin rate relative to the frame])`, so the
  reduced mass matrix is 2x2 driven, 3x3 coasting. `N^T M N` and `N^T (Q - M b)` are
  formed body by body in Newton-Euler form (mass times acceleration of the mass centre,
  `J a + w x J w` in global axes), never as 24x24 matrices.
* **Coordinate partitioning.** The holonomic constraints of `_bicycle` are solved
  explicitly by the parametrization `_bicycle._configuration` of q by
  `p = (x, y, yaw, lean, steer, pitch, rear_spin, front_spin)` (rear contact point, rear
  frame attitude, steer, wheel angles relative to their frames), all except the front
  contact height `h(p) = 0`, which fixes the rear frame pitch. The dependent velocities
  `(x', y', yaw', pitch', front_spin')` solve the 5x5 linear system
  `[h_p; D Phi_p] p' = 0` (front contact height rate and the four no-slip conditions).
  `N = Phi_p P` and the bias acceleration `b` come from forward-mode derivatives of the
  parametrization (`jax.jvp`, `jax.jacfwd`).
* **Integration and projection.** The state `(q, q')` (24 + 24) is advanced by classical
  RK4 (`jax.lax.scan`, no Python loop over steps), and after every step projected back
  onto the constraint manifold: the independent coordinates are read from q, the pitch
  solves `h = 0` by a fixed number of Newton iterations (`_NEWTON` from the current pitch;
  it runs under jit, vmap and differentiation), the rear wheel angle is reset to
  `spin_rate t` when driven, and q is rebuilt; the velocities keep their independent
  components and the dependent ones solve the velocity constraints (holonomic and
  nonholonomic) exactly. A step whose projection leaves a residual above `_PROJECTION_TOL`
  (or NaN) stops the run with `RESULTS.projection_failed`; a roll angle past `fall_angle`
  stops it with `RESULTS.fallen` (later samples repeat the last state).

Conventions: roll, steer and their rates as `_bicycle.roll_steer` (Meijaard's, both
positive to the right). `heading` is the rear frame's yaw in Meijaard's convention
(positive turning right, -q[9]); contact paths are in the multibody's global axes (X
forward, Y to the left: a top view). Torques: `roll_torque` acts between the ground and
the rear frame about the roll (lean) coordinate, `steer_torque` between the rear and front
frames about the steer axis (Meijaard's T_phi, T_delta: generalized forces of the roll and
steer rates). Each may be a number or a function `f(t, x)` of time and
`x = (roll, steer, roll_rate, steer_rate)` (e.g. a steer controller), used as a static
argument (a new function compiles anew).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from typing import Any, Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from . import _bicycle as bicycle
from . import _multibody as mbd
from ._benchmark import Benchmark
from ._linear import canonical
from ._multibody_parameters import Multibody, as_benchmark, as_multibody, inertia_tensors, reference_orientations

__all__ = ["RESULTS", "Trajectory", "simulate", "simulate_linear"]

Mode = Literal["driven", "coast"]
Torque = float | Callable[[Array, Array], Array] | None

_EZ = jnp.array([0.0, 0.0, 1.0])
_NEWTON = 2  # Newton iterations of the pitch per projection (quadratic from a close guess)
_INITIAL_NEWTON = 12  # from pitch 0 for the initial conditions
_PROJECTION_TOL = 1e-9  # [m] front contact height after the projection
_DEPENDENT = (0, 1, 2, 5, 7)  # x, y, yaw, pitch, front_spin in p
_LEAN, _STEER, _REAR_SPIN = 3, 4, 6
_RK4 = np.array([[0.0, 1 / 6], [0.5, 1 / 3], [0.5, 1 / 3], [1.0, 1 / 6]])  # (c_i, b_i) of classical RK4


class RESULTS(enum.IntEnum):
    """Run status of a `Trajectory` (an integer array under vmap)."""

    ok = 0
    projection_failed = 1  # the Newton projection did not reach the constraint manifold
    fallen = 2  # |roll| exceeded `fall_angle`; the run stopped there


class Trajectory(NamedTuple):
    """A simulated run, one row per saved step (leading batch axes under vmap).

    Fields: `t` [s]; `q`, `qdot` the 24 coordinates and velocities of `_bicycle` (for
    `simulate_linear`: (roll, steer) and their rates); `roll`, `steer` [rad] and
    `roll_rate`, `steer_rate` [rad/s] (Meijaard's convention); `speed` [m/s] forward speed
    of the rear wheel centre along the heading; `heading` [rad] rear frame yaw, positive
    turning right; `rear_contact`, `front_contact` (n, 2) [m] contact points in the
    global X (forward), Y (left) axes; `constraint_residual` max |C| and |A q' + C_t| over
    every constraint (`_bicycle` residual functions; 0 for the linear model);
    `energy` [J] T + U (NaN for the linear model); `status` a `RESULTS` value and
    `event_time` [s] the time of the failure or fall (NaN when ok).
    """

    t: Array
    q: Array
    qdot: Array
    roll: Array
    steer: Array
    roll_rate: Array
    steer_rate: Array
    speed: Array
    heading: Array
    rear_contact: Array
    front_contact: Array
    constraint_residual: Array
    energy: Array
    status: Array
    event_time: Array

    @property
    def result(self) -> RESULTS:
        """The status as a `RESULTS` member (unbatched trajectories only)."""
        return RESULTS(int(self.status))


# --------------------------------------------------------------------------- kinematics


class _Model(NamedTuple):
    """What the integrator needs of a Multibody (derived once per run)."""

    parts: Any  # __Model, for _bicycle._configuration
    mass: Array  # (4,) [kg]
    inertia: Array  # (4, 3, 3) body axes [kg m^2]
    orientation: Array  # (4, 3, 3) reference attitudes A0
    radii: Array  # (R_r, R_f) [m]
    steer_axis: Array  # (3,) steer axis (down), rear frame reference axes
    gravity: Array  # (3,) [m/s^2]


def _model(mb: Multibody) -> _Model:
    f64 = lambda x: jnp.asarray(x, jnp.float64)  # noqa: E731
    return _Model(
        parts=bicycle._parts(mb),
        mass=jnp.stack([f64(m) for m in (mb.m_1, mb.m_2, mb.m_3, mb.m_4)]),
        inertia=inertia_tensors(mb),
        orientation=reference_orientations(mb.beta, mb.epsilon),
        radii=jnp.stack([f64(mb.R_r), f64(mb.R_f)]),
        steer_axis=jnp.stack([jnp.sin(f64(mb.epsilon)), 0.0, -jnp.cos(f64(mb.epsilon))]),
        gravity=jnp.stack([0.0, 0.0, -f64(mb.g)]),
    )


def _wheel(m: _Model, i: int) -> mbd.RigidBody:
    return mbd.RigidBody(m.mass[i], m.inertia[i], m.orientation[i])


def _configuration(m: _Model, p: Array) -> Array:
    """q (24) from p = (x, y, yaw, lean, steer, pitch, rear_spin, front_spin)."""
    x, y, yaw, lean, steer, pitch, rear_spin, front_spin = (p[i] for i in range(8))
    return bicycle._configuration(m.parts, pitch, yaw, lean, steer, x, y, rear_spin, front_spin)


def _front_height(m: _Model, q: Array) -> Array:
    return mbd.disc_height(_wheel(m, 3), q[18:], _EZ, m.radii[1], _EZ)


def _slip(m: _Model, q: Array, qdot: Array) -> Array:
    """X, Y slip velocities of the rear, then the front contact (as _bicycle's D q')."""
    horizontal = jnp.eye(3)[:2]
    rear = mbd.disc_slip(_wheel(m, 0), q[:6], qdot[:6], _EZ, m.radii[0], horizontal)
    front = mbd.disc_slip(_wheel(m, 3), q[18:], qdot[18:], _EZ, m.radii[1], horizontal)
    return jnp.concatenate([rear, front])


def _steer_angle(parts: _Model, q: Array) -> Array:
    relative = mbd.rotation(q[9:12]).T @ mbd.rotation(q[15:18])
    return jnp.arctan2(parts.steer_axis @ mbd.vee(relative), 0.5 * (jnp.trace(relative) - 1.0))


def _partition(parts: _Model, q: Array) -> Array:
    """The parameters p of q (exact on the holonomic manifold)."""
    axle = mbd.rotation(q[3:6]) @ jnp.array([0.0, 1.0, 0.0])
    contact = mbd.disc_contact_point(q[:3], axle, parts.radii[0], _EZ)
    return jnp.stack([contact[0], contact[1], q[9], q[10], _steer_angle(parts, q), q[11], q[5] - q[11], q[23] - q[17]])


def _independent_rates(parts: _Model, q: Array, qdot: Array) -> Array:
    """(roll rate, steer rate, rear spin rate relative to the frame) of (q, q')."""
    steer_rate = jax.jvp(lambda x: _steer_angle(parts, x), (q,), (qdot,))[1]
    return jnp.stack([qdot[10], steer_rate, qdot[5] - qdot[11]])


def _rows(parts: _Model, q: Array, qdot: Array) -> Array:
    """Front contact height rate and the four slip velocities: the velocity constraints
    not solved by the parametrization (linear in q')."""
    height_rate = jax.jvp(lambda x: _front_height(parts, x), (q,), (qdot,))[1]
    return jnp.concatenate([height_rate[None], _slip(parts, q, qdot)])


def _solve_rows(gw: Array, rhs: Array) -> Array:
    """Solve `gw w = rhs` for w = (x', y', yaw', pitch', front_spin') using the structure of
    the rows (front height rate; rear slip X, Y; front slip X, Y): the height rate involves
    only pitch', the rear slip is x', y' plus wheel rolling (neither yaw' nor front_spin'),
    the front slip fixes yaw' and front_spin' (a 2x2 system)."""
    pitch = rhs[0] / gw[0, 3]
    xy = rhs[1:3] - gw[1:3, 3] * pitch
    rest = rhs[3:5] - gw[3:5, 0] * xy[0] - gw[3:5, 1] * xy[1] - gw[3:5, 3] * pitch
    a, b, c, d = gw[3, 2], gw[3, 4], gw[4, 2], gw[4, 4]
    det = a * d - b * c
    yaw = (d * rest[0] - b * rest[1]) / det
    spin = (a * rest[1] - c * rest[0]) / det
    return jnp.stack([xy[0], xy[1], yaw, pitch, spin])


def _solve_spd(a: Array, b: Array) -> Array:
    """Solve a 2x2 or 3x3 system by Cramer's rule (the reduced mass matrix)."""
    if a.shape[0] == 2:
        det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
        return jnp.stack([a[1, 1] * b[0] - a[0, 1] * b[1], a[0, 0] * b[1] - a[1, 0] * b[0]]) / det
    cof = jnp.cross(a[jnp.array([1, 2, 0])], a[jnp.array([2, 0, 1])])  # rows of the adjugate^T
    det = a[0] @ cof[0]
    return (cof.T @ b) / det


def _jacobian(m: _Model, p: Array, q: Array) -> Array:
    """Phi_p (24, 8): x, y, yaw and the wheel angles in closed form (translations, a
    rotation about the vertical through the rear contact, wheel pitch), lean, steer and
    pitch by forward-mode derivatives."""
    tangents = jnp.eye(8)[np.array([_LEAN, _STEER, 5])]
    lean_steer_pitch = jax.vmap(lambda e: jax.jvp(lambda x: _configuration(m, x), (p,), (e,))[1], out_axes=1)(tangents)
    qs = q.reshape(4, 6)
    arm = qs[:, :3] - jnp.stack([p[0], p[1], 0.0])
    yaw = jnp.concatenate([jnp.stack([-arm[:, 1], arm[:, 0], jnp.zeros(4)], 1), jnp.tile(jnp.eye(3)[0], (4, 1))], 1)
    unit = jnp.tile(jnp.eye(6)[:, :2].T[:, None, :], (1, 4, 1)).reshape(2, 24)
    cols = [unit[0], unit[1], yaw.reshape(24), lean_steer_pitch[:, 0], lean_steer_pitch[:, 1],
            lean_steer_pitch[:, 2], jnp.eye(24)[5], jnp.eye(24)[23]]  # fmt: skip
    return jnp.stack(cols, 1)


class _Kinematics(NamedTuple):
    q: Array  # (24,) rebuilt from p
    jac: Array  # (24, 8) Phi_p
    basis: Array  # (8, nu) p' per unit independent velocity
    particular: Array  # (8,) p' from the drive (spin_rate), zero when coasting
    pdot: Array  # (8,)
    gw: Array  # (5, 5) velocity constraint rows on the dependent p'


def _kinematics(parts: _Model, p: Array, u: Array, mode: Mode, spin_rate: Array) -> _Kinematics:
    """Velocity map p' = basis u + particular on the velocity constraints."""
    q = _configuration(parts, p)
    jac = _jacobian(parts, p, q)
    g = jax.vmap(lambda col: _rows(parts, q, col), out_axes=1)(jac.T)  # (5, 8)
    independent = (_LEAN, _STEER, _REAR_SPIN) if mode == "coast" else (_LEAN, _STEER)
    gw = g[:, np.array(_DEPENDENT)]
    rhs = jnp.concatenate([-g[:, np.array(independent)], -g[:, _REAR_SPIN : _REAR_SPIN + 1] * spin_rate], axis=1)
    sol = jax.vmap(lambda r: _solve_rows(gw, r), in_axes=1, out_axes=1)(rhs)  # (5, nu + 1)
    nu = len(independent)
    basis = jnp.zeros((8, nu)).at[np.array(_DEPENDENT)].set(sol[:, :nu])
    basis = basis.at[np.array(independent), jnp.arange(nu)].set(1.0)
    particular = jnp.zeros(8)
    if mode == "driven":  # the drive's C_t: rear spin relative to the frame at spin_rate
        particular = particular.at[np.array(_DEPENDENT)].set(sol[:, nu]).at[_REAR_SPIN].set(spin_rate)
    pdot = basis @ u[:nu] + particular
    return _Kinematics(q, jac, basis, particular, pdot, gw)


def _velocity(parts: _Model, p: Array, u: Array, mode: Mode, spin_rate: Array) -> tuple[Array, Array]:
    """(q, q') consistent with every constraint from p and the independent rates u."""
    k = _kinematics(parts, p, u, mode, spin_rate)
    return k.q, k.jac @ k.pdot


def _omega(theta: Array, thetadot: Array) -> Array:
    """Global angular velocity of Z-X-Y angles: yaw' e_z + lean' Rz e_x + pitch' Rz Rx e_y."""
    cz, sz = jnp.cos(theta[..., 0]), jnp.sin(theta[..., 0])
    cx, sx = jnp.cos(theta[..., 1]), jnp.sin(theta[..., 1])
    zero = jnp.zeros_like(cz)
    h2 = jnp.stack([cz, sz, zero], -1)
    h3 = jnp.stack([-sz * cx, cz * cx, sx], -1)
    return thetadot[..., 0:1] * _EZ + thetadot[..., 1:2] * h2 + thetadot[..., 2:3] * h3


def _derivatives(parts: _Model, gravity: Array, p: Array, u: Array, mode: Mode, spin_rate: Array, tau: Array) -> Array:
    """(q'' (24), u', p') of the index-1 equations at (p, u), generalized torques tau on u."""
    k = _kinematics(parts, p, u, mode, spin_rate)
    nu = k.basis.shape[1]

    def rates(x):  # (q'(x), constraint rows(x)) at fixed p'
        qx, qdx = jax.jvp(lambda y: _configuration(parts, y), (x,), (k.pdot,))
        return qdx, _rows(parts, qx, qdx)

    (qdot, _), (curvature, rows_rate) = jax.jvp(rates, (p,), (k.pdot,))
    pdd = jnp.zeros(8).at[np.array(_DEPENDENT)].set(_solve_rows(k.gw, -rows_rate))
    bias = curvature + k.jac @ pdd  # q'' at u' = 0
    n = k.jac @ k.basis  # (24, nu)

    qs, qds, bs, ns = k.q.reshape(4, 6), qdot.reshape(4, 6), bias.reshape(4, 6), n.reshape(4, 6, nu)
    theta = qs[:, 3:]
    omega, alpha = jax.jvp(_omega, (theta, qds[:, 3:]), (qds[:, 3:], bs[:, 3:]))
    attitude = jax.vmap(mbd.rotation)(theta) @ parts.orientation
    inertia = attitude @ parts.inertia @ jnp.swapaxes(attitude, 1, 2)
    mass = parts.mass
    n_omega = jax.vmap(lambda th, col: _omega(th, col.T).T)(theta, ns[:, 3:, :])  # (4, 3, nu)
    n_vel = ns[:, :3, :]
    j_n = inertia @ n_omega
    m_r = jnp.einsum("b,bik,bil->kl", mass, n_vel, n_vel) + jnp.einsum("bik,bil->kl", n_omega, j_n)
    force = mass[:, None] * (gravity - bs[:, :3])
    torque = -(jnp.einsum("bij,bj->bi", inertia, alpha) + jnp.cross(omega, jnp.einsum("bij,bj->bi", inertia, omega)))
    f_r = jnp.einsum("bik,bi->k", n_vel, force) + jnp.einsum("bik,bi->k", n_omega, torque)
    f_r = f_r + jnp.concatenate([tau, jnp.zeros(nu - 2)])
    udot = _solve_spd(m_r, f_r)
    return n @ udot + bias, udot, k.pdot


# --------------------------------------------------------------------------- integrator


class _Config(NamedTuple):
    mode: str
    n_save: int
    save_every: int
    roll_torque: Any
    steer_torque: Any
    unroll: int


def _torque(spec: Any, value: Array, t: Array, x: Array) -> Array:
    """A torque [N m]: `spec` None (zero), "constant" (the traced `value`) or f(t, x)."""
    if spec is None:
        return jnp.zeros((), jnp.float64)
    if callable(spec):
        return jnp.asarray(spec(t, x), jnp.float64).reshape(())
    return value


def _project(parts: _Model, q: Array, qdot: Array, t: Array, mode: Mode, spin_rate: Array, iterations: int):
    """Back onto the constraints: Newton on the pitch, dependent velocities re-solved."""
    p = _partition(parts, q)
    if mode == "driven":
        p = p.at[_REAR_SPIN].set(spin_rate * t)
    u = _independent_rates(parts, q, qdot)

    def height(pitch):
        return _front_height(parts, _configuration(parts, p.at[5].set(pitch)))

    def newton(_, pitch):
        value, slope = jax.jvp(height, (pitch,), (jnp.ones_like(pitch),))
        return pitch - value / slope

    pitch = jax.lax.fori_loop(0, iterations, newton, p[5])
    p = p.at[5].set(pitch)
    q_new, qdot_new = _velocity(parts, p, u, mode, spin_rate)
    return q_new, qdot_new, jnp.abs(height(pitch))


def _run(mb: Multibody, q0, qdot0, dt, spin_rate, fall_angle, config: _Config, t0=0.0, torques=(0.0, 0.0)):
    parts = _model(mb)
    gravity = parts.gravity
    mode = config.mode

    def rhs(t, q, qdot):
        p = _partition(parts, q)
        u = _independent_rates(parts, q, qdot)
        x = jnp.stack([p[_LEAN], p[_STEER], u[0], u[1]])
        tau = jnp.stack([_torque(config.roll_torque, torques[0], t, x), _torque(config.steer_torque, torques[1], t, x)])
        return _derivatives(parts, gravity, p, u, mode, spin_rate, tau)[0]

    def step(carry, _):
        t, q, qdot, status, event = carry

        def stage(state, coefficients):  # one RK4 stage: traced once, compiled once
            kv, ka, sum_v, sum_a = state
            c, w = coefficients[0], coefficients[1]
            v = qdot + c * dt * ka
            a = rhs(t + c * dt, q + c * dt * kv, v)
            return (v, a, sum_v + w * v, sum_a + w * a), None

        zero = jnp.zeros_like(q)
        (_, _, sum_v, sum_a), _ = jax.lax.scan(stage, (zero, zero, zero, zero), _RK4)
        q1 = q + dt * sum_v
        v1 = qdot + dt * sum_a
        t1 = t + dt
        q1, v1, gap = _project(parts, q1, v1, t1, mode, spin_rate, _NEWTON)
        failed = ~(gap <= _PROJECTION_TOL) | ~jnp.all(jnp.isfinite(v1))
        fallen = jnp.abs(q1[10]) > fall_angle
        running = status == RESULTS.ok
        new_status = jnp.where(failed, RESULTS.projection_failed, jnp.where(fallen, RESULTS.fallen, RESULTS.ok))
        keep = running & ~failed  # a failed step is not kept; a fall is (the first state past it)
        q_out = jnp.where(keep, q1, q)
        v_out = jnp.where(keep, v1, qdot)
        status = jnp.where(running, new_status, status)
        event = jnp.where(running & (new_status != RESULTS.ok), t1, event)
        return (jnp.where(running, t1, t), q_out, v_out, status, event), None

    def save(carry, _):
        carry, _ = jax.lax.scan(step, carry, None, length=config.save_every, unroll=config.unroll)
        return carry, (carry[0], carry[1], carry[2])

    t0 = jnp.asarray(t0, jnp.float64)
    init = (t0, q0, qdot0, jnp.asarray(RESULTS.ok, jnp.int32), jnp.asarray(jnp.nan, jnp.float64))
    final, (ts, qs, qds) = jax.lax.scan(save, init, None, length=config.n_save)
    ts = jnp.concatenate([t0[None], ts])
    qs = jnp.concatenate([q0[None], qs])
    qds = jnp.concatenate([qdot0[None], qds])
    return ts, qs, qds, final[3], final[4]


def _diagnostics(mb: Multibody, parts, q, qdot, t, mode, spin_rate):
    """Per-sample outputs (vmapped over the saved samples by the caller)."""
    roll, steer = bicycle.roll_steer(mb, q)
    rates = jax.jvp(lambda x: bicycle.roll_steer(mb, x), (q,), (qdot,))[1]
    yaw = q[9]
    forward = jnp.stack([jnp.cos(yaw), jnp.sin(yaw)])
    speed = qdot[:2] @ forward
    contacts = []
    for body, radius, block in ((_wheel(parts, 0), parts.radii[0], q[:6]), (_wheel(parts, 3), parts.radii[1], q[18:])):
        axle = mbd.attitude(body, block[3:]) @ _EZ
        contacts.append(mbd.disc_contact_point(block[:3], axle, radius, _EZ)[:2])
    drive = dict(mode=mode, spin_rate=spin_rate)
    residual = jnp.maximum(
        jnp.max(jnp.abs(bicycle.holonomic_residual(mb, q, t, **drive))),
        jnp.max(jnp.abs(bicycle.velocity_constraint_residual(mb, q, qdot, t, **drive))),
    )
    return roll, steer, rates[0], rates[1], speed, -yaw, contacts[0], contacts[1], residual, bicycle.energy(mb, q, qdot)


@jax.jit(static_argnames=("config",))
def _simulate_jit(mb, roll, steer, roll_rate, steer_rate, speed, dt, fall_angle, torques, config: _Config):
    parts = _model(mb)
    spin_rate = jnp.asarray(speed, jnp.float64) / mb.R_r
    p0 = jnp.zeros(8).at[_LEAN].set(roll).at[_STEER].set(steer)
    u0 = jnp.stack([roll_rate, steer_rate, spin_rate]).astype(jnp.float64)
    q0, qdot0 = _velocity(parts, _initial_p(parts, p0), u0, config.mode, spin_rate)
    ts, qs, qds, status, event = _run(mb, q0, qdot0, dt, spin_rate, fall_angle, config, 0.0, torques)
    fields = jax.vmap(lambda q, v, t: _diagnostics(mb, parts, q, v, t, config.mode, spin_rate))(qs, qds, ts)
    return Trajectory(ts, qs, qds, *fields, status, event)


def _initial_p(parts, p0):
    def height(pitch):
        return _front_height(parts, _configuration(parts, p0.at[5].set(pitch)))

    def newton(_, pitch):
        value, slope = jax.jvp(height, (pitch,), (jnp.ones_like(pitch),))
        return pitch - value / slope

    return p0.at[5].set(jax.lax.fori_loop(0, _INITIAL_NEWTON, newton, p0[5]))


# --------------------------------------------------------------------------- public API


def _steps(t_final: float, dt: float, save_every: int) -> tuple[int, int]:
    """(number of saved intervals, steps per save), checking the static arguments."""
    for name, value in (("t_final", t_final), ("dt", dt)):
        if isinstance(value, jax.core.Tracer) or np.ndim(value) != 0:
            raise ValueError(f"{name} must be a Python number (it sets the number of steps), got {value!r}")
        if not math.isfinite(float(value)):
            raise ValueError(f"{name} must be finite, got {value!r}")
    t_final, dt = float(t_final), float(dt)
    if dt <= 0:
        raise ValueError(f"dt must be > 0, got {dt!r}")
    if t_final <= 0:
        raise ValueError(f"t_final must be > 0, got {t_final!r}")
    n = round(t_final / dt)
    if n < 1 or abs(n * dt - t_final) > 1e-9 * max(t_final, 1.0):
        raise ValueError(f"t_final must be a multiple of dt, got t_final={t_final!r}, dt={dt!r}")
    if not isinstance(save_every, (int, np.integer)) or isinstance(save_every, bool) or save_every < 1:
        raise ValueError(f"save_every must be a positive integer, got {save_every!r}")
    if n % save_every:
        raise ValueError(f"save_every must divide the number of steps t_final / dt = {n}, got {save_every}")
    return n // int(save_every), int(save_every)


def _check_values(**values: Any) -> None:
    """NaN / infinite / out-of-range initial conditions (concrete values only)."""
    for name, value in values.items():
        if isinstance(value, jax.core.Tracer):
            continue
        array = np.asarray(value, dtype=float)
        if array.ndim:
            raise ValueError(f"{name} must be a scalar (use jax.vmap for a batch), got shape {array.shape}")
        if not np.isfinite(array):
            raise ValueError(f"{name} must be finite, got {value!r}")


def _check_torque(name: str, torque: Any) -> None:
    if torque is None or callable(torque):
        return
    if isinstance(torque, jax.core.Tracer):
        raise ValueError(f"{name} must be a Python number or a function f(t, x), not a traced value")
    try:
        value = float(torque)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be None, a number or a function f(t, x), got {torque!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {torque!r}")


def simulate(
    mb: Multibody | Benchmark,
    speed: ArrayLike,
    t_final: float,
    dt: float = 1e-3,
    *,
    roll: ArrayLike = 0.0,
    steer: ArrayLike = 0.0,
    roll_rate: ArrayLike = 0.0,
    steer_rate: ArrayLike = 0.0,
    mode: Mode = "driven",
    roll_torque: Torque = None,
    steer_torque: Torque = None,
    save_every: int = 1,
    fall_angle: ArrayLike = math.pi / 3,
    unroll: int = 1,
) -> Trajectory:
    """Run the nonlinear multibody bicycle from a perturbed straight run (seed Section 3.3).

    **Arguments:**

    - `mb`: a `Multibody` (or a `Benchmark`, converted by `to_multibody`).
    - `speed` [m/s]: sets the initial rear-wheel spin rate relative to the rear frame to
      `speed / R_r` (the seed's v = R_r omega); held constant in mode "driven".
    - `t_final`, `dt` [s]: `t_final` a multiple of `dt`; fixed-step RK4 with projection.
    - `roll`, `steer` [rad], `roll_rate`, `steer_rate` [rad/s]: initial perturbation in
      Meijaard's convention; yaw, positions and wheel angles start at zero, the pitch and
      the dependent velocities are solved so that every constraint holds.
    - `mode`: "driven" (rear-wheel spin relative to the frame constant) or "coast".
    - `roll_torque`, `steer_torque` [N m]: None, a number, or `f(t, x)` of time and
      `x = (roll, steer, roll_rate, steer_rate)`.
    - `save_every`: keep every k-th step (k must divide the number of steps).
    - `fall_angle` [rad]: a run with |roll| past it stops with `RESULTS.fallen`.
    - `unroll`: `jax.lax.scan` unroll factor of the inner step loop (speed only).

    **Returns:** a `Trajectory` with `t_final / dt / save_every + 1` samples (t = 0 first).

    Under `jax.vmap` over initial conditions or bicycles (`mb` with array leaves) a batch
    is one compiled call; `t_final`, `dt`, `mode`, `save_every` and the torque functions
    are static. Raises ValueError naming the argument for NaN inputs, `dt <= 0`,
    `t_final` not a multiple of `dt`, an unknown mode, or |roll| >= `fall_angle`.

    !!! example
        >>> import bikejax
        >>> run = bikejax.simulate(bikejax.benchmark(), 5.0, 1.0, roll_rate=0.5, save_every=100)
        >>> run.roll.shape, bikejax.RESULTS(int(run.status)).name
        ((11,), 'ok')
    """
    if mode not in ("driven", "coast"):
        raise ValueError(f"mode must be 'driven' or 'coast', got {mode!r}")
    n_save, every = _steps(t_final, dt, save_every)
    _check_values(
        speed=speed, roll=roll, steer=steer, roll_rate=roll_rate, steer_rate=steer_rate, fall_angle=fall_angle
    )
    _check_torque("roll_torque", roll_torque)
    _check_torque("steer_torque", steer_torque)
    if not isinstance(unroll, int) or unroll < 1:
        raise ValueError(f"unroll must be a positive integer, got {unroll!r}")
    if not isinstance(fall_angle, jax.core.Tracer) and not 0 < float(fall_angle) < math.pi / 2:
        raise ValueError(f"fall_angle must be in (0, pi/2), got {fall_angle!r}")
    if not isinstance(roll, jax.core.Tracer) and not isinstance(fall_angle, jax.core.Tracer):
        if abs(float(roll)) >= float(fall_angle):
            raise ValueError(f"roll must satisfy |roll| < fall_angle = {float(fall_angle):.4g}, got {roll!r}")
    mb = as_multibody(mb)
    config = _Config(mode, n_save, every, _static_torque(roll_torque), _static_torque(steer_torque), unroll)
    f64 = lambda x: jnp.asarray(x, jnp.float64)  # noqa: E731
    return _simulate_jit(
        mb, f64(roll), f64(steer), f64(roll_rate), f64(steer_rate), f64(speed), f64(dt), f64(fall_angle),
        jnp.stack([f64(_torque_value(roll_torque)), f64(_torque_value(steer_torque))]), config,
    )  # fmt: skip


def _static_torque(torque: Any) -> Any:
    """The static part of a torque: "constant" (value traced, no recompile) or f."""
    return torque if callable(torque) else "constant"  # None is the constant 0


def _torque_value(torque: Any) -> float:
    return 0.0 if torque is None or callable(torque) else float(torque)


# --------------------------------------------------------------------------- linear model


@jax.jit(static_argnames=("n_save", "save_every", "roll_torque", "steer_torque"))
def _linear_jit(bike, speed, x0, dt, torques, *, n_save, save_every, roll_torque, steer_torque):
    M, C1, K0, K2 = canonical(bike)
    v = jnp.asarray(speed, jnp.float64)
    stiffness = bike.g * K0 + v**2 * K2
    minv = jnp.linalg.inv(M)
    cos_lam = jnp.cos(bike.lam)

    def rhs(t, y):  # y = (roll, steer, roll_rate, steer_rate, yaw, x, y_m) in Meijaard's axes
        x = y[:4]
        tau = jnp.stack([_torque(roll_torque, torques[0], t, x), _torque(steer_torque, torques[1], t, x)])
        acc = minv @ (tau - v * C1 @ x[2:] - stiffness @ x[:2])
        yaw_rate = (v * x[1] + bike.c * x[3]) * cos_lam / bike.w
        return jnp.concatenate([x[2:], acc, jnp.stack([yaw_rate, v * jnp.cos(y[4]), v * jnp.sin(y[4])])])

    def step(carry, _):
        t, y = carry
        k1 = rhs(t, y)
        k2 = rhs(t + 0.5 * dt, y + 0.5 * dt * k1)
        k3 = rhs(t + 0.5 * dt, y + 0.5 * dt * k2)
        k4 = rhs(t + dt, y + dt * k3)
        return (t + dt, y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)), None

    def save(carry, _):
        carry, _ = jax.lax.scan(step, carry, None, length=save_every)
        return carry, carry

    y0 = jnp.concatenate([x0, jnp.zeros(3)])
    t0 = jnp.zeros((), jnp.float64)
    _, (ts, ys) = jax.lax.scan(save, (t0, y0), None, length=n_save)
    ts, ys = jnp.concatenate([t0[None], ts]), jnp.concatenate([y0[None], ys])
    heading = ys[:, 4]
    rear = jnp.stack([ys[:, 5], -ys[:, 6]], -1)  # global X forward, Y left
    front = rear + bike.w * jnp.stack([jnp.cos(heading), -jnp.sin(heading)], -1)
    n = ts.shape[0]
    return Trajectory(
        t=ts, q=ys[:, :2], qdot=ys[:, 2:4], roll=ys[:, 0], steer=ys[:, 1], roll_rate=ys[:, 2], steer_rate=ys[:, 3],
        speed=jnp.full(n, v), heading=heading, rear_contact=rear, front_contact=front,
        constraint_residual=jnp.zeros(n), energy=jnp.full(n, jnp.nan),
        status=jnp.asarray(RESULTS.ok, jnp.int32), event_time=jnp.asarray(jnp.nan, jnp.float64),
    )  # fmt: skip


def simulate_linear(
    bike: Benchmark,
    speed: ArrayLike,
    t_final: float,
    dt: float = 1e-3,
    *,
    roll: ArrayLike = 0.0,
    steer: ArrayLike = 0.0,
    roll_rate: ArrayLike = 0.0,
    steer_rate: ArrayLike = 0.0,
    roll_torque: Torque = None,
    steer_torque: Torque = None,
    save_every: int = 1,
) -> Trajectory:
    """The linear benchmark model `M q'' + v C1 q' + (g K0 + v^2 K2) q = f` (`canonical`)
    from the same perturbation as `simulate`, by the same fixed-step RK4.

    Same arguments and output fields as `simulate` (`q`, `qdot` are (roll, steer) and
    their rates; `heading` integrates Meijaard's yaw rate `(v delta + c delta') cos(lam)
    / w`; the rear contact moves at `speed` along the heading, the front one is `w` ahead;
    `constraint_residual` 0, `energy` NaN, `status` ok). Accepts a `Benchmark` (a
    `Multibody` is converted by `to_benchmark`).
    """
    bike = as_benchmark(bike)
    n_save, every = _steps(t_final, dt, save_every)
    _check_values(speed=speed, roll=roll, steer=steer, roll_rate=roll_rate, steer_rate=steer_rate)
    _check_torque("roll_torque", roll_torque)
    _check_torque("steer_torque", steer_torque)
    x0 = jnp.stack([jnp.asarray(a, jnp.float64) for a in (roll, steer, roll_rate, steer_rate)])
    return _linear_jit(
        bike, jnp.asarray(speed, jnp.float64), x0, jnp.asarray(dt, jnp.float64),
        jnp.array([_torque_value(roll_torque), _torque_value(steer_torque)]), n_save=n_save, save_every=every,
        roll_torque=_static_torque(roll_torque), steer_torque=_static_torque(steer_torque),
    )  # fmt: skip
