"""Cost of the analyses of a composed bicycle (`PassiveArms`, a `LeaningRider`) against the bare
benchmark's closed forms, measured in the same run.

    python benchmarks/composed.py [--quick] [--json FILE]

For the bare benchmark, the benchmark with arms (Pick and Cole's relaxed rider's, and an
inertia of 0.1 kg m^2) and the benchmark with its rider split by a lean joint
(`split_rider`, de Lorenzo's lean stiffness and damping):

- `critical_speeds` of one bicycle, compile and run: the bare bicycle's closed-form roots
  against the composed model's roots of a_0(v) and H_{N-1}(v) (`docs/linear_stability.md`);
- `eigenvalues` at 101 speeds, compile and run;
- `sweep` of the fork offset `c` over a batch, compile (the first call) and run, and its
  throughput [bicycles/s];
- one `simulate` run (RK4) with arms, compile and run: the arms add a torque and an inertia.

Ratios are composed / bare (a machine under load scales both alike; the figures name it).
Run times are the best of interleaved rounds after compilation.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import numpy as np
from _timing import compile_time, parser, report, wall_times

import bikejax

UPPER = bikejax.LeaningRider(mass=50.0, x=0.3, z=-1.1, Ixx=1.5, Iyy=1.5, Izz=0.6, Ixz=0.3, axis_z=-0.95)


def main() -> None:
    args = parser(__doc__.splitlines()[0]).parse_args()
    repeats, n_sweep = (5, 256) if args.quick else (10, 4096)
    bare = bikejax.benchmark()
    models = {
        "bare": bare,
        "arms": bikejax.Bicycle(bare, arms=bikejax.PassiveArms(stiffness=3.2, damping=0.72, inertia=0.1)),
        "leaning": bikejax.split_rider(bare, UPPER),
    }
    figures: dict[str, float | int | str] = {"machine": "2-core shared CPU, loaded", "sweep batch": n_sweep}
    values = np.linspace(0.05, 0.1, n_sweep)
    speeds = np.linspace(0.0, 10.0, 101)
    solver = bikejax.RK4(dt=1e-3, save_every=100)
    run = jax.jit(lambda m: bikejax.simulate(m, 5.0, 1.0, roll_rate=0.3, solver=solver, diagnostics=False).roll)
    calls: dict[str, Callable[[], Any]] = {}
    for label, model in models.items():
        calls[f"critical_speeds {label}"] = lambda m=model: bikejax.critical_speeds(m)
        calls[f"eigenvalues {label}"] = lambda m=model: bikejax.eigenvalues(m, speeds)
        calls[f"sweep {label}"] = lambda m=model: bikejax.sweep(m, "c", values).weave
    for label in ("bare", "arms"):
        calls[f"simulate {label}"] = lambda m=models[label]: run(m)
    for name, call in calls.items():
        figures[f"{name} compile [s]"] = compile_time(call)
    # run times interleaved, the best of `repeats` rounds: a load that changes during the run scales all alike
    for name in calls:
        figures[f"{name} run [s]"] = np.inf
    for _ in range(repeats):
        for name, call in calls.items():
            figures[f"{name} run [s]"] = min(figures[f"{name} run [s]"], wall_times(call, 1)[0])  # type: ignore[type-var]
    for label in models:
        figures[f"sweep {label} [bicycles/s]"] = n_sweep / figures[f"sweep {label} run [s]"]  # type: ignore[operator]
    for what in ("critical_speeds", "eigenvalues", "sweep", "simulate"):
        for label in ("arms", "leaning"):
            for kind in ("compile", "run"):
                composed, plain = f"{what} {label} {kind} [s]", f"{what} bare {kind} [s]"
                if composed in figures:
                    figures[f"{what} {kind} ratio {label} / bare"] = figures[composed] / figures[plain]  # type: ignore[operator]
    report(figures, args.json)


if __name__ == "__main__":
    main()
