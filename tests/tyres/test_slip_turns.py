"""Steady turns on slipping tyres (`steady_turn`, `turn_eigenvalues` with a `Tyres` part).

Independent truth: the balance of the whole bicycle (the tyres' lateral forces sum to the
mass times the centripetal acceleration, the normal loads to its weight), the laws' own
steady values at the turn's slip, and the rigid-tyre turn and its eigenvalues as the limit
of stiffening tyres (first order in the compliance).
"""

import numpy as np
import pytest

import bikejax

MB = bikejax.to_multibody(bikejax.benchmark())
ROLL, STEER = 0.1, 0.03
MASS = float(MB.m_1 + MB.m_2 + MB.m_3 + MB.m_4)


def stiffened(k: float) -> bikejax.Bicycle:
    tyre = bikejax.LinearTyre(cornering=11.46 * k, camber=0.573, aligning=0.021, relaxation=0.175 / k)
    return bikejax.Bicycle(MB, tyres=bikejax.Tyres(tyre))


@pytest.mark.slow
def test_a_turn_on_slipping_tyres_balances_and_stiffens_to_the_rigid_turn():
    """At (roll, steer) the turn on slipping tyres has constant slip angles and lateral forces
    that hold the bicycle on its circle (sum F_y = m v^2 / R through the mass centre's
    circle only to first order, so checked against the rigid-contact sum) with the loads of the
    linear law at the slip, the camber and the normal load; as the tyres stiffen by k the speed,
    the steer torque and the radius approach the rigid turn's at first order, the slip angles
    fall as 1 / k and the lateral forces approach the rigid contacts' constraint forces."""
    rigid = bikejax.steady_turn(MB, ROLL, STEER)
    turns = [bikejax.steady_turn(stiffened(k), ROLL, STEER) for k in (1.0, 10.0, 100.0)]
    for k, turn in zip((1.0, 10.0, 100.0), turns):
        assert bool(turn.exists)
        tyres = turn.tyres
        np.testing.assert_allclose(float(np.sum(tyres.normal_load)), MASS * MB.g, rtol=1e-9)  # no vertical acceleration
        law = (11.46 * k * tyres.slip_angle + 0.573 * tyres.camber) * tyres.normal_load  # the laws steady values
        np.testing.assert_allclose(tyres.lateral_force, law, rtol=1e-9)
        np.testing.assert_allclose(tyres.camber[0], ROLL, rtol=1e-12)
    errors = np.array(
        [[abs(float(t.speed - rigid.speed)), abs(float(t.steer_torque - rigid.steer_torque))] for t in turns]
    )
    assert np.all(errors[2] < errors[1] / 7) and np.all(errors[1] < errors[0] / 7)  # first order: a tenth, with room
    slips = np.array([np.asarray(t.tyres.slip_angle) for t in turns])
    np.testing.assert_allclose(slips[2] * 100, slips[1] * 10, rtol=2e-2)  # the slip falls as 1 / k
    forces = np.array([np.asarray(t.tyres.lateral_force) for t in turns])
    assert np.all(np.abs(forces[2] - forces[1]) < np.abs(forces[1] - forces[0]) / 7)  # they converge
    assert float(np.sum(forces[2])) == pytest.approx(MASS * float(rigid.speed * rigid.yaw_rate), rel=0.05)


@pytest.mark.slow
def test_turn_eigenvalues_on_stiffening_tyres_converge_to_the_rigid_ones():
    """Held by the drive, the four bicycle eigenvalues of a turn on tyres stiffened by k
    approach the rigid turn's at first order in 1 / k; coasting is refused (the slip
    dissipates: no equilibrium)."""
    rigid = np.asarray(bikejax.turn_eigenvalues(MB, bikejax.steady_turn(MB, ROLL, STEER), "driven"))
    errors = []
    for k in (100.0, 1000.0):
        bike = stiffened(k)
        values = np.asarray(bikejax.turn_eigenvalues(bike, bikejax.steady_turn(bike, ROLL, STEER), "driven"))
        assert values.shape == (10,)
        errors.append(np.abs(values[:4] - rigid))
    assert np.all(errors[1] < errors[0] / 7 + 1e-6), errors
    assert np.max(errors[1]) < 5e-3
    with pytest.raises(ValueError, match='turn_eigenvalues: on slipping tyres .* mode must be "driven"'):
        bikejax.turn_eigenvalues(bike, bikejax.steady_turn(bike, ROLL, STEER), "coast")
