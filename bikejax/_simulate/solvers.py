"""The integrators of `simulate` as objects, in the style of diffrax's solvers.

* `DOP853(rtol, atol, dt0, max_steps)` (the default) and `Tsit5(...)`: adaptive embedded
  Runge-Kutta pairs (Dormand-Prince 8(5,3), Tsitouras 5(4)) under a PI step-size
  controller, output at any times by dense output (`saveat`);
* `RK4(dt, save_every, unroll, max_steps)`: classical RK4 at a fixed step in `lax.scan`,
  reverse-mode differentiable; the samples are every `save_every`-th step.

Each is a pytree: its numbers (`rtol`, `atol`, `dt0`, `max_steps`; RK4's `dt`) are leaves,
traced in the compiled run, so changing them does not recompile (RK4's step count,
`t_final / dt`, is static: `dt` and `t_final` must then be concrete numbers); RK4's
`save_every`, `unroll` and `max_steps` are static. Arguments are checked at construction
(concrete values; traced ones pass, and a batch flags bad members). A leaf may be an array
with one value per run for `simulate_batch`. Method and measurements: `docs/integrator.md`.
"""

from __future__ import annotations

from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from .._core.checks import is_traced, positive_integer, real_array
from .._core.tableaus import DOP853 as DOP853_TABLEAU
from .._core.tableaus import TSIT5 as TSIT5_TABLEAU
from .._core.tableaus import Tableau

__all__ = ["DEFAULT_MAX_STEPS", "DOP853", "MIN_RTOL", "RK4", "AdaptiveSolver", "Solver", "Tsit5"]

DEFAULT_MAX_STEPS = 1_000_000
MIN_RTOL = 1e-14  # float64 round-off: tighter tolerances cannot be met


def _number(caller: str, name: str, value: Any, **rules: Any) -> Any:
    """A checked real number (or array of them): NumPy float64 when concrete (so that it
    stays concrete when the solver is made inside a trace), else the tracer."""
    checked = real_array(caller, name, value, **rules)
    return checked if is_traced(value) else np.asarray(value, np.float64)


def _max_steps(caller: str, value: Any) -> Any:
    """A positive integer (or an integer array of them, or traced)."""
    if is_traced(value):
        return value
    array = np.asarray(value)
    if array.ndim == 0:
        return positive_integer(caller, "max_steps", value)
    if array.dtype == np.bool_ or not np.issubdtype(array.dtype, np.integer) or not np.all(array >= 1):
        raise ValueError(f"{caller}: max_steps must be positive integers, got {value!r}")
    return array


class Solver:
    """The base of the solver objects: named fields, frozen, a pytree of the `leaf_fields`
    (traced) with the `static_fields` fields as its structure."""

    leaf_fields: ClassVar[tuple[str, ...]] = ()
    static_fields: ClassVar[tuple[str, ...]] = ()

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable: make a new one")

    def _set(self, **fields: Any) -> None:
        for name, value in fields.items():
            object.__setattr__(self, name, value)

    def tree_flatten(self) -> tuple[tuple[Any, ...], tuple[Any, ...]]:
        return tuple(getattr(self, n) for n in self.leaf_fields), tuple(getattr(self, n) for n in self.static_fields)

    @classmethod
    def tree_unflatten(cls, static: tuple[Any, ...], leaves: tuple[Any, ...]) -> Any:
        new = object.__new__(cls)  # no checks: the leaves may be tracers or placeholders
        new._set(**dict(zip(cls.leaf_fields, leaves)), **dict(zip(cls.static_fields, static)))
        return new

    def __repr__(self) -> str:
        def show(value: Any) -> str:
            if is_traced(value) or np.ndim(value) or not hasattr(value, "item"):
                return repr(value)
            return repr(value.item())

        fields = ", ".join(f"{n}={show(getattr(self, n))}" for n in (*self.leaf_fields, *self.static_fields))
        return f"{type(self).__name__}({fields})"


