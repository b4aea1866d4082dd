"""Stress test: does a compiled `jax.jit(jax.vmap(linearize))` on a large batch ever hang?

Runs the batched linearization of `--batch` random bicycles near the benchmark (every
parameter scaled by up to +/-2 %, the wheels' moments together) `--runs` times, each in a
fresh Python process, with a wall-clock `--timeout`. A run that passes its timeout is
examined before it is killed: its CPU use over a few seconds (a hang uses none, a slow run
on a loaded machine does), the state of its threads, and the native stacks of every
thread where `gdb` is installed (`py-spy dump --native` adds the Python threads' frames).
The child also dumps its Python stacks (`faulthandler`) shortly before the timeout.
Prints one line per run and a summary; `--json` writes it.

Not run by CI (the name starts with an underscore): each run compiles for 10-40 s.

    python benchmarks/_stress_linearize.py [--runs 30] [--batch 4096] [--timeout 300]
        [--env XLA_FLAGS=...] [--dumps DIR] [--json FILE]

`--env NAME=VALUE` sets a variable in the children only (e.g. `XLA_FLAGS`, to test a cause).
See docs/xla_notes.md for what it found: the cause (LAPACK calls waiting on XLA's thread
pool), the fix (`bikejax/_core/small_linalg.py`) and the runs before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time


def _child(batch: int, seed: int, calls: int, dump_after: float) -> None:
    """One run: build the batch, compile, call `calls` times, print timings as JSON."""
    import faulthandler

    faulthandler.dump_traceback_later(dump_after, exit=False)
    start = time.perf_counter()
    import jax
    import numpy as np

    import bikejax

    bench = bikejax.benchmark()
    rng = np.random.default_rng(seed)
    factors = {name: 1.0 + 0.02 * rng.uniform(-1.0, 1.0, batch) for name in bench.names()}
    factors.update(IRyy=factors["IRxx"], IFyy=factors["IFxx"])  # a thin disc's IRyy = 2 IRxx stays
    scaled = {name: getattr(bench, name) * factors[name] for name in bench.names()}
    mb = bikejax.to_multibody(bench.replace(**scaled))
    imported = time.perf_counter()
    compiled = jax.jit(jax.vmap(bikejax.linearize)).lower(mb).compile()
    compiled_at = time.perf_counter()
    finite = True
    for _ in range(calls):
        out = jax.block_until_ready(compiled(mb))
        finite = finite and all(bool(np.isfinite(np.asarray(x)).all()) for x in out)
    done = time.perf_counter()
    faulthandler.cancel_dump_traceback_later()
    print(
        json.dumps(
            {
                "setup_s": round(imported - start, 2),
                "compile_s": round(compiled_at - imported, 2),
                "call_s": round((done - compiled_at) / calls, 3),
                "finite": finite,
            }
        ),
        flush=True,
    )


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time [s] of a process, all threads (from /proc)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _threads(pid: int) -> dict[str, int]:
    """Count of the process's threads by (state, kernel wait channel), e.g. 'S futex_wait_queue'."""
    counts: dict[str, int] = {}
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{tid}/stat") as f:
                state = f.read().rsplit(")", 1)[1].split()[0]
            with open(f"/proc/{pid}/task/{tid}/wchan") as f:
                wchan = f.read().strip() or "-"
        except OSError:
            continue
        key = f"{state} {wchan}"
        counts[key] = counts.get(key, 0) + 1
    return counts


