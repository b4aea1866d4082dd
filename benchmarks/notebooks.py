"""Each notebook's execution time as the tests run it (`tests/test_notebooks.py`), and its slowest cells.

    python benchmarks/notebooks.py [--quick] [--json FILE] [--cold] [NAME ...]

The notebooks run in a fresh kernel each, top to bottom, with the persistent compilation
cache the tests use (`JAX_COMPILATION_CACHE_DIR`, default the temporary directory's
`bikejax-test-jax-cache`, programs compiling for at least 1 s), so a second run shows the
warm-cache time CI sees after its first notebook run; --cold uses an empty directory instead.
NAME: a part of the file names to run (default all). --quick: the first notebook only.
Printed: wall seconds per notebook (the target: at most 60 s each), the kernel's CPU seconds
(less sensitive to other load on a shared machine), its three slowest cells, and the load
average over its run.
"""

from __future__ import annotations

import datetime
import os
import pathlib
import resource
import tempfile
import time

import nbformat
from _timing import parser, report
from nbclient import NotebookClient

NOTEBOOKS = pathlib.Path(__file__).resolve().parents[1] / "notebooks"


def cell_seconds(cell) -> float:
    """Seconds a code cell took, from the timing nbclient records in its metadata."""
    timing = cell.get("metadata", {}).get("execution", {})
    start, end = timing.get("iopub.execute_input"), timing.get("shell.execute_reply")
    if not (start and end):
        return 0.0
    parse = datetime.datetime.fromisoformat
    return (parse(end.replace("Z", "+00:00")) - parse(start.replace("Z", "+00:00"))).total_seconds()


def children_cpu() -> float:
    """CPU seconds (user + system) of the finished child processes (the kernels)."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run(path: pathlib.Path) -> tuple[float, float, list[tuple[int, float]]]:
    """Wall and kernel CPU time [s] of one notebook's execution, and the (index, seconds) of
    its code cells."""
    notebook = nbformat.read(path, as_version=4)
    start, cpu = time.perf_counter(), children_cpu()
    NotebookClient(
        notebook, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
    ).execute()
    wall = time.perf_counter() - start
    cells = [(i, cell_seconds(c)) for i, c in enumerate(notebook.cells) if c.cell_type == "code"]
    return wall, children_cpu() - cpu, cells


def main() -> None:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--cold", action="store_true", help="an empty compilation cache")
    p.add_argument("names", nargs="*")
    args = p.parse_args()
    paths = sorted(NOTEBOOKS.glob("*.ipynb"))
    if args.names:
        paths = [q for q in paths if any(n in q.stem for n in args.names)]
    if args.quick:
        paths = paths[:1]
    cold = tempfile.TemporaryDirectory() if args.cold else None
    default = os.path.join(tempfile.gettempdir(), "bikejax-test-jax-cache")
    warm = os.environ.get("JAX_COMPILATION_CACHE_DIR", default)
    os.environ["JAX_COMPILATION_CACHE_DIR"] = cold.name if cold else warm
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")
    figures: dict[str, object] = {
        "cpu_count": os.cpu_count(),
        "load_average_1min": round(os.getloadavg()[0], 1),
        "cache": "cold" if cold else "warm (as left by earlier runs)",
    }
    for path in paths:
        load = os.getloadavg()[0]
        wall, cpu, cells = run(path)
        slowest = sorted(cells, key=lambda c: -c[1])[:3]
        figures[f"{path.stem} [s]"] = wall
        figures[f"{path.stem} kernel CPU [s]"] = cpu
        figures[f"{path.stem} slowest cells"] = ", ".join(f"cell {i}: {s:.1f} s" for i, s in slowest)
        figures[f"{path.stem} load average"] = f"{load:.1f} to {os.getloadavg()[0]:.1f}"
        print(f"{path.stem}: {wall:.1f} s, kernel CPU {cpu:.1f} s", flush=True)
    figures["load_average_1min at end"] = round(os.getloadavg()[0], 1)
    if cold:
        cold.cleanup()
    report(figures, args.json)


if __name__ == "__main__":
    main()
