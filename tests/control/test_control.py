"""Control: the Riccati solver and LQR, lost controllability, controllers as parts."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from bicycleparameters.models import Meijaard2007WithFeedbackModel
from bicycleparameters.parameter_sets import Meijaard2007WithFeedbackParameterSet

import bikejax
from bikejax.control import (
    LQR,
    BalanceAssist,
    RiderController,
    SmoothStep,
    StateFeedback,
    controllability,
    lqr,
    observability,
)

GAINS = ("kTphi_phi", "kTphi_del", "kTphi_phid", "kTphi_deld", "kTdel_phi", "kTdel_del", "kTdel_phid", "kTdel_deld")
Q = np.diag([10.0, 2.0, 1.0, 0.5])
R = np.array([[0.3]])


def test_lqr_agrees_with_scipy_over_a_gain_schedule():
    bike = bikejax.benchmark()
    speeds = np.array([0.5, 1.41, 3.0, 6.0, 9.0])
    for inputs, RR in (("steer", R), (("roll", "steer"), np.diag([2.0, 0.3]))):
        result = lqr(bike, speeds, Q, RR, inputs=inputs)
        for i, v in enumerate(speeds):
            A, B = (np.asarray(x) for x in bikejax.state_space(bike, v))
            B = B[:, [1]] if inputs == "steer" else B
            P = scipy.linalg.solve_continuous_are(A, B, Q, RR)
            np.testing.assert_allclose(result.P[i], P, rtol=1e-10, atol=1e-10 * np.abs(P).max())
            np.testing.assert_allclose(result.K[i], np.linalg.solve(RR, B.T @ P), rtol=1e-10, atol=1e-10)
            closed = np.sort_complex(np.linalg.eigvals(A - B @ result.K[i]))
            np.testing.assert_allclose(np.sort_complex(result.eigenvalues[i]), closed, rtol=1e-9)
        assert bool(np.all(result.stabilizing))


def test_lqr_derivatives_match_finite_differences():
    """A directional derivative in (bicycle parameters, Q, R) of a scalar of P and K."""
    bike = bikejax.benchmark()

    def cost(trail, head_inertia, q, r):
        b = bike.replace(c=trail, IHzz=head_inertia)
        out = lqr(b, 4.0, q, r)
        return jnp.sum(out.P * jnp.arange(16.0).reshape(4, 4)) + jnp.sum(out.K**2)

    point = (jnp.asarray(bike.c), jnp.asarray(bike.IHzz), jnp.asarray(Q), jnp.asarray(R))
    grads = jax.grad(cost, argnums=(0, 1, 2, 3))(*point)
    rng = np.random.default_rng(0)
    sym = rng.normal(size=(4, 4))
    direction = (0.7, -0.4, sym + sym.T, np.array([[0.2]]))
    h = 1e-5
    up = cost(*(p + h * d for p, d in zip(point, direction)))
    down = cost(*(p - h * d for p, d in zip(point, direction)))
    fd = (up - down) / (2 * h)
    analytic = sum(jnp.sum(g * d) for g, d in zip(grads, direction))
    assert float(analytic) == pytest.approx(float(fd), rel=1e-7)


def _kalman_margin(bike, v, column=1):
    A, B = (np.asarray(x) for x in bikejax.state_space(bike, v))
    b = B[:, column]
    C = np.stack([b, A @ b, A @ A @ b, A @ A @ A @ b], 1)
    C = C / np.linalg.norm(C, axis=0)
    return np.linalg.svd(C, compute_uv=False)[-1]


def _golden_minimum(f, a, b, iterations=120):
    """Golden-section search to rounding (scipy's bounded search stops at sqrt(eps) relative)."""
    ratio = (np.sqrt(5.0) - 1) / 2
    for _ in range(iterations):
        c, d = b - ratio * (b - a), a + ratio * (b - a)
        if f(c) < f(d):
            b = d
        else:
            a = c
    return 0.5 * (a + b), f(0.5 * (a + b))


def test_lost_controllability_speeds_against_kalman_rank_on_a_grid():
    bike = bikejax.benchmark()
    grid = np.linspace(0.0, 10.0, 2001)
    margin = np.array([_kalman_margin(bike, v) for v in grid])
    minima = [i for i in range(1, len(grid) - 1) if margin[i] < margin[i - 1] and margin[i] < margin[i + 1]]
    refined = []
    for i in minima:
        v, fun = _golden_minimum(lambda v: _kalman_margin(bike, v), grid[i - 1], grid[i + 1])
        if fun < 1e-8:
            refined.append(v)
    result = controllability(bike, grid[::100])
    assert len(refined) == 2 and sum(s < 2.0 for s in result.speeds) == 2
    np.testing.assert_allclose(result.speeds, refined, rtol=1e-10)
    # the lost mode is an eigenvalue of A there
    for v, lam in zip(result.speeds, result.eigenvalues):
        eig = np.linalg.eigvals(np.asarray(bikejax.state_space(bike, v)[0]))
        assert np.min(np.abs(eig - lam)) < 1e-9 * abs(lam)
    assert result.stable.tolist() == [bool(np.real(lam) < 0) for lam in result.eigenvalues]
    assert result.margin.shape == (21,) and np.all(result.margin > 0)


def test_lost_controllability_speed_derivative_matches_finite_difference():
    bike = bikejax.benchmark()
    grid = np.linspace(0.0, 10.0, 11)
    grad = jax.grad(lambda b: controllability(b, grid).speeds[1])(bike)
    h = 1e-6
    fd = (controllability(bike.replace(c=bike.c + h), grid).speeds[1]
          - controllability(bike.replace(c=bike.c - h), grid).speeds[1]) / (2 * h)  # fmt: skip
    assert float(grad.c) == pytest.approx(float(fd), rel=1e-6)


def test_lost_observability_from_one_sensor_is_a_rank_loss():
    bike = bikejax.benchmark()
    grid = np.linspace(0.0, 10.0, 11)
    result = observability(bike, grid, sensors="roll_rate")
    assert len(result.speeds) >= 1
    for v in result.speeds:
        A = np.asarray(bikejax.state_space(bike, v)[0])
        c = np.array([0.0, 0.0, 1.0, 0.0])
        O = np.stack([c, c @ A, c @ A @ A, c @ A @ A @ A])
        assert np.linalg.svd(O / np.linalg.norm(O, axis=1)[:, None], compute_uv=False)[-1] < 1e-9
    pair = observability(bike, grid)  # roll rate and steer angle
    assert pair.speeds.shape == (0,) and np.all(pair.margin > 1e-3)


def _bicycleparameters_closed_loop(bike, v, K):
    values = {name: float(getattr(bike, name)) for name in bikejax.Benchmark.names()}
    values |= dict(zip(GAINS, np.asarray(K).ravel().tolist()), v=v)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = Meijaard2007WithFeedbackModel(Meijaard2007WithFeedbackParameterSet(values, True))
        A, _ = model.form_state_space_matrices()
    return np.sort_complex(np.linalg.eigvals(A))


@pytest.mark.parametrize("name", ["Benchmark", "Browser"])
def test_state_feedback_matches_bicycleparameters_closed_loop(name, measured_bikes):
    bike = measured_bikes[name]
    K = np.array([[1.5, -0.3, 2.0, 0.1], [4.0, 12.0, 1.2, 0.8]])
    speeds = np.array([1.0, 3.0, 5.0, 8.0])
    A, _ = bikejax.state_space(bikejax.Bicycle(bike, controller=StateFeedback(K)), speeds)
    for v, a in zip(speeds, np.asarray(A)):
        ours = np.sort_complex(np.linalg.eigvals(a))
        np.testing.assert_allclose(ours, _bicycleparameters_closed_loop(bike, v, K), rtol=1e-10, atol=1e-10)


def test_balance_assist_is_steer_feedback_on_roll_rate_below_v0():
    bike = bikejax.benchmark()
    assist = BalanceAssist(gain=8.0, v0=5.0)
    speeds = np.array([2.0, 4.0, 6.0])
    A, _ = bikejax.state_space(bikejax.Bicycle(bike, controller=assist), speeds)
    for v, a in zip(speeds, np.asarray(A)):
        K = np.zeros((2, 4))
        K[1, 2] = -8.0 * max(5.0 - v, 0.0)
        A_ref, _ = bikejax.state_space(bikejax.Bicycle(bike, controller=StateFeedback(K)), v)
        np.testing.assert_allclose(a, A_ref, rtol=1e-14, atol=1e-14)
    assert np.all(np.linalg.eigvals(np.asarray(A[1])).real < 0)  # stable at 4 m/s, below the weave speed


def test_lqr_part_is_the_regulator_at_each_speed():
    bike = bikejax.benchmark()
    speeds = np.array([1.0, 6.0])
    A, _ = bikejax.state_space(bikejax.Bicycle(bike, controller=LQR(Q, R)), speeds)
    expected = lqr(bike, speeds, Q, R).eigenvalues
    for a, e in zip(np.asarray(A), np.asarray(expected)):
        np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(a)), np.sort_complex(e), rtol=1e-10)


