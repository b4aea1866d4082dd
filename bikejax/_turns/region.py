"""The region of stable steady turns at constant steer torque (method: docs/steady_turns.md).

A turn is parameterized by x = (speed v [m/s], roll, steer [rad]) with the condition
G(x) = 0 that some steer torque holds it (`steady`); its four eigenvalues (`eigen`) are
the roots of p(lambda) = lambda^4 + c1 lambda^3 + c2 lambda^2 + c3 lambda + c4. Stability
is lost on

* the weave Hopf curve, H3 = c1 c2 c3 - c3^2 - c1^2 c4 = 0 (the Hurwitz determinant: a
  complex pair on the imaginary axis, at frequency sqrt(c3 / c1));
* the capsize fold curve, c4 = 0 (a real eigenvalue at zero).

Each is traced from its upright speed (roll 0: the weave and capsize speeds of the linear
model, from the upright Jacobian and then Newton on the curve's own equations) by
pseudo-arclength continuation: a predictor along the tangent, then Newton on (G, F, the
arclength condition) with the exact Jacobian (`jax.jacfwd`), the step grown after a
success and halved after a failure, in a bounded `lax.scan`. The curves end where c3
turns zero: a second eigenvalue reaches zero there (on the Hopf curve the frequency
vanishes), the Bogdanov-Takens point; Newton on (G, c4, c3) then converges to it from
either curve. Both curves run in one vmapped scan, compiled once per mode.

The tip and the largest stable roll are implicitly differentiated (the tip as the root of
(G, c4, c3); an interior maximum of the roll on a boundary by the envelope theorem), so
`optimize` can use them as objectives; the other curve points carry no derivative.
"""

from __future__ import annotations

import functools
from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array

from .._multibody import reduced as reduced
from .._parameters.benchmark import Benchmark
from .._parameters.multibody import Multibody
from .eigen import characteristic, check_mode, state_jacobian
from .steady import SteadyTurn, affine_balance, batch_apply, check_inputs, describe, implicit_root, pitch_of

__all__ = ["TurnCurve", "TurnRegion", "turn_region"]

Mode = Literal["coast", "driven"]

STEPS = 72  # continuation steps per curve (bounded loop)
NEWTON = 5  # Newton iterations per step
SCALE = jnp.array([1.0, 0.1, 0.1])  # arclength units of (speed [m/s], roll, steer [rad])
FIRST_STEP, LARGEST_STEP = 0.15, 0.6  # arclength steps, in the units of SCALE
TOLERANCE = 1e-10  # on the last Newton step, in the units of SCALE
_START, _TRACE, _TIP, _STOPPED = 0, 1, 2, 3


class TurnCurve(NamedTuple):
    """A boundary curve of the region, from roll 0 towards the tip: `speed` [m/s], `roll`,
    `steer` [rad], `steer_torque` [N m], each (..., STEPS); NaN after the curve's end."""

    speed: Array
    roll: Array
    steer: Array
    steer_torque: Array


class TurnRegion(NamedTuple):
    """The region of stable turns at constant steer torque in the (speed, roll) plane.

    `hopf`, `fold`: the weave Hopf and capsize fold curves (`TurnCurve`); `tip`: the
    `SteadyTurn` at the Bogdanov-Takens point where they meet; `largest_roll` [rad]: the
    largest roll of a stable turn, at the speed `largest_roll_speed` [m/s]. Right turns
    (roll > 0); left turns mirror them. NaN where a curve or the tip was not found.
    """

    hopf: TurnCurve
    fold: TurnCurve
    tip: SteadyTurn
    largest_roll: Array
    largest_roll_speed: Array


class _Point(NamedTuple):
    """What a Newton iteration knows about x = (v, roll, steer)."""

    coefficients: Array  # (1, c1, c2, c3, c4)
    pitch: Array
    torque: Array
    yaw_rate_per_spin: Array


