"""The compensatory rider model of Hess, Moore and Hubbard (2012) and its gains (Moore, Hubbard, Hess 2016).

Plant: the linear benchmark model (`canonical`) at speed v with input steer torque T_delta.
Five nested loops, each a pure gain, inner to outer: steer angle delta (k_delta), roll rate
phi' (k_phidot), roll phi (k_phi), heading psi (k_psi), lateral position y (k_y):

    T_delta = G_nm k_delta [k_phidot (k_phi (k_psi (k_y (y_c - y) - psi) - phi) - phi') - delta],

G_nm(s) = w_nm^2 / (s^2 + 2 z_nm w_nm s + w_nm^2) the neuromuscular filter (w_nm = 30 rad/s,
z_nm = 0.707), psi' = (v delta + c delta') cos(lam) / w and y' = v (psi + delta cos(lam)).

Gains, by the published rules:

* inner two by pole placement: the closed delta loop has a pole pair of damping ratio 0.1289 and
  the closed phi' loop (delta loop closed) one of damping ratio 0.0855. Each condition is one real
  equation in the pair's frequency omega (the loop gain then follows): the roots of a real
  polynomial in omega, all found (companion matrix) and polished by Newton's method;
* outer three by crossover: with the loop's gain set to 1, k = 1 / |G_open(j omega_c)| at
  omega_c = 2 (phi), 1 (psi) and 0.5 rad/s (y).

Root selection (docs/handling.md): a gain set (a delta root and a phi' root) is *admissible* when
its pole pair is a simple, non-degenerate root (omega > 0, finite nonzero gains) and both the roll
loop (delta, phi', phi closed: the system whose response the handling quality metric is) and the
whole closed loop (all five) are asymptotically stable. The inner loops alone need not be stable:
the benchmark's published gains leave its delta loop unstable. Among admissible sets the rider
takes the one of least peak HQM. The selected root is a smooth function of the bicycle wherever
the choice does not change, and the peak HQM stays continuous where it changes between two
admissible sets (they tie there); it jumps only where the admissible set itself changes (a root
turns unstable or two roots meet). Derivatives of the roots are exact by the implicit function
theorem (one Newton step with the derivative held, `_implicit_root`).

All polynomials are ascending coefficient arrays (p[k] multiplies s^k).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from .._linear.canonical import canonical
from .._parameters.benchmark import Benchmark
from .._parameters.multibody import Multibody, as_benchmark

__all__ = [
    "CROSSOVER",
    "DAMPING",
    "NEUROMUSCULAR",
    "Candidates",
    "RiderGains",
    "check_speed",
    "closed_loop_matrix",
    "hqm_response",
    "rider_candidates",
    "rider_gains",
    "select",
]

NEUROMUSCULAR = (30.0, 0.707)  # (w_nm [rad/s], z_nm) of G_nm
DAMPING = (0.1289, 0.0855)  # damping ratios of the placed pole pairs of the delta and phi' loops
CROSSOVER = (2.0, 1.0, 0.5)  # crossover frequencies [rad/s] of the phi, psi and y loops
HQM_FILTER = 20.0  # [rad/s]: the 400 / (s^2 + 40 s + 400) filter of the metric (a double pole at 20)
_SCALE = 10.0  # [rad/s]: root polynomials are solved in omega / _SCALE
_GRID = np.concatenate([np.zeros(1), np.geomspace(1e-2, 2e2, 127)])  # seeds of the peak search [rad/s]
_PEAK_STEPS = 24  # safeguarded Newton steps of the peak search
_PEAKS = 3  # local maxima of the grid refined
_ROOT_TOL = 1e-6  # |Im| / |omega| below which a companion eigenvalue is a real root


class RiderGains(NamedTuple):
    """The rider's gains at a speed (leading batch axes for batched bicycles and speeds).

    `k_delta` [N m/rad], `k_phidot` [rad/(rad/s) = s], `k_phi` [1/s], `k_psi`, `k_y` [rad/m];
    `w_delta`, `w_phidot` [rad/s] the frequencies of the placed pole pairs; `admissible`
    whether an admissible gain set exists (where it does not, every other field is NaN);
    `count` how many admissible sets there were to choose from.
    """

    k_delta: Array
    k_phidot: Array
    k_phi: Array
    k_psi: Array
    k_y: Array
    w_delta: Array
    w_phidot: Array
    admissible: Array
    count: Array


# --- polynomials ------------------------------------------------------------------------


def _mul(a: Array, b: Array) -> Array:
    terms = [[] for _ in range(a.shape[-1] + b.shape[-1] - 1)]
    for i in range(a.shape[-1]):
        for j in range(b.shape[-1]):
            terms[i + j].append(a[i] * b[j])
    return jnp.stack([sum(t[1:], t[0]) for t in terms])


def _add(a: Array, b: Array) -> Array:
    n = max(a.shape[-1], b.shape[-1])
    return jnp.pad(a, (0, n - a.shape[-1])) + jnp.pad(b, (0, n - b.shape[-1]))


def _val(p: Array, s: Array) -> Array:
    out = jnp.zeros_like(s) + p[-1]
    for k in range(p.shape[-1] - 2, -1, -1):
        out = out * s + p[k]
    return out


def _val3(p: Array, s: Array) -> tuple[Array, Array, Array]:
    """p(s), p'(s), p''(s) by Horner's scheme."""
    value, first, second = jnp.zeros_like(s) + p[-1], jnp.zeros_like(s), jnp.zeros_like(s)
    for k in range(p.shape[-1] - 2, -1, -1):
        second = second * s + 2 * first
        first = first * s + value
        value = value * s + p[k]
    return value, first, second


def _ray(zeta: float) -> complex:
    """The unit point of damping ratio zeta in the upper left half-plane."""
    return complex(-zeta, math.sqrt(1.0 - zeta * zeta))


def _ray_polynomial(D: Array, N: Array, zeta: float) -> Array:
    """Coefficients in x = omega / _SCALE of Im(D(s) conj N(s)) / omega on s = omega u (u = _ray(zeta)):
    zero exactly where D + k N has the root s for a real k = -D(s) / N(s)."""
    theta = math.atan2(math.sqrt(1 - zeta * zeta), -zeta)
    n = D.shape[-1] + N.shape[-1] - 1
    terms = [jnp.zeros(()) for _ in range(n)]
    for k in range(D.shape[-1]):
        for m in range(N.shape[-1]):
            if k != m:
                terms[k + m] = terms[k + m] + D[k] * N[m] * math.sin((k - m) * theta)
    return jnp.stack([terms[j + 1] * _SCALE**j for j in range(n - 1)])


def _real_roots(h: Array) -> tuple[Array, Array]:
    """(x, valid): the positive real roots of the polynomial h (ascending, exact degree), polished."""
    h = jax.lax.stop_gradient(h)
    n = h.shape[-1] - 1
    monic = h[:-1] / h[-1]
    companion = jnp.zeros((n, n)).at[1:, :-1].set(jnp.eye(n - 1)).at[:, -1].set(-monic)
    z = jnp.linalg.eigvals(companion)
    x = jnp.real(z)
    valid = (jnp.abs(jnp.imag(z)) <= _ROOT_TOL * jnp.abs(z)) & (x > 0) & jnp.isfinite(x)
    x = jnp.where(valid, x, 1.0)
    for _ in range(3):
        value, slope, _ = _val3(h, x)
        x = x - jnp.where(slope != 0, value / jnp.where(slope != 0, slope, 1.0), 0.0)
    value, slope, _ = _val3(h, x)
    scale = _val(jnp.abs(h), jnp.abs(x))
    valid &= (jnp.abs(value) <= 1e-8 * scale) & (slope != 0) & (x > 0)
    return jnp.where(valid, x, 1.0), valid


def _implicit_root(h: Array, x0: Array) -> Array:
    """x0 (a root of h, constant) plus one Newton step with h' held: equal to x0 in value, and
    with the tangent -dh / h' of the implicit function theorem."""
    value, slope, _ = _val3(h, x0)
    return x0 - value / jax.lax.stop_gradient(slope)


