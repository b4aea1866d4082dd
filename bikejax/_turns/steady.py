"""Steady turns of the nonlinear Whipple bicycle, exactly (method: docs/steady_turns.md).

A steady turn holds the roll, the steer and the rear frame's pitch constant with zero roll
and steer rates; the rear wheel spins at a constant rate s relative to the rear frame and
the bicycle yaws at a constant rate. The equations of motion are those of
`_multibody.reduced` (the model's own, not a copy). With the roll and steer rates zero,
the roll and steer accelerations are affine in s^2 and in the steer torque T,

    acc(roll, steer; s, T) = a0 + s^2 a1 + T b,

(a0 gravity, a1 the gyroscopic and centrifugal terms per unit s^2, b the response to a
unit steer torque), so once the pitch solves the front contact condition a turn is the
2x2 linear solve `[a1 b] (s^2, T) = -a0`. The driven form is used: at a steady turn the
coasting form's spin acceleration vanishes by energy conservation, so both agree.

Conventions (Meijaard 2007): roll and steer positive to the right (the reduced model's
lean and steer), the steer torque positive turning the handlebar right, the yaw rate
positive turning right (the reduced model's yaw, about Z up, has the opposite sign), the
spin rate positive rolling forward. `speed = R_r s` is the rear contact point's forward
speed (the pitch rate is zero); `radius` that of its circle, `radius_wheel_centre` that of
the rear wheel centre's, both unsigned; `lateral_acceleration = speed * yaw_rate / g`,
positive to the right. `pitch` is the reduced model's rear frame pitch [rad] about the
rear axle (Y to the left: positive nose down), zero in the upright reference
configuration.

At roll = steer = 0 every speed is a (straight) turn, so `steady_turn` reports no turn
there; `steady_turn_at_speed` parameterizes turns by speed and roll and covers it.
"""

from __future__ import annotations

import functools
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from .._core.precision import as_float64
from .._multibody import reduced as reduced
from .._parameters.benchmark import Benchmark
from .._parameters.multibody import Multibody, as_multibody

__all__ = ["SteadyTurn", "hands_free_turns", "steady_turn", "steady_turn_at_speed"]

PITCH_ITERATIONS = 10  # Newton steps on the front contact condition from pitch 0
PITCH_TOLERANCE = 1e-10  # [m] front contact height before the last Newton step
SECANT_STEPS = 6  # secant steps on the steer per continuation stage of the inverse forms
STAGES = 4  # continuation stages in roll, from upright to the requested roll


class SteadyTurn(NamedTuple):
    """A steady turn (leading batch axes when batched); NaN fields where `exists` is False.

    Fields: `roll`, `steer`, `pitch` [rad] (the rear frame's pitch, see the module
    docstring); `spin_rate` [rad/s] of the rear wheel relative to the rear frame; `speed`
    [m/s] of the rear contact point; `yaw_rate` [rad/s], positive turning right; `radius`
    of the rear contact's circle and `radius_wheel_centre` of the rear wheel centre's [m];
    `steer_torque` [N m] (Meijaard's signs); `lateral_acceleration` [g] of the rear contact
    point, positive to the right; `exists` (bool).
    """

    roll: Array
    steer: Array
    pitch: Array
    spin_rate: Array
    speed: Array
    yaw_rate: Array
    radius: Array
    radius_wheel_centre: Array
    steer_torque: Array
    lateral_acceleration: Array
    exists: Array


# --------------------------------------------------------------------------- one turn (a Rig, scalars)


