"""Parameters of a bicycle fitted to measured eigenvalues and critical speeds.

`fit` minimizes the weighted least-squares misfit between the linear model's eigenvalues
(by mode, `eigenvalues`) and critical speeds (`critical_speeds`) and their measured values
over chosen free `Benchmark` parameters, by Levenberg-Marquardt with the exact Jacobian
(forward-mode autodiff through the closed-form roots). Every iterate stays inside the
bounds and is a physical bicycle by the one validity table (`Benchmark.validity`): a step
that leaves it is refused like one that raises the misfit. The standard errors and the
correlations of the fitted parameters come from the Jacobian at the solution
(the Gauss-Newton covariance). Method and its limits: `docs/experiment.md`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from .._core.checks import positive_integer, real_array, real_scalar
from .._core.precision import as_float64
from .._linear.stability import characteristic_polynomial, critical_speeds, quartic_mode_roots
from .._parameters.benchmark import Benchmark
from .._parameters.parameter_set import InvalidParameterError
from .._parameters.validity import lenient_triangle_inequality

__all__ = ["EIGENVALUE_MODES", "SPEED_MODES", "Fit", "fit"]

EIGENVALUE_MODES: dict[str, int] = {"weave": 0, "capsize": 2, "castor": 3}
"""The modes an eigenvalue measurement may name, and their column of `eigenvalues`."""

SPEED_MODES: tuple[str, str] = ("weave", "capsize")
"""The critical speeds a measurement may name (`CriticalSpeeds` fields)."""

_CALLER = "fit"


class Fit(NamedTuple):
    """The result of `fit` (leading batch axes for a batch of measurement sets).

    - `bike`: the fitted `Benchmark` (the free parameters replaced).
    - `names`: the free parameters, in the order of `values`, `standard_errors` and
      `correlation`; `values` their fitted values (SI units).
    - `standard_errors`: one standard deviation of each fitted value, from the Gauss-Newton
      covariance `covariance` = (J^T J)^-1 of the weighted residuals (with `weights` the
      inverse standard deviations of the measurements; without, scaled by the residual
      variance `2 cost / (m - p)`). Infinite or NaN where the data do not identify a parameter.
    - `correlation`: covariance / (se_i se_j): near +-1 for parameters the measurements
      cannot tell apart.
    - `residuals`: {group: model minus measurement} in the measurements' shapes (complex for
      the weave; NaN where the measurement is missing); groups are the `eigenvalues` modes
      and "weave_speed", "capsize_speed".
    - `cost`: half the sum of the squared weighted residuals; `measurements`: m, the number
      of real measurements used; `steps`: Levenberg-Marquardt iterations; `converged`:
      whether the step or the cost change fell below the tolerance before `max_steps`.
    """

    bike: Benchmark
    names: tuple[str, ...]
    values: Array
    standard_errors: Array
    correlation: Array
    covariance: Array
    residuals: dict[str, Array]
    cost: Array
    measurements: Array
    steps: Array
    converged: Array


class _Data(NamedTuple):
    """The measurements as real arrays (NaN: missing) and their weights, one member."""

    values: dict[str, Array]  # group -> real array (the weave's real and imaginary parts stacked last)
    weights: dict[str, Array]


@jax.custom_jvp
def _mode_roots(coefficients: Array) -> Array:
    """`quartic_mode_roots`, differentiated implicitly: a simple root s of p moves by
    -(dp)(s) / p'(s), far cheaper to compile than the derivative of the closed form."""
    return quartic_mode_roots(coefficients)


@_mode_roots.defjvp
def _mode_roots_jvp(primals, tangents):
    (a,), (da,) = primals, tangents
    s = quartic_mode_roots(a)
    powers = s[..., None] ** jnp.arange(4, -1, -1)  # s^4 ... s^0, as the coefficients
    value_change = jnp.sum(da[..., None, :] * powers, -1)
    slope = jnp.sum(a[..., None, :4] * jnp.arange(4, 0, -1) * powers[..., 1:], -1)
    return s, -value_change / slope


