"""Speeds of lost controllability (and observability) of the linear bicycle.

With one input column b (e.g. the steer torque), the Kalman matrix `C(v) = [b, A b, ...,
A^(N-1) b]` of `x' = A(v) x + b u` is square, and the bicycle is controllable at v exactly
where `det C(v) != 0`. For the second-order model (`state_space` of a bicycle without a
controller: `A(v) = A0 + v A1 + v^2 A2` with `A^k b` of degree k in v) `det C` is a
polynomial in v of degree at most N(N-1)/2: its coefficients come from its values on a
circle of radius `SCALE` in the complex v plane (a discrete Fourier transform: exact up to
rounding), its roots from the companion matrix, then each real root is polished by Newton's
method on `det C(v)` itself. Derivatives of a root with respect to the bicycle's
parameters are implicit (`dv = -d_p det / d_v det`: one Newton step with the derivative
held). The mode lost at a root is the eigenvalue whose left eigenvector is orthogonal to b
(the Popov-Belevitch-Hautus test).

Observability from sensors is controllability of the dual `(A^T, C^T)`, C selecting the
sensed states. `margin` is the smallest singular value of the column-normalized Kalman
(or observability) matrix over a speed grid: zero where the rank is lost (the map of
`plot.controllability`). Method: `docs/control.md`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from .._core.checks import is_traced, real_array
from .._core.precision import as_float64
from .._linear.system import Model, linear_system, state_space
from .._parameters.composed import as_bicycle
from .riccati import input_columns

__all__ = ["SENSORS", "Controllability", "controllability", "observability"]

SCALE = 10.0  # [m/s] radius of the interpolation circle
NEWTON = 3  # polishing iterations per root
IMAG_TOL = 1e-6  # a root with |Im v| below this times SCALE is real
SENSORS: tuple[str, ...] = ("roll", "steer", "roll_rate", "steer_rate")
"""The sensed states of `observability`, x = (roll, steer, roll rate, steer rate)."""


class Controllability(NamedTuple):
    """Speeds of lost controllability (or observability) and the map over a speed grid.

    `speeds` [m/s] where the rank is lost, ascending, within the grid's range (with one
    input or sensor: the real roots of the Kalman determinant; padded with NaN to a fixed
    length under a JAX transformation); `eigenvalues` [1/s] the mode lost at each;
    `stable` whether that mode is stable (Re < 0: a stabilizing controller still exists);
    `grid` [m/s] the speeds given and `margin` the smallest singular value of the
    column-normalized Kalman matrix at each (0 where the rank is lost).
    """

    speeds: Array
    eigenvalues: Array
    stable: Array
    grid: Array
    margin: Array


def _polynomial_matrices(bike: Model, dual: bool) -> tuple[Array, Array, Array, Array]:
    """(A0, A1, A2, B) with A(v) = A0 + v A1 + v^2 A2 (exact for the second-order model)."""
    plant = as_bicycle(bike).replace(controller=None)
    A, B = state_space(plant, jnp.array([0.0, 1.0, -1.0]))
    A0, A1, A2 = A[0], 0.5 * (A[1] - A[2]), 0.5 * (A[1] + A[2]) - A[0]
    if dual:
        return A0.T, A1.T, A2.T, B[0]
    return A0, A1, A2, B[0]


def _kalman(A: Array, b: Array) -> Array:
    columns = [b]
    for _ in range(A.shape[-1] - 1):
        columns.append(A @ columns[-1])
    return jnp.stack(columns, -1)


def _margin(A: Array, B: Array) -> Array:
    """Smallest singular value of the column-normalized [B, AB, ...] (N x N m)."""
    blocks = [B]
    for _ in range(A.shape[-1] - 1):
        blocks.append(A @ blocks[-1])
    K = jnp.concatenate(blocks, -1)
    K = K / jnp.linalg.norm(K, axis=0)
    return jnp.linalg.svd(K, compute_uv=False)[-1]


def _roots(A0: Array, A1: Array, A2: Array, b: Array, low: Array, high: Array) -> tuple[Array, Array, Array]:
    """(speeds, lost eigenvalues, valid) of the real roots of det C(v) in [low, high]."""
    n = A0.shape[-1]
    degree = n * (n - 1) // 2
    A_of = lambda v: A0 + v * A1 + v * v * A2  # noqa: E731
    det = lambda v: jnp.linalg.det(_kalman(A_of(v), b))  # noqa: E731
    z = SCALE * jnp.exp(2j * jnp.pi * jnp.arange(degree + 1) / (degree + 1))
    values = jax.vmap(lambda v: jnp.linalg.det(_kalman(A_of(v), b.astype(complex))))(z)
    coefficients = jnp.fft.fft(values) / (degree + 1)  # of det(SCALE x), ascending in x
    top = jnp.abs(coefficients).max()
    lead = jnp.where(jnp.abs(coefficients[-1]) > 1e-14 * top, coefficients[-1], 1e-14 * top)
    companion = jnp.zeros((degree, degree), complex).at[1:, :-1].set(jnp.eye(degree - 1))
    companion = companion.at[:, -1].set(-coefficients[:-1] / lead)
    x = jnp.linalg.eigvals(companion)
    real = jnp.abs(x.imag) < IMAG_TOL
    v0 = SCALE * x.real
    derivative = jax.grad(det)

    def polish(v: Array) -> Array:
        for _ in range(NEWTON):
            slope = derivative(v)
            v = v - det(v) / jnp.where(slope != 0, slope, 1.0)
        return v

    v0 = jax.lax.stop_gradient(jax.vmap(polish)(jnp.where(real, v0, 0.0)))
    # the implicit derivative: one more Newton step with the slope held
    v = v0 - jax.vmap(det)(v0) / jax.lax.stop_gradient(jax.vmap(derivative)(v0))
    valid = real & (v0 >= low) & (v0 <= high) & jnp.isfinite(v0)
    eig = jax.vmap(lambda s: _lost_mode(A_of(s), b))(v)
    order = jnp.argsort(jnp.where(valid, v0, jnp.inf))
    nan = lambda x: jnp.where(valid, x, jnp.nan)  # noqa: E731
    return nan(v)[order], nan(eig)[order], valid[order]


def _lost_mode(A: Array, b: Array) -> Array:
    """The eigenvalue of A whose left eigenvector is orthogonal to b (PBH test)."""
    lam, V = jnp.linalg.eig(jax.lax.stop_gradient(A))
    W = jnp.linalg.inv(V)  # rows: left eigenvectors
    b = jax.lax.stop_gradient(b)
    measure = jnp.abs(W @ b) / (jnp.linalg.norm(W, axis=1) * jnp.linalg.norm(b))
    lost = lam[jnp.argmin(measure)]
    differentiable = jnp.linalg.eigvals(A)
    return differentiable[jnp.argmin(jnp.abs(differentiable - lost))]


def _analysis(bike: Model, grid: Array, columns: tuple[int, ...], dual: bool) -> tuple[Controllability, Array]:
    A0, A1, A2, B = _polynomial_matrices(bike, dual)
    if dual:
        B = jnp.eye(A0.shape[-1])[:, list(columns)]
    else:
        B = B[:, list(columns)]
    margin = jax.vmap(lambda v: _margin(A0 + v * A1 + v * v * A2, B))(grid)
    low, high = grid.min(), grid.max()
    if B.shape[-1] == 1:
        speeds, eig, valid = _roots(A0, A1, A2, B[:, 0], low, high)
    else:  # several inputs: the rank is lost generically nowhere
        speeds, eig, valid = jnp.zeros(0), jnp.zeros(0, complex), jnp.zeros(0, bool)
    stable = valid & (eig.real < 0)
    return Controllability(speeds, eig, stable, grid, margin), valid


def _finish(result: Controllability, valid: Array, traced: bool) -> Controllability:
    if traced:
        return result
    keep = np.asarray(valid)
    return result._replace(speeds=result.speeds[keep], eigenvalues=result.eigenvalues[keep], stable=result.stable[keep])


def _grid(caller: str, speeds: ArrayLike) -> Array:
    grid = real_array(caller, "speeds", speeds, nonnegative=True)
    if grid.ndim != 1 or grid.shape[0] < 2:
        raise ValueError(f"{caller}: speeds must be a 1-d grid of at least 2 speeds [m/s], got shape {grid.shape}")
    return grid


def _check_plant(caller: str, bike: Model) -> None:
    A, _ = state_space(as_bicycle(bike).replace(controller=None), 1.0)
    if A.ndim != 2 or A.shape[-1] != 2 * linear_system(as_bicycle(bike)).coordinates:
        raise ValueError(
            f"{caller}: bike must be a single bicycle of second-order form (no batch, no first-order part states)"
        )


def controllability(bike: Model, speeds: ArrayLike, *, inputs: str | Sequence[str] = "steer") -> Controllability:
    """Where the bicycle loses controllability from `inputs` (default the steer torque
    alone), within the range of `speeds` [m/s], and its Kalman margin on that grid
    (module docstring). A controller in the bicycle's slot is ignored (the plant's property).

    !!! example
        >>> import bikejax, numpy as np
        >>> from bikejax.control import controllability
        >>> controllability(bikejax.benchmark(), np.linspace(0.0, 2.0, 21)).speeds.shape
        (2,)
    """
    caller = "controllability"
    bike, speeds = as_float64((bike, speeds), f"{caller}: bike, speeds")
    grid = _grid(caller, speeds)
    _check_plant(caller, bike)
    columns = input_columns(caller, inputs, state_space(as_bicycle(bike).replace(controller=None), 1.0)[1].shape[-1])
    result, valid = _analysis(bike, grid, columns, dual=False)
    return _finish(result, valid, is_traced((bike, grid)))


def observability(
    bike: Model, speeds: ArrayLike, *, sensors: str | Sequence[str] = ("roll_rate", "steer")
) -> Controllability:
    """Where the bicycle's state is unobservable from `sensors` (names of `SENSORS`), within
    the range of `speeds` [m/s], and the observability margin on that grid (module
    docstring: the dual of `controllability`). With several sensors the rank is lost
    generically at no speed: `speeds` is then empty and `margin` the measure."""
    caller = "observability"
    bike, speeds = as_float64((bike, speeds), f"{caller}: bike, speeds")
    grid = _grid(caller, speeds)
    _check_plant(caller, bike)
    names = (sensors,) if isinstance(sensors, str) else tuple(sensors)
    bad = [s for s in names if s not in SENSORS]
    if not names or bad or len(set(names)) != len(names):
        raise ValueError(f"{caller}: sensors must be distinct names among {SENSORS}, got {sensors!r}")
    columns = tuple(SENSORS.index(s) for s in names)
    result, valid = _analysis(bike, grid, columns, dual=True)
    return _finish(result, valid, is_traced((bike, grid)))
