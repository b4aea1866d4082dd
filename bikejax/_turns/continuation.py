"""Pseudo-arclength continuation of the boundary curves of the region of stable steady
turns (method: docs/steady_turns.md; the region itself: `region`).

A turn is x = (speed v [m/s], roll, steer [rad]) with the balance residual G(x), zero where
some steer torque holds it (`steady`), and the quartic of its four eigenvalues (`eigen`).
`trace` follows one curve {G = 0, F = 0} (F the Hurwitz determinant H3 on the weave Hopf
curve, c4 on the capsize fold) from roll 0 by a predictor along the tangent and Newton on
(G, F, the arclength condition) with a forward-difference Jacobian, to the
Bogdanov-Takens point where c3 turns zero, refining an interior maximum of the roll.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .._core.checks import Mode
from .._multibody import reduced as reduced
from .eigen import characteristic, state_jacobian
from .steady import balance, held_torque

__all__ = [
    "CONDITIONS", "STEPS", "Point", "conditions", "curve_functions", "evaluate", "hopf", "solve", "trace", "zero_point",
]  # fmt: skip

STEPS = 48  # continuation steps per curve (bounded loop)
NEWTON = 4  # Newton iterations per step
SCALE = np.array([1.0, 0.1, 0.1])  # arclength units of (speed [m/s], roll, steer [rad])
FIRST_STEP, LARGEST_STEP = 0.1, 0.5  # arclength steps, in the units of SCALE
DIFFERENCE = 1e-7  # the corrector's forward-difference step, in the units of SCALE
TOLERANCE = 1e-9  # on the last Newton step, in the units of SCALE
START, TRACE, TIP, PEAK, STOPPED = 0, 1, 2, 3, 4  # phases of `trace`


class Point(NamedTuple):
    """A turn at x = (v, roll, steer): the balance residual and what the region needs."""

    balance: Array  # G: zero where a steer torque holds the turn
    coefficients: Array  # (1, c1, c2, c3, c4) of the four eigenvalues' quartic
    pitch: Array
    torque: Array
    yaw_rate_per_spin: Array


@functools.partial(jax.jit, static_argnames="mode")
def evaluate(r: reduced.Rig, x: Array, mode: Mode) -> Point:
    """The turn at x = (v, roll, steer) with the least-squares torque (exact where G = 0)."""
    spin = x[0] / r.radii[0]
    bal = balance(r, x[1], x[2])
    torque, residual = held_torque(bal, spin)
    coefficients = characteristic(state_jacobian(r, x[1], x[2], bal.pitch, spin, torque, mode))
    return Point(residual / (bal.b @ bal.b), coefficients, bal.pitch, torque, bal.yaw_rate_per_spin)


def hopf(c: Array) -> Array:
    return c[1] * c[2] * c[3] - c[3] ** 2 - c[1] ** 2 * c[4]


CONDITIONS = ("balance", "hopf", "fold", "c3", "plane")  # the rows of `conditions`


def conditions(point: Point, x: Array, plane: Array, level: Array) -> Array:
    """(G, H3, c4, c3, plane . x - level) of the turn at x: the equations every boundary
    point, tip and corner of the region solves three of (`solve`)."""
    c = point.coefficients
    return jnp.stack([point.balance, hopf(c), c[4], c[3], plane @ x - level])


def solve(r: reduced.Rig, x: Array, mode: Mode, rows: Array, plane: Array, level: Array) -> tuple:
    """(x, converged, the `conditions` (5,) and their Jacobian (5, 3), the `Point`), the
    last three at the last iterate (within the last step, `TOLERANCE`, of x), after
    `NEWTON` Newton iterations on the three `conditions` of indices `rows` from x: e.g.
    (G, F, the arclength) for a continuation step, (G, H3, c4) where a Hopf and a fold
    curve meet, (G, F, v - v_edge) for a curve's corner with the map's speed edge. The
    Jacobian is a forward difference (as `newton`; the plane's row is exact)."""
    offsets = jnp.concatenate([jnp.zeros((1, 3)), DIFFERENCE * jnp.diag(SCALE)])

    def iteration(state, _):
        x = state[0]
        points = jax.vmap(lambda dx: evaluate(r, x + dx, mode))(offsets)
        values = jax.vmap(lambda p, dx: conditions(p, x + dx, plane, level))(points, offsets)
        jacobian = ((values[1:] - values[0]) / (DIFFERENCE * SCALE)[:, None]).T.at[4].set(plane)  # (5, 3)
        change = jnp.linalg.solve(jacobian[rows], values[0][rows])
        ok = jnp.all(jnp.isfinite(change))
        step = jnp.where(ok, jnp.max(jnp.abs(change / SCALE)), jnp.inf)
        return (jnp.where(ok, x - change, x), step, values[0], jacobian, jax.tree.map(lambda a: a[0], points)), None

    init = (x, jnp.inf, jnp.zeros(5), jnp.zeros((5, 3)), zero_point())
    (x, last, values, jacobian, point), _ = jax.lax.scan(iteration, init, None, length=NEWTON)
    return x, last <= TOLERANCE, values, jacobian, point


def curve_functions(point: Point, curve) -> Array:
    """(G, the curve's boundary function: H3 or c4, c3)."""
    c = point.coefficients
    return jnp.stack([point.balance, jnp.where(curve == 0, hopf(c), c[4]), c[3]])


def newton(r, x, mode, curve, phase, anchor, tangent, step):
    """(x, converged, point, gradients of (G, F) (2, 3)) after `NEWTON` iterations on (G, F,
    the phase's condition: roll 0 at the start, the arclength while tracing, c3 at the
    tip). The Jacobian of (G, F, c3) is a forward difference (values only, one vmapped
    evaluation of 4 points: compiling the exact one, second derivatives of the equations
    of motion, costs minutes); the root's accuracy is that of the residual regardless."""
    offsets = jnp.concatenate([jnp.zeros((1, 3)), DIFFERENCE * jnp.diag(SCALE)])

    def iteration(state, _):
        x = state[0]
        points = jax.vmap(lambda dx: evaluate(r, x + dx, mode))(offsets)
        values = jax.vmap(lambda p: curve_functions(p, curve))(points)  # (4, 3)
        rows = (values[1:] - values[0]).T / (DIFFERENCE * SCALE)  # (3, 3): d(G, F, c3) / dx
        arc = tangent / SCALE
        third_row = jnp.where(phase == START, jnp.array([0.0, 1.0, 0.0]), jnp.where(phase == TIP, rows[2], arc))
        third = jnp.where(phase == START, x[1], jnp.where(phase == TIP, values[0, 2], arc @ (x - anchor) - step))
        jacobian = jnp.stack([rows[0], rows[1], third_row])
        change = jnp.linalg.solve(jacobian, jnp.stack([values[0, 0], values[0, 1], third]))
        ok = jnp.all(jnp.isfinite(change))
        point = jax.tree.map(lambda a: a[0], points)
        return (
            jnp.where(ok, x - change, x),
            jnp.where(ok, jnp.max(jnp.abs(change / SCALE)), jnp.inf),
            point,
            rows[:2],
        ), None

    init = (x, jnp.inf, zero_point(), jnp.zeros((2, 3)))
    (x, last, point, rows), _ = jax.lax.scan(iteration, init, None, length=NEWTON)
    return x, last <= TOLERANCE, point, rows


def zero_point() -> Point:
    zero = jnp.zeros(())
    return Point(zero, jnp.zeros(5), zero, zero, zero)


def curve_tangent(rows: Array, previous: Array) -> Array:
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
    count: Array  # type: ignore[assignment]  # shadows tuple.count
    monitor: Array  # c3 at x
    points: Array  # (STEPS, 4): speed, roll, steer, torque
    tip: Array  # (3,)
    tip_point: Point
    peak_anchor: Array  # (3,) the last point before the roll's maximum on the curve
    peak_tangent: Array  # (3,) the tangent there
    bracket: Array  # (4,) arclength and tangent roll component on either side of the maximum
    peak: Array  # (3,) the maximum (NaN if the roll has none inside the curve)


def trace(r: reduced.Rig, start_speed, curve, mode: Mode):
    """(points (STEPS, 4), tip x (3,), tip data, peak x (3,)) of one boundary curve.

    Phases: START (Newton at roll 0), TRACE (predictor-corrector steps until c3 <= 0),
    TIP (Newton on (G, F, c3) from the crossing), then PEAK where the curve's roll has an
    interior maximum (bracketed while tracing by the tangent's roll component turning
    negative): false position (Illinois) on that component along the arclength from the
    last point before it, each trial point corrected onto the curve."""

    def body(s: _State, _):
        tracing, peaking = s.phase == TRACE, s.phase == PEAK
        lo, f_lo, hi, f_hi = (s.bracket[i] for i in range(4))
        sigma = jnp.where(f_lo != f_hi, lo - f_lo * (hi - lo) / jnp.where(f_lo != f_hi, f_hi - f_lo, 1.0), lo)
        anchor = jnp.where(peaking, s.peak_anchor, s.x)
        direction = jnp.where(peaking, s.peak_tangent, s.tangent)
        length = jnp.where(peaking, sigma, s.step)
        guess = jnp.where(tracing | peaking, anchor + length * direction * SCALE, s.x)
        newton_phase = jnp.where(peaking, TRACE, s.phase)
        x, ok, point, rows = newton(r, guess, mode, curve, newton_phase, anchor, direction, length)
        tangent = curve_tangent(rows, direction)
        c3 = point.coefficients[3]
        ok = ok & (x[0] > 0) & (jnp.abs(x[1]) < 1.4)
        crossed = tracing & ok & (c3 <= 0)
        keep = ok & ~crossed & ((s.phase == START) | tracing)
        record = jnp.array([x[0], x[1], x[2], point.torque])
        points = s.points.at[jnp.minimum(s.count, STEPS - 1)].set(jnp.where(keep, record, s.points[s.count]))
        at_tip = s.phase == TIP
        # a maximum of the roll between the previous point and this one (the first only)
        found_peak = keep & tracing & (s.tangent[1] > 0) & (tangent[1] <= 0) & jnp.isnan(s.bracket[0])
        # false position with the Illinois halving of the retained side's value
        side = tangent[1] > 0
        illinois = jnp.where(
            side, jnp.array([sigma, tangent[1], hi, 0.5 * f_hi]), jnp.array([lo, 0.5 * f_lo, sigma, tangent[1]])
        )
        bracket = jnp.where(
            found_peak,
            jnp.stack([0.0, s.tangent[1], s.step, tangent[1]]),
            jnp.where(peaking & ok, illinois, s.bracket),
        )
        # on crossing: the tip's Newton starts from the linear interpolation of c3 to zero
        weight = s.monitor / jnp.where(s.monitor - c3 == 0, 1.0, s.monitor - c3)
        failed = ~ok & ((s.phase == START) | tracing) & (s.step <= FIRST_STEP / 64)
        after_tip = jnp.where(jnp.isnan(s.bracket[0]), STOPPED, PEAK)
        phase = jnp.where(
            crossed,
            TIP,
            jnp.where(
                keep,
                TRACE,
                jnp.where(failed | (peaking & ~ok), STOPPED, jnp.where(at_tip & ok, after_tip, s.phase)),
            ),
        )
        progress = jnp.all(jnp.isfinite(x))
        new_x = jnp.where(crossed, s.x + weight * (x - s.x), jnp.where(keep | (at_tip & progress), x, s.x))
        return _State(
            x=new_x,
            tangent=jnp.where(keep, tangent, s.tangent),
            step=jnp.where(keep, jnp.minimum(1.5 * s.step, LARGEST_STEP), jnp.where(ok, s.step, s.step / 2)),
            phase=phase,
            count=s.count + keep,
            monitor=jnp.where(keep, c3, s.monitor),
            points=points,
            tip=jnp.where(at_tip & ok, x, s.tip),
            tip_point=jax.tree.map(lambda a, b: jnp.where(at_tip & ok, a, b), point, s.tip_point),
            peak_anchor=jnp.where(found_peak, s.x, s.peak_anchor),
            peak_tangent=jnp.where(found_peak, s.tangent, s.peak_tangent),
            bracket=bracket,
            peak=jnp.where(peaking & ok, x, s.peak),
        ), None

    nan3 = jnp.full(3, jnp.nan)
    init = _State(
        x=jnp.stack([start_speed, 0.0, 0.0]),
        tangent=jnp.array([0.0, 1.0, 0.0]),
        step=jnp.asarray(FIRST_STEP),
        phase=jnp.asarray(START),
        count=jnp.asarray(0),
        monitor=jnp.asarray(jnp.inf),
        points=jnp.full((STEPS, 4), jnp.nan),
        tip=nan3,
        tip_point=zero_point(),
        peak_anchor=nan3,
        peak_tangent=nan3,
        bracket=jnp.full(4, jnp.nan),
        peak=nan3,
    )
    final, _ = jax.lax.scan(body, init, None, length=STEPS)
    return final.points, final.tip, final.tip_point, final.peak
