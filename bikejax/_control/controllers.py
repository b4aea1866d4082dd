"""Controllers as parts of a composed bicycle (`Bicycle(bike, controller=...)`, slot
"controller"), for the linear closed loop and for `simulate`.

Each controller is a pytree whose numbers are traced leaves (changing a gain compiles
nothing; gradients flow to it) and implements two hooks (`docs/composition.md`):

* `state_space_terms(bicycle, speed, A, B) -> (A, B)`: the linear closed loop, with the
  controller's own states appended after the bicycle's where it has any; B keeps the
  external torque inputs (which add to the controller's, as in BicycleParameters'
  `Meijaard2007WithFeedbackModel`: `x' = (A - B K) x + B u`);
* for the nonlinear runs: `bind(bike, speed)` (the law of one run: gains of a schedule
  evaluated at its speed), then `init(bike, speed) -> z0`, `rates(t, x, z) -> z'` and
  `torques(t, x, z) -> (roll torque, steer torque)` [N m], x the bicycle's state as
  `CONTROL_STATE` (Meijaard's conventions: angles positive to the right).

`StateFeedback(K)`: u = -K x on (roll, steer, roll rate, steer rate). `BalanceAssist`:
T_steer = gain (v0 - v) roll_rate below v0. `LQR(Q, R)`: the regulator of `lqr` at each
speed. `RiderController(gains)`: the compensatory rider model of Hess, Moore and Hubbard (2012)
(`RiderGains`), with its neuromuscular filter as controller states.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, ClassVar, TypeVar

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from .._core.checks import is_traced, real_scalar
from .._core.torques import CONTROL_STATE
from .._handling.rider import NEUROMUSCULAR, RiderGains, rider_choice
from .._linear.system import state_space
from .._parameters.benchmark import Benchmark
from .._parameters.composed import base_of
from .._parameters.multibody import as_benchmark
from .._parameters.parameter_set import ParameterSet, parameter_set
from .._parameters.validity import InvalidParameterError, Validity
from .riccati import input_columns, regulator

__all__ = ["GAIN_NAMES", "LQR", "BalanceAssist", "RiderController", "SmoothStep", "StateFeedback", "sampled_state"]

ROLL, STEER, ROLL_RATE, _, HEADING, _, LATERAL, SPEED = range(len(CONTROL_STATE))  # CONTROL_STATE's order
GAIN_NAMES = {
    "roll": ("kTphi_phi", "kTphi_del", "kTphi_phid", "kTphi_deld"),
    "steer": ("kTdel_phi", "kTdel_del", "kTdel_phid", "kTdel_deld"),
}
"""BicycleParameters' names of the gains of `StateFeedback`, by input (the row of K) and state
(roll, steer, roll rate, steer rate): a `Bicycle`'s parameters "controller.<name>"."""
_GAIN_INDEX = {name: (row, col) for row, names in enumerate(GAIN_NAMES.values()) for col, name in enumerate(names)}


def sampled_state(run: Any, speed: ArrayLike) -> Array:
    """The samples of a driven run (a `Trajectory`) as a controller sees them, (n, 8) in
    `CONTROL_STATE`'s order and Meijaard's signs (the lateral position positive right);
    `speed` [m/s] the run's."""
    lateral = -run.rear_contact[:, 1]
    return jnp.stack(
        [run.roll, run.steer, run.roll_rate, run.steer_rate, run.heading, run.rear_contact[:, 0], lateral,
         jnp.full_like(run.roll, speed)], -1,
    )  # fmt: skip


def _each(fn: Callable[..., Any], batch: tuple[int, ...], *trees: Any) -> Any:
    """`fn` member by member over `batch` (every leaf broadcast to it in front)."""
    spread = [jax.tree.map(lambda x: jnp.broadcast_to(x, (*batch, *jnp.shape(x)[len(batch) :])), t) for t in trees]
    size = int(np.prod(batch))
    flat = [jax.tree.map(lambda x: x.reshape(size, *x.shape[len(batch) :]), t) for t in spread]
    out = jax.vmap(fn)(*flat)
    return jax.tree.map(lambda x: x.reshape(*batch, *x.shape[1:]), out)


def _torque_pair(u: Array, columns: tuple[int, ...]) -> tuple[Array, Array]:
    """(roll, steer) torques [N m] of the controller's inputs in `columns` of (roll, steer)."""
    full = jnp.zeros(2).at[jnp.array(columns)].set(u)
    return full[0], full[1]


C = TypeVar("C")


