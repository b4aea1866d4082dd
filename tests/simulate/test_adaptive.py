"""The adaptive integrator: accuracy against fixed-step RK4, tolerance scaling, energy,
located events, statuses, one compile per kind of run, and the input checks.

Independent truth: classical RK4 at dt = 1 ms (error about 1e-11 rad here), energy
conservation when coasting, and the fixed-step run's fall time. The compiled runs are
shared: batches of three (`_BATCH`) and the default single run, so the file compiles a
handful of programs.
"""

import math
import types
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import load_measured

import bikejax
from bikejax import DOP853, RESULTS, RK4, to_multibody
from bikejax._core.precision import Float32InputWarning, Float64Error
from bikejax._simulate import integrate
from bikejax._simulate.arguments import SimulationError

MB = to_multibody(bikejax.benchmark())
SPEED = 5.0
with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # measured inertias slightly off the triangle inequality
    _BIKES = [MB, to_multibody(load_measured("Browser")), to_multibody(load_measured("Pista"))]
_BATCH = jax.tree.map(lambda *x: jnp.stack(x), *_BIKES)


def _fixed(mode):
    run = jax.vmap(
        lambda m: bikejax.simulate(
            m, SPEED, 5.0, roll_rate=0.5, mode=mode, solver=RK4(dt=1e-3, save_every=5000), diagnostics=False
        )
    )(_BATCH)
    assert np.all(np.asarray(run.status) == RESULTS.ok)
    return run


def _adaptive(bikes, rtol, mode="driven", **kwargs):
    """Final states of three runs, one compiled batch per mode (rtol traced)."""
    run = jax.vmap(
        lambda m, tol: bikejax.simulate(
            m, SPEED, 5.0, roll_rate=0.5, mode=mode, solver=DOP853(rtol=tol, atol=tol), saveat=1, **kwargs
        )
    )(bikes, jnp.asarray(rtol))
    assert np.all(np.asarray(run.status) == RESULTS.ok), run.status
    return run


def _angles(run):
    return np.stack([np.asarray(run.roll)[:, -1], np.asarray(run.steer)[:, -1]])


@pytest.mark.parametrize("mode", ["driven", "coast"])
@pytest.mark.slow
def test_adaptive_at_tight_tolerance_matches_rk4_on_three_bicycles(mode):
    """rtol 1e-10 against RK4 at dt = 1 ms over 5 s: benchmark, Browser, Pista."""
    fixed, adaptive = _fixed(mode), _adaptive(_BATCH, [1e-10] * 3, mode)
    error = np.max(np.abs(_angles(adaptive) - _angles(fixed)))
    assert error < 1e-8, error
    assert np.all(np.asarray(adaptive.steps) < 5000 / 5)  # far fewer steps than RK4


@pytest.mark.slow
def test_error_scales_with_the_tolerance():
    reference = _angles(_fixed("driven"))[:, 0]
    same = jax.tree.map(lambda x: jnp.stack([x] * 3), MB)
    run = _adaptive(same, [1e-5, 1e-7, 1e-9])
    errors = np.max(np.abs(_angles(run) - reference[:, None]), axis=0)
    assert np.all(np.diff(errors) < 0), errors
    slope = np.polyfit(np.log([1e-5, 1e-7, 1e-9]), np.log(errors), 1)[0]
    assert 0.6 < slope < 1.3, (errors, slope)
    steps = np.asarray(run.steps)
    assert np.all(np.diff(steps) > 0), steps


@pytest.mark.slow
def test_coasting_conserves_energy_at_tight_tolerance():
    run = bikejax.simulate(
        MB, SPEED, 10.0, roll_rate=0.5, mode="coast", solver=DOP853(rtol=1e-10, atol=1e-12), saveat=11, diagnostics=True
    )
    assert run.result == RESULTS.ok
    energy = np.asarray(run.energy)
    assert np.max(np.abs(energy - energy[0])) <= 1e-9 * abs(energy[0])
    assert np.max(np.asarray(run.constraint_residual)) < 1e-10  # the saved samples are projected too
    qdot, heading = np.asarray(run.qdot), -np.asarray(run.heading)
    along = qdot[:, 0] * np.cos(heading) + qdot[:, 1] * np.sin(heading)
    np.testing.assert_allclose(np.asarray(run.speed), along, rtol=0, atol=1e-12)


