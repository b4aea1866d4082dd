"""Tyre laws: the lateral force and self-aligning moment of a tyre from its normal load,
slip angle and camber (`docs/tyres.md`).

Sign convention (the measurements' own, the Magic Formula's): in the tyre's axes x forward
along the wheel's heading, y lateral, z = x cross y, a positive slip angle `slip` (the
velocity of the contact point turned towards -y from the heading, tan(slip) = -v_y / v_x)
gives a positive lateral force `F_y` along y and a negative, aligning moment `M_z` about
z; a positive `camber` leans the wheel's top towards +y and gives a positive camber
thrust. The frame is right-handed with either y left and z up or y right and z down: the
signs above hold in both. Units SI: F_z [N] (> 0 pressing the tyre on the ground), slip
and camber [rad], F_y [N], M_z [N m].

* `MagicFormula89`: the Bakker-Nyborg-Pacejka 1989 formula with its 14 lateral-force and
  18 aligning-moment coefficients, fitted in kN and degrees, evaluated in SI.
* `LinearTyre`: the load-normalised linear law `F_y = (C_alpha slip + C_gamma camber) F_z`,
  `M_z = -C_m slip F_z`, with a relaxation length for the first-order lag.
* `schwalbe_t03(pressure)`: the Magic Formula fits of the Schwalbe Energizer Plus 28 x 1.75
  measured by Dell'Orto, Moore, Mastinu and Happee (2023) at 300, 400 and 500 kPa.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from .._core.checks import real_array, real_scalar
from .parameter_set import ParameterSet, Value, parameter_set
from .validity import Validity

__all__ = ["SCHWALBE_T03_PRESSURES", "LinearTyre", "MagicFormula89", "schwalbe_t03"]

_KN = 1e-3  # kN per N: the fits take the load in kN
_DEG = 180.0 / math.pi  # degrees per radian: the fits take slip and camber in degrees

# Relaxation length [m]: mechmotum/bicycle-kickplate-model's estimate for a bicycle tyre.
DEFAULT_RELAXATION = 0.175


def _magic(D: Array, C: Array, B: Array, E: Array, X: Array) -> Array:
    """D sin(C atan(B X - E (B X - atan(B X)))): the Magic Formula's shape."""
    bx = B * X
    return D * jnp.sin(C * jnp.arctan(bx - E * (bx - jnp.arctan(bx))))


