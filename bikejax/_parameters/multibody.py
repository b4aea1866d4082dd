"""Pappalardo et al.'s 47-parameter multibody description of the Whipple-Carvallo bicycle.

Axes (Pappalardo et al. 2021, Section 2): global X forward, Y to the left, Z up, origin at the rear contact
point in the upright reference configuration. This is Meijaard's frame rotated by pi about
X (x_M = X, y_M = -Y, z_M = -Z).

Geometry (Pappalardo et al. 2021, Eqs. 11-14): rear axle B = (0, 0, R_r); C = B + L_r (cos beta, 0, sin beta)
is the point of the steer axis reached from B along the "rear frame line" at angle beta;
D = C + L_f s with s = (sin eps, 0, -cos eps) the steer axis pointing down; the front axle
E = D + H_f (cos eps, 0, sin eps) = (W_b, 0, R_f) (Pappalardo et al.'s Eq. 12 prints the last step
as a Y offset, a typo). The trail is T_b = R_f tan(eps) - H_f / cos(eps) (Eq. 14), so
H_f = R_f sin(eps) - T_b cos(eps) is the perpendicular fork offset.

Body axes in the reference configuration (Pappalardo et al. 2021, Table 1): `A0_i = Rx(pi/2) Rz(alpha_i)`
with alpha = (0, beta, eps - pi/2, 0): x_i forward (body 2: along B->C; body 3: down the
steer axis), y_i up in the body's plane, z_i to the right along the axles. Inertia tensors
`I_..i` are about the mass centre in these axes, which is what Pappalardo et al.'s Tables 3-4 list
(its Eq. 46 states only the rotation by 3 pi / 2 about X and omits the rotation by alpha_i
about z_i, which its tables nevertheless contain).

Choice of beta: `to_multibody` uses beta = eps as Pappalardo et al. 2021 does (Table 3: beta = eps =
0.3142 rad). Then B->C is perpendicular to the steer axis (C is the foot of the
perpendicular from the rear axle onto the steer axis), cos(beta - eps) = 1 in Eq. 13 and the
steer axis is the body-2 y axis. Any beta with cos(beta - eps) > 0 describes the same
bicycle (C only slides along the steer axis); only the body-2 axes of the inertia change.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from .._core.rotations import rot_z
from .benchmark import Benchmark
from .parameter_set import ParameterSet, Value, parameter_set
from .validity import Condition, InvalidParameterError, Validity, lenient_triangle_inequality

__all__ = ["Multibody", "as_benchmark", "as_multibody", "multibody_geometry", "to_benchmark", "to_multibody"]

_BODIES = {1: "rear wheel", 2: "rear frame (with rider)", 3: "front frame (fork, handlebar)", 4: "front wheel"}

_FIELDS: dict[str, tuple[str, str]] = {
    "R_r": ("m", "rear wheel radius"),
    "R_f": ("m", "front wheel radius"),
    "W_b": ("m", "wheelbase"),
    "H_f": ("m", "fork offset: distance from the steer axis to the front axle, positive forward"),
    "beta": ("rad", "rear frame angle: B->C above horizontal (Pappalardo et al. 2021, Fig. 2)"),
    "epsilon": ("rad", "caster angle: steer axis from vertical (Meijaard's lam)"),
}
for _i, _body in _BODIES.items():
    _FIELDS |= {
        f"x_G{_i}": ("m", f"{_body} mass centre X in the reference configuration (forward)"),
        f"y_G{_i}": ("m", f"{_body} mass centre Y in the reference configuration (left)"),
        f"z_G{_i}": ("m", f"{_body} mass centre Z in the reference configuration (up)"),
        f"m_{_i}": ("kg", f"{_body} mass"),
        f"I_xx{_i}": ("kg m^2", f"{_body} inertia tensor xx entry, body axes, about the mass centre"),
        f"I_yy{_i}": ("kg m^2", f"{_body} inertia tensor yy entry"),
        f"I_zz{_i}": ("kg m^2", f"{_body} inertia tensor zz entry (z: along the axles)"),
        f"I_xy{_i}": ("kg m^2", f"{_body} inertia tensor xy entry (tensor entry, -sum m x y)"),
        f"I_xz{_i}": ("kg m^2", f"{_body} inertia tensor xz entry"),
        f"I_yz{_i}": ("kg m^2", f"{_body} inertia tensor yz entry"),
    }
_FIELDS["g"] = ("m/s^2", "gravitational acceleration (along -Z)")

# Meijaard axes from Pappalardo et al.'s global axes and back (a rotation by pi about X).
_FLIP = np.diag([1.0, -1.0, -1.0])
# Rx(pi/2) without rounding: body y up, body z to the right (global -Y).
_UPRIGHT = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


VALIDITY = Validity(
    positive=("R_r", "R_f", "W_b", "m_1", "m_2", "m_3", "m_4", "g"),
    intervals={"epsilon": (-math.pi / 2, math.pi / 2, "caster angle: the steer axis short of horizontal")},
    # Eq. 13 solves for L_r, L_f with determinant cos(beta - epsilon): the geometry closes
    # for any lengths. Neither sign is required: L_f's sign depends on the choice of beta
    # (C slides along the steer axis), and L_r <= 0 (the steer axis passing behind the rear
    # axle) is still a rigid frame; the model uses the points, never the lengths.
    joint=(
        Condition(
            ("beta", "epsilon"),
            "must satisfy cos(beta - epsilon) > 0 (the rear frame line crosses the steer axis)",
            lambda v, xp: xp.cos(v["beta"] - v["epsilon"]) > 0,
        ),
    ),
    tied={
        "x_G1": (0.0, "put the rear wheel mass centre at its axle (0, 0, R_r)"),
        "y_G1": (0.0, "put the rear wheel mass centre at its axle (0, 0, R_r)"),
        "z_G1": ("R_r", "put the rear wheel mass centre at its axle (0, 0, R_r)"),
        "x_G4": ("W_b", "put the front wheel mass centre at its axle (W_b, 0, R_f)"),
        "y_G4": (0.0, "put the front wheel mass centre at its axle (W_b, 0, R_f)"),
        "z_G4": ("R_f", "put the front wheel mass centre at its axle (W_b, 0, R_f)"),
    },
    tie_scale=("R_r", "W_b"),
    inertias={
        f"the {body} (I_xx{i}, I_xy{i}, I_xz{i}, I_yy{i}, I_yz{i}, I_zz{i})": tuple(
            f"I_{a}{i}" for a in ("xx", "yy", "zz", "xy", "xz", "yz")
        )
        for i, body in _BODIES.items()
    },
)
"""The multibody bicycle's validity rules (`validity.py`)."""


