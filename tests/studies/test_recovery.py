"""The basin of recovery: cheap settings, one compiled batch shape.

The benchmark bicycle is self-stable between 4.29 and 6.02 m/s (Meijaard et al. 2007): at
5 m/s small roll-rate kicks die out and large ones make it fall; at 1 m/s the capsize and
weave modes are unstable, so no kick recovers.
"""

import itertools
import json
import logging

import jax
import numpy as np
import pytest

import bikejax
from bikejax._cli import main
from bikejax._studies.recovery import MAX_MEMBERS, shortest_run

BIKE = bikejax.benchmark()
SPEEDS = [1.0, 5.0]  # far below the stable band, inside it
RUNS = dict(t_final=6.0, dt=0.02, members=3, kick_range=(0.05, 5.0))  # 300 steps a run
ROUNDS = 3


@pytest.fixture(scope="module")
def driven():
    return bikejax.recovery_boundary(BIKE, SPEEDS, rounds=ROUNDS, **RUNS)


@pytest.mark.slow
def test_inside_the_stable_band_small_kicks_recover_and_the_boundary_is_finite(driven):
    assert not driven.none_recover[1] and not driven.all_recover[1]
    assert 0.05 < driven.lower[1] < driven.boundary[1] < driven.upper[1] < 5.0
    assert driven.upper[1] - driven.lower[1] == pytest.approx((5.0 - 0.05) / 2 / 4 ** (ROUNDS - 1))


@pytest.mark.slow
def test_far_below_the_weave_speed_the_boundary_tends_to_zero(driven):
    assert driven.none_recover[0] and not driven.all_recover[0]
    assert driven.lower[0] == 0.0 and driven.upper[0] == pytest.approx(0.05 / 4 ** (ROUNDS - 1))


@pytest.mark.slow
def test_more_rounds_only_narrow_the_bracket_and_reuse_one_compiled_batch(driven, caplog):
    with jax.log_compiles(), caplog.at_level(logging.WARNING):
        coarser = [bikejax.recovery_boundary(BIKE, SPEEDS, rounds=r, **RUNS) for r in (1, 2)]
    assert not [r for r in caplog.records if "_run_chunk" in r.getMessage()]  # compiled by the fixture
    brackets = [(r.lower, r.upper) for r in (*coarser, driven)]
    for (lo, up), (finer_lo, finer_up) in itertools.pairwise(brackets):
        assert np.all(lo <= finer_lo) and np.all(finer_lo < finer_up) and np.all(finer_up <= up)
        np.testing.assert_allclose(finer_up - finer_lo, (up - lo) / 4, rtol=1e-12)


@pytest.mark.slow
def test_single_runs_on_either_side_of_the_boundary(driven):
    def run(kick):
        return bikejax.simulate(BIKE, 5.0, 6.0, roll_rate=float(kick), solver=bikejax.RK4(dt=0.02, save_every=2))

    below, above = run(driven.lower[1]), run(driven.upper[1])
    assert bool(bikejax.recovered(below)) and below.result == bikejax.RESULTS.ok
    assert np.max(np.abs(below.roll[-25:])) < 0.1 * np.max(np.abs(below.roll))  # dying out
    assert not bool(bikejax.recovered(above)) and above.result != bikejax.RESULTS.ok  # it falls


@pytest.mark.slow
def test_plot_beside_the_stable_band(driven):
    import matplotlib

    matplotlib.use("Agg")
    fig, ax = bikejax.plot.recovery_map(BIKE, driven)
    band = [p for p in ax.patches if p.get_label() == "linear self-stable band"]
    assert len(band) == 1
    x0, x1 = band[0].get_x(), band[0].get_x() + band[0].get_width()
    assert x0 == pytest.approx(4.29238253634111) and x1 == 5.0  # clipped at the last speed
    np.testing.assert_array_equal(ax.lines[0].get_ydata(), driven.boundary)
    assert ax.get_ylabel() == "largest roll-rate kick [rad/s]"
    matplotlib.pyplot.close(fig)


@pytest.mark.slow
def test_cli_coasting_writes_json(tmp_path, capsys):
    out = tmp_path / "r.json"
    argv = ["recovery", "--speeds", "1:5:2", "--mode", "coast", "--rounds", "2", "--t-final", "6", "--dt", "0.02"]
    assert main([*argv, "--kick-min", "0.05", "--json", str(out)]) == 0
    captured = capsys.readouterr()
    assert "smallest kick did not recover" in captured.out and "bisection rounds" in captured.err
    rows = json.loads(out.read_text())["rows"]
    assert [r["speed"] for r in rows] == SPEEDS
    assert rows[0]["none_recover"] and rows[0]["lower"] == 0.0
    assert not rows[1]["none_recover"] and 0.05 < rows[1]["lower"] < rows[1]["upper"] < 5.0


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"mode": "free"}, "mode"),
        ({"kick_range": (1.0, 0.5)}, "kick_range"),
        ({"members": 1}, "members"),
        ({"direction": (0.0, 0.0, 0.0, 0.0)}, "direction"),
        ({"decay": 1.5}, "decay"),
        ({"members": MAX_MEMBERS + 1}, "recovery_boundary: members must be at most"),
        ({"t_final": 6.01}, "recovery_boundary: t_final must be a multiple of dt"),
        # 4 m/s: the weave grows at +0.41 1/s with a period of 2.04 s; 1 s runs read a fraction of a swing
        ({"t_final": 1.0, "speeds": [3.0, 4.0, 5.0]}, r"recovery_boundary: t_final must be > 4.08 s .* at 4 m/s"),
    ],
)
def test_bad_arguments_are_named(change, message):
    args = {**RUNS, "speeds": SPEEDS, **change}
    with pytest.raises(ValueError, match=message):
        bikejax.recovery_boundary(BIKE, args.pop("speeds"), **args)


def test_the_shortest_run_is_four_half_weave_periods_where_the_weave_does_not_grow_faster():
    weave = np.asarray(bikejax.eigenvalues(BIKE, [4.0, 1.0]))[:, 0]
    assert shortest_run(BIKE, [4.0]) == (pytest.approx(4 * np.pi / weave[0].imag), 4.0)
    assert shortest_run(BIKE, [1.0])[0] == pytest.approx(4 / weave[1].real)  # e-folds


def test_cli_refuses_a_run_too_short_naming_t_final(capsys):
    assert main(["recovery", "--speeds", "4:5:2", "--t-final", "1.0"]) == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if line.startswith("bikejax: error:")]
    assert len(errors) == 1 and "recovery_boundary: t_final must be > 4.08 s" in errors[0], errors
