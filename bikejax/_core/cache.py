"""JAX's persistent compilation cache for bikejax: compile each program once, across processes.

XLA's compiles of the equations of motion take seconds (a turn region, a batched
simulation); with the cache, a later process with the same program, shapes, JAX version
and device loads the compiled executable from disk instead. Opt-in for the library
(`enable_compilation_cache`, or the environment variable below before the first compile),
on by default for the command line. `docs/equations_of_motion.md` gives the figures.

The environment variable `BIKEJAX_COMPILATION_CACHE`: `0` (or `off`, `false`, `no`) turns
the cache off, also for the command line; `1` (or `on`, `true`, `yes`) turns it on in the
default directory; any other value is the directory to use.
"""

from __future__ import annotations

import os
import pathlib

import jax

__all__ = ["ENVIRONMENT", "cache_setting", "default_cache_directory", "enable_compilation_cache"]

ENVIRONMENT = "BIKEJAX_COMPILATION_CACHE"
_OFF = ("0", "off", "false", "no")
_ON = ("1", "on", "true", "yes")


def default_cache_directory() -> pathlib.Path:
    """`$XDG_CACHE_HOME/bikejax/jax`, by default `~/.cache/bikejax/jax`."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return pathlib.Path(base) / "bikejax" / "jax"


def cache_setting(default: bool) -> pathlib.Path | None:
    """The directory the environment variable asks for (`default`: whether an unset or
    empty variable means on), or None for off."""
    value = os.environ.get(ENVIRONMENT, "").strip()
    if value.lower() in _OFF or (not value and not default):
        return None
    if not value or value.lower() in _ON:
        return default_cache_directory()
    return pathlib.Path(value).expanduser()


def enable_compilation_cache(
    path: str | os.PathLike[str] | None = None, *, min_compile_time: float = 1.0
) -> str | None:
    """Turn JAX's persistent compilation cache on, in `path` (default: the environment
    variable `BIKEJAX_COMPILATION_CACHE` if it names a directory, else
    `default_cache_directory()`), for programs that took at least `min_compile_time` [s] to
    compile. Returns the directory, or None (and changes nothing) when `path` is None and
    the environment variable is `0`. Call it before the first compile: JAX opens the cache
    at the first compile after a directory is set and keeps it for the rest of the process
    (setting `jax_compilation_cache_dir` to None later does not close it). To keep a process
    off the cache, set the variable to `0` or call `jax.config.update(
    "jax_enable_compilation_cache", False)` before its first compile.
    """
    if not isinstance(min_compile_time, (int, float)) or not min_compile_time >= 0:
        raise ValueError(
            f"enable_compilation_cache: min_compile_time must be a nonnegative number, got {min_compile_time!r}"
        )
    if path is None:
        setting = cache_setting(default=True)
        if setting is None:
            return None
        directory = setting
    else:
        directory = pathlib.Path(path).expanduser()
    directory.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(directory))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_time))
    return str(directory)
