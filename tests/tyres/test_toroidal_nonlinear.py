"""Toroidal crowns in the fast nonlinear core (`bikejax/_multibody/reduced.py`): linearized at
upright straight running it is the closed-form linear model with crowns, its accelerations are
those of the absolute-coordinate reference model with crowns, a coasting run conserves energy and
keeps both contact points on the ground and at rest, steady turns are equilibria of `simulate`,
and zero crowns are the knife edge."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import load_measured
from scipy.integrate import solve_ivp

import bikejax
from bikejax._cli.arguments import CommandError, with_wheels
from bikejax._multibody import bicycle, reduced
from bikejax._multibody import bodies as mbd
from bikejax._multibody.composed import composed_rig
from bikejax._simulate import outputs
from bikejax._turns.eigen import state_jacobian

SPEED = 5.0
CROWNS = ((0.0115, 0.0125), (0.03, 0.0), (0.0, 0.04), (0.05, 0.02))


def crowned(base, rear, front) -> bikejax.Bicycle:
    return bikejax.Bicycle(base, wheels=bikejax.ToroidalWheels(rear=rear, front=front))


def multibody(bench: bikejax.Benchmark) -> bikejax.Multibody:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the triangle inequality of measured data
        return bikejax.to_multibody(bench)


def random_state(rng, r: reduced.Rig) -> jax.Array:
    """A coasting state far from upright (yaw, roll, steer, rates and spin all nonzero)."""
    y = np.concatenate([rng.normal(size=3), [0.3, -0.4], [0.0], rng.normal(size=2), rng.normal(size=2), [15.0]])
    y[reduced.PITCH], _ = reduced.solve_pitch(r, y[reduced.LEAN], y[reduced.STEER], 0.0, 12)
    return jnp.asarray(y)


@jax.jit
def _upright_jacobian(r: reduced.Rig) -> jax.Array:
    zero = jnp.zeros(())
    return state_jacobian(r, zero, zero, zero, SPEED / r.radii[0], zero, "driven")


def test_the_core_linearized_upright_is_the_closed_form_with_crowns():
    """d(roll, steer, rates)'/d(roll, steer, rates) of the driven core at upright straight
    running (one compiled Jacobian, the rigs traced) equals `state_space` of the closed form."""
    bikes = [bikejax.benchmark(), bikejax.riderless(), load_measured("Browser"), load_measured("Pista")]
    for bench in bikes:
        mb = multibody(bench)
        for rear, front in CROWNS:
            core = _upright_jacobian(composed_rig(crowned(mb, rear, front)))
            closed = bikejax.state_space(crowned(bench, rear, front), SPEED)[0]
            np.testing.assert_allclose(core, closed, rtol=0, atol=1e-10, err_msg=f"{rear} {front}")


def test_zero_crowns_are_the_knife_edge():
    """A rig with crowns (0, 0) gives the knife-edge core's derivative, rates and speed to
    1e-13 (the array form: the same source as the integrator's scalar form, faster to compile)."""
    mb = bikejax.to_multibody(bikejax.benchmark())
    knife, zero = reduced.rig(mb), composed_rig(crowned(mb, 0.0, 0.0))
    assert knife.crowns is None and zero.crowns is not None

    @jax.jit
    def both(r, y):
        tau = jnp.array([0.3, -0.2])
        pdot = reduced._rates_arrays(r, y, y[-1], "coast")
        speed = reduced.rear_centre_speed(r, y[reduced.LEAN], pdot)
        return jnp.concatenate([reduced.derivative_arrays(r, y, y[-1], tau, "coast"), pdot, speed[None]])

    rng = np.random.default_rng(3)
    for _ in range(3):
        y = random_state(rng, knife)
        a, b = np.asarray(both(knife, y)), np.asarray(both(zero, y))
        np.testing.assert_allclose(b, a, rtol=1e-13, atol=1e-13)


@pytest.mark.slow
def test_accelerations_equal_the_reference_model_with_crowns():
    """q'' of the core (q' along its derivative) equals `bicycle.accelerations` of the
    absolute-coordinate model with the same crowns, and (q, q') satisfy its constraints: the
    contacts on the ground and the wheels' material contact points at rest."""
    mb = bikejax.to_multibody(bikejax.benchmark())
    model = crowned(mb, 0.03, 0.05)
    r = composed_rig(model)

    @jax.jit
    def motion(y):
        def coordinates(x):
            return outputs.coordinates(r, x, y[-1], "coast")

        ydot = reduced.derivative(r, tuple(y), y[-1], (0.0, 0.0), "coast")
        (q, qdot), (_, qddot) = jax.jvp(coordinates, (y,), (ydot,))
        return q, qdot, qddot, bicycle.accelerations(model, q, qdot, mode="coast")[0]

    rng = np.random.default_rng(1)
    for _ in range(2):
        q, qdot, qddot, reference = motion(random_state(rng, r))
        assert np.max(np.abs(bicycle.holonomic_residual(model, q, mode="coast"))) < 1e-14
        assert np.max(np.abs(bicycle.velocity_constraint_residual(model, q, qdot, mode="coast"))) < 1e-13
        assert np.max(np.abs(qddot - reference)) < 1e-12 * np.max(np.abs(reference))


@pytest.mark.slow
def test_a_run_agrees_with_the_reference_model_with_crowns():
    """A coasting second of the core (DOP853 at rtol 1e-12) ends where SciPy's DOP853 on the
    absolute-coordinate model with crowns (its index-1 accelerations, 24 coordinates, from
    `bicycle.state`) ends, to 1e-8 rad in roll and steer."""
    bench, wheels = bikejax.toroidal_benchmark()
    model = bikejax.Bicycle(bikejax.to_multibody(bench), wheels=wheels)
    q0, qdot0 = bicycle.state(model, roll_rate=0.5, rear_spin_rate=SPEED / bench.rR)

    @jax.jit
    def field(x):
        return jnp.concatenate([x[24:], bicycle.accelerations(model, x[:24], x[24:], mode="coast")[0]])

    x0 = np.concatenate([np.asarray(q0), np.asarray(qdot0)])
    times = np.array([0.25, 0.5, 0.75, 1.0])
    sol = solve_ivp(
        lambda _, x: np.asarray(field(x)), (0.0, 1.0), x0, method="DOP853", rtol=1e-12, atol=1e-12, t_eval=times
    )
    reference = np.stack([np.asarray(bicycle.roll_steer(model, q)) for q in sol.y[:24].T])
    solver = bikejax.DOP853(rtol=1e-12, atol=1e-12)
    run = bikejax.simulate(model, SPEED, 1.0, roll_rate=0.5, mode="coast", solver=solver, saveat=times)
    core = np.stack([np.asarray(run.roll), np.asarray(run.steer)], axis=1)
    assert np.max(np.abs(core)) > 0.05  # far from the start: a meaningful comparison
    np.testing.assert_allclose(core, reference, rtol=0, atol=1e-8)


def _material_contacts(parts: bicycle.Parts, q: jax.Array, qdot: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(the contact points (2, 3), the velocities (2, 3) of the wheels' material points there)."""
    up = jnp.array([0.0, 0.0, 1.0])
    points, velocities = [], []
    for wheel, index in ((0, 0), (1, 3)):
        block = slice(6 * index, 6 * index + 3), slice(6 * index + 3, 6 * index + 6)
        body, centre, angles, rates = bicycle.body(parts, index), q[block[0]], q[block[1]], qdot[block[1]]
        attitude = mbd.attitude(body, angles)
        contact = mbd.disc_contact_point(centre, attitude @ up, parts.radii[wheel], up, parts.crowns[wheel])
        omega = attitude @ mbd.angular_velocity(body, angles, rates)
        points.append(contact)
        velocities.append(qdot[block[0]] + jnp.cross(omega, contact - centre))
    return jnp.stack(points), jnp.stack(velocities)


@pytest.mark.slow
def test_coasting_conserves_energy_with_the_contacts_on_the_ground_and_at_rest():
    bench, wheels = bikejax.toroidal_benchmark()
    bike = bikejax.Bicycle(bikejax.to_multibody(bench), wheels=wheels)
    run = bikejax.simulate(bike, SPEED, 10.0, roll_rate=0.5, mode="coast", solver=bikejax.RK4(dt=2e-3, save_every=50))
    assert run.result == bikejax.RESULTS.ok
    energy = np.asarray(run.energy)
    assert np.max(np.abs(energy - energy[0])) / abs(energy[0]) < 1e-9
    assert np.ptp(np.asarray(run.roll)) > 0.05  # a nonlinear run: the bicycle weaves and leans
    points, velocities = jax.vmap(lambda q, v: _material_contacts(bicycle.parts(bike), q, v))(run.q, run.qdot)
    assert np.max(np.abs(np.asarray(points[..., 2]))) < 1e-12  # on the ground ...
    assert np.max(np.abs(np.asarray(velocities))) < 1e-10  # ... and at rest, both wheels
    np.testing.assert_allclose(points[:, 0, :2], run.rear_contact, rtol=0, atol=1e-12)
    np.testing.assert_allclose(points[:, 1, :2], run.front_contact, rtol=0, atol=1e-12)
    # the contact point walks over the crown: leaning right, it lies t_R sin(roll) right of the wheel's mid-plane
    centre = np.asarray(run.q[:, :3])
    beside = np.einsum("ij,ij->i", np.asarray(points[:, 0]) - centre, np.asarray(_axles(run.q, bike)))
    np.testing.assert_allclose(beside, wheels.rear * np.sin(np.asarray(run.roll)), rtol=0, atol=1e-12)


def _axles(q: jax.Array, bike: bikejax.Bicycle) -> jax.Array:
    """The rear wheel's axle at each sample (its body z axis: unit, to the right when upright)."""
    body = bicycle.body(bicycle.parts(bike), 0)
    return jax.vmap(lambda angles: mbd.attitude(body, angles) @ jnp.array([0.0, 0.0, 1.0]))(q[:, 3:6])


@pytest.mark.slow
def test_a_steady_turn_with_crowns_is_an_equilibrium_of_simulate():
    """The crowned bicycle started in its steady turn keeps its roll and steer, and its rear
    contact runs round a circle of the turn's radius at the turn's speed."""
    bench, wheels = bikejax.toroidal_benchmark()
    bike = bikejax.Bicycle(bikejax.to_multibody(bench), wheels=wheels)
    turn = bikejax.steady_turn(bike, 0.15, 0.03)
    assert bool(turn.exists)
    run = bikejax.simulate(bike, None, 2.0, turn=turn, solver=bikejax.RK4(dt=1e-3, save_every=10))
    assert run.result == bikejax.RESULTS.ok
    assert np.max(np.abs(np.asarray(run.roll) - float(turn.roll))) < 1e-8
    assert np.max(np.abs(np.asarray(run.steer) - float(turn.steer))) < 1e-8
    path = np.asarray(run.rear_contact)
    centre = np.array([0.0, -float(turn.radius) * np.sign(float(turn.yaw_rate))])  # Y left: a right turn's is at -Y
    np.testing.assert_allclose(np.linalg.norm(path - centre, axis=1), float(turn.radius), rtol=1e-9)
    chords = np.linalg.norm(np.diff(path, axis=0), axis=1) / np.diff(np.asarray(run.t))
    np.testing.assert_allclose(chords, float(turn.speed), rtol=1e-6)  # chord over arc: 1 - (v dt / r)^2 / 24


def test_cli_wheels_option():
    bench = bikejax.benchmark()
    assert with_wheels(bench, None) is bench
    toroidal = with_wheels(bench, "toroidal").wheels
    assert (float(toroidal.rear), float(toroidal.front)) == bikejax.OBD_CROWNS
    arms = bikejax.Bicycle(bench, arms=bikejax.PassiveArms(stiffness=5.0, damping=0.9, inertia=0.0))
    both = with_wheels(arms, "0.01,0.02")
    assert both.arms is arms.arms and (float(both.wheels.rear), float(both.wheels.front)) == (0.01, 0.02)
    for bad in ("0.01", "a,b", "0.01,0.02,0.03"):
        with pytest.raises(CommandError, match="--wheels must be T_R,T_F"):
            with_wheels(bench, bad)
    with pytest.raises(CommandError, match="--wheels: ToroidalWheels: rear must be >= 0"):  # the crown's own reason
        with_wheels(bench, "-0.01,0.0")


def test_cli_stability_with_wheels(capsys):
    from bikejax._cli import main

    assert main(["stability", "--wheels", "toroidal", "--speeds", "0:10:3"]) == 0
    out = capsys.readouterr().out
    assert "weave speed    4.0647" in out and "capsize speed  4.9376" in out, out
    assert main(["simulate", "--wheels", "0.01"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["bikejax: error: --wheels must be T_R,T_F (two crown radii in m) or toroidal, got '0.01'"], err
