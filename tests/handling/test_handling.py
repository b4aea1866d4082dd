"""The rider model and handling quality metric against Moore, Hubbard and Hess (2016)."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import REFERENCE

import bikejax
from bikejax._cli import main
from bikejax._core.precision import Float64Error
from bikejax._handling import quality

PUBLISHED_OPTIMUM = {"c": -0.239348, "w": 1.507286, "lam": 0.678171, "rF": 0.187690}
FREE = ("c", "w", "lam", "rF")


@pytest.fixture(scope="module")
def curve():
    return np.loadtxt(REFERENCE / "moore2016_hqm_benchmark_5ms.csv", delimiter=",")


@pytest.fixture(scope="module")
def benchmark_quality(curve):
    return bikejax.handling_quality(bikejax.benchmark(), 5.0, curve[:, 0])


def test_benchmark_gains_at_5_m_per_s(benchmark_quality):
    g = benchmark_quality.gains
    # inner gains as printed to 10 digits in the reference file; outer ones to its 4 digits
    assert float(g.k_delta) == pytest.approx(46.5520390577, rel=1e-8)
    assert float(g.k_phidot) == pytest.approx(-0.0521602768, rel=1e-8)
    assert float(g.w_delta) == pytest.approx(13.9479, rel=1e-5)
    assert float(g.w_phidot) == pytest.approx(14.1767, rel=1e-5)
    for name, value in {"k_phi": 12.672, "k_psi": 0.1849, "k_y": 0.0959}.items():
        assert float(getattr(g, name)) == pytest.approx(value, rel=1e-3), name
    assert int(g.count) == 1


def test_benchmark_hqm_curve_matches_published(benchmark_quality, curve):
    q = benchmark_quality
    np.testing.assert_allclose(np.asarray(q.hqm), curve[:, 1], rtol=1e-3)
    # the continuous maximum above the published grid's (4.6373 at 13.34 rad/s)
    assert float(q.peak) == pytest.approx(4.686, rel=1e-3)
    assert float(q.peak_frequency) == pytest.approx(13.48, rel=1e-3)
    assert int(q.level) == 1 and float(q.peak) > np.max(curve[:, 1])


def test_closed_loop_is_stable_at_the_returned_gains(benchmark_quality):
    q = benchmark_quality  # eigenvalues of the 8-state closed loop (state space, not the rule's polynomials)
    assert bool(q.stable) and float(jnp.max(jnp.real(q.eigenvalues))) == pytest.approx(-0.3541, abs=1e-4)


def test_published_optimal_design():
    bike = bikejax.benchmark().replace(**PUBLISHED_OPTIMUM)
    q = bikejax.handling_quality(bike, 5.0)
    assert float(q.peak) == pytest.approx(0.4100, rel=1e-3)
    assert float(q.peak_frequency) == pytest.approx(10.16, rel=1e-2)
    # its inner root is the sign-flipped one the reference states (k_delta < 0 < k_phidot)
    assert float(q.gains.k_delta) == pytest.approx(-0.6062, rel=1e-3)
    assert float(q.gains.k_phidot) == pytest.approx(3.0143, rel=1e-3)
    assert bool(q.stable) and int(q.level) == 1


@pytest.mark.slow
def test_peak_gradient_matches_central_differences_and_flags_a_batch():
    bike = bikejax.benchmark()
    x0 = jnp.array([float(getattr(bike, n)) for n in FREE])
    peak = lambda x: bikejax.peak_hqm(bike.replace(**dict(zip(FREE, x))), 5.0)  # noqa: E731
    gradient = np.asarray(jax.grad(peak)(x0))
    h = 1e-5 * np.abs(np.asarray(x0))
    steps = np.concatenate([np.diag(h), -np.diag(h), np.zeros((1, 4))])
    batch = bike.replace(**{n: x0[i] + steps[:, i] for i, n in enumerate(FREE)})
    # one batched call: the 8 differences at 5 m/s and the benchmark at 1 m/s, which has no admissible gains
    values = np.asarray(bikejax.peak_hqm(batch, jnp.array([5.0] * 8 + [1.0])))
    differences = (values[:4] - values[4:8]) / (2 * h)
    np.testing.assert_allclose(gradient, differences, rtol=1e-6)
    assert np.all(np.abs(gradient) > 0.1)
    assert np.isinf(values[8])  # flagged in a batch (raised for a single bicycle, below)


def test_bad_input_is_reported():
    bike = bikejax.benchmark()
    with pytest.raises(ValueError, match="rider_gains: speed must be > 0"):
        bikejax.rider_gains(bike, 0.0)
    with pytest.raises(ValueError, match="no admissible rider gains at 1 m/s"):
        bikejax.handling_quality(bike, 1.0)
    with pytest.raises(ValueError, match=r"peak_hqm: speed must be <= 30 m/s"):
        bikejax.peak_hqm(bike, 1e6)
    for p in (0.0, -1.0, 0.5):
        with pytest.raises(ValueError, match="worst_peak_hqm: p must be >= 1"):
            bikejax.worst_peak_hqm(bike, p=p)
    with pytest.raises(ValueError, match="worst_peak_hqm: speeds must not be empty"):
        bikejax.worst_peak_hqm(bike, [])
    with pytest.raises(ValueError, match="worst_peak_hqm: bike must be a single bicycle"):
        bikejax.worst_peak_hqm(bike.replace(c=np.array([0.08, 0.09])))
    converted, direct = bikejax.handling_bounds(bikejax.to_multibody(bike)), bikejax.handling_bounds(bike)
    assert converted.keys() == direct.keys()
    np.testing.assert_allclose([converted[k] for k in direct], [direct[k] for k in direct], rtol=1e-12)


def test_no_recompile_for_numpy_speeds_or_new_frequencies(benchmark_quality):
    programs = quality._quality._cache_size()
    q = bikejax.handling_quality(bikejax.benchmark(), np.float64(5.0), np.linspace(0.1, 30.0, 7))
    assert quality._quality._cache_size() == programs
    np.testing.assert_allclose(float(q.peak), float(benchmark_quality.peak), rtol=1e-14)
    assert q.hqm.shape == (7,)


def test_gradient_at_an_inadmissible_point_is_zero_and_the_peak_inf():
    bike = bikejax.benchmark()
    x0 = jnp.array([float(getattr(bike, n)) for n in FREE])
    peak = lambda x: bikejax.peak_hqm(bike.replace(**dict(zip(FREE, x))), 1.0)  # noqa: E731
    value, gradient = jax.value_and_grad(peak)(x0)  # the program of the gradient test above
    assert np.isinf(float(value)) and np.all(np.asarray(gradient) == 0)


def test_worst_peak_is_the_p_norm_of_the_peaks(benchmark_quality):
    """Two equal peaks: (2 h^p)^(1/p) = 2^(1/p) h."""
    worst = bikejax.worst_peak_hqm(bikejax.benchmark(), [5.0, 5.0], p=40.0)
    assert float(worst) == pytest.approx(2 ** (1 / 40) * float(benchmark_quality.peak), rel=1e-12)


def test_handling_runs_after_x64_was_switched_off_and_on(benchmark_quality):
    """Refused before tracing (`tests/test_hardening.py` checks every entry point), so no
    float32 program is left behind to fail once x64 is back on."""
    jax.config.update("jax_enable_x64", False)
    try:
        with pytest.raises(Float64Error):
            bikejax.peak_hqm(bikejax.benchmark(), 5.0)
    finally:
        jax.config.update("jax_enable_x64", True)
    assert float(bikejax.handling_quality(bikejax.benchmark(), 5.0).peak) == float(benchmark_quality.peak)


def test_handling_level():
    assert bikejax.handling_level(jnp.array([0.4, 4.99, 5.0, 8.0, 8.01, jnp.inf, jnp.nan])).tolist() == [
        1, 1, 2, 2, 3, 3, 0,
    ]  # fmt: skip


def test_cli_handling_prints_gains_peak_and_level(tmp_path, capsys):
    out = tmp_path / "h.json"
    assert main(["handling", "--bike", "benchmark", "--speed", "5", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "k_delta 46.55203906" in printed and "peak HQM         4.68557" in printed
    assert "handling level   1" in printed
    data = json.loads(out.read_text())
    assert data["gains"]["k_phi"] == pytest.approx(12.672, rel=1e-3) and data["stable"]
    assert main(["handling", "--speed", "0"]) == 2
    assert main(["handling", "--speed", "1e6"]) == 2  # beyond the rider model's range
