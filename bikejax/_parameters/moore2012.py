"""Moore's (2012) parameterization of the Whipple-Carvallo bicycle, with and without a leaning
rider (PhD thesis, UC Davis; BicycleParameters' `Moore2012ParameterSet` and
`MooreRiderLean2012ParameterSet`), converted exactly to the benchmark set.

Bodies: C rear frame (with the rigid rider, or the lower body only when the upper body G
leans), D rear wheel, E front frame, F front wheel, G upper body. Geometry: wheel radii `rr`,
`rf`; `d1` the rear wheel centre's offset from the steer axis, `d3` the front wheel
centre's, `d2` the distance along the steer axis between the feet of the two offsets. The
rear frame's axes c1, c2, c3 are Meijaard's turned by the steer axis tilt lam about y (c3
down the steer axis); lam is not a parameter but the pitch at which both wheels touch the
ground, (d1 + d3) sin(lam) - d2 cos(lam) = rf - rr. Mass centres: C at `l1` c1 + `l2` c3
from the rear wheel centre, E at `l3` c1 + `l4` c3 from the front wheel centre. Inertias
`ic11 ic22 ic33 ic31` (C) and `ie..` (E) about the mass centres in the c axes (the products
with the sign of the benchmark's IBxz); the wheels' `id11 = id33`, `id22` (axle) and
`if11`, `if22`. The leaning rider adds the lean axis, horizontal at `d4` below the rear wheel
centre (negative: above); G's mass centre at `l5` forward and `l6` below a point of the axis
above the rear contact; `mg`; `ig11 ig22 ig33 ig31` about G's mass centre in Meijaard's axes
(G's axes at zero lean); the passive lean stiffness `k9` and damping `c9`.

The benchmark set follows as BicycleParameters computes the reverse
(`dtk.bicycle.benchmark_to_moore`): w = (d1 + d3) cos(lam) + d2 sin(lam), c = rf tan(lam) - d3 / cos(lam),
the mass centres and the inertias rotated back from the c axes to Meijaard's.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import jax.numpy as jnp
from jaxtyping import Array

from .benchmark import Benchmark
from .composed import Bicycle
from .leaning_rider import LeaningRider
from .multibody import Multibody, as_benchmark
from .parameter_set import ParameterSet, Value, parameter_set
from .validity import Condition, InvalidParameterError, Validity, lenient_triangle_inequality

__all__ = [
    "MOORE2012_TIED",
    "Moore2012",
    "MooreRiderLean2012",
    "benchmark_to_moore2012",
    "check_tied",
    "moore2012_to_benchmark",
    "rider_lean_from_bicycle",
    "rider_lean_to_bicycle",
]

_WHIPPLE: dict[str, tuple[str, str]] = {
    "rr": ("m", "rear wheel radius"),
    "rf": ("m", "front wheel radius"),
    "d1": ("m", "rear wheel centre's perpendicular offset from the steer axis"),
    "d2": ("m", "distance along the steer axis between the rear and front offsets"),
    "d3": ("m", "front wheel centre's perpendicular offset from the steer axis"),
    "l1": ("m", "rear frame mass centre from the rear wheel centre along c1"),
    "l2": ("m", "rear frame mass centre from the rear wheel centre along c3 (down the steer axis)"),
    "l3": ("m", "front frame mass centre from the front wheel centre along c1"),
    "l4": ("m", "front frame mass centre from the front wheel centre along c3"),
    "mc": ("kg", "rear frame mass (with the rigid rider, or the lower body)"),
    "md": ("kg", "rear wheel mass"),
    "me": ("kg", "front frame mass"),
    "mf": ("kg", "front wheel mass"),
    "ic11": ("kg m^2", "rear frame inertia about c1 through its mass centre"),
    "ic22": ("kg m^2", "rear frame inertia about c2"),
    "ic33": ("kg m^2", "rear frame inertia about c3"),
    "ic31": ("kg m^2", "rear frame product of inertia c3 c1"),
    "id11": ("kg m^2", "rear wheel inertia about a diameter"),
    "id22": ("kg m^2", "rear wheel inertia about its axle"),
    "ie11": ("kg m^2", "front frame inertia about c1 through its mass centre"),
    "ie22": ("kg m^2", "front frame inertia about c2"),
    "ie33": ("kg m^2", "front frame inertia about c3"),
    "ie31": ("kg m^2", "front frame product of inertia c3 c1"),
    "if11": ("kg m^2", "front wheel inertia about a diameter"),
    "if22": ("kg m^2", "front wheel inertia about its axle"),
    "g": ("m/s^2", "gravitational acceleration"),
}

_LEAN: dict[str, tuple[str, str]] = {
    "d4": ("m", "lean axis below the rear wheel centre (negative: above)"),
    "l5": ("m", "upper body mass centre forward of the lean axis point above the rear contact"),
    "l6": ("m", "upper body mass centre below the lean axis (negative: above)"),
    "mg": ("kg", "upper body mass"),
    "ig11": ("kg m^2", "upper body inertia about x through its mass centre"),
    "ig22": ("kg m^2", "upper body inertia about y"),
    "ig33": ("kg m^2", "upper body inertia about z"),
    "ig31": ("kg m^2", "upper body product of inertia zx"),
    "k9": ("N m/rad", "passive lean stiffness"),
    "c9": ("N m s/rad", "passive lean damping"),
}


def steer_axis_tilt(v: Mapping[str, Any], xp: Any) -> Any:
    """lam [rad] from the geometry (module docstring), the root in (-pi/2, pi/2) for a usual
    bicycle: lam = atan2(d2, d1 + d3) + asin((rf - rr) / hypot(d1 + d3, d2)) (the sine
    clipped to [-1, 1], so that a geometry that does not close gives a number for the
    validity rules to reject)."""
    reach = v["d1"] + v["d3"]
    sine = xp.clip((v["rf"] - v["rr"]) / xp.hypot(reach, v["d2"]), -1.0, 1.0)
    return xp.arctan2(v["d2"], reach) + xp.arcsin(sine)


def _wheelbase(v: Mapping[str, Any], xp: Any) -> Any:
    lam = steer_axis_tilt(v, xp)
    return (v["d1"] + v["d3"]) * xp.cos(lam) + v["d2"] * xp.sin(lam)


def _closes(v: Mapping[str, Any], xp: Any) -> Any:
    return xp.abs(v["rf"] - v["rr"]) < xp.hypot(v["d1"] + v["d3"], v["d2"])


def _tilt_inside(v: Mapping[str, Any], xp: Any) -> Any:
    return xp.abs(steer_axis_tilt(v, xp)) < math.pi / 2


_GEOMETRY = (
    Condition(
        ("rr", "rf", "d1", "d2", "d3"), "must let both wheels touch the ground: |rf - rr| < |(d1 + d3, d2)|", _closes
    ),
    Condition(("d1", "d2", "d3"), "must give a steer axis tilt -pi/2 < lam < pi/2", _tilt_inside),
    Condition(("d1", "d2", "d3"), "must give a positive wheelbase", lambda v, xp: _wheelbase(v, xp) > 0),
)
_INERTIAS: dict[str, tuple[str | float, ...]] = {
    "the rear frame (ic11, ic22, ic33, ic31)": ("ic11", "ic22", "ic33", 0.0, "ic31", 0.0),
    "the rear wheel (id11, id22)": ("id11", "id22", "id11", 0.0, 0.0, 0.0),
    "the front frame (ie11, ie22, ie33, ie31)": ("ie11", "ie22", "ie33", 0.0, "ie31", 0.0),
    "the front wheel (if11, if22)": ("if11", "if22", "if11", 0.0, 0.0, 0.0),
}
_POSITIVE = ("rr", "rf", "mc", "md", "me", "mf", "g")

MOORE2012_VALIDITY = Validity(positive=_POSITIVE, intervals={}, inertias=_INERTIAS, joint=_GEOMETRY)
"""The rules of `Moore2012` (`validity.py`): the geometry closes with |lam| < pi/2 and w > 0."""

RIDER_LEAN_VALIDITY = Validity(
    positive=(*_POSITIVE, "mg"),
    intervals={},
    inertias=_INERTIAS | {"the upper body (ig11, ig22, ig33, ig31)": ("ig11", "ig22", "ig33", 0.0, "ig31", 0.0)},
    joint=_GEOMETRY,
    nonnegative=("k9", "c9"),
)
"""The rules of `MooreRiderLean2012`: those of `Moore2012`, the upper body's, k9, c9 >= 0."""


