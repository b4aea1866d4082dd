"""Multibody parameters: conversion to and from the benchmark, seed Tables 3-4, validation."""

import math
import pathlib
import warnings

import bicycleparameters
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bikejax
from bikejax import InvalidParameterError, Multibody, multibody_geometry, to_benchmark, to_multibody
from bikejax._parameters.validity import lenient_triangle_inequality


def _relative_error(a: bikejax.Benchmark, b: bikejax.Benchmark) -> float:
    return max(
        abs(float(getattr(a, n)) - float(getattr(b, n))) / max(abs(float(getattr(a, n))), 1e-300)
        for n in a.names()
        if float(getattr(a, n)) != 0.0
    )


def test_fields_units_and_order():
    names = Multibody.names()
    assert len(names) == 47
    assert names[:6] == ("R_r", "R_f", "W_b", "H_f", "beta", "epsilon") and names[-1] == "g"
    assert names[6:16] == ("x_G1", "y_G1", "z_G1", "m_1", "I_xx1", "I_yy1", "I_zz1", "I_xy1", "I_xz1", "I_yz1")
    assert set(Multibody.units) == set(Multibody.descriptions) == set(names)


def test_round_trip_to_1e_14(measured_bikes):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # measured inertias break the triangle inequality
        for name, bike in {**measured_bikes, "benchmark": bikejax.benchmark()}.items():
            mb = to_multibody(bike)
            assert float(mb.beta) == float(mb.epsilon) == float(bike.lam), name  # the seed's choice
            assert _relative_error(bike, to_benchmark(mb)) < 1e-14, name
            again = to_multibody(to_benchmark(mb))
            for n in Multibody.names():
                assert abs(float(getattr(again, n)) - float(getattr(mb, n))) <= 1e-14 * (1 + abs(float(getattr(mb, n))))


def test_other_beta_round_trips():
    bike = bikejax.benchmark()
    mb = to_multibody(bike, beta=0.1)
    assert _relative_error(bike, to_benchmark(mb)) < 1e-14


def test_batched_conversion_equals_loop():
    bikes = [bikejax.benchmark().replace(c=c) for c in (0.02, 0.08)]
    batch = jax.tree.map(lambda *x: jnp.stack(x), *bikes)
    stacked = to_multibody(batch)
    for i, bike in enumerate(bikes):
        single = to_multibody(bike)
        for n in Multibody.names():
            assert float(np.asarray(getattr(stacked, n))[i]) == pytest.approx(float(getattr(single, n)), abs=1e-15)


# Seed Table 3 (benchmark bicycle) and Table 4 (riderless) as printed: value, decimals.
TABLE3 = {
    "R_r": ("0.3", None), "R_f": ("0.35", None), "W_b": ("1.02", None), "H_f": ("0.0321", None),
    "beta": ("0.3142", None), "epsilon": ("0.3142", None), "T_b": ("0.08", None),
    "L_r": ("0.953", None), "a_r": ("0.471", None), "b_r": ("0.483", None), "c_r": ("0.478", None),
    "L_f": ("0.268", None), "a_f": ("-0.102", None), "b_f": ("0.370", None), "c_f": ("0.026", None),
    "x_G2": ("0.3", None), "z_G2": ("0.9", None), "x_G3": ("0.9", None), "z_G3": ("0.7", None),
    "x_G4": ("1.02", None), "z_G4": ("0.35", None), "z_G1": ("0.3", None),
    "m_1": ("2", None), "m_2": ("85", None), "m_3": ("4", None), "m_4": ("3", None),
    "I_xx1": ("6.03e-2", None), "I_yy1": ("6.03e-2", None), "I_zz1": ("1.2e-1", None),
    "I_xx2": ("7.178", None), "I_xy2": ("-3.822", "-3.823"), "I_yy2": ("4.822", None), "I_zz2": ("11", None),
    "I_xx3": ("7.587e-3", None), "I_xy3": ("9.119e-3", None), "I_yy3": ("5.841e-2", None), "I_zz3": ("6e-2", None),
    "I_xx4": ("1.405e-1", None), "I_yy4": ("1.405e-1", None), "I_zz4": ("2.8e-1", None),
}  # fmt: skip
# Table 4's second column is the correctly rounded value where the printed one is wrong.
TABLE4 = {
    "R_r": ("0.3500", None), "R_f": ("0.3485", None), "W_b": ("1.01", None), "H_f": ("-0.5249", "-0.05249"),
    "beta": ("0.3665", None), "epsilon": ("0.3665", None), "T_b": ("0.190", None),
    "L_r": ("0.9949", None), "a_r": ("0.3980", None), "b_r": ("0.5968", "0.5969"), "c_r": ("0.1439", None),
    "L_f": ("0.3633", "0.3634"), "a_f": ("-0.0951", None), "b_f": ("0.4584", None), "c_f": ("0.0131", "0.0132"),
    "x_G2": ("0.320", None), "z_G2": ("0.627", None), "x_G3": ("0.907", None), "z_G3": ("0.8", None),
    "x_G4": ("1.01", None), "z_G4": ("0.3485", None), "z_G1": ("0.3500", None),
    "m_1": ("2.56", None), "m_2": ("12.06", None), "m_3": ("2.54", None), "m_4": ("2.05", None),
    "I_xx1": ("7.8e-2", None), "I_yy1": ("7.8e-2", None), "I_zz1": ("1.56e-1", None),
    "I_xx2": ("8.279e-1", None), "I_xy2": ("6.50e-2", None), "I_yy2": ("1.0700", "1.0701"), "I_zz2": ("1.2", None),
    "I_xx3": ("4.964e-3", None), "I_xy3": ("6.658e-6", None), "I_yy3": ("9.793e-2", "9.794e-2"),
    "I_zz3": ("0.1", None),
    "I_xx4": ("8.1e-2", None), "I_yy4": ("8.1e-2", None), "I_zz4": ("1.62e-1", None),
}  # fmt: skip


