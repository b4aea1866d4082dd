"""What one step of either driver (`adaptive`, `fixed`) comes to: the events located on its
dense output, the projection onto the constraints, and the status it leaves the run in.

One step-outcome function and one status selector serve both drivers, so that they stop
for the same reasons, in the same order of precedence (non-finite values, a failed
projection, the fall, a user event, a step too small), and report the same `event_time`:
the located time of an event or fall, else the time of the last state kept.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array

from .._core.results import RESULTS
from .._core.runge_kutta import interpolate
from .._core.tableaus import Tableau
from . import events as ev
from .field import PROJECTION_TOL, Drive, project

__all__ = ["RUNNING", "Outcome", "select_status", "step_outcome"]

RUNNING = -1  # the status of a run that goes on


def select_status(cases: Sequence[tuple[Any, Any]], otherwise: Any) -> Array:
    """The status of the first case whose condition holds, else `otherwise` (int32)."""
    status = otherwise
    for condition, result in reversed(cases):
        status = RESULTS.where(condition, result, status)
    return jnp.asarray(status, jnp.int32)


class Outcome(NamedTuple):
    """A step's end: time, projected state and event functions there; `keep` (the run moves
    there), `first` (the event that ended it: 0 the fall, 1 + i user event i) and
    `status` (RUNNING while it goes on); `stopped_at` the run's event time if it stopped."""

    t: Array
    y: Array
    g: Array
    keep: Array
    first: Array
    status: Array
    stopped_at: Array


def step_outcome(
    drive: Drive,
    tableau: Tableau,
    conditions: Callable[[Array, Array], Array],
    t: Array,
    y: Array,
    h: Array,
    k: Array,
    t1: Array,
    y1: Array,
    g0: Array,
    accept: Array,
    finite: Array,
    *,
    too_small: Array | bool = False,
    iterations: int | None = None,
) -> Outcome:
    """The outcome of a step from (t, y) of size h with stages k to (t1, y1), accepted by
    the driver (`accept`) with finite values (`finite`); `g0` the event functions at t.

    The events are watched on the step's end before the projection (the pitch off by the
    local error) and located on the dense output (`events.locate`, `iterations` as there);
    a NaN event function stops the run as `non_finite` (it could never fire)."""
    g1 = conditions(t1, y1)
    conditions_finite = jnp.all(jnp.isfinite(g1))
    hit = accept & finite & conditions_finite & ev.triggered(g0, g1)
    any_hit = jnp.any(hit)

    def located(_: None) -> tuple[Array, Array, Array]:
        def g_at(theta: Array) -> Array:
            return conditions(t + theta * h, interpolate(tableau, y, h, k, theta))

        theta = ev.locate(g_at, g0, g1, hit, h, iterations)
        first = jnp.argmin(jnp.where(hit, theta, jnp.inf)).astype(jnp.int32)
        return t + theta[first] * h, interpolate(tableau, y, h, k, theta[first]), first

    def step_end(_: None) -> tuple[Array, Array, Array]:
        return t1, y1, jnp.asarray(0, jnp.int32)

    t_e, y_e, first = jax.lax.cond(any_hit, located, step_end, None)
    y_e, gap = project(drive, t_e, y_e)
    projected = gap <= PROJECTION_TOL
    keep = accept & finite & conditions_finite & projected
    stop = any_hit & projected
    status = select_status(
        [
            (~finite | (accept & ~conditions_finite), RESULTS.non_finite),
            (accept & ~projected, RESULTS.projection_failed),
            (stop & (first == 0), RESULTS.fallen),
            (stop, RESULTS.event),
            (too_small, RESULTS.step_too_small),
        ],
        RUNNING,
    )
    return Outcome(
        t=jnp.where(keep, t_e, t), y=jnp.where(keep, y_e, y), g=jnp.where(keep, g1, g0), keep=keep,
        first=first, status=status, stopped_at=jnp.where(keep, t_e, t),
    )  # fmt: skip
