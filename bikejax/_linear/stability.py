"""Linear stability of steady straight running: state matrix, eigenvalues by mode, and the
exact weave and capsize speeds (Meijaard 2007 conventions: q = (roll, steer), positive
right). Method (closed-form quartic by mode, Hurwitz roots): `docs/linear_stability.md`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Complex, Float

from .._core.precision import as_float64
from .._parameters.benchmark import Benchmark
from .._parameters.composed import Bicycle
from .._parameters.multibody import Multibody, to_benchmark
from .canonical import Entries, canonical, canonical_entries
from .general import composed_characteristic_polynomial, composed_eigenvalues, composed_mode_labels, stable_range
from .system import state_space

__all__ = [
    "MODES",
    "CriticalSpeeds",
    "LinearModel",
    "characteristic_polynomial",
    "critical_speeds",
    "eigenvalues",
    "linear_model",
    "mode_labels",
    "state_matrix",
]

MODES: tuple[str, str, str, str] = ("weave", "weave", "capsize", "castor")
"""The mode held in each column of `eigenvalues(...)`."""


class LinearModel(NamedTuple):
    """The matrices of M q'' + v C1 q' + (g K0 + v^2 K2) q = f, and g [m/s^2]."""

    M: Float[Array, "*batch 2 2"]
    C1: Float[Array, "*batch 2 2"]
    K0: Float[Array, "*batch 2 2"]
    K2: Float[Array, "*batch 2 2"]
    g: Float[Array, "*batch"]


class CriticalSpeeds(NamedTuple):
    """Weave and capsize speeds [m/s]; the bicycle is self-stable between them."""

    weave: Float[Array, "*batch"]
    capsize: Float[Array, "*batch"]


LinearInput = Benchmark | Multibody | LinearModel | Bicycle


def _split(bike: LinearInput) -> tuple[Benchmark | Multibody | LinearModel | None, Bicycle | None]:
    """(the bare model, None), or (None, the composed bicycle) for a `Bicycle` with parts:
    a `Bicycle` with every slot empty is its base, on the closed forms bit for bit."""
    if isinstance(bike, Bicycle):
        return (None, bike) if bike.parts() else (bike.base, None)
    return bike, None


def linear_model(bike: LinearInput) -> LinearModel:
    """The linear model of a bicycle: the closed form (`canonical`) of a `Benchmark` or of
    a `Multibody` through its exact conversion `to_benchmark`, or a `LinearModel` as is.

    The multibody linearization (`linearize`) is the explicit, independent route to the same
    matrices (tests compare the two to 1e-14); it is not taken here because it compiles for
    seconds where the conversion takes microseconds.
    """
    bike = as_float64(bike, "linear_model: bike")
    if isinstance(bike, Bicycle):
        if bike.parts():
            raise TypeError(
                f"linear_model: a Bicycle with parts ({', '.join(bike.parts())}) has terms a LinearModel does not "
                "hold; use linear_system"
            )
        return linear_model(bike.base)
    if isinstance(bike, LinearModel):
        return bike
    if isinstance(bike, Benchmark):
        return LinearModel(*canonical(bike), jnp.asarray(bike.g, dtype=jnp.float64))
    if isinstance(bike, Multibody):
        return linear_model(to_benchmark(bike))
    raise TypeError(f"expected a Benchmark, Multibody or LinearModel, got {type(bike).__name__}")


def _entries(matrix: Array) -> Entries:
    return ((matrix[..., 0, 0], matrix[..., 0, 1]), (matrix[..., 1, 0], matrix[..., 1, 1]))


def _det(a: Entries, b: Entries) -> Array:
    """The mixed determinant det(a + b) - det(a) - det(b) of 2x2 matrices (as entries)."""
    return a[0][0] * b[1][1] + a[1][1] * b[0][0] - a[0][1] * b[1][0] - a[1][0] * b[0][1]


def _det2(a: Entries) -> Array:
    return a[0][0] * a[1][1] - a[0][1] * a[1][0]