class AdaptiveSolver(Solver):
    """An embedded Runge-Kutta pair with error control (`DOP853`, `Tsit5`).

    `rtol`, `atol`: the tolerances on every state component (the scaled error norm of
    Hairer et al., `docs/integrator.md`; `rtol >= 1e-14`, `atol > 0`); `dt0` [s] the first
    step to try; `max_steps` the most steps, accepted and rejected (the run stops with
    `RESULTS.max_steps`)."""

    tableau: ClassVar[Tableau]
    leaf_fields = ("rtol", "atol", "dt0", "max_steps")
    rtol: Any
    atol: Any
    dt0: Any
    max_steps: Any

    def __init__(self, rtol: Any = 1e-8, atol: Any = 1e-10, dt0: Any = 1e-2, max_steps: Any = DEFAULT_MAX_STEPS):
        caller = type(self).__name__
        checked = _number(caller, "rtol", rtol, positive=True)
        if not is_traced(checked) and not np.all(checked >= MIN_RTOL):
            raise ValueError(f"{caller}: rtol must be >= {MIN_RTOL:g} (float64 round-off), got {rtol!r}")
        self._set(
            rtol=checked,
            atol=_number(caller, "atol", atol, positive=True),
            dt0=_number(caller, "dt0", dt0, positive=True),
            max_steps=_max_steps(caller, max_steps),
        )

    def as_arrays(self) -> Any:
        """A copy with float64 tolerances and first step and an int32 `max_steps` (clipped)."""
        steps = self.max_steps
        steps = steps if is_traced(steps) else np.minimum(np.asarray(steps, np.int64), 2**31 - 1)
        floats = (jnp.asarray(x, jnp.float64) for x in (self.rtol, self.atol, self.dt0))
        return self.tree_unflatten((), (*floats, jnp.asarray(steps, jnp.int32)))


@jax.tree_util.register_pytree_node_class
class DOP853(AdaptiveSolver):
    """Dormand-Prince 8(5,3) (Hairer et al., *Solving ODEs I*, II.10) with its seventh-order
    dense output: the default, the cheapest of the pairs at every rtol from 1e-6 down
    (`docs/integrator.md`). Fields as `AdaptiveSolver`.

    !!! example
        >>> import bikejax
        >>> bikejax.DOP853(rtol=1e-10, atol=1e-12).rtol.item()
        1e-10
    """

    tableau = DOP853_TABLEAU


@jax.tree_util.register_pytree_node_class
class Tsit5(AdaptiveSolver):
    """Tsitouras 5(4) (Tsitouras 2011) with its fifth-order dense output: for loose
    tolerances (rtol about 1e-5 and above). Fields as `AdaptiveSolver`."""

    tableau = TSIT5_TABLEAU


@jax.tree_util.register_pytree_node_class
class RK4(Solver):
    """Classical fourth-order Runge-Kutta at the fixed step `dt` [s], with its third-order
    continuous extension for events.

    `t_final` must be a whole multiple of `dt` and both concrete (they set the static step
    count, at most `max_steps`); the run saves t = 0 and every `save_every`-th step's end;
    `unroll` is the scan's unroll. Forward- and reverse-mode differentiable.

    !!! example
        >>> import bikejax
        >>> bikejax.RK4(dt=1e-3, save_every=10)
        RK4(dt=0.001, save_every=10, unroll=1, max_steps=1000000)
    """

    leaf_fields = ("dt",)
    static_fields = ("save_every", "unroll", "max_steps")
    dt: Any
    save_every: int
    unroll: int
    max_steps: int

    def __init__(self, dt: Any, save_every: int = 1, unroll: int = 1, max_steps: int = DEFAULT_MAX_STEPS):
        caller = "RK4"
        self._set(
            dt=_number(caller, "dt", dt, positive=True),
            save_every=positive_integer(caller, "save_every", save_every),
            unroll=positive_integer(caller, "unroll", unroll),
            max_steps=positive_integer(caller, "max_steps", max_steps),
        )
