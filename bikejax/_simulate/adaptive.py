"""The adaptive driver: error-controlled steps, the constraint projection after every
accepted step, output at given times by dense output, events.

The run is a `lax.scan` over chunks of `SAVE_CHUNK` save times whose body steps (a
`lax.while_loop`) until the last step covers the chunk's last save time; each accepted
step writes the chunk's save times it covers, by its dense output, into a chunk-sized
buffer. So the samples come out of the scan, and the loop carries only that small buffer.
Under `vmap` the loop body runs while any run of the batch is stepping, and every carried
array is selected member by member at each iteration: a whole output buffer in the carry
made a batch of 1024 runs 15x slower, and one loop per save time made every batched
iteration wait for the union of all members' steps (`docs/integrator.md`).

Every argument but the tableau, the vector field's static specs and the event functions
is a traced value: `t_final`, the tolerances, `max_steps`, the initial state and the save
times change without a new compile. Under `jax.vmap` every run keeps its own step size,
status and step count, and stops on its own (a finished run's carry no longer changes).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array

from .._core.results import RESULTS
from .._core.runge_kutta import error_norm, interpolate, rk_stages, step_end
from .._core.tableaus import Tableau
from .controller import PIController, propose_step
from .field import Drive, vector_field
from .outcome import RUNNING, select_status, step_outcome

__all__ = ["Run", "integrate_adaptive"]

MIN_STEP = 1e-12  # [s] relative to max(1, |t|): smaller proposed steps end the run (step_too_small)
SAVE_CHUNK = 16  # save times per scan iteration: the loop's output buffer


class Run(NamedTuple):
    """A driver's output: save times and states (n_save, n), status and event time (NaN
    when none), the event's index (-1 none, 0 the fall, 1 + i user event i), accepted and
    rejected step counts."""

    t: Array
    y: Array
    status: Array
    event_time: Array
    event_index: Array
    steps: Array
    rejected: Array


class _Carry(NamedTuple):
    t: Array
    y: Array
    h: Array  # the next step to try
    err_prev: Array
    g: Array
    status: Array
    event_time: Array
    event_index: Array
    steps: Array
    rejected: Array
    step_t: Array  # the last accepted step: its start, size, start state and stages
    step_h: Array
    step_y: Array
    step_k: Array


def integrate_adaptive(
    drive: Drive,
    tableau: Tableau,
    y0: Array,
    t_final: Array,
    controller: PIController,
    max_steps: Array,
    h0: Array,
    conditions: Callable[[Array, Array], Array],
    save_t: Array,
) -> Run:
    """Integrate from (0, y0) to t_final; `conditions(t, y)` the event functions
    (`events.event_functions`), `save_t` (n_save,) nondecreasing save times."""
    rhs = vector_field(drive)
    t0 = jnp.zeros((), jnp.float64)

    def body(c: _Carry) -> _Carry:
        remaining = t_final - c.t
        last = c.h >= remaining
        h = jnp.where(last, remaining, c.h)
        k = rk_stages(rhs, tableau, c.t, c.y, h)
        y1 = step_end(tableau, c.y, h, k)
        err = error_norm(tableau, c.y, y1, h, k, controller.rtol, controller.atol)
        field_ok = jnp.all(jnp.isfinite(k[0]))  # f at the (finite) current state
        accept = (err <= 1.0) & field_ok
        h_next = propose_step(controller, tableau, h, jnp.where(field_ok, err, jnp.inf), c.err_prev)
        h_next = jnp.where(accept & last, c.h, h_next)  # the final, shortened step does not set the size
        too_small = ~accept & (h_next < MIN_STEP * jnp.maximum(1.0, jnp.abs(c.t)))
        t1 = jnp.where(last, t_final, c.t + h)
        out = step_outcome(
            drive, tableau, conditions, c.t, c.y, h, k, t1, y1, c.g, accept, field_ok, too_small=too_small
        )
        stopped = out.status != RUNNING
        return _Carry(
            t=out.t,
            y=out.y,
            h=h_next,
            err_prev=jnp.where(accept, jnp.maximum(err, 1e-4), c.err_prev),
            g=out.g,
            status=out.status,
            event_time=jnp.where(stopped, out.stopped_at, c.event_time),
            event_index=jnp.where(out.keep & stopped, out.first, c.event_index).astype(jnp.int32),
            steps=c.steps + accept,
            rejected=c.rejected + ~accept,
            step_t=jnp.where(out.keep, c.t, c.step_t),
            step_h=jnp.where(out.keep, h, c.step_h),
            step_y=jnp.where(out.keep, c.y, c.step_y),
            step_k=jnp.where(out.keep, k, c.step_k),
        )

    def running(c: _Carry) -> Array:
        return (c.status == RUNNING) & (c.t < t_final) & (c.steps + c.rejected < max_steps)

    def dense(t_start: Array, h: Array, y_start: Array, k: Array, ts: Array, t_end: Array, y_end: Array) -> Array:
        """The states at the times `ts` (m,) inside the step [t_start, t_end]: by dense
        output, and at its end the projected `y_end`."""
        theta = jnp.clip((ts - t_start) / jnp.where(h > 0, h, 1.0), 0.0, 1.0)
        inside = jax.vmap(lambda th: interpolate(tableau, y_start, h, k, th))(theta)
        return jnp.where(((h > 0) & (ts < t_end))[:, None], inside, y_end)

    def flush(c: _Carry, ts: Array, buffer: Array, written: Array) -> tuple[Array, Array]:
        """Write the save times `ts` that the last kept step covers (up to `c.t`) into the
        buffer, by its dense output from the carry: the step's values are read from the
        loop's carried arrays, not recomputed inside the interpolation's kernels."""
        write = ~written & (ts <= c.t)
        values = dense(c.step_t, c.step_h, c.step_y, c.step_k, ts, c.t, c.y)
        return jnp.where(write[:, None], values, buffer), written | write

    def stepping(state: tuple[_Carry, Array, Array, Array]) -> tuple[_Carry, Array, Array, Array]:
        """The save times the last step covers, then one step."""
        c, ts, buffer, written = state
        buffer, written = flush(c, ts, buffer, written)
        return body(c), ts, buffer, written

    def chunk(c: _Carry, ts: Array) -> tuple[_Carry, tuple[Array, Array]]:
        """The samples at the save times `ts` (SAVE_CHUNK,), nondecreasing."""
        empty = (jnp.zeros((ts.shape[0], c.y.shape[0]), c.y.dtype), jnp.zeros(ts.shape, bool))
        c, _, buffer, written = jax.lax.while_loop(
            lambda state: running(state[0]) & (state[0].t < ts[-1]), stepping, (c, ts, *empty)
        )
        buffer, written = flush(c, ts, buffer, written)  # the last step's
        # save times after a stop: the final time and state
        return c, (jnp.where(written, ts, c.t), jnp.where(written[:, None], buffer, c.y))

    n_stages = len(tableau.c)
    init = _Carry(
        t=t0,
        y=y0,
        h=jnp.minimum(h0, t_final),
        err_prev=jnp.ones(()),
        g=conditions(t0, y0),
        status=jnp.asarray(RUNNING, jnp.int32),
        event_time=jnp.asarray(jnp.nan),
        event_index=jnp.asarray(-1, jnp.int32),
        steps=jnp.asarray(0, jnp.int32),
        rejected=jnp.asarray(0, jnp.int32),
        step_t=t0,
        step_h=jnp.zeros(()),
        step_y=y0,
        step_k=jnp.zeros((n_stages, y0.shape[0])),
    )
    # t_final last: the run goes to its end (events, status) whatever the save times;
    # padded to whole chunks by repeating it
    times = jnp.concatenate([save_t, t_final[None]])
    n_times = times.shape[0]
    padded = jnp.pad(times, (0, -n_times % SAVE_CHUNK), mode="edge").reshape(-1, SAVE_CHUNK)
    c, (ts, ys) = jax.lax.scan(chunk, init, padded)
    ts, ys = ts.reshape(-1)[: n_times - 1], ys.reshape(-1, y0.shape[0])[: n_times - 1]
    status = select_status([(c.status != RUNNING, c.status), (c.t >= t_final, RESULTS.ok)], RESULTS.max_steps)
    event_time = jnp.where(status == RESULTS.max_steps, c.t, c.event_time)
    return Run(
        t=ts,
        y=ys,
        status=status,
        event_time=jnp.where(status == RESULTS.ok, jnp.nan, event_time),
        event_index=c.event_index,
        steps=c.steps,
        rejected=c.rejected,
    )
