"""Passive arms on the linear model: the part, the composed stability analyses against the
bare bicycle's closed forms, and the arm stiffness at which the self-stable range closes."""

import jax
import numpy as np
import pytest

import bikejax

BENCH = bikejax.benchmark()
NO_ARMS = bikejax.Bicycle(BENCH, arms=bikejax.PassiveArms(stiffness=0.0, damping=0.0, inertia=0.0))
SPEEDS = np.array([0.5, 3.0, 4.5, 5.5, 8.0])


def arms(k=0.0, c=0.0, inertia=0.0):
    return bikejax.Bicycle(BENCH, arms=bikejax.PassiveArms(stiffness=k, damping=c, inertia=inertia))


def test_arms_are_a_checked_part_with_the_published_values():
    assert bikejax.PassiveArms.literature("pick_cole_tense").stiffness == 59.4
    assert bikejax.LITERATURE_ARMS["bulsink"] == (5.0, 0.9, 0.0)
    with pytest.raises(bikejax.InvalidParameterError, match="damping must be >= 0"):
        bikejax.PassiveArms(stiffness=1.0, damping=-0.1, inertia=0.0)
    with pytest.raises(bikejax.InvalidParameterError, match="name must be one of"):
        bikejax.PassiveArms.literature("relaxed")


def test_arms_add_their_terms_to_the_steer_row_of_the_state_space():
    # independent: M q'' + (v C1 + diag(0, c)) q' + (g K0 + v^2 K2 + diag(0, k)) q = 0
    k, c, inertia, v = 5.0, 0.9, 0.3, 4.0
    M, C1, K0, K2 = (np.asarray(x) for x in bikejax.canonical(BENCH))
    steer = np.diag([0.0, 1.0])
    M = M + inertia * steer
    expected = np.block(
        [
            [np.zeros((2, 2)), np.eye(2)],
            [-np.linalg.solve(M, BENCH.g * K0 + v * v * K2 + k * steer), -np.linalg.solve(M, v * C1 + c * steer)],
        ]
    )
    np.testing.assert_allclose(bikejax.state_matrix(arms(k, c, inertia), v), expected, rtol=1e-13, atol=1e-13)


def test_zero_arms_give_the_bare_bicycles_results():
    np.testing.assert_allclose(bikejax.eigenvalues(NO_ARMS, SPEEDS), bikejax.eigenvalues(BENCH, SPEEDS), atol=1e-13)
    bare, composed = bikejax.critical_speeds(BENCH), bikejax.critical_speeds(NO_ARMS)
    np.testing.assert_allclose(composed, bare, rtol=1e-13)
    np.testing.assert_allclose(
        bikejax.characteristic_polynomial(NO_ARMS, SPEEDS), bikejax.characteristic_polynomial(BENCH, SPEEDS), rtol=1e-13
    )


def test_composed_critical_speeds_are_where_an_eigenvalue_crosses_and_differentiate():
    bike = arms(2.0, 0.5, 0.05)
    weave, capsize = (float(x) for x in bikejax.critical_speeds(bike))
    assert 0 < weave < capsize
    for v in (weave, capsize):  # independent: LAPACK's eigenvalues of the state matrix
        assert abs(np.linalg.eigvals(np.asarray(bikejax.state_matrix(bike, v))).real.max()) < 1e-10
    grad = jax.grad(lambda b: bikejax.critical_speeds(b).weave)(bike)
    h = 1e-6
    moved = bike.replace(arms=bike.arms.replace(stiffness=2.0 + h))
    fd = (float(bikejax.critical_speeds(moved).weave) - weave) / h
    assert abs(float(grad.arms.stiffness) - fd) < 1e-5 * abs(fd)


def test_the_stable_range_shrinks_with_arm_stiffness_and_closes_at_an_exact_root():
    widths = [float(np.subtract(*bikejax.critical_speeds(arms(k))[::-1])) for k in (0.0, 2.0, 4.0)]
    assert widths[0] > widths[1] > widths[2] > 0
    closing = jax.jit(lambda b: bikejax.closing_value(b, "arms.stiffness", np.linspace(0.0, 20.0, 21)))
    bike = arms(c=0.5)
    k_close = float(closing(bike))
    assert 4.0 < k_close < 20.0
    below, above = (
        bikejax.critical_speeds(arms(k_close * 0.99, 0.5)),
        bikejax.critical_speeds(arms(k_close * 1.01, 0.5)),
    )
    assert below.capsize > below.weave and np.isnan(above.weave)
    # its derivatives, by the implicit function theorem, against central differences
    grad = jax.grad(closing)(bike)
    h = 1e-5
    for slot, field, change in (("arms", "damping", grad.arms.damping), ("base", "c", grad.base.c)):
        owner = getattr(bike, slot)
        value = getattr(owner, field)
        up = bike.replace(**{slot: owner.replace(**{field: value + h})})
        down = bike.replace(**{slot: owner.replace(**{field: value - h})})
        fd = (float(closing(up)) - float(closing(down))) / (2 * h)
        assert abs(float(change) - fd) < 1e-6 * max(1.0, abs(fd)), field