def _rounded_like(value: float, printed: str) -> str:
    """`value` rounded to the digits of `printed` and formatted like it."""
    mantissa, _, exponent = printed.partition("e")
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    scale = 10.0 ** int(exponent or 0)
    text = f"{value / scale:.{decimals}f}"
    return text + (f"e{exponent}" if exponent else "")


def _check_table(mb: Multibody, table: dict) -> None:
    values = {
        **{n: float(getattr(mb, n)) for n in mb.names()},
        **{k: float(v) for k, v in multibody_geometry(mb).items()},
    }
    for name, (printed, corrected) in table.items():
        ours = _rounded_like(values[name], printed)
        if corrected is None:
            assert float(ours) == float(printed), (name, printed, values[name])
        else:  # a wrong seed entry: ours is the corrected value, and differs from the print
            assert float(ours) != float(printed) and float(_rounded_like(values[name], corrected)) == float(
                corrected
            ), (
                name,
                printed,
                values[name],
            )


def test_seed_table_3():
    mb = to_multibody(bikejax.benchmark())
    _check_table(mb, TABLE3)
    for i in (2, 3):  # lateral symmetry: no products of inertia with the axle direction
        assert float(getattr(mb, f"I_xz{i}")) == 0.0 and float(getattr(mb, f"I_yz{i}")) == 0.0


def test_seed_table_4():
    # Table 4 is reproduced with Kooijman's steer axis tilt of exactly 21 degrees (as in
    # riderless()), which the seed prints as 0.3665 (its Table 9: 0.366): I_xy3 = 6.658e-6 pins it.
    assert bikejax.riderless().lam == math.radians(21)
    mb = to_multibody(bikejax.riderless())
    _check_table(mb, TABLE4)


def test_geometry_closes_and_points_match_table_1():
    mb = to_multibody(bikejax.benchmark())
    g = {k: float(v) for k, v in multibody_geometry(mb).items()}
    b, e = math.radians(18), math.radians(18)
    # rear frame mass centre from Table 1 (with r_B added) and front axle from Eq. 12
    x2 = g["a_r"] * math.cos(b) + g["c_r"] * math.cos(b + math.pi / 2)
    z2 = 0.3 + g["a_r"] * math.sin(b) + g["c_r"] * math.sin(b + math.pi / 2)
    assert (x2, z2) == pytest.approx((0.3, 0.9), abs=1e-14)
    xe = g["L_r"] * math.cos(b) + g["L_f"] * math.cos(e + 1.5 * math.pi) + g["H_f"] * math.cos(e)
    ze = 0.3 + g["L_r"] * math.sin(b) + g["L_f"] * math.sin(e + 1.5 * math.pi) + g["H_f"] * math.sin(e)
    assert (xe, ze) == pytest.approx((1.02, 0.35), abs=1e-14)


