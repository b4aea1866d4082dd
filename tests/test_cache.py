"""The persistent compilation cache (`bikejax/_core/cache.py`), in fresh processes: a program
compiled once is written to the directory and loaded from it by the next process; the
environment variable turns it on at import, names its directory, or turns it off
(in-process: JAX's setting is left alone when it is off)."""

import os
import subprocess
import sys

import pytest

from bikejax._core import cache

PROGRAM = """
import sys, jax, jax.numpy as jnp
import bikejax
{setup}
print(jax.config.jax_compilation_cache_dir)
print(float(jax.jit(lambda x: jnp.sin(x) * 3.0)(jnp.float64(0.5))))
"""


def run(setup: str, **environment: str) -> list[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION_CACHE", "JAX_PERSISTENT_CACHE"))}
    env.pop(cache.ENVIRONMENT, None)
    env.update(environment)
    done = subprocess.run(
        [sys.executable, "-c", PROGRAM.format(setup=setup)], env=env, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    return done.stdout.split()


def test_a_second_process_loads_the_program_that_the_first_wrote(tmp_path):
    setup = f"assert bikejax.enable_compilation_cache({str(tmp_path)!r}, min_compile_time=0) == {str(tmp_path)!r}"
    assert run(setup) == [str(tmp_path), "1.438276615812609"]
    written = {p.name: p.stat().st_mtime_ns for p in tmp_path.iterdir()}
    assert written  # the compiled program
    run(setup)
    assert {p.name: p.stat().st_mtime_ns for p in tmp_path.iterdir()} == written  # read, not recompiled


def test_the_environment_variable_opts_in_at_import(tmp_path):
    assert run("", **{cache.ENVIRONMENT: str(tmp_path / "jax")})[0] == str(tmp_path / "jax")


@pytest.mark.parametrize(
    ("value", "default", "expected"),
    [("", False, None), ("", True, "default"), ("1", False, "default"), ("on", False, "default"), ("0", True, None),
     ("off", True, None), ("~/elsewhere", False, "~/elsewhere")],
)  # fmt: skip
def test_the_environment_variable_names_the_directory_or_turns_it_off(monkeypatch, tmp_path, value, default, expected):
    monkeypatch.setenv(cache.ENVIRONMENT, value)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    paths = {"default": tmp_path / "bikejax" / "jax", "~/elsewhere": tmp_path / "home" / "elsewhere", None: None}
    assert cache.cache_setting(default) == paths[expected]
    if value in ("0", "off"):
        assert cache.enable_compilation_cache() is None  # changes nothing
        assert not (tmp_path / "bikejax").exists()


def test_a_bad_minimum_compile_time_is_refused():
    with pytest.raises(ValueError, match="enable_compilation_cache: min_compile_time must be a nonnegative number"):
        cache.enable_compilation_cache(min_compile_time=-1.0)
