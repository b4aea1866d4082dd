import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bikejax
from bikejax import Benchmark, InvalidParameterError


def test_fields_follow_bicycleparameters_names():
    assert Benchmark.names() == tuple(
        "w c lam g rR mR IRxx IRyy xB zB mB IBxx IByy IBzz IBxz xH zH mH IHxx IHyy IHzz IHxz rF mF IFxx IFyy".split()
    )
    for name in Benchmark.names():
        assert Benchmark.units[name] and Benchmark.descriptions[name]


def test_benchmark_values_are_meijaard_table_1():
    from conftest import reference

    published = reference("meijaard2007")["parameters"]
    bike = bikejax.benchmark()
    for name in Benchmark.names():
        assert getattr(bike, name) == pytest.approx(published[name], rel=1e-15), name
    assert bike.lam == math.pi / 10


def test_riderless_matches_bicycleparameters_silver(measured_bikes):
    silver, riderless = measured_bikes["Silver"], bikejax.riderless()
    for name in Benchmark.names():
        assert getattr(riderless, name) == pytest.approx(getattr(silver, name), rel=1e-9), name


def test_is_a_pytree_for_jit_vmap_grad():
    bike = bikejax.benchmark()
    leaves = jax.tree.leaves(bike)
    assert len(leaves) == 26
    batch = jax.tree.map(lambda x: jnp.full((3,), x), bike)
    assert jax.vmap(lambda b: b.w * b.c)(batch).shape == (3,)
    grad = jax.grad(lambda b: b.w**2 + b.c)(bike)
    assert isinstance(grad, Benchmark) and grad.w == pytest.approx(2 * 1.02) and grad.c == 1.0


def test_is_immutable_and_replace_validates():
    bike = bikejax.benchmark()
    with pytest.raises(AttributeError):
        bike.w = 2.0  # type: ignore[misc]
    assert bike.replace(c=0.1).c == 0.1 and bike.c == 0.08
    with pytest.raises(InvalidParameterError, match="unknown parameter.*trail"):
        bike.replace(trail=0.1)


@pytest.mark.parametrize(
    ("changes", "named"),
    [
        ({"mB": -1.0}, "mB"),
        ({"mF": 0.0}, "mF"),
        ({"rR": -0.3}, "rR"),
        ({"lam": -math.pi / 2}, "lam"),  # any tilt short of horizontal is valid; lam = 0 was rejected
        ({"lam": math.pi / 2}, "lam"),
        ({"c": float("nan")}, "c"),
        ({"IBxz": 6.0}, "rear frame"),  # IBxx IBzz < IBxz^2: not positive definite
        ({"IHyy": 1.0}, "front frame"),  # principal moment larger than the other two together
        ({"IRyy": 0.2}, "rear wheel"),  # IRyy > 2 IRxx: no disc is like that
        ({"IFxx": -0.1}, "front wheel"),
    ],
)
def test_invalid_bicycles_raise_naming_the_parameter(changes, named):
    with pytest.raises(InvalidParameterError, match=named):
        bikejax.benchmark().replace(**changes)


@pytest.mark.parametrize(
    ("changes", "named"),
    [
        ({"mB": [-85.0, 85.0]}, r"mB must be a real number .*got list.*np\.array"),
        ({"mB": (85.0,)}, "mB .*got tuple"),
        ({"c": "0.08"}, "c .*got str"),
        ({"w": True}, "w .*got bool"),
        ({"w": np.bool_(True)}, "w .*got bool"),
        ({"IBxz": None}, "IBxz .*got NoneType"),
        ({"c": 0.08 + 0.01j}, "c .*got complex"),
        ({"c": np.array([0.08 + 0j])}, "c .*array of complex128"),
        ({"c": np.array(["0.08"])}, "c .*array of <U4"),
        ({"c": np.array([True])}, "c .*array of bool"),
    ],
)
def test_values_that_are_not_real_numbers_raise_naming_the_parameter(changes, named):
    with pytest.raises(InvalidParameterError, match=named):
        bikejax.benchmark().replace(**changes)


def test_validity_accepts_forward_tilted_steer_axes_and_integer_values():
    """The linear model holds for -pi/2 < lam < pi/2: lam = 0 (vertical) and lam < 0 (the
    top of the steer axis forward, as BicycleParameters' optimized designs) are bicycles."""
    for lam in (0.0, -0.899, -1.5):
        assert bikejax.benchmark().replace(lam=lam).lam == lam
    assert bikejax.benchmark().replace(mB=85, mR=np.array([2, 3])).mB == 85  # integers are real numbers


def test_batched_validation_names_the_parameter():
    bike = bikejax.benchmark()
    with pytest.raises(InvalidParameterError, match="mR"):
        bike.replace(mR=np.array([2.0, -1.0]))
    with pytest.raises(InvalidParameterError, match="do not broadcast"):
        bike.replace(mR=np.ones(2), mF=np.ones(3))


def test_from_dict_errors_name_missing_and_unknown():
    values = bikejax.benchmark().to_dict()
    with pytest.raises(InvalidParameterError, match="missing parameter.*IFyy"):
        Benchmark.from_dict({k: v for k, v in values.items() if k != "IFyy"})
    with pytest.raises(InvalidParameterError, match="unknown parameter.*speed"):
        Benchmark.from_dict({**values, "speed": 5.0})
    assert Benchmark.from_dict(values) == bikejax.benchmark()


def test_traced_values_skip_validation():
    # inside jit a negative mass cannot be detected; the check happens at the boundary
    out = jax.jit(lambda m: bikejax.benchmark().replace(mB=m).mB * 2)(-1.0)
    assert out == -2.0


def test_a_batch_rebuilt_unchecked_flags_bad_members_and_gives_nan_speeds():
    """`jax.tree.map`/`unflatten` rebuild a batch without checks (module docstring of
    parameter_set): a member with IBxx < 0 is flagged by `valid()` and both its critical
    speeds are NaN (the capsize speed, which IBxx does not enter, was finite)."""
    bike = bikejax.benchmark()
    leaves = [np.array([v, -v]) if n == "IBxx" else np.array([v, v]) for n, v in bike.to_dict().items()]
    batch = jax.tree.unflatten(jax.tree.structure(bike), leaves)
    np.testing.assert_array_equal(batch.valid(), [True, False])
    weave, capsize = bikejax.critical_speeds(batch)
    assert weave[0] == pytest.approx(4.29238253634111, rel=1e-12) and np.isnan(weave[1])
    assert capsize[0] == pytest.approx(6.02426201538837, rel=1e-12) and np.isnan(capsize[1])
    with pytest.raises(InvalidParameterError, match="rear frame"):
        batch.validate()
