"""The first answer of every command-line subcommand in a fresh process, with and without the persistent cache.

    python benchmarks/cli.py [--quick] [--json FILE]

Each subcommand runs in a new Python process (`python -m bikejax`-style, through
`bikejax._cli.main`), three times: with the cache off (`BIKEJAX_COMPILATION_CACHE=0`), with
an empty cache directory (the run that fills it) and again with that directory (warm).
Printed: the wall times [s] of each, and each as a ratio to `bikejax stability --bike
benchmark` under the same condition, measured in the same run (the targets: at most 3 cold,
at most 1.5 warm). --quick: `stability` and `simulate` only.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _timing import parser, report

COMMANDS = {
    "stability": ["stability", "--bike", "benchmark"],
    "simulate": ["simulate", "--bike", "benchmark"],
    "turns": ["turns", "--bike", "benchmark"],
    "recovery": ["recovery", "--bike", "benchmark"],
    "handling": ["handling", "--bike", "benchmark", "--speed", "5"],
    "influence": ["influence", "--bike", "benchmark"],
    "optimize": ["optimize", "--bike", "benchmark", "--objective", "weave-speed", "--free", "c", "--steps", "1"],
}


def first_answer(arguments: list[str], cache: str, output: Path) -> float:
    """Seconds from starting a fresh process to its exit, with BIKEJAX_COMPILATION_CACHE = cache."""
    environment = {**os.environ, "BIKEJAX_COMPILATION_CACHE": cache}
    environment.pop("JAX_COMPILATION_CACHE_DIR", None)
    code = "import sys; from bikejax._cli import main; sys.exit(main(sys.argv[1:]))"
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-c", code, *arguments], cwd=output, env=environment, check=True, capture_output=True
    )
    return time.perf_counter() - start


def main() -> None:
    args = parser(__doc__.splitlines()[0]).parse_args()
    names = ["stability", "simulate"] if args.quick else list(COMMANDS)
    figures: dict[str, object] = {"cpu_count": os.cpu_count(), "load_average_1min": round(os.getloadavg()[0], 1)}
    with tempfile.TemporaryDirectory() as work:
        output = Path(work)
        times: dict[tuple[str, str], float] = {}
        for name in names:
            cache = str(output / f"cache-{name}")
            times[name, "no cache"] = first_answer(COMMANDS[name], "0", output)
            times[name, "cold cache"] = first_answer(COMMANDS[name], cache, output)
            times[name, "warm cache"] = first_answer(COMMANDS[name], cache, output)
        for (name, condition), seconds in times.items():
            figures[f"{name}, {condition} [s]"] = seconds
            figures[f"{name}, {condition} / stability"] = seconds / times["stability", condition]
    report(figures, args.json)


if __name__ == "__main__":
    main()