@dataclasses.dataclass(frozen=True, repr=False)
class _Whipple2012(ParameterSet):
    """The fields both of Moore's sets share (module docstring); never built on its own."""

    rr: Value
    rf: Value
    d1: Value
    d2: Value
    d3: Value
    l1: Value
    l2: Value
    l3: Value
    l4: Value
    mc: Value
    md: Value
    me: Value
    mf: Value
    ic11: Value
    ic22: Value
    ic33: Value
    ic31: Value
    id11: Value
    id22: Value
    ie11: Value
    ie22: Value
    ie33: Value
    ie31: Value
    if11: Value
    if22: Value
    g: Value


@parameter_set
class Moore2012(_Whipple2012):
    """The 26 parameters of Moore's (2012) Whipple-Carvallo bicycle (module docstring), names
    as BicycleParameters' `Moore2012ParameterSet` (whose speed `v` is not a parameter here).
    `moore2012_to_benchmark` converts exactly; `load` reads its YAML files as a `Benchmark`.
    """

    units = {name: unit for name, (unit, _) in _WHIPPLE.items()}
    descriptions = {name: text for name, (_, text) in _WHIPPLE.items()}
    validity = MOORE2012_VALIDITY


@parameter_set
class MooreRiderLean2012(_Whipple2012):
    """The 36 parameters of Moore's (2012) bicycle with a leaning rider (module docstring),
    names as BicycleParameters' `MooreRiderLean2012ParameterSet`: those of `Moore2012` (C
    the rear frame with the lower body) and d4, l5, l6, mg, ig11, ig22, ig33, ig31, k9, c9.
    `rider_lean_to_bicycle` gives the composed `Bicycle` (base and `LeaningRider`).
    """

    d4: Value
    l5: Value
    l6: Value
    mg: Value
    ig11: Value
    ig22: Value
    ig33: Value
    ig31: Value
    k9: Value
    c9: Value

    units = {name: unit for name, (unit, _) in (_WHIPPLE | _LEAN).items()}
    descriptions = {name: text for name, (_, text) in (_WHIPPLE | _LEAN).items()}
    validity = RIDER_LEAN_VALIDITY


