"""The fixed-step driver: classical RK4 in `lax.scan`, the projection after every step,
events located on RK4's continuous extension.

The step count is static (`n_save * save_every`), so the run is one `lax.scan`: forward-
and reverse-mode differentiable (each step is checkpointed: reverse mode keeps the carry,
not every scalar). `dt` and everything else are traced.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

import jax
import jax.numpy as jnp
from jaxtyping import Array

from .._core.results import RESULTS
from . import events as ev
from .adaptive import Run
from .field import PROJECTION_TOL, Drive, project, vector_field
from .solvers import interpolate, rk_stages, step_end
from .tableaus import RK4

__all__ = ["LOCATE_ITERATIONS", "integrate_fixed"]

LOCATE_ITERATIONS = 40  # Illinois iterations for an event within a step (a fixed count: differentiable)


def integrate_fixed(
    drive: Drive,
    y0: Array,
    dt: Array,
    n_save: int,
    save_every: int,
    conditions: Callable[[Array, Array], Array],
    unroll: int = 1,
    t0: Array | float = 0.0,
) -> Run:
    """`n_save * save_every` RK4 steps of size dt from (t0, y0), saving (t0, y0) and every
    `save_every`-th step's end (n_save + 1 samples). A run that stops (event, failure)
    repeats its final state and time in the later samples."""
    rhs = vector_field(drive)

    @functools.partial(jax.checkpoint, prevent_cse=False)
    def step(carry, _):
        t, y, g, status, event_time, event_index = carry
        k = rk_stages(rhs, RK4, t, y, dt)
        t1 = t + dt
        y1 = step_end(RK4, y, dt, k)
        finite = jnp.all(jnp.isfinite(y1))
        g1 = conditions(t1, y1)  # events before the projection (the pitch off by the local error)
        running = status == RESULTS.ok
        hit = running & finite & ev.triggered(g, g1)
        any_hit = jnp.any(hit)

        def located(_):
            g_at = lambda theta: conditions(t + theta * dt, interpolate(RK4, y, dt, k, theta))  # noqa: E731
            theta = ev.locate(g_at, g, g1, hit, dt, LOCATE_ITERATIONS)
            first = jnp.argmin(jnp.where(hit, theta, jnp.inf))
            return t + theta[first] * dt, interpolate(RK4, y, dt, k, theta[first]), first.astype(jnp.int32)

        t_e, y_e, first = jax.lax.cond(any_hit, located, lambda _: (t1, y1, jnp.asarray(0, jnp.int32)), None)
        y_e, gap = project(drive, t_e, y_e)
        projected = gap <= PROJECTION_TOL
        keep = running & finite & projected
        any_hit = any_hit & projected
        new_status = jnp.where(
            ~finite,
            RESULTS.non_finite,
            jnp.where(
                ~projected,
                RESULTS.projection_failed,
                jnp.where(any_hit, jnp.where(first == 0, RESULTS.fallen, RESULTS.event), RESULTS.ok),
            ),
        )
        status_out = jnp.where(running, new_status, status).astype(jnp.int32)
        stopped = running & (new_status != RESULTS.ok)
        return (
            jnp.where(keep, t_e, t),
            jnp.where(keep, y_e, y),
            jnp.where(keep, g1, g),
            status_out,
            jnp.where(stopped, jnp.where(any_hit, t_e, t1), event_time),
            jnp.where(running & any_hit, first, event_index).astype(jnp.int32),
        ), None

    def save(carry, _):
        carry, _ = jax.lax.scan(step, carry, None, length=save_every, unroll=unroll)
        return carry, (carry[0], carry[1])

    def step_and_keep(carry, _):
        carry, _ = step(carry, None)
        return carry, (carry[0], carry[1])

    def save_each(carry, _):  # save_every = 1: chunks of steps (a scan emitting every step is slower)
        return jax.lax.scan(step_and_keep, carry, None, length=chunk, unroll=unroll)

    t0 = jnp.asarray(t0, jnp.float64)
    init = (
        t0,
        y0,
        conditions(t0, y0),
        jnp.asarray(RESULTS.ok, jnp.int32),
        jnp.asarray(jnp.nan),
        jnp.asarray(-1, jnp.int32),
    )
    if save_every == 1:
        chunk = math.gcd(n_save, 10)
        final, (ts, ys) = jax.lax.scan(save_each, init, None, length=n_save // chunk)
        ts, ys = ts.reshape(-1), ys.reshape(-1, y0.shape[0])
    else:
        final, (ts, ys) = jax.lax.scan(save, init, None, length=n_save)
    n_steps = jnp.asarray(n_save * save_every, jnp.int32)
    return Run(
        t=jnp.concatenate([t0[None], ts]),
        y=jnp.concatenate([y0[None], ys]),
        status=final[3],
        event_time=final[4],
        event_index=final[5],
        steps=jnp.where(final[3] == RESULTS.ok, n_steps, jnp.round((final[0] - t0) / dt).astype(jnp.int32)),
        rejected=jnp.asarray(0, jnp.int32),
    )
