"""One design through simulation by `optimize`: the four steer-feedback gains and the trail
of the benchmark bicycle, tuned together on the recovery cost of nonlinear closed-loop runs
(`closed_loop_cost`: RK4, reverse mode through the checkpointed steps), with the final
gradient checked against central differences.

    python benchmarks/_control_design.py [--steps N] [--json FILE]

Prints the gradient check, the cost before and after, and the times (compile, per step).
"""

from __future__ import annotations

import time

import numpy as np
from _timing import parser, report

import bikejax
from bikejax.control import GAIN_NAMES, StateFeedback, closed_loop_cost

SPEED, T_FINAL, DT = 3.0, 2.0, 0.01
FREE = ["c", *(f"controller.{name}" for name in GAIN_NAMES["steer"])]


def cost(model: bikejax.Bicycle):
    return closed_loop_cost(model, SPEED, T_FINAL, dt=DT)


def main() -> None:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=30)
    args = p.parse_args()
    start_gains = np.array([[20.0, 2.0, 5.0, 0.5]])  # steer torque on roll, steer, roll rate, steer rate
    model = bikejax.Bicycle(bikejax.benchmark(), controller=StateFeedback(start_gains))
    figures: dict[str, float | str] = {"machine": "2-core shared CPU, loaded"}
    start = time.perf_counter()
    bikejax.optimize(model, cost, FREE, steps=0)
    figures["compile + first gradient [s]"] = time.perf_counter() - start
    start = time.perf_counter()
    result = bikejax.optimize(model, cost, FREE, steps=args.steps)
    figures["seconds per step"] = (time.perf_counter() - start) / max(result.steps, 1)
    figures["cost before"] = float(result.history.objective[0])
    figures["cost after"] = result.value
    figures["lowered by [%]"] = 100 * (1 - result.value / float(result.history.objective[0]))
    figures["gains after"] = str([round(float(x), 3) for x in np.asarray(result.bike.controller.K).ravel()])
    figures["trail after [m]"] = float(result.bike.base.c)
    h = 1e-5
    for name in ("c", "controller.kTdel_phid"):

        def at(step: float, name: str = name) -> float:
            if name == "c":
                return float(cost(result.bike.replace(base=result.bike.base.replace(c=result.bike.base.c + step))))
            law = result.bike.controller
            return float(cost(result.bike.replace(controller=law.replace(kTdel_phid=law.kTdel_phid + step))))

        figures[f"dJ/d{name} (reverse)"] = result.gradient[name]
        figures[f"dJ/d{name} (central difference)"] = (at(h) - at(-h)) / (2 * h)
    report(figures, args.json)


if __name__ == "__main__":
    main()
