"""The four-body bicycle: reference configuration, constraints, Basu-Mandal accelerations."""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import reference

import bikejax
from bikejax import bicycle

MB = bikejax.to_multibody(bikejax.benchmark())
state = jax.jit(bicycle.state)
accelerations = jax.jit(bicycle.accelerations, static_argnames="mode")


@functools.cache
def _basu_mandal():
    """Basu-Mandal et al. (2007) Table 1 state in our coordinates, and its accelerations.

    Sign mapping (benchmark_frame of the reference file -> ours): our axes are Meijaard's
    rotated by pi about X, so yaw and pitch change sign (about z down / y right there,
    about Z up / Y left here), roll and steer keep theirs (ours are defined in Meijaard's
    convention), and the wheel rates relative to their frames change sign (right-handed
    about the right axle there, positive rolling forward here).
    """
    data = reference("basu_mandal2007")["benchmark_frame"]
    q0, rates = data["q"], data["qd"]
    q, qdot = state(
        MB, yaw=q0["yaw"], roll=q0["roll"], steer=q0["steer"], roll_rate=rates["roll"],
        steer_rate=rates["steer"], rear_spin_rate=-rates["rear_wheel"],
    )  # fmt: skip
    return data, q, qdot


def _benchmark_frame(q, qdot, qdd):
    """Yaw, roll, pitch, steer (and the wheels' relative rates) in the benchmark frame."""
    steer = lambda x: bicycle.roll_steer(MB, x)[1]  # noqa: E731
    steer_rate = jax.jvp(steer, (q,), (qdot,))[1]
    steer_acceleration = (
        jax.jvp(lambda x: jax.jvp(steer, (x,), (qdot,))[1], (q,), (qdot,))[1] + jax.grad(steer)(q) @ qdd
    )
    out = {}
    for name, v, s in (("qd", qdot, steer_rate), ("qdd", qdd, steer_acceleration)):
        out[name] = {
            "yaw": -v[9], "roll": v[10], "pitch": -v[11], "steer": s,
            "rear_wheel": -(v[5] - v[11]), "front_wheel": -(v[23] - v[17]),
        }  # fmt: skip
    out["q"] = {"yaw": -q[9], "roll": q[10], "pitch": -q[11], "steer": bicycle.roll_steer(MB, q)[1]}
    return out


@pytest.mark.slow
def test_basu_mandal_state_is_consistent():
    data, q, qdot = _basu_mandal()
    assert np.max(np.abs(bicycle.holonomic_residual(MB, q))) < 1e-14
    assert np.max(np.abs(bicycle.velocity_constraint_residual(MB, q, qdot))) < 1e-13
    ours = _benchmark_frame(q, qdot, jnp.zeros(24))
    for key in ("q", "qd"):
        for name, value in data[key].items():
            assert float(ours[key][name]) == pytest.approx(value, abs=1e-12), (key, name)


@pytest.mark.slow
def test_basu_mandal_accelerations_to_1e_10():
    data, q, qdot = _basu_mandal()
    qdd, _ = accelerations(MB, q, qdot, mode="coast")
    ours = _benchmark_frame(q, qdot, qdd)["qdd"]
    errors = {name: abs(float(ours[name]) - value) for name, value in data["qdd"].items()}
    assert max(errors.values()) < 1e-10, errors


@pytest.mark.slow
def test_reference_configuration_satisfies_constraints():
    q, qdot = bicycle.reference_state(MB, 4.0)
    for mode, rows in (("driven", 18), ("coast", 17)):
        residual = bicycle.holonomic_residual(MB, q, 0.7, mode=mode, spin_rate=0.0)
        assert residual.shape == (rows,) and np.max(np.abs(residual)) < 1e-14
        assert bicycle.velocity_constraint_matrix(MB, q, mode=mode).shape == (rows + 4, 24)
    drive = bicycle.velocity_constraint_residual(MB, q, qdot, 0.5, mode="driven", spin_rate=4.0 / 0.3)
    assert np.max(np.abs(drive)) < 1e-14
    qdd, _ = accelerations(MB, q, qdot, mode="coast")
    assert np.max(np.abs(qdd)) < 1e-12  # steady straight running


def test_mass_matrix_symmetric_positive_definite():
    _, q, _ = _basu_mandal()
    m = np.asarray(bicycle.mass_matrix(MB, q))
    np.testing.assert_array_equal(m, m.T)
    assert np.all(np.linalg.eigvalsh(m) > 0)


def test_constraint_forces_do_no_work_when_coasting():
    """dE/dt = 0 (no friction, rolling contacts and joints workless) at the Basu-Mandal state."""
    _, q, qdot = _basu_mandal()
    qdd, _ = accelerations(MB, q, qdot, mode="coast")
    power = jax.jvp(lambda x, v: bicycle.energy(MB, x, v), (q, qdot), (qdot, qdd))[1]
    assert abs(float(power)) < 1e-10 * float(bicycle.energy(MB, q, qdot) - bicycle.energy(MB, q, 0 * qdot))


@pytest.mark.parametrize("heading", [math.pi / 2, -math.pi / 2, 3.7, 2 * math.pi + 1.0])
def test_any_heading(heading):
    """Rotating the Basu-Mandal state about the vertical changes no body-relative motion,
    including at 90 degrees, where the seed's X-Y-Z angles lock."""
    data, _, _ = _basu_mandal()
    rates = data["qd"]
    q, qdot = state(
        MB, yaw=heading, roll=data["q"]["roll"], steer=data["q"]["steer"], roll_rate=rates["roll"],
        steer_rate=rates["steer"], rear_spin_rate=-rates["rear_wheel"], x=2.0, y=-1.0,
    )  # fmt: skip
    assert np.max(np.abs(bicycle.holonomic_residual(MB, q))) < 1e-13
    assert float(q[9]) == pytest.approx(-heading, abs=1e-15)
    qdd, _ = accelerations(MB, q, qdot, mode="coast")
    ours = _benchmark_frame(q, qdot, qdd)["qdd"]
    for name, value in data["qdd"].items():
        assert float(ours[name]) == pytest.approx(value, abs=1e-10), name


def test_driven_mode_holds_the_wheel_rate():
    _, q, qdot = _basu_mandal()
    qdd, _ = accelerations(MB, q, qdot, mode="driven")
    assert abs(float(qdd[5] - qdd[11])) < 1e-12
    coast, _ = accelerations(MB, q, qdot, mode="coast")
    assert abs(float(coast[5] - coast[11])) > 0.1


def test_roll_steer_returns_the_state_angles():
    q, _ = state(MB, yaw=0.3, roll=-0.2, steer=2.5)  # steer beyond 90 degrees is fine
    np.testing.assert_allclose(bicycle.roll_steer(MB, q), [-0.2, 2.5], atol=1e-14)


def test_unknown_mode():
    q, _ = bicycle.reference_state(MB, 1.0)
    with pytest.raises(ValueError, match="mode"):
        bicycle.holonomic_residual(MB, q, mode="pedal")


def test_state_iterations_keyword_is_deprecated_and_still_solves_the_pitch():
    with pytest.warns(DeprecationWarning, match=r"iterations=\) is deprecated since 2026-12-17, 0.2.0"):
        q, _ = bicycle.state(MB, roll=0.1, steer=0.2, iterations=12)
    np.testing.assert_allclose(bicycle.holonomic_residual(MB, q), 0.0, atol=1e-12)
