"""The constraint-projected integrator and the nonlinear runs of seed Section 3.3.

Independent truth: the augmented index-1 solve of `_bicycle.accelerations`, the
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
from bikejax import _bicycle as bicycle
from bikejax import _integrate as integrate
from bikejax._multibody_parameters import to_multibody

BENCH = bikejax.benchmark()
MB = to_multibody(BENCH)
MODEL = integrate._model(MB)
SPEED = 5.0
SPIN = SPEED / MB.R_r


@pytest.fixture(scope="module")
def small_run():
    """Driven, v = 5 m/s, roll rate 1e-4 rad/s, 5 s at 1 ms, every step saved."""
    return bikejax.simulate(MB, SPEED, 5.0, 1e-3, roll_rate=1e-4)


@pytest.mark.parametrize("mode", ["driven", "coast"])
def test_accelerations_equal_the_augmented_index1_solve(mode):
    """Null-space q'' equals _bicycle.accelerations ([[M, A^T], [A, 0]] by Schur complement)."""
    rng = np.random.default_rng(1)
    derivatives = jax.jit(integrate._derivatives, static_argnums=(4,))
    augmented = jax.jit(bicycle.accelerations, static_argnames=("mode",))
    for _ in range(2):
        p = jnp.asarray(rng.normal(size=8) * np.array([1, 1, 2, 0.3, 0.4, 0, 3, 3]))
        p = integrate._initial_p(MODEL, p)
        u = jnp.asarray(rng.normal(size=3) * np.array([1, 1, 5]) + np.array([0, 0, SPIN]))
        q, qdot = integrate._velocity(MODEL, p, u, mode, jnp.asarray(u[2]))
        assert np.max(np.abs(bicycle.holonomic_residual(MB, q, mode="coast"))) < 1e-14
        assert np.max(np.abs(bicycle.velocity_constraint_residual(MB, q, qdot, mode="coast"))) < 1e-13
        qdd, _, _ = derivatives(MODEL, MODEL.gravity, p, u, mode, u[2], jnp.zeros(2))
        reference, _ = augmented(MB, q, qdot, mode=mode)
        assert np.max(np.abs(qdd - reference)) < 1e-10 * np.max(np.abs(reference))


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


def test_coast_conserves_energy_and_speed_is_free():
    run = bikejax.simulate(MB, SPEED, 10.0, 2e-3, roll_rate=0.5, mode="coast", save_every=50)
    assert run.result == bikejax.RESULTS.ok
    energy = np.asarray(run.energy)
    drift = np.max(np.abs(energy - energy[0])) / abs(energy[0])
    assert drift < 1e-9, drift
    assert np.max(np.asarray(run.constraint_residual)) < 1e-10
    speed = np.asarray(run.speed)
    assert np.ptp(speed) > 1e-4  # the forward speed changes when coasting ...
    # ... while kinetic plus potential energy does not (checked above)


# ----------------------------------------------------------------------- accuracy, order

_CHAIN = integrate._Config("driven", 1, 50, None, None, 1)
_chain = jax.jit(lambda q, v, dt, t0: integrate._run(MB, q, v, dt, SPIN, 1.0, _CHAIN, t0))


def _integrate_chained(dt: float, t_final: float):
    """(roll, steer) at t_final from roll rate 0.5, by 50-step calls of one compiled run."""
    p0 = integrate._initial_p(MODEL, jnp.zeros(8))
    q, v = integrate._velocity(MODEL, p0, jnp.array([0.5, 0.0, SPIN]), "driven", SPIN)
    t = 0.0
    for _ in range(round(t_final / (50 * dt))):
        _, qs, vs, status, _ = _chain(q, v, dt, t)
        q, v, t = qs[-1], vs[-1], t + 50 * dt
        assert int(status) == 0
    return np.asarray(bicycle.roll_steer(MB, q))


def _reference(t_final: float):
    """DOP853 (rtol 1e-13) on the minimal state (p, u) with the same equations of motion."""
    rhs = jax.jit(lambda p, u: integrate._derivatives(MODEL, MODEL.gravity, p, u, "driven", SPIN, jnp.zeros(2)))

    def f(_, y):
        _, udot, pdot = rhs(jnp.asarray(y[:8]), jnp.asarray(np.append(y[8:], SPIN)))
        return np.concatenate([pdot, udot])

    p0 = integrate._initial_p(MODEL, jnp.zeros(8))
    sol = solve_ivp(f, (0, t_final), np.concatenate([p0, [0.5, 0.0]]), method="DOP853", rtol=1e-13, atol=1e-13)
    p = integrate._initial_p(MODEL, jnp.asarray(sol.y[:8, -1]))  # remove the drift of the pitch
    return np.asarray(bicycle.roll_steer(MB, integrate._configuration(MODEL, p)))


def test_accuracy_against_tight_reference_and_fourth_order_convergence():
    reference = _reference(1.0)
    dts = [0.02, 0.01, 0.005]
    errors = [np.max(np.abs(_integrate_chained(dt, 1.0) - reference)) for dt in dts]
    slope = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    assert 3.6 < slope < 4.4, (errors, slope)
    accurate = np.max(np.abs(_integrate_chained(1e-3, 1.0) - reference))
    assert accurate < 1e-9, accurate


# ----------------------------------------------------------------------- events, turns


def test_capsizing_run_reports_fallen_and_freezes(small_run):
    run = bikejax.simulate(MB, 1.0, 5.0, 1e-3, roll=0.05)  # far below the weave speed
    assert run.result == bikejax.RESULTS.fallen
    assert 0 < float(run.event_time) < 5.0
    after = np.asarray(run.t) >= float(run.event_time)
    assert np.all(np.abs(np.asarray(run.roll)[after]) > math.pi / 3)
    assert np.ptp(np.asarray(run.q)[after], axis=0).max() == 0.0  # frozen after the fall


def test_long_turn_with_steer_torque_stays_regular():
    # 5000 steps saved every step: the compiled run of `small_run` (a constant torque is traced)
    run = bikejax.simulate(MB, SPEED, 50.0, 1e-2, steer_torque=0.1)
    assert run.result == bikejax.RESULTS.ok
    heading = np.asarray(run.heading)
    assert np.max(np.abs(heading)) > 2 * math.pi  # through 360 degrees
    assert np.max(np.asarray(run.constraint_residual)) < 1e-10
    assert np.all(np.isfinite(np.asarray(run.q)))
    # a steady turn: roll and steer settle
    assert np.ptp(np.asarray(run.roll)[-100:]) < 1e-3


def test_vmap_over_initial_conditions_and_bicycles(small_run):
    bikes = jax.tree.map(lambda a, b: jnp.stack([a, b]), MB, MB)
    rates = jnp.array([1e-4, 0.3])
    batch = jax.vmap(lambda mb, r: bikejax.simulate(mb, SPEED, 5.0, 1e-3, roll_rate=r))(bikes, rates)
    assert batch.roll.shape == (2, 5001)
    np.testing.assert_allclose(batch.roll[0], small_run.roll, rtol=0, atol=1e-14)
    assert np.all(np.asarray(batch.status) == 0)


def test_controller_torque_and_linear_counterpart():
    def controller(t, x):  # a PD roll-to-steer controller
        return 10.0 * x[0] + 2.0 * x[2]

    run = bikejax.simulate(MB, 3.0, 0.5, 1e-3, roll_rate=0.3, steer_torque=controller, save_every=50)
    linear = bikejax.simulate_linear(BENCH, 3.0, 0.5, 1e-3, roll_rate=0.3, steer_torque=controller, save_every=50)
    assert run.roll.shape == linear.roll.shape == (11,)
    assert np.max(np.abs(np.asarray(run.roll) - np.asarray(linear.roll))) < 2e-3


# ----------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(roll_rate=float("nan")), "roll_rate"),
        (dict(speed=float("inf")), "speed"),
        (dict(dt=0.0), "dt"),
        (dict(dt=-1e-3), "dt"),
        (dict(t_final=1.0005), "multiple of dt"),
        (dict(mode="freewheel"), "mode"),
        (dict(save_every=3), "save_every"),
        (dict(roll=1.2), "roll"),
        (dict(steer_torque="left"), "steer_torque"),
    ],
)
def test_bad_inputs_raise_naming_the_argument(kwargs, message):
    args = dict(speed=SPEED, t_final=1.0, dt=1e-3) | kwargs
    with pytest.raises(ValueError, match=message):
        bikejax.simulate(MB, args.pop("speed"), args.pop("t_final"), args.pop("dt"), **args)


def test_cli_simulate_writes_csv_and_plot(tmp_path, capsys):
    from bikejax._cli import main

    csv_path, png_path = tmp_path / "run.csv", tmp_path / "run.png"
    argv = ["simulate", "--bike", "benchmark", "--speed", "5", "--roll-rate", "0.5", "--t-final", "5"]
    assert main([*argv, "--save-every", "1", "--csv", str(csv_path), "--plot", str(png_path)]) == 0
    out = capsys.readouterr().out
    assert "status              ok" in out and "max residual" in out
    assert len(csv_path.read_text().splitlines()) == 5002 and png_path.stat().st_size > 0
    assert main([*argv, "--dt", "0"]) == 2
    assert "bikejax: error: dt must be > 0" in capsys.readouterr().err
