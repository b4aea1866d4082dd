"""Timing helpers shared by the benchmark scripts."""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from typing import Any

import jax


def wall_times(function: Callable[[], Any], repeats: int) -> list[float]:
    """Sorted wall times [s] of `repeats` calls, waiting for JAX results to be ready."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(function())
        times.append(time.perf_counter() - start)
    return sorted(times)


def best_time(function: Callable[[], Any], repeats: int = 3) -> float:
    """Best wall time [s] of `repeats` calls."""
    return wall_times(function, repeats)[0]


def compile_time(function: Callable[[], Any]) -> float:
    """Wall time [s] of the first call (trace + compile + run)."""
    start = time.perf_counter()
    jax.block_until_ready(function())
    return time.perf_counter() - start


def parser(description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--quick", action="store_true", help="small sizes, for a short run")
    p.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    return p


def report(figures: dict[str, Any], path: str | None) -> None:
    width = max(len(k) for k in figures)
    for key, value in figures.items():
        shown = f"{value:.4g}" if isinstance(value, float) else str(value)
        print(f"{key:<{width}}  {shown}")
    if path:
        with open(path, "w") as handle:
            json.dump(figures, handle, indent=1)