def affine_balance(r: reduced.Rig, roll, steer, pitch) -> tuple[Array, Array, Array, Array]:
    """(a0, a1, b, yaw_rate_per_spin): the roll and steer accelerations at zero roll and
    steer rates are a0 + s^2 a1 + T b [rad/s^2] exactly (each (2,)), s the held spin rate
    and T the steer torque; the yaw rate is s times the last output (Meijaard's sign,
    positive turning right). All four are forward-mode derivatives of the reduced
    equations (driven form) at s = 1, T = 0: with respect to s (2 a1 and the yaw rate),
    to T (b) and to gravity g (a0 / g: gravity is the only term without a velocity). Only
    tangents are used, so only the equations' array form runs (their scalar form, the
    primal, is dead code: under vmap it compiles and runs far slower)."""
    zero = jnp.zeros_like(roll)
    y = (zero, zero, zero, roll, steer, pitch, zero, zero, zero, zero)

    def rates(p):
        return reduced.derivative(r._replace(g=p[2]), y, p[0], (zero, p[1]), "driven")

    jac = jax.jacfwd(rates)(jnp.stack([jnp.ones_like(roll), zero, zero + r.g]))  # (10, 3)
    acc = jac[reduced.LEAN_RATE : reduced.STEER_RATE + 1]
    return acc[:, 2] * r.g, acc[:, 0] / 2, acc[:, 1], -jac[reduced.YAW, 0]


def pitch_of(r: reduced.Rig, roll, steer) -> tuple[Array, Array]:
    """(pitch, converged): the rear frame's pitch on the front contact condition by
    `PITCH_ITERATIONS` Newton steps from 0 (implicitly differentiated by
    `reduced.solve_pitch`, called once per step inside a scan: one compiled step)."""

    def step(pitch, _):
        pitch, gap = reduced.solve_pitch(r, roll, steer, pitch, 1)
        return pitch, gap

    pitch, gaps = jax.lax.scan(step, jnp.zeros_like(roll), None, length=PITCH_ITERATIONS)
    return pitch, gaps[-1] <= PITCH_TOLERANCE


def _cross(a: Array, b: Array) -> Array:
    return a[0] * b[1] - a[1] * b[0]


def _where(ok, x):
    """x where ok, NaN elsewhere."""
    return jnp.where(ok, x, jnp.nan)


def describe(r: reduced.Rig, roll, steer, pitch, spin, torque, yaw_rate_per_spin, exists) -> SteadyTurn:
    """The `SteadyTurn` from its angles, pitch, spin rate, torque and yaw rate per unit
    spin rate (NaN where not `exists`)."""
    rear_radius = r.radii[0]
    speed = rear_radius * spin
    yaw_rate = yaw_rate_per_spin * spin
    turning = exists & (yaw_rate != 0)
    centre = -speed / jnp.where(turning, yaw_rate, 1.0)  # the turn's centre on the reduced model's Y (left) axis
    straight = jnp.where(exists, jnp.inf, jnp.nan)
    return SteadyTurn(
        roll=_where(exists, roll),
        steer=_where(exists, steer),
        pitch=_where(exists, pitch),
        spin_rate=_where(exists, spin),
        speed=_where(exists, speed),
        yaw_rate=_where(exists, yaw_rate),
        radius=jnp.where(turning, jnp.abs(centre), straight),
        radius_wheel_centre=jnp.where(turning, jnp.abs(centre + rear_radius * jnp.sin(roll)), straight),
        steer_torque=_where(exists, torque),
        lateral_acceleration=_where(exists, speed * yaw_rate / r.g),
        exists=exists,
    )


def turn_from_angles(r: reduced.Rig, roll, steer) -> SteadyTurn:
    """The steady turn at (roll, steer): the 2x2 solve for (s^2, T) (module docstring)."""
    upright = jnp.abs(roll) < math.pi / 2
    roll = jnp.where(upright, roll, 0.0)
    pitch, converged = pitch_of(r, roll, steer)
    a0, a1, b, yaw = affine_balance(r, roll, steer, pitch)
    det = _cross(a1, b)
    regular = det != 0
    det = jnp.where(regular, det, 1.0)
    spin_squared = -_cross(a0, b) / det
    torque = -_cross(a1, a0) / det
    exists = upright & converged & regular & (spin_squared > 0) & jnp.isfinite(spin_squared + torque)
    spin = jnp.sqrt(jnp.where(exists, spin_squared, 1.0))
    return describe(r, roll, steer, pitch, spin, torque, yaw, exists)


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def implicit_root(residual, x, *params):
    """x, a root of residual(x, *params) = 0 found by any iteration, carrying the
    implicit derivative dx = -residual_x^-1 residual_params dparams (x scalar or a vector
    with residual(x) of its size); nothing is differentiated through the iteration."""
    return x