def _unchecked(cls: type[C], **fields: Any) -> C:
    """An instance of a frozen controller with these fields, its checks skipped (unflattening
    rebuilds traced or batched leaves, which need not pass them)."""
    obj = object.__new__(cls)
    for name, value in fields.items():
        object.__setattr__(obj, name, value)
    return obj


class Stateless:
    """The nonlinear-run hooks of a controller without states whose law does not depend on
    the run (no schedule to bind): itself, no states."""

    def bind(self, bike: Any, speed: Array) -> Any:
        return self

    def init(self, bike: Any, speed: Array) -> Array:
        return jnp.zeros(0)

    def rates(self, t: Array, x: Array, z: Array) -> Array:
        return z


# --- full-state feedback -------------------------------------------------------------------


@jax.tree_util.register_pytree_node_class
@dataclasses.dataclass(frozen=True)
class StateFeedback(Stateless):
    """u = -K x on x = (roll, steer, roll rate, steer rate) [rad, rad/s]; `K` (m x 4) [N m/rad,
    N m s/rad], its rows the `inputs` (default roll and steer torque for two rows, steer
    torque for one): BicycleParameters' `Meijaard2007WithFeedbackModel` convention, the eight
    gains kTphi_phi, kTphi_del, kTphi_phid, kTphi_deld, kTdel_phi, ..., kTdel_deld row by row."""

    K: Any
    inputs: tuple[str, ...] = ()
    slot: ClassVar[str] = "controller"
    validity: ClassVar[Validity] = Validity(positive=(), intervals={}, inertias={})  # any real gain

    def __post_init__(self) -> None:
        K = self.K if is_traced(self.K) else jnp.asarray(np.asarray(self.K, dtype=np.float64))
        if K.ndim < 2 or K.shape[-1] != 4 or K.shape[-2] not in (1, 2):
            raise InvalidParameterError(f"StateFeedback: K must be 1x4 or 2x4 (inputs x states), got shape {K.shape}")
        if not is_traced(K) and not np.all(np.isfinite(np.asarray(K))):
            raise InvalidParameterError("StateFeedback: K must be finite")
        inputs = tuple(self.inputs) or (("roll", "steer") if K.shape[-2] == 2 else ("steer",))
        input_columns("StateFeedback", inputs, 2)
        if len(inputs) != K.shape[-2]:
            raise InvalidParameterError(f"StateFeedback: inputs {inputs} must name the {K.shape[-2]} rows of K")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "inputs", inputs)

    def tree_flatten(self) -> tuple[tuple[Any], tuple[str, ...]]:
        return (self.K,), self.inputs

    @classmethod
    def tree_unflatten(cls, inputs: tuple[str, ...], leaves: Any) -> StateFeedback:
        return _unchecked(cls, K=leaves[0], inputs=inputs)

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """The leading axes of a batch of gains (`simulate_batch`: one set per run)."""
        return tuple(self.K.shape[:-2])

    # the gains by name, as a part's parameters ("controller.kTdel_phid": `parameter_names`, `optimize`)

    def names(self) -> tuple[str, ...]:
        """The gains' names, K row by row (`GAIN_NAMES` of the `inputs`)."""
        return tuple(name for row in self.inputs for name in GAIN_NAMES[row])

    def _entry(self, name: str) -> tuple[int, int]:
        """(row, column) of the gain `name` in K."""
        if name not in self.names():
            known = ", ".join(self.names())
            raise InvalidParameterError(f"StateFeedback: unknown gain {name!r}; the gains are {known}")
        return self.inputs.index(tuple(GAIN_NAMES)[_GAIN_INDEX[name][0]]), _GAIN_INDEX[name][1]

    def __getattr__(self, name: str) -> Any:  # only for names that are not attributes: the gains
        fields = self.__dict__
        if name not in _GAIN_INDEX or "inputs" not in fields or "K" not in fields or name not in self.names():
            raise AttributeError(f"StateFeedback has no attribute or gain {name!r}")
        row, col = self._entry(name)
        return self.K[..., row, col]

    def replace(self, **gains: Any) -> StateFeedback:
        """A copy with some gains changed by name [N m/rad, N m s/rad] (traceable)."""
        K = self.K
        for name, value in gains.items():
            row, col = self._entry(name)
            K = jnp.asarray(K).at[..., row, col].set(value)
        return StateFeedback(K, self.inputs)

    def state_space_terms(self, bicycle: Any, speed: Array, A: Array, B: Array) -> tuple[Array, Array]:
        columns = list(input_columns("StateFeedback", self.inputs, B.shape[-1]))
        n = A.shape[-1]
        K = jnp.zeros((*self.K.shape[:-1], n)).at[..., :4].set(self.K)
        return A - B[..., columns] @ K, B

    def torques(self, t: Array, x: Array, z: Array) -> tuple[Array, Array]:
        return _torque_pair(-self.K @ x[:4], input_columns("StateFeedback", self.inputs, 2))


