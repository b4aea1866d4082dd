"""The linear model of the bicycle with a leaning rider (Moore 2012) against BicycleParameters'
`MooreRiderLean2012Model`, the rigid-rider limit, its derivatives and its lean mode."""

import jax
import numpy as np
import pytest
from bicycleparameters.models import MooreRiderLean2012Model
from bicycleparameters.parameter_dicts import mooreriderlean2012_browser_jason
from bicycleparameters.parameter_sets import MooreRiderLean2012ParameterSet

import bikejax

# BicycleParameters' 12 states q1 q2 q3 q4 q6 q7 q8 q9 u4 u6 u7 u9: roll q4, steer q7, lean q9
# and their rates u4, u7, u9 (the others are ignorable or, u6, constant).
ROLL_STEER_LEAN = [3, 5, 7, 8, 10, 11]


@pytest.fixture(scope="module")
def browser_jason():
    values = {k: v for k, v in mooreriderlean2012_browser_jason.items() if k != "v"}
    return bikejax.rider_lean_to_bicycle(bikejax.MooreRiderLean2012(**values))


@pytest.mark.parametrize("stiffness, damping", [(0.0, 0.0), (128.0, 50.0)])
def test_state_space_is_bicycleparameters_rider_lean_model(browser_jason, stiffness, damping):
    bike = browser_jason.replace(rider=browser_jason.rider.replace(stiffness=stiffness, damping=damping))
    theirs = MooreRiderLean2012Model(MooreRiderLean2012ParameterSet(dict(mooreriderlean2012_browser_jason)))
    for speed in (0.5, 2.0, 4.0, 6.0, 9.0):
        A_bp, B_bp = theirs.form_state_space_matrices(v=speed, k9=stiffness, c9=damping)
        A, B = bikejax.state_space(bike, speed)
        A_bp, B_bp = A_bp[np.ix_(ROLL_STEER_LEAN, ROLL_STEER_LEAN)], B_bp[ROLL_STEER_LEAN]
        np.testing.assert_allclose(A, A_bp, rtol=0, atol=1e-10 * np.abs(A_bp).max())
        np.testing.assert_allclose(B, B_bp, rtol=0, atol=1e-10 * np.abs(B_bp).max())


def test_roll_steer_block_is_the_rigid_rider_bicycle(browser_jason):
    system = bikejax.linear_system(browser_jason)
    rigid = bikejax.linear_system(bikejax.rigid_rider(browser_jason))
    assert system.M.shape == (3, 3) and system.F.shape == (3, 3)
    for name in ("M", "C1", "K0", "K2"):
        np.testing.assert_allclose(getattr(system, name)[:2, :2], getattr(rigid, name), rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(system.K, np.diag([0.0, 0.0, 0.0]))  # k9 = c9 = 0 in this set
    np.testing.assert_array_equal(system.F, np.eye(3))


def test_lean_stiffness_and_damping_enter_only_the_lean_entries(browser_jason):
    bike = browser_jason.replace(rider=browser_jason.rider.replace(stiffness=128.0, damping=50.0))
    system = bikejax.linear_system(bike)
    np.testing.assert_array_equal(system.K, np.diag([0.0, 0.0, 128.0]))
    np.testing.assert_array_equal(system.C0, np.diag([0.0, 0.0, 50.0]))


def test_derivatives_in_the_riders_parameters_are_exact(browser_jason):
    def growth(rider_values):
        bike = browser_jason.replace(rider=browser_jason.rider.replace(**rider_values))
        return jax.numpy.max(jax.numpy.linalg.eigvals(bikejax.state_space(bike, 5.0)[0]).real)

    at = {"stiffness": 128.0, "damping": 50.0, "axis_z": -1.0114}
    grad = jax.grad(growth)(at)
    for name, value in at.items():
        step = 1e-6 * max(1.0, abs(value))
        fd = (growth({**at, name: value + step}) - growth({**at, name: value - step})) / (2 * step)
        np.testing.assert_allclose(grad[name], fd, rtol=1e-6, err_msg=name)


def test_the_lean_mode_is_a_fast_inverted_pendulum_that_de_lorenzos_values_stabilize(browser_jason):
    def eigenvalues(bike, speed):
        return np.linalg.eigvals(np.asarray(bikejax.state_space(bike, speed)[0]))

    speeds = np.linspace(1.0, 10.0, 10)
    free = [eigenvalues(browser_jason, v).real.max() for v in speeds]
    # Moore 2012: a time to double of about a tenth of a second, nearly constant with speed
    assert min(free) > 6.9 and max(free) < 7.5
    held = browser_jason.replace(rider=browser_jason.rider.replace(stiffness=128.0, damping=50.0))
    stable = [v for v in speeds if eigenvalues(held, v).real.max() < 0]
    assert stable == [5.0, 6.0]  # the stable speed range restored (Moore 2012, "Leaning rider extension")


def test_a_batch_of_stiffnesses_is_bicycleparameters_gallery_sweep(browser_jason):
    # BicycleParameters' gallery: the lean stiffness from 0 to 300 N m/rad at 5.5 m/s, damping 50
    stiffness = np.linspace(0.0, 300.0, 7)
    bike = browser_jason.replace(rider=browser_jason.rider.replace(stiffness=stiffness, damping=50.0))
    A, B = bikejax.state_space(bike, 5.5)
    theirs = MooreRiderLean2012Model(MooreRiderLean2012ParameterSet(dict(mooreriderlean2012_browser_jason)))
    A_bp, B_bp = theirs.form_state_space_matrices(v=5.5, k9=stiffness, c9=50.0)
    A_bp, B_bp = A_bp[:, ROLL_STEER_LEAN][:, :, ROLL_STEER_LEAN], B_bp[:, ROLL_STEER_LEAN]
    assert A.shape == (7, 6, 6) and B.shape == (7, 6, 3)
    np.testing.assert_allclose(A, A_bp, rtol=0, atol=1e-10 * np.abs(A_bp).max())
    np.testing.assert_allclose(B, B_bp, rtol=0, atol=1e-10 * np.abs(B_bp).max())


def test_critical_speeds_are_exact_roots_of_the_sixth_degree_conditions(browser_jason):
    held = browser_jason.replace(rider=browser_jason.rider.replace(stiffness=128.0, damping=50.0))
    weave, capsize = (float(x) for x in bikejax.critical_speeds(held))
    assert 4.0 < weave < 5.0 and 6.0 < capsize < 8.0  # the range of the 1 m/s grid above, found exactly

    def largest_real_part(v):  # independent: LAPACK's eigenvalues of the 6 x 6 state matrix
        return np.linalg.eigvals(np.asarray(bikejax.state_space(held, v)[0])).real.max()

    assert abs(largest_real_part(weave)) < 1e-10 and abs(largest_real_part(capsize)) < 1e-10
    assert largest_real_part(0.999 * weave) > 0 > largest_real_part(1.001 * weave)
    assert largest_real_part(0.999 * capsize) < 0 < largest_real_part(1.001 * capsize)

    # the derivative in the lean stiffness, by the implicit function theorem, against central differences
    def weave_at(k):
        return bikejax.critical_speeds(held.replace(rider=held.rider.replace(stiffness=k))).weave

    h = 1e-4
    fd = (float(weave_at(128.0 + h)) - float(weave_at(128.0 - h))) / (2 * h)
    np.testing.assert_allclose(float(jax.grad(weave_at)(128.0)), fd, rtol=1e-6)
