"""The leaning rider in the absolute-coordinate reference model: a body and a joint more.
Its exact linearization against the closed form (itself checked against BicycleParameters),
its states, and its nonlinear equations of motion (energy, and the linear model at small
amplitude) with a plain fixed-step RK4 on `bicycle.accelerations`."""

import jax
import numpy as np
import pytest
import scipy.linalg
from bicycleparameters.parameter_dicts import mooreriderlean2012_browser_jason

import bikejax
from bikejax import bicycle


@pytest.fixture(scope="module")
def browser_jason():
    values = {k: v for k, v in mooreriderlean2012_browser_jason.items() if k != "v"}
    return bikejax.rider_lean_to_bicycle(bikejax.MooreRiderLean2012(**values))


@pytest.mark.slow
def test_linearize_is_the_closed_form(browser_jason):
    for stiffness, damping in ((0.0, 0.0), (128.0, 50.0)):
        bike = browser_jason.replace(rider=browser_jason.rider.replace(stiffness=stiffness, damping=damping))
        reference, closed = bikejax.linearize(bike), bikejax.linear_system(bike)
        assert isinstance(reference, bikejax.LinearSystem) and reference.M.shape == (3, 3)
        for name in reference._fields:
            expected = np.asarray(getattr(closed, name))
            np.testing.assert_allclose(getattr(reference, name), expected, rtol=0, atol=1e-10 * np.abs(expected).max())


@pytest.mark.slow
def test_states_place_the_upper_body_on_its_joint(browser_jason):
    q, qdot = bicycle.state(browser_jason, roll=0.1, steer=-0.2, lean=0.3, roll_rate=0.4, lean_rate=-0.5)
    assert q.shape == (30,)
    np.testing.assert_allclose(bicycle.roll_steer(browser_jason, q), [0.1, -0.2, 0.3], atol=1e-14)
    rates = jax.jvp(lambda x: bicycle.roll_steer(browser_jason, x), (q,), (qdot,))[1]
    np.testing.assert_allclose(rates, [0.4, 0.0, -0.5], atol=1e-13)
    assert np.abs(bicycle.holonomic_residual(browser_jason, q)).max() < 1e-12
    assert np.abs(bicycle.velocity_constraint_residual(browser_jason, q, qdot)).max() < 1e-12
    with pytest.raises(NotImplementedError, match="arms part"):
        bicycle.parts(browser_jason.replace(arms=_Arms()))


class _Arms:
    slot = "arms"


def _rk4(bike, dt, steps):
    """Fixed-step RK4 on the index-1 equations (coasting), no projection; energy and angles per step."""

    def f(y):
        return y[1], bicycle.accelerations(bike, *y)[0]

    def step(y, _):
        k1 = f(y)
        k2 = f(jax.tree.map(lambda a, b: a + 0.5 * dt * b, y, k1))
        k3 = f(jax.tree.map(lambda a, b: a + 0.5 * dt * b, y, k2))
        k4 = f(jax.tree.map(lambda a, b: a + dt * b, y, k3))
        y = jax.tree.map(lambda a, b1, b2, b3, b4: a + dt / 6 * (b1 + 2 * b2 + 2 * b3 + b4), y, k1, k2, k3, k4)
        return y, (bicycle.energy(bike, *y), bicycle.roll_steer(bike, y[0]))

    return jax.jit(lambda y: jax.lax.scan(step, y, None, steps)[1])


@pytest.mark.slow
def test_coasting_conserves_energy_and_small_motions_follow_the_linear_model(browser_jason):
    # lean spring without damping: nothing dissipates; weave is unstable at 5 m/s, so the
    # 10 s run reaches large angles (roll about 0.5 rad)
    bike = browser_jason.replace(rider=browser_jason.rider.replace(stiffness=128.0, damping=0.0))
    speed, dt, steps = 5.0, 2e-3, 5000
    spin = speed / float(bicycle.multibody_of(bike).R_r)
    run = _rk4(bike, dt, steps)
    y0 = bicycle.state(bike, roll_rate=0.05, lean_rate=0.1, rear_spin_rate=spin)
    energy, angles = run(y0)
    assert np.abs(np.asarray(angles)).max() > 0.3
    e0 = float(bicycle.energy(bike, *y0))
    assert np.abs(np.asarray(energy) - e0).max() < 1e-9 * abs(e0)
    # at 1e-6 rad/s the first 2 s are the linear model's motion (nonlinear terms ~1e-12 rad)
    amplitude = 1e-6
    _, angles = run(bicycle.state(bike, roll_rate=amplitude, lean_rate=amplitude, rear_spin_rate=spin))
    A = np.asarray(bikejax.state_space(bike, speed)[0])
    x0 = np.array([0.0, 0.0, 0.0, amplitude, 0.0, amplitude])
    times = dt * np.arange(1, 1001)
    linear = np.stack([scipy.linalg.expm(A * t) @ x0 for t in times])[:, :3]
    np.testing.assert_allclose(np.asarray(angles)[:1000], linear, rtol=0, atol=1e-4 * amplitude)
    assert np.abs(linear).max() > 0.1 * amplitude  # a motion well above the tolerance
