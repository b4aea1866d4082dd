"""Compile times and throughput of the linear models with toroidal crowns and with slip,
against the Whipple model's, measured in the same run.

- compile: the first call of the multibody linearization with crowns (`linearize` of a
  `Bicycle` with `ToroidalWheels`) and of the slip model's linearization (`slip_model`),
  against `linearize` of the knife-edge bicycle;
- throughput: `state_space` of the crowned bicycle and of the slipping bicycle at a grid of
  speeds (after compilation), against the Whipple bicycle's `state_space`.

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
        },
        args.json,
    )


if __name__ == "__main__":
    main()
