"""The closed-form linear benchmark model (Meijaard et al. 2007; Pappalardo et al. 2021, Appendix A).

    M q'' + v C1 q' + (g K0 + v^2 K2) q = f,    q = (roll phi, steer delta),

with f = (roll torque T_phi, steer torque T_delta). Roll is positive to the right, steer
positive to the right (Meijaard's axes: x forward, y right, z down).

Departure from Pappalardo et al. 2021: its Eq. 77 writes K = K0 + v^2 K2 and its Eq. 79 gives
K0 without g; here, as in Meijaard 2007, K0 excludes g and K = g K0 + v^2 K2.
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
from jaxtyping import Array, Float

from .._parameters.benchmark import Benchmark

__all__ = ["canonical"]

Matrix2 = Float[Array, "*batch 2 2"]


def _matrix(a, b, c, d) -> Array:
    a, b, c, d = jnp.broadcast_arrays(*(jnp.asarray(x, dtype=jnp.float64) for x in (a, b, c, d)))
    return jnp.stack([jnp.stack([a, b], -1), jnp.stack([c, d], -1)], -2)


def canonical(bike: Benchmark) -> tuple[Matrix2, Matrix2, Matrix2, Matrix2]:
    """The matrices (M, C1, K0, K2) of the linear benchmark model, Pappalardo et al. 2021, Eqs. 57-81.

    Shapes (..., 2, 2) for a batched `bike`. Units: M [kg m^2], C1 [kg m], K0 [kg m],
    K2 [kg] so that M q'' [N m] with q in rad, v in m/s, g in m/s^2.
    """
    M, C1, K0, K2 = (_matrix(*m[0], *m[1]) for m in canonical_entries(bike))
    return M, C1, K0, K2


# The entries ((m11, m12), (m21, m22)) of a 2x2 matrix: numbers, or arrays of the batch shape.
Entries = tuple[tuple[Any, Any], tuple[Any, Any]]


def canonical_entries(bike: Benchmark) -> tuple[Entries, Entries, Entries, Entries]:
    """`canonical` as ((m11, m12), (m21, m22)) scalars per matrix: element-wise code that
    XLA fuses with the critical speeds (7 kernels in all; `benchmarks/gradients.py`)."""
    b = bike
    sin, cos = jnp.sin(b.lam), jnp.cos(b.lam)
    zero = jnp.zeros_like(jnp.asarray(b.w, dtype=jnp.float64))
    # whole bicycle: mass, mass centre and inertia about the rear contact point (Eqs. 57-59)
    mT = b.mR + b.mB + b.mH + b.mF
    xT = (b.xB * b.mB + b.xH * b.mH + b.w * b.mF) / mT
    zT = (-b.rR * b.mR + b.zB * b.mB + b.zH * b.mH - b.rF * b.mF) / mT
    ITxx = b.IRxx + b.IBxx + b.IHxx + b.IFxx + b.mR * b.rR**2 + b.mB * b.zB**2 + b.mH * b.zH**2 + b.mF * b.rF**2
    ITxz = b.IBxz + b.IHxz - b.mB * b.xB * b.zB - b.mH * b.xH * b.zH + b.mF * b.w * b.rF
    ITzz = b.IRxx + b.IBzz + b.IHzz + b.IFxx + b.mB * b.xB**2 + b.mH * b.xH**2 + b.mF * b.w**2
    # front assembly H + F (Eqs. 60-64)
    mA = b.mH + b.mF
    xA = (b.xH * b.mH + b.w * b.mF) / mA
    zA = (b.zH * b.mH - b.rF * b.mF) / mA
    IAxx = b.IHxx + b.IFxx + b.mH * (b.zH - zA) ** 2 + b.mF * (b.rF + zA) ** 2
    IAxz = b.IHxz - b.mH * (b.xH - xA) * (b.zH - zA) + b.mF * (b.w - xA) * (b.rF + zA)
    IAzz = b.IHzz + b.IFxx + b.mH * (b.xH - xA) ** 2 + b.mF * (b.w - xA) ** 2
    uA = (xA - b.w - b.c) * cos - zA * sin
    IAll = mA * uA**2 + IAxx * sin**2 + 2 * IAxz * sin * cos + IAzz * cos**2
    IAlx = -mA * uA * zA + IAxx * sin + IAxz * cos
    IAlz = mA * uA * xA + IAxz * sin + IAzz * cos
    # trail ratio, gyrostatic coefficients, static moment (Eqs. 65-69)
    mu = b.c / b.w * cos
    SR, SF = b.IRyy / b.rR, b.IFyy / b.rF
    ST = SR + SF
    SA = mA * uA + mu * mT * xT

    m12 = IAlx + mu * ITxz
    M = ((ITxx, m12), (m12, IAll + 2 * mu * IAlz + mu**2 * ITzz))
    C1 = (
        (zero, mu * ST + SF * cos + ITxz / b.w * cos - mu * mT * zT),
        (-(mu * ST + SF * cos), IAlz / b.w * cos + mu * (SA + ITzz / b.w * cos)),
    )
    K0 = ((mT * zT, -SA), (-SA, -SA * sin))
    K2 = ((zero, (ST - mT * zT) / b.w * cos), (zero, (SA + SF * sin) / b.w * cos))
    return M, C1, K0, K2