@pytest.fixture(scope="module")
def fall():
    """The default adaptive run (driven, rtol 1e-8) below the weave speed: it falls."""
    return bikejax.simulate(MB, 2.0, 5.0, roll=0.05)


def test_located_fall_time_matches_a_fine_fixed_step_run(fall):
    """RK4 at dt = 0.1 ms, its fall located on its continuous extension."""
    fixed = bikejax.simulate(MB, 2.0, 2.0, roll=0.05, solver=RK4(dt=1e-4, save_every=20_000), diagnostics=False)
    assert fall.result == fixed.result == RESULTS.fallen
    assert abs(float(fall.event_time) - float(fixed.event_time)) < 1e-6
    assert abs(abs(float(fall.roll[-1])) - math.pi / 3) < 1e-9  # stopped at the fall, not a step later
    after = np.asarray(fall.t) >= float(fall.event_time)
    assert np.all(np.asarray(fall.t)[after] == float(fall.event_time))  # later samples repeat it


@pytest.mark.slow
def test_changing_traced_arguments_does_not_recompile(fall):
    run = integrate.compiled("adaptive")
    before = run._cache_size()
    for kwargs in (
        dict(t_final=2.0),
        dict(speed=4.0),
        dict(roll_rate=0.3),
        dict(solver=DOP853(rtol=1e-6, atol=1e-9)),
        dict(solver=DOP853(max_steps=50)),
        dict(solver=DOP853(dt0=1e-3)),
        dict(fall_angle=1.0),
        dict(steer_torque=0.2),
        dict(turn=bikejax.steady_turn(MB, 0.05, 0.02), speed=None),
    ):
        args = dict(speed=2.0, t_final=5.0, roll=0.05) | kwargs
        if "turn" in args:
            del args["roll"]
        bikejax.simulate(MB, args.pop("speed"), args.pop("t_final"), **args)
    assert run._cache_size() == before


def test_max_steps_status_and_throw(fall):
    run = bikejax.simulate(MB, 2.0, 5.0, roll=0.05, solver=DOP853(max_steps=5))
    assert run.result == RESULTS.max_steps and int(run.steps) + int(run.rejected) == 5
    assert float(run.event_time) < 5.0 and np.all(np.isfinite(np.asarray(run.roll)))
    assert "max_steps" in run.message
    with pytest.raises(SimulationError, match="max_steps at t = .* maximum number of steps"):
        bikejax.simulate(MB, 2.0, 5.0, roll=0.05, solver=DOP853(max_steps=5), throw=True)
    assert bikejax.simulate(MB, 2.0, 5.0, roll=0.05, throw=True).result == RESULTS.fallen  # an answer


@pytest.mark.slow
def test_batch_members_end_independently_with_user_events(fall):
    """One batch: a fall, an uneventful run, a run stopped by a user event, and a NaN
    steer torque (traced, so only the run can tell)."""
    finish = bikejax.Event(lambda t, s: 20.0 - s.x, name="finish line")  # the rear contact 20 m ahead
    speeds, rolls = jnp.array([2.0, 3.5, 5.0, 5.0]), jnp.array([0.05, 0.0, 0.0, 0.0])
    rates, torques = jnp.array([0.0, 1e-3, 0.5, 0.0]), jnp.array([0.0, 0.0, 0.0, jnp.nan])
    batch = jax.vmap(
        lambda v, r, p, tau: bikejax.simulate(MB, v, 5.0, roll=r, roll_rate=p, steer_torque=tau, events=[finish])
    )(speeds, rolls, rates, torques)
    statuses = [RESULTS(int(s)) for s in batch.status]
    assert statuses == [RESULTS.fallen, RESULTS.ok, RESULTS.event, RESULTS.non_finite]
    assert list(np.asarray(batch.event_index)) == [-1, -1, 0, -1]
    assert abs(float(batch.event_time[0]) - float(fall.event_time)) < 1e-6  # (other steps, same tolerance)
    assert abs(float(batch.rear_contact[2, -1, 0]) - 20.0) < 1e-9  # stopped at the line
    assert 3.9 < float(batch.event_time[2]) < 4.1
    assert len(set(np.asarray(batch.steps[:3]).tolist())) == 3  # each run took its own steps
    with pytest.raises(TypeError, match=r"events\[0\] \(bad\).*real scalar"):
        bikejax.simulate(MB, 5.0, 1.0, events=[bikejax.Event(lambda t, s: "no", name="bad")])


