"""Events that end a run: the fall, and user conditions in the style of diffrax's `Event`.

An event function `g(t, state)` is watched at every accepted step's end; when it changes
sign within a step (a bool: when it becomes True), the crossing is located on the step's
dense output by the Illinois method (a safeguarded regula falsi, bracket kept), to
`TIME_TOL`, and the run stops there: the state at the event is the dense output at the
bracket's far side (the first point past the crossing, so a fall has |roll| >=
`fall_angle`), projected onto the constraints. The earliest of several events wins.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array

from .._multibody import reduced as reduced

__all__ = ["Event", "EventState", "event_functions", "locate", "triggered"]

TIME_TOL = 1e-12  # [s] the located event's bracket (relative to the step: 1e-14 of it at least)
_MAX_ITERATIONS = 100


class EventState(NamedTuple):
    """What a user event's condition sees: the partitioned state by name (scalars).

    `x`, `y` [m] rear contact point in the global axes (X forward, Y left); `heading`
    [rad] rear frame yaw, positive turning right (Meijaard's); `roll`, `steer`, `pitch`
    [rad]; `rear_spin`, `front_spin` [rad] wheel angles relative to their frames;
    `roll_rate`, `steer_rate`, `rear_spin_rate` [rad/s] (the drive's spin rate in mode
    "driven")."""

    x: Array
    y: Array
    heading: Array
    roll: Array
    steer: Array
    pitch: Array
    rear_spin: Array
    front_spin: Array
    roll_rate: Array
    steer_rate: Array
    rear_spin_rate: Array


@dataclasses.dataclass(frozen=True)
class Event:
    """A user event for `simulate(..., events=[...])`, like diffrax's `Event`.

    `condition(t, state)` gets the time [s] and an `EventState`, and returns a real scalar
    (the event is where it changes sign, located on the dense output) or a bool (where it
    becomes True). The run ends there with status `RESULTS.event` and `event_index` the
    event's position in the list. `name` is only for messages. The condition is a static
    argument: a new function compiles anew (define it once, at module level).

    !!! example
        >>> steer_limit = Event(lambda t, s: 0.5 - abs(s.steer), name="steer limit")
    """

    condition: Callable[[Array, EventState], Any]
    name: str | None = None


def _state(y: Array, spin_rate: Array) -> EventState:
    rear = y[reduced.REAR_SPIN_RATE] if y.shape[0] > reduced.REAR_SPIN_RATE else spin_rate
    return EventState(
        x=y[reduced.X], y=y[reduced.Y], heading=-y[reduced.YAW], roll=y[reduced.LEAN], steer=y[reduced.STEER],
        pitch=y[reduced.PITCH], rear_spin=y[reduced.REAR_SPIN], front_spin=y[reduced.FRONT_SPIN],
        roll_rate=y[reduced.LEAN_RATE], steer_rate=y[reduced.STEER_RATE], rear_spin_rate=rear,
    )  # fmt: skip


def _as_float(index: int, event: Event, out: Any) -> Array:
    """A condition's output as a float whose sign change is the event (checked at trace time)."""
    label = f"events[{index}]" + (f" ({event.name})" if event.name else "")
    if isinstance(out, (str, bytes)) or out is None:
        raise TypeError(f"{label}: the condition must return a real scalar or a bool, got {out!r}")
    array = jnp.asarray(out)
    if array.shape != ():
        raise ValueError(f"{label}: the condition must return a scalar, got shape {array.shape}")
    if array.dtype == jnp.bool_:
        return jnp.where(array, -1.0, 1.0)  # True is "past the event"
    if not (jnp.issubdtype(array.dtype, jnp.floating) or jnp.issubdtype(array.dtype, jnp.integer)):
        raise TypeError(f"{label}: the condition must return a real scalar or a bool, got dtype {array.dtype}")
    return array.astype(jnp.float64)


def event_functions(fall_angle: Array, events: Sequence[Event], spin_rate: Array) -> Callable[[Array, Array], Array]:
    """g(t, y) (1 + len(events),): the fall (`fall_angle^2 - roll^2`, negative past the
    fall) first, then the user conditions."""

    def g(t: Array, y: Array) -> Array:
        fall = fall_angle**2 - y[reduced.LEAN] ** 2
        state = _state(y, spin_rate)
        users = [_as_float(i, e, e.condition(t, state)) for i, e in enumerate(events)]
        return jnp.stack([fall, *users])

    return g


def triggered(g0: Array, g1: Array) -> Array:
    """Which event functions changed sign over a step (from nonzero g0)."""
    return ((g0 > 0) & (g1 <= 0)) | ((g0 < 0) & (g1 >= 0))


def locate(
    g_at: Callable[[Array], Array], g0: Array, g1: Array, hit: Array, h: Array, iterations: int | None = None
) -> Array:
    """theta in (0, 1] of each hit event's crossing within a step of size h [s] (1 where
    not hit): the far side of an Illinois bracket [a, b], `g_at(theta)` the event
    functions (m,) on the dense output at a scalar theta. With `iterations` None, until
    the bracket is below TIME_TOL (a `while_loop`: under vmap it runs only while some run
    is locating); else that many iterations (a `fori_loop`, reverse-differentiable)."""
    tol = jnp.maximum(TIME_TOL / jnp.abs(h), 1e-14)

    def cond(carry):
        a, b, _, _, _, i = carry
        return jnp.any(hit & (b - a > tol)) & (i < _MAX_ITERATIONS)

    def body(carry):
        a, b, ga, gb, side, i = carry
        # Illinois: halve the weight of the end kept last time (side: +1 a kept, -1 b kept)
        wa = jnp.where(side == 1, 0.5, 1.0) * ga
        wb = jnp.where(side == -1, 0.5, 1.0) * gb
        secant = (a * wb - b * wa) / jnp.where(wb != wa, wb - wa, 1.0)
        m = jnp.where((secant > a) & (secant < b), secant, 0.5 * (a + b))
        m = jnp.where(b - a > 4 * tol, m, 0.5 * (a + b))  # finish by bisection
        gm = jnp.diagonal(jax.vmap(g_at)(m))  # event j at its own theta_j
        same_as_a = jnp.sign(gm) == jnp.sign(ga)
        active = hit & (b - a > tol)
        a, ga = jnp.where(active & same_as_a, m, a), jnp.where(active & same_as_a, gm, ga)
        b, gb = jnp.where(active & ~same_as_a, m, b), jnp.where(active & ~same_as_a, gm, gb)
        side = jnp.where(same_as_a, -1, 1).astype(jnp.int32)
        return a, b, ga, gb, side, i + 1

    zeros, ones = jnp.zeros_like(g0), jnp.ones_like(g0)
    init = (zeros, ones, g0, g1, jnp.zeros(g0.shape, jnp.int32), jnp.asarray(0))
    if iterations is None:
        _, b, *_ = jax.lax.while_loop(cond, body, init)
    else:
        _, b, *_ = jax.lax.fori_loop(0, iterations, lambda _, carry: body(carry), init)
    return jnp.where(hit, b, 1.0)
