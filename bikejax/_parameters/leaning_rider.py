"""A leaning upper body (Moore 2012, PhD thesis, UC Davis, "Leaning rider extension"): a part
for the `rider` slot of a `Bicycle`.

The rider is split in two. The lower body (legs, hips) stays fixed to the rear frame and is
part of the base's rear frame B; the upper body (torso, arms, head) is a rigid body G on a
revolute joint whose axis is fixed in the rear frame, parallel to its roll axis (horizontal
and along x in the upright reference configuration) at `axis_z`. The lean angle theta
[rad] is G's rotation relative to the rear frame about that axis, positive to the right like
the roll (Meijaard's axes: x forward, y right, z down). A passive torque
`-stiffness theta - damping theta'` and the rider's lean torque T_theta act on G and,
reversed, on the rear frame. de Lorenzo's estimates, as Moore cites them, are the defaults:
128 N m/rad and 50 N m s/rad.

Mass split: the whole bicycle is the base plus G, so the rigid-rider benchmark bicycle
(`rigid_rider`) has the rear frame B + G (masses add, mass centres mass-weighted, central
inertias by the parallel-axis theorem), and `split_rider` is the inverse: a benchmark bicycle
whose rear frame holds the whole rider, less an upper body.

The linear model (`LeaningRider.linear_terms`, derivation in `docs/rider.md`): locking
theta = 0 gives the rigid-rider bicycle, so the (roll, steer) block is the base's plus G's
terms as a body of the rear frame; the lean row and column are the same terms taken about
the lean axis instead of the ground line.
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
from jaxtyping import Array

from .benchmark import Benchmark
from .composed import Bicycle, base_of
from .multibody import Multibody, as_benchmark
from .parameter_set import ParameterSet, Value, parameter_set
from .validity import Validity, lenient_triangle_inequality

__all__ = ["DE_LORENZO", "LeaningRider", "rigid_rider", "split_rider"]

DE_LORENZO = (128.0, 50.0)
"""de Lorenzo's passive lean stiffness [N m/rad] and damping [N m s/rad], as Moore 2012 cites them."""

_FIELDS: dict[str, tuple[str, str]] = {
    "mass": ("kg", "upper body (torso, arms, head) mass"),
    "x": ("m", "x of the upper body mass centre in the reference configuration (Meijaard's axes)"),
    "z": ("m", "z of the upper body mass centre (negative: above the ground)"),
    "Ixx": ("kg m^2", "upper body moment of inertia about x through its mass centre"),
    "Iyy": ("kg m^2", "upper body moment of inertia about y"),
    "Izz": ("kg m^2", "upper body moment of inertia about z"),
    "Ixz": ("kg m^2", "upper body product of inertia xz (the sign of the benchmark's IBxz)"),
    "axis_z": ("m", "z of the lean axis, a line parallel to x (negative: above the ground)"),
    "stiffness": ("N m/rad", "passive lean stiffness"),
    "damping": ("N m s/rad", "passive lean damping"),
}

VALIDITY = Validity(
    positive=("mass",),
    intervals={},
    inertias={"the upper body (Ixx, Iyy, Izz, Ixz)": ("Ixx", "Iyy", "Izz", 0.0, "Ixz", 0.0)},
    nonnegative=("stiffness", "damping"),
)
"""The leaning rider's validity rules (`validity.py`)."""


@parameter_set
class LeaningRider(ParameterSet):
    """The rider's upper body on a lean joint (module docstring), for `Bicycle(base, rider=...)`.

        bike = Bicycle(lower, rider=LeaningRider(mass=48.8, x=0.23, z=-1.28, Ixx=2.04, Iyy=1.69,
                                                 Izz=1.10, Ixz=0.002, axis_z=-1.01))

    The base's rear frame then holds the frame and the lower body only. The linear model
    gains the lean coordinate and the lean torque input (`linear_system`: q = (roll,
    steer, lean), u = (roll, steer, lean torque)). Mass centre, inertia and axis are in
    Meijaard's axes at the reference configuration, origin at the rear contact.
    """

    mass: Value
    x: Value
    z: Value
    Ixx: Value
    Iyy: Value
    Izz: Value
    Ixz: Value
    axis_z: Value
    stiffness: Value = DE_LORENZO[0]
    damping: Value = DE_LORENZO[1]

    slot = "rider"
    modes = ("lean", "lean")  # the eigenvalues the lean coordinate adds (`mode_labels`)
    units = {name: unit for name, (unit, _) in _FIELDS.items()}
    descriptions = {name: text for name, (_, text) in _FIELDS.items()}
    validity = VALIDITY

    def linear_terms(self, system: Any, bicycle: Bicycle) -> Any:
        """`system` (a `LinearSystem`, n coordinates) with the upper body added: its terms as a
        rear-frame body in the roll and steer rows and columns, a lean coordinate appended
        (index n) with the stiffness in K and the damping in C0, and the lean torque input
        appended (F gains a unit entry). Exact, traceable, batched like the parameters."""
        b = as_benchmark(base_of(bicycle))
        cos, sin = jnp.cos(b.lam), jnp.sin(b.lam)
        mu, cw = b.c / b.w * cos, cos / b.w  # yaw rate per steer rate and per v * steer
        values = (self.mass, self.x, self.z, self.Ixx, self.Ixz, self.Izz)
        m, x, z, Ixx, Ixz, Izz = (jnp.asarray(a, jnp.float64) for a in values)
        d = z - self.axis_z  # mass centre below the lean axis
        rolling_xz, leaning_xz = Ixz - m * x * z, Ixz - m * x * d  # products about the roll and lean axes
        yaw_zz = Izz + m * x * x
        zero = jnp.zeros_like(m * d * mu)
        M = _matrix(
            (Ixx + m * z * z, mu * rolling_xz, Ixx + m * z * d),
            (mu * rolling_xz, mu * mu * yaw_zz, mu * leaning_xz),
            (Ixx + m * z * d, mu * leaning_xz, Ixx + m * d * d),
        )
        C1 = _matrix(
            (zero, rolling_xz * cw - mu * m * z, zero),
            (zero, mu * (mu * m * x + yaw_zz * cw), zero),
            (zero, leaning_xz * cw - mu * m * d, zero),
        )
        K0 = _matrix((m * z, -mu * m * x, m * d), (-mu * m * x, -mu * m * x * sin, zero), (m * d, zero, m * d))
        K2 = _matrix((zero, -m * z * cw, zero), (zero, mu * m * x * cw, zero), (zero, -m * d * cw, zero))
        k, c = (jnp.asarray(a, jnp.float64) for a in (self.stiffness, self.damping))
        K = _matrix((zero, zero, zero), (zero, zero, zero), (zero, zero, k + zero))
        C0 = _matrix((zero, zero, zero), (zero, zero, zero), (zero, zero, c + zero))
        n = system.M.shape[-1]
        added = {"M": M, "C0": C0, "C1": C1, "K": K, "K0": K0, "K2": K2}
        new = {name: _grow(getattr(system, name)) + _embed(added[name], n) for name in added}
        F = _grow(system.F)
        return system._replace(F=F.at[..., n, F.shape[-1] - 1].set(1.0), **new)


