"""Nonlinear runs of the multibody bicycle (Pappalardo et al. 2021, Section 3.3, Figures 5-8).

A jitted, fixed-step integrator for the constrained equations of motion of `_bicycle`
(24 absolute coordinates, 22 constraints driven / 21 coasting) by robust generalized
coordinate partitioning, in the spirit of Pappalardo et al. (2021):

* **Index-1 accelerations by the null-space method** (`_reduced`): the augmented system
  `[[M, A^T], [A, 0]] [q''; nu] = [Q_b + Q_tau; gamma]` projected on a basis N of the
  admissible velocities (`A N = 0`) is a 2x2 (driven) or 3x3 (coasting) system in the
  independent rates (roll and steer rates, and the rear wheel's spin rate when coasting),
  formed body by body in Newton-Euler form and solved by Cramer's rule. The resulting q''
  equals the augmented solve of `_bicycle.accelerations` (tested to 1e-10).
* **Coordinate partitioning.** The integrated state is the partitioned one: the
  coordinates `p = (x, y, yaw, lean, steer, pitch, rear_spin, front_spin)` that
  `_reduced.coordinates` maps onto the 24 coordinates (rear contact point, rear frame
  attitude, steer, wheel angles relative to their frames) and the independent rates. The
  dependent rates (yaw', pitch', front_spin', x', y') are solved from the velocity
  constraints (front no-slip and front contact height rate) at every evaluation, so the
  velocity constraints, holonomic and nonholonomic, hold exactly: that is the velocity
  projection. `q` and `q'` are rebuilt from the state at the saved samples.
* **Integration and projection.** Classical RK4 in `jax.lax.scan` (no Python loop over
  steps); after every step the pitch is projected onto the front contact condition
  `h = 0` by `_NEWTON` Newton iterations from its integrated value (it runs under jit,
  vmap and differentiation), and the driven rear wheel angle is reset to `spin_rate t`. A
  step whose projection leaves `|h|` above `_PROJECTION_TOL` (or NaN) stops the run with
  `RESULTS.projection_failed`; a roll angle past `fall_angle` stops it with
  `RESULTS.fallen` (later samples repeat the last state).

Speed: the right-hand side is written in scalar form (`bikejax/_core/tuple_ops.py`), which XLA fuses into a
few kernels, and the four RK4 stages share one traced body (an inner `lax.scan`), so a
step costs about 19 us on this project's 2-core CPU and a batch under `jax.vmap` is
vectorized over the runs (`benchmarks/simulate.py`).

Conventions: roll, steer and their rates as `_bicycle.roll_steer` (Meijaard's, both
positive to the right). `heading` is the rear frame's yaw in Meijaard's convention
(positive turning right, -q[9]); contact paths are in the multibody's global axes (X
forward, Y to the left: a top view). Torques: `roll_torque` acts between the ground and
the rear frame about the roll (lean) coordinate, `steer_torque` between the rear and front
frames about the steer axis (Meijaard's T_phi, T_delta: generalized forces of the roll and
steer rates). Each may be a number or a function `f(t, x)` of time and
`x = (roll, steer, roll_rate, steer_rate)` (e.g. a steer controller), used as a static
argument (a new function compiles anew).
"""

from __future__ import annotations

import enum
import functools
import math
from collections.abc import Callable
from typing import Any, Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from .._linear.canonical import canonical
from .._multibody import bicycle as bicycle
from .._multibody import bodies as mbd
from .._multibody import reduced as reduced
from .._parameters.benchmark import Benchmark
from .._parameters.multibody import Multibody, as_benchmark, as_multibody

__all__ = ["RESULTS", "Trajectory", "simulate", "simulate_linear"]

Mode = Literal["driven", "coast"]
Torque = float | Callable[[Array, Array], Array] | None

