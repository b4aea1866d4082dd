"""Cost of the analyses of a composed bicycle (`Bicycle` with `PassiveArms`) against the bare
benchmark's closed forms, measured in the same run.

    python benchmarks/composed.py [--quick] [--json FILE]

- critical speeds of one bicycle and of a batch (`sweep` over one parameter): the bare
  bicycle's closed-form roots against the composed model's bracketing on 1201 speeds and
  polishing (`docs/linear_stability.md`), compile and run;
- one `simulate` run (RK4), compile and run: the arms add a torque and an inertia.

Ratios are composed / bare. All runs after compilation except the compile times.
"""

from __future__ import annotations

import jax
import numpy as np
from _timing import compile_time, parser, report, wall_times

import bikejax


def main() -> None:
    args = parser(__doc__.splitlines()[0]).parse_args()
    repeats, n_sweep = (3, 64) if args.quick else (10, 1024)
    bare = bikejax.benchmark()
    arms = bikejax.Bicycle(bare, arms=bikejax.PassiveArms.literature("pick_cole_relaxed"))
    figures: dict[str, float] = {}
    values = np.linspace(0.05, 0.1, n_sweep)
    solver = bikejax.RK4(dt=1e-3, save_every=100)
    run = jax.jit(lambda m: bikejax.simulate(m, 5.0, 1.0, roll_rate=0.3, solver=solver, diagnostics=False).roll)
    for label, model in (("bare", bare), ("arms", arms)):
        speeds = lambda m=model: bikejax.critical_speeds(m)  # noqa: E731
        figures[f"critical_speeds {label} compile [s]"] = compile_time(speeds)
        figures[f"critical_speeds {label} run [s]"] = wall_times(speeds, repeats)[0]
        swept = lambda m=model: bikejax.sweep(m, "c", values).weave  # noqa: E731
        figures[f"sweep of {n_sweep} {label} [s]"] = wall_times(swept, 2)[0]
        figures[f"simulate {label} compile [s]"] = compile_time(lambda m=model: run(m))
        figures[f"simulate {label} run [s]"] = wall_times(lambda m=model: run(m), repeats)[0]
    for what in ("critical_speeds", f"sweep of {n_sweep}", "simulate"):
        for kind in ("compile", "run") if what != f"sweep of {n_sweep}" else ("",):
            suffix = f" {kind} [s]" if kind else " [s]"
            ratio = figures[f"{what} arms{suffix}"] / figures[f"{what} bare{suffix}"]
            figures[f"{what}{' ' + kind if kind else ''} ratio arms / bare"] = ratio
    report(figures, args.json)


if __name__ == "__main__":
    main()