def _placed(D: Array, N: Array, zeta: float) -> tuple[Array, Array, Array]:
    """(omega [rad/s], k, valid) of every root: D + k N has a pole pair of damping ratio zeta at omega."""
    h = _ray_polynomial(D, N, zeta)
    x0, valid = _real_roots(h)
    x = _implicit_root(h, x0)
    omega = _SCALE * x
    s = omega * _ray(zeta)
    n_value = _val(N, s)
    degenerate = jnp.abs(n_value) <= 1e-12 * _val(jnp.abs(N), jnp.abs(s))
    k = -jnp.real(_val(D, s) / jnp.where(degenerate, 1.0, n_value))
    valid &= ~jax.lax.stop_gradient(degenerate) & jnp.isfinite(k) & (k != 0)
    return omega, jnp.where(valid, k, 1.0), valid


def _hurwitz(p: Array) -> Array:
    """Whether every root of p (ascending coefficients) has a negative real part (Routh's test)."""
    p = jax.lax.stop_gradient(p)
    a = p[::-1]  # descending
    n = a.shape[-1] - 1
    rows = [a[0::2], a[1::2]]
    width = rows[0].shape[-1]
    rows[1] = jnp.pad(rows[1], (0, width - rows[1].shape[-1]))
    first = [rows[0][0], rows[1][0]]
    for _ in range(n - 1):
        upper, lower = rows[-2], rows[-1]
        pivot = jnp.where(lower[0] != 0, lower[0], 1.0)
        shifted = lambda r: jnp.pad(r[1:], (0, 1))  # noqa: E731
        rows.append((lower[0] * shifted(upper) - upper[0] * shifted(lower)) / pivot)
        first.append(rows[-1][0])
    column = jnp.stack(first) * jnp.sign(a[0])
    return jnp.all(column > 0)