class _SpeedPolynomials(NamedTuple):
    """Coefficients of p(s) as polynomials in w = v^2: a3 = v (a3_0), a2 = a2_0 + w a2_1,
    a1 = v (a1_0 + w a1_1), a0 = a0_0 + w a0_1 + w^2 a0_2, a4 constant."""

    a4: Array
    a3_0: Array
    a2_0: Array
    a2_1: Array
    a1_0: Array
    a1_1: Array
    a0_0: Array
    a0_1: Array
    a0_2: Array


def _speed_polynomials(bike: LinearInput) -> _SpeedPolynomials:
    """The coefficients of a bicycle, element-wise from `canonical_entries` for a
    `Benchmark` or `Multibody` (a cheaper gradient) and from a `LinearModel`'s matrices."""
    if isinstance(bike, Multibody):
        bike = to_benchmark(bike)
    if isinstance(bike, Benchmark):
        M, C1, K0, K2 = canonical_entries(bike)
        g = jnp.asarray(bike.g, jnp.float64)
    else:
        model = linear_model(bike)
        M, C1, K0, K2 = (_entries(m) for m in model[:4])
        g = model.g
    gK0 = ((g * K0[0][0], g * K0[0][1]), (g * K0[1][0], g * K0[1][1]))
    return _SpeedPolynomials(
        a4=_det2(M),
        a3_0=_det(M, C1),
        a2_0=_det(M, gK0),
        a2_1=_det(M, K2) + _det2(C1),
        a1_0=_det(C1, gK0),
        a1_1=_det(C1, K2),
        a0_0=_det2(gK0),
        a0_1=_det(gK0, K2),
        a0_2=_det2(K2),
    )


def characteristic_polynomial(bike: LinearInput, speeds: ArrayLike) -> Float[Array, "*batch n 5"]:
    """Coefficients (a4, a3, a2, a1, a0) of det(M s^2 + v C1 s + g K0 + v^2 K2) at each speed.

    A `Bicycle` with parts: det(M) det(s I - A(v)) (`state_space`), highest power first, of
    degree N, the size of its state."""
    bike, speeds = as_float64((bike, speeds), "characteristic_polynomial: bike, speeds")
    bare, composed = _split(bike)
    if composed is not None:
        return composed_characteristic_polynomial(composed, jnp.atleast_1d(jnp.asarray(speeds, jnp.float64)))
    assert bare is not None
    c = _speed_polynomials(bare)
    v = jnp.asarray(speeds, dtype=jnp.float64)
    c = jax.tree.map(lambda x: x[..., None], c)  # broadcast bicycles against speeds
    w = v * v
    return jnp.stack(
        jnp.broadcast_arrays(
            c.a4, v * c.a3_0, c.a2_0 + w * c.a2_1, v * (c.a1_0 + w * c.a1_1), c.a0_0 + w * (c.a0_1 + w * c.a0_2)
        ),
        axis=-1,
    )


def state_matrix(bike: LinearInput, speed: ArrayLike) -> Float[Array, "*batch 4 4"]:
    """The 4x4 matrix A of x' = A x, x = (roll, steer, roll rate, steer rate), at `speed` [m/s]
    (a `Bicycle` with parts: the N x N A of `state_space`)."""
    bike, speed = as_float64((bike, speed), "state_matrix: bike, speed")
    bare, composed = _split(bike)
    if composed is not None:
        return state_space(composed, speed)[0]
    assert bare is not None
    M, C1, K0, K2, g = linear_model(bare)
    v = jnp.asarray(speed, dtype=jnp.float64)
    K = g[..., None, None] * K0 + (v * v)[..., None, None] * K2
    C = v[..., None, None] * C1
    Minv = jnp.linalg.inv(M)
    zero, eye = jnp.zeros_like(K), jnp.broadcast_to(jnp.eye(2), K.shape)
    top = jnp.concatenate([zero, eye], axis=-1)
    bottom = jnp.concatenate([-Minv @ K, -Minv @ C], axis=-1)
    return jnp.concatenate([top, bottom], axis=-2)


# --- roots of the quartic -------------------------------------------------------------