@dataclasses.dataclass(frozen=True, init=False)
class MagicFormula89:
    """The Bakker-Nyborg-Pacejka 1989 Magic Formula of a tyre (module docstring for signs).

    `Fy`: the 14 coefficients x1..x14 of the lateral force, `Mz`: the 18 coefficients
    x1..x18 of the aligning moment, both as fitted (load in kN, slip and camber in
    degrees, force in N, moment in N m; the formulas are in `docs/tyres.md`);
    `relaxation` [m]: the relaxation length of the first-order lag that a tyre part
    applies (default 0.175 m, mechmotum/bicycle-kickplate-model's estimate; the fits do
    not measure it). Every field is a traced leaf: jit, vmap and grad see through it.

        tyre = bikejax.schwalbe_t03(400)
        tyre.lateral_force(400.0, jnp.deg2rad(2.0), 0.0)  # 180.03 N
    """

    Fy: Array
    Mz: Array
    relaxation: Array

    def __init__(self, Fy: ArrayLike, Mz: ArrayLike, relaxation: ArrayLike = DEFAULT_RELAXATION) -> None:
        fy = real_array("MagicFormula89", "Fy", Fy)
        mz = real_array("MagicFormula89", "Mz", Mz)
        if fy.shape != (14,):
            raise ValueError(f"MagicFormula89: Fy must hold 14 coefficients, got shape {fy.shape}")
        if mz.shape != (18,):
            raise ValueError(f"MagicFormula89: Mz must hold 18 coefficients, got shape {mz.shape}")
        object.__setattr__(self, "Fy", fy)
        object.__setattr__(self, "Mz", mz)
        object.__setattr__(self, "relaxation", real_scalar("MagicFormula89", "relaxation", relaxation, positive=True))

    def lateral_force(self, F_z: ArrayLike, slip: ArrayLike, camber: ArrayLike) -> Array:
        """F_y [N] at the normal load `F_z` [N], slip angle `slip` and `camber` [rad]
        (broadcast), with the fit's offsets (ply steer, conicity)."""
        x = self.Fy
        fz, alpha, gamma = jnp.asarray(F_z) * _KN, jnp.asarray(slip) * _DEG, jnp.asarray(camber) * _DEG
        C = x[0]
        D = x[1] * fz**2 + x[2] * fz
        BCD = x[3] * jnp.sin(2.0 * jnp.arctan(fz / x[4])) * (1.0 - x[5] * jnp.abs(gamma))
        E = x[6] * fz + x[7]
        Sh = x[9] * fz + x[10] + x[8] * gamma
        Sv = x[11] * fz * gamma + x[12] * fz + x[13]
        return _magic(D, C, BCD / (C * D), E, alpha + Sh) + Sv

    def aligning_moment(self, F_z: ArrayLike, slip: ArrayLike, camber: ArrayLike) -> Array:
        """M_z [N m] at the normal load `F_z` [N], slip angle `slip` and `camber` [rad]
        (broadcast); negative, aligning, for a positive slip angle."""
        x = self.Mz
        fz, alpha, gamma = jnp.asarray(F_z) * _KN, jnp.asarray(slip) * _DEG, jnp.asarray(camber) * _DEG
        C = x[0]
        D = x[1] * fz**2 + x[2] * fz
        BCD = (x[3] * fz**2 + x[4] * fz) * (1.0 - x[6] * jnp.abs(gamma)) * jnp.exp(-x[5] * fz)
        E = (x[7] * fz**2 + x[8] * fz + x[9]) * (1.0 - x[10] * jnp.abs(gamma))
        Sh = x[11] * gamma + x[12] * fz + x[13]
        Sv = (x[14] * fz**2 + x[15] * fz) * gamma + x[16] * fz + x[17]
        return _magic(D, C, BCD / (C * D), E, alpha + Sh) + Sv

    def cornering_stiffness(self, F_z: ArrayLike) -> Array:
        """dF_y/dslip [N/rad] at zero slip and camber, at the load `F_z` [N] (broadcast)."""
        return _slope(self.lateral_force, F_z, (1.0, 0.0))

    def camber_stiffness(self, F_z: ArrayLike) -> Array:
        """dF_y/dcamber [N/rad] at zero slip and camber, at the load `F_z` [N] (broadcast).
        The fit's |camber| terms have a kink at zero camber; this is the mean of the two
        one-sided slopes (the |camber| terms contribute nothing)."""
        return _slope(self.lateral_force, F_z, (0.0, 1.0))

    def aligning_stiffness(self, F_z: ArrayLike) -> Array:
        """-dM_z/dslip [N m/rad] at zero slip and camber, at the load `F_z` [N] (broadcast):
        positive for a moment that aligns the wheel with its velocity."""
        return -_slope(self.aligning_moment, F_z, (1.0, 0.0))

    def linearized(self, F_z: ArrayLike) -> LinearTyre:
        """The `LinearTyre` with this tyre's stiffnesses at the load `F_z` [N], divided by
        the load, and its relaxation length (the offsets at zero slip and camber are left
        out: straight running stays an equilibrium)."""
        fz = jnp.asarray(F_z, jnp.float64)
        return LinearTyre.traced(
            cornering=self.cornering_stiffness(fz) / fz,
            camber=self.camber_stiffness(fz) / fz,
            aligning=self.aligning_stiffness(fz) / fz,
            relaxation=self.relaxation + 0.0 * fz,
        )