@implicit_root.defjvp
def _implicit_root_jvp(residual, primals, tangents):
    x, *params = primals
    _, change = jax.jvp(lambda *p: residual(x, *p), tuple(params), tuple(tangents[1:]))
    if jnp.ndim(x) == 0:
        slope = jax.jvp(lambda z: residual(z, *params), (x,), (jnp.ones_like(x),))[1]
        return x, -change / slope
    jacobian = jax.jacfwd(lambda z: residual(z, *params))(x)
    return x, -jnp.linalg.solve(jacobian, change)


def _secant(residual, x0, x1, steps: int):
    """The root of a scalar residual by `steps` secant steps from x0, x1 (values only: no
    derivative of the residual is compiled). One evaluation per iteration of a scan, so
    the residual is traced (and compiled) once."""

    def step(state, k):
        a, fa, b, fb = state
        denominator = fb - fa
        ok = (denominator != 0) & (b != a)
        secant = jnp.where(ok, b - fb * (b - a) / jnp.where(ok, denominator, 1.0), b)
        x = jnp.where(k == 0, x0, jnp.where(k == 1, x1, secant))
        return (b, fb, x, residual(x)), None

    zero = jnp.zeros_like(x0)
    (_, _, x, _), _ = jax.lax.scan(step, (x0, zero, x0, zero), jnp.arange(steps + 2))
    return x


def _continued(residual, roll, slope, steps: int = SECANT_STEPS, stages: int = STAGES):
    """The steer root of residual(roll, steer) followed from upright (steer 0, d steer /
    d roll = `slope`) by secant iterations at the rolls k / stages * roll, each from the
    linear extrapolation of the previous two roots."""

    def stage(state, fraction):
        previous, before = state
        guess = 2 * previous - before
        spread = 1e-4 * jnp.abs(guess - previous) + 1e-9
        root = _secant(lambda d: residual(fraction * roll, d), guess, guess + spread, steps)
        return (root, previous), None

    zero = jnp.zeros_like(roll)
    (steer, _), _ = jax.lax.scan(stage, (zero, -slope * roll / stages), jnp.arange(1, stages + 1) / stages)
    return steer


def upright_balance(r: reduced.Rig) -> tuple[Array, Array, Array]:
    """(A0, A1, b) at upright: a0 ~ A0 q and a1 ~ A1 q to first order in q = (roll, steer)
    (2x2, by symmetric differences: exact to O(h^2), for the initial guesses only), b (2,)."""
    h = 1e-5
    points = jnp.array([[h, 0.0], [-h, 0.0], [0.0, h], [0.0, -h]])

    def at(q):
        pitch, _ = pitch_of(r, q[0], q[1])
        return affine_balance(r, q[0], q[1], pitch)[:3]

    a0, a1, b = jax.vmap(at)(points)
    columns = lambda a: jnp.stack([a[0] - a[1], a[2] - a[3]], axis=1) / (2 * h)  # noqa: E731
    return columns(a0), columns(a1), jnp.mean(b, axis=0)


def _speed_residual(steer, r: reduced.Rig, roll, spin) -> Array:
    """Zero where some steer torque holds the turn at (roll, steer) with spin rate `spin`:
    a0 + s^2 a1 parallel to b."""
    pitch, _ = pitch_of(r, roll, steer)
    a0, a1, b, _ = affine_balance(r, roll, steer, pitch)
    return _cross(a0 + spin * spin * a1, b)


