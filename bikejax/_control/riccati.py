"""The continuous-time algebraic Riccati equation and the linear-quadratic regulator.

`care(A, B, Q, R)` solves `A^T P + P A - P B R^-1 B^T P + Q = 0` for the stabilizing P:
the matrix sign function of the Hamiltonian `[[A, -G], [-Q, -A^T]]` (G = B R^-1 B^T;
Newton's iteration with determinant scaling, Byers 1987), whose stable invariant subspace
gives P by a least-squares solve, then two Newton-Kleinman steps (Kleinman 1968: each a
Lyapunov equation of the closed loop) to polish it to working precision. No stabilizing
start is needed (the bicycle is unstable at most speeds). Derivatives are implicit: the
tangent of P solves the closed loop's Lyapunov equation
`Acl^T dP + dP Acl = -(dA^T P + P dA - P dG P + dQ)`, Acl = A - G P (a custom JVP whose
tangent map is linear, so reverse mode transposes it). Method: `docs/control.md`.

`lqr(bike, speed, Q, R, inputs=)` applies it to `state_space(bike, speed)`: gains
`K = R^-1 B^T P` for `u = -K x`, batched over speeds (a gain schedule).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from .._core.checks import is_traced, real_array
from .._core.precision import as_float64
from .._linear.system import Model, state_space

__all__ = ["INPUTS", "LQRResult", "care", "input_columns", "lqr", "lyapunov"]

INPUTS: tuple[str, ...] = ("roll", "steer", "lean")
"""The inputs of `state_space`'s B, by column: roll, steer (and a leaning rider's lean) torque [N m]."""

SIGN_ITERATIONS = 100  # at most; the scaled Newton iteration converges in ~10-20
SIGN_TOL = 1e-13  # relative change of the sign iterate that ends it
KLEINMAN_STEPS = 2  # Newton-Kleinman polishing steps (quadratic convergence)


def input_columns(caller: str, inputs: str | Sequence[str], available: int) -> tuple[int, ...]:
    """The columns of B for the named inputs (a name or a sequence of names of `INPUTS`)."""
    names = (inputs,) if isinstance(inputs, str) else tuple(inputs)
    known = INPUTS[:available]
    bad = [n for n in names if n not in known]
    if not names or bad or len(set(names)) != len(names):
        raise ValueError(f"{caller}: inputs must be distinct names among {known}, got {inputs!r}")
    return tuple(known.index(n) for n in names)


def lyapunov(A: Array, C: Array) -> Array:
    """X with `A^T X + X A = C` (n x n; by the Kronecker form, for the small systems here).
    Linear in C, so its transpose is available to reverse mode."""
    n = A.shape[-1]
    eye = jnp.eye(n)
    L = jnp.kron(A.T, eye) + jnp.kron(eye, A.T)  # row-major vec: vec(A^T X) + vec(X A)
    return jnp.linalg.solve(L, C.reshape(-1)).reshape(n, n)


def _gain_matrix(B: Array, R: Array) -> Array:
    return B @ jnp.linalg.solve(R, B.T)


def _sign(Z: Array) -> Array:
    """sign(Z) by Newton's iteration with determinant scaling."""
    n = Z.shape[-1]

    def step(state):
        Z, _, i = state
        _, logdet = jnp.linalg.slogdet(Z)
        c = jnp.exp(-logdet / n)
        new = 0.5 * (c * Z + jnp.linalg.inv(Z) / c)
        change = jnp.linalg.norm(new - Z) / jnp.linalg.norm(new)
        return new, change, i + 1

    def going(state):
        _, change, i = state
        return (change > SIGN_TOL) & (i < SIGN_ITERATIONS) & jnp.isfinite(change)

    Z, _, _ = jax.lax.while_loop(going, step, (Z, jnp.ones(()), 0))
    return Z


@jax.custom_jvp
def care(A: Array, B: Array, Q: Array, R: Array) -> Array:
    """The stabilizing solution P of `A^T P + P A - P B R^-1 B^T P + Q = 0` (module
    docstring); NaN-free but meaningless where none exists (check the closed loop)."""
    n = A.shape[-1]
    G = _gain_matrix(B, R)
    H = jnp.block([[A, -G], [-Q, -A.T]])
    W = _sign(H)
    eye = jnp.eye(n)
    lhs = jnp.concatenate([W[:n, n:], W[n:, n:] + eye])
    rhs = -jnp.concatenate([W[:n, :n] + eye, W[n:, :n]])
    P = jnp.linalg.lstsq(lhs, rhs)[0]
    P = 0.5 * (P + P.T)
    for _ in range(KLEINMAN_STEPS):
        closed = A - G @ P
        P = lyapunov(closed, -(Q + P @ G @ P))
        P = 0.5 * (P + P.T)
    return P


