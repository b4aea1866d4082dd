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
from bikejax._turns import steady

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
    return bikejax.turn_region(BENCH, "coast")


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


@pytest.mark.slow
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


@pytest.mark.slow
def test_peterson_turn_needs_a_right_hand_torque(turns, eigenvalues):
    """His torque to 1e-9; the file calls the turn stable, but its speed lies above the
    upright capsize speed and a small capsize eigenvalue is positive (docs/steady_turns.md)."""
    data, turn = turns
    peterson = data["peterson2011"]
    i = len(data["turns"])
    assert turn.steer_torque[i] == pytest.approx(peterson["steer_torque"], rel=1e-9)
    # Moore's rear frame pitch is lam at the upright reference: ours is measured from it, nose down positive
    assert turn.pitch[i] == pytest.approx(BENCH.lam - peterson["pitch_of_rear_frame_plus_lam"], abs=1e-12)
    assert turn.yaw_rate[i] > 0 and turn.lateral_acceleration[i] > 0  # a right turn
    assert turn.speed[i] == pytest.approx(BENCH.rR * turn.spin_rate[i], rel=1e-14)
    assert turn.speed[i] > float(bikejax.critical_speeds(BENCH).capsize)
    assert 0.01 < np.max(eigenvalues["coast"][i].real) < 0.03 and 0.01 < np.max(eigenvalues["driven"][i].real) < 0.03


@pytest.mark.slow
def test_mirror_symmetry(turns, eigenvalues):
    data, turn = turns
    i, n = len(data["turns"]), len(data["turns"])  # Peterson's turn and its mirror; turn 6 and its mirror
    for a, b in ((i, i + 1), (5, n + 2)):
        assert turn.speed[b] == pytest.approx(turn.speed[a], rel=1e-12)
        assert turn.steer_torque[b] == pytest.approx(-turn.steer_torque[a], rel=1e-8, abs=1e-12)
        assert turn.yaw_rate[b] == pytest.approx(-turn.yaw_rate[a], rel=1e-12)
        for mode in ("coast", "driven"):
            np.testing.assert_allclose(eigenvalues[mode][b], eigenvalues[mode][a], rtol=1e-9, atol=1e-9)


@pytest.mark.slow
def test_upright_limit_of_the_eigenvalues(turns, upright, eigenvalues):
    assert np.all(np.asarray(upright.exists)) and np.all(np.asarray(upright.steer) == 0)
    linear = np.asarray(bikejax.eigenvalues(BENCH, SPEEDS))
    n = len(turns[1].roll)
    for mode in ("coast", "driven"):
        np.testing.assert_allclose(eigenvalues[mode][n:], linear, rtol=1e-9, atol=1e-9)


@pytest.mark.slow
def test_inverse_forms_find_the_turns_of_steady_turn(turns):
    """At Peterson's speed and roll, `steady_turn_at_speed` finds his steer and torque; the
    hands-free curve has zero torque, each point a turn of `steady_turn`, and leaves
    upright running at the capsize speed."""
    data, turn = turns
    i = len(data["turns"])
    at_speed = bikejax.steady_turn_at_speed(BENCH, np.full(3, turn.speed[i]), np.full(3, turn.roll[i]))  # 3: compiled
    assert float(at_speed.steer[0]) == pytest.approx(turn.steer[i], rel=1e-9)
    assert float(at_speed.steer_torque[0]) == pytest.approx(turn.steer_torque[i], rel=1e-9)
    free = bikejax.hands_free_turns(BENCH, np.radians([0.01, 2.0, 5.0, 10.0]))
    assert np.all(np.asarray(free.exists)) and np.all(np.abs(np.asarray(free.steer_torque)) < 1e-9)
    again = bikejax.steady_turn(BENCH, free.roll, free.steer)
    np.testing.assert_allclose(np.asarray(again.speed), np.asarray(free.speed), rtol=1e-10)
    capsize = float(bikejax.critical_speeds(BENCH).capsize)
    assert float(free.speed[0]) == pytest.approx(capsize, rel=1e-4)  # O(roll^2) from upright


@pytest.mark.slow
def test_gradients_of_the_torque_and_the_speed_match_central_differences(turns):
    """Tangents along the roll, the steer and the trail (the bicycle) at every fixture turn."""
    _, roll, steer = _angles()
    h = 1e-6

    @jax.jit
    def directional(droll, dsteer, dtrail):
        turn = lambda a, d, c: bikejax.steady_turn(BENCH.replace(c=c), a, d)  # noqa: E731
        return jax.jvp(turn, (jnp.asarray(roll), jnp.asarray(steer), BENCH.c), (droll, dsteer, dtrail))[1]

    ones, zeros = np.ones_like(roll), np.zeros_like(roll)
    for droll, dsteer, dtrail in ((ones, zeros, 0.0), (zeros, ones, 0.0), (zeros, zeros, 1.0)):
        tangent = directional(droll, dsteer, dtrail)
        plus, minus = (
            bikejax.steady_turn(BENCH.replace(c=BENCH.c + k * h * dtrail), roll + k * h * droll, steer + k * h * dsteer)
            for k in (1, -1)
        )
        for field in ("steer_torque", "speed"):
            difference = (getattr(plus, field) - getattr(minus, field)) / (2 * h)
            np.testing.assert_allclose(getattr(tangent, field), difference, rtol=1e-5, atol=1e-6)


