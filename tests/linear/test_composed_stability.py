"""The stability analyses of a composed bicycle whose part adds a coordinate (a state space
of size 6), on a part whose effect is known exactly."""

import jax
import jax.numpy as jnp
import numpy as np

import bikejax


@jax.tree_util.register_pytree_node_class
class Oscillator:
    """A test part: a coordinate q3 with q3'' + 0.5 q3' + 50 q3 = -0.1 steer_rate, driven by
    the bicycle but not acting on it, so the bicycle's eigenvalues stay and the part adds
    the pair s^2 + 0.5 s + 50 = 0."""

    slot = "rider"
    modes = ("lean", "lean")

    def tree_flatten(self):
        return (), None

    @classmethod
    def tree_unflatten(cls, aux, children):
        return cls()

    def valid(self):
        return jnp.array(True)

    def linear_terms(self, system, bicycle):
        def grown(matrix, value):
            return jnp.zeros((3, 3)).at[:2, :2].set(matrix).at[2, 2].set(value)

        return system._replace(
            M=grown(system.M, 1.0), C0=grown(system.C0, 0.5).at[2, 1].set(0.1), C1=grown(system.C1, 0.0),
            K=grown(system.K, 50.0), K0=grown(system.K0, 0.0), K2=grown(system.K2, 0.0), F=grown(system.F, 1.0),
        )  # fmt: skip


def test_an_added_coordinate_keeps_the_bicycles_modes_and_labels_its_own():
    bench = bikejax.benchmark()
    bike = bikejax.Bicycle(bench, rider=Oscillator())
    speeds = np.array([1.0, 4.5, 6.0])
    values = np.asarray(bikejax.eigenvalues(bike, speeds))
    assert values.shape == (3, 6) and bikejax.mode_labels(bike) == (*bikejax.MODES, "lean", "lean")
    np.testing.assert_allclose(values[:, :4], bikejax.eigenvalues(bench, speeds), atol=1e-10)
    pair = -0.25 + 1j * np.sqrt(50 - 0.25**2)
    np.testing.assert_allclose(
        np.sort_complex(values[:, 4:]), np.broadcast_to([np.conj(pair), pair], (3, 2)), atol=1e-10
    )
    np.testing.assert_allclose(bikejax.critical_speeds(bike), bikejax.critical_speeds(bench), rtol=1e-13)