# --- balance assist ------------------------------------------------------------------------


@parameter_set
class BalanceAssist(Stateless, ParameterSet):
    """The balance-assist law `T_steer = gain (v0 - v) roll_rate` below the speed `v0`, zero
    above (the TU Delft balance-assist bicycle's law); v [m/s] the forward speed."""

    gain: Any = 8.0
    v0: Any = 5.0
    slot: ClassVar[str] = "controller"
    units: ClassVar[dict[str, str]] = {"gain": "N m s", "v0": "m/s"}
    descriptions: ClassVar[dict[str, str]] = {
        "gain": "steer torque per roll rate and per m/s below v0",
        "v0": "speed above which the assist is off",
    }
    validity: ClassVar[Validity] = Validity(positive=("v0",), intervals={}, inertias={})

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return tuple(np.broadcast_shapes(np.shape(self.gain), np.shape(self.v0)))

    def _factor(self, speed: Array) -> Array:
        return self.gain * jnp.maximum(self.v0 - speed, 0.0)

    def state_space_terms(self, bicycle: Any, speed: Array, A: Array, B: Array) -> tuple[Array, Array]:
        k = jnp.asarray(self._factor(speed))[..., None]
        return A.at[..., :, ROLL_RATE].add(B[..., :, 1] * k), B

    def torques(self, t: Array, x: Array, z: Array) -> tuple[Array, Array]:
        return jnp.zeros(()), self._factor(x[SPEED]) * x[ROLL_RATE]


# --- LQR -----------------------------------------------------------------------------------


@jax.tree_util.register_pytree_node_class
@dataclasses.dataclass(frozen=True)
class LQR:
    """The linear-quadratic regulator of `lqr` as a gain schedule: at each speed the gains
    `K(v)` of `Q` (4x4) and `R` (m x m) for the named `inputs` (default the steer torque),
    u = -K(v) x. In `simulate` the gains are those at the run's speed."""

    Q: Any = None
    R: Any = None
    inputs: tuple[str, ...] = ("steer",)
    slot: ClassVar[str] = "controller"

    def __post_init__(self) -> None:
        inputs = (self.inputs,) if isinstance(self.inputs, str) else tuple(self.inputs)
        input_columns("LQR", inputs, 2)
        Q = jnp.eye(4) if self.Q is None else jnp.asarray(self.Q, jnp.float64)
        R = jnp.eye(len(inputs)) if self.R is None else jnp.asarray(self.R, jnp.float64)
        if Q.shape != (4, 4) or R.shape != (len(inputs), len(inputs)):
            m = len(inputs)
            raise InvalidParameterError(f"LQR: Q must be 4x4 and R {m}x{m}, got {Q.shape} and {R.shape}")
        for name, value in (("Q", Q), ("R", R)):
            if not is_traced(value) and not np.all(np.isfinite(np.asarray(value))):
                raise InvalidParameterError(f"LQR: {name} must be finite")
        object.__setattr__(self, "Q", Q)
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "inputs", inputs)

    def tree_flatten(self) -> tuple[tuple[Any, Any], tuple[str, ...]]:
        return (self.Q, self.R), self.inputs

    @classmethod
    def tree_unflatten(cls, inputs: tuple[str, ...], leaves: Any) -> LQR:
        return _unchecked(cls, Q=leaves[0], R=leaves[1], inputs=inputs)

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return tuple(self.Q.shape[:-2])

    def gains(self, A: Array, B: Array) -> Array:
        """K (m x 4) of the plant (A, B) (one member)."""
        columns = list(input_columns("LQR", self.inputs, B.shape[-1]))
        return regulator(A, B[:, columns], self.Q, self.R)[0]

    def state_space_terms(self, bicycle: Any, speed: Array, A: Array, B: Array) -> tuple[Array, Array]:
        if A.shape[-1] != 4:
            raise NotImplementedError("LQR: the regulator is for the four states of the Whipple bicycle")
        columns = list(input_columns("LQR", self.inputs, B.shape[-1]))
        K = _each(self.gains, A.shape[:-2], A, B)
        return A - B[..., columns] @ K, B

    def bind(self, bike: Any, speed: Array) -> StateFeedback:
        A, B = state_space(base_of(bike), speed)
        return StateFeedback(self.gains(A, B), self.inputs)


