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
theorem (one Newton step with the derivative held, `polynomial.implicit_root`).

All polynomials are ascending coefficient arrays (p[k] multiplies s^k; `polynomial`); the metric
and its peak are in `hqm`.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from .._core.checks import is_traced, real_array
from .._core.precision import as_float64, require_float64
from .._linear.canonical import canonical
from .._parameters.benchmark import Benchmark
from .._parameters.multibody import Multibody, as_benchmark
from .hqm import hqm_response, peak_frequency
from .polynomial import add, hurwitz, implicit_root, multiply, positive_real_roots, value

__all__ = [
    "CROSSOVER",
    "DAMPING",
    "MAX_SPEED",
    "NEUROMUSCULAR",
    "Candidates",
    "RiderGains",
    "closed_loop_matrix",
    "handling_arguments",
    "rider_candidates",
    "rider_choice",
    "rider_gains",
]

NEUROMUSCULAR = (30.0, 0.707)  # (w_nm [rad/s], z_nm) of G_nm
DAMPING = (0.1289, 0.0855)  # damping ratios of the placed pole pairs of the delta and phi' loops
CROSSOVER = (2.0, 1.0, 0.5)  # crossover frequencies [rad/s] of the phi, psi and y loops
MAX_SPEED = 30.0  # [m/s] above it the rider model is refused: its placed poles pass w_nm (docs/handling.md)
_SCALE = 10.0  # [rad/s]: root polynomials are solved in omega / _SCALE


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
    count: Array  # type: ignore[assignment]  # shadows tuple.count (a public field name)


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


def _placed(D: Array, N: Array, zeta: float) -> tuple[Array, Array, Array]:
    """(omega [rad/s], k, valid) of every root: D + k N has a pole pair of damping ratio zeta at omega."""
    h = _ray_polynomial(D, N, zeta)
    x0, valid = positive_real_roots(h)
    x = implicit_root(h, x0)
    omega = _SCALE * x
    s = omega * _ray(zeta)
    n_value = value(N, s)
    degenerate = jnp.abs(n_value) <= 1e-12 * value(jnp.abs(N), jnp.abs(s))
    k = -jnp.real(value(D, s) / jnp.where(degenerate, 1.0, n_value))
    valid &= ~jax.lax.stop_gradient(degenerate) & jnp.isfinite(k) & (k != 0)
    return omega, jnp.where(valid, k, 1.0), valid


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
    d = add(multiply(entry(0, 0), entry(1, 1)), -multiply(entry(0, 1), entry(1, 0)))
    return _Plant(
        d, entry(0, 0), entry(0, 1), v, jnp.asarray(bike.c, jnp.float64), jnp.asarray(bike.lam), jnp.asarray(bike.w)
    )