jax.tree_util.register_pytree_node(
    MagicFormula89,
    lambda tyre: ((tyre.Fy, tyre.Mz, tyre.relaxation), None),
    lambda _, leaves: _unchecked(MagicFormula89, ("Fy", "Mz", "relaxation"), leaves),
)


def _unchecked(cls: type, names: tuple[str, ...], leaves: Any) -> Any:
    """An instance of `cls` with `names` set to `leaves`, without the boundary checks
    (pytree operations and traced values, like `parameter_set`)."""
    obj: Any = object.__new__(cls)
    for name, leaf in zip(names, leaves):
        object.__setattr__(obj, name, leaf)
    return obj


def _slope(law, F_z: ArrayLike, direction: tuple[float, float]) -> Array:
    """The derivative of `law(F_z, slip, camber)` at zero slip and camber along
    (slip, camber) = `direction`, elementwise in `F_z`."""
    fz = jnp.asarray(F_z, jnp.float64)
    zero = jnp.zeros_like(fz)
    tangent = (zero + direction[0], zero + direction[1])
    return jax.jvp(lambda a, c: law(fz, a, c), (zero, zero), tangent)[1]


_LINEAR_FIELDS: dict[str, tuple[str, str]] = {
    "cornering": ("1/rad", "cornering coefficient C_alpha: dF_y/dslip per unit normal load"),
    "camber": ("1/rad", "camber coefficient C_gamma: dF_y/dcamber per unit normal load"),
    "aligning": ("m/rad", "aligning coefficient C_m: -dM_z/dslip per unit normal load"),
    "relaxation": ("m", "relaxation length sigma of the first-order lag"),
}


@parameter_set
class LinearTyre(ParameterSet):
    """The linear tyre law per unit normal load (module docstring for signs):

        F_y = (cornering slip + camber camber_angle) F_z,   M_z = -aligning slip F_z,

    each reached through the first-order lag `(sigma / |v|) F' + F = F_steady` with
    `relaxation` sigma [m]. Units: cornering and camber [1/rad], aligning [m/rad],
    relaxation [m]; cornering and relaxation > 0. Typical values for a bicycle tyre
    (mechmotum/bicycle-kickplate-model's estimates): `LinearTyre(cornering=11.46,
    camber=0.573, aligning=0.0, relaxation=0.175)`. Arrays are batches, like `Benchmark`.
    """

    cornering: Value
    camber: Value
    aligning: Value
    relaxation: Value

    units = {name: unit for name, (unit, _) in _LINEAR_FIELDS.items()}
    descriptions = {name: text for name, (_, text) in _LINEAR_FIELDS.items()}
    validity = Validity(positive=("cornering", "relaxation"), intervals={}, inertias={})

    @classmethod
    def traced(cls, **values: Any) -> LinearTyre:
        """An instance built without the boundary checks (for values computed under a
        trace, e.g. `MagicFormula89.linearized`); `valid()` flags its members."""
        return _unchecked(cls, cls.names(), [values[name] for name in cls.names()])

    def lateral_force(self, F_z: ArrayLike, slip: ArrayLike, camber: ArrayLike) -> Array:
        """Steady F_y [N] = (cornering slip + camber camber) F_z."""
        cornering, camber_coefficient = jnp.asarray(self.cornering), jnp.asarray(self.camber)
        return (cornering * jnp.asarray(slip) + camber_coefficient * jnp.asarray(camber)) * jnp.asarray(F_z)

    def aligning_moment(self, F_z: ArrayLike, slip: ArrayLike, camber: ArrayLike) -> Array:
        """Steady M_z [N m] = -aligning slip F_z (camber gives no moment in this law)."""
        del camber
        return -jnp.asarray(self.aligning) * jnp.asarray(slip) * jnp.asarray(F_z)

    def linearized(self, F_z: ArrayLike) -> LinearTyre:
        """This law itself (already linear and normalised by the load)."""
        del F_z
        return self


