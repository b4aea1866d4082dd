"""Compile times and throughput of the linear and nonlinear models with toroidal crowns and
of the linear model with slip, against the Whipple model's, measured in the same run.

- compile: the first call of the multibody linearization with crowns (`linearize` of a
  `Bicycle` with `ToroidalWheels`) and of the slip model's linearization (`slip_model`),
  against `linearize` of the knife-edge bicycle;
- throughput: `state_space` of the crowned bicycle and of the slipping bicycle at a grid of
  speeds (after compilation), against the Whipple bicycle's `state_space`;
- the nonlinear model (the fast core, `bikejax/_multibody/reduced.py`): the first call and
  the best of three of `simulate` with `RK4` (dt = 1 ms) and with `DOP853` (a 5 s run at
  5 m/s from a roll rate of 0.5 rad/s; --quick: 1 s), and in full mode of `steady_turn` at
  4096 angles, with crowns against the knife-edge bicycle.

Each program compiles from scratch (the persistent compilation cache is off here).

    python benchmarks/tyres.py [--quick] [--json FILE]
"""

from __future__ import annotations

import os

os.environ["JAX_COMPILATION_CACHE_DIR"] = ""  # time the compilations themselves

import numpy as np
from _timing import best_time, compile_time, report
from _timing import parser as benchmark_parser

import bikejax
from bikejax._multibody import slip


def nonlinear(bike, t_final: float, turns: bool) -> dict[str, float]:
    """Compile (first call) and run (best of three) times [s] of the nonlinear analyses."""
    rk4, dop853 = bikejax.RK4(dt=1e-3, save_every=100), bikejax.DOP853()
    calls = {
        "simulate RK4": lambda: bikejax.simulate(bike, 5.0, t_final, roll_rate=0.5, solver=rk4).roll,
        "simulate DOP853": lambda: bikejax.simulate(bike, 5.0, t_final, roll_rate=0.5, solver=dop853).roll,
    }
    if turns:
        roll, steer = np.meshgrid(np.linspace(0.02, 0.5, 64), np.linspace(0.01, 0.2, 64))
        calls["steady_turn 4096"] = lambda: bikejax.steady_turn(bike, roll, steer).speed
    figures = {}
    for name, call in calls.items():
        figures[f"compile {name}"] = compile_time(call)
        figures[f"run {name}"] = best_time(call)
    return figures


def main() -> None:
    args = benchmark_parser(__doc__.splitlines()[0]).parse_args()
    bench, wheels = bikejax.toroidal_benchmark()
    mb = bikejax.to_multibody(bench)
    knife = compile_time(lambda: bikejax.linearize(mb))
    crowned = compile_time(lambda: bikejax.linearize(bikejax.Bicycle(mb, wheels=wheels)))
    slipping = compile_time(lambda: slip.slip_model(bench))
    speeds = np.linspace(0.5, 10.0, 20 if args.quick else 200)
    tyre = bikejax.LinearTyre(cornering=11.46, camber=0.573, aligning=0.0, relaxation=0.175)
    models = {
        "whipple": bench,
        "crowned": bikejax.Bicycle(bench, wheels=wheels),
        "slipping": bikejax.Bicycle(bench, tyres=bikejax.Tyres(tyre)),
    }
    times = {}
    for name, model in models.items():
        bikejax.state_space(model, speeds)  # warm-up
        times[name] = best_time(lambda model=model: bikejax.state_space(model, speeds))
    whipple = nonlinear(mb, 1.0 if args.quick else 5.0, not args.quick)
    toroidal = nonlinear(bikejax.Bicycle(mb, wheels=wheels), 1.0 if args.quick else 5.0, not args.quick)
    ratios = {f"ratio {name} crowned / whipple": toroidal[name] / whipple[name] for name in whipple}
    report(
        {
            "machine": "2-core shared CPU, loaded",
            "compile linearize knife edge [s]": knife,
            "compile linearize crowned [s]": crowned,
            "compile slip_model [s]": slipping,
            "compile ratio crowned / knife edge": crowned / knife,
            "compile ratio slip_model / linearize": slipping / knife,
            "state_space speeds": int(speeds.size),
            "state_space whipple [s]": times["whipple"],
            "state_space crowned [s]": times["crowned"],
            "state_space slipping [s]": times["slipping"],
            "ratio crowned / whipple": times["crowned"] / times["whipple"],
            "ratio slipping / whipple": times["slipping"] / times["whipple"],
            **{f"{name} whipple [s]": value for name, value in whipple.items()},
            **{f"{name} crowned [s]": value for name, value in toroidal.items()},
            **ratios,
        },
        args.json,
    )


if __name__ == "__main__":
    main()