def rider_candidates(bike: Benchmark, speed: Array) -> Candidates:
    """Every gain set of the rider model for one bicycle (scalar leaves) at one speed [m/s]."""
    wn, zn = NEUROMUSCULAR
    pl = _plant(bike, speed)
    nm = jnp.array([wn * wn, 2 * zn * wn, 1.0])
    D_delta, N_delta = multiply(pl.d, nm), wn * wn * pl.a11
    w_delta, k_delta, valid_delta = _placed(D_delta, N_delta, DAMPING[0])
    roll = wn * wn * jnp.concatenate([jnp.zeros(1), -pl.a12])  # s (-a12) w_nm^2: phi' per (k_delta delta_c)
    cos = jnp.cos(pl.lam)
    heading = jnp.stack([pl.v, pl.c]) * cos  # (v + c s) cos(lam): w s psi = heading * delta

    def phidot_loop(kd):
        P_delta = add(D_delta, kd * N_delta)
        omega, kp, valid = _placed(P_delta, kd * roll, DAMPING[1])
        return P_delta, omega, kp, valid

    P_delta, w_phidot, k_phidot, valid_phidot = jax.vmap(phidot_loop)(k_delta)

    def outer(P_delta, kd, kp):
        P_p = add(P_delta, kd * kp * roll)
        inner_roll = kd * kp * wn * wn * -pl.a12  # phi per phi'_c, over P_p
        s0 = 1j * CROSSOVER[0]
        k_phi = 1 / jnp.abs(value(inner_roll, s0) / value(P_p, s0))
        P_phi = add(P_p, k_phi * inner_roll)
        steer = k_phi * kd * kp * wn * wn * pl.a11  # delta per phi_c, over P_phi
        s1 = 1j * CROSSOVER[1]
        k_psi = 1 / jnp.abs(value(heading, s1) * value(steer, s1) / (pl.w * s1 * value(P_phi, s1)))
        P_psi = add(multiply(P_phi, jnp.stack([0.0, pl.w])), k_psi * multiply(heading, steer))
        lateral = pl.v * k_psi * cos * multiply(steer, jnp.stack([pl.v, pl.c + pl.w]))  # y per psi_c, over s P_psi
        s2 = 1j * CROSSOVER[2]
        k_y = 1 / jnp.abs(value(lateral, s2) / (s2 * value(P_psi, s2)))
        Q = add(jnp.concatenate([jnp.zeros(1), P_psi]), k_y * lateral)
        U = add(pl.a11, -kp * jnp.concatenate([jnp.zeros(1), pl.a12]))
        return k_phi, k_psi, k_y, U, P_phi, Q

    kd2 = jnp.broadcast_to(k_delta[:, None], k_phidot.shape)
    valid = valid_delta[:, None] & valid_phidot
    kp2 = jnp.where(valid, k_phidot, 1.0)
    k_phi, k_psi, k_y, U, P_phi, Q = jax.vmap(jax.vmap(outer, (None, None, 0)), (0, 0, 0))(P_delta, k_delta, kp2)
    exists = valid & jnp.isfinite(k_phi) & jnp.isfinite(k_psi) & jnp.isfinite(k_y) & (pl.v > 0) & (pl.v <= MAX_SPEED)
    stable = jax.vmap(jax.vmap(hurwitz))(P_phi) & jax.vmap(jax.vmap(hurwitz))(Q)
    flat = lambda x: x.reshape(-1, *x.shape[2:])  # noqa: E731
    U, P_phi, Q, exists, valid = flat(U), flat(P_phi), flat(Q), flat(exists), flat(exists & stable)
    w_peak = jax.vmap(peak_frequency)(U, P_phi)
    kd_flat = flat(kd2)
    peak = jax.vmap(hqm_response)(kd_flat * wn * wn, U, P_phi, jax.lax.stop_gradient(w_peak))
    inf = jnp.inf
    return Candidates(
        k_delta=kd_flat, k_phidot=flat(kp2), k_phi=flat(k_phi), k_psi=flat(k_psi), k_y=flat(k_y),
        w_delta=flat(jnp.broadcast_to(w_delta[:, None], w_phidot.shape)), w_phidot=flat(w_phidot),
        exists=exists, valid=valid,
        peak=jnp.where(valid, peak, inf), peak_frequency=jnp.where(valid, w_peak, inf), U=U, P=P_phi, Q=Q,
    )  # fmt: skip


def closed_loop_matrix(bike: Benchmark, speed: Array, gains: RiderGains) -> Array:
    """The 8x8 state matrix of the whole closed loop, state (phi, delta, phi', delta', T, T', psi, y):
    the plant, the neuromuscular filter (T its output, the steer torque) and the kinematics."""
    require_float64("closed_loop_matrix")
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


def gains_of(slot: Candidates, count: Array) -> RiderGains:
    """The `RiderGains` of a selected slot (NaN where it is not admissible)."""
    nan = lambda x: jnp.where(slot.valid, x, jnp.nan)  # noqa: E731
    return RiderGains(
        nan(slot.k_delta), nan(slot.k_phidot), nan(slot.k_phi), nan(slot.k_psi), nan(slot.k_y),
        nan(slot.w_delta), nan(slot.w_phidot), slot.valid, count,
    )  # fmt: skip