@care.defjvp
def _care_jvp(primals, tangents):
    A, B, Q, R = primals
    dA, dB, dQ, dR = tangents
    P = care(A, B, Q, R)
    G, dG = jax.jvp(_gain_matrix, (B, R), (dB, dR))
    closed = A - G @ P
    dP = lyapunov(closed, -(dA.T @ P + P @ dA - P @ dG @ P + dQ))
    return P, 0.5 * (dP + dP.T)


class LQRResult(NamedTuple):
    """The linear-quadratic regulator at each speed (leading batch axes those of the speeds).

    `K` (m x N) the gains of `u = -K x`; `P` (N x N) the Riccati solution (the cost-to-go
    `x^T P x` of a start x); `eigenvalues` (N) of the closed loop `A - B K` [1/s], sorted
    by real part; `stabilizing` whether they all have a negative real part (False where the
    bicycle is not stabilizable from the inputs with this Q, e.g. at a speed of lost
    controllability with the lost mode unstable); `speed` [m/s].
    """

    K: Array
    P: Array
    eigenvalues: Array
    stabilizing: Array
    speed: Array


def regulator(A: Array, B: Array, Q: Array, R: Array) -> tuple[Array, Array, Array]:
    """(K, P, closed-loop eigenvalues) of one state-space model (traceable, differentiable)."""
    P = care(A, B, Q, R)
    K = jnp.linalg.solve(R, B.T @ P)
    eig = jnp.linalg.eigvals(A - B @ K)
    return K, P, eig[jnp.argsort(eig.real)]


def _weights(caller: str, name: str, value: Any, size: int, definite: bool) -> Array:
    array = real_array(caller, name, np.eye(size) if value is None else value)
    if array.shape != (size, size):
        raise ValueError(f"{caller}: {name} must be a {size}x{size} matrix, got shape {array.shape}")
    if not is_traced(array):
        a = np.asarray(array)
        if not np.allclose(a, a.T, rtol=1e-12, atol=0):
            raise ValueError(f"{caller}: {name} must be symmetric")
        smallest = float(np.linalg.eigvalsh(a).min())
        scale = max(float(np.abs(a).max()), 1e-300)
        if (definite and smallest <= 0) or (not definite and smallest < -1e-12 * scale):
            kind = "positive definite" if definite else "positive semi-definite"
            raise ValueError(f"{caller}: {name} must be {kind}, its least eigenvalue is {smallest:.3g}")
    return array


def lqr(
    bike: Model,
    speed: ArrayLike,
    Q: ArrayLike | None = None,
    R: ArrayLike | None = None,
    *,
    inputs: str | Sequence[str] = "steer",
) -> LQRResult:
    """The LQR of a bicycle at `speed` [m/s] (batched over speeds: a gain schedule).

    Minimizes `integral of x^T Q x + u^T R u` for `x' = A x + B u` of `state_space(bike,
    speed)` (x = (roll, steer, roll rate, steer rate) [rad, rad/s] for the Whipple bicycle,
    then any states a part adds), u the named `inputs` (default the steer torque [N m]; or
    e.g. `("roll", "steer")`). `Q` (N x N, symmetric positive semi-definite) and `R`
    (m x m, symmetric positive definite) default to identities. Differentiable with
    respect to the bicycle's parameters, Q and R (implicit, module docstring).

    !!! example
        >>> import bikejax
        >>> from bikejax.control import lqr
        >>> lqr(bikejax.benchmark(), 5.0).K.shape
        (1, 4)
    """
    caller = "lqr"
    bike, speed = as_float64((bike, speed), f"{caller}: bike, speed")
    v = real_array(caller, "speed", speed)
    A, B = state_space(bike, v)
    n = A.shape[-1]
    B = B[..., list(input_columns(caller, inputs, B.shape[-1]))]
    Qm = _weights(caller, "Q", Q, n, definite=False)
    Rm = _weights(caller, "R", R, B.shape[-1], definite=True)
    shape = A.shape[:-2]
    flat = lambda x: x.reshape(-1, *x.shape[len(shape) :])  # noqa: E731
    K, P, eig = jax.vmap(regulator, (0, 0, None, None))(flat(A), flat(B), Qm, Rm)
    unflat = lambda x: x.reshape(*shape, *x.shape[1:])  # noqa: E731
    eig = unflat(eig)
    return LQRResult(unflat(K), unflat(P), eig, jnp.all(eig.real < 0, axis=-1), jnp.broadcast_to(v, shape))