def _safe_sqrt(x: Array) -> Array:
    """sqrt(max(x, 0)) with a finite gradient everywhere (double-where guard)."""
    positive = x > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), 0.0)


def _largest_cubic_root(b: Array, c: Array, d: Array) -> Array:
    """The largest real root of t^3 + b t^2 + c t + d (Cardano / trigonometric form)."""
    shift = b / 3
    P = c - b * shift
    Q = d - c * shift + 2 * shift**3
    disc = (Q / 2) ** 2 + (P / 3) ** 3
    # one real root: t = u - P / (3 u), u^3 = -Q/2 - sign(Q) sqrt(disc)  (no cancellation)
    sign_Q = jnp.where(Q >= 0, 1.0, -1.0)
    u = jnp.cbrt(-Q / 2 - sign_Q * _safe_sqrt(disc))
    u_safe = jnp.where(u == 0, 1.0, u)
    one_real = jnp.where(u == 0, 0.0, u - P / (3 * u_safe))
    # three real roots: the largest of 2 sqrt(-P/3) cos((theta - 2 pi k)/3)
    r = _safe_sqrt(-P / 3)
    r_safe = jnp.where(r > 0, r, 1.0)
    # where disc > 0 this branch is unused: keep arccos away from +-1 (finite gradients)
    cos_theta = jnp.clip(jnp.where(disc > 0, 0.0, -Q / (2 * r_safe**3)), -1.0, 1.0)
    three_real = 2 * r * jnp.cos(jnp.arccos(cos_theta) / 3)
    return jnp.where(disc > 0, one_real, three_real) - shift


def _quadratic_roots(p: Array, q: Array) -> tuple[Array, Array, Array]:
    """Roots of x^2 + p x + q: (first, second, is_complex). A complex pair has the
    positive imaginary part first; two real roots come larger first."""
    disc = p * p / 4 - q
    is_complex = disc < 0
    root = _safe_sqrt(jnp.abs(disc))
    # real case without cancellation: x1 = -p/2 - sign(p) root, x2 = q / x1
    sign_p = jnp.where(p >= 0, 1.0, -1.0)
    big = -p / 2 - sign_p * root
    small = jnp.where(big == 0, 0.0, q / jnp.where(big == 0, 1.0, big))
    real_hi, real_lo = jnp.maximum(big, small), jnp.minimum(big, small)
    first = jnp.where(is_complex, -p / 2 + 1j * root, real_hi + 0j)
    second = jnp.where(is_complex, -p / 2 - 1j * root, real_lo + 0j)
    return first, second, is_complex


def _polish(z: Array, coefficients: tuple[Array, ...], steps: int = 1) -> Array:
    """Newton steps on the monic quartic s^4 + b s^3 + c s^2 + d s + e at the roots z.

    The closed form is already accurate to about 1e-14 relative; one step guards the
    cases where the factorization loses digits to cancellation."""
    b, c, d, e = coefficients
    for _ in range(steps):
        value = (((z + b) * z + c) * z + d) * z + e
        slope = ((4 * z + 3 * b) * z + 2 * c) * z + d
        z = z - jnp.where(slope == 0, 0.0, value / jnp.where(slope == 0, 1.0, slope))
    return z