@parameter_set
class Multibody(ParameterSet):
    """The 47 parameters of Pappalardo et al.'s multibody bicycle (Eqs. 11, 29-30 and g).

    Six geometric parameters `R_r R_f W_b H_f beta epsilon`, then for each body i = 1..4
    (rear wheel, rear frame with rider, front frame, front wheel) the mass-centre position
    `x_Gi y_Gi z_Gi` in the reference configuration (global axes X forward, Y left, Z up;
    Pappalardo et al.'s Table 3 rows R_i), the mass `m_i` and the inertia tensor entries
    `I_xxi ... I_yzi` about the mass centre in body axes (see the module docstring), then
    `g`. Every field is a float or an array (a batch); construct by keyword or with
    `to_multibody(benchmark)`.

    Validation (`VALIDITY`; concrete values only, `valid()` flags traced ones): finite;
    radii, W_b, masses and g > 0; |epsilon| < pi/2; cos(beta - epsilon) > 0 (then the
    geometry closes, with L_r and L_f of either sign: see `VALIDITY`); the wheel mass
    centres at their axles (0, 0, R_r) and (W_b, 0, R_f); each inertia tensor positive
    definite and obeying the triangle inequality. Every valid `Benchmark` converts.
    """

    R_r: Value
    R_f: Value
    W_b: Value
    H_f: Value
    beta: Value
    epsilon: Value
    x_G1: Value
    y_G1: Value
    z_G1: Value
    m_1: Value
    I_xx1: Value
    I_yy1: Value
    I_zz1: Value
    I_xy1: Value
    I_xz1: Value
    I_yz1: Value
    x_G2: Value
    y_G2: Value
    z_G2: Value
    m_2: Value
    I_xx2: Value
    I_yy2: Value
    I_zz2: Value
    I_xy2: Value
    I_xz2: Value
    I_yz2: Value
    x_G3: Value
    y_G3: Value
    z_G3: Value
    m_3: Value
    I_xx3: Value
    I_yy3: Value
    I_zz3: Value
    I_xy3: Value
    I_xz3: Value
    I_yz3: Value
    x_G4: Value
    y_G4: Value
    z_G4: Value
    m_4: Value
    I_xx4: Value
    I_yy4: Value
    I_zz4: Value
    I_xy4: Value
    I_xz4: Value
    I_yz4: Value
    g: Value

    units = {name: unit for name, (unit, _) in _FIELDS.items()}
    descriptions = {name: text for name, (_, text) in _FIELDS.items()}
    validity = VALIDITY


