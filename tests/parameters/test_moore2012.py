"""Moore's (2012) parameter sets: conversions against BicycleParameters (and dtk, which it
uses), the YAML files BicycleParameters writes, validity, and the split of the rider."""

import warnings

import dtk.bicycle
import jax
import numpy as np
import pytest
from bicycleparameters.parameter_dicts import meijaard2007_browser_jason, mooreriderlean2012_browser_jason
from bicycleparameters.parameter_sets import (
    Meijaard2007ParameterSet,
    Moore2012ParameterSet,
    MooreRiderLean2012ParameterSet,
)
from conftest import DATA

import bikejax
from bikejax import InvalidParameterError
from bikejax._parameters.validity import lenient_triangle_inequality

BROWSER_JASON = {k: v for k, v in mooreriderlean2012_browser_jason.items() if k != "v"}


def assert_same(a, b, rtol=1e-12):
    for name in type(a).names():
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=rtol, atol=rtol * 1e-3, err_msg=name)


def test_benchmark_to_moore2012_is_bicycleparameters_conversion_and_inverts_exactly(measured_bikes):
    for name, bike in {**measured_bikes, "benchmark": bikejax.benchmark()}.items():
        theirs = dtk.bicycle.benchmark_to_moore(bike.to_dict())
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # measured bicycles break the triangle inequality
            ours = bikejax.benchmark_to_moore2012(bike)
            with lenient_triangle_inequality():
                back = bikejax.moore2012_to_benchmark(bikejax.Moore2012(**{n: theirs[n] for n in ours.names()}))
        for n in bikejax.Moore2012.names():
            np.testing.assert_allclose(getattr(ours, n), theirs[n], rtol=1e-12, atol=1e-15, err_msg=f"{name} {n}")
        assert_same(back, bike)


def test_moore2012_yaml_that_bicycleparameters_writes_loads_as_the_benchmark(tmp_path):
    bench = bikejax.benchmark()
    theirs = Meijaard2007ParameterSet({**bench.to_dict(), "v": 5.0}, True).to_parameterization("Moore2012")
    assert isinstance(theirs, Moore2012ParameterSet)
    theirs.to_yaml(tmp_path / "moore.yml")
    with pytest.warns(UserWarning, match="ignoring .*: v$"):  # ic12, id33, ... are checked, then dropped
        loaded = bikejax.load(tmp_path / "moore.yml")
    assert_same(loaded, bench)
    text = (tmp_path / "moore.yml").read_text()
    (tmp_path / "bad.yml").write_text(text.replace("ic12: 0.0", "ic12: 0.5"))
    with pytest.warns(UserWarning), pytest.raises(InvalidParameterError, match="ic12 must follow from the others"):
        bikejax.load(tmp_path / "bad.yml")


def test_rider_lean_yaml_that_bicycleparameters_writes_loads_as_a_composed_bicycle(tmp_path):
    MooreRiderLean2012ParameterSet(dict(mooreriderlean2012_browser_jason)).to_yaml(tmp_path / "lean.yml")
    with pytest.warns(UserWarning, match="ignoring .*: v"):
        bike = bikejax.load_bicycle(tmp_path / "lean.yml")
    assert isinstance(bike.rider, bikejax.LeaningRider) and float(bike.rider.mass) == 48.816
    assert_same(bikejax.rider_lean_from_bicycle(bike), bikejax.MooreRiderLean2012(**BROWSER_JASON), rtol=1e-14)
    with pytest.warns(UserWarning), pytest.raises(InvalidParameterError, match="read it with load_bicycle"):
        bikejax.load(tmp_path / "lean.yml")
    plain = bikejax.load_bicycle(DATA / "BenchmarkBenchmark.txt", strict=False)  # any other file: every slot empty
    assert plain.parts() == {} and plain.base.mB == 85.0


def test_the_shipped_browser_jason_file_is_bicycleparameters_set():
    with pytest.warns(UserWarning, match="v"):
        bike = bikejax.load_bicycle(DATA / "yaml" / "mooreriderlean2012-browserjason.yml")
    assert_same(bikejax.rider_lean_from_bicycle(bike), bikejax.MooreRiderLean2012(**BROWSER_JASON), rtol=1e-14)


def test_lumping_the_upper_body_gives_moores_whole_rider_set():
    # Moore's whole-rider Browser + Jason set (its own, rounded source data: 1e-4).
    bike = bikejax.rider_lean_to_bicycle(bikejax.MooreRiderLean2012(**BROWSER_JASON))
    rigid = bikejax.rigid_rider(bike)
    for name in ("mB", "xB", "zB", "IBxx", "IByy", "IBzz", "IBxz"):
        np.testing.assert_allclose(getattr(rigid, name), meijaard2007_browser_jason[name], rtol=1e-4, err_msg=name)


def test_split_rider_inverts_rigid_rider_and_gives_the_moore_set():
    bike = bikejax.rider_lean_to_bicycle(bikejax.MooreRiderLean2012(**BROWSER_JASON))
    split = bikejax.split_rider(bikejax.rigid_rider(bike), bike.rider)
    assert_same(split.base, bike.base, rtol=1e-11)
    # a benchmark bicycle (rider lumped into B) plus a description of the upper body
    upper = bikejax.LeaningRider(mass=50.0, x=0.3, z=-1.1, Ixx=1.5, Iyy=1.5, Izz=0.6, Ixz=0.3, axis_z=-0.95)
    lean_set = bikejax.rider_lean_from_bicycle(bikejax.split_rider(bikejax.benchmark(), upper))
    assert float(lean_set.mc) == 35.0 and float(lean_set.d4) == pytest.approx(-0.95 + 0.3, rel=1e-15)
    assert (float(lean_set.k9), float(lean_set.c9)) == (128.0, 50.0)  # de Lorenzo's, the defaults
    assert_same(bikejax.rigid_rider(bikejax.rider_lean_to_bicycle(lean_set)), bikejax.benchmark(), rtol=1e-12)
    with pytest.raises(InvalidParameterError, match="mB must be > 0"):
        bikejax.split_rider(bikejax.benchmark(), upper.replace(mass=90.0))


def test_validity_names_the_parameters():
    good = bikejax.MooreRiderLean2012(**BROWSER_JASON)
    with pytest.raises(InvalidParameterError, match="rr, rf, d1, d2, d3 must let both wheels touch the ground"):
        good.replace(rf=2.0)
    with pytest.raises(InvalidParameterError, match="k9 must be >= 0"):
        good.replace(k9=-1.0)
    with pytest.raises(InvalidParameterError, match="upper body"):
        good.replace(ig11=-1.0)
    with pytest.raises(InvalidParameterError, match="damping must be >= 0"):
        bikejax.LeaningRider(mass=1.0, x=0.0, z=-1.0, Ixx=1.0, Iyy=1.0, Izz=1.0, Ixz=0.0, axis_z=-1.0, damping=-1.0)
    assert bool(jax.jit(lambda s: s.valid())(good))


def test_conversions_are_differentiable():
    moore = bikejax.benchmark_to_moore2012(bikejax.benchmark())
    grad = jax.grad(lambda d1: bikejax.moore2012_to_benchmark(moore.replace(d1=d1)).w)(moore.d1)
    step = 1e-6
    fd = (
        bikejax.moore2012_to_benchmark(moore.replace(d1=moore.d1 + step)).w
        - bikejax.moore2012_to_benchmark(moore.replace(d1=moore.d1 - step)).w
    ) / (2 * step)
    np.testing.assert_allclose(grad, fd, rtol=1e-8)