def test_the_damping_that_closes_the_stable_range_is_an_exact_root_with_its_derivative():
    closing = jax.jit(lambda b: bikejax.closing_value(b, "arms.damping", np.linspace(0.0, 2.0, 9)))
    bike = arms(5.2)  # below the undamped closing stiffness, 5.578 N m/rad
    c_close = float(closing(bike))
    assert 0.0 < c_close < 0.9  # Bulsink's damping, 0.9 N m s/rad, closes the range from 4.933 N m/rad
    below, above = (bikejax.critical_speeds(arms(5.2, f * c_close)) for f in (0.99, 1.01))
    assert below.capsize > below.weave and np.isnan(above.weave)
    h = 1e-5
    fd = (float(closing(arms(5.2 + h))) - float(closing(arms(5.2 - h)))) / (2 * h)
    np.testing.assert_allclose(float(jax.grad(closing)(bike).arms.stiffness), fd, rtol=1e-6)


@pytest.mark.slow
def test_zero_arms_run_and_turn_as_the_bare_bicycle():
    bare = bikejax.simulate(BENCH, 5.0, 0.5, roll_rate=0.3, saveat=6)
    composed = bikejax.simulate(NO_ARMS, 5.0, 0.5, roll_rate=0.3, saveat=6)
    for field in ("roll", "steer", "roll_rate", "steer_rate"):
        np.testing.assert_allclose(getattr(composed, field), getattr(bare, field), rtol=0, atol=1e-13)
    turn, bare_turn = bikejax.steady_turn(NO_ARMS, 0.1, 0.03), bikejax.steady_turn(BENCH, 0.1, 0.03)
    np.testing.assert_allclose(turn.steer_torque, bare_turn.steer_torque, rtol=0, atol=1e-13)
    np.testing.assert_allclose(turn.speed, bare_turn.speed, rtol=1e-13)


@pytest.mark.slow
def test_the_nonlinear_arms_agree_with_the_linear_model_conserve_energy_and_hold_a_turn():
    import scipy.linalg

    bike = arms(3.0, 0.0, 0.2)
    run = bikejax.simulate(bike, 5.0, 1.0, roll_rate=1e-4, mode="coast", solver=bikejax.RK4(dt=1e-3, save_every=100))
    energy = np.asarray(run.energy)
    assert np.ptp(energy) < 1e-12 * np.abs(energy).max()  # with the arms' 1/2 I_a steer_rate^2 + 1/2 k steer^2
    # small amplitude: the linear model's exp(A t) x0, independently of the nonlinear equations
    A = np.asarray(bikejax.state_matrix(bike, 5.0))
    linear = np.stack([scipy.linalg.expm(A * t) @ np.array([0.0, 0.0, 1e-4, 0.0]) for t in np.asarray(run.t)])
    np.testing.assert_allclose(np.stack([run.roll, run.steer], -1), linear[:, :2], rtol=0, atol=1e-9)
    # a steady turn of the bicycle with arms (its torque the rider's) is held by the nonlinear run
    damped = arms(3.0, 0.5, 0.2)
    turn = bikejax.steady_turn(damped, 0.1, 0.03)
    held = bikejax.simulate(damped, None, 0.5, turn=turn, saveat=3)
    np.testing.assert_allclose(held.steer, 0.03, atol=1e-9)
    # linearized about straight running, the nonlinear model with arms has the linear model's eigenvalues
    straight = bikejax.steady_turn_at_speed(damped, 4.0, 0.0)
    np.testing.assert_allclose(
        bikejax.turn_eigenvalues(damped, straight, mode="driven"), bikejax.eigenvalues(damped, 4.0)[0], atol=1e-9
    )


def test_a_parts_parameters_are_free_for_sweeps_and_optimize():
    bike = arms(c=0.9)
    swept = bikejax.sweep(bike, "arms.stiffness", np.array([0.0, 2.0]))
    np.testing.assert_allclose(swept.capsize[1], bikejax.critical_speeds(arms(2.0, 0.9)).capsize, rtol=1e-13)
    with pytest.raises(ValueError, match="unknown Bicycle on a Benchmark parameter"):
        bikejax.sweep(bike, "arms.mass", np.array([1.0]))
    result = bikejax.optimize(bike, bikejax.band_width, ["arms.damping"], bounds={"arms.damping": (0.1, 2.0)}, steps=1)
    assert result.bike.arms.damping != 0.9 and result.history.objective[1] < result.history.objective[0]
