"""The linear model with laterally slipping tyres: its no-slip limit is the Whipple model
(the projection exactly, the eigenvalues and critical speeds at first order in the tyre's
compliance), the heading drops out, and the Magic Formula enters at the static loads."""

import jax
import numpy as np
import pytest
import scipy.optimize

import bikejax
from bikejax._multibody import slip
from bikejax._parameters.wheels import static_loads

KICKPLATE = bikejax.LinearTyre(cornering=11.46, camber=0.573, aligning=0.0, relaxation=0.175)


@pytest.fixture(scope="module")
def model():
    return slip.slip_model(bikejax.benchmark())


def stiffened(k: float) -> bikejax.LinearTyre:
    """The kickplate tyre with its cornering coefficient times k and relaxation length over k."""
    return KICKPLATE.replace(cornering=KICKPLATE.cornering * k, relaxation=KICKPLATE.relaxation / k)


def no_slip_projection(model):
    """(M, C1, K0, K2) of the slip model with v_y = S q' + v T q = 0 imposed at both contacts
    (the lateral forces are then constraint forces, and drop out of the admissible directions)."""
    select = np.eye(4)[:2]
    inverse = np.linalg.inv(np.concatenate([np.asarray(model.slip_rate), select]))
    N = inverse[:, 2:]  # q' = N (roll, steer)' + v W q
    W = -inverse[:, :2] @ np.asarray(model.slip_angle)
    M, C1, K0, K2 = (np.asarray(x) for x in model[:4])
    np.testing.assert_allclose(N.T @ np.asarray(model.forces)[:, :2], 0.0, atol=1e-12)  # F_y: no work
    return N.T @ M @ N, N.T @ (M @ W + C1) @ N, N.T @ K0 @ N, N.T @ (M @ W @ W + C1 @ W + K2) @ N


def test_no_slip_projection_is_the_whipple_model(model):
    projected = no_slip_projection(model)
    for name, ours, theirs in zip(("M", "C1", "K0", "K2"), projected, bikejax.canonical(bikejax.benchmark())):
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12, err_msg=name)


def test_heading_and_lateral_position_enter_only_through_the_lateral_velocity(model):
    """The equations are invariant under a shift of y and a rigid change of heading: no
    stiffness on y, and psi enters the slip only as y' - v psi (at both contacts)."""
    for matrix in (model.K0, model.K2):
        np.testing.assert_allclose(np.asarray(matrix)[:, 2:], 0.0, atol=1e-12)
    np.testing.assert_allclose(model.slip_rate[:, 2], 1.0, rtol=1e-14)
    np.testing.assert_allclose(model.slip_angle[:, 3], -1.0, rtol=1e-14)
    np.testing.assert_allclose(model.slip_angle[:, 2], 0.0, atol=1e-14)
    np.testing.assert_allclose(model.camber[:, 0], 1.0, rtol=1e-14)  # leaning right: positive camber


def weave_and_capsize(tyre: bikejax.LinearTyre) -> tuple[float, float]:
    """Critical speeds of the slip model: where the slow complex pair (|imag| < 20 rad/s)
    and the slow real root (det A changes sign) cross the imaginary axis."""
    bench = bikejax.benchmark()

    def eig(v):
        return np.linalg.eigvals(np.asarray(slip.slip_state_space(bench, tyre, tyre, v)[0]))

    def weave(v):
        e = eig(v)
        return np.max(e[(np.abs(e.imag) > 1e-9) & (np.abs(e.imag) < 20)].real)

    def capsize(v):
        return np.linalg.det(np.asarray(slip.slip_state_space(bench, tyre, tyre, v)[0]))

    return scipy.optimize.brentq(weave, 3.0, 5.5, xtol=1e-13), scipy.optimize.brentq(capsize, 5.0, 8.0, xtol=1e-13)


