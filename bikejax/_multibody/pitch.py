"""The rear frame's pitch on the front contact condition, solved from upright: one rule for
every caller (the initial state of a simulation, the steady turns, `bicycle.state`).

The pitch is the root of `reduced.front_height(r, lean, steer, pitch) = 0` reached by
`PITCH_ITERATIONS` Newton steps from pitch 0 (the upright reference configuration), one
compiled step inside a `lax.scan`; it is converged where the front contact height before
the last step is at most `PITCH_TOLERANCE`. Its derivative is implicit (that of
`reduced.solve_pitch`: nothing is differentiated through the iterations).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike

from . import reduced as reduced

__all__ = ["PITCH_ITERATIONS", "PITCH_TOLERANCE", "upright_pitch"]

PITCH_ITERATIONS = 12  # Newton steps from pitch 0 (quadratic: a handful suffice up to the handlebar turned round)
PITCH_TOLERANCE = 1e-10  # [m] front contact height before the last Newton step


def upright_pitch(r: reduced.Rig, lean: ArrayLike, steer: ArrayLike) -> tuple[Array, Array]:
    """(pitch [rad], converged) on the front contact condition at this lean and steer [rad]
    (the reduced model's angles), by the rule of the module docstring."""
    lean, steer = jnp.asarray(lean, jnp.float64), jnp.asarray(steer, jnp.float64)

    def step(pitch: Array, _: None) -> tuple[Array, Array]:
        return reduced.solve_pitch(r, lean, steer, pitch, 1)

    pitch, gaps = jax.lax.scan(step, jnp.zeros(jnp.broadcast_shapes(lean.shape, steer.shape)), None, PITCH_ITERATIONS)
    return pitch, gaps[-1] <= PITCH_TOLERANCE