@pytest.mark.slow
def test_steady_turn_start_holds_the_turn_and_a_turn_of_another_bicycle_is_refused():
    """turn=: an exact steady turn (`steady_turn`), restarted there, stays put; a turn that
    does not balance this bicycle (another bicycle's, or made up) is refused."""
    turn = bikejax.steady_turn(MB, 0.05, 0.02)
    run = bikejax.simulate(MB, None, 5.0, turn=turn)
    assert run.result == RESULTS.ok
    assert np.ptp(np.asarray(run.roll)) < 1e-6 and np.ptp(np.asarray(run.steer)) < 1e-6
    with pytest.raises(ValueError, match="leave out roll"):
        bikejax.simulate(MB, None, 5.0, turn=turn, roll=0.1)
    made_up = types.SimpleNamespace(roll=0.05, steer=0.02, spin_rate=float(turn.spin_rate) * 1.01, steer_torque=0.0)
    for wrong, bike in ((turn, _BIKES[1]), (made_up, MB)):
        with pytest.raises(ValueError, match="simulate: turn must balance the bicycle given"):
            bikejax.simulate(bike, None, 5.0, turn=wrong)


@pytest.mark.parametrize(
    "torque, error, message",
    [
        (lambda t, x: "1", TypeError, "real scalar"),
        (lambda t, x: x[:2], ValueError, "shape"),
        (lambda t, x: x[0] > 0, TypeError, "real number"),
    ],
)
def test_torque_functions_are_checked_when_traced(torque, error, message):
    with pytest.raises(error, match=f"steer_torque.*{message}"):
        bikejax.simulate(MB, SPEED, 1.0, steer_torque=torque)


@pytest.mark.parametrize(
    "entry",
    [
        lambda: bikejax.simulate(MB, SPEED, 1.0),
        lambda: bikejax.simulate_batch(MB, SPEED, [1.0, 2.0]),
        lambda: bikejax.simulate_linear(bikejax.benchmark(), SPEED, 1.0),
        lambda: bikejax.simulate_sweep(MB, "R_r", [0.3, 0.35]),
        lambda: bikejax.recovery_boundary(MB, [5.0]),
        lambda: DOP853(rtol=1e-6),
    ],
)
def test_float64_is_enforced_at_every_entry_point(entry):
    jax.config.update("jax_enable_x64", False)
    try:
        with pytest.raises(Float64Error, match=r'jax.config.update\("jax_enable_x64", True\)'):
            entry()
    finally:
        jax.config.update("jax_enable_x64", True)