# --- the candidates -----------------------------------------------------------------------


class Candidates(NamedTuple):
    """Every gain set of one bicycle at one speed, (7 delta roots x 8 phi' roots) slots, flattened.

    Fields as `RiderGains` (arrays of 56 slots), `exists` where the slot holds a root of both
    pole placements with finite gains, `valid` where it is an admissible set (stable too),
    `peak` [-], `peak_frequency` [rad/s] of the HQM (inf where not admissible), and the
    polynomials of the roll loop: `U` (numerator of the metric before its gain) and `P` (its
    characteristic polynomial) and the whole closed loop's `Q` (the 8 closed-loop poles).
    """

    k_delta: Array
    k_phidot: Array
    k_phi: Array
    k_psi: Array
    k_y: Array
    w_delta: Array
    w_phidot: Array
    exists: Array
    valid: Array
    peak: Array
    peak_frequency: Array
    U: Array
    P: Array
    Q: Array


class _Plant(NamedTuple):
    d: Array  # det(M s^2 + v C1 s + K), degree 4
    a11: Array  # roll-roll entry: delta / T_delta = a11 / d
    a12: Array  # roll-steer entry: phi / T_delta = -a12 / d
    v: Array
    c: Array
    lam: Array
    w: Array


def _plant(bike: Benchmark, speed: Array) -> _Plant:
    M, C1, K0, K2 = canonical(bike)
    v = speed
    K = bike.g * K0 + v * v * K2
    entry = lambda i, j: jnp.stack([K[i, j], v * C1[i, j], M[i, j]])  # noqa: E731
    d = _add(_mul(entry(0, 0), entry(1, 1)), -_mul(entry(0, 1), entry(1, 0)))
    return _Plant(d, entry(0, 0), entry(0, 1), v, jnp.asarray(bike.c, jnp.float64), bike.lam, bike.w)


def _hqm_log(U: Array, P: Array, w: Array) -> tuple[Array, Array, Array]:
    """log|U / (F P)|^2 (F the metric's filter) at j w and its first two derivatives in w."""
    F = jnp.array([HQM_FILTER**2, 2 * HQM_FILTER, 1.0])
    s = 1j * w
    value, first, second = jnp.zeros_like(w), jnp.zeros_like(w), jnp.zeros_like(w)
    for poly, sign in ((U, 1.0), (F, -1.0), (P, -1.0)):
        p0, p1, p2 = _val3(poly.astype(jnp.complex128), s)
        r1 = p1 / p0
        value += sign * 2 * jnp.log(jnp.abs(p0))
        first += sign * 2 * jnp.real(1j * r1)
        second += sign * 2 * jnp.real(r1 * r1 - p2 / p0)
    return value, first, second


