import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import reference

import bikejax
from bikejax._linear.stability import _hurwitz_quadratic, _quadratic_real_roots, _speed_polynomials

SPEEDS = np.linspace(0.0, 12.0, 1201)


def lapack_eigenvalues(bike, speeds):
    return np.linalg.eigvals(np.asarray(bikejax.state_matrix(bike, speeds)))


def match_error(ours, theirs):
    """Largest distance from each of our eigenvalues to the nearest LAPACK one, relative."""
    distance = np.min(np.abs(ours[..., :, None] - theirs[..., None, :]), axis=-1)
    return np.max(distance / np.maximum(1.0, np.max(np.abs(theirs), axis=-1, keepdims=True)))


def test_benchmark_eigenvalues_equal_meijaard_table_2():
    ref = reference("meijaard2007")
    eigs = np.asarray(bikejax.eigenvalues(bikejax.benchmark(), np.arange(11.0)))
    np.testing.assert_allclose(np.sort(eigs[0].real), np.sort(ref["eigenvalues"][0]["real"]), rtol=0, atol=1e-13)
    assert np.all(eigs[0].imag == 0)
    for row in ref["eigenvalues"][1:]:
        v = row["v"]
        # the published castering value at v = 7 is a transcription slip (see the json note)
        castering = -18.1578846612520209 if v == 7 else row["castering"]
        expected = [
            row["weave"][0] + 1j * row["weave"][1],
            row["weave"][0] - 1j * row["weave"][1],
            row["capsize"],
            castering,
        ]
        np.testing.assert_allclose(eigs[v], expected, rtol=2e-14, atol=1e-13, err_msg=f"v = {v}")


def test_eigenvalues_equal_lapack_on_measured_bicycles(measured_bikes):
    for name, bike in measured_bikes.items():
        error = match_error(np.asarray(bikejax.eigenvalues(bike, SPEEDS)), lapack_eigenvalues(bike, SPEEDS))
        assert error < 1e-12, (name, error)


def test_columns_follow_modes_continuously(measured_bikes):
    # a mode may change quickly only where two roots meet (square-root branch points), so the
    # step between grid points stays small; a column swapping modes jumps by several 1/s
    for name, bike in measured_bikes.items():
        eigs = np.asarray(bikejax.eigenvalues(bike, SPEEDS))
        jumps = np.max(np.abs(np.diff(eigs, axis=0)), axis=0)
        assert np.all(jumps < 0.25), (name, jumps)
        complex_weave = eigs[:, 0].imag != 0
        assert np.all(eigs[complex_weave, 0].imag > 0), name
        np.testing.assert_array_equal(eigs[complex_weave, 1], np.conj(eigs[complex_weave, 0]))


def test_labels_on_benchmark_and_riderless_bicycles(measured_bikes):
    assert bikejax.MODES == ("weave", "weave", "capsize", "castor")
    for name, bike in measured_bikes.items():
        high = np.asarray(bikejax.eigenvalues(bike, [8.0]))[0]
        assert high[0].imag > 0 and high[1] == np.conj(high[0]), name  # oscillatory weave
        assert high[2].imag == 0 and high[3].imag == 0 and high[3].real < -5, name  # castor fast
        assert abs(high[2].real) < 1.0, name  # capsize slow
        rest = np.asarray(bikejax.eigenvalues(bike, [0.0]))[0]
        assert np.all(rest[:2].real > 0) and np.all(rest[2:].real < 0), name  # inverted pendulum


def test_light_bicycles_have_a_capsize_castor_pair_not_mistaken_for_weave(measured_bikes):
    eigs = np.asarray(bikejax.eigenvalues(measured_bikes["Browser"], [0.8]))[0]
    assert np.all(eigs[:2].imag == 0) and np.all(eigs[:2].real > 0)  # weave still two real roots
    assert eigs[2].imag > 0 and eigs[3] == np.conj(eigs[2]) and eigs[2].real < 0


def test_benchmark_critical_speeds_exact():
    ref = reference("meijaard2007")["characteristic_speeds"]
    speeds = bikejax.critical_speeds(bikejax.benchmark())
    assert float(speeds.weave) == pytest.approx(ref["v_weave"], rel=1e-13)
    assert float(speeds.capsize) == pytest.approx(ref["v_capsize"], rel=1e-13)
    # the weave pair crosses the imaginary axis at the published frequency
    weave = np.asarray(bikejax.eigenvalues(bikejax.benchmark(), [float(speeds.weave)]))[0, 0]
    assert abs(weave.real) < 1e-12 and weave.imag == pytest.approx(ref["weave_eigenvalue_imag_at_v_weave"], rel=1e-12)


