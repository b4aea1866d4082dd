"""One design through simulation: the steer-feedback gains and the trail of the benchmark
bicycle, tuned together by gradient descent on the recovery cost of nonlinear closed-loop
runs (`closed_loop_cost`: RK4, reverse mode through the checkpointed steps), with the
gradient checked against central differences.

    python benchmarks/_control_design.py [--steps N] [--json FILE]

Prints the gradient check, the cost before and after, and the times (compile, per step).
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
from _timing import parser, report

import bikejax
from bikejax.control import StateFeedback, closed_loop_cost

SPEED, T_FINAL, DT = 3.0, 2.0, 0.01


def main() -> None:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=30)
    args = p.parse_args()
    bike = bikejax.benchmark()
    K0 = jnp.array([20.0, 2.0, 5.0, 0.5])  # steer row: roll, steer, roll rate, steer rate

    def cost(theta):
        gains, trail = theta
        K = jnp.zeros((2, 4)).at[1].set(gains)
        model = bikejax.Bicycle(bike.replace(c=trail), controller=StateFeedback(K))
        return closed_loop_cost(model, SPEED, T_FINAL, dt=DT)

    grad = jax.jit(jax.value_and_grad(cost))
    theta = (K0, jnp.asarray(bike.c))
    start = time.perf_counter()
    j0, g = grad(theta)
    figures: dict[str, float | str] = {"machine": "2-core shared CPU, loaded", "compile + first [s]": 0.0}
    figures["compile + first [s]"] = time.perf_counter() - start
    h = 1e-5
    fd = (cost((K0.at[2].add(h), theta[1])) - cost((K0.at[2].add(-h), theta[1]))) / (2 * h)
    figures["dJ/dk_phidot (reverse)"] = float(g[0][2])
    figures["dJ/dk_phidot (central difference)"] = float(fd)
    fd_c = (cost((K0, theta[1] + h)) - cost((K0, theta[1] - h))) / (2 * h)
    figures["dJ/dc (reverse)"] = float(g[1])
    figures["dJ/dc (central difference)"] = float(fd_c)
    # gradient descent with a step scaled per parameter (Adam-like normalisation)
    scale = (jnp.abs(K0) + 1.0, jnp.asarray(0.02))
    rate = 0.05
    start = time.perf_counter()
    for _ in range(args.steps):
        _, g = grad(theta)
        theta = tuple(t - rate * s * gi / (jnp.abs(gi) + 1e-12) for t, s, gi in zip(theta, scale, g))
    figures["seconds per step"] = (time.perf_counter() - start) / args.steps
    j1 = cost(theta)
    figures["cost before"] = float(j0)
    figures["cost after"] = float(j1)
    figures["lowered by [%]"] = 100 * float(1 - j1 / j0)
    figures["gains after"] = str([round(float(x), 3) for x in theta[0]])
    figures["trail after [m]"] = float(theta[1])
    report(figures, args.json)


if __name__ == "__main__":
    main()