def hqm_response(k_delta: Array, U: Array, P: Array, omega: Array) -> Array:
    """|HQM(j omega)| = |400 / ((j w)^2 + 40 j w + 400)| |k_delta w_nm^2 U(j w) / P(j w)| (reference file)."""
    wn = NEUROMUSCULAR[0]
    s = 1j * omega
    filt = HQM_FILTER**2 / (s * s + 2 * HQM_FILTER * s + HQM_FILTER**2)
    return jnp.abs(filt * k_delta * wn**2 * _val(U.astype(jnp.complex128), s) / _val(P.astype(jnp.complex128), s))


def _peak_frequency(U: Array, P: Array) -> Array:
    """The frequency [rad/s] of the largest |HQM| over omega >= 0: the `_PEAKS` best local maxima
    of `_GRID` (an optimum often has peaks of nearly equal height) each refined by safeguarded
    Newton on the derivative of log|HQM|^2 inside the bracket of its grid neighbours (bisection
    where a Newton step leaves the bracket or the curvature is not negative); the best of them."""
    U, P = jax.lax.stop_gradient(U), jax.lax.stop_gradient(P)
    seeds = jnp.asarray(_GRID)  # a NumPy constant at import (no backend started), indexed by traced values here
    values, _, _ = _hqm_log(U, P, seeds)
    values = jnp.where(jnp.isfinite(values), values, -jnp.inf)
    padded = jnp.concatenate([values[1:2], values, jnp.full(1, -jnp.inf)])  # |HQM| is even in omega
    local = (values >= padded[:-2]) & (values >= padded[2:])
    _, index = jax.lax.top_k(jnp.where(local, values, -jnp.inf), _PEAKS)
    last = _GRID.shape[0] - 1

    def refine(i):
        lo, hi = seeds[jnp.maximum(i - 1, 0)], seeds[jnp.minimum(i + 1, last)]

        def step(_, bracket):
            lo, hi, x = bracket
            _, first, second = _hqm_log(U, P, x)
            lo, hi = jnp.where(first > 0, x, lo), jnp.where(first > 0, hi, x)
            newton = x - first / jnp.where(second < 0, second, -1.0)
            inside = (second < 0) & (newton > lo) & (newton < hi)
            return lo, hi, jnp.where(inside, newton, 0.5 * (lo + hi))

        return jax.lax.fori_loop(0, _PEAK_STEPS, step, (lo, hi, seeds[i]))[2]

    x = jax.vmap(refine)(index)
    refined, _, _ = _hqm_log(U, P, x)
    return x[jnp.argmax(jnp.where(jnp.isfinite(refined), refined, -jnp.inf))]