assert Multibody.names() == tuple(_FIELDS), "field order must match the documentation table"


def frame_lengths(R_r, R_f, W_b, H_f, beta, epsilon) -> tuple[Array, Array]:
    """L_r and L_f of Pappalardo et al. 2021, Eq. 13 [m]."""
    dx = W_b - H_f * jnp.cos(epsilon)
    dz = R_f - R_r - H_f * jnp.sin(epsilon)
    den = jnp.cos(beta - epsilon)
    return (jnp.cos(epsilon) * dx + jnp.sin(epsilon) * dz) / den, (jnp.sin(beta) * dx - jnp.cos(beta) * dz) / den


def reference_orientations(beta: ArrayLike, epsilon: ArrayLike) -> Array:
    """The four body attitudes A0_i = Rx(pi/2) Rz(alpha_i), alpha = (0, beta, eps - pi/2, 0),
    of the reference configuration (columns: body axes in global axes), shape (..., 4, 3, 3)."""
    beta, epsilon = jnp.broadcast_arrays(jnp.asarray(beta, jnp.float64), jnp.asarray(epsilon, jnp.float64))
    zero = jnp.zeros_like(beta)
    return jnp.stack([_UPRIGHT @ rot_z(a) for a in (zero, beta, epsilon - math.pi / 2, zero)], -3)


def _stack_vectors(rows: list[list[Any]]) -> Array:
    """(..., len(rows), len(row)) array from nested lists of broadcastable scalars."""
    flat = jnp.broadcast_arrays(*(jnp.asarray(x, jnp.float64) for row in rows for x in row))
    return jnp.stack(flat, -1).reshape(*flat[0].shape, len(rows), len(rows[0]))


def inertia_tensors(mb: Multibody) -> Array:
    """The four inertia tensors (body axes, about the mass centres), shape (..., 4, 3, 3)."""
    d = mb.to_dict()
    pairs = ("xx", "xy", "xz", "xy", "yy", "yz", "xz", "yz", "zz")
    stacked = _stack_vectors([[d[f"I_{a}{i}"] for a in pairs] for i in range(1, 5)])
    return stacked.reshape(*stacked.shape[:-2], 4, 3, 3)


def mass_centres(mb: Multibody) -> Array:
    """Reference mass-centre positions (global axes), shape (..., 4, 3)."""
    d = mb.to_dict()
    return _stack_vectors([[d[f"{c}_G{i}"] for c in "xyz"] for i in range(1, 5)])


def joint_points(mb: Multibody) -> tuple[Array, Array, Array]:
    """Reference positions [m] of the rear axle B, the head point C (where the steer axis
    meets the rear frame's B-C line) and the front axle E (Pappalardo et al. 2021, Table 1)."""
    axes = reference_orientations(mb.beta, mb.epsilon)
    L_r, _ = frame_lengths(mb.R_r, mb.R_f, mb.W_b, mb.H_f, mb.beta, mb.epsilon)
    b = jnp.stack([0.0, 0.0, jnp.asarray(mb.R_r, jnp.float64)])
    return b, b + L_r * axes[1][:, 0], jnp.stack([jnp.asarray(mb.W_b, jnp.float64), 0.0, mb.R_f])


def _trail(mb: Multibody) -> Array:
    """The trail T_b = R_f tan(eps) - H_f / cos(eps) [m] (Pappalardo et al. 2021, Eq. 14)."""
    return jnp.tan(mb.epsilon) * mb.R_f - mb.H_f / jnp.cos(mb.epsilon)


def multibody_geometry(mb: Multibody) -> dict[str, Array]:
    """Derived geometry [m] (Pappalardo et al. 2021, Eqs. 13-18): T_b, L_r, a_r, b_r, c_r, L_f, a_f, b_f, c_f, H_f.

    a_r, b_r: distances along B->C from B to the projection of the rear frame mass centre
    and from there to C; c_r: its signed distance from the line B-C, positive along body-2
    y (up; Pappalardo et al.'s Eq. 16 gives the unsigned norm). a_f, b_f, c_f likewise for the front
    frame along C->D (down the steer axis), c_f positive forward (body-3 y).
    """
    L_r, L_f = frame_lengths(mb.R_r, mb.R_f, mb.W_b, mb.H_f, mb.beta, mb.epsilon)
    axes = reference_orientations(mb.beta, mb.epsilon)
    centres = mass_centres(mb)
    rear_axle = _stack_vectors([[0.0, 0.0, mb.R_r]])[..., 0, :]
    head = rear_axle + L_r[..., None] * axes[..., 1, :, 0]
    rear = jnp.einsum("...ji,...j->...i", axes[..., 1, :, :], centres[..., 1, :] - rear_axle)
    front = jnp.einsum("...ji,...j->...i", axes[..., 2, :, :], centres[..., 2, :] - head)
    return {
        "T_b": _trail(mb),
        "L_r": L_r,
        "a_r": rear[..., 0],
        "b_r": L_r - rear[..., 0],
        "c_r": rear[..., 1],
        "L_f": L_f,
        "a_f": front[..., 0],
        "b_f": L_f - front[..., 0],
        "c_f": front[..., 1],
        "H_f": jnp.asarray(mb.H_f, dtype=jnp.float64),
    }


