"""`simulate_batch`: every solver, members that end on their own, and bad members flagged
(not run) while a bad value shared by the batch is refused, naming it; a value shared by
the batch runs as the same value given per run.

Independent truth: single `simulate` runs. The adaptive batches are chunks of one run
with 5 samples, the compiled program of `test_adaptive.py`."""

import jax
import numpy as np
import pytest

import bikejax
from bikejax import DOP853, RESULTS, RK4, to_multibody

BENCH = bikejax.benchmark()
MB = to_multibody(BENCH)


@pytest.mark.slow
def test_rk4_batch_equals_single_runs():
    rates = [0.2, 0.5]
    batch = bikejax.simulate_batch(MB, 5.0, 1.0, roll_rate=rates, solver=RK4(dt=0.01))
    assert batch.t.shape == (2, 101) and batch.energy.shape == (2, 101)  # diagnostics, as simulate with RK4
    for i, rate in enumerate(rates):
        single = bikejax.simulate(MB, 5.0, 1.0, roll_rate=rate, solver=RK4(dt=0.01))
        assert int(batch.status[i]) == int(single.status) == RESULTS.ok
        np.testing.assert_allclose(batch.roll[i], single.roll, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="simulate_batch: with RK4, t_final sets the number of steps"):
        bikejax.simulate_batch(MB, 5.0, [1.0, 2.0], solver=RK4(dt=0.01))


def _with_nan_trail(bike):
    """Two bicycles, the second with a NaN `H_f` (the fork geometry that sets the trail)."""
    leaves, treedef = jax.tree.flatten(bike)
    names = type(bike).names()
    return jax.tree.unflatten(treedef, [np.array([x, np.nan if n == "H_f" else x]) for n, x in zip(names, leaves)])


@pytest.mark.slow
def test_bad_members_are_flagged_and_the_others_run():
    """A negative t_final, a NaN roll rate, |roll| past the fall angle, a NaN trail:
    `invalid_input`, NaN samples, no steps; the good member runs as a single run."""
    t_final, rates, rolls = np.array([1.5, -1.5, 1.5, 1.5]), np.array([0.2, 0.2, np.nan, 0.2]), [0, 0, 0, 1.2]
    batch = bikejax.simulate_batch(MB, 2.0, t_final, roll_rate=rates, roll=rolls, saveat=5, chunk_size=1)
    assert [RESULTS(int(s)) for s in batch.status] == [RESULTS.ok] + [RESULTS.invalid_input] * 3
    assert np.all(np.isnan(batch.roll[1:])) and np.all(batch.steps[1:] == 0)
    single = bikejax.simulate(MB, 2.0, 1.5, roll_rate=0.2, saveat=5)
    np.testing.assert_allclose(batch.roll[0], single.roll, rtol=0, atol=1e-12)
    bikes = bikejax.simulate_batch(_with_nan_trail(MB), 2.0, 1.5, roll_rate=0.2, saveat=5, chunk_size=1)
    assert [RESULTS(int(s)) for s in bikes.status] == [RESULTS.ok, RESULTS.invalid_input]


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: bikejax.simulate_batch(MB, 5.0, -1.0), "simulate_batch: t_final must be finite and > 0"),
        (lambda: bikejax.simulate_batch(MB, np.array([]), 1.0), "simulate_batch: the batch is empty"),
        (lambda: bikejax.simulate_batch(MB, [5.0, 5.0], 1.0, chunk_size=2.5), "simulate_batch: chunk_size"),
        (lambda: bikejax.simulate_batch(MB, [5.0, 5.0], 1.0, chunk_size=True), "simulate_batch: chunk_size"),
        (lambda: bikejax.simulate_batch(MB, [np.nan, 5.0], [1.0, -1.0]), "simulate_batch: no member has valid"),
        (lambda: DOP853(rtol=np.array([1e-8, np.nan])), "DOP853: rtol must be finite"),
        (lambda: DOP853(max_steps=np.array([10, 0])), "DOP853: max_steps must be positive integers"),
        (lambda: bikejax.simulate_batch(MB, [5.0] * 2, [1.0] * 3), "simulate_batch: batched arguments disagree"),
    ],
)
def test_bad_shared_arguments_are_refused_naming_them(call, message):
    with pytest.raises(ValueError, match=message):
        call()


@pytest.mark.slow
def test_a_shared_bicycle_runs_as_the_same_bicycle_given_per_run():
    """A bicycle (and speed, solver) shared by the batch is one unbatched value in the
    compiled batch; given per run (arrays of equal values) it is batched: the runs agree,
    and a batch with nothing per run is a batch of one."""
    rates = [0.1, 0.2]
    shared = bikejax.simulate_batch(MB, 2.0, 1.5, roll_rate=rates, saveat=5)
    per_run = jax.tree.map(lambda x: np.full(2, x), MB)
    given = bikejax.simulate_batch(per_run, [2.0, 2.0], 1.5, roll_rate=rates, saveat=5)
    assert [RESULTS(int(s)) for s in shared.status] == [RESULTS.ok] * 2
    np.testing.assert_allclose(shared.roll, given.roll, rtol=0, atol=1e-13)
    np.testing.assert_allclose(shared.steer, given.steer, rtol=0, atol=1e-13)
    one = bikejax.simulate_batch(MB, 2.0, 1.5, roll_rate=0.2, saveat=5)
    assert one.roll.shape == (1, 5)
    np.testing.assert_allclose(one.roll[0], shared.roll[1], rtol=0, atol=1e-13)
