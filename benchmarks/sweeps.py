"""Throughput of the 28-parameter influence study (seed Table 7) against a Python loop.

    python benchmarks/sweeps.py [--quick] [--json FILE]

Figures, after compilation: the whole study `bikejax.influence_index(mb)` (28 parameters
x 101 kappa = 2828 variants, one batched call), a 10x larger study, and the same study
on 1 and on 4 devices (`batch_sharding()`; 4 simulated CPU devices in a subprocess with
XLA_FLAGS=--xla_force_host_platform_device_count=4). Baseline, in the same process: a
Python loop over the variants calling the single-bicycle functions
(`mb.replace(...)`, validated, then a jitted `critical_speeds(to_benchmark(variant))`).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import warnings

import jax
import numpy as np
import scipy.stats
from _timing import best_time, compile_time, parser, report

import bikejax
from bikejax import Multibody, to_benchmark, to_multibody
from bikejax._parameters.validity import lenient_triangle_inequality


def loop_study(mb: Multibody, kappa: np.ndarray, n: int) -> tuple[float, np.ndarray]:
    """Seconds per variant and the band widths of the first n variants, one at a time."""
    single = jax.jit(lambda m: bikejax.critical_speeds(to_benchmark(m)))  # compiled once, then reused
    single(mb)
    names = list(bikejax.pappalardo2021.TABLE7)
    pairs = [(name, k) for name in names for k in kappa][:n]
    widths = []
    start = time.perf_counter()
    with warnings.catch_warnings(), lenient_triangle_inequality():
        warnings.simplefilter("ignore")  # the seed's ranges break the triangle inequality of inertia
        for name, k in pairs:
            value = float(getattr(mb, name)) * k
            changes = {name: value}
            variant = mb.replace(**changes | Multibody.validity.tie(mb.to_dict() | changes))
            weave, capsize = single(variant)
            widths.append(float(capsize) - float(weave))
    return (time.perf_counter() - start) / len(pairs), np.array(widths)


def device_figures(repeats: int) -> dict[str, float]:
    """Study time on every local device (batch_sharding) and unsharded."""
    mb = to_multibody(bikejax.benchmark())
    sharding = bikejax.batch_sharding()
    figures = {"devices": len(sharding.device_set)}
    figures["compile_s"] = compile_time(lambda: bikejax.influence_index(mb, sharding=sharding).index)
    figures["study_s"] = best_time(lambda: bikejax.influence_index(mb, sharding=sharding).index, repeats)
    return figures


def main() -> None:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--devices-child", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    repeats = 3 if args.quick else 5
    if args.devices_child:
        print(json.dumps(device_figures(repeats)))
        return
    mb = to_multibody(bikejax.benchmark())
    kappa = bikejax.pappalardo2021.KAPPA
    n_variants = len(bikejax.pappalardo2021.TABLE7) * kappa.size
    figures: dict[str, float | int | str] = {"variants": n_variants}
    figures["compile_s"] = compile_time(lambda: bikejax.influence_index(mb).index)
    study_s = best_time(lambda: bikejax.influence_index(mb).index, repeats)
    figures["study_s"] = study_s
    figures["variants_per_s"] = n_variants / study_s
    big = np.linspace(0.5, 1.5, 1010)
    compile_time(lambda: bikejax.influence_index(mb, kappa=big).index)
    big_s = best_time(lambda: bikejax.influence_index(mb, kappa=big).index, repeats)
    figures["study_x10_variants_per_s"] = len(bikejax.pappalardo2021.TABLE7) * big.size / big_s

    n_loop = 300 if args.quick else n_variants
    per_variant, widths = loop_study(mb, kappa, n_loop)
    study = bikejax.influence_index(mb)
    batched = (study.capsize - study.weave).ravel()[:n_loop]
    assert np.array_equal(np.isnan(widths), np.isnan(batched)), "the loop and the batch disagree on the bands"
    agree = np.nanmax(np.abs(widths - batched))
    figures["loop_variants_per_s"] = 1.0 / per_variant
    figures["loop_study_s"] = per_variant * n_variants
    figures["ratio_vs_loop"] = figures["variants_per_s"] * per_variant
    figures["loop_max_width_difference_m_s"] = float(agree)

    one = device_figures(repeats)
    figures["devices_1_study_s"] = one["study_s"]
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4", JAX_PLATFORMS="cpu")
    child = [sys.executable, __file__, "--devices-child"] + (["--quick"] if args.quick else [])
    out = subprocess.run(child, capture_output=True, text=True, env=env, check=True)
    four = json.loads(out.stdout.strip().splitlines()[-1])
    figures["devices_4_study_s"] = four["study_s"]
    figures["devices_4_compile_s"] = four["compile_s"]
    figures["ratio_4_vs_1_devices"] = one["study_s"] / four["study_s"]
    seed = [bikejax.pappalardo2021.TABLE7[n] for n in study.names]
    figures["spearman_vs_table7"] = scipy.stats.spearmanr(study.index, seed).statistic
    report(figures, args.json)


if __name__ == "__main__":
    main()
