"""Exact linearization of the multibody bicycle about upright straight running.

The operating point is the driven bicycle (`_bicycle`, mode "driven") in its reference
configuration at t = 0 moving along +X at speed v, with nominal multipliers nu0 from
`A^T nu0 = Q_b` (q'' = 0). Perturbing `M q'' + A^T nu = Q_b`, `C(q, t) = 0`, `D(q) q' = 0`
gives the linear DAE (Pappalardo et al. 2021, Section 2.4, "composite" matrices; here by `jax.jacfwd`)

    M dq'' + R dq' + K dq + A^T dnu = 0,      A dq' + A' dq = 0,

with R = -dQ_b/dq', K = d(A^T nu0 - Q_b)/dq, A = [C_q; D], A' = d(A(q) q0')/dq (the
holonomic rows of A' vanish: the constraints are invariant along the nominal motion).

Reduction to q_r = (roll, steer) in Meijaard's convention: with rho(q) = roll_steer(q) and
the square matrix B = [A; rho_q], every admissible velocity is dq' = N dq_r' + W dq with
N = B^-1 [0; I] and W = -B^-1 [A'; rho'], rho' = d(rho_q q0')/dq. The other coordinates
(X, Y, heading, front wheel angle) are ignorable: the equations do not depend on them (by
the symmetries of the bicycle; `tests/multibody/test_linearize.py` checks it), so dq = N dq_r and
projecting onto the admissible directions N (N^T A^T = 0 eliminates dnu) gives

    M_r = N^T M N,   C_r = N^T (M W + R) N,   K_r = N^T (M W W + R W + K) N.

Speed dependence: M, A, N do not depend on v or g; A', W and R are linear in v; Q_b =
Q_v + g Q_e with Q_v quadratic in v, so nu0 = v^2 nu_v + g nu_g and K = v^2 K_v + g K_g.
Hence C_r = v C1 and K_r = g K0 + v^2 K2 exactly: `linearize` reduces at (v, g) = (1, 0)
for C1, K2 and at (0, 1) for K0; the tests check the polynomial structure at other (v, g).

Cost: only N^T (.) N is needed, so the Jacobians of the constraint forces and of the
velocity constraints are applied to the two columns of N (and of W N) by `jax.jvp`
instead of being formed (24 x 24 by `jax.jacfwd`, as `linearized_dae` does); the force
Jacobians are block diagonal (one 6 x 12 block per body) and one inverse of B serves every
solve, by Gauss-Jordan elimination in plain XLA operations (`_small_linalg`: LAPACK's
batched solves deadlocked a large batch on CPU, docs/xla_notes.md).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .._core import small_linalg
from .._linear.stability import LinearModel
from .._parameters.benchmark import Benchmark
from .._parameters.composed import Bicycle
from .._parameters.multibody import Multibody, to_multibody
from .._parameters.wheels import ToroidalWheels
from . import bicycle as bicycle
from . import bodies as mbd

__all__ = ["LinearizedDAE", "crowned", "linearize", "linearized_dae"]

Matrix2 = Float[Array, "2 2"]
Vector24 = Float[Array, "24"]
Vector22 = Float[Array, "22"]


class LinearizedDAE(NamedTuple):
    """The bicycle's DAE linearized about straight running (driven mode, 24 coordinates).

    `M dq'' + damping dq' + stiffness dq + A^T dnu = 0`, `A dq' + rate_jacobian dq = 0`
    (and `C_q dq = 0` for the 18 holonomic rows of A), coordinates as in `_bicycle`.
    """

    q: Vector24  # operating point (reference configuration, t = 0)
    qdot: Vector24  # nominal velocities [m/s, rad/s]
    multipliers: Vector22  # nominal Lagrange multipliers nu0
    mass: Float[Array, "24 24"]
    damping: Float[Array, "24 24"]  # -dQ_b/dq'
    stiffness: Float[Array, "24 24"]  # d(A^T nu0 - Q_b)/dq
    constraint_jacobian: Float[Array, "22 24"]  # A = [C_q; D]
    rate_jacobian: Float[Array, "22 24"]  # d(A(q) q0')/dq


class _Static(NamedTuple):
    """Speed- and gravity-independent parts of the linearization."""

    mass: Array
    a: Array
    rho_q: Array
    inverse: Array  # B^-1, B = [A; rho_q]


def _static(p: bicycle.Parts, mb: Multibody, q: Array) -> _Static:
    holonomic, nonholonomic = bicycle.constraint_functions(p, "driven")
    a = mbd.velocity_constraint_matrix(holonomic, nonholonomic, q)
    rho_q = jax.jacfwd(lambda x: bicycle.roll_steer(mb, x))(q)
    mass = mbd.block_diagonal(bicycle.mass_blocks(p, q))
    return _Static(mass, a, rho_q, small_linalg.inverse(jnp.concatenate([a, rho_q])))


class _Forces(NamedTuple):
    """Applied forces and their Jacobians at (q, qdot): Q_b = quadratic + g * gravity."""

    quadratic: Array  # Q_v
    gravity: Array  # Q_e for g = 1
    quadratic_q: Array  # dQ_v/dq
    quadratic_qdot: Array  # dQ_v/dqdot
    gravity_q: Array  # dQ_e/dq for g = 1


def _forces(p: bicycle.Parts, q: Array, qdot: Array) -> _Forces:
    """Per-body forces and Jacobians (each body's forces depend on its own 12 numbers only:
    the Jacobians are block diagonal and computed block by block)."""
    unit_gravity = jnp.array([0.0, 0.0, -1.0])

    def body(b, qi, vi):
        def f(x, v):
            return mbd.quadratic_velocity(b, x, v), mbd.gravity_force(b, x, unit_gravity)

        values = f(qi, vi)
        (dv_dq, dv_dqdot), (dg_dq, _) = jax.jacfwd(f, argnums=(0, 1))(qi, vi)
        return values, dv_dq, dv_dqdot, dg_dq

    (quadratic, gravity), dv_dq, dv_dqdot, dg_dq = jax.vmap(body)(p.bodies, q.reshape(4, 6), qdot.reshape(4, 6))
    return _Forces(
        quadratic.reshape(24),
        gravity.reshape(24),
        mbd.block_diagonal(dv_dq),
        mbd.block_diagonal(dv_dqdot),
        mbd.block_diagonal(dg_dq),
    )


def _reactions(p: bicycle.Parts, nu: Array):
    """x -> A(x)^T nu: constraint forces at fixed multipliers (gradients of nu . C and of
    nu . D(x) qdot in qdot)."""
    holonomic, nonholonomic = bicycle.constraint_functions(p, "driven")
    n = nu.shape[0] - 4

    def reactions(x):
        hol = jax.grad(lambda y: nu[:n] @ holonomic(y))(x)
        return hol + jax.grad(lambda u: nu[n:] @ nonholonomic(x, u))(jnp.zeros_like(x))

    return reactions


def _rates(p: bicycle.Parts, mb: Multibody, qdot: Array):
    """x -> [A(x) qdot; rho_q(x) qdot]: velocity constraints and (roll, steer) rates."""
    holonomic, nonholonomic = bicycle.constraint_functions(p, "driven")

    def rates(x):
        roll_steer_rate = jax.jvp(lambda y: bicycle.roll_steer(mb, y), (x,), (qdot,))[1]
        return jnp.concatenate([jax.jvp(holonomic, (x,), (qdot,))[1], nonholonomic(x, qdot), roll_steer_rate])

    return rates


def _directional(f, q: Array, directions: Array) -> Array:
    """Jacobian of f at q times `directions` (columns) by forward mode: jacfwd for the
    identity, a few jvps for a thin matrix."""
    return jax.vmap(lambda d: jax.jvp(f, (q,), (d,))[1], in_axes=1, out_axes=1)(directions)


def _reduced(p: bicycle.Parts, mb: Multibody, s: _Static, speed: ArrayLike, g: ArrayLike):
    """(M_r, C_r, K_r) in (roll, steer) at one (speed, g), matrix free: every Jacobian is
    applied to the 2 columns of N (or of W N) only (module docstring)."""
    q, qdot = bicycle.reference_state(mb, speed)
    f = _forces(p, q, qdot)
    n = s.a.shape[0]
    nu = ((f.quadratic + g * f.gravity) @ s.inverse)[:n]  # B^T nu = Q_b
    basis = s.inverse[:, n:]
    rates = _rates(p, mb, qdot)

    def apply_w(x, _):  # x -> W x, traced once for both powers of W
        wx = -s.inverse @ _directional(rates, q, x)
        return wx, wx

    _, (w_basis, ww_basis) = jax.lax.scan(apply_w, basis, length=2)
    k_basis = _directional(_reactions(p, nu), q, basis) - (f.quadratic_q + g * f.gravity_q) @ basis
    r = -f.quadratic_qdot
    return (
        basis.T @ s.mass @ basis,
        basis.T @ (s.mass @ w_basis + r @ basis),
        basis.T @ (s.mass @ ww_basis + r @ w_basis + k_basis),
    )


@jax.jit
def linearized_dae(mb: Multibody, speed: ArrayLike) -> LinearizedDAE:
    """The full linearized DAE (24 coordinates, 22 constraints) at `speed` [m/s] with
    gravity mb.g; see `LinearizedDAE`. Dense Jacobians by `jax.jacfwd`."""
    p = bicycle.parts(mb)
    q, qdot = bicycle.reference_state(mb, speed)
    s = _static(p, mb, q)
    f = _forces(p, q, qdot)
    n = s.a.shape[0]
    nu = ((f.quadratic + mb.g * f.gravity) @ s.inverse)[:n]
    return LinearizedDAE(
        q=q,
        qdot=qdot,
        multipliers=nu,
        mass=s.mass,
        damping=-f.quadratic_qdot,
        stiffness=jax.jacfwd(_reactions(p, nu))(q) - f.quadratic_q - mb.g * f.gravity_q,
        constraint_jacobian=s.a,
        rate_jacobian=jax.jacfwd(_rates(p, mb, qdot))(q)[:n],
    )


def crowned(model: Multibody | Benchmark | Bicycle, caller: str) -> tuple[Multibody, Array]:
    """(the multibody base, its crown radii (t_R, t_F)) of a bicycle whose only part, if any,
    is `ToroidalWheels` in the wheels slot; a `Benchmark` base converts exactly."""
    if not isinstance(model, Bicycle):
        base, crowns = model, jnp.zeros(2)
    else:
        others = [slot for slot in model.parts() if slot != "wheels"]
        if others:
            raise NotImplementedError(f"{caller}: the {', '.join(others)} part(s) are not in the multibody model yet")
        wheels = model.wheels
        if wheels is None:
            crowns = jnp.zeros(2)
        elif isinstance(wheels, ToroidalWheels):
            crowns = jnp.stack([jnp.asarray(wheels.rear, jnp.float64), jnp.asarray(wheels.front, jnp.float64)])
        else:
            raise NotImplementedError(
                f"{caller}: the wheels part {type(wheels).__name__} is not in the multibody model"
            )
        base = model.base
    return (to_multibody(base) if isinstance(base, Benchmark) else base), crowns


@jax.jit
def linearize(model: Multibody | Bicycle) -> LinearModel:
    """The `LinearModel` (M, C1, K0, K2, g) of the multibody bicycle in Meijaard's form (see `canonical`):

        M q'' + v C1 q' + (g K0 + v^2 K2) q = f,   q = (roll, steer), both positive right,

    by exact linearization of the DAE (`jax.jacfwd`/`jax.jvp` through the constraints,
    module docstring). Units as `canonical`. Batch with `jax.vmap(linearize)(batched_mb)`.
    A `Bicycle` whose only part is `ToroidalWheels` gives the model with toroidal crowns
    (its base a `Multibody` or a `Benchmark`, converted exactly).
    """
    mb, crowns = crowned(model, "linearize")
    p = bicycle.parts(mb, crowns)
    s = _static(p, mb, bicycle.reference_state(mb, 0.0)[0])
    points = jnp.array([[1.0, 0.0], [0.0, 1.0]])  # (v, g): speed terms, then gravity terms
    mass, c, k = jax.vmap(lambda vg: _reduced(p, mb, s, vg[0], vg[1]))(points)
    return LinearModel(mass[0], c[0], k[1], k[0], jnp.asarray(mb.g, jnp.float64))
