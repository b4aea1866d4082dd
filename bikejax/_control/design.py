"""Design through simulation: a cost of a nonlinear closed-loop run, differentiable in
reverse mode with respect to the controller's gains and the bicycle's parameters together.

The run is `simulate` with fixed-step RK4 (`bikejax/_simulate/fixed.py`): one `lax.scan`
whose steps are checkpointed, so reverse mode differentiates the discrete steps
(discretise-then-optimise: the gradient is exact for the discrete run, not an adjoint ODE's
approximation of the continuous one) and keeps one carry per step. Method and a measured
design: `docs/control.md`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike

from .._core.checks import real_scalar
from .._parameters.composed import Bicycle, base_of, parts_of
from .._simulate.integrate import simulate
from .._simulate.solvers import RK4
from .controllers import sampled_state

__all__ = ["closed_loop_cost"]


def closed_loop_cost(
    model: Bicycle,
    speed: ArrayLike,
    t_final: float,
    *,
    roll_rate: ArrayLike = 0.5,
    effort: ArrayLike = 1e-3,
    dt: float = 0.01,
) -> Array:
    """The recovery cost of a closed loop from a roll-rate kick [rad/s] at `speed` [m/s]:

        J = (1 / t_final) * integral over [0, t_final] of (roll^2 + steer^2 + effort (T_roll^2 + T_steer^2)) dt,

    angles [rad], the controller's torques T [N m], `effort` [rad^2/(N m)^2]; the integral
    by the trapezoidal rule on the RK4 steps of size `dt` [s] (`t_final` a multiple of it);
    mode "driven". Differentiable in reverse mode with respect to every leaf of `model` (module docstring).
    """
    caller = "closed_loop_cost"
    controller = parts_of(model).get("controller")
    if controller is None:
        raise ValueError(f"{caller}: model must be a Bicycle with a controller")
    weight = real_scalar(caller, "effort", effort, nonnegative=True)
    run = simulate(model, speed, t_final, roll_rate=roll_rate, solver=RK4(dt=dt), diagnostics=False)
    law = controller.bind(base_of(model), jnp.asarray(speed, jnp.float64))
    z = run.controller_state
    x = sampled_state(run, speed)
    torques = jax.vmap(lambda t, xi, zi: jnp.stack(law.torques(t, xi, zi)))(run.t, x, z)
    integrand = run.roll**2 + run.steer**2 + weight * jnp.sum(torques**2, -1)
    return jnp.trapezoid(integrand, run.t) / t_final