def _turn(r: reduced.Rig, x: Array, mode: Mode) -> tuple[Array, _Point]:
    """(G, the point's data) at x: G = 0 where a steer torque holds the turn."""
    spin = x[0] / r.radii[0]
    pitch, _ = pitch_of(r, x[1], x[2])
    a0, a1, b, yaw = affine_balance(r, x[1], x[2], pitch)
    a = a0 + spin * spin * a1
    torque = -(a @ b) / (b @ b)
    coefficients = characteristic(state_jacobian(r, x[1], x[2], pitch, spin, torque, mode))
    return (a[0] * b[1] - a[1] * b[0]) / (b @ b), _Point(coefficients, pitch, torque, yaw)


def _hopf(c: Array) -> Array:
    return c[1] * c[2] * c[3] - c[3] ** 2 - c[1] ** 2 * c[4]


def _residual(r, x, mode, curve, phase, anchor, tangent, step):
    """(residual (3,), point): (G, the curve's boundary function, the phase's condition:
    roll 0 at the start, the arclength while tracing, c3 at the tip)."""
    g, point = _turn(r, x, mode)
    c = point.coefficients
    boundary = jnp.where(curve == 0, _hopf(c), c[4])
    arc = tangent @ ((x - anchor) / SCALE) - step
    third = jnp.where(phase == _START, x[1], jnp.where(phase == _TIP, c[3], arc))
    return jnp.stack([g, boundary, third]), point


def _newton(r, x, mode, curve, phase, anchor, tangent, step):
    """(x, converged, point, gradients of (G, F) (2, 3)) after `NEWTON` iterations."""

    def iteration(state, _):
        x, _, _, _ = state
        jac, (value, point) = jax.jacfwd(
            lambda z: (lambda out: (out[0], out))(_residual(r, z, mode, curve, phase, anchor, tangent, step)),
            has_aux=True,
        )(x)
        change = jnp.linalg.solve(jac, value)
        ok = jnp.all(jnp.isfinite(change))
        return (jnp.where(ok, x - change, x), jnp.max(jnp.abs(change / SCALE)), point, jac[:2]), None

    zero = jnp.zeros(5)
    init = (x, jnp.inf, _Point(zero, 0.0, 0.0, 0.0), jnp.zeros((2, 3)))
    (x, last, point, rows), _ = jax.lax.scan(iteration, init, None, length=NEWTON)
    return x, last <= TOLERANCE, point, rows


def _tangent(rows: Array, previous: Array) -> Array:
    """The unit tangent (in the units of SCALE) of {G = 0, F = 0}, oriented along `previous`."""
    scaled = rows * SCALE
    t = jnp.cross(scaled[0], scaled[1])
    t = t / jnp.linalg.norm(t)
    return jnp.where(t @ previous < 0, -t, t)


class _State(NamedTuple):
    x: Array
    tangent: Array
    step: Array
    phase: Array
    count: Array
    monitor: Array  # c3 at x
    points: Array  # (STEPS, 4): speed, roll, steer, torque
    tip: Array  # (3,)
    tip_point: _Point