def rider_candidates(bike: Benchmark, speed: Array) -> Candidates:
    """Every gain set of the rider model for one bicycle (scalar leaves) at one speed [m/s]."""
    wn, zn = NEUROMUSCULAR
    pl = _plant(bike, speed)
    nm = jnp.array([wn * wn, 2 * zn * wn, 1.0])
    D_delta, N_delta = _mul(pl.d, nm), wn * wn * pl.a11
    w_delta, k_delta, valid_delta = _placed(D_delta, N_delta, DAMPING[0])
    roll = wn * wn * jnp.concatenate([jnp.zeros(1), -pl.a12])  # s (-a12) w_nm^2: phi' per (k_delta delta_c)
    cos = jnp.cos(pl.lam)
    heading = jnp.stack([pl.v, pl.c]) * cos  # (v + c s) cos(lam): w s psi = heading * delta

    def phidot_loop(kd):
        P_delta = _add(D_delta, kd * N_delta)
        omega, kp, valid = _placed(P_delta, kd * roll, DAMPING[1])
        return P_delta, omega, kp, valid

    P_delta, w_phidot, k_phidot, valid_phidot = jax.vmap(phidot_loop)(k_delta)

    def outer(P_delta, kd, kp):
        P_p = _add(P_delta, kd * kp * roll)
        inner_roll = kd * kp * wn * wn * -pl.a12  # phi per phi'_c, over P_p
        s0 = 1j * CROSSOVER[0]
        k_phi = 1 / jnp.abs(_val(inner_roll, s0) / _val(P_p, s0))
        P_phi = _add(P_p, k_phi * inner_roll)
        steer = k_phi * kd * kp * wn * wn * pl.a11  # delta per phi_c, over P_phi
        s1 = 1j * CROSSOVER[1]
        k_psi = 1 / jnp.abs(_val(heading, s1) * _val(steer, s1) / (pl.w * s1 * _val(P_phi, s1)))
        P_psi = _add(_mul(P_phi, jnp.stack([0.0, pl.w])), k_psi * _mul(heading, steer))
        lateral = pl.v * k_psi * cos * _mul(steer, jnp.stack([pl.v, pl.c + pl.w]))  # y per psi_c, over s P_psi
        s2 = 1j * CROSSOVER[2]
        k_y = 1 / jnp.abs(_val(lateral, s2) / (s2 * _val(P_psi, s2)))
        Q = _add(jnp.concatenate([jnp.zeros(1), P_psi]), k_y * lateral)
        U = _add(pl.a11, -kp * jnp.concatenate([jnp.zeros(1), pl.a12]))
        return k_phi, k_psi, k_y, U, P_phi, Q

    kd2 = jnp.broadcast_to(k_delta[:, None], k_phidot.shape)
    valid = valid_delta[:, None] & valid_phidot
    kp2 = jnp.where(valid, k_phidot, 1.0)
    k_phi, k_psi, k_y, U, P_phi, Q = jax.vmap(jax.vmap(outer, (None, None, 0)), (0, 0, 0))(P_delta, k_delta, kp2)
    exists = valid & jnp.isfinite(k_phi) & jnp.isfinite(k_psi) & jnp.isfinite(k_y) & (pl.v > 0)
    stable = jax.vmap(jax.vmap(_hurwitz))(P_phi) & jax.vmap(jax.vmap(_hurwitz))(Q)
    flat = lambda x: x.reshape(-1, *x.shape[2:])  # noqa: E731
    U, P_phi, Q, exists, valid = flat(U), flat(P_phi), flat(Q), flat(exists), flat(exists & stable)
    w_peak = jax.vmap(_peak_frequency)(U, P_phi)
    kd_flat = flat(kd2)
    peak = jax.vmap(hqm_response)(kd_flat, U, P_phi, jax.lax.stop_gradient(w_peak))
    inf = jnp.inf
    return Candidates(
        k_delta=kd_flat, k_phidot=flat(kp2), k_phi=flat(k_phi), k_psi=flat(k_psi), k_y=flat(k_y),
        w_delta=flat(jnp.broadcast_to(w_delta[:, None], w_phidot.shape)), w_phidot=flat(w_phidot),
        exists=exists, valid=valid,
        peak=jnp.where(valid, peak, inf), peak_frequency=jnp.where(valid, w_peak, inf), U=U, P=P_phi, Q=Q,
    )  # fmt: skip


def select(candidates: Candidates) -> Candidates:
    """The slot of the admissible gain set of least peak HQM (slot 0, flagged, if none)."""
    index = jnp.argmin(jax.lax.stop_gradient(candidates.peak))
    return jax.tree.map(lambda x: x[index], candidates)