_EZ = np.array([0.0, 0.0, 1.0])
_NEWTON = 2  # Newton iterations of the pitch per projection (quadratic from a close guess)
_INITIAL_NEWTON = 12  # from pitch 0 for the initial conditions
_PROJECTION_TOL = 1e-9  # [m] front contact height before the last Newton iteration
_RK4 = np.array([[0.0, 1 / 6], [0.5, 1 / 3], [0.5, 1 / 3], [1.0, 1 / 6]])  # (c_i, b_i) of classical RK4


class RESULTS(enum.IntEnum):
    """Run status of a `Trajectory` (an integer array under vmap)."""

    ok = 0
    projection_failed = 1  # the Newton projection did not reach the constraint manifold
    fallen = 2  # |roll| exceeded `fall_angle`; the run stopped there


class Trajectory(NamedTuple):
    """A simulated run, one row per saved step (leading batch axes under vmap).

    Fields: `t` [s]; `q`, `qdot` the 24 coordinates and velocities of `_bicycle` (for
    `simulate_linear`: (roll, steer) and their rates); `roll`, `steer` [rad] and
    `roll_rate`, `steer_rate` [rad/s] (Meijaard's convention); `speed` [m/s] forward speed
    of the rear wheel centre along the heading; `heading` [rad] rear frame yaw, positive
    turning right; `rear_contact`, `front_contact` (n, 2) [m] contact points in the
    global X (forward), Y (left) axes; `constraint_residual` max |C| and |A q' + C_t| over
    every constraint (`_bicycle` residual functions; 0 for the linear model);
    `energy` [J] T + U (NaN for the linear model); `status` a `RESULTS` value and
    `event_time` [s] the time of the failure or fall (NaN when ok).
    """

    t: Array
    q: Array
    qdot: Array
    roll: Array
    steer: Array
    roll_rate: Array
    steer_rate: Array
    speed: Array
    heading: Array
    rear_contact: Array
    front_contact: Array
    constraint_residual: Array
    energy: Array
    status: Array
    event_time: Array

    @property
    def result(self) -> RESULTS:
        """The status as a `RESULTS` member (unbatched trajectories only)."""
        return RESULTS(int(self.status))


# --------------------------------------------------------------------------- state


def _coordinates(r: reduced.Rig, y: Array, spin_rate: Array, mode: Mode) -> tuple[Array, Array]:
    """(q, q') (24 + 24) of a state y (an array), consistent with every constraint but the
    front contact height, which the pitch of y satisfies."""
    pdot = reduced.rates(r, tuple(y[i] for i in range(y.shape[0])), spin_rate, mode)
    return jax.jvp(lambda p: reduced.coordinates(r, p), (y[:8],), (pdot,))


def _initial_state(r: reduced.Rig, roll, steer, roll_rate, steer_rate, spin_rate, mode: Mode) -> tuple:
    zero = jnp.zeros((), jnp.float64)
    pitch, _ = reduced.solve_pitch(r, roll, steer, zero, _INITIAL_NEWTON)
    rates = (roll_rate, steer_rate, spin_rate)[: reduced.state_size(mode) - 8]
    return (zero, zero, zero, roll, steer, pitch, zero, zero, *rates)


# --------------------------------------------------------------------------- integrator


class _Config(NamedTuple):
    mode: str
    n_save: int
    save_every: int
    roll_torque: Any
    steer_torque: Any
    unroll: int


def _torque(spec: Any, value: Array, t: Array, x: tuple) -> Array:
    """A torque [N m]: `spec` None (zero), "constant" (the traced `value`) or f(t, x)."""
    if spec is None:
        return jnp.zeros((), jnp.float64)
    if callable(spec):
        return jnp.asarray(spec(t, jnp.stack(x)), jnp.float64).reshape(())
    return value


