"""The whole region of stable steady turns: the global map and its components.

Independent truth: `turn_eigenvalues` of `steady_turn_at_speed` directly on a grid, the
seven hands-free turns of Basu-Mandal (../shared/reference/basu_mandal_turns.json), and the
tongue's published numbers. One region per mode, shared by the tests.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import load_measured, reference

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
    # the whole set reaches much further (on both branches) and runs on past the map's speed edge: its largest
    # roll is a corner with that edge (the domain's number, flagged), each component one loop (no grid pieces)
    assert {c.branch for c in region.components} == {"normal", "reversed"}
    assert float(region.overall_largest_roll) > math.radians(60)
    assert not bool(region.closed) and any(c.kind == "domain" for c in region.components[0].boundary)
    assert region.overall_largest_roll_on.endswith("/domain") and float(region.overall_largest_roll_speed) == MAX_SPEED
    assert all(len({curve.loop for curve in c.boundary}) == 1 for c in region.components)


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
    # the map's continuation finds the traced weave Hopf curve's Bogdanov-Takens point independently
    tip = np.array([float(region.tip.speed), float(region.tip.roll), float(region.tip.steer)])
    assert np.min(np.max(np.abs(tongue.tips - tip), axis=1)) < 1e-6


def _exact_points(bike, components, mode):
    """The largest real parts of the eigenvalues (`turn_eigenvalues` of `steady_turn`) at
    every component's largest-roll point and its tips, sorted per point (k, 4)."""
    roll = np.array([c.largest_roll for c in components] + [t[1] for c in components for t in c.tips])
    steer = np.array([c.largest_roll_steer for c in components] + [t[2] for c in components for t in c.tips])
    turn = bikejax.steady_turn(bike, roll, steer)
    return np.sort(np.asarray(bikejax.turn_eigenvalues(bike, turn, mode)).real, axis=-1), np.asarray(turn.speed)


@pytest.mark.slow
def test_largest_rolls_and_tips_are_exact_boundary_points(region):
    """Every component's largest roll is a boundary turn (largest real part zero) and every
    tip a corner of two boundaries (two real parts zero: a fold and a Hopf pair at once);
    the benchmark's largest roll is the corner of a curve with the speed edge (speed 20 m/s)."""
    components = [c for c in region.components if not c.tongue]
    largest, speed = _exact_points(BENCH, components, "coast")
    peaks = len(components)
    np.testing.assert_allclose(largest[:peaks, -1], 0.0, atol=1e-7)
    np.testing.assert_allclose(largest[peaks:, -2:], 0.0, atol=1e-6)
    assert speed[0] == pytest.approx(MAX_SPEED, abs=1e-9) and largest[peaks:, :2].max() < 0


@pytest.mark.slow
def test_whole_set_largest_roll_gradient_matches_central_differences(region):
    """At the benchmark the maximum is the corner of a boundary curve with the speed edge:
    its implicit derivative with respect to the trail against central differences."""
    assert region.overall_largest_roll_on.endswith("/domain")
    roll = lambda c: bikejax.overall_largest_roll(BENCH.replace(c=c))  # noqa: E731
    slope = float(jax.grad(roll)(jnp.asarray(BENCH.c)))
    h = 1e-4
    assert slope == pytest.approx((float(roll(BENCH.c + h)) - float(roll(BENCH.c - h))) / (2 * h), rel=1e-3)


@pytest.mark.slow
def test_driven_region_agrees_with_the_driven_eigenvalues():
    """Rear-wheel speed held: `stable` against `turn_eigenvalues(..., "driven")` on a coarse
    grid of the branch through upright (ends within `NEAR` not compared)."""
    region = bikejax.turn_region(BENCH, "driven")
    assert region.mode == "driven" and bool(region.tongue_closed) and len(region.components) >= 2
    speeds, rolls = np.meshgrid(np.linspace(3.0, 12.0, 10), np.radians(np.linspace(3.0, 60.0, 8)), indexing="ij")
    turn = bikejax.steady_turn_at_speed(BENCH, speeds, rolls)
    truth = np.all(np.asarray(bikejax.turn_eigenvalues(BENCH, turn, "driven")).real < 0, axis=-1)
    known = np.asarray(turn.exists) & (np.abs(np.asarray(turn.steer)) < math.pi / 2)
    ends = np.full(speeds.shape, np.inf)
    for j in range(rolls.shape[1]):
        for lo, hi in region.speed_intervals(float(rolls[0, j]), "normal"):
            ends[:, j] = np.minimum(ends[:, j], np.minimum(np.abs(speeds[:, j] - lo), np.abs(speeds[:, j] - hi)))
    compared = known & (ends > NEAR)
    assert truth[compared].sum() >= 5 and (~truth[compared]).sum() >= 5
    np.testing.assert_array_equal(region.stable(speeds, rolls, "normal")[compared], truth[compared])


@pytest.mark.slow
def test_a_measured_bicycle_has_exact_components():
    """Fisher's measured bicycle with its rider: a closed tongue and other components, each
    largest roll a boundary turn of its own eigenvalues, each tip a corner of two boundaries."""
    fisher = load_measured("Fisher")
    region = bikejax.turn_region(fisher)
    assert bool(region.tongue_closed) and region.tongue is not None and len(region.components) >= 2
    components = [c for c in region.components if not c.tongue]
    largest, _ = _exact_points(fisher, components, "coast")
    np.testing.assert_allclose(largest[: len(components), -1], 0.0, atol=1e-7)
    np.testing.assert_allclose(largest[len(components) :, -2:], 0.0, atol=1e-6)
