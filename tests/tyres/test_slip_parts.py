"""Slipping tyres beside the other parts in the fast core (`_multibody/reduced.py`): crowned
wheels, a leaning rider, a controller.

Independent truth: the absolute-coordinate model (`_multibody/bicycle.py`) with the lateral
no-slip conditions removed and the tyre loads applied through the transposed Jacobians of
the reference kinematics (`slip.wheel_kinematics`), solved by the augmented index-1
equations; the linear slip model with crowns (`slip_state_space`); and the no-slip run as the
limit of stiff tyres.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bikejax
from bikejax._multibody import bicycle, reduced
from bikejax._multibody import bodies as mbd
from bikejax._multibody.composed import composed_rig
from bikejax._multibody.pitch import upright_pitch
from bikejax._multibody.slip import slip_state_space, wheel_kinematics
from bikejax._simulate import field, outputs

MB = bikejax.to_multibody(bikejax.benchmark())
SPEED = 5.0
REAR = bikejax.LinearTyre(cornering=11.46, camber=0.573, aligning=0.021, relaxation=0.175)
FRONT = bikejax.LinearTyre(cornering=14.6, camber=0.869, aligning=0.243, relaxation=0.12)
WHEELS = bikejax.ToroidalWheels(rear=0.0115, front=0.0125)
RIDER = bikejax.LeaningRider(
    mass=50.0, x=0.3, z=-1.1, Ixx=1.5, Iyy=1.5, Izz=0.6, Ixz=0.3, axis_z=-0.95, stiffness=40.0, damping=3.0
)


def test_jacobian_with_crowns_is_the_linear_slip_model_with_crowns():
    """d(state rates)/d(state) at upright straight running on crowned, slipping wheels, in the
    linear model's states (the rear contact's lateral velocity from the contact rates, which
    the crown moves by t_R roll'), is `slip_state_space`'s A with the same `ToroidalWheels`."""
    bike = bikejax.Bicycle(MB, wheels=WHEELS, tyres=bikejax.Tyres(REAR, FRONT))
    r = composed_rig(bike)
    pitch, _ = upright_pitch(r, 0.0, 0.0)
    kept = jnp.array([3, 4, 8, 9, 10, 11, 12, 13, 14, 15])  # roll, steer, their rates, slip velocities, loads

    def rates(z):
        y = jnp.concatenate([jnp.zeros(3), z[:2], jnp.stack([pitch]), jnp.zeros(2), z[2:4], z[4:]])
        return reduced.derivative(r, tuple(y[i] for i in range(16)), SPEED / MB.R_r, (0.0, 0.0), "driven")

    def linear_state(z):  # (roll, steer, rates, u = y' (right) at zero yaw, yaw rate (right), loads (right, down))
        d = rates(z)
        return jnp.concatenate([z[:4], -d[1:3], -z[6:]])

    z0 = jnp.zeros(10)
    J = jax.jit(jax.jacfwd(lambda z: rates(z)[kept]))(z0)
    T = jax.jit(jax.jacfwd(linear_state))(z0)
    A, _ = slip_state_space(bike, REAR, FRONT, SPEED)
    np.testing.assert_allclose(T @ J @ jnp.linalg.inv(T), A, rtol=0, atol=1e-12 * float(jnp.max(jnp.abs(A))))


def _tyre_forces(parts, q, qdot, loads):
    """The generalized forces of the tyre loads (F_y rear, F_y front, M_z rear, M_z front;
    the global axes' sense, y left, z up) in the absolute coordinates: the powers of
    Meijaard's -F_y on the contacts' lateral velocities and -M_z on the wheels' yaw rates."""
    jacobian = jax.jacfwd(lambda v: wheel_kinematics(parts, q, v)[:, 1:3].T.reshape(-1))(qdot)
    return -(loads @ jacobian)


@pytest.mark.slow
def test_accelerations_with_rider_crowns_and_slip_equal_the_augmented_solve():
    """At a random coasting state of a bicycle with a leaning rider (with its passive torque),
    crowned wheels and slipping tyres: q'' of the fast core (q' along the state's derivative)
    equals the index-1 solve of the absolute-coordinate model with only the longitudinal
    no-slip conditions and the tyre loads applied, and the fast core's normal loads are that
    solve's contact multipliers."""
    bike = bikejax.Bicycle(MB, rider=RIDER, wheels=WHEELS, tyres=bikejax.Tyres(REAR, FRONT))
    r = composed_rig(bike)
    parts = bicycle.parts(bikejax.Bicycle(MB, rider=RIDER, wheels=WHEELS))
    rng = np.random.default_rng(7)
    y = np.zeros(reduced.state_size("coast", rider=True, slip=True))
    y[reduced.YAW : reduced.FRONT_SPIN + 1] = [0.6, 0.25, -0.3, 0.0, 1.2, -0.7]
    y[reduced.LEAN_RATE :] = [*rng.normal(size=2), 14.0, 0.1, -0.4, 0.05, -0.08, 40.0, -25.0, 1.5, -0.7]
    y[reduced.PITCH] = reduced.solve_pitch(r, y[reduced.LEAN], y[reduced.STEER], 0.0, 12)[0]
    y = jnp.asarray(y)
    state = lambda x: tuple(x[i] for i in range(x.shape[0]))  # noqa: E731

    @jax.jit
    def check(y):
        derivative = reduced.derivative_arrays(r, state(y), 0.0, (0.0, 0.0, 0.0), "coast")
        coordinates = lambda x: outputs.coordinates(r, x, 0.0, "coast")  # noqa: E731
        (q, qdot), (_, qddot) = jax.jvp(coordinates, (y,), (derivative,))
        holonomic, _ = bicycle.constraint_functions(parts, "coast")
        longitudinal = lambda x, v: wheel_kinematics(parts, x, v)[:, 0]  # noqa: E731
        a = mbd.velocity_constraint_matrix(holonomic, longitudinal, q)
        gamma = mbd.constraint_acceleration_term(holonomic, longitudinal, q, qdot)
        forces = bicycle.parts_applied_forces(parts, q, qdot, MB.g) + _tyre_forces(parts, q, qdot, y[-4:])
        reference, nu = mbd.index1_accelerations(bicycle.mass_blocks(parts, q), a, forces, gamma)
        loads = reduced.tyre_outputs(r, state(y), 0.0, (0.0, 0.0, 0.0), "coast")[2]
        return qddot, reference, loads, -nu[jnp.array([0, 16])], jnp.max(jnp.abs(a @ qdot))

    qddot, reference, loads, multipliers, residual = check(y)
    assert residual < 1e-12  # the state's velocities satisfy the reference's remaining constraints
    np.testing.assert_allclose(qddot, reference, rtol=0, atol=1e-12 * float(jnp.max(jnp.abs(reference))))
    np.testing.assert_allclose(loads, multipliers, rtol=1e-12)
    assert float(jnp.min(loads)) > 100.0  # pressing: the check is on real loads [N]


@pytest.mark.slow
def test_a_controlled_run_on_stiffening_tyres_converges_to_the_rigid_one():
    """A controller (its states after the slip states) closes the loop on slipping tyres: with
    the cornering coefficient times k and the relaxation length over k, the run approaches the
    controlled knife-edge bicycle's at first order in 1 / k."""
    control = bikejax.RiderController()
    kw = dict(roll_rate=0.5, saveat=21, solver=bikejax.DOP853(rtol=1e-10, atol=1e-12), throw=True)
    rigid = bikejax.simulate(bikejax.Bicycle(MB, controller=control), SPEED, 2.0, **kw)
    errors = []
    for k in (10.0, 100.0):
        tyre = bikejax.LinearTyre(cornering=11.46 * k, camber=0.573, aligning=0.0, relaxation=0.175 / k)
        bike = bikejax.Bicycle(MB, tyres=bikejax.Tyres(tyre), controller=control)
        run = bikejax.simulate(bike, SPEED, 2.0, **kw)
        assert run.controller_state.shape == rigid.controller_state.shape
        errors.append(float(jnp.max(jnp.abs(run.roll - rigid.roll)) + jnp.max(jnp.abs(run.steer - rigid.steer))))
    assert errors[1] < errors[0] / 7  # first order: a tenth, with room
    assert errors[1] < 2e-3  # [rad]


@pytest.mark.slow
def test_coasting_with_a_damped_rider_on_crowned_cornering_tyres_never_creates_energy():
    """`simulate` of the three parts together, coasting: a leaning rider with lean damping,
    crowned wheels and tyres whose only load is the relaxed cornering force F; the energy of
    the bodies (the diagnostics: the 30 coordinates from the state) plus the tyres' stored
    F^2 / (2 k), k = C_alpha F_z / sigma, never rises, and the slip and the damper dissipate."""
    tyre = bikejax.LinearTyre(cornering=11.46, camber=0.0, aligning=0.0, relaxation=0.175)
    bike = bikejax.Bicycle(MB, rider=RIDER, wheels=WHEELS, tyres=bikejax.Tyres(tyre))
    run = bikejax.simulate(
        bike, 6.0, 2.0, roll_rate=0.5, lean=0.05, mode="coast", saveat=201, diagnostics=True, throw=True
    )
    stored = jnp.sum(run.tyres.lateral_force**2 * tyre.relaxation / (tyre.cornering * run.tyres.normal_load), 1) / 2
    energy = np.asarray(run.energy + stored)
    assert np.max(np.diff(energy)) < 1e-9 * energy[0]
    assert energy[0] - energy[-1] > 1e-3  # [J]
    assert float(run.lean[0]) == 0.05 and float(jnp.max(run.constraint_residual)) < 1e-9


def test_torque_functions_see_the_rider_lean_before_the_slip_states():
    """The state a torque function sees (`field.observed`) takes a leaning rider's lean and
    lean rate from their place after the Whipple state, not the slip states' at the end."""
    y = jnp.arange(reduced.state_size("driven", rider=True, slip=True), dtype=jnp.float64)
    n = reduced.state_size("driven")
    np.testing.assert_array_equal(field.observed(y, rider=True, slip=True)[4:], [n, n + 1])


@pytest.mark.slow
def test_simulate_batch_runs_slipping_tyres_as_simulate_does():
    """A batch on slipping tyres (a linear law at the rear, a Magic Formula tyre at the front,
    shared by the batch) gives each member's `simulate` run and tyre outputs; a tyre law with
    per-run numbers is refused in one line."""
    tyre = bikejax.LinearTyre(cornering=20.0, camber=0.573, aligning=0.021, relaxation=0.175)
    bike = bikejax.Bicycle(MB, tyres=bikejax.Tyres(tyre, bikejax.schwalbe_t03(400)))
    batch = bikejax.simulate_batch(bike, SPEED, 1.0, roll_rate=np.array([0.3, 0.5]), saveat=11)
    one = bikejax.simulate(bike, SPEED, 1.0, roll_rate=0.5, saveat=11)
    np.testing.assert_allclose(batch.roll[1], one.roll, rtol=0, atol=1e-13)
    np.testing.assert_allclose(batch.tyres.slip_angle[1], one.tyres.slip_angle, rtol=0, atol=1e-13)
    assert float(np.max(np.abs(batch.tyres.slip_angle[0]))) > 1e-4  # the batch's other member slips too
    per_run = bikejax.Tyres(tyre.replace(cornering=np.array([11.0, 20.0])))
    with pytest.raises(ValueError, match="simulate_batch: the tyres part is shared by the batch: tyres.rear"):
        bikejax.simulate_batch(bikejax.Bicycle(MB, tyres=per_run), SPEED, 1.0, saveat=11)