# --- the rider model -----------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class SmoothStep:
    """A command of the rider model: `size (1 - cos(pi s)) / 2`, s = (t - start) / duration
    clipped to [0, 1]: 0 before `start` [s], `size` after `start + duration`, a half cosine
    between (continuous rate). A lane change of `size` [m] as `RiderController(gains,
    reference=SmoothStep(...))`, a heading change of `size` [rad] as `heading=SmoothStep(...)`.
    Its numbers are static (hashable: equal commands share one compile)."""

    size: float
    start: float = 1.0
    duration: float = 2.0

    def __post_init__(self) -> None:
        real_scalar("SmoothStep", "size", self.size)
        real_scalar("SmoothStep", "start", self.start, nonnegative=True)
        real_scalar("SmoothStep", "duration", self.duration, positive=True)
        for name in ("size", "start", "duration"):
            object.__setattr__(self, name, float(getattr(self, name)))

    def __call__(self, t: ArrayLike) -> Array:
        s = jnp.clip((jnp.asarray(t, jnp.float64) - self.start) / self.duration, 0.0, 1.0)
        return 0.5 * self.size * (1.0 - jnp.cos(jnp.pi * s))


@jax.tree_util.register_pytree_node_class
@dataclasses.dataclass(frozen=True)
class RiderController:
    """The compensatory rider model of Hess, Moore and Hubbard (2012): five nested loops on
    steer, roll rate, roll, heading and lateral position, through the neuromuscular filter
    `G_nm = w_nm^2 / (s^2 + 2 z_nm w_nm s + w_nm^2)` (`bikejax/_handling/rider.py`):

        T_steer = G_nm k_delta [k_phidot (k_phi (k_psi (psi_c - psi) - phi) - phi') - delta],
        psi_c = k_y (y_c - y) (a lane), or psi_c = heading(t) (a heading, the lateral loop open).

    `gains`: a `RiderGains` (fixed gains, e.g. `rider_gains(bike, speed)`), or None for the
    published rules' gains at each speed (a schedule). Controller states (T, T') [N m, N m/s],
    and in the linear model the heading psi [rad] and the front contact's lateral position
    y [m] (`psi' = (v delta + c delta') cos(lam) / w`, `y' = v (psi + delta cos(lam))`) after
    the bicycle's. In `simulate`, y is the front contact's lateral position to first order
    in the steer (`y_rear + w sin(psi) - c cos(lam) sin(delta)`). The command, a static
    function of time t [s] (None: 0): `reference(t)` the lane y_c [m], or `heading(t)` the
    heading psi_c [rad] (not both); angles and positions positive to the right."""

    gains: Any = None
    reference: Any = None
    heading: Any = None
    geometry: Any = None  # (w, c, lam) of the bound bicycle (set by `bind`)
    slot: ClassVar[str] = "controller"

    def tree_flatten(self) -> tuple[tuple[Any, Any], tuple[Any, Any]]:
        return (self.gains, self.geometry), (self.reference, self.heading)

    @classmethod
    def tree_unflatten(cls, commands: tuple[Any, Any], leaves: Any) -> RiderController:
        return _unchecked(cls, gains=leaves[0], geometry=leaves[1], reference=commands[0], heading=commands[1])

    def __post_init__(self) -> None:
        if self.gains is not None and not isinstance(self.gains, RiderGains):
            raise InvalidParameterError(
                f"RiderController: gains must be a RiderGains or None, got {type(self.gains).__name__}"
            )
        if self.reference is not None and not callable(self.reference):
            raise InvalidParameterError("RiderController: reference must be None or a function of time t -> y_c [m]")
        if self.heading is not None and not callable(self.heading):
            raise InvalidParameterError("RiderController: heading must be None or a function of time t -> psi_c [rad]")
        if self.reference is not None and self.heading is not None:
            raise InvalidParameterError("RiderController: give a lane (reference) or a heading command, not both")

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return () if self.gains is None else tuple(np.shape(self.gains.k_delta))

    def _gains_at(self, bench: Benchmark, speed: Array) -> RiderGains:
        if self.gains is not None:
            return self.gains
        return rider_choice(bench, speed)[1]

    def state_space_terms(self, bicycle: Any, speed: Array, A: Array, B: Array) -> tuple[Array, Array]:
        if A.shape[-1] != 4:
            raise NotImplementedError("RiderController: the rider model is for the four states of the Whipple bicycle")
        bench = as_benchmark(base_of(bicycle))
        batch = A.shape[:-2]
        return _each(lambda b, v, a, bb: self._closed_loop(b, v, a, bb), batch, bench, jnp.asarray(speed), A, B)

    def _outer(self, g: RiderGains) -> tuple[Array, Array]:
        """(the command's gain in the torque command before the filter [N m per m or rad],
        the lateral position's)."""
        kpsi = g.k_delta * g.k_phidot * g.k_phi * g.k_psi
        if self.heading is not None:  # the lateral loop open
            return kpsi, jnp.zeros_like(kpsi)
        return kpsi * g.k_y, kpsi * g.k_y

    def command_input(self, bike: Any, speed: ArrayLike) -> Array:
        """b (..., 8): the command's column in the linear closed loop `x' = A x + b r(t)`
        (`state_space`'s A; r the lane y_c [m], or with `heading` the heading psi_c [rad])."""
        bench = as_benchmark(base_of(bike))
        wn, _ = NEUROMUSCULAR

        def column(b: Benchmark, v: Array) -> Array:
            return jnp.zeros(8).at[5].set(wn * wn * self._outer(self._gains_at(b, v))[0])

        v = jnp.asarray(speed, jnp.float64)
        return _each(column, v.shape, bench, v)

    def _closed_loop(self, bench: Benchmark, v: Array, A: Array, B: Array) -> tuple[Array, Array]:
        """The 8-state loop (phi, delta, phi', delta', T, T', psi, y) of one member."""
        wn, zn = NEUROMUSCULAR
        g = self._gains_at(bench, v)
        cos = jnp.cos(bench.lam)
        kpp = g.k_delta * g.k_phidot * g.k_phi
        kpsi = kpp * g.k_psi
        row = jnp.stack([-kpp, -g.k_delta, -g.k_delta * g.k_phidot, 0.0, 0.0, 0.0, -kpsi, -self._outer(g)[1]])
        out = jnp.zeros((8, 8)).at[:4, :4].set(A).at[:4, 4].set(B[:, 1]).at[4, 5].set(1.0)
        out = out.at[5].set(wn * wn * row).at[5, 4].add(-wn * wn).at[5, 5].add(-2 * zn * wn)
        out = out.at[6, 1].set(v * cos / bench.w).at[6, 3].set(bench.c * cos / bench.w)
        out = out.at[7, 6].set(v).at[7, 1].set(v * cos)
        return out, jnp.zeros((8, B.shape[-1])).at[:4].set(B)

    def bind(self, bike: Any, speed: Array) -> RiderController:
        bench = as_benchmark(base_of(bike))
        geometry = jnp.stack([jnp.asarray(bench.w), jnp.asarray(bench.c), jnp.asarray(bench.lam)])
        bound = RiderController(self._gains_at(bench, speed), self.reference, self.heading)
        object.__setattr__(bound, "geometry", geometry)
        return bound

    def init(self, bike: Any, speed: Array) -> Array:
        return jnp.zeros(2)

    def lateral(self, x: Array) -> Array:
        """The front contact's lateral position [m] (positive right) to first order in the steer."""
        w, c, lam = self.geometry[0], self.geometry[1], self.geometry[2]
        return x[LATERAL] + w * jnp.sin(x[HEADING]) - c * jnp.cos(lam) * jnp.sin(x[STEER])

    def command(self, t: Array, x: Array, z: Array) -> Array:
        """The rider's steer torque command before the neuromuscular filter [N m]."""
        g = self.gains
        if self.heading is not None:
            psi_c = jnp.asarray(self.heading(t), jnp.float64)
        else:
            lane = jnp.zeros(()) if self.reference is None else jnp.asarray(self.reference(t), jnp.float64)
            psi_c = g.k_y * (lane - self.lateral(x))
        roll = g.k_psi * (psi_c - x[HEADING])
        return g.k_delta * (g.k_phidot * (g.k_phi * (roll - x[ROLL]) - x[ROLL_RATE]) - x[STEER])

    def rates(self, t: Array, x: Array, z: Array) -> Array:
        wn, zn = NEUROMUSCULAR
        return jnp.stack([z[1], wn * wn * (self.command(t, x, z) - z[0]) - 2 * zn * wn * z[1]])

    def torques(self, t: Array, x: Array, z: Array) -> tuple[Array, Array]:
        return jnp.zeros(()), z[0]