def test_stiff_tyres_converge_to_the_whipple_model_at_first_order():
    bench = bikejax.benchmark()
    whipple = np.sort_complex(np.asarray(bikejax.eigenvalues(bench, [5.0])[0]))
    speeds = bikejax.critical_speeds(bench)
    assert (float(speeds.weave), float(speeds.capsize)) == pytest.approx((4.2924, 6.0243), abs=1e-4)
    factors = (10.0, 100.0, 1000.0)
    eigen_errors, speed_errors = [], []
    for k in factors:
        A, _ = slip.slip_state_space(bench, stiffened(k), stiffened(k), 5.0)
        e = np.linalg.eigvals(np.asarray(A))
        slow = np.sort_complex(e[np.abs(e) < 50])  # the Whipple modes; the tyre modes are faster than v / sigma
        assert slow.shape == (4,)
        eigen_errors.append(np.max(np.abs(slow - whipple)))
        weave, capsize = weave_and_capsize(stiffened(k))
        speed_errors.append(max(abs(weave - float(speeds.weave)), abs(capsize - float(speeds.capsize))))
    for errors in (eigen_errors, speed_errors):
        rates = np.log10(np.array(errors[:-1]) / np.array(errors[1:]))  # per decade of stiffness
        np.testing.assert_allclose(rates, 1.0, atol=0.05)  # first order in 1 / k
    assert eigen_errors[-1] < 2e-3 and speed_errors[-1] < 1e-3, (eigen_errors, speed_errors)


def test_magic_formula_part_linearizes_at_the_static_loads():
    bench = bikejax.benchmark()
    loads = np.asarray(static_loads(bench))
    mass = bench.mR + bench.mB + bench.mH + bench.mF
    assert loads.sum() == pytest.approx(mass * bench.g, rel=1e-14)
    moment = bench.g * (bench.mB * bench.xB + bench.mH * bench.xH + bench.mF * bench.w)
    assert loads[1] * bench.w == pytest.approx(moment, rel=1e-14)
    tyre = bikejax.schwalbe_t03(300)
    part = bikejax.Tyres(tyre)
    rear, front = part.linear_laws(bench)
    assert float(rear.cornering) * loads[0] == pytest.approx(float(tyre.cornering_stiffness(loads[0])), rel=1e-14)
    assert float(front.aligning) * loads[1] == pytest.approx(float(tyre.aligning_stiffness(loads[1])), rel=1e-14)
    A, B = bikejax.state_space(bikejax.Bicycle(bench, tyres=part), 5.0)
    ours, _ = slip.slip_state_space(bench, rear, front, 5.0)
    np.testing.assert_allclose(A, ours, rtol=1e-14)
    assert A.shape == (10, 10) and B.shape == (10, 2) and len(bikejax.SLIP_STATES) == 10
    # the torques act on the rates (roll, steer, lateral, yaw), never directly on the angles or the tyre loads
    np.testing.assert_array_equal(np.asarray(B)[[0, 1, 6, 7, 8, 9]], 0.0)
    # differentiable in the tyre's parameters (cheap: the linearization does not depend on them)
    trace = lambda c: np.trace(slip.slip_state_space(bench, KICKPLATE.replace(cornering=c), KICKPLATE, 5.0)[0])  # noqa: E731
    gradient = jax.grad(
        lambda c: jax.numpy.trace(
            slip.slip_state_space(
                bench,
                bikejax.LinearTyre.traced(cornering=c, camber=0.573, aligning=0.0, relaxation=0.175),
                KICKPLATE,
                5.0,
            )[0]
        )
    )(11.46)
    assert float(gradient) == pytest.approx((trace(11.46 + 1e-4) - trace(11.46 - 1e-4)) / 2e-4, rel=1e-6)


def test_other_parts_are_refused_with_tyres():
    class Wheels:
        slot = "wheels"

        def linear_terms(self, system, bicycle):
            return system

    bike = bikejax.Bicycle(bikejax.benchmark(), wheels=Wheels(), tyres=bikejax.Tyres(KICKPLATE))
    with pytest.raises(NotImplementedError, match="does not yet combine with the wheels part"):
        bikejax.state_space(bike, 5.0)


@pytest.mark.slow
def test_slip_on_toroidal_wheels_projects_onto_the_crowned_model():
    """The slip model with crowns (the contact point and its material velocity from the torus)
    reduces, with the lateral no-slip constraints imposed, to the closed-form crowned model."""
    bench, wheels = bikejax.toroidal_benchmark()
    crowned = bikejax.Bicycle(bench, wheels=wheels)
    projected = no_slip_projection(slip.slip_model(crowned))
    system = bikejax.linear_system(crowned)
    for name, ours, theirs in zip(("M", "C1", "K0", "K2"), projected, (system.M, system.C1, system.K0, system.K2)):
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12, err_msg=name)
    A, _ = bikejax.state_space(bikejax.Bicycle(bench, wheels=wheels, tyres=bikejax.Tyres(KICKPLATE)), 5.0)
    assert A.shape == (10, 10)