def _run(r: reduced.Rig, y0: tuple, dt, spin_rate, fall_angle, config: _Config, t0=0.0, torques=(0.0, 0.0)):
    """(t, states (n_save + 1, n), status, event time) of a run from the state y0."""
    mode = config.mode

    def rhs(t, y):
        x = (y[reduced.LEAN], y[reduced.STEER], y[reduced.LEAN_RATE], y[reduced.STEER_RATE])
        tau = (_torque(config.roll_torque, torques[0], t, x), _torque(config.steer_torque, torques[1], t, x))
        return reduced.derivative(r, y, spin_rate, tau, mode)

    @functools.partial(jax.checkpoint, prevent_cse=False)  # reverse mode keeps the carry, not every scalar
    def step(carry, _):
        t, y, status, event = carry

        def stage(state, coefficients):  # one RK4 stage: traced once, compiled once
            k, total = state
            c, w = coefficients[0], coefficients[1]
            k = rhs(t + c * dt, tuple(a + c * dt * b for a, b in zip(y, k)))
            k = tuple(k[i] for i in range(len(y)))
            return (k, tuple(s + w * b for s, b in zip(total, k))), None

        zero = tuple(jnp.zeros_like(a) for a in y)
        (_, total), _ = jax.lax.scan(stage, (zero, zero), _RK4)
        t1 = t + dt
        y1 = [a + dt * b for a, b in zip(y, total)]
        if mode == "driven":
            y1[reduced.REAR_SPIN] = spin_rate * t1
        y1[reduced.PITCH], gap = reduced.solve_pitch(r, y1[reduced.LEAN], y1[reduced.STEER], y1[reduced.PITCH], _NEWTON)
        failed = ~(gap <= _PROJECTION_TOL) | ~jnp.isfinite(sum(y1))  # NaN or inf anywhere
        fallen = jnp.abs(y1[reduced.LEAN]) > fall_angle
        running = status == RESULTS.ok
        new_status = jnp.where(failed, RESULTS.projection_failed, jnp.where(fallen, RESULTS.fallen, RESULTS.ok))
        keep = running & ~failed  # a failed step is not kept; a fall is (the first state past it)
        y_out = tuple(jnp.where(keep, a, b) for a, b in zip(y1, y))
        status = jnp.where(running, new_status, status)
        event = jnp.where(running & (new_status != RESULTS.ok), t1, event)
        return (jnp.where(running, t1, t), y_out, status, event), None

    def save(carry, _):
        carry, _ = jax.lax.scan(step, carry, None, length=config.save_every, unroll=config.unroll)
        return carry, (carry[0], carry[1])

    def step_and_keep(carry, _):
        carry, _ = step(carry, None)
        return carry, (carry[0], carry[1])

    def save_each(carry, _):  # save_every = 1: chunks of steps (a scan emitting every step is slower)
        return jax.lax.scan(step_and_keep, carry, None, length=chunk, unroll=config.unroll)

    t0 = jnp.asarray(t0, jnp.float64)
    y0 = tuple(jnp.asarray(a, jnp.float64) for a in y0)
    init = (t0, y0, jnp.asarray(RESULTS.ok, jnp.int32), jnp.asarray(jnp.nan, jnp.float64))
    if config.save_every == 1:
        chunk = math.gcd(config.n_save, 10)
        final, (ts, ys) = jax.lax.scan(save_each, init, None, length=config.n_save // chunk)
        ts, ys = ts.reshape(-1), tuple(a.reshape(-1) for a in ys)
    else:
        final, (ts, ys) = jax.lax.scan(save, init, None, length=config.n_save)
    ys = jnp.concatenate([jnp.stack(y0)[None], jnp.stack(ys, axis=-1)])
    return jnp.concatenate([t0[None], ts]), ys, final[2], final[3]


def _diagnostics(mb: Multibody, parts, r: reduced.Rig, y, t, mode, spin_rate):
    """Per-sample outputs (vmapped over the saved samples by the caller)."""
    q, qdot = _coordinates(r, y, spin_rate, mode)
    yaw = q[9]
    speed = qdot[:2] @ jnp.stack([jnp.cos(yaw), jnp.sin(yaw)])
    front_wheel = bicycle.body(parts, 3)
    front_contact = mbd.disc_contact_point(q[18:21], mbd.attitude(front_wheel, q[21:24]) @ _EZ, r.radii[1], _EZ)
    drive = dict(mode=mode, spin_rate=spin_rate)
    residual = jnp.maximum(
        jnp.max(jnp.abs(bicycle.holonomic_residual(mb, q, t, **drive))),
        jnp.max(jnp.abs(bicycle.velocity_constraint_residual(mb, q, qdot, t, **drive))),
    )
    return Trajectory(
        t=t, q=q, qdot=qdot, roll=y[reduced.LEAN], steer=y[reduced.STEER], roll_rate=y[reduced.LEAN_RATE],
        steer_rate=y[reduced.STEER_RATE], speed=speed, heading=-yaw, rear_contact=y[:2],
        front_contact=front_contact[:2], constraint_residual=residual, energy=bicycle.energy(mb, q, qdot),
        status=None, event_time=None,
    )  # fmt: skip


@jax.jit(static_argnames=("config",))
def _simulate_jit(mb, roll, steer, roll_rate, steer_rate, speed, dt, fall_angle, torques, config: _Config):
    r = reduced.rig(mb)
    spin_rate = jnp.asarray(speed, jnp.float64) / mb.R_r
    y0 = _initial_state(r, roll, steer, roll_rate, steer_rate, spin_rate, config.mode)
    ts, ys, status, event = _run(r, y0, dt, spin_rate, fall_angle, config, 0.0, torques)
    parts = bicycle.parts(mb)
    samples = jax.vmap(lambda y, t: _diagnostics(mb, parts, r, y, t, config.mode, spin_rate))(ys, ts)
    return samples._replace(status=status, event_time=event)


# --------------------------------------------------------------------------- public API


def _steps(t_final: float, dt: float, save_every: int) -> tuple[int, int]:
    """(number of saved intervals, steps per save), checking the static arguments."""
    for name, value in (("t_final", t_final), ("dt", dt)):
        if isinstance(value, jax.core.Tracer) or np.ndim(value) != 0:
            raise ValueError(f"{name} must be a Python number (it sets the number of steps), got {value!r}")
        if not math.isfinite(float(value)):
            raise ValueError(f"{name} must be finite, got {value!r}")
    t_final, dt = float(t_final), float(dt)
    if dt <= 0:
        raise ValueError(f"dt must be > 0, got {dt!r}")
    if t_final <= 0:
        raise ValueError(f"t_final must be > 0, got {t_final!r}")
    n = round(t_final / dt)
    if n < 1 or abs(n * dt - t_final) > 1e-9 * max(t_final, 1.0):
        raise ValueError(f"t_final must be a multiple of dt, got t_final={t_final!r}, dt={dt!r}")
    if not isinstance(save_every, (int, np.integer)) or isinstance(save_every, bool) or save_every < 1:
        raise ValueError(f"save_every must be a positive integer, got {save_every!r}")
    if n % save_every:
        raise ValueError(f"save_every must divide the number of steps t_final / dt = {n}, got {save_every}")
    return n // int(save_every), int(save_every)


def _check_values(**values: Any) -> None:
    """NaN / infinite / out-of-range initial conditions (concrete values only)."""
    for name, value in values.items():
        if isinstance(value, jax.core.Tracer):
            continue
        array = np.asarray(value, dtype=float)
        if array.ndim:
            raise ValueError(f"{name} must be a scalar (use jax.vmap for a batch), got shape {array.shape}")
        if not np.isfinite(array):
            raise ValueError(f"{name} must be finite, got {value!r}")


def _check_torque(name: str, torque: Any) -> None:
    if torque is None or callable(torque):
        return
    if isinstance(torque, jax.core.Tracer):
        raise ValueError(f"{name} must be a Python number or a function f(t, x), not a traced value")
    try:
        value = float(torque)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be None, a number or a function f(t, x), got {torque!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {torque!r}")


def simulate(
    mb: Multibody | Benchmark,
    speed: ArrayLike,
    t_final: float,
    dt: float = 1e-3,
    *,
    roll: ArrayLike = 0.0,
    steer: ArrayLike = 0.0,
    roll_rate: ArrayLike = 0.0,
    steer_rate: ArrayLike = 0.0,
    mode: Mode = "driven",
    roll_torque: Torque = None,
    steer_torque: Torque = None,
    save_every: int = 1,
    fall_angle: ArrayLike = math.pi / 3,
    unroll: int = 1,
) -> Trajectory:
    """Run the nonlinear multibody bicycle from a perturbed straight run (Pappalardo et al. 2021, Section 3.3).

    **Arguments:**

    - `mb`: a `Multibody` (or a `Benchmark`, converted by `to_multibody`).
    - `speed` [m/s]: sets the initial rear-wheel spin rate relative to the rear frame to
      `speed / R_r` (Pappalardo et al.'s v = R_r omega); held constant in mode "driven".
    - `t_final`, `dt` [s]: `t_final` a multiple of `dt`; fixed-step RK4 with projection.
    - `roll`, `steer` [rad], `roll_rate`, `steer_rate` [rad/s]: initial perturbation in
      Meijaard's convention; yaw, positions and wheel angles start at zero, the pitch and
      the dependent velocities are solved so that every constraint holds.
    - `mode`: "driven" (rear-wheel spin relative to the frame constant) or "coast".
    - `roll_torque`, `steer_torque` [N m]: None, a number, or `f(t, x)` of time and
      `x = (roll, steer, roll_rate, steer_rate)`.
    - `save_every`: keep every k-th step (k must divide the number of steps).
    - `fall_angle` [rad]: a run with |roll| past it stops with `RESULTS.fallen`.
    - `unroll`: `jax.lax.scan` unroll factor of the inner step loop (speed only).

    **Returns:** a `Trajectory` with `t_final / dt / save_every + 1` samples (t = 0 first).

    Under `jax.vmap` over initial conditions or bicycles (`mb` with array leaves) a batch
    is one compiled call; `t_final`, `dt`, `mode`, `save_every` and the torque functions
    are static. Raises ValueError naming the argument for NaN inputs, `dt <= 0`,
    `t_final` not a multiple of `dt`, an unknown mode, or |roll| >= `fall_angle`.

    !!! example
        >>> import bikejax
        >>> run = bikejax.simulate(bikejax.benchmark(), 5.0, 1.0, roll_rate=0.5, save_every=100)
        >>> run.roll.shape, bikejax.RESULTS(int(run.status)).name
        ((11,), 'ok')
    """
    if mode not in ("driven", "coast"):
        raise ValueError(f"mode must be 'driven' or 'coast', got {mode!r}")
    n_save, every = _steps(t_final, dt, save_every)
    _check_values(
        speed=speed, roll=roll, steer=steer, roll_rate=roll_rate, steer_rate=steer_rate, fall_angle=fall_angle
    )
    _check_torque("roll_torque", roll_torque)
    _check_torque("steer_torque", steer_torque)
    if not isinstance(unroll, int) or unroll < 1:
        raise ValueError(f"unroll must be a positive integer, got {unroll!r}")
    if not isinstance(fall_angle, jax.core.Tracer) and not 0 < float(fall_angle) < math.pi / 2:
        raise ValueError(f"fall_angle must be in (0, pi/2), got {fall_angle!r}")
    if not isinstance(roll, jax.core.Tracer) and not isinstance(fall_angle, jax.core.Tracer):
        if abs(float(roll)) >= float(fall_angle):
            raise ValueError(f"roll must satisfy |roll| < fall_angle = {float(fall_angle):.4g}, got {roll!r}")
    mb = as_multibody(mb)
    config = _Config(mode, n_save, every, _static_torque(roll_torque), _static_torque(steer_torque), unroll)
    f64 = lambda x: jnp.asarray(x, jnp.float64)  # noqa: E731
    return _simulate_jit(
        mb, f64(roll), f64(steer), f64(roll_rate), f64(steer_rate), f64(speed), f64(dt), f64(fall_angle),
        jnp.stack([f64(_torque_value(roll_torque)), f64(_torque_value(steer_torque))]), config,
    )  # fmt: skip


def _static_torque(torque: Any) -> Any:
    """The static part of a torque: "constant" (value traced, no recompile) or f."""
    return torque if callable(torque) else "constant"  # None is the constant 0


def _torque_value(torque: Any) -> float:
    return 0.0 if torque is None or callable(torque) else float(torque)


# --------------------------------------------------------------------------- linear model


@jax.jit(static_argnames=("n_save", "save_every", "roll_torque", "steer_torque"))
def _linear_jit(bike, speed, x0, dt, torques, *, n_save, save_every, roll_torque, steer_torque):
    M, C1, K0, K2 = canonical(bike)
    v = jnp.asarray(speed, jnp.float64)
    stiffness = bike.g * K0 + v**2 * K2
    minv = jnp.linalg.inv(M)
    cos_lam = jnp.cos(bike.lam)

    def rhs(t, y):  # y = (roll, steer, roll_rate, steer_rate, yaw, x, y_m) in Meijaard's axes
        x = y[:4]
        tau = jnp.stack([_torque(roll_torque, torques[0], t, x), _torque(steer_torque, torques[1], t, x)])
        acc = minv @ (tau - v * C1 @ x[2:] - stiffness @ x[:2])
        yaw_rate = (v * x[1] + bike.c * x[3]) * cos_lam / bike.w
        return jnp.concatenate([x[2:], acc, jnp.stack([yaw_rate, v * jnp.cos(y[4]), v * jnp.sin(y[4])])])

    def step(carry, _):
        t, y = carry
        k1 = rhs(t, y)
        k2 = rhs(t + 0.5 * dt, y + 0.5 * dt * k1)
        k3 = rhs(t + 0.5 * dt, y + 0.5 * dt * k2)
        k4 = rhs(t + dt, y + dt * k3)
        return (t + dt, y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)), None

    def save(carry, _):
        carry, _ = jax.lax.scan(step, carry, None, length=save_every)
        return carry, carry

    y0 = jnp.concatenate([x0, jnp.zeros(3)])
    t0 = jnp.zeros((), jnp.float64)
    _, (ts, ys) = jax.lax.scan(save, (t0, y0), None, length=n_save)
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
) -> Trajectory:
    """The linear benchmark model `M q'' + v C1 q' + (g K0 + v^2 K2) q = f` (`canonical`)
    from the same perturbation as `simulate`, by the same fixed-step RK4.

    Same arguments and output fields as `simulate` (`q`, `qdot` are (roll, steer) and
    their rates; `heading` integrates Meijaard's yaw rate `(v delta + c delta') cos(lam)
    / w`; the rear contact moves at `speed` along the heading, the front one is `w` ahead;
    `constraint_residual` 0, `energy` NaN, `status` ok). Accepts a `Benchmark` (a
    `Multibody` is converted by `to_benchmark`).
    """
    bike = as_benchmark(bike)
    n_save, every = _steps(t_final, dt, save_every)
    _check_values(speed=speed, roll=roll, steer=steer, roll_rate=roll_rate, steer_rate=steer_rate)
    _check_torque("roll_torque", roll_torque)
    _check_torque("steer_torque", steer_torque)
    x0 = jnp.stack([jnp.asarray(a, jnp.float64) for a in (roll, steer, roll_rate, steer_rate)])
    return _linear_jit(
        bike, jnp.asarray(speed, jnp.float64), x0, jnp.asarray(dt, jnp.float64),
        jnp.array([_torque_value(roll_torque), _torque_value(steer_torque)]), n_save=n_save, save_every=every,
        roll_torque=_static_torque(roll_torque), steer_torque=_static_torque(steer_torque),
    )  # fmt: skip