def _model(bike: Benchmark, speeds: Array, groups: tuple[str, ...]) -> dict[str, Array]:
    """The model's value of each measured group, as the real arrays of `_Data` (eigenvalues
    by mode as `eigenvalues` orders them, forward speeds)."""
    out: dict[str, Array] = {}
    if any(g in EIGENVALUE_MODES for g in groups):
        roots = _mode_roots(characteristic_polynomial(bike, speeds))
        for g in groups:
            if g == "weave":
                out[g] = jnp.stack([roots[:, 0].real, roots[:, 0].imag], -1)
            elif g in EIGENVALUE_MODES:
                out[g] = roots[:, EIGENVALUE_MODES[g]].real
    if any(g.endswith("_speed") for g in groups):
        speeds_ = critical_speeds(bike)
        for g in groups:
            if g.endswith("_speed"):
                out[g] = getattr(speeds_, g.removesuffix("_speed"))
    return out


def _residual_vector(bike: Benchmark, names, x, speeds, data: _Data) -> Array:
    model = _model(bike.replace(**dict(zip(names, x))), speeds, tuple(data.values))
    parts = []
    for g, measured in data.values.items():
        known = jnp.isfinite(measured)
        r = data.weights[g] * (model[g] - jnp.where(known, measured, 0.0))
        parts.append(jnp.where(known, r, 0.0).ravel())
    return jnp.concatenate(parts)


class _State(NamedTuple):
    x: Array  # the accepted iterate, its residuals, Jacobian and cost
    r: Array
    jac: Array
    cost: Array
    trial: Array  # the next point to evaluate
    damping: Array
    step: Array
    converged: Array


@functools.partial(jax.jit, static_argnames=("names", "max_steps", "scaled"))
def _solve(bike, names, x0, lo, hi, speeds, data, *, max_steps, tol, scaled):
    """Levenberg-Marquardt (Marquardt's diagonal scaling) from x0 within [lo, hi], one member.

    Each iteration evaluates one trial point (residuals and Jacobian together), accepts it if
    it is a valid bicycle that does not raise the cost, and proposes the next trial."""

    def residual(x):
        r = _residual_vector(bike, names, x, speeds, data)
        return r, r

    def body(s: _State) -> _State:
        jac_t, r_t = jax.jacfwd(residual, has_aux=True)(s.trial)
        cost_t = 0.5 * jnp.sum(r_t * r_t)
        first = s.step == 0
        ok = bike.replace(**dict(zip(names, s.trial))).valid() & jnp.isfinite(cost_t)
        better = ok & (first | (cost_t <= s.cost))
        small_step = jnp.all(jnp.abs(s.trial - s.x) <= tol * (jnp.abs(s.x) + tol))
        small_change = s.cost - cost_t <= tol * tol * s.cost
        converged = better & ~first & (small_step | small_change) | better & (cost_t == 0)
        x, r, jac, cost = (
            jnp.where(better, new, old) for new, old in ((s.trial, s.x), (r_t, s.r), (jac_t, s.jac), (cost_t, s.cost))
        )
        damping = jnp.where(first, s.damping, jnp.where(better, jnp.maximum(s.damping / 3, 1e-12), s.damping * 4))
        a = jac.T @ jac
        scale = jnp.maximum(jnp.diag(a), 1e-30 * jnp.max(jnp.diag(a)) + 1e-300)
        delta = -jnp.linalg.solve(a + damping * jnp.diag(scale), jac.T @ r)
        return _State(x, r, jac, cost, jnp.clip(x + delta, lo, hi), damping, s.step + 1, converged)

    n = sum(x.size for x in data.values.values())
    start = _State(
        x0,
        jnp.zeros(n),
        jnp.zeros((n, x0.shape[0])),
        jnp.asarray(jnp.inf),
        x0,
        jnp.asarray(1e-3),
        jnp.asarray(0),
        jnp.asarray(False),
    )
    keep_going = lambda s: ~s.converged & (s.damping < 1e16) & (s.step < max_steps + 1)  # noqa: E731
    end = jax.lax.while_loop(keep_going, body, start)
    m = sum(jnp.sum(jnp.isfinite(v)) for v in data.values.values())
    variance = 2 * end.cost / jnp.maximum(m - x0.shape[0], 1) if scaled else 1.0
    covariance = jnp.linalg.inv(end.jac.T @ end.jac) * variance
    errors = jnp.sqrt(jnp.diag(covariance))
    correlation = covariance / (errors[:, None] * errors[None, :])
    model = _model(bike.replace(**dict(zip(names, end.x))), speeds, tuple(data.values))
    residuals = {g: jnp.where(jnp.isfinite(v), model[g] - v, jnp.nan) for g, v in data.values.items()}
    return end.x, errors, correlation, covariance, residuals, end.cost, m, end.step - 1, end.converged