@pytest.mark.slow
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


@pytest.mark.slow
def test_straight_running_and_a_missing_hands_free_turn_are_no_turns():
    """Steer 0 or pi (to rounding) is straight running: no speed is determined, so no turn
    (not 1.9e9 m/s); a hands-free turn that does not exist has NaN fields."""
    _, roll, steer = _angles()
    roll, steer = roll.copy(), steer.copy()
    roll[:3], steer[:3] = -1.0, [0.0, -math.pi, math.pi]
    turn = bikejax.steady_turn(BENCH, roll, steer)  # the fixture's shape: no new compile
    np.testing.assert_array_equal(np.asarray(turn.exists[:3]), False)
    assert np.all(np.isnan(np.asarray(turn.speed[:3]))) and np.all(np.asarray(turn.exists[3:]))
    free = bikejax.hands_free_turns(BENCH, np.array([0.5, 0.5, 0.5, np.radians(2.0)]))  # the shape of a test above
    assert not np.any(np.asarray(free.exists[:3])) and bool(free.exists[3])
    for field in ("speed", "steer_torque", "steer", "yaw_rate"):
        assert np.all(np.isnan(np.asarray(getattr(free, field))[:3])), field


@pytest.mark.slow
def test_arguments_are_checked_and_numbers_of_any_type_share_one_program(turns, monkeypatch):
    """Strings and bools are refused by name; a batch runs in chunks (here of one turn) that
    give the unchunked numbers; Python, NumPy and JAX numbers reuse one compiled program."""
    for bad in ("0.1", True, None):
        with pytest.raises(ValueError, match="steady_turn: roll must be a real number"):
            bikejax.steady_turn(BENCH, bad, 0.03)
    with pytest.raises(ValueError, match="bike must be a Benchmark or a Multibody"):
        bikejax.steady_turn({"c": 0.08}, 0.1, 0.03)
    _, turn = turns
    _, roll, steer = _angles()
    monkeypatch.setattr(steady, "CHUNK_SIZE", 1)
    chunked = bikejax.steady_turn(BENCH, roll[:2], steer[:2])
    for field in ("speed", "steer_torque", "pitch"):
        np.testing.assert_allclose(np.asarray(getattr(chunked, field)), getattr(turn, field)[:2], rtol=1e-13)
    programs = steady._kernel._cache_size()
    for a, d, bike in (
        (float(roll[0]), float(steer[0]), BENCH),
        (np.float64(roll[0]), np.float64(steer[0]), BENCH.replace(c=np.float64(BENCH.c))),
        (jnp.asarray(roll[0]), np.array([steer[0]]), bikejax.to_multibody(BENCH)),
    ):
        one = bikejax.steady_turn(bike, a, d)
        assert float(np.ravel(one.speed)[0]) == pytest.approx(turn.speed[0], rel=1e-12)
    assert steady._kernel._cache_size() == programs


@pytest.mark.slow
def test_eigenvalues_of_a_turn_of_another_bicycle_are_flagged(turns, upright):
    """A turn balances only the bicycle it was computed for: with another trail the
    fixture's turns are flagged (NaN), upright running (which balances any bicycle) is not."""
    both = _concat(turns[1], upright)
    other = np.asarray(bikejax.turn_eigenvalues(BENCH.replace(c=0.1), both, "driven"))  # the fixture's shape
    n = len(turns[1].roll)
    assert np.all(np.isnan(other[:n]))
    linear = np.asarray(bikejax.eigenvalues(BENCH.replace(c=0.1), SPEEDS))
    np.testing.assert_allclose(other[n:], linear, rtol=1e-9, atol=1e-9)


@pytest.mark.slow
def test_region_meets_the_upright_speeds_and_closes_at_the_tip(region):
    speeds = bikejax.critical_speeds(BENCH)
    assert region.hopf.speed[0] == pytest.approx(float(speeds.weave), rel=1e-10)
    assert region.fold.speed[0] == pytest.approx(float(speeds.capsize), rel=1e-10)
    assert region.hopf.roll[0] == 0 and region.fold.roll[0] == 0
    assert bool(region.tip.exists) and bool(region.tongue_closed)
    for curve in (region.hopf, region.fold):
        last = np.flatnonzero(np.isfinite(np.asarray(curve.roll)))[-1]
        assert np.hypot(curve.speed[last] - region.tip.speed, 10 * (curve.roll[last] - region.tip.roll)) < 1.0
    assert 0 < float(region.largest_roll) <= math.pi / 2