def turn_at_speed(r: reduced.Rig, speed, roll) -> SteadyTurn:
    """The steady turn at a speed [m/s] and roll on the branch through upright running."""
    spin = speed / r.radii[0]
    A0, A1, b0 = upright_balance(r)
    c = (A0 + spin * spin * A1).T @ jnp.stack([b0[1], -b0[0]])  # the residual ~ c . (roll, steer)
    slope = -c[0] / jnp.where(c[1] == 0, 1.0, c[1])
    steer = _continued(lambda at, d: _speed_residual(d, r, at, spin), roll, slope)
    steer = implicit_root(_speed_residual, steer, r, roll, spin)
    pitch, converged = pitch_of(r, roll, steer)
    a0, a1, b, yaw = affine_balance(r, roll, steer, pitch)
    a = a0 + spin * spin * a1
    torque = -(a @ b) / (b @ b)  # least squares: exact at the root
    balanced = jnp.abs(_cross(a, b)) <= 1e-8 * (jnp.linalg.norm(a) + 1e-6) * jnp.linalg.norm(b)
    exists = converged & (jnp.abs(roll) < math.pi / 2) & (speed > 0) & balanced
    return describe(r, roll, steer, pitch, spin, torque, yaw, exists)


def _hands_free_residual(steer, r: reduced.Rig, roll) -> Array:
    """Zero where the turn at (roll, steer) needs no steer torque: a0 parallel to a1."""
    pitch, _ = pitch_of(r, roll, steer)
    a0, a1, _, _ = affine_balance(r, roll, steer, pitch)
    return _cross(a1, a0)


def hands_free_turn(r: reduced.Rig, roll) -> SteadyTurn:
    """The hands-free turn at `roll` on the branch through upright running at the capsize
    speed. Near upright, along steer = k roll, the residual is (A1 q) x (A0 q), a quadratic
    in k; of its roots the branch takes the one with the least positive s^2 (the other
    direction, K2 q = 0 for a benchmark bicycle, has none)."""
    A0, A1, b = upright_balance(r)
    p0, p1, r0, r1 = A0[:, 0], A0[:, 1], A1[:, 0], A1[:, 1]
    quadratic, linear, constant = _cross(r1, p1), _cross(r0, p1) + _cross(r1, p0), _cross(r0, p0)
    disc = jnp.sqrt(jnp.maximum(linear**2 - 4 * quadratic * constant, 0.0))
    roots = (-linear + jnp.array([1.0, -1.0]) * disc) / (2 * jnp.where(quadratic == 0, 1.0, quadratic))
    spin_squared = jax.vmap(lambda k: -_cross(p0 + k * p1, b) / _cross(r0 + k * r1, b))(roots)
    spin_squared = jnp.where(spin_squared > 0, spin_squared, jnp.inf)
    slope = jnp.where(spin_squared[0] <= spin_squared[1], roots[0], roots[1])
    steer = _continued(lambda at, d: _hands_free_residual(d, r, at), roll, slope)
    steer = implicit_root(_hands_free_residual, steer, r, roll)
    turn = turn_from_angles(r, roll, steer)
    return turn._replace(exists=turn.exists & (jnp.abs(turn.steer_torque) <= 1e-9))


# --------------------------------------------------------------------------- batching and checks


def batch_shape(bike: Multibody) -> tuple[int, ...]:
    return jnp.broadcast_shapes(*(jnp.shape(x) for x in jax.tree.leaves(bike)))


@functools.partial(jax.jit, static_argnums=0)
def batch_apply(fn, mb: Multibody, *args) -> Any:
    """fn(rig, *scalars) over the broadcast of the bicycle's batch shape and the argument
    arrays' shapes, as one vmap; outputs get that shape in front."""
    args = [jnp.asarray(a, jnp.float64) for a in args]
    shape = jnp.broadcast_shapes(batch_shape(mb), *(a.shape for a in args))
    flat = lambda x: jnp.broadcast_to(jnp.asarray(x, jnp.float64), shape).reshape(-1)  # noqa: E731
    out = jax.vmap(lambda m, *a: fn(reduced.rig(m), *a))(jax.tree.map(flat, mb), *(flat(a) for a in args))
    return jax.tree.map(lambda x: x.reshape(*shape, *x.shape[1:]), out)


