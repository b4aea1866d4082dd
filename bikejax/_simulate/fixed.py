"""The fixed-step driver: classical RK4 in `lax.scan`, the projection after every step,
events located on RK4's continuous extension.

The step count is static (`n_save * save_every`), so the run is one `lax.scan`: forward-
and reverse-mode differentiable (each step is checkpointed: reverse mode keeps the carry,
not every scalar). `dt` and everything else are traced.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array

from .._core.results import RESULTS
from .._core.runge_kutta import fixed_scan, rk_stages, step_end
from .._core.tableaus import RK4
from .adaptive import Run
from .field import Drive, vector_field
from .outcome import RUNNING, select_status, step_outcome

__all__ = ["LOCATE_ITERATIONS", "integrate_fixed"]

LOCATE_ITERATIONS = 40  # Illinois iterations for an event within a step (a fixed count: differentiable)


class _Carry(NamedTuple):
    t: Array
    y: Array
    g: Array
    status: Array
    event_time: Array
    event_index: Array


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
    def step(c: _Carry) -> _Carry:
        k = rk_stages(rhs, RK4, c.t, c.y, dt)
        y1 = step_end(RK4, c.y, dt, k)
        running = c.status == RUNNING
        finite = jnp.all(jnp.isfinite(y1))
        out = step_outcome(
            drive, RK4, conditions, c.t, c.y, dt, k, c.t + dt, y1, c.g, running, finite, iterations=LOCATE_ITERATIONS
        )
        stopped = running & (out.status != RUNNING)
        return _Carry(
            t=out.t,
            y=out.y,
            g=out.g,
            status=jnp.where(running, out.status, c.status),
            event_time=jnp.where(stopped, out.stopped_at, c.event_time),
            event_index=jnp.where(stopped & out.keep, out.first, c.event_index).astype(jnp.int32),
        )

    t0 = jnp.asarray(t0, jnp.float64)
    init = _Carry(
        t=t0,
        y=y0,
        g=conditions(t0, y0),
        status=jnp.asarray(RUNNING, jnp.int32),
        event_time=jnp.asarray(jnp.nan),
        event_index=jnp.asarray(-1, jnp.int32),
    )
    final, (ts, ys) = fixed_scan(step, init, n_save, save_every, unroll, emit=lambda c: (c.t, c.y))
    status = select_status([(final.status != RUNNING, final.status)], RESULTS.ok)
    n_steps = jnp.asarray(n_save * save_every, jnp.int32)
    return Run(
        t=jnp.concatenate([t0[None], ts]),
        y=jnp.concatenate([y0[None], ys]),
        status=status,
        event_time=final.event_time,
        event_index=final.event_index,
        steps=jnp.where(status == RESULTS.ok, n_steps, jnp.round((final.t - t0) / dt).astype(jnp.int32)),
        rejected=jnp.asarray(0, jnp.int32),
    )