def _simulate_turn(turn, i, kick, t_final, *, through_turn=False):
    """A coasting run at dt = 1 ms started exactly at turn i, with a roll-rate kick [rad/s]:
    by main's arguments (`speed = R_r s`, the pitch and the dependent rates solved by
    `simulate`), or by `simulate(..., turn=)` where it exists."""
    one = jax.tree.map(lambda x: np.asarray(x)[i], turn)  # a rider's lean is None without one
    if through_turn:
        return bikejax.simulate(
            BENCH, None, t_final, turn=one, roll_rate=kick, mode="coast", solver=bikejax.RK4(dt=1e-3, save_every=100)
        )
    return bikejax.simulate(
        BENCH, float(one.speed), t_final, roll=float(one.roll), steer=float(one.steer), roll_rate=kick,
        steer_torque=float(one.steer_torque), mode="coast", solver=bikejax.RK4(dt=1e-3, save_every=100),
    )  # fmt: skip


@pytest.mark.slow
def test_simulation_stays_in_a_stable_turn_and_leaves_an_unstable_one_at_its_rate(turns, eigenvalues):
    """Basu-Mandal's turn 6 (stable) stays put over 5 s; turn 2 (a real eigenvalue 1.99
    1/s), kicked by 1e-9 rad/s, leaves at that rate once the stable modes have decayed."""
    _, turn = turns
    stable = _simulate_turn(turn, 5, 0.0, 5.0)
    assert bikejax.RESULTS(int(stable.status)) == bikejax.RESULTS.ok
    drift = max(
        np.max(np.abs(np.asarray(x) - x0)) for x, x0 in ((stable.roll, turn.roll[5]), (stable.steer, turn.steer[5]))
    )
    assert drift < 1e-8
    unstable = _simulate_turn(turn, 1, 1e-9, 5.0)
    roll_rate = np.abs(np.asarray(unstable.roll_rate))  # samples every 0.1 s
    rate = np.log(roll_rate[50] / roll_rate[30]) / 2.0
    assert rate == pytest.approx(np.max(eigenvalues["coast"][1].real), rel=1e-2)


@pytest.mark.slow
def test_simulate_from_a_steady_turn_argument_equals_the_explicit_start(turns):
    """`simulate(..., turn=)` (duck-typed: roll, steer, spin_rate, steer_torque) starts at
    the same state as the explicit arguments: the same run to rounding, and still put."""
    _, turn = turns
    through, explicit = (_simulate_turn(turn, 5, 0.0, 0.5, through_turn=flag) for flag in (True, False))
    for name in ("roll", "steer", "roll_rate", "steer_rate"):
        np.testing.assert_allclose(np.asarray(getattr(through, name)), np.asarray(getattr(explicit, name)), atol=1e-12)
    assert np.max(np.abs(np.asarray(through.roll) - turn.roll[5])) < 1e-8


@pytest.mark.slow
def test_largest_stable_roll_and_tip_speed_gradients_match_central_differences(region):
    """Reverse mode (as `optimize` uses) through the implicit derivatives of an interior
    maximum of the roll (the benchmark's, on the fold curve) and of the tip."""
    objective, maximize = bikejax.named_objective("largest-stable-roll")
    assert maximize and float(objective(BENCH)) == pytest.approx(float(region.largest_roll), rel=1e-12)

    def boundary(c):
        result = bikejax.turn_region(BENCH.replace(c=c))
        return jnp.stack([result.largest_roll, result.tip.speed])

    h = 1e-4
    gradient = np.asarray(jax.jacrev(boundary)(BENCH.c))
    difference = (np.asarray(boundary(BENCH.c + h)) - np.asarray(boundary(BENCH.c - h))) / (2 * h)
    assert region.largest_roll > region.tip.roll  # the interior maximum, not the tip
    np.testing.assert_allclose(gradient, difference, rtol=1e-5)


@pytest.mark.slow
def test_cli_prints_the_region_and_writes_the_curves(region, tmp_path, capsys):
    from bikejax._cli import main

    path = tmp_path / "region.json"
    assert main(["turns", "--bike", "benchmark", "--roll", "5deg", "--json", str(path)]) == 0
    out = capsys.readouterr().out
    assert "tongue: largest roll [deg]" in out and "stable from [m/s] 1 (normal, tongue)" in out
    payload = __import__("json").loads(path.read_text())
    assert payload["tip speed [m/s]"] == pytest.approx(float(region.tip.speed), rel=1e-12)
    tongue = [row for row in payload["curves"] if row["component"] == [c.tongue for c in region.components].index(True)]
    assert {row["curve"] for row in tongue} == {"hopf", "fold", "upright"}
