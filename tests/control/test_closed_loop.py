"""Controllers in the loop of the nonlinear bicycle (`simulate`, `simulate_batch`)."""

import numpy as np
import pytest
import scipy.linalg

import bikejax
from bikejax._simulate.integrate import compiled
from bikejax.control import RiderController, SmoothStep, StateFeedback

K = np.array([[0.0, 0.0, 0.0, 0.0], [20.0, 2.0, 5.0, 0.5]])


@pytest.mark.slow
def test_rider_on_the_nonlinear_bicycle_agrees_with_the_linear_loop():
    """The relative error falls as the amplitude squared: the bicycle's mirror symmetry
    leaves no second-order term in the roll, so the error is of third order."""
    bike, v = bikejax.benchmark(), 5.0
    rider = RiderController(bikejax.rider_gains(bike, v))
    A, _ = bikejax.state_space(bikejax.Bicycle(bike, controller=rider), v)
    times = np.linspace(0.0, 3.0, 31)
    errors = []
    for kick in (0.02, 0.04):
        run = bikejax.simulate(bikejax.Bicycle(bike, controller=rider), v, 3.0, roll_rate=kick, saveat=times)
        assert run.result == bikejax.RESULTS.ok
        x0 = np.zeros(8)
        x0[2] = kick
        linear = np.array([scipy.linalg.expm(np.asarray(A) * t) @ x0 for t in times])
        np.testing.assert_allclose(run.controller_state[:, 0], linear[:, 4], atol=0.05 * np.abs(linear[:, 4]).max())
        errors.append(np.abs(run.roll - linear[:, 0]).max() / kick)
    assert errors[0] < 1e-3
    assert errors[1] / errors[0] == pytest.approx(4.0, rel=0.1)  # relative error ~ amplitude^2


@pytest.mark.slow
def test_gains_are_traced_and_batched():
    bike = bikejax.benchmark()
    before = None
    runs = []
    for scale in (1.0, 1.5):
        runs.append(bikejax.simulate(bikejax.Bicycle(bike, controller=StateFeedback(scale * K)), 3.0, 2.0,
                                     roll_rate=0.3, saveat=5))  # fmt: skip
        size = compiled("adaptive")._cache_size()
        before = size if before is None else before
    assert compiled("adaptive")._cache_size() == before  # new gains, no new compile
    assert not np.allclose(runs[0].roll, runs[1].roll)
    batch = bikejax.simulate_batch(
        bikejax.Bicycle(bike, controller=StateFeedback(np.stack([K, 1.5 * K]))), 3.0, 2.0, roll_rate=0.3, saveat=5
    )
    np.testing.assert_allclose(batch.roll, np.stack([runs[0].roll, runs[1].roll]), rtol=1e-9, atol=1e-12)


@pytest.mark.slow
def test_rider_holds_the_nonlinear_bicycle_at_large_amplitude_where_the_hqm_rider_exists():
    """Where the published rules give an admissible rider (its linear loops stable: the HQM's
    premise), the nonlinear bicycle recovers from kicks that tip it by 15-25 degrees; below
    the rules' range there is no rider."""
    bike = bikejax.benchmark()
    assert np.asarray(bikejax.rider_gains(bike, np.array([2.0, 4.0, 5.0, 8.0])).admissible).tolist() == [
        False, True, True, True]  # fmt: skip
    times = np.linspace(0.0, 12.0, 25)
    for v, kick in ((4.0, 0.7), (5.0, 1.3), (8.0, 2.0)):
        rider = RiderController(bikejax.rider_gains(bike, v))
        run = bikejax.simulate(bikejax.Bicycle(bike, controller=rider), v, 12.0, roll_rate=kick, saveat=times)
        roll = np.abs(run.roll)
        assert run.result == bikejax.RESULTS.ok
        assert np.degrees(roll.max()) > 14.0
        assert roll[times >= 10.0].max() < 0.3 * roll[(times >= 2.0) & (times <= 4.0)].max()  # decaying


@pytest.mark.slow
def test_rider_heading_loop_tracks_a_heading_command_on_the_nonlinear_bicycle():
    """With a heading command the lateral loop is open: the run settles on the commanded
    heading (the loop integrates the steer, so no steady error), and the linear loop's lateral
    position is a free integrator (an eigenvalue 0), every other mode decaying."""
    bike, v = bikejax.benchmark(), 5.0
    rider = RiderController(bikejax.rider_gains(bike, v), heading=SmoothStep(0.3, start=0.5, duration=1.5))
    model = bikejax.Bicycle(bike, controller=rider)
    run = bikejax.simulate(model, v, 12.0, saveat=13)
    assert run.result == bikejax.RESULTS.ok
    assert float(np.abs(run.heading).max()) > 0.33  # it overshoots: the response is not the command
    assert float(run.heading[-1]) == pytest.approx(0.3, abs=2e-3)
    eig = np.linalg.eigvals(np.asarray(bikejax.state_space(model, v)[0]))
    free = np.argmin(np.abs(eig))
    assert abs(eig[free]) < 1e-9
    assert np.all(np.delete(eig, free).real < 0)