def test_riderless_critical_speeds_as_in_the_seed():
    speeds = bikejax.critical_speeds(bikejax.riderless())
    assert float(speeds.weave) == pytest.approx(3.99, abs=0.01)  # seed, section 3.2
    assert float(speeds.capsize) == pytest.approx(7.90, abs=0.01)


def test_critical_speeds_confirmed_by_eigenvalues(measured_bikes):
    delta = 1e-6
    for name, bike in measured_bikes.items():
        weave, capsize = (float(x) for x in bikejax.critical_speeds(bike))
        assert np.isfinite(weave), name
        below, above = np.asarray(bikejax.eigenvalues(bike, [weave - delta, weave + delta]))
        assert below[0].real > 0 > above[0].real and below[0].imag > 0, name
        if np.isnan(capsize):  # Yellowrev: capsize stays stable
            assert np.all(lapack_eigenvalues(bike, SPEEDS[SPEEDS > weave + 0.01]).real < 0), name
            continue
        below, above = np.asarray(bikejax.eigenvalues(bike, [capsize - delta, capsize + delta]))
        assert below[2].real < 0 < above[2].real, name
        inside = lapack_eigenvalues(bike, np.linspace(weave, capsize, 52)[1:-1])
        assert np.all(inside.real < 0), name  # self-stable in between


def test_spurious_hurwitz_zeros_are_rejected(measured_bikes):
    """On light bicycles the Hurwitz determinant also vanishes at ~0.5 m/s, where two real
    roots are opposite; that is no weave speed."""
    spurious = 0
    for bike in measured_bikes.values():
        h2, h1, h0 = _hurwitz_quadratic(_speed_polynomials(bikejax.linear_model(bike)))
        weave = float(bikejax.critical_speeds(bike).weave)
        for w in (float(r) for r in _quadratic_real_roots(h2, h1, h0)):
            if w > 0 and abs(np.sqrt(w) - weave) > 1e-6:
                spurious += 1
                pair = np.sort(np.asarray(bikejax.eigenvalues(bike, [np.sqrt(w)]))[0].real)
                assert np.min(np.abs(pair[:, None] + pair[None, :])) < 1e-9  # r and -r
    assert spurious >= 5


def test_no_stable_band_gives_nan():
    speeds = bikejax.critical_speeds(bikejax.benchmark().replace(c=-0.05))
    assert np.isnan(speeds.weave) and np.isnan(speeds.capsize)
    assert np.all(lapack_eigenvalues(bikejax.benchmark().replace(c=-0.05), SPEEDS).real.max(axis=-1) > 0)


def test_grad_of_critical_speeds_matches_central_differences():
    bike = bikejax.benchmark()
    for which in (0, 1):
        grad = jax.grad(lambda b, i=which: bikejax.critical_speeds(b)[i])(bike)
        for name in bike.names():
            x = getattr(bike, name)
            h = 1e-6 * max(abs(x), 1e-2)
            up = float(bikejax.critical_speeds(bike.replace(**{name: x + h}))[which])
            down = float(bikejax.critical_speeds(bike.replace(**{name: x - h}))[which])
            fd = (up - down) / (2 * h)
            assert float(getattr(grad, name)) == pytest.approx(fd, rel=1e-6, abs=1e-8), (which, name)


def random_bikes(n, seed=0):
    """Valid random bicycles: every benchmark parameter scaled by a factor in [0.8, 1.2]."""
    rng = np.random.default_rng(seed)
    base, bikes = bikejax.benchmark(), []
    while len(bikes) < n:
        values = {k: v * rng.uniform(0.8, 1.2) for k, v in base.to_dict().items()}
        try:
            bikes.append(bikejax.Benchmark(**values))
        except bikejax.InvalidParameterError:
            continue
    return bikes


@pytest.mark.slow
def test_vmap_over_1000_random_bicycles_equals_loop():
    bikes = random_bikes(1000)
    batch = jax.tree.map(lambda *x: jnp.asarray(x), *bikes)
    speeds = np.array([0.0, 2.0, 5.0, 9.0])
    batched_speeds = bikejax.critical_speeds(batch)
    batched_eigs = np.asarray(bikejax.eigenvalues(batch, speeds))
    vmapped = jax.vmap(bikejax.critical_speeds)(batch)
    np.testing.assert_array_equal(np.asarray(vmapped.weave), np.asarray(batched_speeds.weave))
    for i in range(0, 1000, 7):
        single = bikejax.critical_speeds(bikes[i])
        np.testing.assert_allclose(batched_speeds.weave[i], single.weave, rtol=1e-14)
        np.testing.assert_allclose(batched_speeds.capsize[i], single.capsize, rtol=1e-14)
        np.testing.assert_allclose(
            batched_eigs[i], np.asarray(bikejax.eigenvalues(bikes[i], speeds)), rtol=1e-14, atol=1e-14
        )
    assert 0.5 < np.isfinite(batched_speeds.weave).mean() < 1.0  # both kinds are exercised