def test_float32_input_warns():
    with pytest.warns(Float32InputWarning, match="simulate: roll_rate: 1 input.*float32 promoted"):
        bikejax.simulate(MB, 2.0, 5.0, roll=0.05, roll_rate=np.float32(0.1))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(t_final=-1.0), "simulate: t_final must be > 0"),
        (dict(saveat=[0.0, 2.0]), "simulate: saveat must not exceed t_final"),
        (dict(saveat=[1.0, 0.5]), "simulate: saveat must be"),
        (dict(speed=None), "simulate: speed"),
        (dict(roll_rate="0.1"), "simulate: roll_rate must be a real number"),
        (dict(solver=RK4(dt=1e-4), t_final=1e3), "simulate: t_final / dt = 1e\\+07 steps exceeds max_steps"),
        (dict(solver=RK4(dt=1e-3), saveat=5), "simulate: saveat is for the adaptive solvers"),
        (dict(solver="dop853"), "simulate: solver must be"),
        (dict(solver=DOP853(rtol=np.array([1e-6, 1e-7]))), "simulate: solver.rtol must be a scalar"),
        (dict(method="rk45"), "simulate: method"),
        (dict(save_every=10), "simulate: save_every is for fixed steps"),
        (dict(fall_angle=2.0), "simulate: fall_angle must satisfy"),
    ],
)
def test_bad_adaptive_inputs_raise_naming_the_argument(kwargs, message):
    args = dict(speed=SPEED, t_final=1.0) | kwargs
    with pytest.raises(ValueError, match=message):
        bikejax.simulate(MB, args.pop("speed"), args.pop("t_final"), **args)


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: DOP853(rtol=0.0), "DOP853: rtol must be > 0"),
        (lambda: DOP853(rtol=1e-16), "DOP853: rtol must be >= 1e-14"),
        (lambda: bikejax.Tsit5(atol=float("nan")), "Tsit5: atol must be finite"),
        (lambda: DOP853(dt0=-1.0), "DOP853: dt0 must be > 0"),
        (lambda: DOP853(max_steps=0), "DOP853: max_steps must be a positive integer"),
        (lambda: DOP853(max_steps=2.5), "DOP853: max_steps must be a positive integer"),
        (lambda: RK4(dt=True), "RK4: dt must be a real number"),
        (lambda: RK4(dt=1e-3, save_every=0), "RK4: save_every must be a positive integer"),
        (lambda: RK4(dt=1e-3, unroll=1.5), "RK4: unroll must be a positive integer"),
    ],
)
def test_solvers_check_their_arguments_at_construction(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_solvers_are_pytrees_whose_numbers_are_traced():
    solver = DOP853(rtol=1e-6, atol=1e-9)
    leaves, treedef = jax.tree.flatten(solver)
    assert [float(x) for x in leaves] == [1e-6, 1e-9, 1e-2, 1e6]
    doubled = jax.tree.unflatten(treedef, [2 * x for x in leaves])
    assert type(doubled) is DOP853 and float(doubled.rtol) == 2e-6
    rk4 = RK4(dt=1e-3, save_every=10)
    assert jax.tree.leaves(rk4) == [rk4.dt] and jax.tree.structure(rk4) != jax.tree.structure(RK4(dt=1e-3))
    with pytest.raises(AttributeError, match="immutable"):
        solver.rtol = 1.0


@pytest.mark.slow
def test_simulate_batch_equals_single_runs_with_a_number_of_samples():
    """`simulate_batch` in chunks (of 1 here, with padding) gives each run as `simulate`
    does, `saveat=5` samples each, and every run its own status (one falls)."""
    rates = [0.2, 3.0]
    batch = bikejax.simulate_batch(MB, 2.0, 1.5, roll_rate=rates, saveat=5, chunk_size=1)
    assert batch.t.shape == (2, 5)
    for i, rate in enumerate(rates):
        single = bikejax.simulate(MB, 2.0, 1.5, roll_rate=rate, saveat=5)
        assert int(batch.status[i]) == int(single.status)
        np.testing.assert_allclose(batch.roll[i], single.roll, rtol=0, atol=1e-12)
    assert [RESULTS(int(s)) for s in batch.status] == [RESULTS.ok, RESULTS.fallen]


def test_a_nan_event_condition_stops_the_run_as_non_finite():
    never = bikejax.Event(lambda t, s: s.x * jnp.nan, name="NaN")
    run = bikejax.simulate(MB, SPEED, 1.0, saveat=1, events=[never])
    assert run.result == RESULTS.non_finite and float(run.event_time) == 0.0


def test_a_failed_projection_reports_the_time_of_the_last_state():
    """RK4 at a quarter second from a roll-rate kick of 3 rad/s: the second step lands off
    the reach of the pitch's Newton iterations."""
    run = bikejax.simulate(MB, SPEED, 2.0, roll_rate=3.0, solver=RK4(dt=0.25), diagnostics=False)
    assert run.result == RESULTS.projection_failed
    assert float(run.event_time) == float(run.t[-1]) == 0.25
