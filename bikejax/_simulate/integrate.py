"""Nonlinear runs of the multibody bicycle (Pappalardo et al. 2021, Section 3.3, Figures 5-8).

`simulate` integrates the constrained equations of motion in partitioned coordinates
(`reduced`: the pitch and the dependent rates follow from the constraints), with the pitch
projected onto the front contact condition after every step:

* adaptively by default: an embedded Runge-Kutta pair (Tsitouras 5(4), or Dormand-Prince
  8(5,3) for tight tolerances) under a PI step-size controller, output at given times by
  the pair's dense output, events located on it (`adaptive`);
* with `dt=`: classical RK4 at a fixed step in `lax.scan`, reverse-mode differentiable
  (`fixed`).

One compile serves every run of a kind: the bicycle, `speed`, `t_final` (adaptive), the
tolerances, `max_steps`, the initial conditions, numeric torques and save times are
traced. Only the mode, the method, the number of samples, torque and event functions
(and for `dt=` the step count) are static. Method, measurements and the choice of a
stepper of our own over diffrax: `docs/integrator.md`.

Conventions: roll, steer and their rates as `bicycle.roll_steer` (Meijaard's, both
positive to the right). `heading` is the rear frame's yaw in Meijaard's convention
(positive turning right, -q[9]); contact paths are in the multibody's global axes (X
forward, Y to the left: a top view). Torques: `field`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import Any, Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from .._core.precision import as_float64, require_float64
from .._core.results import RESULTS
from .._linear.canonical import canonical
from .._multibody import bicycle as bicycle
from .._multibody import bodies as mbd
from .._multibody import reduced as reduced
from .._parameters.benchmark import Benchmark
from .._parameters.multibody import Multibody, as_benchmark, as_multibody
from .adaptive import Run, integrate_adaptive
from .events import Event, event_functions
from .field import Drive, initial_state, project, torque_value
from .fixed import integrate_fixed
from .solvers import PIController
from .tableaus import TABLEAUS

__all__ = ["RESULTS", "Event", "SimulationError", "Trajectory", "simulate", "simulate_linear"]

Mode = reduced.Mode  # "driven" or "coast"
Torque = float | Any | None

DEFAULT_SAMPLES = 501  # saved samples of an adaptive run, evenly spaced over [0, t_final]
DEFAULT_MAX_STEPS = 1_000_000
_DIAGNOSTICS_CHUNK = 512  # samples per chunk of the per-sample outputs (bounded memory)
_EZ = np.array([0.0, 0.0, 1.0])


class SimulationError(RuntimeError):
    """A failed run with `throw=True`: the message names the status and what it means."""


class Trajectory(NamedTuple):
    """A simulated run, one row per saved sample (leading batch axes under vmap).

    Fields: `t` [s]; `q`, `qdot` the 24 coordinates and velocities of `bicycle` (for
    `simulate_linear`: (roll, steer) and their rates); `roll`, `steer` [rad] and
    `roll_rate`, `steer_rate` [rad/s] (Meijaard's convention); `speed` [m/s] forward speed
    of the rear wheel centre along the heading; `heading` [rad] rear frame yaw, positive
    turning right; `rear_contact`, `front_contact` (n, 2) [m] contact points in the
    global X (forward), Y (left) axes; `constraint_residual` max |C| and |A q' + C_t| over
    every constraint (`bicycle` residual functions; 0 for the linear model); `energy` [J]
    T + U (NaN for the linear model); `status` a `RESULTS` value; `event_time` [s] the time
    of the event, failure or fall (NaN when ok); `event_index` the user event that ended
    the run (its index in `events`, else -1); `steps`, `rejected` accepted and rejected
    steps. With `diagnostics=False`, `q`, `qdot`, `front_contact`, `constraint_residual`
    and `energy` are None. A run that stopped early repeats its final state (and time) in
    the later samples.
    """

    t: Array
    q: Array | None
    qdot: Array | None
    roll: Array
    steer: Array
    roll_rate: Array
    steer_rate: Array
    speed: Array
    heading: Array
    rear_contact: Array
    front_contact: Array | None
    constraint_residual: Array | None
    energy: Array | None
    status: Array
    event_time: Array
    event_index: Array
    steps: Array
    rejected: Array

    @property
    def result(self) -> RESULTS:
        """The status as a `RESULTS` member (unbatched trajectories only)."""
        return RESULTS(int(self.status))

    @property
    def message(self) -> str:
        """What the status means, with the event time (unbatched trajectories only)."""
        result = self.result
        when = "" if result == RESULTS.ok else f" at t = {float(self.event_time):.6g} s"
        return f"{result.name}{when}: {result.message}"


# --------------------------------------------------------------------------- outputs


def _coordinates(r: reduced.Rig, y: Array, spin_rate: Array, mode: Mode) -> tuple[Array, Array]:
    """(q, q') (24 + 24) of a state y (an array), consistent with every constraint but the
    front contact height, which the pitch of y satisfies."""
    pdot = reduced.rates(r, tuple(y[i] for i in range(y.shape[0])), spin_rate, mode)
    return jax.jvp(lambda p: reduced.coordinates(r, p), (y[:8],), (pdot,))


def _sample(mb: Multibody, parts, drive: Drive, y: Array, t: Array, diagnostics: bool) -> dict[str, Array]:
    """Per-sample outputs (mapped over the saved samples by the caller). With the
    diagnostics, the state is projected first (dense output lies off the constraint by
    the local error); without, only the pitch would change, which no output shows."""
    if diagnostics:
        y, _ = project(drive, t, y)
    r, mode, spin_rate = drive.rig, drive.mode, drive.spin_rate
    pdot = reduced.rates(r, tuple(y[i] for i in range(y.shape[0])), spin_rate, mode)
    yaw = y[reduced.YAW]
    # the rear wheel centre's velocity along the heading: the contact's, plus the lean's lift turning with the yaw
    lean = y[reduced.LEAN]
    rolling = r.radii[0] * (pdot[reduced.PITCH] + pdot[reduced.REAR_SPIN] + pdot[reduced.YAW] * jnp.sin(lean))
    out = dict(
        roll=y[reduced.LEAN], steer=y[reduced.STEER], roll_rate=y[reduced.LEAN_RATE],
        steer_rate=y[reduced.STEER_RATE], speed=rolling, heading=-yaw, rear_contact=y[:2],
    )  # fmt: skip
    if diagnostics:
        q, qdot = _coordinates(r, y, spin_rate, mode)
        front_wheel = bicycle.body(parts, 3)
        front_contact = mbd.disc_contact_point(q[18:21], mbd.attitude(front_wheel, q[21:24]) @ _EZ, r.radii[1], _EZ)
        drive_args = dict(mode=mode, spin_rate=spin_rate)
        residual = jnp.maximum(
            jnp.max(jnp.abs(bicycle.holonomic_residual(mb, q, t, **drive_args))),
            jnp.max(jnp.abs(bicycle.velocity_constraint_residual(mb, q, qdot, t, **drive_args))),
        )
        out |= dict(
            q=q, qdot=qdot, front_contact=front_contact[:2], constraint_residual=residual,
            energy=bicycle.energy(mb, q, qdot),
        )  # fmt: skip
    return out


def _trajectory(mb: Multibody, drive: Drive, run: Run, diagnostics: bool, user_events: int) -> Trajectory:
    parts = bicycle.parts(mb) if diagnostics else None
    n = run.t.shape[0]
    samples = jax.lax.map(
        lambda ty: _sample(mb, parts, drive, ty[1], ty[0], diagnostics),
        (run.t, run.y),
        batch_size=min(n, _DIAGNOSTICS_CHUNK),
    )
    none = dict.fromkeys(("q", "qdot", "front_contact", "constraint_residual", "energy"))
    event_index = jnp.where(run.status == RESULTS.event, run.event_index - 1, -1) if user_events else -1
    return Trajectory(
        t=run.t, **(none | samples), status=run.status, event_time=run.event_time,
        event_index=jnp.asarray(event_index, jnp.int32), steps=run.steps, rejected=run.rejected,
    )  # fmt: skip


# --------------------------------------------------------------------------- compiled runs


class _Static(NamedTuple):
    """What may trigger a compile: everything else is traced."""

    mode: str
    method: str
    roll_torque: Any  # "constant" or f(t, x)
    steer_torque: Any
    events: tuple[Event, ...]
    diagnostics: bool
    n_save: int = 0  # fixed steps only
    save_every: int = 0
    unroll: int = 1


def _setup(mb, roll, steer, roll_rate, steer_rate, spin_rate, torques, static: _Static):
    r = reduced.rig(mb)
    drive = Drive(r, spin_rate, torques, static.mode, static.roll_torque, static.steer_torque)
    y0 = initial_state(r, roll, steer, roll_rate, steer_rate, spin_rate, static.mode)
    return drive, y0


def _adaptive_run(
    mb, roll, steer, roll_rate, steer_rate, spin_rate, torques, t_final, rtol, atol, max_steps, dt0, fall_angle,
    save_t, static: _Static,
):  # fmt: skip
    drive, y0 = _setup(mb, roll, steer, roll_rate, steer_rate, spin_rate, torques, static)
    conditions = event_functions(fall_angle, static.events, spin_rate)
    run = integrate_adaptive(
        drive, TABLEAUS[static.method], y0, t_final, PIController(rtol, atol), max_steps, dt0, conditions, save_t
    )
    return _trajectory(mb, drive, run, static.diagnostics, len(static.events))


def _fixed_run(mb, roll, steer, roll_rate, steer_rate, spin_rate, torques, dt, fall_angle, static: _Static):
    drive, y0 = _setup(mb, roll, steer, roll_rate, steer_rate, spin_rate, torques, static)
    conditions = event_functions(fall_angle, static.events, spin_rate)
    run = integrate_fixed(drive, y0, dt, static.n_save, static.save_every, conditions, static.unroll)
    return _trajectory(mb, drive, run, static.diagnostics, len(static.events))


# XLA's CPU fusion emitters compile the scalar-form right-hand side about 1.8x slower for
# the same run time (docs/integrator.md): the runs are compiled without them on the CPU.
CPU_COMPILER_OPTIONS = {"xla_cpu_use_fusion_emitters": False}


@functools.cache
def compiled(kind: Literal["adaptive", "fixed"], nested: bool = False) -> Any:
    """The jitted run of a kind (made on first use: the backend decides the options; a
    jit nested in the caller's `jit` or `vmap` takes none)."""
    run = {"adaptive": _adaptive_run, "fixed": _fixed_run}[kind]
    options = CPU_COMPILER_OPTIONS if jax.default_backend() == "cpu" and not nested else None
    return jax.jit(run, static_argnames=("static",), compiler_options=options)


def _call(kind: Literal["adaptive", "fixed"], *args: Any, static: _Static) -> Trajectory:
    if not _is_traced(args):
        try:
            return compiled(kind)(*args, static=static)
        except ValueError as error:  # under the caller's jit with concrete arguments
            if "compiler_options" not in str(error):
                raise
    return compiled(kind, nested=True)(*args, static=static)


# --------------------------------------------------------------------------- checks


def _is_traced(value: Any) -> bool:
    return any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree.leaves(value))


def _real_scalar(name: str, value: Any, *, positive: bool = False) -> Array:
    """A float64 scalar from a number or 0-d array (checked when concrete; narrower
    floats are promoted with a `Float32InputWarning`, since they were already rounded)."""
    value = as_float64(value, f"simulate: {name}", stacklevel=4)
    if isinstance(value, (str, bytes, bool, np.bool_)) or value is None or isinstance(value, complex):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    if not _is_traced(value):
        array = np.asarray(value)
        if array.ndim:
            raise ValueError(
                f"{name} must be a scalar (use jax.vmap or simulate_batch for a batch), got shape {array.shape}"
            )
        if not (np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)):
            raise ValueError(f"{name} must be a real number, got {value!r} (dtype {array.dtype})")
        if not np.isfinite(array):
            raise ValueError(f"{name} must be finite, got {value!r}")
        if positive and not array > 0:
            raise ValueError(f"{name} must be > 0, got {value!r}")
    return jnp.asarray(value, jnp.float64)


def _torque_spec(name: str, torque: Any) -> tuple[Any, Array]:
    """(static spec, traced value): "constant" with its value, or the function with 0."""
    if callable(torque):
        return torque, jnp.zeros((), jnp.float64)
    if torque is None:
        return "constant", jnp.zeros((), jnp.float64)
    if isinstance(torque, (str, bytes)):
        raise ValueError(f"{name} must be None, a number or a function f(t, x), got {torque!r}")
    return "constant", _real_scalar(name, torque)


def _save_times(saveat: Any, t_final: Array) -> Array:
    """The save times: `saveat` None (DEFAULT_SAMPLES), an int n (n evenly spaced samples
    over [0, t_final]; n = 1: t_final only) or an array of nondecreasing times in
    [0, t_final]."""
    if saveat is None:
        saveat = DEFAULT_SAMPLES
    if isinstance(saveat, (int, np.integer)) and not isinstance(saveat, bool):
        if saveat < 1:
            raise ValueError(f"saveat must be a positive number of samples or an array of times, got {saveat}")
        fractions = np.linspace(0.0, 1.0, int(saveat)) if saveat > 1 else np.ones(1)
        return t_final * jnp.asarray(fractions)
    if _is_traced(saveat):
        return jnp.atleast_1d(jnp.asarray(saveat, jnp.float64))
    times = np.asarray(saveat, dtype=float)
    if times.ndim != 1 or times.size == 0:
        raise ValueError(f"saveat must be a number of samples or a 1-d array of times, got shape {times.shape}")
    if not np.all(np.isfinite(times)) or np.any(np.diff(times) < 0) or times[0] < 0:
        raise ValueError("saveat times must be finite, >= 0 and nondecreasing")
    if not _is_traced(t_final) and times[-1] > float(t_final):
        raise ValueError(f"saveat times must not exceed t_final = {float(t_final):g}, got {times[-1]:g}")
    return jnp.asarray(times)


def _fixed_steps(t_final: Any, dt: Any, save_every: Any, max_steps: int) -> tuple[int, int]:
    """(number of saved intervals, steps per save) of a fixed-step run (static)."""
    for name, value in (("t_final", t_final), ("dt", dt)):
        if _is_traced(value) or np.ndim(value) != 0:
            raise ValueError(f"with dt=, {name} must be a Python number (it sets the number of steps), got {value!r}")
        if not math.isfinite(float(value)):
            raise ValueError(f"{name} must be finite, got {value!r}")
    t_final, dt = float(t_final), float(dt)
    if dt <= 0:
        raise ValueError(f"dt must be > 0, got {dt!r}")
    if t_final <= 0:
        raise ValueError(f"t_final must be > 0, got {t_final!r}")
    n = round(t_final / dt)
    if n > max_steps:
        raise ValueError(
            f"t_final / dt = {t_final / dt:.4g} steps exceeds max_steps = {max_steps}: "
            "raise max_steps, take a larger dt, or leave dt out (adaptive steps)"
        )
    if n < 1 or abs(n * dt - t_final) > 1e-9 * max(t_final, 1.0):
        raise ValueError(f"t_final must be a multiple of dt, got t_final={t_final!r}, dt={dt!r}")
    if not isinstance(save_every, (int, np.integer)) or isinstance(save_every, bool) or save_every < 1:
        raise ValueError(f"save_every must be a positive integer, got {save_every!r}")
    if n % save_every:
        raise ValueError(f"save_every must divide the number of steps t_final / dt = {n}, got {save_every}")
    return n // int(save_every), int(save_every)


def _from_turn(turn: Any, given: dict[str, Any]) -> dict[str, Any]:
    """Initial conditions from a steady turn (duck-typed: `.roll`, `.steer` [rad],
    `.spin_rate` [rad/s], `.steer_torque` [N m])."""
    missing = [a for a in ("roll", "steer", "spin_rate", "steer_torque") if not hasattr(turn, a)]
    if missing:
        raise ValueError(f"turn must have attributes roll, steer, spin_rate, steer_torque; missing {missing}")
    clashes = [name for name, value in given.items() if value is not None]
    if clashes:
        raise ValueError(f"turn= sets the speed, roll, steer and steer torque: leave out {', '.join(clashes)}")
    return dict(roll=turn.roll, steer=turn.steer, spin_rate=turn.spin_rate, steer_torque=turn.steer_torque)


def _raise_on_failure(run: Trajectory) -> None:
    if _is_traced(run.status):
        raise ValueError("throw=True needs concrete results: under jit or vmap leave it False and check .status")
    status = np.asarray(run.status)
    failed = [i for i, s in enumerate(status.ravel()) if RESULTS(int(s)).failed]
    if failed:
        i = failed[0]
        first = RESULTS(int(status.ravel()[i]))
        when = float(np.asarray(run.event_time).ravel()[i])
        where = f" (run {i} of {status.size}; {len(failed)} failed)" if status.ndim else ""
        raise SimulationError(f"simulate: {first.name} at t = {when:.6g} s{where}: {first.message}")


# --------------------------------------------------------------------------- public API


def simulate(
    mb: Multibody | Benchmark,
    speed: ArrayLike | None,
    t_final: ArrayLike,
    dt: float | None = None,
    *,
    roll: ArrayLike | None = None,
    steer: ArrayLike | None = None,
    roll_rate: ArrayLike = 0.0,
    steer_rate: ArrayLike = 0.0,
    mode: Mode = "driven",
    roll_torque: Torque = None,
    steer_torque: Torque = None,
    turn: Any = None,
    rtol: ArrayLike = 1e-8,
    atol: ArrayLike = 1e-10,
    method: Literal["tsit5", "dop853"] = "dop853",
    saveat: int | ArrayLike | None = None,
    dt0: ArrayLike = 1e-2,
    max_steps: int | ArrayLike = DEFAULT_MAX_STEPS,
    events: Sequence[Event] = (),
    fall_angle: ArrayLike = math.pi / 3,
    throw: bool = False,
    diagnostics: bool | None = None,
    save_every: int = 1,
    unroll: int = 1,
) -> Trajectory:
    """Run the nonlinear multibody bicycle from a perturbed straight run or a steady turn
    (Pappalardo et al. 2021, Section 3.3).

    **Arguments:**

    - `mb`: a `Multibody` (or a `Benchmark`, converted by `to_multibody`).
    - `speed` [m/s]: sets the rear-wheel spin rate relative to the rear frame to
      `speed / R_r` (Pappalardo et al.'s v = R_r omega); held constant in mode "driven".
    - `t_final` [s]: the run's end (traced in the adaptive integrator).
    - `dt` [s]: None (default) integrates adaptively; a number selects fixed-step RK4
      (`t_final` a multiple of `dt`; a static step count; reverse-mode differentiable).
    - `roll`, `steer` [rad], `roll_rate`, `steer_rate` [rad/s]: initial perturbation in
      Meijaard's convention (roll and steer default 0); yaw, positions and wheel angles
      start at zero, the pitch and the dependent velocities are solved so that every
      constraint holds.
    - `mode`: "driven" (rear-wheel spin relative to the frame constant) or "coast".
    - `roll_torque`, `steer_torque` [N m]: None, a number, or `f(t, x)` of time and
      `x = (roll, steer, roll_rate, steer_rate)` returning a real scalar.
    - `turn`: start exactly in a steady turn: any object with `.roll`, `.steer` [rad],
      `.spin_rate` [rad/s] and `.steer_torque` [N m] (e.g. a steady turn's solution). The
      pitch follows by projection and the steer torque is held; pass `speed=None` and no
      roll, steer or steer torque (`roll_rate`, `steer_rate` kicks are allowed).
    - `rtol`, `atol`: the adaptive integrator's tolerances on every state component.
    - `method`: "dop853" (Dormand-Prince 8(5,3), default: the cheapest of the pairs at
      every rtol from 1e-6 down, `docs/integrator.md`) or "tsit5" (Tsitouras 5(4), for
      loose tolerances).
    - `saveat`: the adaptive run's output: None (501 samples evenly spaced over
      [0, t_final]), a number of evenly spaced samples (1: the final state only) or an
      array of times in [0, t_final] (by dense output).
    - `dt0` [s]: the first adaptive step to try; `max_steps`: the most steps (accepted
      and rejected; adaptive: the run stops with `RESULTS.max_steps`; fixed: a larger
      `t_final / dt` is refused).
    - `events`: `Event`s that end the run where their condition changes sign.
    - `fall_angle` [rad]: a run with |roll| reaching it stops with `RESULTS.fallen`, at
      the located `event_time`.
    - `throw`: raise `SimulationError` with the status message when a run fails
      (projection failed, max steps, NaN, step too small) instead of returning it.
    - `diagnostics`: also output `q`, `qdot`, `front_contact`, `constraint_residual` and
      `energy` (None: with `dt=` only; they more than double the compile time and memory).
    - `save_every` (fixed steps only): keep every k-th step; `unroll`: its scan unroll.

    **Returns:** a `Trajectory`: with `dt`, `t_final / dt / save_every + 1` samples (t = 0
    first); adaptive, one sample per save time.

    Under `jax.vmap` over initial conditions, speeds, `t_final`, tolerances or bicycles
    (`mb` with array leaves) a batch is one compiled call in which every run keeps its own
    steps and status (`simulate_batch` chunks and shards large batches). Raises ValueError
    naming the argument for NaN inputs, `dt <= 0`, `t_final` not a multiple of `dt`, an
    unknown mode or method, or |roll| >= `fall_angle`, and TypeError for a torque or
    event function whose output is not a real scalar.

    !!! example
        >>> import bikejax
        >>> run = bikejax.simulate(bikejax.benchmark(), 5.0, 1.0, roll_rate=0.5, saveat=11)
        >>> run.roll.shape, bikejax.RESULTS(int(run.status)).name
        ((11,), 'ok')
    """
    require_float64("simulate")
    if mode not in ("driven", "coast"):
        raise ValueError(f"mode must be 'driven' or 'coast', got {mode!r}")
    if turn is not None:
        given = dict(speed=speed, roll=roll, steer=steer, steer_torque=steer_torque)
        start = _from_turn(turn, given)
        roll, steer, steer_torque = start["roll"], start["steer"], start["steer_torque"]
    elif speed is None:
        raise ValueError("speed must be a number [m/s] (None only with turn=)")
    mb = as_float64(as_multibody(mb), "simulate: mb")
    values = dict(
        roll=_real_scalar("roll", 0.0 if roll is None else roll),
        steer=_real_scalar("steer", 0.0 if steer is None else steer),
        roll_rate=_real_scalar("roll_rate", roll_rate),
        steer_rate=_real_scalar("steer_rate", steer_rate),
    )
    if turn is not None:
        spin_rate = jnp.asarray(turn.spin_rate, jnp.float64)
    else:
        spin_rate = _real_scalar("speed", speed) / mb.R_r
    fall = _real_scalar("fall_angle", fall_angle, positive=True)
    if not _is_traced(fall_angle) and not float(fall_angle) < math.pi / 2:
        raise ValueError(f"fall_angle must be in (0, pi/2), got {fall_angle!r}")
    if not _is_traced((roll, fall_angle)) and abs(float(0.0 if roll is None else roll)) >= float(fall_angle):
        raise ValueError(f"roll must satisfy |roll| < fall_angle = {float(fall_angle):.4g}, got {roll!r}")
    roll_spec, roll_value = _torque_spec("roll_torque", roll_torque)
    steer_spec, steer_value = _torque_spec("steer_torque", steer_torque)
    torques = jnp.stack([roll_value, steer_value])
    events = tuple(events)
    for i, event in enumerate(events):
        if not isinstance(event, Event):
            raise TypeError(f"events[{i}] must be a bikejax.Event, got {type(event).__name__}")
    diagnostics = dt is not None if diagnostics is None else diagnostics
    if not isinstance(diagnostics, bool):
        raise ValueError(f"diagnostics must be None, True or False, got {diagnostics!r}")
    common = dict(mode=mode, roll_torque=roll_spec, steer_torque=steer_spec, events=events, diagnostics=diagnostics)
    if not isinstance(max_steps, (int, np.integer)) and not _is_traced(max_steps):
        raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
    if not _is_traced(max_steps) and max_steps < 1:
        raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
    args = (mb, *values.values(), spin_rate, torques)
    if dt is not None:
        if not isinstance(unroll, int) or unroll < 1:
            raise ValueError(f"unroll must be a positive integer, got {unroll!r}")
        if saveat is not None:
            raise ValueError("saveat is for adaptive runs; with dt= use save_every")
        if _is_traced(max_steps):
            raise ValueError("with dt=, max_steps must be a Python integer")
        n_save, every = _fixed_steps(t_final, dt, save_every, int(max_steps))
        static = _Static(method="rk4", n_save=n_save, save_every=every, unroll=unroll, **common)
        run = _call("fixed", *args, jnp.asarray(dt, jnp.float64), fall, static=static)
    else:
        if save_every != 1:
            raise ValueError("save_every is for fixed steps (dt=); adaptive runs save at saveat")
        if method not in ("tsit5", "dop853"):
            raise ValueError(f"method must be 'tsit5' or 'dop853', got {method!r}")
        t_end = _real_scalar("t_final", t_final, positive=True)
        tolerances = (_real_scalar("rtol", rtol, positive=True), _real_scalar("atol", atol, positive=True))
        if not _is_traced(rtol) and float(rtol) < 1e-14:
            raise ValueError(f"rtol must be >= 1e-14 (float64 round-off), got {rtol!r}")
        save_t = _save_times(saveat, t_end)
        static = _Static(method=method, **common)
        steps = (
            jnp.asarray(max_steps, jnp.int32)
            if _is_traced(max_steps)
            else jnp.asarray(min(max_steps, 2**31 - 1), jnp.int32)
        )
        first = _real_scalar("dt0", dt0, positive=True)
        run = _call("adaptive", *args, t_end, *tolerances, steps, first, fall, save_t, static=static)
    if throw:
        _raise_on_failure(run)
    return run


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
        tau = jnp.stack(
            [
                torque_value("roll_torque", roll_torque, torques[0], t, x),
                torque_value("steer_torque", steer_torque, torques[1], t, x),
            ]
        )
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
    from the same perturbation as `simulate`, by fixed-step RK4.

    Same arguments and output fields as `simulate` with `dt` (`q`, `qdot` are (roll,
    steer) and their rates; `heading` integrates Meijaard's yaw rate `(v delta + c delta')
    cos(lam) / w`; the rear contact moves at `speed` along the heading, the front one is
    `w` ahead; `constraint_residual` 0, `energy` NaN, `status` ok). Accepts a `Benchmark`
    (a `Multibody` is converted by `to_benchmark`).
    """
    require_float64("simulate_linear")
    bike = as_float64(as_benchmark(bike), "simulate_linear: bike")
    n_save, every = _fixed_steps(t_final, dt, save_every, max_steps)
    x0 = jnp.stack(
        [
            _real_scalar(n, v)
            for n, v in zip(("roll", "steer", "roll_rate", "steer_rate"), (roll, steer, roll_rate, steer_rate))
        ]
    )
    roll_spec, roll_value = _torque_spec("roll_torque", roll_torque)
    steer_spec, steer_value = _torque_spec("steer_torque", steer_torque)
    return _linear_jit(
        bike, _real_scalar("speed", speed), x0, jnp.asarray(dt, jnp.float64), jnp.stack([roll_value, steer_value]),
        n_save=n_save, save_every=every, roll_torque=roll_spec, steer_torque=steer_spec,
    )  # fmt: skip
