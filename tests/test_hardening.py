"""Every bad input gets a clear answer; nothing crashes, hangs or lies.

CLI cases as in-process `main([...])` calls that must fail before any computation, and
hypothesis fuzzing of the CLI's range parsers and of `bikejax.load`.
"""

import csv
import tempfile
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import bikejax
from bikejax._cli import main
from bikejax._cli.arguments import CommandError, kappa_grid, parse_grid, speed_grid
from bikejax._core.precision import Float32InputWarning, Float64Error

# --- the CLI: one line, exit 2, naming the argument, before any computation -------------


@pytest.fixture
def no_computation(monkeypatch):
    """Make every computation of the CLI fail the test: errors must come first."""

    def computed(*args, **kwargs):
        raise AssertionError("computed before the error")

    import bikejax._cli.stability as stability
    import bikejax._cli.turns as turns
    import bikejax._handling.quality as quality
    import bikejax._simulate.integrate as integrate
    import bikejax._studies.influence as influence
    import bikejax._studies.optimize as optimize
    import bikejax._studies.recovery as recovery
    import bikejax._turns.region as region

    for module, name in [
        (stability, "critical_speeds"), (stability, "eigenvalues"), (influence, "influence_index"),
        (optimize, "optimize"), (integrate, "simulate"), (recovery, "recovery_boundary"),
        (quality, "handling_quality"), (region, "turn_region"), (turns, "critical_speeds"),
    ]:  # fmt: skip
        monkeypatch.setattr(module, name, computed)


OPTIMIZE = ["optimize", "--objective", "band-width", "--free", "c"]


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["stability", "--speeds", "0:1e200:3", "--csv", "o.csv"], "--speeds"),
        (["stability", "--speeds", "0:inf:3"], "--speeds"),
        (["stability", "--speeds", "0:10:1e400"], "--speeds"),
        (["stability", "--speeds", "0:10:100000000"], "--speeds"),
        (["stability", "--speeds", "0:10:200000", "--json", "o.json"], "--speeds"),
        (["stability", "--csv", "/proc/x.csv"], "--csv"),
        (["stability", "--json", "DIR"], "--json"),
        (["stability", "--plot", "map.xyz"], "--plot"),
        (["influence", "--kappa=-1:1:5"], "--kappa"),
        (["influence", "--kappa", "0:1:5"], "--kappa"),
        (["influence", "--kappa", "0.5:1.5:1000000"], "--kappa"),
        (["influence", "--chunk", "0"], "--chunk"),
        (["influence", "--plot", "/proc/x.png"], "--plot"),
        (["influence", "--plot", "bars.xyz"], "--plot"),
        (["influence", "--json", "DIR"], "--json"),
        ([*OPTIMIZE, "--learning-rate", "nan"], "--learning-rate"),
        ([*OPTIMIZE, "--learning-rate", "-0.1"], "--learning-rate"),
        ([*OPTIMIZE, "--speed", "inf"], "--speed"),
        ([*OPTIMIZE, "--bounds", "c=nan:0.1"], "--bounds"),
        ([*OPTIMIZE, "--output", "/proc/x.txt"], "--output"),
        (["simulate", "--plot", "/proc/x.png"], "--plot"),
        (["simulate", "--csv", "DIR"], "--csv"),
        (["simulate", "--t-final", "1e7"], "--t-final"),
        (["stability", "--bike", "DIR"], "--bike"),
        (["recovery", "--speeds", "1:10:100000"], "--speeds"),
        (["recovery", "--members", "1000"], "--members"),
        (["recovery", "--members", "1"], "--members"),
        (["recovery", "--t-final", "0.001"], "--t-final"),
        (["recovery", "--t-final", "1.005"], "--t-final"),
        (["recovery", "--rounds", "0"], "--rounds"),
        (["handling", "--speed", "1e6"], "--speed"),
        (["handling", "--speed", "nan"], "--speed"),
        (["turns", "--roll", "2"], "--roll"),
        (["turns", "--roll", "90deg"], "--roll"),
        (["turns", "--roll", "nan"], "--roll"),
        (["turns", "--roll", "five"], "--roll"),
        (["turns", "--plot", "-"], "--plot"),
        (["influence", "--json", "-", "--csv", "-"], "--json and --csv"),
        (["stability", "--bike", "BIN"], "--bike"),
    ],
)
def test_cli_errors_come_first_in_one_line(argv, option, tmp_path, monkeypatch, capsys, no_computation):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "DIR").mkdir()
    (tmp_path / "BIN").write_bytes(bytes(range(256)) * 4)  # a binary file as a bicycle
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"bikejax: error: {option}"), err
    assert err[0][len(f"bikejax: error: {option}")] in " :", err  # the option, whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["BIN", "DIR"]  # the checks create nothing


