"""General multibody core: kinematics, autodiff dynamics against closed forms, constraints."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import bikejax  # noqa: F401  (enables float64)
from bikejax._core import rotations
from bikejax._multibody import bodies as mbd

KEY = jax.random.key(3)


def _random_body(key) -> mbd.RigidBody:
    k1, k2 = jax.random.split(key)
    a = jax.random.normal(k1, (3, 3))
    inertia = a @ a.T + jnp.eye(3)
    orientation = rotations.rotation(jax.random.normal(k2, (3,)))
    return mbd.RigidBody(jnp.asarray(2.5), inertia, orientation)


def _random_state(key):
    k1, k2 = jax.random.split(key)
    return jax.random.normal(k1, (6,)), jax.random.normal(k2, (6,))


def _closed_form_rate_derivative(theta, thetadot):
    """d/dt G(theta) for the Z-X-Y angles, written out by hand for the test only."""
    _, lean, pitch = theta
    _, dl, dp = thetadot
    cl, sl, cp, sp = np.cos(lean), np.sin(lean), np.cos(pitch), np.sin(pitch)
    return np.array(
        [
            [-cp * dp * cl + sp * sl * dl, -sp * dp, 0.0],
            [cl * dl, 0.0, 0.0],
            [-sp * dp * cl - cp * sl * dl, cp * dp, 0.0],
        ]
    )


@pytest.mark.parametrize("seed", range(3))
def test_angular_velocity_is_the_axial_vector_of_At_dA(seed):
    body = _random_body(jax.random.fold_in(KEY, seed))
    q, qdot = _random_state(jax.random.fold_in(KEY, 10 + seed))
    a, adot = jax.jvp(lambda t: mbd.attitude(body, t), (q[3:],), (qdot[3:],))
    np.testing.assert_allclose(mbd.vee(a.T @ adot), mbd.angular_velocity(body, q[3:], qdot[3:]), atol=1e-14)


@pytest.mark.parametrize("seed", range(3))
def test_mass_matrix_and_quadratic_velocity_match_closed_form(seed):
    """Autodiff of the kinetic energy (Eqs. 19, 22, 23) against the seed's closed forms."""
    body = _random_body(jax.random.fold_in(KEY, seed))
    q, qdot = _random_state(jax.random.fold_in(KEY, 20 + seed))
    theta, thetadot = np.asarray(q[3:]), np.asarray(qdot[3:])
    g_bar = np.asarray(body.orientation).T @ np.asarray(mbd.rate_matrix(q[3:]))  # w = G_bar thetadot
    inertia = np.asarray(body.inertia)
    expected_mass = scipy.linalg.block_diag(2.5 * np.eye(3), g_bar.T @ inertia @ g_bar)
    np.testing.assert_allclose(mbd.mass_matrix(body, q), expected_mass, rtol=1e-13, atol=1e-13)
    w = g_bar @ thetadot
    g_dot = np.asarray(body.orientation).T @ _closed_form_rate_derivative(theta, thetadot)
    expected_qv = np.concatenate(
        [np.zeros(3), -g_bar.T @ np.cross(w, inertia @ w) - g_bar.T @ inertia @ g_dot @ thetadot]
    )
    np.testing.assert_allclose(mbd.quadratic_velocity(body, q, qdot), expected_qv, rtol=1e-12, atol=1e-12)


def test_mass_matrix_symmetric_positive_definite_away_from_lock():
    body = _random_body(KEY)
    m = np.asarray(mbd.mass_matrix(body, jnp.array([0.1, 0.2, 0.3, 5.0, 1.2, -2.0])))
    np.testing.assert_array_equal(m, m.T)
    assert np.all(np.linalg.eigvalsh(m) > 0)


def test_lagrange_equations_conserve_energy_of_a_free_body():
    """M qdd = Q_v for a free body keeps T constant (dT/dt = 0 along the motion)."""
    body = _random_body(KEY)
    q, qdot = _random_state(jax.random.fold_in(KEY, 99))
    qdd = jnp.linalg.solve(mbd.mass_matrix(body, q), mbd.quadratic_velocity(body, q, qdot))
    rate = jax.jvp(lambda x, v: mbd.kinetic_energy(body, x, v), (q, qdot), (qdot, qdd))[1]
    assert abs(float(rate)) < 1e-12


def test_gravity_force():
    body = _random_body(KEY)
    q, _ = _random_state(KEY)
    gravity = jnp.array([0.0, 0.0, -9.81])
    np.testing.assert_allclose(mbd.gravity_force(body, q, gravity), [0, 0, -2.5 * 9.81, 0, 0, 0], atol=1e-15)


def test_disc_contact_point_is_the_lowest_rim_point():
    up = jnp.array([0.0, 0.0, 1.0])
    axle = jnp.array([0.3, 0.8, -0.4])
    axle = axle / jnp.linalg.norm(axle)
    centre = jnp.array([1.0, 2.0, 0.5])
    contact = mbd.disc_contact_point(centre, axle, 0.3, up)
    assert float(jnp.linalg.norm(contact - centre)) == pytest.approx(0.3, abs=1e-15)
    assert abs(float((contact - centre) @ axle)) < 1e-15
    u = jnp.cross(axle, up)
    u = u / jnp.linalg.norm(u)
    v = jnp.cross(axle, u)
    angles = jnp.linspace(0, 2 * jnp.pi, 721)
    rim = centre + 0.3 * (jnp.cos(angles)[:, None] * u + jnp.sin(angles)[:, None] * v)
    assert float(jnp.min(rim[:, 2])) >= float(contact[2]) - 1e-15


