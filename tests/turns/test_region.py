"""The whole region of stable steady turns: the global map and its components.

Independent truth: `turn_eigenvalues` of `steady_turn_at_speed` directly on a grid, the
seven hands-free turns of Basu-Mandal (../shared/reference/basu_mandal_turns.json), and the
tongue's published numbers. One region per mode, shared by the tests.
"""

import math

import numpy as np
import pytest
from conftest import reference

import bikejax
from bikejax._turns.atlas import MAX_SPEED

BENCH = bikejax.benchmark()
NEAR = 0.03  # [m/s]: grid points this close to an interval's end are not compared (the eigenvalue check's own rounding)


@pytest.fixture(scope="module")
def region():
    return bikejax.turn_region(BENCH, "coast")


@pytest.mark.slow
def test_the_tongue_keeps_its_numbers_and_is_one_component_of_many(region):
    assert math.degrees(float(region.tip.roll)) == pytest.approx(9.2572, abs=1e-4)
    assert float(region.tip.speed) == pytest.approx(2.78956, abs=1e-5)
    assert float(region.tip.steer_torque) == pytest.approx(-0.85825, abs=1e-5)
    assert math.degrees(float(region.largest_roll)) == pytest.approx(12.4725, abs=1e-4)
    assert float(region.largest_roll_speed) == pytest.approx(4.5356, abs=1e-4)
    tongue = region.tongue
    assert tongue is not None and tongue.largest_roll == float(region.largest_roll) and tongue.closed
    # the whole set reaches much further (on both branches) and runs on past the map's speed edge
    assert {c.branch for c in region.components} == {"normal", "reversed"}
    assert float(region.overall_largest_roll) > math.radians(60)
    assert not bool(region.closed) and any(c.kind == "domain" for c in region.components[0].boundary)


@pytest.mark.slow
def test_stable_agrees_with_the_eigenvalues_on_a_grid(region):
    """The named turns, then a grid of 20 x 16 turns of the branch through upright, each
    point compared with `stable` except within `NEAR` of an interval's end."""
    speed = np.array([6.5, 9.0, 6.5])
    roll = np.radians([45.0, 57.0, 30.0])
    assert region.stable(speed, roll, "normal").tolist() == [True, True, False]
    assert not region.stable(6.5, math.radians(30.0))  # on no branch either
    speeds, rolls = np.meshgrid(np.linspace(3.0, 12.5, 20), np.radians(np.linspace(2.0, 62.0, 16)), indexing="ij")
    turn = bikejax.steady_turn_at_speed(BENCH, speeds, rolls)
    values = np.asarray(bikejax.turn_eigenvalues(BENCH, turn, "coast"))
    known = np.asarray(turn.exists) & (np.abs(np.asarray(turn.steer)) < math.pi / 2)
    truth = np.all(values.real < 0, axis=-1)
    answer = region.stable(speeds, rolls, "normal")
    ends = np.full(speeds.shape, np.inf)
    for j in range(rolls.shape[1]):
        for lo, hi in region.speed_intervals(float(rolls[0, j]), "normal"):
            ends[:, j] = np.minimum(ends[:, j], np.minimum(np.abs(speeds[:, j] - lo), np.abs(speeds[:, j] - hi)))
    compared = known & (ends > NEAR)
    assert compared.sum() > 0.9 * known.sum() and truth[compared].sum() >= 10
    np.testing.assert_array_equal(answer[compared], truth[compared])


@pytest.mark.slow
def test_speed_interval_ends_are_stability_boundaries(region):
    """At 45 degrees the normal branch is stable on one interval; its ends are turns with a
    zero largest real part (exact roots, not grid points)."""
    ((lo, hi),) = region.speed_intervals(math.radians(45.0), "normal")
    assert 6.3 < lo < 6.5 < hi < 6.6
    turn = bikejax.steady_turn_at_speed(BENCH, np.array([lo, hi, 0.5 * (lo + hi)]), np.full(3, math.radians(45.0)))
    largest = np.max(np.asarray(bikejax.turn_eigenvalues(BENCH, turn, "coast")).real, axis=-1)
    np.testing.assert_allclose(largest[:2], 0.0, atol=1e-8)
    assert largest[2] < 0


@pytest.mark.slow
def test_basu_mandal_stable_turns_lie_in_a_reversed_handlebar_component(region):
    """His turns are left turns (roll < 0): their mirrors, right turns, are asked. The two
    stable ones (6, 7) lie inside a stable component of the reversed branch, the five
    unstable ones outside every component of their own branch."""
    data = reference("basu_mandal_turns")
    roll = np.array([t["psi"] - math.pi / 2 for t in data["turns"]])  # the mirror of the file's mapping
    steer = np.array([t["psi_f"] for t in data["turns"]])
    turn = bikejax.steady_turn(BENCH, roll, steer)
    speed = np.asarray(turn.speed)
    branch = np.where(np.abs(steer) > math.pi / 2, "reversed", "normal")
    inside = [bool(region.stable(speed[i], roll[i], branch[i])) for i in range(len(roll))]
    assert inside == [t["stable"] for t in data["turns"]] and branch[5] == branch[6] == "reversed"


@pytest.mark.slow
def test_the_riderless_capsize_fold_runs_to_the_speed_edge_and_does_not_close():
    """Why the riderless bicycle's tongue does not close: its capsize fold curve climbs with
    the speed without turning back (traced: 48 steps, to about 58 degrees at 26 m/s), and on
    the map the component it bounds reaches the speed edge; the Bogdanov-Takens point at the
    end of the weave Hopf curve is where that meets another fold segment of the boundary."""
    region = bikejax.turn_region(bikejax.riderless(), "coast")
    assert not bool(region.tongue_closed) and not bool(region.closed)
    traced = np.isfinite(np.asarray(region.fold.roll))
    roll, speed = (np.asarray(x)[traced] for x in (region.fold.roll, region.fold.speed))
    assert np.all(np.diff(roll) > 0) and np.all(np.diff(speed[2:]) > 0) and speed[-1] > MAX_SPEED
    tongue = region.tongue
    kinds = [c.kind for c in tongue.boundary]
    assert not tongue.closed and "domain" in kinds and kinds.count("fold") >= 2 and "upright" in kinds