def check_inputs(caller: str, bike: Benchmark | Multibody, *, scalars: bool = True, **values: Any) -> tuple:
    """(the bicycle as a `Multibody`, *values) after the boundary checks: float64
    (`as_float64`: narrower inputs promoted with a warning), a ValueError naming the
    argument for shapes that do not broadcast and (`scalars`), for a single (scalar,
    concrete) turn, for NaN or infinite values and |roll| >= 90 degrees. Members of a
    batch are not checked: they get `exists=False`."""
    bike, values = as_float64((bike, values), caller)
    mb = as_multibody(bike)
    shapes = {"bike": batch_shape(mb)}
    for name, value in values.items():
        if isinstance(value, jax.core.Tracer):
            shapes[name] = value.shape
            continue
        try:
            array = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{caller}: {name} must be a number or an array of numbers, got {value!r}") from None
        shapes[name] = array.shape
        if scalars and array.ndim == 0:
            if not np.isfinite(array):
                raise ValueError(f"{caller}: {name} must be finite, got {value!r}")
            if name == "roll" and abs(float(array)) >= math.pi / 2:
                raise ValueError(f"{caller}: roll must satisfy |roll| < pi/2 (90 degrees), got {float(array)!r} rad")
    try:
        np.broadcast_shapes(*shapes.values())
    except ValueError:
        described = ", ".join(f"{name} {shape}" for name, shape in shapes.items())
        raise ValueError(f"{caller}: the shapes do not broadcast: {described}") from None
    return (mb, *values.values())


# --------------------------------------------------------------------------- public API


def steady_turn(bike: Benchmark | Multibody, roll: ArrayLike, steer: ArrayLike) -> SteadyTurn:
    """The steady turn at a roll and steer angle [rad] (Meijaard's signs), exactly.

    Solves the front contact condition for the pitch (Newton), then the 2x2 linear system
    for the squared spin rate and the steer torque (module docstring). Works for a
    `Benchmark` or a `Multibody`, batched by broadcasting the bicycle's batch shape with
    those of `roll` and `steer` (or under `jax.vmap`), and is differentiable with respect
    to the bicycle and the angles. Where no turn exists (s^2 <= 0: the bicycle would have
    to run at an imaginary speed; |roll| >= 90 degrees; the pitch not found) the fields
    are NaN and `exists` is False; a single bad turn (scalar NaN, |roll| >= 90 degrees) or
    shapes that do not broadcast raise ValueError. The forward-running turn (s > 0) is
    returned; running backwards (-s) is a turn too.

    !!! example
        >>> import bikejax
        >>> turn = bikejax.steady_turn(bikejax.benchmark(), 0.0873, 0.025)
        >>> round(float(turn.speed), 3), bool(turn.exists)
        (6.046, True)
    """
    return batch_apply(turn_from_angles, *check_inputs("steady_turn", bike, roll=roll, steer=steer))


def steady_turn_at_speed(bike: Benchmark | Multibody, speed: ArrayLike, roll: ArrayLike) -> SteadyTurn:
    """The steady turn at a speed [m/s] of the rear contact point and a roll [rad]: the
    steer and the steer torque that hold it.

    The steer is the root, followed from upright running by continuation in roll (`STAGES`
    stages of `SECANT_STEPS` secant steps), of the condition that some torque balances the
    turn; the torque then follows exactly. At roll 0 it is straight running (steer and
    torque 0). Differentiable (the steer implicitly). Batched and checked like
    `steady_turn`; `exists` is False where the Newton iteration did not converge.
    """
    return batch_apply(turn_at_speed, *check_inputs("steady_turn_at_speed", bike, speed=speed, roll=roll))


def hands_free_turns(bike: Benchmark | Multibody, roll: ArrayLike) -> SteadyTurn:
    """The hands-free (zero steer torque) steady turns at the given rolls [rad]: the curve
    that leaves upright running at the capsize speed (Basu-Mandal et al. 2007 trace more
    branches, e.g. with the handlebar turned round; `steady_turn` evaluates any of them).

    The steer at each roll is the root of the zero-torque condition, followed by secant
    continuation in roll from upright; differentiable (implicitly). `exists` is False where
    the branch has no turn at that roll or the iteration did not converge. Batched and
    checked like `steady_turn`.
    """
    return batch_apply(hands_free_turn, *check_inputs("hands_free_turns", bike, roll=roll))
