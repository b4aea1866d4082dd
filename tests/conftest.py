"""Shared fixtures: reference data, the shipped bicycles, numerics pinned to float64."""

import gc
import json
import os
import pathlib
import tempfile
import warnings

# One persistent compilation cache for the test processes, their notebook kernels and
# subprocesses (set before JAX compiles anything): the integrator compiles for about a
# minute, and several test files and notebooks need the same programs.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", os.path.join(tempfile.gettempdir(), "bikejax-test-jax-cache"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")

import jax
import pytest

import bikejax

jax.config.update("jax_enable_x64", True)

# The published reference numbers ship in tests/data/reference (with their sources); new ones
# arrive in ../shared/reference, the repository's sibling (tests/test_reference_data.py).
REFERENCE = pathlib.Path(__file__).resolve().parent / "data" / "reference"
DATA = pathlib.Path(__file__).resolve().parent / "data" / "bicycleparameters"

# Files of BicycleParameters that are complete benchmark parameter sets of real bicycles.
# The Jason* files hold only a rider; Tms has massless wheels (both rejected by load).
MEASURED = [
    "Balanceassistv1", "Benchmark", "Browser", "Browserins", "Crescendo", "Fisher", "Pista",
    "Rigid", "Rigidfakeyeadon", "Silver", "Yellow", "Yellowrev",
]  # fmt: skip


# Every compiled XLA CPU program a process holds keeps its memory maps; a test worker that runs
# hundreds of tests piles up tens of thousands of them, and at the kernel's vm.max_map_count
# (65 530 by default) the next program load aborts the worker. So a worker above MAX_MAPS drops
# JAX's caches after a test (later programs come back from the persistent compilation cache).
MAX_MAPS = 25_000
_MAPS = pathlib.Path("/proc/self/maps")


@pytest.fixture(autouse=True)
def _bounded_memory_maps():
    yield
    if _MAPS.exists() and _MAPS.read_bytes().count(b"\n") > MAX_MAPS:
        jax.clear_caches()
        gc.collect()


def reference(name: str) -> dict:
    """A published reference table from tests/data/reference."""
    return json.loads((REFERENCE / f"{name}.json").read_text())


def load_measured(name: str) -> bikejax.Benchmark:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # extra entries; triangle inequality of measured data
        return bikejax.load(DATA / f"{name}Benchmark.txt", strict=False)


@pytest.fixture(scope="session")
def measured_bikes() -> dict[str, bikejax.Benchmark]:
    bikes = {name: load_measured(name) for name in MEASURED}
    bikes["riderless"] = bikejax.riderless()
    return bikes