assert Moore2012.names() == tuple(_WHIPPLE) and MooreRiderLean2012.names() == (*_WHIPPLE, *_LEAN)


MOORE2012_TIED = {
    **{name: lambda v: 0.0 for name in ("ic12", "ic23", "ie12", "ie23")},
    "id33": lambda v: v["id11"],
    "if33": lambda v: v["if11"],
}
"""Entries BicycleParameters' files also give, which follow from the others (lateral
symmetry: no c2 products; axisymmetric wheels)."""


def check_tied(values: Mapping[str, float], where: str) -> None:
    """Raise naming the entries of `MOORE2012_TIED` in `values` that disagree with the others."""
    scale = 1e-12 * values["id11"]
    bad = [n for n, rule in MOORE2012_TIED.items() if n in values and abs(values[n] - rule(values)) > scale]
    if bad:
        raise InvalidParameterError(
            f"{where}: {', '.join(bad)} must follow from the others (no products with c2: ic12 = ic23 = ie12 = "
            "ie23 = 0; axisymmetric wheels: id33 = id11, if33 = if11)"
        )


def _tilted(lam: Any, xx: Any, yy: Any, zz: Any, xz: Any, *, back: bool) -> tuple[Array, ...]:
    """(11, 22, 33, 31) of a symmetric tensor turned from Meijaard's axes into the c axes
    (R I R^T with R = y_rot(lam), rows c1 = (cos, 0, -sin), c3 = (sin, 0, cos)), or back."""
    c, s = jnp.cos(lam), jnp.sin(lam)
    s = -s if back else s
    return (
        c * c * xx - 2 * c * s * xz + s * s * zz,
        jnp.asarray(yy, jnp.float64) + 0.0 * c,
        s * s * xx + 2 * c * s * xz + c * c * zz,
        c * s * (xx - zz) + (c * c - s * s) * xz,
    )


def moore2012_to_benchmark(p: Moore2012 | MooreRiderLean2012) -> Benchmark:
    """The benchmark bicycle of a Moore (2012) parameter set (module docstring), exact and
    traceable. For a `MooreRiderLean2012` set it is the base of `rider_lean_to_bicycle`: the
    rear frame with the lower body only."""
    v = {n: jnp.asarray(getattr(p, n), jnp.float64) for n in Moore2012.names()}
    lam = steer_axis_tilt(v, jnp)
    c, s = jnp.cos(lam), jnp.sin(lam)
    w = (v["d1"] + v["d3"]) * c + v["d2"] * s
    IBxx, IByy, IBzz, IBxz = _tilted(lam, v["ic11"], v["ic22"], v["ic33"], v["ic31"], back=True)
    IHxx, IHyy, IHzz, IHxz = _tilted(lam, v["ie11"], v["ie22"], v["ie33"], v["ie31"], back=True)
    with lenient_triangle_inequality():  # rotations keep the principal moments: p was accepted
        return _benchmark(v, lam, w, (IBxx, IByy, IBzz, IBxz), (IHxx, IHyy, IHzz, IHxz))