SCHWALBE_T03_PRESSURES: tuple[int, ...] = (300, 400, 500)
"""Inflation pressures [kPa] of the Schwalbe T03 fits (`schwalbe_t03`)."""

# Dell'Orto, Moore, Mastinu, Happee (2023), Zenodo doi:10.5281/zenodo.7920414, as tabulated in
# mechmotum/bicycle-kickplate-model: Magic Formula 89 fits of the Schwalbe Energizer Plus G-Guard 5
# 28 x 1.75 (label SchwalbeT03), (Fy x1..x14, Mz x1..x18) per pressure [kPa].
_SCHWALBE_T03: dict[int, tuple[tuple[float, ...], tuple[float, ...]]] = {
    300: (
        (3.11785071938867, -752.571579481671, 1187.6971313973, 124.4775039721, 0.760139546489959,
         0.000517867267912517, -0.019028353643261, 1.48507598866898, 0.0311484079416778, 0.0992266045584514,
         -0.0820737048903585, 7.30337892653729, -22.5925899864901, 5.37222617956484),
        (2.09906592639809, 10.5876618219117, 2.60441934159322, 0.0623247274902716, -3.31585328999185,
         -0.758382115661707, -0.00823334974409863, 5.98641545944234, -4.75600872857059, -0.99509757625686,
         0.0280636613550883, 0.0706921463627212, 0.228420786641289, -0.17813488285145, -0.0205023109359104,
         0.332376760298719, 0.233694325855722, -0.0113037558378034),
    ),
    400: (
        (2.4168758341421, -827.13747376476, 1237.66083004943, 395.200360397803, 3.0446816178572,
         0.00261138053320087, -0.922053239766776, 1.64994486504353, 0.0379083581395092, 0.736968117242096,
         -0.266395254094883, 5.5067068363462, -128.33228607201, 42.3694891796893),
        (2.21843255129583, 11.5353268949534, 0.999589243739601, -0.421820285221245, -4.40274539041674,
         0.18952433339822, 0.0052967747005171, 7.1844346628074, -16.9117717254093, 5.14613592375553,
         -0.126298815430486, 0.0745699176433646, -1.21219459523314, 0.453513932334205, 0.602307673841529,
         0.0536303220687809, -0.656371696645942, 0.407297064320888),
    ),
    500: (
        (2.82190142692177, -600.725093731511, 1126.13419486956, 108.195059542367, 0.683427366605219,
         0.00101429526187314, -0.885759309085851, 1.73048558338238, 0.0486094399802349, 0.66262538419806,
         -0.175004229143779, 3.48488836431515, 59.7995288076727, -24.3588719849742),
        (2.2328829887519, 5.6439542000348, 2.85799096871478, -16.6499069948331, -0.436719975133473,
         1.76980762416801, 0.0184170389395877, -53.2158085410518, 53.5007295689835, -16.1916676969663,
         -0.0098780637409612, 0.109973767496453, -0.0224995998383167, 0.0595781833578477, 0.652621022173824,
         0.0958581116776279, 0.0163525377116817, 0.0162591874180916),
    ),
}  # fmt: skip


def schwalbe_t03(pressure: int = 400, *, relaxation: ArrayLike = DEFAULT_RELAXATION) -> MagicFormula89:
    """The Magic Formula 89 fit of the Schwalbe Energizer Plus 28 x 1.75 inch (Dell'Orto,
    Moore, Mastinu and Happee 2023, measured on the VeTyT rig; valid up to F_z = 1 kN) at
    an inflation `pressure` of 300, 400 or 500 kPa; `relaxation` [m] as `MagicFormula89`."""
    if isinstance(pressure, bool) or pressure not in _SCHWALBE_T03:
        raise ValueError(f"schwalbe_t03: pressure must be one of {SCHWALBE_T03_PRESSURES} [kPa], got {pressure!r}")
    fy, mz = _SCHWALBE_T03[pressure]
    return MagicFormula89(np.array(fy), np.array(mz), relaxation)