def test_disc_rolls_without_slip_only_when_spin_matches_speed():
    body = mbd.RigidBody(jnp.asarray(1.0), jnp.eye(3), jnp.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]))
    horizontal = jnp.eye(3)[:2]
    axle = jnp.array([0.0, 0.0, 1.0])
    # heading 2 rad, lean 0.4 rad, rolling along its heading at 3 m/s with radius 0.5
    q = jnp.array([0.0, 0.0, 0.5 * np.cos(0.4), 2.0, 0.4, 0.7])
    heading = jnp.array([np.cos(2.0), np.sin(2.0), 0.0])
    qdot = jnp.concatenate([3.0 * heading, jnp.array([0.0, 0.0, 3.0 / 0.5])])
    np.testing.assert_allclose(mbd.disc_slip(body, q, qdot, axle, 0.5, horizontal), 0.0, atol=1e-14)
    assert float(mbd.disc_height(body, q, axle, 0.5, jnp.array([0.0, 0.0, 1.0]))) == pytest.approx(0.0, abs=1e-15)
    slipping = qdot.at[5].set(0.0)
    np.testing.assert_allclose(mbd.disc_slip(body, q, slipping, axle, 0.5, horizontal), 3.0 * heading[:2], atol=1e-14)


def test_revolute_joint_residual_and_rank():
    b1, b2 = _random_body(KEY), _random_body(jax.random.fold_in(KEY, 1))
    q1 = jnp.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    axis_global = mbd.attitude(b1, q1[3:]) @ jnp.array([0.0, 0.0, 1.0])
    # body 2 rotated about the joint axis relative to body 1 and placed to share the point
    a2 = rotations.axis_rotation(axis_global, 0.8) @ mbd.attitude(b1, q1[3:])
    theta2 = mbd.rotation_angles(a2 @ b2.orientation.T)
    local1 = jnp.array([0.3, -0.1, 0.2])
    local2 = jnp.array([-0.2, 0.4, 0.1])
    joint = mbd.point(b1, q1, local1)
    q2 = jnp.concatenate([joint - mbd.attitude(b2, theta2) @ local2, theta2])
    axis2 = mbd.attitude(b2, theta2).T @ axis_global
    normals1 = jnp.array([[1.0, 0, 0], [0, 1.0, 0]])
    residual = lambda x: mbd.revolute(b1, x[:6], local1, normals1, b2, x[6:], local2, axis2)  # noqa: E731
    x = jnp.concatenate([q1, q2])
    np.testing.assert_allclose(residual(x), 0.0, atol=1e-15)
    assert np.linalg.matrix_rank(np.asarray(jax.jacfwd(residual)(x)), tol=1e-10) == 5


@pytest.mark.slow
def test_constraint_acceleration_term_is_the_second_time_derivative():
    """A qdd - gamma = d^2/dt^2 C(q(t)) and d/dt (D q') along q(t) = q + v t + a t^2 / 2."""
    body = _random_body(KEY)
    axle = jnp.array([0.0, 0.0, 1.0])
    up = jnp.array([0.0, 0.0, 1.0])
    holonomic = lambda x: jnp.stack([mbd.disc_height(body, x, axle, 0.3, up), x[0] * x[4] ** 2])  # noqa: E731
    nonholonomic = lambda x, v: mbd.disc_slip(body, x, v, axle, 0.3, jnp.eye(3)[:2])  # noqa: E731
    q, qdot = _random_state(jax.random.fold_in(KEY, 5))
    qdd = jax.random.normal(jax.random.fold_in(KEY, 6), (6,))
    path = lambda t: q + qdot * t + 0.5 * qdd * t**2  # noqa: E731
    c_second = (
        jax.grad(jax.grad(lambda t: holonomic(path(t))[0]))(0.0),
        jax.grad(jax.grad(lambda t: holonomic(path(t))[1]))(0.0),
    )
    d_first = jax.jacfwd(lambda t: nonholonomic(path(t), jax.jacfwd(path)(t)))(0.0)
    a = mbd.velocity_constraint_matrix(holonomic, nonholonomic, q)
    gamma = mbd.constraint_acceleration_term(holonomic, nonholonomic, q, qdot)
    np.testing.assert_allclose(a @ qdd - gamma, jnp.concatenate([jnp.stack(c_second), d_first]), rtol=1e-12, atol=1e-12)


def test_block_diagonal_and_index1_solve():
    blocks = jnp.stack(
        [mbd.mass_matrix(_random_body(jax.random.fold_in(KEY, i)), jnp.ones(6) * 0.1 * i) for i in range(3)]
    )
    dense = mbd.block_diagonal(blocks)
    np.testing.assert_array_equal(dense, scipy.linalg.block_diag(*np.asarray(blocks)))
    a = jax.random.normal(KEY, (5, 18))
    forces, gamma = jnp.arange(18.0), jnp.arange(5.0)
    qdd, nu = mbd.index1_accelerations(blocks, a, forces, gamma)
    full = np.block([[np.asarray(dense), np.asarray(a).T], [np.asarray(a), np.zeros((5, 5))]])
    expected = np.linalg.solve(full, np.concatenate([forces, gamma]))
    np.testing.assert_allclose(np.concatenate([qdd, nu]), expected, rtol=1e-10, atol=1e-10)


def test_rotation_angles_invert_rotation_at_any_heading():
    for theta in ([4.0, 0.3, -2.5], [-7.0, -1.2, 3.0], [np.pi / 2, 0.0, 0.0]):
        angles = mbd.rotation_angles(rotations.rotation(jnp.array(theta)))
        np.testing.assert_allclose(rotations.rotation(angles), rotations.rotation(jnp.array(theta)), atol=1e-15)