def _benchmark(v: dict[str, Array], lam: Array, w: Array, IB: tuple[Array, ...], IH: tuple[Array, ...]) -> Benchmark:
    c, s = jnp.cos(lam), jnp.sin(lam)
    IBxx, IByy, IBzz, IBxz = IB
    IHxx, IHyy, IHzz, IHxz = IH
    return Benchmark(
        w=w, c=v["rf"] * jnp.tan(lam) - v["d3"] / c, lam=lam, g=v["g"],
        rR=v["rr"], mR=v["md"], IRxx=v["id11"], IRyy=v["id22"],
        xB=v["l1"] * c + v["l2"] * s, zB=-v["rr"] - v["l1"] * s + v["l2"] * c, mB=v["mc"],
        IBxx=IBxx, IByy=IByy, IBzz=IBzz, IBxz=IBxz,
        xH=w + v["l3"] * c + v["l4"] * s, zH=-v["rf"] - v["l3"] * s + v["l4"] * c, mH=v["me"],
        IHxx=IHxx, IHyy=IHyy, IHzz=IHzz, IHxz=IHxz,
        rF=v["rf"], mF=v["mf"], IFxx=v["if11"], IFyy=v["if22"],
    )  # fmt: skip


def _moore_values(bike: Benchmark | Multibody) -> dict[str, Any]:
    b = as_benchmark(bike)
    c, s = jnp.cos(b.lam), jnp.sin(b.lam)
    d1 = c * (b.c + b.w - b.rR * jnp.tan(b.lam))
    d3 = -c * (b.c - b.rF * jnp.tan(b.lam))
    l4 = (b.zH + b.rF) * c + (b.xH - b.w) * s
    ic11, ic22, ic33, ic31 = _tilted(b.lam, b.IBxx, b.IByy, b.IBzz, b.IBxz, back=False)
    ie11, ie22, ie33, ie31 = _tilted(b.lam, b.IHxx, b.IHyy, b.IHzz, b.IHxz, back=False)
    return dict(
        rr=b.rR, rf=b.rF, d1=d1, d2=(b.rR + (d1 + d3) * s - b.rF) / c, d3=d3,
        l1=b.xB * c - (b.zB + b.rR) * s, l2=b.xB * s + (b.zB + b.rR) * c,
        l3=(b.xH - b.w - l4 * s) / c, l4=l4,
        mc=b.mB, md=b.mR, me=b.mH, mf=b.mF,
        ic11=ic11, ic22=ic22, ic33=ic33, ic31=ic31, id11=b.IRxx, id22=b.IRyy,
        ie11=ie11, ie22=ie22, ie33=ie33, ie31=ie31, if11=b.IFxx, if22=b.IFyy, g=b.g,
    )  # fmt: skip


def benchmark_to_moore2012(bike: Benchmark | Multibody) -> Moore2012:
    """The Moore (2012) parameters of a benchmark bicycle, as `dtk.bicycle.benchmark_to_moore`
    computes them (the inverse of `moore2012_to_benchmark`)."""
    with lenient_triangle_inequality():  # as in moore2012_to_benchmark
        return Moore2012(**_moore_values(bike))


def rider_lean_to_bicycle(p: MooreRiderLean2012) -> Bicycle:
    """`Bicycle(base, rider=LeaningRider(...))` of a leaning-rider set: the base from the
    rear frame with the lower body (`moore2012_to_benchmark`), the upper body on its lean
    axis at z = d4 - rr, its mass centre at (l5, d4 - rr + l6) (Meijaard's axes)."""
    if not isinstance(p, MooreRiderLean2012):
        raise InvalidParameterError(f"rider_lean_to_bicycle: expected a MooreRiderLean2012, got {type(p).__name__}")
    axis_z = jnp.asarray(p.d4, jnp.float64) - p.rr
    rider = LeaningRider(
        mass=p.mg, x=p.l5, z=axis_z + p.l6, Ixx=p.ig11, Iyy=p.ig22, Izz=p.ig33, Ixz=p.ig31,
        axis_z=axis_z, stiffness=p.k9, damping=p.c9,
    )  # fmt: skip
    return Bicycle(moore2012_to_benchmark(p), rider=rider)


def rider_lean_from_bicycle(bike: Bicycle) -> MooreRiderLean2012:
    """The `MooreRiderLean2012` set of a bicycle with a `LeaningRider` (the inverse of
    `rider_lean_to_bicycle`). For a benchmark bicycle whose rear frame holds the whole
    rider, first take the upper body out: `rider_lean_from_bicycle(split_rider(bench, upper))`."""
    rider = bike.rider if isinstance(bike, Bicycle) else None
    if not isinstance(rider, LeaningRider):
        raise InvalidParameterError("rider_lean_from_bicycle: expected a Bicycle with a LeaningRider in its rider slot")
    values = _moore_values(bike.base)
    d4 = jnp.asarray(rider.axis_z, jnp.float64) + values["rr"]
    lean = dict(
        d4=d4, l5=rider.x, l6=rider.z - rider.axis_z, mg=rider.mass,
        ig11=rider.Ixx, ig22=rider.Iyy, ig33=rider.Izz, ig31=rider.Ixz, k9=rider.stiffness, c9=rider.damping,
    )  # fmt: skip
    with lenient_triangle_inequality():  # as in moore2012_to_benchmark
        return MooreRiderLean2012(**values, **lean)
