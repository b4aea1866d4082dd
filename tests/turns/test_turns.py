"""Steady turns, their eigenvalues and the region of stable turns.

Independent truth: Basu-Mandal's seven hands-free turns and Peterson's turn
(../shared/reference/basu_mandal_turns.json), the linear benchmark model (upright limit),
mirror symmetry, central differences for the gradients, and the integrator. Compiled
programs are shared: the turns of every test are evaluated in a few batched calls of
fixed shapes.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import reference

import bikejax

BENCH = bikejax.benchmark()
SPEEDS = np.array([3.0, 5.0, 7.0])


def _angles():
    data = reference("basu_mandal_turns")
    roll = [math.pi / 2 - t["psi"] for t in data["turns"]]  # the file's mapping
    steer = [-t["psi_f"] for t in data["turns"]]
    peterson = data["peterson2011"]
    roll += [peterson["roll"], -peterson["roll"], -roll[5]]  # Peterson's turn, its mirror, turn 6's mirror
    steer += [peterson["steer"], -peterson["steer"], -steer[5]]
    return data, np.array(roll), np.array(steer)


@pytest.fixture(scope="module")
def turns():
    data, roll, steer = _angles()
    return data, jax.tree.map(np.asarray, bikejax.steady_turn(BENCH, roll, steer))


@pytest.fixture(scope="module")
def region():
    return jax.tree.map(np.asarray, bikejax.turn_region(BENCH, "coast"))


@pytest.fixture(scope="module")
def upright():
    """Straight running at SPEEDS, then turns just inside and outside the region."""
    return jax.tree.map(np.asarray, bikejax.steady_turn_at_speed(BENCH, SPEEDS, np.zeros(3)))


def _concat(*turns):
    return jax.tree.map(lambda *x: jnp.concatenate([jnp.atleast_1d(a) for a in x]), *turns)


@pytest.fixture(scope="module")
def eigenvalues(turns, upright):
    """Eigenvalues of the fixture's turns then of upright running, both modes (one call each)."""
    both = _concat(turns[1], upright)
    return {mode: np.asarray(bikejax.turn_eigenvalues(BENCH, both, mode)) for mode in ("coast", "driven")}


def test_basu_mandal_hands_free_turns(turns, eigenvalues):
    data, turn = turns
    n = len(data["turns"])
    assert np.all(np.asarray(turn.exists))
    np.testing.assert_array_less(np.abs(turn.steer_torque[:n]), 1e-8)
    for i, ref in enumerate(data["turns"]):
        assert turn.spin_rate[i] == pytest.approx(ref["rear_spin_rate"], rel=1e-8)
        assert turn.radius_wheel_centre[i] == pytest.approx(ref["radius_rear_wheel_centre"], rel=1e-8)
        values = eigenvalues["coast"][i]
        complex_pair = values[np.abs(values.imag) > 1e-9]
        real = np.sort(values[np.abs(values.imag) <= 1e-9].real)
        np.testing.assert_allclose(real, np.sort(ref["eigenvalues_real"]), atol=1e-7)
        np.testing.assert_allclose(complex_pair.real, ref["eigenvalues_complex_pair"][0], atol=1e-7)
        np.testing.assert_allclose(np.abs(complex_pair.imag), ref["eigenvalues_complex_pair"][1], atol=1e-7)
        assert bool(np.all(values.real < 0)) == ref["stable"] == (ref["number"] in (6, 7))


def test_peterson_turn_needs_a_right_hand_torque(turns):
    data, turn = turns
    peterson = data["peterson2011"]
    i = len(data["turns"])
    assert turn.steer_torque[i] == pytest.approx(peterson["steer_torque"], rel=1e-9)
    # Moore's rear frame pitch is lam at the upright reference: ours is measured from it, nose down positive
    assert turn.pitch[i] == pytest.approx(BENCH.lam - peterson["pitch_of_rear_frame_plus_lam"], abs=1e-12)
    assert turn.yaw_rate[i] > 0 and turn.lateral_acceleration[i] > 0  # a right turn
    assert turn.speed[i] == pytest.approx(BENCH.rR * turn.spin_rate[i], rel=1e-14)


def test_mirror_symmetry(turns, eigenvalues):
    data, turn = turns
    i, n = len(data["turns"]), len(data["turns"])  # Peterson's turn and its mirror; turn 6 and its mirror
    for a, b in ((i, i + 1), (5, n + 2)):
        assert turn.speed[b] == pytest.approx(turn.speed[a], rel=1e-12)
        assert turn.steer_torque[b] == pytest.approx(-turn.steer_torque[a], rel=1e-8, abs=1e-12)
        assert turn.yaw_rate[b] == pytest.approx(-turn.yaw_rate[a], rel=1e-12)
        for mode in ("coast", "driven"):
            np.testing.assert_allclose(eigenvalues[mode][b], eigenvalues[mode][a], rtol=1e-9, atol=1e-9)


def test_upright_limit_of_the_eigenvalues(turns, upright, eigenvalues):
    assert np.all(np.asarray(upright.exists)) and np.all(np.asarray(upright.steer) == 0)
    linear = np.asarray(bikejax.eigenvalues(BENCH, SPEEDS))
    n = len(turns[1].roll)
    for mode in ("coast", "driven"):
        np.testing.assert_allclose(eigenvalues[mode][n:], linear, rtol=1e-9, atol=1e-9)


