"""Toroidal crowns: the contact point is the torus's lowest point, zero crowns are the knife
edge exactly, and the closed-form linear terms agree with the exact linearization of the
multibody model with crowns."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import load_measured

import bikejax
from bikejax._multibody import bodies as mbd


def crowned_model(bike, rear, front) -> bikejax.LinearModel:
    system = bikejax.linear_system(bikejax.Bicycle(bike, wheels=bikejax.ToroidalWheels(rear=rear, front=front)))
    return bikejax.LinearModel(system.M, system.C1, system.K0, system.K2, system.g)


def test_contact_point_is_the_lowest_point_of_the_torus():
    up = jnp.array([0.0, 0.0, 1.0])
    centre = jnp.array([0.2, -0.1, 0.5])
    radius, crown = 0.35, 0.03
    for lean in (0.0, 0.3, -0.7):
        axle = jnp.array([0.1 * np.cos(lean), np.cos(lean), np.sin(lean)])
        axle = axle / jnp.linalg.norm(axle)
        contact = np.asarray(mbd.disc_contact_point(centre, axle, radius, up, crown))
        # the torus: a tube of radius `crown` about the circle of radius `radius - crown` in the disc's plane
        e1 = np.cross(np.asarray(axle), [1.0, 0.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(np.asarray(axle), e1)
        u, w = np.meshgrid(np.linspace(0, 2 * np.pi, 721), np.linspace(0, 2 * np.pi, 721))
        ring = np.cos(u)[..., None] * e1 + np.sin(u)[..., None] * e2
        tube = np.cos(w)[..., None] * ring + np.sin(w)[..., None] * np.asarray(axle)
        surface = np.asarray(centre) + (radius - crown) * ring + crown * tube
        lowest = surface.reshape(-1, 3)[np.argmin(surface[..., 2])]
        assert contact[2] == pytest.approx(lowest[2], abs=1e-5)
        np.testing.assert_allclose(contact, lowest, atol=5e-3)  # the grid's spacing
    upright = mbd.disc_contact_point(centre, jnp.array([0.0, 1.0, 0.0]), radius, up, crown)
    np.testing.assert_allclose(upright, centre - radius * up, atol=1e-15)  # radius: to the upright contact


def test_zero_crowns_are_the_knife_edge_and_equal_crowns_lower_the_roll_axis():
    bench = bikejax.benchmark()
    plain = bikejax.linear_model(bench)
    for a, b in zip(crowned_model(bench, 0.0, 0.0), plain):
        np.testing.assert_array_equal(a, b)
    # equal crowns t: the bicycle, steer locked, rolls about the line through the crown circles'
    # lowest points, t above the ground, so its roll stiffness grows by m t g
    t = 0.02
    mass = bench.mR + bench.mB + bench.mH + bench.mF
    shift = np.asarray(crowned_model(bench, t, t).K0 - plain.K0)
    assert shift[0, 0] == pytest.approx(mass * t, rel=1e-13)
    state = bikejax.state_space(bikejax.Bicycle(bench, wheels=bikejax.ToroidalWheels(rear=t, front=t)), 5.0)[0]
    np.testing.assert_allclose(state, bikejax.state_matrix(crowned_model(bench, t, t), 5.0), rtol=1e-13, atol=1e-13)


def test_critical_speeds_are_differentiable_in_the_crowns():
    bench, wheels = bikejax.toroidal_benchmark()
    assert (wheels.rear, wheels.front) == bikejax.OBD_CROWNS == (0.0115, 0.0125)

    def weave(crowns):
        return bikejax.critical_speeds(crowned_model(bench, crowns[0], crowns[1])).weave

    crowns = jnp.array(bikejax.OBD_CROWNS)
    gradient = jax.grad(weave)(crowns)
    for i in range(2):
        h = jnp.zeros(2).at[i].set(1e-6)
        assert float(gradient[i]) == pytest.approx(float(weave(crowns + h) - weave(crowns - h)) / 2e-6, rel=1e-6)
    with pytest.raises(bikejax.InvalidParameterError, match="rear must be >= 0"):
        bikejax.ToroidalWheels(rear=-0.01, front=0.0)


@pytest.mark.slow
def test_closed_form_agrees_with_the_linearized_multibody_model():
    bikes = [bikejax.benchmark(), bikejax.riderless(), load_measured("Browser"), load_measured("Pista")]
    for bench in bikes:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the triangle inequality of measured data
            mb = bikejax.to_multibody(bench)
        knife = bikejax.linearize(mb)
        zero = bikejax.linearize(bikejax.Bicycle(mb, wheels=bikejax.ToroidalWheels(rear=0.0, front=0.0)))
        for name in ("M", "C1", "K0", "K2", "g"):
            np.testing.assert_allclose(getattr(zero, name), getattr(knife, name), rtol=0, atol=1e-13, err_msg=name)
        for rear, front in ((0.0115, 0.0125), (0.03, 0.0), (0.0, 0.04), (0.05, 0.02)):
            wheels = bikejax.ToroidalWheels(rear=rear, front=front)
            exact = bikejax.linearize(bikejax.Bicycle(mb, wheels=wheels))
            closed = crowned_model(bench, rear, front)
            for name in ("M", "C1", "K0", "K2"):
                a, b = getattr(closed, name), getattr(exact, name)
                np.testing.assert_allclose(a, b, rtol=0, atol=1e-10, err_msg=f"{name} {rear} {front}")


def test_a_crown_not_below_its_wheel_radius_is_refused_and_invalid_when_traced():
    """A crown radius must be smaller than its wheel's radius (R - t is the crown circle's):
    refused with the part and the wheel named when the bicycle is made, False in `valid`
    when traced (a batch flags it, never raises)."""
    bike = bikejax.benchmark()
    with pytest.raises(ValueError, match="front crown radius must be smaller than its wheel's radius"):
        bikejax.Bicycle(bike, wheels=bikejax.ToroidalWheels(rear=0.01, front=float(bike.rF)))
    valid = jax.jit(lambda t: bikejax.Bicycle(bike, wheels=bikejax.ToroidalWheels(rear=t, front=0.01)).valid())
    assert bool(valid(0.29)) and not bool(valid(0.31))
