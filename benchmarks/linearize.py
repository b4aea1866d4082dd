"""Throughput and compile time of the multibody linearization.

Measures, in one run on the same machine: the compile time of `jax.vmap(linearize)` for a
batch, the batched throughput after compilation (bicycles per second), and the baseline of
a Python loop over single (already compiled) `linearize` calls. Prints a summary and a JSON
line. `--quick` uses small sizes, for a short run.

    python benchmarks/linearize.py [--quick] [--batch N] [--json FILE]
"""

from __future__ import annotations

import os
import time

import jax
import jax.numpy as jnp
import numpy as np
from _timing import parser as benchmark_parser
from _timing import report

import bikejax


def _batch(size: int) -> bikejax.Multibody:
    """`size` benchmark-like bicycles with varied trail and rider mass."""
    bench = bikejax.benchmark()
    trail = np.linspace(0.02, 0.12, size)
    rider = np.linspace(60.0, 100.0, size)
    return bikejax.to_multibody(bench.replace(c=trail, mB=rider))


def main() -> None:
    parser = benchmark_parser(__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=None, help="bicycles per batched call")
    args = parser.parse_args()
    size = args.batch or (64 if args.quick else 1024)
    repeats = 1 if args.quick else 3
    loop_calls = 10 if args.quick else 100

    batch = _batch(size)
    start = time.perf_counter()
    compiled = jax.jit(jax.vmap(bikejax.linearize)).lower(batch).compile()
    compile_s = time.perf_counter() - start
    jax.block_until_ready(compiled(batch))
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(compiled(batch))
        times.append(time.perf_counter() - start)
    batched_rate = size / min(times)

    singles = [jax.tree.map(lambda x, i=i: x[i], batch) for i in range(loop_calls)]
    jax.block_until_ready(bikejax.linearize(singles[0]))  # compile the single-bicycle version
    start = time.perf_counter()
    for mb in singles:
        jax.block_until_ready(bikejax.linearize(mb))
    loop_rate = loop_calls / (time.perf_counter() - start)

    reference = bikejax.canonical(bikejax.to_benchmark(jax.tree.map(lambda x: x[0], batch)))
    error = max(float(jnp.max(jnp.abs(a[0] - b)) / jnp.max(jnp.abs(b))) for a, b in zip(compiled(batch), reference))
    result = {
        "device": jax.devices()[0].device_kind,
        "cpu_count": os.cpu_count(),
        "batch": size,
        "compile_s": round(compile_s, 2),
        "batched_bicycles_per_s": round(batched_rate, 1),
        "loop_bicycles_per_s": round(loop_rate, 1),
        "speedup": round(batched_rate / loop_rate, 2),
        "max_relative_error_vs_canonical": error,
    }
    report(result, args.json)


if __name__ == "__main__":
    main()