def _examine(pid: int, window: float, dump_dir: str, run: int) -> dict:
    """CPU use over `window` seconds, thread states and native stacks (gdb, py-spy) of a late run."""
    before = _cpu_seconds(pid)
    time.sleep(window)
    cpu = (_cpu_seconds(pid) - before) / window
    info: dict = {"cpu_fraction": round(cpu, 3), "threads": _threads(pid)}
    if shutil.which("gdb"):  # every thread, XLA's workers included
        dump = subprocess.run(
            ["gdb", "-p", str(pid), "-batch", "-ex", "thread apply all bt 40"],
            capture_output=True,
            text=True,
            timeout=180,
        )
        path = os.path.join(dump_dir, f"gdb-run{run}.txt")
        with open(path, "w") as f:
            f.write(dump.stdout + dump.stderr)
        threads = dump.stdout.split("\nThread ")
        info["gdb"] = path
        info["threads_in_lapack_parallel_batch_map"] = sum("ParallelBatchMap" in t for t in threads)
    if shutil.which("py-spy"):  # the Python threads, with their native frames
        dump = subprocess.run(
            ["py-spy", "dump", "--native", "--pid", str(pid)], capture_output=True, text=True, timeout=120
        )
        path = os.path.join(dump_dir, f"py-spy-run{run}.txt")
        with open(path, "w") as f:
            f.write(dump.stdout + dump.stderr)
        info["py_spy"] = path
    return info


def _parent(args: argparse.Namespace) -> None:
    env = dict(os.environ)
    env.setdefault("PYTHONPATH", os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    for item in args.env:
        name, _, value = item.partition("=")
        env[name] = value
    dump_dir = args.dumps or tempfile.mkdtemp(prefix="stress_linearize_")
    os.makedirs(dump_dir, exist_ok=True)
    runs = []
    for run in range(args.runs):
        command = [sys.executable, os.path.abspath(__file__), "--child", "--batch", str(args.batch)]
        command += ["--seed", str(run), "--calls", str(args.calls), "--dump-after", str(0.9 * args.timeout)]
        stderr_path = os.path.join(dump_dir, f"stderr-run{run}.txt")
        start = time.perf_counter()
        with open(stderr_path, "w") as stderr:
            child = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=stderr, text=True)
            try:
                stdout, _ = child.communicate(timeout=args.timeout)
                record = {"run": run, "status": "ok" if child.returncode == 0 else f"exit {child.returncode}"}
                if child.returncode == 0:
                    record.update(json.loads(stdout.strip().splitlines()[-1]))
            except subprocess.TimeoutExpired:
                info = _examine(child.pid, args.window, dump_dir, run)
                # a hang uses no CPU; a slow run on a loaded machine keeps computing
                status = "HANG" if info["cpu_fraction"] < 0.05 else "SLOW"
                record = {"run": run, "status": status, **info}
                child.kill()
                child.communicate()
        record["wall_s"] = round(time.perf_counter() - start, 1)
        record["stderr"] = stderr_path
        runs.append(record)
        print(json.dumps(record), flush=True)
    hangs = sum(r["status"] == "HANG" for r in runs)
    ok = [r["wall_s"] for r in runs if r["status"] == "ok"]
    summary = {
        "runs": len(runs),
        "ok": len(ok),
        "hangs": hangs,
        "slow": sum(r["status"] == "SLOW" for r in runs),
        "failed": sum(r["status"].startswith("exit") for r in runs),
        "batch": args.batch,
        "timeout_s": args.timeout,
        "env": args.env,
        "wall_s_min_median_max": [min(ok), sorted(ok)[len(ok) // 2], max(ok)] if ok else None,
        "dumps": dump_dir,
    }
    print(json.dumps(summary), flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"summary": summary, "runs": runs}, f, indent=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=30)
    parser.add_argument("--batch", type=int, default=4096)
    parser.add_argument("--calls", type=int, default=3, help="calls of the compiled function per run")
    parser.add_argument("--timeout", type=float, default=300.0, help="seconds per run before it is examined")
    parser.add_argument("--window", type=float, default=5.0, help="seconds of CPU sampling of a late run")
    parser.add_argument("--env", action="append", default=[], help="NAME=VALUE for the children")
    parser.add_argument("--dumps", default=None, help="folder for stderr and py-spy dumps")
    parser.add_argument("--json", default=None)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--dump-after", type=float, default=270.0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        _child(args.batch, args.seed, args.calls, args.dump_after)
    else:
        _parent(args)


if __name__ == "__main__":
    main()