# --------------------------------------------------------------------------- arguments


def _free_names(free: Any) -> tuple[str, ...]:
    if isinstance(free, str) or not isinstance(free, Sequence) or not free:
        raise ValueError(f"{_CALLER}: free must be a non-empty list of Benchmark parameter names, got {free!r}")
    unknown = [n for n in free if n not in Benchmark.names()]
    if unknown:
        raise InvalidParameterError(
            f"{_CALLER}: free names unknown Benchmark parameter(s) {', '.join(map(str, unknown))}"
        )
    if len(set(free)) != len(free):
        raise ValueError(f"{_CALLER}: free names a parameter twice, got {list(free)}")
    return tuple(free)


def _measurements(eigenvalues_: Any, speeds: Any, critical: Any) -> tuple[Array, dict[str, Array], tuple[int, ...]]:
    """(speeds, {group: real array (*batch, n) or (*batch, n, 2) or (*batch,)}, batch shape)."""
    values: dict[str, Array] = {}
    batch: list[tuple[int, ...]] = []
    if eigenvalues_ is not None:
        if not isinstance(eigenvalues_, Mapping) or not eigenvalues_:
            raise ValueError(f"{_CALLER}: eigenvalues must be a mapping of mode to values, got {eigenvalues_!r}")
        if speeds is None:
            raise ValueError(f"{_CALLER}: speeds must be given with eigenvalues")
        v = real_array(_CALLER, "speeds", speeds)
        if v.ndim != 1 or v.shape[0] == 0:
            raise ValueError(f"{_CALLER}: speeds must be a non-empty 1-D array, got shape {v.shape}")
        for mode, value in eigenvalues_.items():
            if mode not in EIGENVALUE_MODES:
                raise ValueError(f"{_CALLER}: eigenvalues keys must be among {tuple(EIGENVALUE_MODES)}, got {mode!r}")
            array = np.asarray(value)
            if array.dtype.kind not in "fiuc":
                raise ValueError(f"{_CALLER}: eigenvalues[{mode!r}] must be numbers, got dtype {array.dtype}")
            if array.shape[-1:] != v.shape:
                raise ValueError(
                    f"{_CALLER}: eigenvalues[{mode!r}] must have the speeds' length {v.shape[0]} last, "
                    f"got shape {array.shape}"
                )
            if mode == "weave":
                values[mode] = jnp.stack(
                    [jnp.asarray(array.real, jnp.float64), jnp.asarray(array.imag, jnp.float64)], -1
                )
            else:
                if array.dtype.kind == "c" and np.any(array.imag[np.isfinite(array.imag)] != 0):
                    raise ValueError(f"{_CALLER}: eigenvalues[{mode!r}] must be real (the {mode} root is real)")
                values[mode] = jnp.asarray(array.real, jnp.float64)
            batch.append(array.shape[:-1])
    else:
        v = jnp.zeros(1)
    if critical is not None:
        if not isinstance(critical, Mapping) or not critical:
            raise ValueError(f"{_CALLER}: critical_speeds must be a mapping of 'weave'/'capsize' to speeds")
        for mode, value in critical.items():
            if mode not in SPEED_MODES:
                raise ValueError(f"{_CALLER}: critical_speeds keys must be 'weave' or 'capsize', got {mode!r}")
            array = np.asarray(real_array(_CALLER, f"critical_speeds[{mode!r}]", value, check_values=False))
            values[f"{mode}_speed"] = jnp.asarray(array)
            batch.append(array.shape)
    if not values:
        raise ValueError(f"{_CALLER}: give eigenvalues, critical_speeds or both")
    try:
        shape = np.broadcast_shapes(*batch)
    except ValueError:
        raise ValueError(f"{_CALLER}: the measurements' batch shapes do not broadcast: {batch}") from None
    return v, values, shape