def test_rider_part_is_the_handling_closed_loop():
    bike = bikejax.benchmark()
    gains = bikejax.rider_gains(bike, 5.0)
    A, B = bikejax.state_space(bikejax.Bicycle(bike, controller=RiderController(gains)), 5.0)
    np.testing.assert_allclose(A, bikejax.closed_loop_matrix(bike, 5.0, gains), rtol=1e-13, atol=1e-12)
    assert B.shape == (8, 2)
    scheduled, _ = bikejax.state_space(bikejax.Bicycle(bike, controller=RiderController()), np.array([3.0, 5.0]))
    np.testing.assert_allclose(scheduled[1], A, rtol=1e-10, atol=1e-10)


def test_rider_commands_are_tracked_without_steady_error_in_the_linear_loop():
    """The command's column b: at the steady state of x' = A x + b r the lane (or, with the
    lateral loop open, the heading) equals the command r, every other state zero."""
    bike, v = bikejax.benchmark(), 5.0
    gains = bikejax.rider_gains(bike, v)
    for command, index, size in (("reference", 7, 8), ("heading", 6, 7)):  # heading: y is a free integrator
        rider = RiderController(gains, **{command: SmoothStep(1.0)})
        A, _ = bikejax.state_space(bikejax.Bicycle(bike, controller=rider), v)
        b = np.asarray(rider.command_input(bike, v))
        steady = np.linalg.solve(np.asarray(A)[:size, :size], -b[:size])
        np.testing.assert_allclose(steady, np.eye(size)[index], atol=1e-12)


def test_state_feedback_gains_are_named_parameters():
    model = bikejax.Bicycle(bikejax.benchmark(), controller=StateFeedback(np.arange(8.0).reshape(2, 4)))
    names = bikejax.parameter_names(model)
    assert names[-8:] == tuple(f"controller.{name}" for name in GAINS)  # BicycleParameters' names, row by row
    assert float(model.controller.kTdel_phid) == 6.0
    moved = model.controller.replace(kTphi_del=-1.0, kTdel_deld=9.0)
    np.testing.assert_array_equal(moved.K, [[0.0, -1.0, 2.0, 3.0], [4.0, 5.0, 6.0, 9.0]])
    with pytest.raises(AttributeError, match="kTphi_phi"):
        _ = StateFeedback(np.ones((1, 4))).kTphi_phi  # steer torque alone: no roll-torque gains