def _quartic_mode_roots(a: Array) -> Complex[Array, "... 4"]:
    """Roots of a4 s^4 + ... + a0 (last axis of `a`), ordered by mode (module docstring)."""
    a4, a3, a2, a1, a0 = (a[..., i] for i in range(5))
    b, c, d, e = a3 / a4, a2 / a4, a1 / a4, a0 / a4
    # depressed quartic y^4 + p y^2 + q y + r, s = y - b/4
    shift = b / 4
    p = c - 6 * shift**2
    q = d - 2 * c * shift + 8 * shift**3
    r = e - d * shift + c * shift**2 - 3 * shift**4
    # resolvent cubic of the factorization below: 8m^3 + 8p m^2 + (2p^2 - 8r) m - q^2 = 0,
    # largest real root by Cardano, polished by Newton steps (Cardano loses digits near m = 0)
    m = _largest_cubic_root(p, p * p / 4 - r, -q * q / 8)
    for _ in range(2):
        value = ((m + p) * m + p * p / 4 - r) * m - q * q / 8
        slope = (3 * m + 2 * p) * m + p * p / 4 - r
        m = m - jnp.where(slope == 0, 0.0, value / jnp.where(slope == 0, 1.0, slope))
    m = jnp.maximum(m, 0.0)
    s = _safe_sqrt(2 * m)
    # m = 0 (q = 0 with two pairs of opposite roots): the biquadratic (y^2 + alpha)(y^2 + beta)
    degenerate = m <= 1e-10 * (jnp.abs(p) + jnp.sqrt(jnp.abs(r)))
    s_safe = jnp.where(degenerate, 1.0, s)
    half_q_over_s = jnp.where(degenerate, 0.0, q / (2 * s_safe))
    half_gap = _safe_sqrt(p * p / 4 - r)
    s = jnp.where(degenerate, 0.0, s)
    # y^4 + p y^2 + q y + r = (y^2 + s y + p/2 + m - q/(2s)) (y^2 - s y + p/2 + m + q/(2s))
    A1, A2, A_complex = _quadratic_roots(s, jnp.where(degenerate, p / 2 + half_gap, p / 2 + m - half_q_over_s))
    B1, B2, B_complex = _quadratic_roots(-s, jnp.where(degenerate, p / 2 - half_gap, p / 2 + m + half_q_over_s))
    coefficients = (b, c, d, e)

    def polish_pair(z1, z2, is_complex):
        # a complex pair: polish one root, the other is its conjugate; real roots in real arithmetic
        z = _polish(z1 - shift, coefficients)
        x1 = _polish(z1.real - shift, coefficients)
        x2 = _polish(z2.real - shift, coefficients)
        hi = jnp.where(is_complex, z, jnp.maximum(x1, x2) + 0j)
        lo = jnp.where(is_complex, jnp.conj(z), jnp.minimum(x1, x2) + 0j)
        return hi, lo

    # the factor with root sum +s (B) has the larger mean real part: it is the weave
    weave_1, weave_2 = polish_pair(B1, B2, B_complex)
    capsize, castor = polish_pair(A1, A2, A_complex)
    columns = [weave_1, weave_2, capsize, castor]
    return jnp.stack(columns, axis=-1)


def quartic_mode_roots(coefficients: Array) -> Complex[Array, "... 4"]:
    """Roots of a4 s^4 + a3 s^3 + a2 s^2 + a1 s + a0 (the last axis of `coefficients`,
    a4 first), in the columns of `eigenvalues` (module docstring)."""
    return _quartic_mode_roots(coefficients)


@jax.jit
def _eigenvalues(bike: LinearInput, speeds: Array) -> Array:
    # riding backwards: p(s; -v) = p(-s; v) (a3 and a1 are odd in v), so the roots at -v are
    # minus those at |v|, each with the same mode shape q (time reversal of the same motion)
    backward = speeds < 0
    roots = _quartic_mode_roots(characteristic_polynomial(bike, jnp.where(backward, -speeds, speeds)))
    # negated, a weave pair keeps its conventions (positive imaginary part, or larger real root, first) swapped
    reversed_roots = -roots[..., jnp.array([1, 0, 2, 3])]
    return jnp.where(backward[:, None], reversed_roots, roots)