def _trace(r: reduced.Rig, start_speed, curve, mode: Mode):
    """(points (STEPS, 4), tip x (3,), tip data) of one boundary curve."""
    nan = jnp.full(4, jnp.nan)
    zero_point = _Point(jnp.zeros(5), jnp.zeros(()), jnp.zeros(()), jnp.zeros(()))

    def body(s: _State, _):
        tracing = s.phase == _TRACE
        guess = jnp.where(tracing, s.x + s.step * s.tangent * SCALE, s.x)
        x, ok, point, rows = _newton(r, guess, mode, curve, s.phase, s.x, s.tangent, s.step)
        c3 = point.coefficients[3]
        ok = ok & (x[0] > 0) & (jnp.abs(x[1]) < 1.4)
        crossed = tracing & ok & (c3 <= 0) & (s.count > 0)
        keep = ok & ~crossed & (s.phase != _TIP)
        record = jnp.where(keep, jnp.array([x[0], x[1], x[2], point.torque]), nan)
        points = s.points.at[jnp.minimum(s.count, STEPS - 1)].set(jnp.where(keep, record, s.points[s.count]))
        tangent = jnp.where(keep, _tangent(rows, s.tangent), s.tangent)
        # on crossing: start the tip's Newton from the linear interpolation of c3 to zero
        weight = s.monitor / jnp.where(s.monitor - c3 == 0, 1.0, s.monitor - c3)
        at_tip = s.phase == _TIP
        phase = jnp.where(
            s.phase == _STOPPED,
            _STOPPED,
            jnp.where(
                crossed,
                _TIP,
                jnp.where(keep, _TRACE, jnp.where(at_tip | (s.step > FIRST_STEP / 64), s.phase, _STOPPED)),
            ),
        )
        new_x = jnp.where(crossed, s.x + weight * (x - s.x), jnp.where(keep | (at_tip & ok), x, s.x))
        step = jnp.where(keep, jnp.minimum(1.5 * s.step, LARGEST_STEP), jnp.where(ok, s.step, s.step / 2))
        return _State(
            x=new_x,
            tangent=tangent,
            step=step,
            phase=phase,
            count=s.count + keep,
            monitor=jnp.where(keep, c3, s.monitor),
            points=points,
            tip=jnp.where(at_tip & ok, x, s.tip),
            tip_point=jax.tree.map(lambda a, b: jnp.where(at_tip & ok, a, b), point, s.tip_point),
        ), None

    init = _State(
        x=jnp.stack([start_speed, 0.0, 0.0]),
        tangent=jnp.array([0.0, 1.0, 0.0]),
        step=jnp.asarray(FIRST_STEP),
        phase=jnp.asarray(_START),
        count=jnp.asarray(0),
        monitor=jnp.asarray(jnp.inf),
        points=jnp.full((STEPS, 4), jnp.nan),
        tip=jnp.full(3, jnp.nan),
        tip_point=zero_point,
    )
    final, _ = jax.lax.scan(body, init, None, length=STEPS)
    return final.points, final.tip, final.tip_point


# --------------------------------------------------------------------------- upright speeds


def upright_speeds(r: reduced.Rig, mode: Mode) -> tuple[Array, Array]:
    """(weave, capsize) speeds [m/s] of upright running, from the Jacobian at speeds 0 and 1
    (the linear model's J(v) = [[0, I], [A0 + v^2 A2, v B1]]), bracketed on a speed grid and
    refined by bisection; NaN where absent. Only starting points: the continuation's first
    Newton solve makes them exact."""
    zero = jnp.zeros(())
    jacobians = jax.vmap(lambda s: state_jacobian(r, zero, zero, zero, s, zero, "driven"))(jnp.array([0.0, 1.0]))
    a0, b1 = jacobians[0, 2:, :2], jacobians[1, 2:, 2:]
    a2 = (jacobians[1, 2:, :2] - a0) * r.radii[0] ** 2  # per (m/s)^2

    def functions(v):
        top = jnp.concatenate([jnp.zeros((2, 2)), jnp.eye(2)], axis=1)
        j = jnp.concatenate([top, jnp.concatenate([a0 + v * v * a2, v * b1], axis=1)], axis=0)
        c = characteristic(j)
        return jnp.stack([_hopf(c), -c[4], c[3] / c[1]])

    grid = jnp.linspace(0.05, 20.0, 400)
    values = jax.vmap(functions)(grid)
    up_weave = (values[:-1, 0] < 0) & (values[1:, 0] >= 0) & (values[1:, 2] > 0)  # the pair turns stable
    first_weave = jnp.argmax(up_weave)
    floor = jnp.where(jnp.any(up_weave), first_weave, 0)
    up_capsize = (values[:-1, 1] < 0) & (values[1:, 1] >= 0) & (jnp.arange(399) >= floor)  # c4 turns negative

    def bisect(index, which):
        def halve(bounds, _):
            lo, hi = bounds
            mid = 0.5 * (lo + hi)
            same = jnp.sign(functions(mid)[which]) == jnp.sign(functions(lo)[which])
            return (jnp.where(same, mid, lo), jnp.where(same, hi, mid)), None

        (lo, hi), _ = jax.lax.scan(halve, (grid[index], grid[index + 1]), None, length=40)
        return 0.5 * (lo + hi)

    weave = jnp.where(jnp.any(up_weave), bisect(first_weave, 0), jnp.nan)
    capsize = jnp.where(jnp.any(up_capsize), bisect(jnp.argmax(up_capsize), 1), jnp.nan)
    del mode  # upright, the spin decouples: both modes share these speeds
    return weave, capsize