def _mapping(name: str, value: Any, kind: str, allowed: Any, unknown: str) -> Mapping[str, Any]:
    """`value` (None: empty) as a mapping whose keys are all in `allowed`, else ValueError."""
    value = {} if value is None else value
    if not isinstance(value, Mapping):
        raise ValueError(f"{_CALLER}: {name} must be a mapping of {kind}, got {value!r}")
    extra = sorted(set(value) - set(allowed))
    if extra:
        raise ValueError(f"{_CALLER}: {name} name {unknown}: {extra} (allowed: {list(allowed)})")
    return value


def _weights(weights: Any, members: dict[str, Array]) -> dict[str, Array]:
    """{group: weights broadcast to the group's measurements}; a complex weave weight is
    (real part's, imaginary part's)."""
    weights = _mapping("weights", weights, "group to 1/standard deviation", members, "groups with no measurement")
    out = {}
    for g, values in members.items():
        given = np.asarray(weights.get(g, 1.0))
        if g == "weave":
            parts = (given.real, given.imag if given.dtype.kind == "c" else given.real)
            w = jnp.stack([real_array(_CALLER, f"weights[{g!r}]", p, positive=True) for p in parts], -1)
        else:
            w = real_array(_CALLER, f"weights[{g!r}]", given, positive=True)
        try:
            out[g] = jnp.broadcast_to(w, values.shape)
        except ValueError:
            raise ValueError(f"{_CALLER}: weights[{g!r}] of shape {given.shape} do not fit its measurements") from None
    return out


def _limits(bike: Benchmark, names: tuple[str, ...], bounds: Any) -> tuple[np.ndarray, np.ndarray]:
    bounds = _mapping("bounds", bounds, "parameter to (lo, hi)", names, "parameters that are not free")
    lo, hi = [], []
    for n in names:
        a, b = Benchmark.validity.range(n)
        if n in bounds:
            pair = bounds[n]
            if not isinstance(pair, Sequence) or len(pair) != 2:
                raise ValueError(f"{_CALLER}: bounds[{n!r}] must be a pair (lo, hi), got {pair!r}")
            user_lo, user_hi = (
                float(p) if isinstance(p, float) and math.isinf(p) else float(real_scalar(_CALLER, f"bounds[{n!r}]", p))
                for p in pair
            )
            a, b = max(a, user_lo), min(b, user_hi)
        x = float(np.asarray(getattr(bike, n)))
        if not a <= x <= b or not a < b:
            raise ValueError(f"{_CALLER}: the start value {n} = {x:g} must lie within its bounds ({a:g}, {b:g})")
        lo.append(a)
        hi.append(b)
    return np.array(lo), np.array(hi)