def eigenvalues(bike: LinearInput, speeds: ArrayLike) -> Complex[Array, "*batch n 4"]:
    """Eigenvalues [1/s] of the linear model at each speed [m/s], columns by mode.

    Returns complex128 of shape `(*batch, len(speeds), 4)`; columns follow `MODES`
    (weave, weave, capsize, castor), see the module docstring. A negative speed is riding
    backwards: its eigenvalues are minus those at |v| (the characteristic polynomial has
    p(s; -v) = p(-s; v)), in the column of the mode with the same shape, so that every
    forward-stable mode is unstable backwards. Jitted; compiles once per shape of the
    bicycle batch and of `speeds`.

    A `Bicycle` with parts: shape `(*batch, len(speeds), N)`, N the size of its state
    (`state_space`), the first four columns by `MODES` and the parts' modes after them
    (`mode_labels`); a negative speed is solved as it is (parts such as damping break the
    time reversal).
    """
    bike, speeds = as_float64((bike, speeds), "eigenvalues: bike, speeds")
    speeds = jnp.atleast_1d(jnp.asarray(speeds, dtype=jnp.float64))
    if speeds.ndim != 1:
        raise ValueError(f"speeds must be a 1-D array, got shape {speeds.shape}")
    bare, composed = _split(bike)
    if composed is not None:
        return _composed_eigenvalues(composed, speeds)
    return _eigenvalues(bare, speeds)


def mode_labels(bike: LinearInput) -> tuple[str, ...]:
    """The mode held in each column of `eigenvalues(bike, ...)`: `MODES` for the Whipple
    bicycle; for a `Bicycle` with parts, `MODES` and then the parts' modes (a part's
    `modes` attribute, else its slot name, numbered)."""
    composed = _split(bike)[1]
    if composed is None:
        return MODES
    return composed_mode_labels(composed, state_space(composed, 0.0)[0].shape[-1])


@jax.jit
def _composed_eigenvalues(bike: Bicycle, speeds: Array) -> Array:
    return composed_eigenvalues(bike, speeds, _quartic_mode_roots)


# --- critical speeds ------------------------------------------------------------------


def _quadratic_real_roots(a: Array, b: Array, c: Array) -> tuple[Array, Array]:
    """Real roots of a w^2 + b w + c (NaN where absent); handles a = 0 exactly."""
    disc = b * b - 4 * a * c
    sign_b = jnp.where(b >= 0, 1.0, -1.0)
    qq = -(b + sign_b * _safe_sqrt(disc)) / 2
    valid = disc >= 0
    root1 = jnp.where(valid & (a != 0), qq / jnp.where(a != 0, a, 1.0), jnp.nan)
    root2 = jnp.where(valid & (qq != 0), c / jnp.where(qq != 0, qq, 1.0), jnp.nan)
    return root1, root2


def _lowest(candidates: list[Array], valid: list[Array]) -> Array:
    stacked = jnp.stack([jnp.where(ok, x, jnp.inf) for x, ok in zip(candidates, valid)])
    best = jnp.min(stacked, axis=0)
    return jnp.where(jnp.isfinite(best), best, jnp.nan)


def _hurwitz_quadratic(c: _SpeedPolynomials) -> tuple[Array, Array, Array]:
    """Coefficients (h2, h1, h0) of h(w) = H3 / v^2 = h2 w^2 + h1 w + h0, from
    h = a3_0 a2(w) a1v(w) - a4 a1v(w)^2 - a3_0^2 a0(w) with a1v = a1 / v."""
    h2 = c.a3_0 * c.a2_1 * c.a1_1 - c.a4 * c.a1_1**2 - c.a3_0**2 * c.a0_2
    h1 = c.a3_0 * (c.a2_0 * c.a1_1 + c.a2_1 * c.a1_0) - 2 * c.a4 * c.a1_0 * c.a1_1 - c.a3_0**2 * c.a0_1
    h0 = c.a3_0 * c.a2_0 * c.a1_0 - c.a4 * c.a1_0**2 - c.a3_0**2 * c.a0_0
    return h2, h1, h0


@jax.jit
def _critical_speeds(bike: LinearInput) -> CriticalSpeeds:
    c = _speed_polynomials(bike)
    h = _hurwitz_quadratic(c)
    w_weave, w_capsize = _critical_roots(h, (c.a0_2, c.a0_1, c.a0_0), c.a1_0, c.a1_1, c.a3_0)
    weave, capsize = _safe_sqrt_nan(w_weave), _safe_sqrt_nan(w_capsize)
    if not isinstance(bike, LinearModel):  # members a batch rebuilt unchecked holds outside the validity rules
        valid = bike.valid()
        weave, capsize = jnp.where(valid, weave, jnp.nan), jnp.where(valid, capsize, jnp.nan)
    return CriticalSpeeds(weave, capsize)