# --------------------------------------------------------------------------- the region


def _tip_residual(x, r, mode):
    g, point = _turn(r, x, mode)
    return jnp.stack([g, point.coefficients[4], point.coefficients[3]])


def _largest_roll(r, mode, points, tip, tip_found):
    """(largest roll, its speed): the tip's or an interior maximum's (envelope theorem)."""
    rolls = jnp.where(jnp.isnan(points[..., 1]), -jnp.inf, points[..., 1])  # (2, STEPS)
    best = jnp.unravel_index(jnp.argmax(rolls), rolls.shape)
    interior = points[best[0], best[1], :3]
    use_tip = tip_found & (tip[1] >= rolls[best])
    return jnp.where(use_tip, tip[1], interior[1]), jnp.where(use_tip, tip[0], interior[0])


def region(r: reduced.Rig, mode: Mode) -> TurnRegion:
    fixed = jax.lax.stop_gradient(r)  # nothing is differentiated through the continuation
    weave, capsize = upright_speeds(fixed, mode)
    starts = jnp.stack([jnp.where(jnp.isnan(weave), 1.0, weave), jnp.where(jnp.isnan(capsize), 1.0, capsize)])
    points, tips, tip_points = jax.vmap(lambda v, curve: _trace(fixed, v, curve, mode))(starts, jnp.arange(2))
    points = jnp.where(jnp.isnan(jnp.stack([weave, capsize]))[:, None, None], jnp.nan, points)
    # the tip: from the fold's end (the Hopf's where the fold has none)
    use_fold = jnp.all(jnp.isfinite(tips[1]))
    guess = jax.lax.stop_gradient(jnp.where(use_fold, tips[1], tips[0]))
    point = jax.tree.map(lambda a, b: jnp.where(use_fold, a[1], b[0]), tip_points, tip_points)
    found = jnp.all(jnp.isfinite(guess))
    tip = implicit_root(functools.partial(_tip_residual, mode=mode), jnp.where(found, guess, 1.0), r)
    tip = jnp.where(found, tip, jnp.nan)
    spin = tip[0] / r.radii[0]
    tip_turn = describe(
        r, tip[1], tip[2], point.pitch, spin, point.torque, point.yaw_rate_per_spin, found & jnp.isfinite(spin)
    )
    largest, largest_speed = _largest_roll(r, mode, points, tip, found)
    curves = [TurnCurve(*(points[i, :, k] for k in range(4))) for i in range(2)]
    return TurnRegion(
        hopf=curves[0], fold=curves[1], tip=tip_turn, largest_roll=largest, largest_roll_speed=largest_speed
    )


def _region_coast(r):
    return region(r, "coast")


def _region_driven(r):
    return region(r, "driven")


_KERNELS = {"coast": _region_coast, "driven": _region_driven}


def turn_region(bike: Benchmark | Multibody, mode: Mode = "coast") -> TurnRegion:
    """The region of stable steady turns at constant steer torque, in the (speed, roll) plane.

    Traces the weave Hopf and capsize fold curves by pseudo-arclength continuation from
    the upright weave and capsize speeds (roll 0) to the Bogdanov-Takens point where they
    meet (module docstring); `mode` "coast" (rear wheel free) or "driven" (its spin rate
    held). Returns a `TurnRegion`. Batched over the bicycle's batch shape; compiled once
    per mode. `largest_roll`, `largest_roll_speed` and the tip's speed, roll and steer are
    differentiable with respect to the bicycle (implicit differentiation).
    """
    check_mode("turn_region", mode)
    mb = check_inputs("turn_region", bike)
    return batch_apply(_KERNELS[mode], mb)
