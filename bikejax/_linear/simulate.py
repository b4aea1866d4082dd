"""Runs of the linear benchmark model (Meijaard et al. 2007's `M q'' + v C1 q' + (g K0 +
v^2 K2) q = f`, `canonical`) by fixed-step RK4: the linear counterpart of `simulate`,
with the same perturbations, torques and output fields."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike

from .._core.checks import fixed_steps, real_scalar
from .._core.precision import as_float64, require_float64
from .._core.results import RESULTS
from .._core.runge_kutta import fixed_scan, rk_stages, step_end
from .._core.tableaus import RK4
from .._core.torques import Torque, torque_spec, torque_value
from .._core.trajectory import Trajectory
from .._parameters.benchmark import Benchmark
from .._parameters.multibody import as_benchmark
from .canonical import canonical

__all__ = ["DEFAULT_MAX_STEPS", "simulate_linear"]

DEFAULT_MAX_STEPS = 1_000_000  # the most fixed steps of a run (a larger t_final / dt is refused)


@jax.jit(static_argnames=("n_save", "save_every", "roll_torque", "steer_torque"))
def _linear_jit(bike, speed, x0, dt, torques, *, n_save, save_every, roll_torque, steer_torque):
    M, C1, K0, K2 = canonical(bike)
    v = jnp.asarray(speed, jnp.float64)
    stiffness = bike.g * K0 + v**2 * K2
    minv = jnp.linalg.inv(M)
    cos_lam = jnp.cos(bike.lam)

    def rhs(t: Array, y: Array) -> Array:  # y = (roll, steer, roll_rate, steer_rate, yaw, x, y_m) in Meijaard's axes
        x = y[:4]
        tau = jnp.stack(
            [
                torque_value("roll_torque", roll_torque, torques[0], t, x),
                torque_value("steer_torque", steer_torque, torques[1], t, x),
            ]
        )
        acc = minv @ (tau - v * C1 @ x[2:] - stiffness @ x[:2])
        yaw_rate = (v * x[1] + bike.c * x[3]) * cos_lam / bike.w
        return jnp.concatenate([x[2:], acc, jnp.stack([yaw_rate, v * jnp.cos(y[4]), v * jnp.sin(y[4])])])

    def step(carry: tuple[Array, Array]) -> tuple[Array, Array]:
        t, y = carry
        return t + dt, step_end(RK4, y, dt, rk_stages(rhs, RK4, t, y, dt))

    y0 = jnp.concatenate([x0, jnp.zeros(3)])
    t0 = jnp.zeros((), jnp.float64)
    _, (ts, ys) = fixed_scan(step, (t0, y0), n_save, save_every)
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
        event_index=jnp.asarray(-1, jnp.int32), steps=jnp.asarray(n_save * save_every, jnp.int32),
        rejected=jnp.asarray(0, jnp.int32),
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
    max_steps: int = DEFAULT_MAX_STEPS,
) -> Trajectory:
    """The linear benchmark model `M q'' + v C1 q' + (g K0 + v^2 K2) q = f` (`canonical`)
    from the same perturbation as `simulate`, by fixed-step RK4 at step `dt` [s].

    Same arguments and output fields as `simulate` with `solver=RK4(dt=dt,
    save_every=save_every)` (`q`, `qdot` are (roll, steer) and their rates; `heading`
    integrates Meijaard's yaw rate `(v delta + c delta') cos(lam) / w`; the rear contact
    moves at `speed` along the heading, the front one is `w` ahead; `constraint_residual`
    0, `energy` NaN, `status` ok). Accepts a `Benchmark` (a `Multibody` is converted by
    `to_benchmark`).
    """
    caller = "simulate_linear"
    require_float64(caller)
    bike = as_float64(as_benchmark(bike), f"{caller}: bike")
    n_save, every = fixed_steps(caller, t_final, dt, save_every, max_steps)
    names = ("roll", "steer", "roll_rate", "steer_rate")
    x0 = jnp.stack([real_scalar(caller, n, v) for n, v in zip(names, (roll, steer, roll_rate, steer_rate))])
    roll_spec, roll_value = torque_spec(caller, "roll_torque", roll_torque)
    steer_spec, steer_value = torque_spec(caller, "steer_torque", steer_torque)
    return _linear_jit(
        bike, real_scalar(caller, "speed", speed), x0, jnp.asarray(dt, jnp.float64),
        jnp.stack([roll_value, steer_value]), n_save=n_save, save_every=every, roll_torque=roll_spec,
        steer_torque=steer_spec,
    )  # fmt: skip
