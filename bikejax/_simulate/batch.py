"""Many runs at once: `simulate` vmapped in chunks of one shape (one compile, bounded
memory), placed on devices with the same `sharding=` as the sweeps, results on the host
(`bikejax/_core/batching.py`).

Every member's numbers are checked as `simulate` checks them; a member with a bad one is
not run and comes back flagged (`RESULTS.invalid_input`, NaN samples), so that one bad
member does not cost the batch; a bad value shared by the whole batch raises, naming it.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, Sharding

from .._core.batching import map_chunks
from .._core.checks import fixed_steps, real_array
from .._core.precision import as_float64, require_float64
from .._core.results import RESULTS
from .._core.trajectory import Trajectory
from .._multibody.composed import nonlinear_base
from .._parameters.benchmark import Benchmark
from .._parameters.composed import Bicycle, parameter_names, parts_of
from .._parameters.multibody import Multibody
from .._parameters.tyres import MagicFormula89
from .deprecated import OLD_KEYWORDS, solver_from_keywords
from .integrate import CPU_COMPILER_OPTIONS, controller_of, simulate
from .solvers import DOP853, RK4, AdaptiveSolver, Solver

__all__ = ["simulate_batch"]

CALLER = "simulate_batch"
# keyword arguments of `simulate` that may vary within a batch (traced, one value per run)
BATCHED = (
    "roll", "steer", "roll_rate", "steer_rate", "fall_angle", "roll_torque", "steer_torque", "lean", "lean_rate",
    "lean_torque",
)  # fmt: skip

# the rule each number must meet, as `simulate` checks it (the solvers check theirs at construction)
_RULES: dict[str, tuple[Callable[[np.ndarray], np.ndarray], str]] = {
    "speed": (np.isfinite, "finite"),
    "t_final": (lambda x: np.isfinite(x) & (x > 0), "finite and > 0"),
    "fall_angle": (lambda x: (x > 0) & (x < math.pi / 2), "in (0, pi/2)"),
}
_FINITE = (np.isfinite, "finite")


def _run_chunk(per_run: list[Any], shared: list[Any], times: Any, static: tuple) -> Trajectory:
    """The vmapped runs of a chunk: `per_run` the leaves with one value per run, `shared`
    those common to the batch (unbatched under `vmap`: a bicycle, solver or controller
    shared by every run is derived once, not once per run), merged by the static
    "layout"; `times` the traced save times, or None where `static` holds the number of
    samples as "saveat" (it sets the output shape)."""
    options = dict(static)
    saveat = options.pop("saveat", times)
    kind, fixed = options.pop("solver")
    treedef, batched = options.pop("layout")

    def one(leaves: list[Any], common: list[Any]) -> Trajectory:
        own, rest = iter(leaves), iter(common)
        member = jax.tree.unflatten(treedef, [next(own) if b else next(rest) for b in batched])
        values = dict(member["values"])
        if kind is RK4:
            solver, t_final = RK4(*fixed[1:]), fixed[0]
        else:
            solver, t_final = kind.tree_unflatten((), member["solver"]), values.pop("t_final")
        model, law, tyres = member["mb"], member["controller"], member["tyres"]
        if tyres is not None:  # held apart from the bicycles' numbers (its laws' arrays are not per-run values)
            model = Bicycle(model, tyres=tyres) if not isinstance(model, Bicycle) else model.replace(tyres=tyres)
        if law is not None:
            model = model.replace(controller=law) if isinstance(model, Bicycle) else Bicycle(model, controller=law)
        return simulate(model, values.pop("speed"), t_final, solver=solver, saveat=saveat, **values, **options)

    return jax.vmap(one, in_axes=(0, None))(per_run, shared)


@functools.cache
def _compiled() -> Any:
    options = CPU_COMPILER_OPTIONS if jax.default_backend() == "cpu" else None
    return jax.jit(_run_chunk, static_argnames=("static",), compiler_options=options)


def _valid(name: str, array: np.ndarray, fall_angle: np.ndarray) -> np.ndarray:
    """Which members of `array` meet the rule of `name` (ValueError if a shared value does not)."""
    rule, text = _RULES.get(name, _FINITE)
    ok = np.asarray(rule(array))
    if name == "roll":
        ok = ok & (np.abs(array) < fall_angle)
        text = "finite with |roll| < fall_angle"
    if np.ndim(ok) == 0 and not ok:
        raise ValueError(f"{CALLER}: {name} must be {text}, got {array.item()!r}")
    return ok


def simulate_batch(
    mb: Multibody | Benchmark | Bicycle,
    speed: Any,
    t_final: Any,
    *,
    solver: Solver | None = None,
    chunk_size: int | None = 1024,
    sharding: Sharding | Mesh | None = None,
    progress: Callable[[int, int], None] | None = None,
    **kwargs: Any,
) -> Trajectory:
    """`simulate` runs of a batch: `speed`, `t_final`, `roll`, `steer`, `roll_rate`,
    `steer_rate`, `fall_angle`, numeric `roll_torque`, `steer_torque` (with a leaning rider
    `lean`, `lean_rate`, numeric `lean_torque`) and the numbers of an
    adaptive `solver` (`DOP853(rtol=np.array([...]))`) may be 1-d arrays with one value per
    run, and `mb` may have array leaves (a batch of bicycles); scalars are shared. The
    other keyword arguments of `simulate` (mode, saveat, events, torque functions,
    diagnostics) are common to the batch, and so is a tyres part (`Tyres`: slipping tyres,
    shared by every run). Every solver works; with `RK4`, `t_final` is one number (it sets
    the step count).

    The runs go in chunks of `chunk_size` (the last one padded with copies of the first
    run), so that memory stays bounded and every chunk uses one compiled program; each
    chunk is placed with `sharding` (a `Sharding`, e.g. `batch_sharding()`, or a `Mesh`:
    the batch is split over its first axis; padded to a multiple of its devices).
    `progress(done, total)` is called after each chunk. Returns a `Trajectory` of NumPy
    arrays on the host with a leading batch axis; every run has its own status. A member
    with a NaN, infinite or out-of-range number (or bicycle parameter) is not run: its
    status is `RESULTS.invalid_input` and its samples are NaN (a solver refuses bad
    numbers when it is made).
    """
    require_float64(CALLER)
    old = {k: kwargs.pop(k) for k in OLD_KEYWORDS if k in kwargs}
    solver = solver_from_keywords(CALLER, solver, (), old)
    solver = DOP853() if solver is None else solver
    if not isinstance(solver, (AdaptiveSolver, RK4)):
        raise ValueError(f"{CALLER}: solver must be bikejax.DOP853(...), bikejax.Tsit5(...) or bikejax.RK4(...)")
    if kwargs.get("throw"):
        raise ValueError(f"{CALLER}: throw=True is not supported; check the statuses")
    law = controller_of(CALLER, mb)
    model = as_float64(mb, f"{CALLER}: mb")
    base = nonlinear_base(CALLER, model, slip=True)
    tyres = parts_of(model).get("tyres")
    if tyres is not None:
        _check_shared_tyres(tyres)
    model = model.replace(base=base, controller=None, tyres=None) if isinstance(model, Bicycle) else base
    bikes = jax.tree.map(lambda x: np.asarray(x, dtype=np.float64), model)
    names = parameter_names(bikes)
    numbers = {"speed": speed, "t_final": t_final}
    numbers |= {k: kwargs.pop(k) for k in BATCHED if k in kwargs and not callable(kwargs[k]) and kwargs[k] is not None}
    if isinstance(solver, RK4):
        if np.ndim(t_final):
            raise ValueError(f"{CALLER}: with RK4, t_final sets the number of steps: one value for the batch")
        if kwargs.get("saveat") is not None:
            raise ValueError(f"{CALLER}: saveat is for the adaptive solvers; RK4 saves every save_every-th step")
        fixed_steps(CALLER, t_final, solver.dt, solver.save_every, solver.max_steps)
        fixed: tuple[Any, ...] = (
            float(numbers.pop("t_final")),
            float(solver.dt),
            solver.save_every,
            solver.unroll,
            solver.max_steps,
        )
        leaves: dict[str, Any] = {}
    else:
        fixed = ()
        leaves = dict(zip(solver.leaf_fields, solver.tree_flatten()[0]))
    arrays = {k: np.asarray(real_array(CALLER, k, v, check_values=False)) for k, v in (numbers | leaves).items()}
    sizes = {k: v.shape[0] for k, v in arrays.items() if v.ndim}
    sizes |= {f"mb.{k}": np.shape(v)[0] for k, v in zip(names, jax.tree.leaves(bikes)) if np.ndim(v)}
    law_batch: tuple[int, ...] = () if law is None else tuple(getattr(law, "batch_shape", ()))
    batched_law = bool(law_batch)
    if batched_law:
        sizes["controller"] = law_batch[0]
    if any(v.ndim > 1 for v in arrays.values()) or any(np.ndim(v) > 1 for v in jax.tree.leaves(bikes)):
        raise ValueError(f"{CALLER}: batched arguments must be 1-d, one value per run")
    if len(set(sizes.values())) > 1:
        raise ValueError(f"{CALLER}: batched arguments disagree in length: {sizes}")
    n = next(iter(sizes.values()), 1)
    valid = np.ones(n, bool)
    fall_angle = arrays.get("fall_angle", np.asarray(math.pi / 3))
    for name, array in arrays.items():
        valid &= _valid(name, array, fall_angle)
    for name, leaf in zip(names, jax.tree.leaves(bikes)):
        valid &= _valid(f"mb.{name}", leaf, fall_angle)
    if n and not valid.any():
        raise ValueError(f"{CALLER}: no member has valid arguments (each number must be finite and in range)")
    first = int(np.argmax(valid)) if n else 0

    def members(x: np.ndarray) -> np.ndarray:  # per run: the invalid ones replaced by a valid member's; else shared
        x = np.asarray(x)
        return np.where(valid, x, x[first]) if x.ndim and n else x

    arrays = {k: members(v) for k, v in arrays.items()}
    if "max_steps" in arrays:
        arrays["max_steps"] = np.minimum(arrays["max_steps"], 2**31 - 1).astype(np.int64)
    tree = {
        "mb": jax.tree.map(members, bikes),
        "values": {k: v for k, v in arrays.items() if k not in leaves},
        "solver": tuple(arrays[k] for k in leaves),
        "controller": None if law is None else jax.tree.map(lambda x: _per_run(x, first, valid, batched_law), law),
        "tyres": None if tyres is None else jax.tree.map(lambda x: np.asarray(x, dtype=np.float64), tyres),
    }
    flat, treedef = jax.tree.flatten(tree)
    per_member = {
        k: jax.tree.map(lambda x: bool(np.ndim(x)), v) for k, v in tree.items() if k not in ("controller", "tyres")
    }
    per_member["controller"] = jax.tree.map(lambda _: batched_law, tree["controller"])
    per_member["tyres"] = jax.tree.map(lambda _: False, tree["tyres"])  # shared: its laws' arrays are not per run
    batched = tuple(jax.tree.leaves(per_member))
    if not any(batched):  # nothing varies: a batch of one
        batched = (True,) * len(flat)
        flat = [np.asarray(x)[None] for x in flat]
    saveat = kwargs.pop("saveat", None)
    times = None
    if isinstance(saveat, (int, np.integer)):  # a number of samples sets the output shape: static
        kwargs["saveat"] = int(saveat)
    elif saveat is not None:  # save times are traced
        times = np.asarray(saveat, dtype=np.float64)
    kwargs["solver"] = (type(solver), fixed)
    kwargs["layout"] = (treedef, batched)
    static = tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in kwargs.items()))
    shared = [x for x, b in zip(flat, batched) if not b]
    run = functools.partial(_compiled(), shared=shared, times=times, static=static)
    per_run = [x for x, b in zip(flat, batched) if b]
    out = map_chunks(CALLER, run, per_run, chunk_size=chunk_size, sharding=sharding, progress=progress)
    if valid.all():
        return out
    return _flag(out, valid)


def _check_shared_tyres(tyres: Any) -> None:
    """A tyres part is shared by the batch: its laws' numbers one value each (a
    `MagicFormula89`'s coefficient vectors 1-d), else one line naming it."""
    for wheel in ("rear", "front"):
        law = getattr(tyres, wheel)
        shapes = [np.ndim(x) for x in jax.tree.leaves(law)]
        expected = [1, 1, 0] if isinstance(law, MagicFormula89) else [0] * len(shapes)
        if shapes != expected:
            raise ValueError(
                f"{CALLER}: the tyres part is shared by the batch: tyres.{wheel} must hold one value per "
                f"coefficient, got leaves of {shapes} dimensions"
            )


def _per_run(leaf: Any, first: int, valid: np.ndarray, batched: bool) -> np.ndarray:
    """A controller leaf: one value per run (n first: the controller's `batch_shape`), the
    invalid members' replaced by a valid one's, or shared by the batch."""
    x = np.asarray(leaf, dtype=np.float64)
    if batched:
        return np.where(valid.reshape(-1, *([1] * (x.ndim - 1))), x, x[first])
    return x


def _flag(run: Trajectory, valid: np.ndarray) -> Trajectory:
    """The members not run: status `invalid_input`, NaN samples and event time, no steps."""

    def flag(x: Any) -> Any:
        if x is None:
            return None
        mask = valid.reshape(-1, *([1] * (x.ndim - 1)))
        return np.where(mask, x, np.nan) if np.issubdtype(x.dtype, np.floating) else x

    out = jax.tree.map(flag, run, is_leaf=lambda x: x is None)
    return out._replace(
        status=np.where(valid, run.status, np.int32(RESULTS.invalid_input)),
        event_index=np.where(valid, run.event_index, -1),
        steps=np.where(valid, run.steps, 0),
        rejected=np.where(valid, run.rejected, 0),
    )
