"""Moore and Hubbard's (2019) "principal" parameters, converted exactly to the benchmark set.

BicycleParameters stores them as `principal-*.yml` (its `Moore2019ParameterSet`). Five
rigid bodies: rear frame D, rigid rider P, front frame H, rear wheel R, front wheel F, in
Meijaard's axes (x forward, y right, z down, origin at the rear contact). Each of D, P, H
has a mass m, a mass centre (x, z), and principal radii of gyration k_aa, k_yy, k_bb [m]
about principal axes a, y, b, where a is the x axis turned by alpha [rad] about -y
(BicycleParameters' sign); the wheels have k_aa (a diameter) and k_yy (the axle).

The benchmark set follows as BicycleParameters' `Moore2019ParameterSet.
to_parameterization("Meijaard2007")` computes it: the rider is lumped into the rear frame
(B = D + P: total mass, mass centre, central inertia by the parallel axis theorem), each
body's principal inertia m diag(k_aa^2, k_yy^2, k_bb^2) rotated into x, y, z, and the
wheels' I_xx = m k_aa^2, I_yy = m k_yy^2. w, c, lam, g, radii and masses carry over.

Reference: Moore, Hubbard (2019), Expanded optimization for discovering optimal lateral
handling bicycles, Bicycle and Motorcycle Dynamics 2019, doi:10.6084/m9.figshare.9942938.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from .benchmark import Benchmark
from .validity import InvalidParameterError

__all__ = ["PRINCIPAL", "PRINCIPAL_TIED", "principal_to_benchmark"]

PRINCIPAL = tuple(
    "w c lam g rR mR kRaa kRyy rF mF kFaa kFyy "
    "mD xD zD kDaa kDyy kDbb alphaD mP xP zP kPaa kPyy kPbb alphaP "
    "mH xH zH kHaa kHyy kHbb alphaH".split()
)
"""The principal parameters the benchmark set depends on."""

PRINCIPAL_TIED = {
    **{name: lambda p: 0.0 for name in ("xR", "yR", "yF", "yD", "yP", "yH", "alphaR", "alphaF")},
    "xF": lambda p: p["w"],
    "zR": lambda p: -p["rR"],
    "zF": lambda p: -p["rF"],
    "kRbb": lambda p: p["kRaa"],
    "kFbb": lambda p: p["kFaa"],
}
"""Entries a file may give that follow from the others (BicycleParameters' derived
parameters: wheel mass centres at their axles, lateral symmetry, axisymmetric wheels)."""


def _rotated(m: Array, k_aa: Array, k_yy: Array, k_bb: Array, alpha: Array) -> tuple[Array, Array, Array, Array]:
    """(I_xx, I_yy, I_zz, I_xz) of m diag(k_aa^2, k_yy^2, k_bb^2) in axes x, y, z, with a
    along x turned by alpha about -y (C I C^T with BicycleParameters' C(-alpha))."""
    a, b = m * k_aa**2, m * k_bb**2
    c, s = jnp.cos(alpha), jnp.sin(alpha)
    return a * c * c + b * s * s, m * k_yy**2, a * s * s + b * c * c, (b - a) * s * c


def principal_to_benchmark(p: Mapping[str, ArrayLike]) -> Benchmark:
    """The benchmark bicycle of a principal parameter set (module docstring).

    `p` maps at least the names in `PRINCIPAL` to numbers or arrays (a batch); jnp
    throughout, so `jax.grad` and `jax.vmap` work through it. Concrete entries of
    `PRINCIPAL_TIED` must agree with the others (InvalidParameterError naming them);
    the result is validated like any `Benchmark`.
    """
    missing = [n for n in PRINCIPAL if n not in p]
    if missing:
        raise InvalidParameterError(f"principal parameter set: missing {', '.join(missing)}")
    v = {n: jnp.asarray(p[n], jnp.float64) for n in PRINCIPAL}
    _check_tied(p, v)
    mB = v["mD"] + v["mP"]
    xB = (v["mD"] * v["xD"] + v["mP"] * v["xP"]) / mB
    zB = (v["mD"] * v["zD"] + v["mP"] * v["zP"]) / mB
    IB: tuple[Any, ...] = (0.0, 0.0, 0.0, 0.0)  # xx, yy, zz, xz
    for body in "DP":  # central inertias moved to the combined mass centre (parallel axes)
        m, dx, dz = v[f"m{body}"], xB - v[f"x{body}"], zB - v[f"z{body}"]
        central = _rotated(m, v[f"k{body}aa"], v[f"k{body}yy"], v[f"k{body}bb"], v[f"alpha{body}"])
        shift = (dz**2, dx**2 + dz**2, dx**2, -dx * dz)
        IB = tuple(i + c + m * d for i, c, d in zip(IB, central, shift))
    IBxx, IByy, IBzz, IBxz = IB
    IHxx, IHyy, IHzz, IHxz = _rotated(v["mH"], v["kHaa"], v["kHyy"], v["kHbb"], v["alphaH"])
    return Benchmark(
        w=v["w"], c=v["c"], lam=v["lam"], g=v["g"],
        rR=v["rR"], mR=v["mR"], IRxx=v["mR"] * v["kRaa"] ** 2, IRyy=v["mR"] * v["kRyy"] ** 2,
        xB=xB, zB=zB, mB=mB, IBxx=IBxx, IByy=IByy, IBzz=IBzz, IBxz=IBxz,
        xH=v["xH"], zH=v["zH"], mH=v["mH"], IHxx=IHxx, IHyy=IHyy, IHzz=IHzz, IHxz=IHxz,
        rF=v["rF"], mF=v["mF"], IFxx=v["mF"] * v["kFaa"] ** 2, IFyy=v["mF"] * v["kFyy"] ** 2,
    )  # fmt: skip


def _check_tied(p: Mapping[str, ArrayLike], v: Mapping[str, Array]) -> None:
    """Raise naming the given tied entries that disagree (concrete values only)."""
    if any(isinstance(x, jax.core.Tracer) for x in (*v.values(), *p.values())):
        return
    scale = max(float(np.max(np.abs(v[n]))) for n in ("w", "rR", "rF"))
    bad = [
        n
        for n, rule in PRINCIPAL_TIED.items()
        if n in p and not np.all(np.abs(np.asarray(p[n], np.float64) - np.asarray(rule(v))) <= 1e-12 * scale)
    ]
    if bad:
        raise InvalidParameterError(
            f"principal parameter set: {', '.join(bad)} must follow from the others (wheel mass centres at "
            "their axles (xR = 0, zR = -rR, xF = w, zF = -rF), lateral symmetry (y = 0), alphaR = alphaF = 0, "
            "axisymmetric wheels (kRbb = kRaa, kFbb = kFaa))"
        )