def test_gradients_of_the_torque_and_the_speed_match_central_differences(turns):
    _, roll, steer = _angles()
    h = 1e-6

    @jax.jit
    def directional(droll, dsteer):
        turn = lambda a, d: bikejax.steady_turn(BENCH, a, d)  # noqa: E731
        return jax.jvp(turn, (jnp.asarray(roll), jnp.asarray(steer)), (droll, dsteer))[1]

    for droll, dsteer in ((np.ones_like(roll), 0 * roll), (0 * roll, np.ones_like(roll))):
        tangent = directional(droll, dsteer)
        plus = bikejax.steady_turn(BENCH, roll + h * droll, steer + h * dsteer)
        minus = bikejax.steady_turn(BENCH, roll - h * droll, steer - h * dsteer)
        for field in ("steer_torque", "speed"):
            difference = (getattr(plus, field) - getattr(minus, field)) / (2 * h)
            np.testing.assert_allclose(getattr(tangent, field), difference, rtol=1e-5, atol=1e-6)


def test_bad_input_raises_for_one_turn_and_is_flagged_in_a_batch():
    with pytest.raises(ValueError, match="roll"):
        bikejax.steady_turn(BENCH, math.pi / 2, 0.1)
    with pytest.raises(ValueError, match="steer"):
        bikejax.steady_turn(BENCH, 0.1, float("nan"))
    with pytest.raises(ValueError, match="broadcast"):
        bikejax.steady_turn(BENCH, np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="mode"):
        bikejax.turn_region(BENCH, "free")
    _, roll, steer = _angles()
    roll, steer = roll.copy(), steer.copy()
    roll[0], steer[1], roll[2], steer[3] = np.nan, np.inf, 2.0, 0.0  # NaN, inf, |roll| > 90 deg, no turn
    roll[3] = 0.0
    turn = bikejax.steady_turn(BENCH, roll, steer)  # the fixture's shape: no new compile
    np.testing.assert_array_equal(np.asarray(turn.exists[:4]), False)
    assert np.all(np.isnan(np.asarray(turn.speed[:4]))) and np.all(np.asarray(turn.exists[4:]))


def test_region_meets_the_upright_speeds_and_closes_at_the_tip(region):
    speeds = bikejax.critical_speeds(BENCH)
    assert region.hopf.speed[0] == pytest.approx(float(speeds.weave), rel=1e-10)
    assert region.fold.speed[0] == pytest.approx(float(speeds.capsize), rel=1e-10)
    assert region.hopf.roll[0] == 0 and region.fold.roll[0] == 0
    assert bool(region.tip.exists) and bool(region.closed)
    for curve in (region.hopf, region.fold):
        last = np.flatnonzero(np.isfinite(np.asarray(curve.roll)))[-1]
        assert np.hypot(curve.speed[last] - region.tip.speed, 10 * (curve.roll[last] - region.tip.roll)) < 1.0
    assert 0 < float(region.largest_roll) <= math.pi / 2


def test_simulation_stays_in_a_stable_turn_and_leaves_an_unstable_one_at_its_rate(turns, eigenvalues):
    """Basu-Mandal's turn 6 (stable) and turn 2 (a real eigenvalue 1.99 1/s), coasting."""
    _, turn = turns
    rates = []
    for i, kick in ((5, 0.0), (1, 1e-9)):
        run = bikejax.simulate(
            BENCH, float(turn.speed[i]), 5.0, 1e-3, roll=float(turn.roll[i]), steer=float(turn.steer[i]),
            roll_rate=kick, steer_torque=float(turn.steer_torque[i]), mode="coast", save_every=100,
        )  # fmt: skip
        assert bikejax.RESULTS(int(run.status)) == bikejax.RESULTS.ok
        if kick == 0.0:
            drift = max(np.max(np.abs(np.asarray(run.roll) - turn.roll[i])), np.max(np.abs(run.steer - turn.steer[i])))
            assert drift < 1e-8
        else:  # the roll rate grows at the largest eigenvalue once the stable modes have decayed
            roll_rate = np.abs(np.asarray(run.roll_rate))
            rates.append(np.log(roll_rate[50] / roll_rate[30]) / 2.0)
            largest = np.max(eigenvalues["coast"][i].real)
            assert rates[-1] == pytest.approx(largest, rel=1e-2)


def test_largest_stable_roll_gradient_matches_central_differences(region):
    objective, maximize = bikejax.named_objective("largest-stable-roll")
    assert maximize and float(objective(BENCH)) == pytest.approx(float(region.largest_roll), rel=1e-12)
    h = 1e-4
    gradient = jax.grad(lambda c: objective(BENCH.replace(c=c)))(BENCH.c)
    difference = (objective(BENCH.replace(c=BENCH.c + h)) - objective(BENCH.replace(c=BENCH.c - h))) / (2 * h)
    assert float(gradient) == pytest.approx(float(difference), rel=1e-4)


def test_cli_prints_the_region_and_writes_the_curves(region, tmp_path, capsys):
    from bikejax._cli import main

    path = tmp_path / "region.json"
    assert main(["turns", "--bike", "benchmark", "--roll", "5", "--json", str(path)]) == 0
    out = capsys.readouterr().out
    assert "largest roll [deg]" in out and "stable from [m/s]" in out
    payload = __import__("json").loads(path.read_text())
    assert payload["tip speed [m/s]"] == pytest.approx(float(region.tip.speed), rel=1e-12)
    assert {row["curve"] for row in payload["curves"]} == {"hopf", "fold"}