def fit(
    bike: Benchmark,
    speeds: ArrayLike | None = None,
    eigenvalues: Mapping[str, ArrayLike] | None = None,
    *,
    free: Sequence[str],
    critical_speeds: Mapping[str, ArrayLike] | None = None,
    weights: Mapping[str, ArrayLike] | None = None,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    max_steps: int = 200,
    tol: float = 1e-12,
) -> Fit:
    """Fit the `free` parameters of `bike` to measured eigenvalues and critical speeds.

    **Arguments:**

    - `bike`: the start (one `Benchmark`); its other parameters stay fixed.
    - `speeds` [m/s]: 1-D, the forward speeds of the eigenvalue measurements.
    - `eigenvalues` [1/s]: {mode: values} with modes "weave" (complex, the root with the
      positive imaginary part), "capsize", "castor" (real), each of shape (*batch, len(speeds)).
      NaN marks a missing entry (for the weave its real or imaginary part alone may be NaN).
    - `free`: names of the `Benchmark` parameters to fit.
    - `critical_speeds` [m/s]: {"weave": v_w, "capsize": v_c}, scalars or (*batch,) arrays.
    - `weights`: {group: 1/standard deviation}, groups the `eigenvalues` modes and
      "weave_speed", "capsize_speed"; a complex weave weight weighs the real and the imaginary
      parts apart. Given, the covariance takes them as the measurements' true standard
      deviations; left out, every weight is 1 and the covariance is scaled by the residual variance.
    - `bounds`: {name: (lo, hi)}, closed; intersected with the validity range of the parameter.
    - `max_steps`, `tol`: the most Levenberg-Marquardt iterations, and the relative step (and
      square root of the relative cost change) at which it stops.

    A batch of measurement sets (leading axes) is fitted member by member in one compiled,
    vmapped call. Returns a `Fit`.
    """
    if not isinstance(bike, Benchmark):
        raise TypeError(f"{_CALLER}: bike must be a Benchmark, got {type(bike).__name__}")
    bike = as_float64(bike, f"{_CALLER}: bike")
    if any(np.ndim(getattr(bike, n)) for n in bike.names()):
        raise ValueError(f"{_CALLER}: bike must be a single bicycle (fit a batch of measurements instead)")
    names = _free_names(free)
    v, values, batch = _measurements(eigenvalues, speeds, critical_speeds)
    steps = positive_integer(_CALLER, "max_steps", max_steps)
    tolerance = real_scalar(_CALLER, "tol", tol, positive=True)
    lo, hi = _limits(bike, names, bounds)
    members = {g: jnp.broadcast_to(x, batch + x.shape[x.ndim - _own_ndim(g) :]) for g, x in values.items()}
    w = _weights(weights, members)
    counts = sum(np.sum(np.isfinite(np.asarray(x)), axis=tuple(range(len(batch), x.ndim))) for g, x in members.items())
    if np.min(counts) < len(names):
        raise ValueError(
            f"{_CALLER}: {int(np.min(counts))} measurements for {len(names)} free parameters: give at least as many"
        )
    x0 = jnp.asarray([float(np.asarray(getattr(bike, n))) for n in names])

    def one(data: _Data):
        return _solve(
            bike,
            names,
            x0,
            jnp.asarray(lo),
            jnp.asarray(hi),
            v,
            data,
            max_steps=steps,
            tol=tolerance,
            scaled=weights is None,
        )

    solve = one
    for _ in batch:
        solve = jax.vmap(solve)
    x, errors, correlation, covariance, residuals, cost, m, n_steps, converged = solve(_Data(members, w))
    residuals = {g: (r[..., 0] + 1j * r[..., 1] if g == "weave" else r) for g, r in residuals.items()}
    with lenient_triangle_inequality():  # the iterates obey every physical rule; a tolerance warns
        fitted = bike.replace(**{n: x[..., k] for k, n in enumerate(names)})
    return Fit(fitted, names, x, errors, correlation, covariance, residuals, cost, m, n_steps, converged)


def _own_ndim(group: str) -> int:
    """Trailing axes of a member's measurement: (n, 2) weave, (n,) other modes, () speeds."""
    return 2 if group == "weave" else 0 if group.endswith("_speed") else 1
