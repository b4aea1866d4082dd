"""Design through simulation: reverse mode through a nonlinear closed-loop run."""

import jax
import jax.numpy as jnp
import pytest

import bikejax
from bikejax.control import StateFeedback, closed_loop_cost


@pytest.mark.slow
def test_closed_loop_cost_gradient_in_gains_and_bicycle_matches_finite_differences():
    bike = bikejax.benchmark()
    K = jnp.array([[0.0, 0.0, 0.0, 0.0], [20.0, 2.0, 5.0, 0.5]])

    def cost(K, trail):
        model = bikejax.Bicycle(bike.replace(c=trail), controller=StateFeedback(K))
        return closed_loop_cost(model, 3.0, 1.0, dt=0.02)

    gK, gc = jax.grad(cost, argnums=(0, 1))(K, jnp.asarray(bike.c))
    h = 1e-5
    fd_K = (cost(K.at[1, 2].add(h), bike.c) - cost(K.at[1, 2].add(-h), bike.c)) / (2 * h)
    fd_c = (cost(K, bike.c + h) - cost(K, bike.c - h)) / (2 * h)
    assert float(gK[1, 2]) == pytest.approx(float(fd_K), rel=1e-6)
    assert float(gc) == pytest.approx(float(fd_c), rel=1e-6)
    assert float(jnp.abs(gK[0]).max()) > 0  # the roll-torque row is in the loop too
