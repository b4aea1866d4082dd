"""The PI step-size controller of the adaptive driver (Gustafsson; Hairer and Wanner,
*Solving ODEs II*, IV.2; measurements in `docs/integrator.md`)."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jaxtyping import Array

from .._core.tableaus import Tableau

__all__ = ["PIController", "propose_step"]


class PIController(NamedTuple):
    """A PI step-size controller (Gustafsson; Hairer and Wanner, *Solving ODEs II*, IV.2):
    after a step with scaled error `err`, the next step is `h * safety * err^(-(pcoeff +
    icoeff) / k) * err_prev^(pcoeff / k)`, the factor clipped to [factor_min, factor_max]
    (at most 1 after a rejection), k the tableau's `order`. Fields may be traced."""

    rtol: Array
    atol: Array
    pcoeff: float = 0.4
    icoeff: float = 0.3
    safety: float = 0.9
    factor_min: float = 0.2
    factor_max: float = 10.0


def propose_step(controller: PIController, tableau: Tableau, h: Array, err: Array, err_prev: Array) -> Array:
    """The next step size after a step of size h with scaled error err (accepted when
    err <= 1); `err_prev` the error of the last accepted step (1 at the start)."""
    k = tableau.order
    safe = jnp.maximum(err, 1e-10)  # a zero error would ask for an infinite step
    factor = controller.safety * safe ** (-(controller.pcoeff + controller.icoeff) / k)
    factor = factor * jnp.maximum(err_prev, 1e-10) ** (controller.pcoeff / k)
    factor = jnp.clip(factor, controller.factor_min, controller.factor_max)
    factor = jnp.where(err <= 1.0, factor, jnp.minimum(factor, 1.0))
    factor = jnp.where(jnp.isfinite(err), factor, controller.factor_min)
    return h * factor
