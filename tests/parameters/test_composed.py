"""The composed bicycle: slots, pytree behaviour, and the linear model of a bare base."""

import jax
import numpy as np
import pytest

import bikejax


def test_bare_base_state_space_is_the_state_matrix_with_torque_inputs():
    bench = bikejax.benchmark()
    for model in (bench, bikejax.Bicycle(bench), bikejax.Bicycle(bikejax.to_multibody(bench))):
        A, B = bikejax.state_space(model, 4.0)
        np.testing.assert_allclose(A, bikejax.state_matrix(bench, 4.0), rtol=0, atol=1e-12)
        M = np.asarray(bikejax.linear_model(bench).M)
        np.testing.assert_allclose(B[2:], np.linalg.inv(M), rtol=1e-13)
        np.testing.assert_array_equal(B[:2], 0.0)


def test_parts_are_traced_leaves_and_slots_are_checked():
    bike = bikejax.Bicycle(bikejax.benchmark())
    assert jax.tree_util.tree_structure(bike).num_leaves == len(bikejax.Benchmark.names())
    doubled = jax.tree.map(lambda x: 2 * x, bike)
    assert isinstance(doubled, bikejax.Bicycle) and doubled.base.w == 2 * bike.base.w
    with pytest.raises(bikejax.InvalidParameterError, match="arms must be a part for the arms slot"):
        bikejax.Bicycle(bikejax.benchmark(), arms=bikejax.benchmark())
    with pytest.raises(bikejax.InvalidParameterError, match="unknown slot"):
        bike.replace(tyre=None)
    with pytest.raises(bikejax.InvalidParameterError, match="base must be a Benchmark or a Multibody"):
        bikejax.Bicycle(None)