def benchmark_inertias(bench: Benchmark) -> Array:
    """Meijaard's four inertia tensors (Meijaard axes), shape (..., 4, 3, 3)."""
    b = bench
    rows = [
        [b.IRxx, 0, 0, 0, b.IRyy, 0, 0, 0, b.IRxx],
        [b.IBxx, 0, b.IBxz, 0, b.IByy, 0, b.IBxz, 0, b.IBzz],
        [b.IHxx, 0, b.IHxz, 0, b.IHyy, 0, b.IHxz, 0, b.IHzz],
        [b.IFxx, 0, 0, 0, b.IFyy, 0, 0, 0, b.IFxx],
    ]
    stacked = _stack_vectors(rows)
    return stacked.reshape(*stacked.shape[:-2], 4, 3, 3)


@jax.jit
def _multibody_values(bench: Benchmark, beta: Array) -> list[Array]:
    """The 47 values of `to_multibody` in `Multibody.names()` order (one compiled program,
    not a hundred eager operations: a fresh process converts in one small compile)."""
    b = bench
    epsilon = jnp.asarray(b.lam, dtype=jnp.float64)
    frames = jnp.asarray(_FLIP) @ reference_orientations(beta, epsilon)
    tensors = jnp.swapaxes(frames, -1, -2) @ benchmark_inertias(b) @ frames
    values: dict[str, Any] = {
        "R_r": b.rR, "R_f": b.rF, "W_b": b.w, "H_f": b.rF * jnp.sin(epsilon) - b.c * jnp.cos(epsilon),
        "beta": beta, "epsilon": epsilon,
    }  # fmt: skip
    positions = [(0.0, 0.0, b.rR), (b.xB, 0.0, -b.zB), (b.xH, 0.0, -b.zH), (b.w, 0.0, b.rF)]
    masses = (b.mR, b.mB, b.mH, b.mF)
    entries = {"xx": (0, 0), "yy": (1, 1), "zz": (2, 2), "xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}
    for i in range(4):
        values |= dict(zip((f"x_G{i + 1}", f"y_G{i + 1}", f"z_G{i + 1}"), positions[i]))
        values[f"m_{i + 1}"] = masses[i]
        values |= {f"I_{name}{i + 1}": tensors[..., i, r, c] for name, (r, c) in entries.items()}
    values["g"] = b.g
    return jnp.broadcast_arrays(*(jnp.asarray(values[n], dtype=jnp.float64) for n in Multibody.names()))


def to_multibody(bench: Benchmark, *, beta: ArrayLike | None = None) -> Multibody:
    """The multibody parameters of a benchmark bicycle (Pappalardo et al. 2021, Section 3.1, Eqs. 12-18, 46-47).

    `beta` defaults to `bench.lam` (Pappalardo et al.'s choice, beta = epsilon). Mass centres are
    flipped to Z up; inertia tensors are rotated from Meijaard's axes into the body axes,
    I_i = F_i^T I_M,i F_i with F_i = diag(1, -1, -1) A0_i (Eqs. 46-47 plus the reference
    rotation alpha_i about z_i). Exact to rounding; works on batched and traced benchmarks.
    A broken inertia triangle inequality (accepted for measured data by `load(path,
    strict=False)`) warns instead of raising, since rotations keep the principal moments.
    """
    epsilon = jnp.asarray(bench.lam, dtype=jnp.float64)
    arrays = _multibody_values(bench, epsilon if beta is None else jnp.asarray(beta, dtype=jnp.float64))
    with lenient_triangle_inequality():  # rotations keep principal moments: bench was accepted
        return Multibody(**dict(zip(Multibody.names(), arrays)))


def to_benchmark(mb: Multibody) -> Benchmark:
    """The benchmark parameters of a multibody bicycle (inverse of `to_multibody`).

    Raises InvalidParameterError (concrete values only) if `mb` is not a benchmark bicycle:
    lateral mass-centre offsets y_G2, y_G3, inertia products with the lateral axis
    (I_xz, I_yz of all bodies), wheels not axisymmetric (I_xx != I_yy or I_xy != 0).
    """
    values = {n: np.asarray(x) for n, x in mb.to_dict().items() if not isinstance(x, jax.core.Tracer)}
    if len(values) == len(Multibody.names()):
        inertia = np.abs(np.stack([values[f"I_{a}{i}"] for i in range(1, 5) for a in ("xx", "yy", "zz")]))
        tol = 1e-12 * np.max(inertia, axis=0)
        bad = [n for n in ("y_G2", "y_G3") if not np.all(np.abs(values[n]) <= 1e-12 * values["W_b"])]
        bad += [
            f"I_{a}{i}" for i in range(1, 5) for a in ("xz", "yz") if not np.all(np.abs(values[f"I_{a}{i}"]) <= tol)
        ]
        for i in (1, 4):
            if not np.all(np.abs(values[f"I_xx{i}"] - values[f"I_yy{i}"]) <= tol):
                bad.append(f"I_xx{i} != I_yy{i}")
            if not np.all(np.abs(values[f"I_xy{i}"]) <= tol):
                bad.append(f"I_xy{i}")
        if bad:
            raise InvalidParameterError(f"to_benchmark: not a benchmark bicycle: {', '.join(bad)}")
    IRxx, IRyy, _, _ = _meijaard_inertia(mb, 1, 0.0)
    IBxx, IByy, IBzz, IBxz = _meijaard_inertia(mb, 2, mb.beta)
    IHxx, IHyy, IHzz, IHxz = _meijaard_inertia(mb, 3, mb.epsilon - math.pi / 2)
    IFxx, IFyy, _, _ = _meijaard_inertia(mb, 4, 0.0)
    with lenient_triangle_inequality():  # as in to_multibody: mb was accepted
        return Benchmark(
            w=mb.W_b, c=_trail(mb), lam=mb.epsilon, g=mb.g,
            rR=mb.R_r, mR=mb.m_1, IRxx=IRxx, IRyy=IRyy,
            xB=mb.x_G2, zB=-mb.z_G2, mB=mb.m_2, IBxx=IBxx, IByy=IByy, IBzz=IBzz, IBxz=IBxz,
            xH=mb.x_G3, zH=-mb.z_G3, mH=mb.m_3, IHxx=IHxx, IHyy=IHyy, IHzz=IHzz, IHxz=IHxz,
            rF=mb.R_f, mF=mb.m_4, IFxx=IFxx, IFyy=IFyy,
        )  # fmt: skip


def _meijaard_inertia(mb: Multibody, i: int, alpha: ArrayLike) -> tuple[Array, Array, Array, Array]:
    """Entries (xx, yy, zz, xz) of body i's inertia tensor in Meijaard's axes, F I F^T with
    F = diag(1, -1, -1) A0_i, whose rows are (c, -s, 0), (0, 0, 1), (-s, -c, 0) for
    c, s = cos, sin(alpha_i). Written entry by entry (not as batched 3x3 products) so that
    `to_benchmark` fuses into the critical speeds: `python benchmarks/gradients.py` times it.
    The xz, yz entries of I do not enter (`to_benchmark` requires them to be zero)."""
    Ixx, Iyy, Izz, Ixy = (getattr(mb, f"I_{a}{i}") for a in ("xx", "yy", "zz", "xy"))
    c, s = jnp.cos(alpha), jnp.sin(alpha)
    xx = c * c * Ixx - 2 * c * s * Ixy + s * s * Iyy
    zz = s * s * Ixx + 2 * c * s * Ixy + c * c * Iyy
    xz = c * s * (Iyy - Ixx) + (s * s - c * c) * Ixy
    return xx, jnp.asarray(Izz, jnp.float64), zz, xz


def as_benchmark(bike: Benchmark | Multibody) -> Benchmark:
    """`bike` in the benchmark parameterization (`to_benchmark` of a `Multibody`)."""
    if isinstance(bike, Multibody):
        return to_benchmark(bike)
    if isinstance(bike, Benchmark):
        return bike
    raise TypeError(f"expected a Benchmark or Multibody, got {type(bike).__name__}")


def as_multibody(bike: Benchmark | Multibody) -> Multibody:
    """`bike` in the multibody parameterization (`to_multibody` of a `Benchmark`)."""
    if isinstance(bike, Benchmark):
        return to_multibody(bike)
    if isinstance(bike, Multibody):
        return bike
    raise TypeError(f"expected a Benchmark or Multibody, got {type(bike).__name__}")
