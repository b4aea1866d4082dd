import jax
import jax.numpy as jnp
import numpy as np
from conftest import reference

import bikejax


def test_canonical_matrices_equal_meijaard_to_1e_13():
    ref = reference("meijaard2007")
    for name, matrix in zip(("M", "C1", "K0", "K2"), bikejax.canonical(bikejax.benchmark())):
        published = np.array(ref[name])
        error = np.max(np.abs(np.asarray(matrix) - published)) / np.max(np.abs(published))
        assert error < 1e-13, (name, error)


def test_mass_matrix_symmetric_positive_definite(measured_bikes):
    for name, bike in measured_bikes.items():
        M, _, K0, _ = (np.asarray(x) for x in bikejax.canonical(bike))
        assert np.allclose(M, M.T, rtol=0, atol=1e-15), name
        assert np.all(np.linalg.eigvalsh(M) > 0), name
        assert np.allclose(K0, K0.T, rtol=0, atol=1e-15), name  # gravity stiffness is symmetric


def test_batched_canonical_equals_loop():
    bikes = [bikejax.benchmark().replace(c=c) for c in (0.02, 0.08, 0.12)]
    batch = jax.tree.map(lambda *x: jnp.stack(x), *bikes)
    stacked = bikejax.canonical(batch)
    for i, bike in enumerate(bikes):
        for a, b in zip(stacked, bikejax.canonical(bike)):
            np.testing.assert_array_equal(np.asarray(a)[i], np.asarray(b))
