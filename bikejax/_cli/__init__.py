"""The `bikejax` command line: one module per command, each with its parser beside its handler.

    bikejax stability --bike benchmark --plot map.png --json eigenvalues.json

Every command prints its main figures and writes files on request (`-` for `--json` or
`--csv`: standard output, the report then on standard error). Errors are one line on
standard error, `bikejax: error: ...`, with exit status 2. Compiled programs are kept
between runs (some compile for minutes) by `enable_compilation_cache`, in
~/.cache/bikejax/jax by default ($BIKEJAX_COMPILATION_CACHE=0 keeps none, a directory moves
it; a cache given to JAX itself is used as it is).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
import sys
import warnings
from collections.abc import Sequence

import jax

from .._core.cache import enable_compilation_cache
from .._core.precision import Float64Error, require_float64
from . import handling, influence, optimize, recovery, simulate, stability, turns
from .arguments import CommandError
from .output import check_outputs

__all__ = ["build_parser", "main"]

COMMANDS = (stability, simulate, recovery, turns, handling, influence, optimize)


def _version() -> str:
    try:
        return importlib.metadata.version("bikejax")
    except importlib.metadata.PackageNotFoundError:  # running from a source tree
        return "0.0.0"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bikejax",
        description="Dynamics of the Whipple-Carvallo bicycle: linear stability and critical speeds, nonlinear "
        "runs beside the linear model, the basin of recovery, the region of stable steady turns, handling under a "
        "rider model, the influence of each parameter on the self-stable band, and gradient-based design.",
        epilog="Bicycles: 'benchmark' (Meijaard et al. 2007), 'riderless' (Kooijman et al. 2008), or the path "
        "of a BicycleParameters <Name>Benchmark.txt or YAML parameter set. Units SI, angles in rad (in degrees "
        "where an option takes a deg suffix). 'bikejax COMMAND --help' describes a command. Compiled programs are "
        "kept between runs in ~/.cache/bikejax/jax ($BIKEJAX_COMPILATION_CACHE=0: none; a directory: there).",
    )
    parser.add_argument("--version", action="version", version=f"bikejax {_version()}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(commands)
    return parser


def _keep_compiled_programs() -> None:
    """The persistent compilation cache, on by default for the command line
    (`enable_compilation_cache`), unless JAX was given one."""
    if not jax.config.jax_compilation_cache_dir:  # type: ignore[attr-defined]
        enable_compilation_cache()


def _out_of_memory(error: BaseException) -> bool:
    return isinstance(error, MemoryError) or (
        isinstance(error, jax.errors.JaxRuntimeError) and "RESOURCE_EXHAUSTED" in str(error)
    )


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.stdout = sys.stdout  # the data stream of `-` outputs
    try:
        require_float64("bikejax command")
        _keep_compiled_programs()
        streamed = check_outputs(args)
        with (
            warnings.catch_warnings(record=True) as caught,
            contextlib.redirect_stdout(sys.stderr if streamed else sys.stdout),
        ):
            warnings.simplefilter("always")
            args.run(args)
        for warning in caught:
            print(f"bikejax: warning: {warning.message}", file=sys.stderr)
    except (CommandError, ValueError, OSError, Float64Error) as error:
        print(f"bikejax: error: {error}", file=sys.stderr)
        return 2
    except Exception as error:
        if not _out_of_memory(error):
            raise
        size = getattr(args, "size", None)
        print(f"bikejax: error: out of memory{' computing ' + size if size else ''}; ask for less", file=sys.stderr)
        return 2
    return 0
