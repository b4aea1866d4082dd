"""The basin of recovery: batched k-section against a Python loop of scalar bisections.

    python benchmarks/recovery.py [--quick] [--json FILE] [--speeds N]

`bikejax.recovery_boundary` at N speeds (every round one `simulate_batch` over
speeds x members) against the baseline run in the same process: for each speed in turn, a
plain bisection of single runs (`simulate` and `bikejax.recovered` under one `jax.jit`,
so that unused outputs are not computed), to the same final bracket width. Figures are
after compilation (compile times printed too); `runs/s` counts simulated runs
(t_final / dt steps each).
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np
from _timing import compile_time, parser, report

import bikejax


def scalar_bisection(single, speed, kick_range, width) -> tuple[float, float, int]:
    """(lower, upper, runs) of a bisection of single runs down to a bracket `width`."""

    def recovers(kick):
        return bool(single(jnp.float64(speed), jnp.float64(kick)))  # one signature: no retrace

    lo, hi = kick_range
    runs = 2
    if not recovers(lo):
        lo, hi = 0.0, lo
    elif recovers(hi):
        return hi, np.inf, runs
    while hi - lo > width * (1 + 1e-9):
        mid = 0.5 * (lo + hi)
        runs += 1
        lo, hi = (mid, hi) if recovers(mid) else (lo, mid)
    return lo, hi, runs


def main() -> None:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--speeds", type=int, default=None, help="number of speeds (default 24, --quick 6)")
    args = p.parse_args()
    n = args.speeds or (6 if args.quick else 24)
    t_final, dt = (6.0, 0.02) if args.quick else (10.0, 0.01)
    rounds, members = (3, 3) if args.quick else (6, 3)
    kick_range = (0.05, 5.0)
    speeds = np.linspace(4.4, 5.9, n)  # inside the self-stable band: every speed has a finite boundary
    mb = bikejax.to_multibody(bikejax.benchmark())
    save_every = round(0.05 / dt) if dt <= 0.05 else 1  # as recovery_boundary samples

    def boundary():
        return bikejax.recovery_boundary(
            mb, speeds, kick_range=kick_range, rounds=rounds, members=members, t_final=t_final, dt=dt
        )

    figures: dict[str, object] = {"speeds": n, "rounds": rounds, "members": members, "steps per run": t_final / dt}
    figures["batched: compile + first boundary [s]"] = compile_time(boundary)
    start = time.perf_counter()
    result = boundary()
    batched = time.perf_counter() - start
    runs = n * members * rounds
    figures["batched: boundary [s]"] = batched
    figures["batched: runs"] = runs
    figures["batched: runs/s"] = runs / batched

    width = float(np.max(result.upper - result.lower))
    single = jax.jit(
        lambda v, k: bikejax.recovered(
            bikejax.simulate(mb, v, t_final, roll_rate=k, solver=bikejax.RK4(dt=dt, save_every=save_every))
        )
    )
    figures["baseline: compile [s]"] = compile_time(lambda: single(jnp.float64(5.0), jnp.float64(0.1)))
    loop_speeds = speeds[:: max(1, n // (2 if args.quick else 4))]  # a sample of the speeds, extrapolated
    start = time.perf_counter()
    loop_runs, agree = 0, True
    for v in loop_speeds:
        lo, hi, k = scalar_bisection(single, v, kick_range, width)
        loop_runs += k
        i = int(np.argmin(np.abs(speeds - v)))
        agree &= bool(max(lo, result.lower[i]) <= min(hi, result.upper[i]))  # the brackets overlap
    loop = (time.perf_counter() - start) / len(loop_speeds) * n
    figures["baseline loop of scalar bisections (extrapolated) [s]"] = loop
    figures["baseline: runs per speed"] = loop_runs / len(loop_speeds)
    figures["baseline: runs/s"] = loop_runs / (loop * len(loop_speeds) / n)
    figures["ratio batched vs loop (time for the boundary)"] = loop / batched
    figures["brackets agree"] = agree
    figures["boundary at the middle speed [rad/s]"] = float(result.boundary[n // 2])
    report(figures, args.json)


if __name__ == "__main__":
    main()
