"""Gradient-based design: a bounded optax optimizer over chosen parameters of a bicycle.

`optimize(bike, objective, free, bounds=..., constraints=..., steps=..., optimizer=...)`
runs optax on an unconstrained reparameterization of the free parameters (`_Transform`:
a sigmoid onto finite bounds, an exponential onto half-open ones), rejects (by halving)
any step that leaves the physically valid set (`validate()` on every iterate: the class's
`validity` rules, with the triangle inequality) or the objective's domain (a non-finite
value, e.g. no admissible rider gains for `peak_hqm`), and returns an `OptimizeResult`
with the bicycle, the path and the final gradient. The objectives are in `objectives`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array

from .._core.precision import as_float64
from .._core.results import RESULTS
from .._parameters.benchmark import Benchmark
from .._parameters.composed import Bicycle, base_of, get_parameter, parameter_names, parameter_range
from .._parameters.multibody import Multibody
from .._parameters.parameter_set import InvalidParameterError
from .objectives import Bike, Objective

__all__ = ["CONSTRAINTS", "History", "OptimizeResult", "optimize", "physical_range"]

_CARRIER = {Benchmark: "mB", Multibody: "m_2"}  # absorbs mass changes under "total_mass"
_MASSES = {Benchmark: ("mR", "mB", "mH", "mF"), Multibody: ("m_1", "m_2", "m_3", "m_4")}

CONSTRAINTS: dict[str, str] = {
    "total_mass": "hold the total mass: the rear frame (with rider) mass mB / m_2 takes up "
    "every change of the other masses (and must not be free)",
}
"""Equality constraints `optimize` accepts, each enforced exactly by elimination."""


def physical_range(kind: type[Benchmark] | type[Multibody], name: str) -> tuple[float, float]:
    """The open interval of values of parameter `name` of `kind` (Benchmark or Multibody)
    that its validity rules allow on its own (`kind.validity.range`: masses, radii,
    diagonal inertias > 0; lam and epsilon in (-pi/2, pi/2)); (-inf, inf) for the others.
    Joint conditions (inertia tensors, cos(beta - epsilon) > 0) are checked on every
    iterate instead."""
    if name not in kind.names():
        raise InvalidParameterError(f"{kind.__name__}: unknown parameter {name!r}")
    return kind.validity.range(name)


class _Transform(NamedTuple):
    """x = lo + (hi - lo) sigmoid(u) (finite bounds), lo + (x0 - lo) e^u or hi - (hi - x0) e^u
    (one bound), x0 + |x0| u (none; scale 1 where x0 = 0): u is dimensionless and 0 or
    logit(relative position) at the start, so one learning rate suits every parameter.

    Static (hashable, part of the compiled step's key): the names and which bounds are
    finite. The values `lo`, `hi`, `x0` are arrays passed to `physical`, so a new bicycle
    or new bounds reuse the compiled step."""

    names: tuple[str, ...]
    sides: tuple[tuple[bool, bool], ...]  # (finite lo, finite hi) per name

    def physical(self, limits: Array, u: Array) -> dict[str, Array]:
        """The free parameters at u; `limits` rows (lo, hi, x0) per name."""
        out = {}
        for k, (name, (has_lo, has_hi)) in enumerate(zip(self.names, self.sides)):
            lo, hi, x0 = limits[k, 0], limits[k, 1], limits[k, 2]
            if has_lo and has_hi:
                out[name] = lo + (hi - lo) * jax.nn.sigmoid(u[k])
            elif has_lo:
                out[name] = lo + (x0 - lo) * jnp.exp(u[k])
            elif has_hi:
                out[name] = hi - (hi - x0) * jnp.exp(u[k])
            else:
                out[name] = x0 + jnp.where(x0 == 0, 1.0, jnp.abs(x0)) * u[k]
        return out


def _initial_u(transform: _Transform, limits: np.ndarray) -> Array:
    u = [
        math.log((x0 - lo) / (hi - x0)) if has_lo and has_hi else 0.0
        for (lo, hi, x0), (has_lo, has_hi) in zip(limits, transform.sides)
    ]
    return jnp.asarray(u, dtype=jnp.float64)


def _scalar(bike: Bike, name: str) -> float:
    value = np.asarray(get_parameter(bike, name), dtype=np.float64)
    if value.shape != ():
        raise ValueError(f"optimize: needs a single bicycle, but {name} has shape {value.shape}")
    return float(value)


def _transform(
    bike: Bike, free: Sequence[str], bounds: Mapping[str, tuple[float, float]]
) -> tuple[_Transform, np.ndarray]:
    """(the transform, its limits: rows (lo, hi, x0) per free parameter)."""
    kind = type(base_of(bike))
    if isinstance(free, str) or not free:
        raise ValueError("optimize: free must be a non-empty sequence of parameter names")
    for name in free:
        if name not in parameter_names(bike):
            raise InvalidParameterError(f"optimize: unknown free parameter {name!r} of {type(bike).__name__}")
        if name in kind.validity.tied:
            raise InvalidParameterError(f"optimize: {name} puts a wheel mass centre at its axle and cannot be free")
    if len(set(free)) != len(free):
        raise ValueError(f"optimize: free parameters repeat: {list(free)}")
    extra = sorted(set(bounds) - set(free))
    if extra:
        raise ValueError(f"optimize: bounds given for {', '.join(extra)}, which are not free")
    limits = []
    for name in free:
        p_lo, p_hi = parameter_range(bike, name)
        b_lo, b_hi = (float(x) for x in bounds.get(name, (p_lo, p_hi)))
        value = _scalar(bike, name)
        if not b_lo < b_hi:
            raise ValueError(f"optimize: bounds for {name} need lo < hi, got ({b_lo}, {b_hi})")
        if b_lo < p_lo or b_hi > p_hi:
            raise InvalidParameterError(
                f"optimize: bounds ({b_lo}, {b_hi}) for {name} reach outside its physical range ({p_lo}, {p_hi})"
            )
        if not b_lo < value < b_hi:
            raise ValueError(f"optimize: the initial {name} = {value:.6g} is not inside its bounds ({b_lo}, {b_hi})")
        limits.append((b_lo, b_hi, value))
    sides = tuple((math.isfinite(lo), math.isfinite(hi)) for lo, hi, _ in limits)
    return _Transform(tuple(free), sides), np.asarray(limits, dtype=np.float64)


class _Assembly(NamedTuple):
    """How free values become a whole bicycle (static: kind and constraints)."""

    kind: type[Benchmark] | type[Multibody]
    constraints: tuple[str, ...]

    def __call__(self, bike: Bike, values: Mapping) -> Bike:
        """`bike` with `values` substituted and the constraints applied; concrete values are
        validated by the constructor (InvalidParameterError), traced ones are not. A
        `Bicycle`'s parts take their "slot.field" values by `replace`."""
        if isinstance(bike, Bicycle):
            changes: dict[str, Any] = {"base": self(bike.base, {k: v for k, v in values.items() if "." not in k})}
            for slot, part in bike.parts().items():
                fields = {k.partition(".")[2]: v for k, v in values.items() if k.partition(".")[0] == slot}
                if fields:
                    changes[slot] = part.replace(**fields)
            return bike.replace(**changes)
        full = bike.to_dict() | dict(values)
        if "total_mass" in self.constraints:
            carrier = _CARRIER[self.kind]
            total = sum(getattr(bike, m) for m in _MASSES[self.kind])
            full[carrier] = total - sum(full[m] for m in _MASSES[self.kind] if m != carrier)
        return self.kind(**full | self.kind.validity.tie(full))


def _assembly(bike: Bike, free: Sequence[str], constraints: Sequence[str]) -> _Assembly:
    kind = type(base_of(bike))
    for name in parameter_names(bike):
        _scalar(bike, name)  # a single bicycle: raises naming a batched parameter
    unknown = sorted(set(constraints) - set(CONSTRAINTS))
    if unknown:
        raise ValueError(f"optimize: unknown constraint(s) {', '.join(unknown)}; known: {', '.join(CONSTRAINTS)}")
    carrier = _CARRIER[kind]
    if "total_mass" in constraints and carrier in free:
        raise ValueError(f"optimize: with the total_mass constraint {carrier} takes up mass changes and cannot be free")
    return _Assembly(kind, tuple(constraints))


# --- the optimizer --------------------------------------------------------------------


class History(NamedTuple):
    """The optimization path: one entry per evaluated iterate (the start included)."""

    objective: np.ndarray  # objective values, in the objective's own units
    parameters: dict[str, np.ndarray]  # free parameter values [their units]
    grad_norm: np.ndarray  # |d objective / d u|, u the dimensionless variables (_Transform)


class OptimizeResult(NamedTuple):
    """What `optimize` returns.

    `bike`: the optimized bicycle (validated, same type as the input); `value`: its
    objective; `history`: the path; `grad_norm`: |d objective / d u| at the end (u the
    dimensionless variables); `gradient`: d objective / d parameter at the end, by free
    parameter [objective units per parameter unit] (nonzero at an active bound);
    `converged`: grad_norm <= gtol; `status`: `RESULTS.converged`, `RESULTS.max_steps`,
    `RESULTS.stalled` (no step of 2^-30 the proposed one stayed physically valid) or
    `RESULTS.non_finite` (the objective or its gradient turned NaN or infinite at the last
    iterate, whose `value` it is), members of `RESULTS` with a `.name` and a `.message`;
    `steps`: steps taken.
    """

    bike: Bike
    value: float
    history: History
    grad_norm: float
    gradient: dict[str, float]
    converged: bool
    status: RESULTS
    steps: int


def optimize(
    bike: Bike,
    objective: Objective,
    free: Sequence[str],
    *,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    constraints: Sequence[str] = (),
    steps: int = 200,
    optimizer: optax.GradientTransformation | None = None,
    maximize: bool = False,
    gtol: float = 1e-8,
) -> OptimizeResult:
    """Minimize (or with `maximize=True` maximize) `objective(bike)` over the parameters `free`.

    **Arguments:**

    - `bike`: a single `Benchmark`, `Multibody` or `Bicycle`; the other parameters stay
      fixed.
    - `objective`: a differentiable function of a bicycle of that type returning a scalar
      (the objectives of this module, or your own).
    - `free`: names of the parameters to change, e.g. `["c", "IFyy"]` (trail via `c` or
      `lam` in a Benchmark; via `H_f` or `epsilon` in a Multibody), and a `Bicycle`'s
      parts' as "slot.field", e.g. "arms.stiffness" (`bikejax.parameter_names`).
    - `bounds`: `{name: (lo, hi)}`, inside `physical_range`; unbounded sides default to
      it (e.g. masses (0, inf)). The initial value must lie strictly inside.
    - `constraints`: names from `CONSTRAINTS`, e.g. `("total_mass",)`. The wheelbase is a
      parameter in both parameterizations: it is held by leaving `w` / `W_b` out of `free`.
    - `steps`: the most optimizer steps; `optimizer`: an optax transformation acting on
      the dimensionless variables u (default `optax.adam(0.05)`); `gtol`: stop once
      |d objective / d u| <= gtol.

    Every iterate is a valid bicycle: bounds hold through the reparameterization, and a
    step that breaks a joint condition (triangle inequality, geometry) is replaced by the
    step without the move of one parameter (the first that is valid, so an active
    condition holds that parameter), or else halved until it is valid. Each point is evaluated
    once (value and gradient together; the value is also its domain check). The step is compiled
    once per objective, optimizer object, free names, bound sides and constraints, and
    reused for any bicycle and bound values (pass the same optimizer object to reuse it).
    Returns an `OptimizeResult`. Raises ValueError if the objective or its gradient is not
    finite at the initial bicycle, or if the optimizer proposes a non-finite step (a NaN
    or infinite learning rate).
    """
    if not callable(objective):
        raise TypeError(f"optimize: objective must be callable, got {type(objective).__name__}")
    if not isinstance(bike, (Benchmark, Multibody, Bicycle)):
        raise TypeError(f"optimize: expected a Benchmark, Multibody or Bicycle, got {type(bike).__name__}")
    if steps < 0:
        raise ValueError(f"optimize: steps must be >= 0, got {steps}")
    bike = as_float64(bike, "optimize: bike")
    limits: Any  # the bounds as NumPy, then on the device
    transform, limits = _transform(bike, free, bounds or {})
    setup = _Setup(
        objective, _DEFAULT_OPTIMIZER if optimizer is None else optimizer, transform,
        _assembly(bike, free, constraints), -1.0 if maximize else 1.0,
    )  # fmt: skip
    base = jax.tree.map(lambda x: jnp.asarray(x, jnp.float64), bike)
    u = _initial_u(transform, limits)
    limits = jnp.asarray(limits)
    state = setup.optimizer.init(u)
    values, norms = [], []
    path = [_to_physical(transform, limits, u)]
    status = RESULTS.max_steps
    evaluation = _step(setup, base, limits, u, state)
    for k in range(steps + 1):  # the last pass only evaluates the final iterate
        value, gradient, norm, proposal, state = evaluation
        values.append(float(value))
        norms.append(float(norm))
        if not (math.isfinite(values[-1]) and math.isfinite(norms[-1])):
            if k == 0:
                raise ValueError(
                    f"optimize: the objective is {values[-1]} with gradient norm {norms[-1]} at the initial "
                    "bicycle; it must be finite there"
                )
            status = RESULTS.non_finite
            break
        if norm <= gtol:
            status = RESULTS.converged
            break
        if k == steps:
            break
        if not np.all(np.isfinite(np.asarray(proposal))):
            raise ValueError(f"optimize: the optimizer proposed a non-finite step at step {k} (a NaN or infinite "
                             "learning rate?)")  # fmt: skip
        accepted = _valid_step(setup, bike, base, limits, u, proposal, state)
        if accepted is None:
            status = RESULTS.stalled
            break
        u, physical, evaluation = accepted
        path.append(physical)
    return OptimizeResult(
        bike=setup.assembly(bike, path[-1]),
        value=values[-1],
        history=History(np.asarray(values), {k: np.array([x[k] for x in path]) for k in free}, np.asarray(norms)),
        grad_norm=norms[-1],
        gradient={k: float(v) for k, v in gradient.items()},
        converged=status is RESULTS.converged,
        status=status,
        steps=len(path) - 1,
    )


_DEFAULT_OPTIMIZER = optax.adam(0.05)  # one object, so that the compiled step is reused


class _Setup(NamedTuple):
    """The static part of an optimization: the key of its compiled step."""

    objective: Objective
    optimizer: optax.GradientTransformation
    transform: _Transform
    assembly: _Assembly
    sign: float  # -1 to maximize


@jax.jit(static_argnames=("setup",))
def _step(setup: _Setup, bike: Bike, limits: Array, u: Array, state):
    """(objective, its gradient by physical parameter, |grad_u|, proposed u, optimizer state)."""
    x, pullback = jax.vjp(lambda u: setup.transform.physical(limits, u), u)
    value, gradient = jax.value_and_grad(lambda x: setup.objective(setup.assembly(bike, x)))(x)
    grad_u = setup.sign * pullback(gradient)[0]
    updates, state = setup.optimizer.update(grad_u, state, u)
    return value, gradient, jnp.linalg.norm(grad_u), optax.apply_updates(u, updates), state


@jax.jit(static_argnames=("transform",))
def _physical(transform: _Transform, limits: Array, u: Array) -> dict[str, Array]:
    return transform.physical(limits, u)


def _to_physical(transform: _Transform, limits: Array, u: Array) -> dict[str, float]:
    return {k: float(v) for k, v in _physical(transform, limits, u).items()}


def _valid_step(
    setup: _Setup, bike: Bike, base: Bike, limits: Array, u: Array, proposal: Array, state, halvings: int = 30
):
    """(u, free parameter values, `_step` at u) of the first valid bicycle with a finite objective among: the
    proposal; the proposal with one coordinate kept at u (in order: a joint condition active on that
    parameter, as a triangle inequality IFyy <= 2 IFxx, stops only its move); the proposal
    halved toward u, up to `halvings` times. None if none is valid. The objective and its
    gradient are evaluated once per candidate (`_step`), and the accepted candidate's
    evaluation is the next iteration's."""
    n = u.shape[0]
    keep = (proposal.at[j].set(u[j]) for j in range(n if n > 1 else 0))
    halved = (u + 0.5**k * (proposal - u) for k in range(1, halvings + 1))
    for candidate in itertools.chain([proposal], keep, halved):
        physical = _to_physical(setup.transform, limits, candidate)
        try:
            setup.assembly(bike, physical)
        except InvalidParameterError:
            continue
        evaluation = _step(setup, base, limits, candidate, state)
        if math.isfinite(float(evaluation[0])):
            return candidate, physical, evaluation
    return None
