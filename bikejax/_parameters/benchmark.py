"""The Meijaard et al. (2007) benchmark parameterization of the Whipple-Carvallo bicycle.

Axes (Meijaard 2007): origin at the rear contact point in the upright reference
configuration, x forward, y to the right, z down. Bodies: rear wheel R, rear frame with
rider B, front frame (fork and handlebar) H, front wheel F. All units SI.
"""

from __future__ import annotations

import math

from .parameter_set import ParameterSet, Value, parameter_set
from .validity import Validity

__all__ = ["Benchmark", "benchmark", "riderless"]

_FIELDS: dict[str, tuple[str, str]] = {
    "w": ("m", "wheelbase: distance between the wheel contact points"),
    "c": ("m", "trail: distance from the front contact point back to the steer axis"),
    "lam": ("rad", "steer axis tilt from vertical (pi/2 - head angle), -pi/2 < lam < pi/2, > 0 leaning back"),
    "g": ("m/s^2", "gravitational acceleration"),
    "rR": ("m", "rear wheel radius"),
    "mR": ("kg", "rear wheel mass"),
    "IRxx": ("kg m^2", "rear wheel moment of inertia about a diameter (x and z)"),
    "IRyy": ("kg m^2", "rear wheel moment of inertia about its axle (y)"),
    "xB": ("m", "x of the rear frame (with rider) mass centre"),
    "zB": ("m", "z of the rear frame mass centre (negative: above the ground)"),
    "mB": ("kg", "rear frame (with rider) mass"),
    "IBxx": ("kg m^2", "rear frame moment of inertia about x through its mass centre"),
    "IByy": ("kg m^2", "rear frame moment of inertia about y"),
    "IBzz": ("kg m^2", "rear frame moment of inertia about z"),
    "IBxz": ("kg m^2", "rear frame product of inertia xz (Meijaard's sign: +sum m x z)"),
    "xH": ("m", "x of the front frame (fork and handlebar) mass centre"),
    "zH": ("m", "z of the front frame mass centre"),
    "mH": ("kg", "front frame mass"),
    "IHxx": ("kg m^2", "front frame moment of inertia about x through its mass centre"),
    "IHyy": ("kg m^2", "front frame moment of inertia about y"),
    "IHzz": ("kg m^2", "front frame moment of inertia about z"),
    "IHxz": ("kg m^2", "front frame product of inertia xz"),
    "rF": ("m", "front wheel radius"),
    "mF": ("kg", "front wheel mass"),
    "IFxx": ("kg m^2", "front wheel moment of inertia about a diameter (x and z)"),
    "IFyy": ("kg m^2", "front wheel moment of inertia about its axle (y)"),
}


VALIDITY = Validity(
    positive=("w", "g", "rR", "rF", "mR", "mB", "mH", "mF"),
    # The linear model holds for any tilt short of a horizontal steer axis: BicycleParameters'
    # optimized designs lean it forward (benchmark-extendedoptc.yml: lam = -0.899).
    intervals={"lam": (-math.pi / 2, math.pi / 2, "steer axis tilt")},
    inertias={
        "rear wheel (IRxx, IRyy)": ("IRxx", "IRyy", "IRxx", 0.0, 0.0, 0.0),
        "rear frame (IBxx, IByy, IBzz, IBxz)": ("IBxx", "IByy", "IBzz", 0.0, "IBxz", 0.0),
        "front frame (IHxx, IHyy, IHzz, IHxz)": ("IHxx", "IHyy", "IHzz", 0.0, "IHxz", 0.0),
        "front wheel (IFxx, IFyy)": ("IFxx", "IFyy", "IFxx", 0.0, 0.0, 0.0),
    },
)
"""The benchmark bicycle's validity rules (`validity.py`); axisymmetric wheels (I_zz = I_xx)."""


@parameter_set
class Benchmark(ParameterSet):
    """The 26 independent parameters of the Meijaard et al. (2007) benchmark bicycle.

    Names follow BicycleParameters. Meijaard's Table 1 also lists IRzz = IRxx and
    IFzz = IFxx (axisymmetric wheels) and the speed v, which are not fields here.
    Every field is a float or an array (a batch of bicycles); construct by keyword:

        bike = Benchmark(w=1.02, c=0.08, lam=math.pi / 10, ...)

    Concrete values are validated by `VALIDITY` (finite; masses, radii, w, g > 0;
    -pi/2 < lam < pi/2; each body's inertia tensor positive definite and obeying the
    triangle inequality); traced values inside jit/vmap/grad are not, and `valid()` flags
    them. `Benchmark.units[name]` and
    `Benchmark.descriptions[name]` document each field.

    Reference: Meijaard, Papadopoulos, Ruina, Schwab (2007), Proc. R. Soc. A 463:1955.
    """

    w: Value
    c: Value
    lam: Value
    g: Value
    rR: Value
    mR: Value
    IRxx: Value
    IRyy: Value
    xB: Value
    zB: Value
    mB: Value
    IBxx: Value
    IByy: Value
    IBzz: Value
    IBxz: Value
    xH: Value
    zH: Value
    mH: Value
    IHxx: Value
    IHyy: Value
    IHzz: Value
    IHxz: Value
    rF: Value
    mF: Value
    IFxx: Value
    IFyy: Value

    units = {name: unit for name, (unit, _) in _FIELDS.items()}
    descriptions = {name: text for name, (_, text) in _FIELDS.items()}
    validity = VALIDITY


assert Benchmark.names() == tuple(_FIELDS), "field order must match the documentation table"


def benchmark() -> Benchmark:
    """The benchmark bicycle with rider of Meijaard et al. (2007), Table 1 (Pappalardo et al. 2021, Table 8).

    lam is exactly pi/10. Weave speed 4.29238253634111 m/s, capsize 6.02426201538837 m/s.
    """
    return Benchmark(
        w=1.02, c=0.08, lam=math.pi / 10, g=9.81,
        rR=0.3, mR=2.0, IRxx=0.0603, IRyy=0.12,
        xB=0.3, zB=-0.9, mB=85.0, IBxx=9.2, IByy=11.0, IBzz=2.8, IBxz=2.4,
        xH=0.9, zH=-0.7, mH=4.0, IHxx=0.05892, IHyy=0.06, IHzz=0.00708, IHxz=-0.00756,
        rF=0.35, mF=3.0, IFxx=0.1405, IFyy=0.28,
    )  # fmt: skip


def riderless() -> Benchmark:
    """The riderless bicycle of Kooijman et al. (2008), as printed in Pappalardo et al.'s Table 9.

    lam is 21 degrees (0.36652 rad), as in Kooijman's paper and in BicycleParameters'
    "Silver" file of the same bicycle; Pappalardo et al. 2021 prints it rounded to 0.366 rad. Weave
    speed 3.98 m/s and capsize 7.89 m/s (Pappalardo et al. 2021 reads about 3.99 and 7.90 off its map).
    Reference: Kooijman, Schwab, Meijaard (2008), Multibody Syst. Dyn. 19:115-132.
    """
    return Benchmark(
        w=1.01, c=0.19, lam=math.radians(21.0), g=9.81,
        rR=0.35, mR=2.56, IRxx=0.078, IRyy=0.156,
        xB=0.32, zB=-0.627, mB=12.06, IBxx=0.8155, IByy=1.2, IBzz=1.0825, IBxz=0.0327,
        xH=0.907, zH=-0.8, mH=2.54, IHxx=0.086, IHyy=0.1, IHzz=0.0169, IHxz=-0.0311,
        rF=0.3485, mF=2.05, IFxx=0.081, IFyy=0.162,
    )  # fmt: skip