@jax.custom_jvp
def _critical_roots(h, a0, a1_0, a1_1, a3_0) -> tuple[Array, Array]:
    """(w_weave, w_capsize) = v^2 at the critical speeds: the lowest admissible roots of
    the Hurwitz quadratic h(w) and of a0(w) (NaN where none)."""
    weave_roots = _quadratic_real_roots(*h)

    def is_weave(w):
        crossing_frequency_squared = (a1_0 + w * a1_1) / a3_0  # a1 / a3 at v = sqrt(w)
        turns_stable = 2 * h[0] * w + h[1] > 0
        return (w > 0) & (crossing_frequency_squared > 0) & turns_stable

    w_weave = _lowest(list(weave_roots), [is_weave(w) for w in weave_roots])
    capsize_roots = _quadratic_real_roots(*a0)
    floor = jnp.where(jnp.isnan(w_weave), 0.0, w_weave)

    def is_capsize(w):
        return (w > floor) & (2 * a0[0] * w + a0[1] < 0)

    w_capsize = _lowest(list(capsize_roots), [is_capsize(w) for w in capsize_roots])
    return w_weave, w_capsize


@_critical_roots.defjvp
def _critical_roots_jvp(primals, tangents):
    """Implicit differentiation of a simple root w of q(w) = q2 w^2 + q1 w + q0:
    w' = -(q2' w^2 + q1' w + q0') / q'(w); the root selection is piecewise constant, so it
    has no derivative (a cheaper reverse pass than through the selection). NaN roots get
    a zero tangent."""
    roots = _critical_roots(*primals)

    def tangent(q, dq, root):
        missing = jnp.isnan(root)
        w = jnp.where(missing, 0.0, root)
        slope = 2 * q[0] * w + q[1]
        change = -(dq[0] * w * w + dq[1] * w + dq[2]) / jnp.where(slope == 0, 1.0, slope)
        return jnp.where(missing, 0.0, change)

    (h, a0), (dh, da0) = primals[:2], tangents[:2]
    return roots, (tangent(h, dh, roots[0]), tangent(a0, da0, roots[1]))


def _safe_sqrt_nan(w: Array) -> Array:
    ok = w > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, w, 1.0)), jnp.nan)


def critical_speeds(bike: LinearInput) -> CriticalSpeeds:
    """Weave and capsize speeds [m/s], exact (roots of the characteristic polynomial).

    `weave`: the lowest speed at which the weave pair turns stable; `capsize`: the lowest
    speed above it (above 0 if there is no weave speed) at which the capsize root turns
    unstable. NaN where a bicycle has no such speed, and both NaN for a member that is not
    a physical bicycle (`bike.valid()` False: a batch rebuilt without checks, e.g. by
    `jax.tree.map`). Differentiable with `jax.grad`
    wherever the speeds are finite (implicit derivatives of the roots; a NaN speed has a
    zero derivative); works on batched bicycles. For a batch, one `jax.grad` of a summed
    scalar objective is the cheapest derivative, and per-bicycle Jacobians cost half as
    much by `jax.vmap(jax.jacfwd(...))` as by `jax.jacrev` (`benchmarks/gradients.py`).

    A `Bicycle` with parts: the ends of its first self-stable speed range (`weave` where
    every eigenvalue turns stable, `capsize` where one turns unstable again), exact roots of
    the Hurwitz conditions bracketed on speeds up to 30 m/s and differentiable the same way
    (`docs/linear_stability.md`).
    """
    bare, composed = _split(as_float64(bike, "critical_speeds: bike"))
    if composed is not None:
        return _composed_critical_speeds(composed)
    return _critical_speeds(bare)


@jax.jit
def _composed_critical_speeds(bike: Bicycle) -> CriticalSpeeds:
    ends = stable_range(bike)
    return CriticalSpeeds(ends.weave, ends.capsize)
