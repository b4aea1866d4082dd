"""Closed-loop nonlinear runs: a batch of N runs of the bicycle under the rider model
(`simulate_batch`, one compiled vmapped program) against a Python loop of single
`simulate` calls (the same compiled program each time), in the same process.

    python benchmarks/control.py [--quick] [--json FILE] [--batch N]

Each run: the benchmark bicycle at 5 m/s with `RiderController(rider_gains(bike, 5))`, 3 s from a
roll-rate kick (one per run, 0 to 0.5 rad/s), DOP853 at the default tolerances, 31 samples.
Figures after compilation (the compile times are printed too); the loop is timed on
min(N, 64) runs and scaled to N.
"""

from __future__ import annotations

import time

import jax
import numpy as np
from _timing import best_time, compile_time, parser, report

import bikejax
from bikejax.control import RiderController

SPEED, T_FINAL, SAMPLES = 5.0, 3.0, 31


def main() -> None:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, default=None, help="runs in the batch (1024; --quick 64)")
    args = p.parse_args()
    n = args.batch or (64 if args.quick else 1024)
    bike = bikejax.benchmark()
    loop_model = bikejax.Bicycle(bike, controller=RiderController(bikejax.rider_gains(bike, SPEED)))
    kicks = np.linspace(0.0, 0.5, n)

    def batch():
        return bikejax.simulate_batch(loop_model, SPEED, T_FINAL, roll_rate=kicks, saveat=SAMPLES).roll

    looped = min(n, 64)

    def loop():
        return [bikejax.simulate(loop_model, SPEED, T_FINAL, roll_rate=k, saveat=SAMPLES).roll for k in kicks[:looped]]

    figures: dict[str, float | int | str] = {"machine": "2-core shared CPU, loaded", "runs": n}
    figures["batch compile [s]"] = compile_time(batch)
    figures["single compile [s]"] = compile_time(
        lambda: bikejax.simulate(loop_model, SPEED, T_FINAL, roll_rate=kicks[0], saveat=SAMPLES).roll
    )
    batch_time = best_time(batch, 2)
    start = time.perf_counter()
    jax.block_until_ready(loop())
    loop_time = (time.perf_counter() - start) * n / looped
    figures["batch [s]"] = batch_time
    figures["python loop, scaled [s]"] = loop_time
    figures["loop / batch"] = loop_time / batch_time
    report(figures, args.json)


if __name__ == "__main__":
    main()