def closed_loop_matrix(bike: Benchmark, speed: Array, gains: RiderGains) -> Array:
    """The 8x8 state matrix of the whole closed loop, state (phi, delta, phi', delta', T, T', psi, y):
    the plant, the neuromuscular filter (T its output, the steer torque) and the kinematics."""
    wn, zn = NEUROMUSCULAR
    M, C1, K0, K2 = canonical(bike)
    v = speed
    Minv = jnp.linalg.inv(M)
    K = bike.g * K0 + v * v * K2
    cos = jnp.cos(bike.lam)
    g = gains
    # rider command u = k_delta (k_phidot (k_phi (k_psi (-k_y y - psi) - phi) - phi') - delta), as a row
    kpp = g.k_delta * g.k_phidot * g.k_phi
    u = jnp.stack([-kpp, -g.k_delta, -g.k_delta * g.k_phidot, 0.0, 0.0, 0.0, -kpp * g.k_psi, -kpp * g.k_psi * g.k_y])
    A = jnp.zeros((8, 8))
    A = A.at[0:2, 2:4].set(jnp.eye(2))
    A = A.at[2:4, 0:2].set(-Minv @ K).at[2:4, 2:4].set(-v * Minv @ C1).at[2:4, 4].set(Minv[:, 1])
    A = A.at[4, 5].set(1.0)
    A = A.at[5].set(wn * wn * u).at[5, 4].add(-wn * wn).at[5, 5].add(-2 * zn * wn)
    A = A.at[6, 1].set(v * cos / bike.w).at[6, 3].set(bike.c * cos / bike.w)
    A = A.at[7, 6].set(v).at[7, 1].set(v * cos)
    return A


# --- the public entry -------------------------------------------------------------------


def check_speed(speed: ArrayLike, caller: str) -> Array:
    """`speed` [m/s] as float64; a concrete speed must be finite and > 0 (ValueError naming it)."""
    if not isinstance(speed, jax.core.Tracer):
        values = np.asarray(speed, dtype=np.float64)
        if not np.all(np.isfinite(values) & (values > 0)):
            raise ValueError(
                f"{caller}: speed must be finite and > 0 m/s (the rider's heading and lateral position loops "
                f"need forward motion), got {values.tolist()}"
            )
    return jnp.asarray(speed, jnp.float64)


def broadcast(bike: Benchmark | Multibody, speed: Array) -> tuple[Benchmark, Array, tuple[int, ...]]:
    """(bicycle and speed flattened to one batch axis, the batch shape)."""
    bench = jax.tree.map(lambda x: jnp.asarray(x, jnp.float64), as_benchmark(bike))
    shape = jnp.broadcast_shapes(speed.shape, *(x.shape for x in jax.tree.leaves(bench)))
    flat = jax.tree.map(lambda x: jnp.broadcast_to(x, shape).reshape(-1), bench)
    return flat, jnp.broadcast_to(speed, shape).reshape(-1), shape


def gains_of(slot: Candidates, count: Array) -> RiderGains:
    """The `RiderGains` of a selected slot (NaN where it is not admissible)."""
    nan = lambda x: jnp.where(slot.valid, x, jnp.nan)  # noqa: E731
    return RiderGains(
        nan(slot.k_delta), nan(slot.k_phidot), nan(slot.k_phi), nan(slot.k_psi), nan(slot.k_y),
        nan(slot.w_delta), nan(slot.w_phidot), slot.valid, count,
    )  # fmt: skip


@jax.jit
def _gains(bike: Benchmark, speed: Array) -> RiderGains:
    def one(b, v):
        candidates = rider_candidates(b, v)
        slot = select(candidates)
        return gains_of(slot, jnp.sum(candidates.valid))

    return jax.vmap(one)(bike, speed)


def rider_gains(bike: Benchmark | Multibody, speed: ArrayLike) -> RiderGains:
    """The rider's gains at `speed` [m/s] by the published rules (module docstring), batched over
    bicycles (array leaves) and speeds (broadcast together).

    A single bicycle at a single concrete speed without an admissible gain set raises ValueError;
    in a batch or under a transformation such members are flagged (`admissible` False, gains
    NaN). Differentiable (implicit function theorem through the pole-placement roots).
    """
    v = check_speed(speed, "rider_gains")
    flat, v, shape = broadcast(bike, v)
    gains = jax.tree.map(lambda x: x.reshape(shape), _gains(flat, v))
    if shape == () and not isinstance(gains.admissible, jax.core.Tracer) and not bool(gains.admissible):
        raise ValueError(no_gains_message("rider_gains", float(v[0])))
    return gains


def no_gains_message(caller: str, speed: float) -> str:
    return (
        f"{caller}: no admissible rider gains at {speed:g} m/s: no root of the pole placement (steer and roll "
        "rate loops) gives a stable roll loop and a stable closed loop with the crossover gains"
    )
