"""Steady turns with their eigenvalues per second, and the time to trace a region.

Measures, in one run on the same machine:

* batched `steady_turn` + `turn_eigenvalues` (coasting) over N (roll, steer) points after
  compilation (turns per second), and the compile times;
* `turn_region` of the benchmark bicycle, after compilation (full mode only): the tongue
  alone (both curves and the tip, `whole=False`), and the whole region (the tongue, the
  global map on both steer branches, every component's boundary solved and traced to its
  tips), with the number of map turns evaluated and the 1-minute load average before and
  after (the machine is shared: the target, 10 s on 2 cores, is for an otherwise idle one);
* the baseline, point by point as research codes do it, on the same JAX equations
  (`_multibody.reduced`, jitted): SciPy `fsolve` for (pitch, s, T) on the front contact
  height and the two accelerations, then a forward finite-difference Jacobian of the
  coasting equations and `numpy.linalg.eigvals`, the eigenvalue nearest zero dropped.

    python benchmarks/turns.py [--quick] [--json FILE]
"""

from __future__ import annotations

import os
import time

import jax
import jax.numpy as jnp
import numpy as np
from _timing import best_time, compile_time, report
from _timing import parser as benchmark_parser
from scipy.optimize import fsolve

import bikejax
from bikejax._multibody import reduced


def _points(n: int) -> tuple[np.ndarray, np.ndarray]:
    """n (roll, steer) pairs of turns of the benchmark bicycle (speeds about 2-8 m/s)."""
    rng = np.random.default_rng(0)
    roll = rng.uniform(0.05, 0.5, n)
    return roll, roll * rng.uniform(0.25, 0.6, n)


def _baseline(bike: bikejax.Benchmark):
    """A point-by-point solver: fsolve with finite-difference Jacobians, then FD eigenvalues."""
    r = reduced.rig(bikejax.to_multibody(bike))
    zero = jnp.zeros(())

    @jax.jit
    def residual(x, roll, steer):  # x = (pitch, s, T)
        y = (zero, zero, zero, roll, steer, x[0], zero, zero, zero, zero)
        rates = reduced.derivative(r, y, x[1], (zero, x[2]), "driven")
        return jnp.stack([reduced.front_height(r, roll, steer, x[0]), rates[8], rates[9]])

    @jax.jit
    def field(z, pitch, torque):  # coasting, z = (roll, steer, roll rate, steer rate, s); pitch re-solved
        p, _ = reduced.solve_pitch(r, z[0], z[1], pitch, 3)
        y = (zero, zero, zero, z[0], z[1], p, zero, zero, z[2], z[3], z[4])
        return reduced.derivative(r, y, z[4], (zero, torque), "coast")[jnp.array([3, 4, 8, 9, 10])]

    def solve(roll: float, steer: float) -> np.ndarray:
        x = fsolve(lambda x: np.asarray(residual(x, roll, steer)), np.array([0.0, 15.0, 0.0]), xtol=1e-12)
        z = np.array([roll, steer, 0.0, 0.0, x[1]])
        f0 = np.asarray(field(z, x[0], x[2]))
        h = 1e-7
        jac = np.stack([(np.asarray(field(z + h * e, x[0], x[2])) - f0) / h for e in np.eye(5)], axis=1)
        values = np.linalg.eigvals(jac)
        return np.delete(values, np.argmin(np.abs(values)))

    solve(0.1, 0.04)  # compile
    return solve


def main() -> None:
    args = benchmark_parser(__doc__.splitlines()[0]).parse_args()
    n = 2000 if args.quick else 20000
    n_baseline = 10 if args.quick else 50
    bike = bikejax.benchmark()
    roll, steer = _points(n)

    turns = lambda: bikejax.steady_turn(bike, roll, steer)  # noqa: E731
    compile_turn = compile_time(turns)
    turn = turns()
    eigen = lambda: bikejax.turn_eigenvalues(bike, turn)  # noqa: E731
    compile_eigen = compile_time(eigen)
    both = lambda: bikejax.turn_eigenvalues(bike, bikejax.steady_turn(bike, roll, steer))  # noqa: E731
    rate = n / best_time(both, 1 if args.quick else 3)

    solve = _baseline(bike)
    start = time.perf_counter()
    baseline_values = [solve(float(a), float(d)) for a, d in zip(roll[:n_baseline], steer[:n_baseline])]
    baseline_rate = n_baseline / (time.perf_counter() - start)
    ours = np.sort_complex(np.asarray(eigen())[:n_baseline])
    difference = max(float(np.max(np.abs(np.sort_complex(b) - a))) for a, b in zip(ours, baseline_values))

    result = {
        "device": jax.devices()[0].device_kind,
        "cpu_count": os.cpu_count(),
        "load_average_1min": round(os.getloadavg()[0], 1),
        "turns": n,
        "compile_steady_turn_s": round(compile_turn, 2),
        "compile_turn_eigenvalues_s": round(compile_eigen, 2),
        "turns_with_eigenvalues_per_s": round(rate, 1),
        "baseline_turns_per_s": round(baseline_rate, 2),
        "speedup_vs_baseline": round(rate / baseline_rate, 1),
        "baseline_max_eigenvalue_difference": difference,
    }
    if not args.quick:  # the region's compile alone takes 1-2 minutes on a 2-core CPU
        tongue = lambda: bikejax.turn_region(bike, whole=False)  # noqa: E731
        result["compile_turn_region_s"] = round(compile_time(tongue), 2)
        result["region_s"] = round(best_time(tongue, 3), 3)
        result["region_tip_speed"] = float(tongue().tip.speed)
        whole = lambda: bikejax.turn_region(bike)  # noqa: E731  # the map, its components, their traced boundaries
        result["compile_whole_region_s"] = round(compile_time(whole), 2)
        result["load_average_before_whole_region"] = round(os.getloadavg()[0], 1)
        result["whole_region_s"] = round(best_time(whole, 3), 3)
        result["load_average_after_whole_region"] = round(os.getloadavg()[0], 1)
        result["whole_region_per_tongue"] = round(result["whole_region_s"] / result["region_s"], 1)
        region = whole()
        result["whole_region_map_turns"] = int(np.sum(region.map.evaluated))
        result["whole_region_components"] = len(region.components)
        result["whole_region_target_10_s_met"] = result["whole_region_s"] <= 10.0
    report(result, args.json)


if __name__ == "__main__":
    main()