def test_critical_speeds_of_random_bicycles_agree_with_eigenvalues():
    grid = np.linspace(0.0, 20.0, 2001)
    for bike in random_bikes(60, seed=1):
        weave, capsize = (float(x) for x in bikejax.critical_speeds(bike))
        weave_real = np.asarray(bikejax.eigenvalues(bike, grid))[:, 0].real
        if np.isnan(weave):
            assert np.all(weave_real > 0) or np.all(weave_real[grid > 0.5] < 0)
            continue
        below, above = np.asarray(bikejax.eigenvalues(bike, [weave - 1e-7, weave + 1e-7]))[:, 0].real
        assert below > 0 > above
        first_stable = grid[np.argmax(weave_real < 0)]
        assert abs(first_stable - weave) <= grid[1]
        if not np.isnan(capsize):
            below, above = np.asarray(bikejax.eigenvalues(bike, [capsize - 1e-7, capsize + 1e-7]))[:, 2].real
            assert below < 0 < above and capsize > weave


def test_state_matrix_layout():
    A = np.asarray(bikejax.state_matrix(bikejax.benchmark(), 5.0))
    M, C1, K0, K2 = (np.asarray(x) for x in bikejax.canonical(bikejax.benchmark()))
    np.testing.assert_array_equal(A[:2], np.hstack([np.zeros((2, 2)), np.eye(2)]))
    np.testing.assert_allclose(M @ A[2:, :2], -(9.81 * K0 + 25 * K2), rtol=1e-13)
    np.testing.assert_allclose(M @ A[2:, 2:], -5 * C1, rtol=1e-13, atol=1e-13)


def test_eigenvalues_rejects_bad_speed_shape():
    with pytest.raises(ValueError, match="1-D"):
        bikejax.eigenvalues(bikejax.benchmark(), np.zeros((2, 2)))


def test_eigenvalues_equal_lapack_at_rest_and_for_negative_trail():
    """At v = 0 with negative trail the steer is statically stable: roots +-a and +-ib, for
    which the factorization degenerates (resolvent root m = 0) and the biquadratic is used."""
    speeds = np.concatenate([[0.0, 1e-9, 1e-6, 1e-3], np.linspace(0.01, 12.0, 200)])
    for c in (-0.3, -0.1, -0.05, -0.008, 0.0, 0.5):
        bike = bikejax.benchmark().replace(c=c)
        error = match_error(np.asarray(bikejax.eigenvalues(bike, speeds)), lapack_eigenvalues(bike, speeds))
        assert error < 1e-11, (c, error)


@pytest.mark.slow
def test_eigenvalues_of_random_bicycles_equal_lapack():
    bikes = random_bikes(200, seed=2)
    batch = jax.tree.map(lambda *x: jnp.asarray(x), *bikes)
    speeds = np.concatenate([[0.0, 1e-6], np.linspace(0.05, 15.0, 60)])
    ours = np.asarray(bikejax.eigenvalues(batch, speeds))
    lapack = np.linalg.eigvals(np.asarray(bikejax.state_matrix(jax.tree.map(lambda x: x[:, None], batch), speeds)))
    assert match_error(ours, lapack) < 1e-10


def test_analysis_accepts_a_multibody_through_its_exact_linearization():
    bike = bikejax.benchmark()
    batch = jax.tree.map(lambda x: jnp.stack([x, x]), bikejax.to_multibody(bike))
    speeds = bikejax.critical_speeds(batch)
    np.testing.assert_allclose(np.asarray(speeds.weave), 4.29238253634111, rtol=1e-11)
    np.testing.assert_allclose(np.asarray(speeds.capsize), 6.02426201538837, rtol=1e-11)
    eigs = np.asarray(bikejax.eigenvalues(batch, [1.0, 5.0]))
    np.testing.assert_allclose(eigs[1], np.asarray(bikejax.eigenvalues(bike, [1.0, 5.0])), rtol=1e-11, atol=1e-12)