@pytest.mark.parametrize(
    ("change", "named"),
    [
        ({"m_2": -1.0}, "m_2"),
        ({"R_f": 0.0}, "R_f"),
        ({"I_xx3": -1.0}, "I_xx3"),
        ({"I_zz2": 100.0}, "I_zz2"),  # breaks the triangle inequality
        ({"I_xy2": float("nan")}, "I_xy2"),
        ({"epsilon": -1.6, "beta": -1.6}, "epsilon"),  # was L_r <= 0, no longer a rule
        ({"beta": 2.5}, "beta"),
        ({"z_G1": 0.31}, "z_G1"),
        ({"epsilon": 1.6}, "epsilon"),
    ],
)
def test_validation_names_the_parameter(change, named):
    mb = to_multibody(bikejax.benchmark())
    with pytest.raises(InvalidParameterError, match=named):
        mb.replace(**change)


def test_unknown_and_missing_names():
    values = to_multibody(bikejax.benchmark()).to_dict()
    with pytest.raises(InvalidParameterError, match="I_zz5"):
        Multibody.from_dict({**values, "I_zz5": 1.0})
    del values["m_3"]
    with pytest.raises(InvalidParameterError, match="m_3"):
        Multibody.from_dict(values)


def test_to_benchmark_rejects_non_benchmark_bicycles():
    mb = to_multibody(bikejax.benchmark())
    with pytest.raises(InvalidParameterError, match="y_G2"):
        to_benchmark(mb.replace(y_G2=0.05))
    with pytest.raises(InvalidParameterError, match="I_xx1 != I_yy1"):
        to_benchmark(mb.replace(I_yy1=0.07))


def test_traced_conversion_skips_checks():
    lam = jax.grad(lambda b: to_multibody(b).H_f)(bikejax.benchmark()).lam
    assert float(lam) == pytest.approx(0.35 * math.cos(math.pi / 10) + 0.08 * math.sin(math.pi / 10))


FORWARD_TILTED = ("benchmark-extendedoptc.yml", "benchmark-pistarideroptimized3ms.yml", "benchmark-realizedopttwo.yml")


def _shipped(name: str) -> bikejax.Benchmark:
    path = pathlib.Path(bicycleparameters.__file__).parent / "tests" / "parameter_sets" / name
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # extra entries; extendedoptc's IHyy = 0 (a zero principal moment)
        return bikejax.load(path, strict=False)


@pytest.mark.slow
def test_forward_tilted_and_reversed_geometries_convert_and_linearize():
    """Steer axes tilted forward (lam < 0: BicycleParameters' optimized designs), a front
    axle whose foot on the steer axis lies above C (L_f < 0: extendedoptc's 1 m rear
    wheel) and a steer axis passing behind the rear axle (L_r < 0) are bicycles: the
    conversion is exact and the independent multibody linearization equals the closed form."""
    bikes = {name: _shipped(name) for name in FORWARD_TILTED}
    bikes["L_r < 0"] = bikejax.benchmark().replace(lam=1.45)
    for name, bike in bikes.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mb = to_multibody(bike)
            assert _relative_error(bike, to_benchmark(mb)) < 1e-14, name
        for label, a, b in zip(("M", "C1", "K0", "K2"), bikejax.linearize(mb), bikejax.canonical(bike)):
            assert float(np.max(np.abs(a - b)) / np.max(np.abs(b))) < 1e-11, (name, label)
    assert all(float(bikes[n].lam) < 0 for n in FORWARD_TILTED)
    assert float(multibody_geometry(to_multibody(bikes["L_r < 0"]))["L_r"]) < 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert float(multibody_geometry(to_multibody(bikes[FORWARD_TILTED[0]]))["L_f"]) < 0


def test_a_zero_principal_moment_needs_strict_false():
    """extendedoptc gives IHyy = 0: positive semi-definite only (the linear model does not
    see IHyy), an error by default and a warning with strict=False; negative still raises."""
    bike = _shipped(FORWARD_TILTED[0])
    assert float(bike.IHyy) == 0.0
    with pytest.raises(InvalidParameterError, match="front frame .*zero principal moment.*strict=False"):
        bike.replace(IHyy=0.0)
    with pytest.raises(InvalidParameterError, match="front frame .*not positive definite"):
        with lenient_triangle_inequality():
            bike.replace(IHyy=-1e-3)
