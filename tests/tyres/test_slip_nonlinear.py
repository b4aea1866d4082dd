"""The nonlinear bicycle on slipping tyres (`_multibody/reduced.py` with `Rig.tyres`, `simulate`).

Independent truth: the linear slip model (`slip_state_space`, the exact linearization of the
absolute-coordinate model with the lateral no-slip constraints removed, `_multibody/slip.py`),
that model's own kinematics (`slip.wheel_kinematics`) and the Whipple bicycle's runs as the
limit of stiff tyres; the energy balance of a tyre whose only load is its relaxed cornering
force.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bikejax
from bikejax._multibody import bicycle, reduced
from bikejax._multibody.pitch import upright_pitch
from bikejax._multibody.slip import slip_state_space, wheel_kinematics

MB = bikejax.to_multibody(bikejax.benchmark())
SPEED = 5.0
# a different law per wheel, every coefficient nonzero, so that a swapped wheel or sign shows (a Magic
# Formula tyre's linear law leaves out its aligning moment's camber slope, so it is not the truth here)
REAR = bikejax.LinearTyre(cornering=11.46, camber=0.573, aligning=0.021, relaxation=0.175)
FRONT = bikejax.LinearTyre(cornering=14.6, camber=0.869, aligning=0.243, relaxation=0.12)


def _rig(tyres):
    return reduced.rig(MB)._replace(tyres=tyres)


def _upright(z, mode="driven"):
    """The slip model's state at zero yaw and position from z = (roll, steer, roll rate, steer
    rate, slip velocities, tyre loads) in reduced's order, the pitch upright's."""
    pitch, _ = upright_pitch(reduced.rig(MB), 0.0, 0.0)
    spin = (SPEED / MB.R_r,) if mode == "coast" else ()
    return jnp.concatenate([jnp.zeros(3), z[:2], jnp.stack([pitch]), jnp.zeros(2), z[2:4], jnp.array(spin), z[4:]])


def test_jacobian_at_upright_running_is_the_linear_slip_model():
    """d(state rates)/d(state) of the nonlinear model at upright straight running, mapped to
    the linear model's states (Meijaard's signs, the yaw rate from the dependent rates), is
    `slip_state_space`'s A: the kinematics, the tyre forces' generalized forces, the normal
    loads (the constraint forces there are the static loads) and the relaxation all enter."""
    r, spin = _rig(bikejax.Tyres(REAR, FRONT)), SPEED / MB.R_r
    kept = jnp.array([3, 4, 8, 9, 10, 11, 12, 13, 14, 15])  # roll, steer, their rates, slip velocities, loads

    def rates(z):
        y = _upright(z)
        return reduced.derivative(r, tuple(y[i] for i in range(16)), spin, (0.0, 0.0), "driven")

    def linear_state(z):  # (roll, steer, rates, u = -rear slip velocity, yaw rate (right), loads (right, down))
        return jnp.concatenate([z[:4], -z[4:5], -rates(z)[2:3], -z[6:]])

    z0 = jnp.zeros(10)
    J = jax.jit(jax.jacfwd(lambda z: rates(z)[kept]))(z0)
    T = jax.jit(jax.jacfwd(linear_state))(z0)
    A, _ = slip_state_space(MB, REAR, FRONT, SPEED)
    np.testing.assert_allclose(T @ J @ jnp.linalg.inv(T), A, rtol=0, atol=1e-9 * float(jnp.max(jnp.abs(A))))


def test_both_forms_and_the_reference_kinematics_agree_on_a_slipping_state():
    """At a random state with slip, coasting: the tuple and array forms of the derivative
    agree, and the 24 coordinates' velocities (`reduced.rates` through `coordinates`) give
    the state's slip velocities at the reference model's material contact points, with no
    longitudinal slip."""
    r = _rig(bikejax.Tyres(REAR, FRONT))
    rng = np.random.default_rng(3)
    y = _upright(jnp.asarray(np.r_[0.2, -0.3, 0.4, -1.1, 0.05, -0.08, 30.0, -20.0, 1.5, -0.7]), "coast")
    y = y.at[reduced.YAW].set(0.7).at[reduced.PITCH].set(reduced.solve_pitch(r, y[3], y[4], y[5], 6)[0])
    state = tuple(y[i] for i in range(y.shape[0]))
    tau = tuple(rng.normal(size=2))
    tuple_form = jax.jit(lambda s: reduced.derivative(r, s, 0.0, tau, "coast"))(state)
    np.testing.assert_allclose(
        tuple_form, reduced.derivative_arrays(r, state, 0.0, tau, "coast"), rtol=1e-12, atol=1e-12
    )
    pdot = reduced.rates(r, state, 0.0, "coast")
    q, qdot = jax.jvp(lambda p: reduced.coordinates(r, p), (y[:8],), (pdot,))
    kinematics = wheel_kinematics(bicycle.parts(MB), q, qdot)  # Meijaard's axes: lateral velocity to the right
    np.testing.assert_allclose(kinematics[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(kinematics[:, 1], -y[11:13], rtol=1e-12, atol=1e-12)


@pytest.mark.slow
def test_coasting_on_cornering_tyres_never_creates_energy():
    """Coasting on tyres whose only load is the relaxed cornering force F (no camber thrust,
    no aligning moment) the energy T + U + F^2 / (2 k) with the tyre's lateral stiffness
    k = C_alpha F_z / sigma falls: F v_y <= 0 at each contact in the limit of no lag, and the
    lag stores F^2 / (2 k) (`docs/tyres.md`). Camber thrust and the aligning moment are not
    passive in the empirical laws, so they are left out here."""
    tyre = bikejax.LinearTyre(cornering=11.46, camber=0.0, aligning=0.0, relaxation=0.175)
    bike = bikejax.Bicycle(bikejax.benchmark(), tyres=bikejax.Tyres(tyre))
    run = bikejax.simulate(bike, 6.0, 3.0, roll_rate=0.5, mode="coast", saveat=301, diagnostics=True, throw=True)
    stored = (
        jnp.sum(run.tyres.lateral_force**2 * tyre.relaxation / (tyre.cornering * run.tyres.normal_load), axis=1) / 2
    )
    energy = np.asarray(run.energy + stored)
    drops = np.diff(energy)
    assert np.max(drops) < 1e-9 * energy[0]  # never rises (to the integration's tolerance)
    assert energy[0] - energy[-1] > 1e-3  # and the slip dissipates [J]


@pytest.mark.slow
def test_stiffening_tyres_converge_to_the_whipple_run():
    """With the cornering coefficient times k and the relaxation length over k the run on
    slipping tyres approaches the knife-edge bicycle's, at first order in 1 / k."""
    kw = dict(roll_rate=0.5, saveat=41, solver=bikejax.DOP853(rtol=1e-10, atol=1e-12), throw=True)
    whipple = bikejax.simulate(MB, SPEED, 2.0, **kw)
    errors = []
    for k in (10.0, 100.0):
        tyre = bikejax.LinearTyre(cornering=11.46 * k, camber=0.573, aligning=0.0, relaxation=0.175 / k)
        run = bikejax.simulate(bikejax.Bicycle(MB, tyres=bikejax.Tyres(tyre)), SPEED, 2.0, **kw)
        errors.append(float(jnp.max(jnp.abs(run.roll - whipple.roll)) + jnp.max(jnp.abs(run.steer - whipple.steer))))
    assert errors[1] < errors[0] / 7  # first order: a tenth, with room
    assert errors[1] < 2e-3  # [rad]


def test_the_command_line_tyre_option():
    """--tyre names a law for both wheels, beside --wheels; with another part it is refused in one line."""
    from bikejax._cli.arguments import CommandError, with_tyre

    bike = with_tyre(bikejax.benchmark(), "schwalbe-300")
    np.testing.assert_array_equal(bike.tyres.front.Fy, bikejax.schwalbe_t03(300).Fy)
    assert with_tyre(bikejax.benchmark(), "linear").tyres.rear.cornering == 11.46
    wheels = bikejax.ToroidalWheels(rear=0.01, front=0.01)
    crowned = with_tyre(bikejax.Bicycle(bikejax.benchmark(), wheels=wheels), "linear")
    assert crowned.wheels.rear == 0.01 and crowned.tyres.rear.cornering == 11.46  # beside --wheels
    with pytest.raises(CommandError, match="--tyre does not combine with the arms part"):
        with_tyre(bikejax.Bicycle(bikejax.benchmark(), arms=bikejax.PassiveArms.literature("bulsink")), "linear")