def _matrix(*rows: tuple[Any, ...]) -> Array:
    """A (..., 3, 3) matrix from rows of broadcastable entries."""
    entries = jnp.broadcast_arrays(*(jnp.asarray(e, jnp.float64) for row in rows for e in row))
    return jnp.stack([jnp.stack(entries[3 * i : 3 * i + 3], -1) for i in range(3)], -2)


def _grow(matrix: Array) -> Array:
    """`matrix` (..., n, m) with a zero row and column appended."""
    return jnp.pad(matrix, [(0, 0)] * (matrix.ndim - 2) + [(0, 1), (0, 1)])


def _embed(terms: Array, n: int) -> Array:
    """The 3x3 `terms` in rows and columns (roll, steer, n) of an (n+1)-square matrix."""
    index = jnp.array([0, 1, n])
    full = jnp.zeros((*terms.shape[:-2], n + 1, n + 1), jnp.float64)
    return full.at[..., index[:, None], index[None, :]].set(terms)


def _combine(b: Benchmark, rider: LeaningRider, sign: float) -> dict[str, Any]:
    """The rear frame's (mB, xB, zB, IBxx, IByy, IBzz, IBxz) with the upper body added
    (sign 1) or taken away (sign -1): masses add, mass centres mass-weighted, central
    inertias moved to the new mass centre (parallel axes)."""
    m = sign * jnp.asarray(rider.mass, jnp.float64)
    mB = b.mB + m
    xB, zB = (b.mB * b.xB + m * rider.x) / mB, (b.mB * b.zB + m * rider.z) / mB
    values: dict[str, Any] = {"mB": mB, "xB": xB, "zB": zB}
    own = {"IBxx": rider.Ixx, "IByy": rider.Iyy, "IBzz": rider.Izz, "IBxz": rider.Ixz}
    for name, shift in {
        "IBxx": lambda dx, dz: dz * dz,
        "IByy": lambda dx, dz: dx * dx + dz * dz,
        "IBzz": lambda dx, dz: dx * dx,
        "IBxz": lambda dx, dz: -dx * dz,
    }.items():
        moved = getattr(b, name) + b.mB * shift(b.xB - xB, b.zB - zB) + m * shift(rider.x - xB, rider.z - zB)
        values[name] = moved + sign * own[name]
    return values


def rigid_rider(bicycle: Bicycle) -> Benchmark:
    """The benchmark bicycle of `bicycle` with its leaning rider locked upright (the upper
    body lumped into the rear frame; module docstring). Its Whipple model is the (roll,
    steer) block of the leaning-rider model."""
    rider = bicycle.rider
    if not isinstance(rider, LeaningRider):
        raise TypeError(f"rigid_rider: expected a Bicycle with a LeaningRider, got rider={type(rider).__name__}")
    b = as_benchmark(bicycle.base)
    with lenient_triangle_inequality():  # a sum of accepted bodies
        return b.replace(**_combine(b, rider, 1.0))


def split_rider(bench: Benchmark | Multibody, rider: LeaningRider) -> Bicycle:
    """`Bicycle(lower, rider=rider)` from a benchmark bicycle whose rear frame holds the whole
    rider: `lower` has the upper body taken out of its rear frame (the inverse of
    `rigid_rider`). Raises `InvalidParameterError` if what remains is not a body (mass or
    inertia not positive)."""
    b = as_benchmark(bench)
    return Bicycle(b.replace(**_combine(b, rider, -1.0)), rider=rider)