def test_cli_computes_only_what_was_requested(capsys, monkeypatch, no_computation):
    import bikejax._cli.stability as cli

    monkeypatch.setattr(cli, "critical_speeds", lambda bike: (4.0, 6.0))
    assert main(["stability", "--speeds", "0:10:10000000"]) == 0  # no output file: no eigenvalues
    assert "4 < v < 6" in capsys.readouterr().out.replace(".0000", "")


def test_cli_out_of_memory_is_one_line_naming_the_size(capsys, monkeypatch, tmp_path):
    import bikejax._cli.stability as cli

    def exhausted(*args):
        raise MemoryError

    monkeypatch.setattr(cli, "eigenvalues", exhausted)
    assert main(["stability", "--speeds", "0:10:300", "--csv", str(tmp_path / "e.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["bikejax: error: out of memory computing eigenvalues at 300 speeds (--speeds); ask for less"]
    assert not (tmp_path / "e.csv").exists()  # no partial file


def test_cli_stability_csv_in_chunks_equals_one_call(tmp_path, monkeypatch):
    import bikejax._cli.stability as cli

    monkeypatch.setattr(cli, "SPEED_CHUNK", 4)  # 11 speeds: chunks of 4, 4, 3 (padded)
    path = tmp_path / "e.csv"
    assert main(["stability", "--speeds=-5:5:11", "--csv", str(path)]) == 0
    rows = np.array([[float(x) for x in row] for row in list(csv.reader(path.read_text().splitlines()))[1:]])
    speeds = np.linspace(-5, 5, 11)
    expected = np.asarray(bikejax.eigenvalues(bikejax.benchmark(), speeds))
    np.testing.assert_array_equal(rows[:, 0], speeds)
    np.testing.assert_allclose(rows[:, 1::2] + 1j * rows[:, 2::2], expected, rtol=1e-14, atol=1e-14)


@settings(max_examples=60, deadline=None)
@given(st.floats(-1e6, 1e6), st.floats(-1e6, 1e6), st.integers(2, 300), st.integers(1, 50))
def test_grid_chunks_are_linspace_bit_for_bit(start, stop, count, size):
    grid = parse_grid(f"{start!r}:{stop!r}:{count}", "--x", "0:1:2", max_count=1000)
    np.testing.assert_array_equal(np.concatenate(list(grid.chunks(size))), np.linspace(start, stop, count))


GRID_TEXT = st.one_of(
    st.text(max_size=30),
    st.lists(
        st.one_of(
            st.floats(allow_nan=True, allow_infinity=True).map(repr),
            st.integers(-(10**20), 10**20).map(str),
            st.sampled_from(["", "nan", "inf", "-inf", "1e400", "1e7", "2.5", " 3", "0x10", "1_000"]),
        ),
        min_size=1,
        max_size=4,
    ).map(":".join),
)


@settings(max_examples=150, deadline=None)
@given(GRID_TEXT)
def test_fuzz_range_parsers(text):
    for parse in (speed_grid, kappa_grid):
        try:
            values = parse(text)
        except CommandError as error:
            assert str(error).startswith(("--speeds must ", "--kappa must ")) and "\n" not in str(error)
            continue
        grid = values if parse is speed_grid else None
        count = grid.count if grid else values.size
        assert 2 <= count <= (10_000_000 if grid else 10_001)
        if grid is None:
            assert np.all(np.isfinite(values)) and np.all(values > 0)
        else:
            assert max(abs(grid.start), abs(grid.stop)) <= 1e6


PARAMETER_LINES = st.lists(
    st.tuples(
        st.sampled_from([*bikejax.Benchmark.names(), "x", "", "values", "c c"]),
        st.sampled_from([" = ", ": ", "=", " "]),
        st.one_of(st.floats().map(repr), st.text(max_size=8), st.just("0.1+/-0.01")),
    ).map("".join),
    max_size=30,
).map("\n".join)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(st.text(max_size=200), PARAMETER_LINES), st.sampled_from([".txt", ".yaml"]))
def test_fuzz_load_random_text(text, suffix):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"bike{suffix}"
        path.write_text(text, encoding="utf-8")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                bike = bikejax.load(path, strict=False)
            except (bikejax.InvalidParameterError, ValueError, OSError) as error:
                assert str(error).strip()
                return
        assert isinstance(bike, bikejax.Benchmark)


# --- float64 enforced --------------------------------------------------------------------


@pytest.fixture
def x64_off():
    jax.config.update("jax_enable_x64", False)
    try:
        yield
    finally:
        jax.config.update("jax_enable_x64", True)


def _mb():
    return bikejax.to_multibody(bikejax.benchmark())


ENTRY_POINTS = {
    "critical_speeds": lambda b: bikejax.critical_speeds(b),
    "eigenvalues": lambda b: bikejax.eigenvalues(b, [1.0, 2.0]),
    "state_matrix": lambda b: bikejax.state_matrix(b, 1.0),
    "characteristic_polynomial": lambda b: bikejax.characteristic_polynomial(b, [1.0]),
    "linear_model": lambda b: bikejax.linear_model(b),
    "sweep": lambda b: bikejax.sweep(b, "c", [0.08, 0.09]),
    "influence_index": lambda b: bikejax.influence_index(b, ["c"], kappa=[0.9, 1.1]),
    "elasticities": lambda b: bikejax.elasticities(b),
    "optimize": lambda b: bikejax.optimize(b, bikejax.band_width, ["c"], steps=1),
    "steady_turn": lambda b: bikejax.steady_turn(b, 0.1, 0.03),
    "steady_turn_at_speed": lambda b: bikejax.steady_turn_at_speed(b, 5.0, 0.1),
    "hands_free_turns": lambda b: bikejax.hands_free_turns(b, 0.1),
    "turn_eigenvalues": lambda b: bikejax.turn_eigenvalues(b, bikejax.SteadyTurn(*[0.1] * 11)),
    "turn_region": lambda b: bikejax.turn_region(b),
    "rider_gains": lambda b: bikejax.rider_gains(b, 5.0),
    "handling_quality": lambda b: bikejax.handling_quality(b, 5.0),
    "peak_hqm": lambda b: bikejax.peak_hqm(b, 5.0),
    "worst_peak_hqm": lambda b: bikejax.worst_peak_hqm(b),
    "handling_level": lambda b: bikejax.handling_level(4.0),
    "handling_bounds": lambda b: bikejax.handling_bounds(b),
    "closed_loop_matrix": lambda b: bikejax.closed_loop_matrix(b, 5.0, bikejax.RiderGains(*[1.0] * 9)),
}


@pytest.mark.parametrize("name", ENTRY_POINTS)
def test_x64_off_raises_with_the_fix(name, x64_off):
    bike = bikejax.benchmark()  # made while x64 was off: plain Python floats
    with pytest.raises(Float64Error, match=r'jax.config.update\("jax_enable_x64", True\)'):
        ENTRY_POINTS[name](bike)


def test_x64_off_cli_is_one_line(x64_off, capsys):
    assert main(["stability"]) == 2
    assert capsys.readouterr().err.strip().startswith("bikejax: error: bikejax command: bikejax computes in float64")


def test_float32_inputs_are_promoted_with_a_warning():
    bike = bikejax.benchmark()
    b32 = jax.tree.map(np.float32, bike)
    promoted = jax.tree.map(lambda x: np.float64(np.float32(x)), bike)
    with pytest.warns(Float32InputWarning, match="26 input.*float32 promoted to float64"):
        speeds = bikejax.critical_speeds(b32)
    assert speeds.weave.dtype == jnp.float64
    np.testing.assert_array_equal(speeds, bikejax.critical_speeds(promoted))  # the same float64 computation
    with pytest.warns(Float32InputWarning, match="eigenvalues"):
        eigs = bikejax.eigenvalues(bike, np.array([5.0], np.float32))
    np.testing.assert_array_equal(eigs, bikejax.eigenvalues(bike, [5.0]))


# --- riding backwards: the eigenvalues and their mode labels -------------------------------


def test_backward_speeds_are_time_reversed_with_mode_labels():
    bike = bikejax.benchmark()
    speeds = np.array([-10.0, -6.0, -4.0, -0.5])
    back, forward = np.asarray(bikejax.eigenvalues(bike, speeds)), np.asarray(bikejax.eigenvalues(bike, -speeds))
    # the same modes, time reversed: p(s; -v) = p(-s; v), columns kept by mode, weave pair conventions kept
    np.testing.assert_array_equal(back, -forward[:, [1, 0, 2, 3]])
    assert np.all(back[:3, 0].imag > 0) and np.all(back[:2, :2].real > 0)  # weave: oscillating, unstable at -6
    for v, roots in zip(speeds, back):  # independent truth: eig of the state matrix at the negative speed
        truth = np.linalg.eigvals(np.asarray(bikejax.state_matrix(bike, v)))
        np.testing.assert_allclose(np.sort_complex(roots), np.sort_complex(truth), rtol=1e-10, atol=1e-10)


# --- the influence index: positive scale factors, honest NaN -----------------------------


@pytest.mark.parametrize("kappa", [[-1.0, 0.0, 1.0], [0.0, 1.0], [0.5, np.nan], [0.5, np.inf]])
def test_influence_rejects_scale_factors_that_are_not_positive(kappa):
    with pytest.raises(ValueError, match="kappa: scale factors must be finite and > 0"):
        bikejax.influence_index(_mb(), ["R_f"], kappa=kappa)


def test_influence_index_of_fewer_than_two_valid_variants_is_nan_with_the_reason():
    result = bikejax.influence_index(_mb(), ["epsilon", "m_2"], kappa=[1.0, 6.0, 7.0])
    assert result.valid[0].tolist() == [True, False, False]  # epsilon x 6 tilts the steer axis past 90 degrees
    assert (
        np.isnan(result.index[0]) and result.rows()[0]["reason"] == "only 1 of 3 variants are valid bicycles (need 2)"
    )
    assert np.isfinite(result.index[1]) and result.rows()[1]["reason"] == ""


# --- sweeps and optimize -----------------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: bikejax.sweep(_mb(), "R_f", []), "nothing to evaluate, no values given for R_f"),
        (lambda: bikejax.sweep(_mb(), "R_f", [0.3], chunk_size=0), "chunk_size must be a positive integer"),
        (lambda: bikejax.optimize(bikejax.benchmark(), lambda b: jnp.nan * b.c, ["c"]), "objective is nan"),
        (
            lambda: bikejax.optimize(bikejax.benchmark(), lambda b: b.c**2, ["c"], optimizer=optax.adam(np.nan)),
            "non-finite step at step 0",
        ),
    ],
)
def test_sweep_and_optimize_errors(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_optimize_stops_at_the_edge_of_the_objective_domain():
    # sqrt(c - 0.0795) is NaN below c = 0.0795: steps there are rejected (halved), so the
    # optimizer stalls at the edge with a finite value, never returning a NaN design
    result = bikejax.optimize(bikejax.benchmark(), lambda b: jnp.sqrt(b.c - 0.0795), ["c"], steps=50)
    assert result.status is bikejax.RESULTS.stalled and np.isfinite(result.value) and not result.converged
    assert result.bike.c >= 0.0795 and np.all(np.isfinite(result.history.objective))
