"""The constraint-projected integrator and the nonlinear runs of Pappalardo et al. 2021, Section 3.3.

Independent truth: the augmented index-1 solve of `_multibody.bicycle.accelerations`, the
constraint residual functions of `_bicycle`, the linear benchmark model, a DOP853
reference at rtol 1e-13, energy conservation, and the RK4 convergence slope. Compiled
functions are shared through module-level configurations (one compile per shape).
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import bikejax
from bikejax import RK4, bicycle, to_multibody
from bikejax._multibody import reduced
from bikejax._simulate import events, field, fixed, outputs

BENCH = bikejax.benchmark()
MB = to_multibody(BENCH)
RIG = reduced.rig(MB)
PARTS = bicycle.parts(MB)
SPEED = 5.0
SPIN = SPEED / MB.R_r


@pytest.fixture(scope="module")
def small_run():
    """Driven, v = 5 m/s, roll rate 1e-4 rad/s, 5 s at 1 ms, every step saved."""
    return bikejax.simulate(MB, SPEED, 5.0, roll_rate=1e-4, solver=RK4(dt=1e-3))


def _random_state(rng, mode):
    """A state with random angles and rates, its pitch on the front contact condition."""
    y = rng.normal(size=reduced.state_size(mode)) * np.array(
        [1, 1, 2, 0.3, 0.4, 0, 3, 3, 1, 1, 5][: reduced.state_size(mode)]
    )
    y[reduced.PITCH], _ = reduced.solve_pitch(RIG, y[reduced.LEAN], y[reduced.STEER], 0.0, 12)
    return jnp.asarray(y)


@pytest.mark.parametrize("mode", ["driven", "coast"])
@pytest.mark.slow
def test_accelerations_equal_the_augmented_index1_solve(mode):
    """q'' of the reduced equations (q' along the state's derivative) equals
    `_multibody.bicycle.accelerations` ([[M, A^T], [A, 0]] by Schur complement)."""
    rng = np.random.default_rng(1)
    coordinates = lambda y, spin: outputs.coordinates(RIG, y, spin, mode)  # noqa: E731
    derivative = lambda y, spin: reduced.derivative(RIG, tuple(y), spin, (0.0, 0.0), mode)  # noqa: E731

    @jax.jit
    def accelerations(y, spin):
        (q, qdot), (_, qddot) = jax.jvp(lambda x: coordinates(x, spin), (y,), (derivative(y, spin),))
        return q, qdot, qddot

    augmented = jax.jit(bicycle.accelerations, static_argnames=("mode",))
    for _ in range(3):
        y, spin = _random_state(rng, mode), jnp.asarray(SPIN + rng.normal())
        q, qdot, qddot = accelerations(y, spin)
        assert np.max(np.abs(bicycle.holonomic_residual(MB, q, mode="coast"))) < 1e-14
        assert np.max(np.abs(bicycle.velocity_constraint_residual(MB, q, qdot, mode="coast"))) < 1e-13
        reference, _ = augmented(MB, q, qdot, mode=mode)
        assert np.max(np.abs(qddot - reference)) < 1e-10 * np.max(np.abs(reference))


@pytest.mark.parametrize("mode", ["driven", "coast"])
@pytest.mark.slow
def test_scalar_and_array_forms_agree_and_the_jvp_matches_differences(mode):
    """The fast scalar form (the primal) equals the array form (its JVP), and that JVP
    matches central differences of the scalar form."""
    rng = np.random.default_rng(2)
    tau = (jnp.asarray(0.3), jnp.asarray(-0.2))
    scalar = jax.jit(lambda y, spin: reduced.derivative(RIG, tuple(y), spin, tau, mode))
    array = jax.jit(lambda y, spin: reduced.derivative_arrays(RIG, y, spin, jnp.stack(tau), mode))
    rates = jax.jit(lambda y, spin: reduced.rates(RIG, tuple(y), spin, mode))
    rates_array = jax.jit(lambda y, spin: reduced._rates_arrays(RIG, y, spin, mode))
    for _ in range(3):
        y, spin = _random_state(rng, mode), jnp.asarray(SPIN + rng.normal())
        for fast, reference in ((scalar, array), (rates, rates_array)):
            a, b = np.asarray(fast(y, spin)), np.asarray(reference(y, spin))
            assert np.max(np.abs(a - b)) < 1e-12 * np.max(np.abs(b))
        direction = jnp.asarray(rng.normal(size=y.shape))
        jvp = jax.jvp(scalar, (y, spin), (direction, jnp.zeros(())))[1]
        h = 1e-6
        difference = (scalar(y + h * direction, spin) - scalar(y - h * direction, spin)) / (2 * h)
        assert np.max(np.abs(jvp - difference)) < 1e-6 * np.max(np.abs(jvp))


@pytest.mark.slow
def test_small_perturbation_matches_linear_model(small_run):
    linear = bikejax.simulate_linear(BENCH, SPEED, 5.0, 1e-3, roll_rate=1e-4)
    assert small_run.result == bikejax.RESULTS.ok
    for name in ("roll", "steer"):
        nonlinear, lin = np.asarray(getattr(small_run, name)), np.asarray(getattr(linear, name))
        amplitude = np.max(np.abs(lin))
        assert np.max(np.abs(nonlinear - lin)) < 1e-3 * amplitude, name


def test_constraints_hold_at_every_step_and_drive_is_exact(small_run):
    assert np.max(np.asarray(small_run.constraint_residual)) < 1e-10
    qdot = np.asarray(small_run.qdot)
    spin = qdot[:, 5] - qdot[:, 11]
    assert np.max(np.abs(spin - SPIN)) < 1e-10 * SPIN
    q = np.asarray(small_run.q)
    assert np.max(np.abs(q[:, 5] - q[:, 11] - SPIN * np.asarray(small_run.t))) < 1e-9


@pytest.mark.slow
def test_coast_conserves_energy_and_speed_is_free():
    run = bikejax.simulate(MB, SPEED, 10.0, roll_rate=0.5, mode="coast", solver=RK4(dt=2e-3, save_every=50))
    assert run.result == bikejax.RESULTS.ok
    energy = np.asarray(run.energy)
    drift = np.max(np.abs(energy - energy[0])) / abs(energy[0])
    assert drift < 1e-9, drift
    assert np.max(np.asarray(run.constraint_residual)) < 1e-10
    speed = np.asarray(run.speed)
    assert np.ptp(speed) > 1e-4  # the forward speed changes when coasting ...
    # ... while kinetic plus potential energy does not (checked above)


# ----------------------------------------------------------------------- accuracy, order

_DRIVE = field.Drive(RIG, jnp.asarray(SPIN), jnp.zeros(2), "driven", "constant", "constant")
_NO_EVENTS = events.event_functions(jnp.asarray(1.0), (), jnp.asarray(SPIN))
_chain = jax.jit(lambda y, dt, t0: fixed.integrate_fixed(_DRIVE, y, dt, 1, 50, _NO_EVENTS, t0=t0))
_Y0 = field.initial_state(RIG, 0.0, 0.0, 0.5, 0.0, SPIN, "driven")


def _integrate_chained(dt: float, t_final: float):
    """(roll, steer) at t_final from roll rate 0.5, by 50-step calls of one compiled run."""
    y, t = _Y0, 0.0
    for _ in range(round(t_final / (50 * dt))):
        run = _chain(y, dt, t)
        y, t = run.y[-1], t + 50 * dt
        assert int(run.status) == 0
    return np.array([y[reduced.LEAN], y[reduced.STEER]])


def _reference(t_final: float):
    """DOP853 (rtol 1e-13) on the same state and equations of motion, from SciPy."""
    rhs = jax.jit(lambda y: reduced.derivative(RIG, tuple(y), SPIN, (0.0, 0.0), "driven"))
    sol = solve_ivp(
        lambda _, y: np.asarray(rhs(y)), (0, t_final), np.asarray(_Y0), method="DOP853", rtol=1e-13, atol=1e-13
    )
    return sol.y[[reduced.LEAN, reduced.STEER], -1]


@pytest.mark.slow
def test_accuracy_against_tight_reference_and_fourth_order_convergence():
    reference, short = _reference(5.0), _reference(1.0)
    dts = [0.02, 0.01, 0.005]
    errors = [np.max(np.abs(_integrate_chained(dt, 1.0) - short)) for dt in dts]
    slope = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    assert 3.6 < slope < 4.4, (errors, slope)
    run = bikejax.simulate(MB, SPEED, 5.0, roll_rate=0.5, solver=RK4(dt=1e-3, save_every=5000))
    accurate = np.max(np.abs(np.array([run.roll[-1], run.steer[-1]]) - reference))
    assert accurate < 1e-7, accurate


# ----------------------------------------------------------------------- events, turns


def test_capsizing_run_reports_fallen_and_freezes(small_run):
    run = bikejax.simulate(MB, 1.0, 5.0, roll=0.05, solver=RK4(dt=1e-3))  # far below the weave speed
    assert run.result == bikejax.RESULTS.fallen
    assert 0 < float(run.event_time) < 5.0
    after = np.asarray(run.t) >= float(run.event_time)
    assert np.all(np.abs(np.asarray(run.roll)[after]) > math.pi / 3)
    assert np.ptp(np.asarray(run.q)[after], axis=0).max() == 0.0  # frozen after the fall


def test_long_turn_with_steer_torque_stays_regular():
    # 5000 steps saved every step: the compiled run of `small_run` (a constant torque is traced)
    run = bikejax.simulate(MB, SPEED, 50.0, steer_torque=0.1, solver=RK4(dt=1e-2))
    assert run.result == bikejax.RESULTS.ok
    heading = np.asarray(run.heading)
    assert np.max(np.abs(heading)) > 2 * math.pi  # through 360 degrees
    assert np.max(np.asarray(run.constraint_residual)) < 1e-10
    assert np.all(np.isfinite(np.asarray(run.q)))
    # a steady turn: roll and steer settle
    assert np.ptp(np.asarray(run.roll)[-100:]) < 1e-3


@pytest.mark.slow
def test_vmap_over_initial_conditions_and_bicycles(small_run):
    bikes = jax.tree.map(lambda a, b: jnp.stack([a, b]), MB, MB)
    rates = jnp.array([1e-4, 0.3])
    batch = jax.vmap(lambda mb, r: bikejax.simulate(mb, SPEED, 5.0, roll_rate=r, solver=RK4(dt=1e-3)))(bikes, rates)
    assert batch.roll.shape == (2, 5001)
    np.testing.assert_allclose(batch.roll[0], small_run.roll, rtol=0, atol=1e-14)
    assert np.all(np.asarray(batch.status) == 0)


@pytest.mark.slow
def test_controller_torque_and_linear_counterpart():
    def controller(t, x):  # a PD roll-to-steer controller
        return 10.0 * x[0] + 2.0 * x[2]

    run = bikejax.simulate(MB, 3.0, 0.5, roll_rate=0.3, steer_torque=controller, solver=RK4(dt=1e-3, save_every=50))
    linear = bikejax.simulate_linear(BENCH, 3.0, 0.5, 1e-3, roll_rate=0.3, steer_torque=controller, save_every=50)
    assert run.roll.shape == linear.roll.shape == (11,)
    assert np.max(np.abs(np.asarray(run.roll) - np.asarray(linear.roll))) < 2e-3


# ----------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(roll_rate=float("nan")), "simulate: roll_rate must be finite"),
        (dict(speed=float("inf")), "simulate: speed must be finite"),
        (dict(dt=0.0), "RK4: dt must be > 0"),
        (dict(dt=-1e-3), "RK4: dt must be > 0"),
        (dict(t_final=1.0005), "simulate: t_final must be a multiple of dt"),
        (dict(mode="freewheel"), "simulate: mode"),
        (dict(save_every=3), "simulate: save_every must divide"),
        (dict(roll=1.2), "simulate: roll must satisfy"),
        (dict(steer_torque="left"), "simulate: steer_torque"),
    ],
)
def test_bad_inputs_raise_naming_the_argument(kwargs, message):
    args = dict(speed=SPEED, t_final=1.0, dt=1e-3, save_every=1) | kwargs
    solver = dict(dt=args.pop("dt"), save_every=args.pop("save_every"))
    with pytest.raises(ValueError, match=message):
        bikejax.simulate(MB, args.pop("speed"), args.pop("t_final"), solver=RK4(**solver), **args)


def test_cli_simulate_writes_csv_and_plot(tmp_path, capsys):
    from bikejax._cli import main

    csv_path, png_path = tmp_path / "run.csv", tmp_path / "run.png"
    argv = ["simulate", "--bike", "benchmark", "--speed", "5", "--roll-rate", "0.5", "--t-final", "5"]
    assert main([*argv, "--save-every", "1", "--csv", str(csv_path), "--plot", str(png_path)]) == 0
    out = capsys.readouterr().out
    assert "status              ok" in out and "max residual" in out
    assert len(csv_path.read_text().splitlines()) == 5002 and png_path.stat().st_size > 0
    assert main([*argv, "--dt", "0"]) == 2
    assert "bikejax: error: RK4: dt must be > 0" in capsys.readouterr().err
    # a huge t_final is one line naming max_steps (no abort); a fallen run says when it fell
    assert main([*argv, "--t-final", "1e7"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("bikejax: error: --t-final must") and "more than 1000000" in err[0], err
    fallen = ["simulate", "--speed", "1", "--roll", "0.05", "--t-final", "5", "--save-every", "1"]  # compiled above
    assert main(fallen) == 0
    out = capsys.readouterr().out
    assert "stopped at t = 1." in out and "status              fallen at t = 1." in out and "bicycle fell" in out
