"""Tyre laws: the Magic Formula 89 fits of the Schwalbe T03 against the reference file's check
values, derivatives against finite differences, the linear law and its link to the fits."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import reference

import bikejax

DATA = reference("dellorto2023_mf89_schwalbe_t03")


@pytest.mark.parametrize("pressure", bikejax.SCHWALBE_T03_PRESSURES)
def test_schwalbe_fits_reproduce_the_check_values(pressure):
    tyre = bikejax.schwalbe_t03(pressure)
    np.testing.assert_array_equal(tyre.Fy, DATA["coefficients"][f"{pressure}kPa"]["Fy"])
    np.testing.assert_array_equal(tyre.Mz, DATA["coefficients"][f"{pressure}kPa"]["Mz"])
    check = DATA["check_values"][f"{pressure}kPa Fz=0.4kN"]
    force = tyre.lateral_force(400.0, np.deg2rad(2.0), 0.0)
    assert float(force) == pytest.approx(check["Fy_N_at_alpha_2deg"], rel=1e-9, abs=0)
    stiffness = tyre.cornering_stiffness(400.0)
    assert float(stiffness) == pytest.approx(check["cornering_stiffness_N_per_rad_at_0"], rel=1e-9, abs=0)


def test_derivatives_agree_with_finite_differences():
    tyre = bikejax.schwalbe_t03(300)
    point = (550.0, 0.03, -0.05)  # camber away from the |camber| kink at zero
    for law in (tyre.lateral_force, tyre.aligning_moment):
        gradient = jax.grad(law, argnums=(0, 1, 2))(*point)
        for i, h in enumerate((1e-2, 1e-6, 1e-6)):
            up = list(point)
            down = list(point)
            up[i] += h
            down[i] -= h
            difference = (law(*up) - law(*down)) / (2 * h)
            assert float(gradient[i]) == pytest.approx(float(difference), rel=1e-7), (law.__name__, i)
    # the stiffnesses are derivatives at zero slip and camber
    h = 1e-7
    assert float(tyre.cornering_stiffness(400.0)) == pytest.approx(
        float(tyre.lateral_force(400.0, h, 0.0) - tyre.lateral_force(400.0, -h, 0.0)) / (2 * h), rel=1e-7
    )
    assert float(tyre.aligning_stiffness(400.0)) == pytest.approx(
        -float(tyre.aligning_moment(400.0, h, 0.0) - tyre.aligning_moment(400.0, -h, 0.0)) / (2 * h), rel=1e-7
    )


def test_sign_convention_and_transformations():
    tyre = bikejax.schwalbe_t03(400)
    loads = jnp.array([200.0, 400.0, 800.0])
    # a positive slip angle: a positive lateral force and an aligning (negative) moment change
    assert np.all(tyre.lateral_force(loads, 0.03, 0.0) > tyre.lateral_force(loads, 0.0, 0.0))
    assert np.all(tyre.aligning_moment(loads, 0.03, 0.0) < tyre.aligning_moment(loads, 0.0, 0.0))
    assert np.all(tyre.camber_stiffness(loads) > 0)  # camber thrust towards the lean
    vmapped = jax.vmap(tyre.lateral_force, in_axes=(0, None, None))(loads, 0.02, 0.01)
    np.testing.assert_allclose(jax.jit(tyre.lateral_force)(loads, 0.02, 0.01), vmapped, rtol=1e-14)
    # a batch of tyres is a batch of pytrees; the coefficients are traced leaves
    grad = jax.grad(lambda t: t.lateral_force(400.0, 0.02, 0.0))(tyre)
    assert grad.Fy.shape == (14,) and float(grad.Fy[1]) != 0.0


def test_linearized_law_is_the_stiffness_per_unit_load():
    tyre = bikejax.schwalbe_t03(500, relaxation=0.2)
    linear = tyre.linearized(400.0)
    assert float(linear.cornering) == pytest.approx(float(tyre.cornering_stiffness(400.0)) / 400.0, rel=1e-14)
    assert float(linear.camber) == pytest.approx(float(tyre.camber_stiffness(400.0)) / 400.0, rel=1e-14)
    assert float(linear.aligning) == pytest.approx(float(tyre.aligning_stiffness(400.0)) / 400.0, rel=1e-14)
    assert float(linear.relaxation) == 0.2
    law = bikejax.LinearTyre(cornering=11.46, camber=0.573, aligning=0.02, relaxation=0.175)
    assert float(law.lateral_force(300.0, 0.01, 0.1)) == pytest.approx((11.46 * 0.01 + 0.573 * 0.1) * 300.0)
    assert float(law.aligning_moment(300.0, 0.01, 0.1)) == pytest.approx(-0.02 * 0.01 * 300.0)


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="schwalbe_t03: pressure must be one of"):
        bikejax.schwalbe_t03(350)
    with pytest.raises(ValueError, match="MagicFormula89: Fy must hold 14 coefficients"):
        bikejax.MagicFormula89(Fy=np.zeros(13), Mz=np.zeros(18))
    with pytest.raises(ValueError, match="MagicFormula89: relaxation must be > 0"):
        bikejax.MagicFormula89(Fy=np.ones(14), Mz=np.ones(18), relaxation=0.0)
    with pytest.raises(bikejax.InvalidParameterError, match="cornering must be > 0"):
        bikejax.LinearTyre(cornering=0.0, camber=0.5, aligning=0.0, relaxation=0.1)
    with pytest.raises(TypeError, match="Tyres: rear must be a LinearTyre or a MagicFormula89"):
        bikejax.Tyres(bikejax.benchmark())