def rider_choice(bike: Benchmark, speed: Array) -> tuple[Candidates, RiderGains]:
    """(the selected slot, its `RiderGains`) of one bicycle (scalar leaves) at one speed: the
    admissible gain set of least peak HQM (slot 0, flagged, if there is none)."""
    candidates = rider_candidates(bike, speed)
    index = jnp.argmin(jax.lax.stop_gradient(candidates.peak))
    slot = jax.tree.map(lambda x: x[index], candidates)
    return slot, gains_of(slot, jnp.sum(candidates.valid))


def handling_arguments(
    caller: str, bike: Any, speed: Any, name: str = "speed"
) -> tuple[Benchmark, Array, tuple[int, ...]]:
    """(the bicycle and the speeds [m/s] broadcast and flattened to one batch axis, the batch
    shape) after the boundary checks: float64 (`Float64Error` if x64 is off), a `Benchmark`
    or `Multibody`, concrete speeds real, finite, > 0 and at most `MAX_SPEED` (ValueError
    naming the argument; traced speeds above it are flagged not admissible), shapes that
    broadcast. Every leaf becomes a float64 array: one compiled program for Python and NumPy
    numbers alike."""
    require_float64(caller)
    if not isinstance(bike, (Benchmark, Multibody)):
        raise ValueError(f"{caller}: bike must be a Benchmark or a Multibody, got {type(bike).__name__}")
    bench = jax.tree.map(lambda x: jnp.asarray(x, jnp.float64), as_benchmark(as_float64(bike, f"{caller}: bike")))
    v = real_array(caller, name, speed, positive=True)
    if not is_traced(v) and not np.all(np.asarray(v) <= MAX_SPEED):
        raise ValueError(
            f"{caller}: {name} must be <= {MAX_SPEED:g} m/s (the rider model's range, docs/handling.md), "
            f"got {np.asarray(v).tolist()}"
        )
    shapes = [v.shape, *(x.shape for x in jax.tree.leaves(bench))]
    try:
        shape = tuple(np.broadcast_shapes(*shapes))
    except ValueError:
        raise ValueError(f"{caller}: the shapes of bike and {name} do not broadcast: {shapes}") from None
    flat = jax.tree.map(lambda x: jnp.broadcast_to(x, shape).reshape(-1), bench)
    return flat, jnp.broadcast_to(v, shape).reshape(-1), shape


def no_gains_message(caller: str, speed: float) -> str:
    return (
        f"{caller}: no admissible rider gains at {speed:g} m/s: no root of the pole placement (steer and roll "
        "rate loops) gives a stable roll loop and a stable closed loop with the crossover gains"
    )


def refuse_single(caller: str, inputs: Any, shape: tuple[int, ...], admissible: Array, speed: Array) -> None:
    """ValueError for a single bicycle at a single concrete speed without admissible gains
    (not under a transformation of the `inputs`: there the member is flagged)."""
    if shape == () and not is_traced(inputs) and not bool(np.asarray(admissible).reshape(-1)[0]):
        raise ValueError(no_gains_message(caller, float(np.asarray(speed).reshape(-1)[0])))


@jax.jit
def _gains(bike: Benchmark, speed: Array) -> RiderGains:
    return jax.vmap(lambda b, v: rider_choice(b, v)[1])(bike, speed)


def rider_gains(bike: Benchmark | Multibody, speed: ArrayLike) -> RiderGains:
    """The rider's gains at `speed` [m/s] by the published rules (module docstring), batched over
    bicycles (array leaves) and speeds (broadcast together).

    A single bicycle at a single concrete speed without an admissible gain set raises ValueError;
    in a batch or under a transformation such members are flagged (`admissible` False, gains
    NaN). Speeds above `MAX_SPEED` are refused (docs/handling.md). Differentiable (implicit
    function theorem through the pole-placement roots).
    """
    flat, v, shape = handling_arguments("rider_gains", bike, speed)
    gains = jax.tree.map(lambda x: x.reshape(shape), _gains(flat, v))
    refuse_single("rider_gains", (flat, v), shape, gains.admissible, v)
    return gains
