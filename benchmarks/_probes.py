"""Every probe of issue 12 ("Hardening"), each in a fresh subprocess, as a markdown table.

    python benchmarks/_probes.py                      # the package found on PYTHONPATH / installed
    python benchmarks/_probes.py --pythonpath /tmp/base12 --only 3,4
    python benchmarks/_probes.py --skip-slow          # leave out the 600 s simulate

Columns: probe, exit code, the first line of stderr (else stdout), verdict. A verdict is
"ok" when the probe gets a clear error, a correct result or an honest NaN with a flag, and
"BAD: ..." otherwise (a crash, a traceback, exit 0 with garbage, a hang). Not run by CI
(underscore): it takes a few minutes.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import textwrap
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

CLI = [sys.executable, "-m", "bikejax._cli"]
MB = 1 << 20


@dataclass
class Outcome:
    rc: int
    out: str
    err: str
    seconds: float
    peak_mb: float
    workdir: Path


@dataclass
class Probe:
    item: int
    name: str
    argv: list[str] | str  # a CLI argument list, or Python source run with -c
    verdict: Callable[[Outcome], str]
    timeout: float = 120.0
    slow: bool = False
    setup: Callable[[Path], None] | None = None


def first_line(outcome: Outcome) -> str:
    """The error line if there is one, else the first line that is not a warning or progress."""
    lines = [line.strip() for line in (outcome.err + "\n" + outcome.out).splitlines() if line.strip()]
    for line in lines:
        if line.startswith(("bikejax: error:", "ERROR ", "F1", "Fatal")) or re.match(r"\w+Error: ", line):
            return line[:150]
    for text in (outcome.err, outcome.out):
        for line in text.splitlines():
            line = line.strip()
            if line and "Warning:" not in line and "%|" not in line and not line.startswith(("warnings.warn", "\r")):
                return line[:150]
    return ""


def names(line: str, word: str) -> bool:
    """Whether `line` names `word` (whole word for short identifiers like `c`, else a substring)."""
    if len(word) <= 3 and word.isidentifier():
        return re.search(rf"(?<![\w.-]){re.escape(word)}(?!\w)", line) is not None
    return word.lower() in line.lower()


def generic(outcome: Outcome) -> str | None:
    """A verdict for what is bad whatever the probe: crash, timeout, traceback."""
    if outcome.rc == -999:
        return f"BAD: hangs (> {outcome.seconds:.0f} s)"
    if outcome.rc < 0 or outcome.rc >= 128:
        return f"BAD: crash (exit {outcome.rc})"
    if "Traceback (most recent call last)" in outcome.err:
        return "BAD: traceback"
    return None


def clear_error(*words: str, rc: int = 2) -> Callable[[Outcome], str]:
    """ok for exit `rc` with one error line naming every word."""

    def verdict(o: Outcome) -> str:
        if bad := generic(o):
            return bad
        if o.rc == 0:
            return "BAD: exit 0"
        line = first_line(o)
        missing = [w for w in words if not names(line, w)]
        if o.rc != rc:
            return f"BAD: exit {o.rc}, expected {rc}"
        return f"BAD: message lacks {missing}" if missing else "ok: clear error"

    return verdict


def printed(pattern: str, good: str) -> Callable[[Outcome], str]:
    """ok where the probe's own check printed `pattern` (a regex) on stdout."""

    def verdict(o: Outcome) -> str:
        if bad := generic(o):
            return bad
        if re.search(pattern, o.out):
            return f"ok: {good}"
        return "BAD: " + ((o.out.strip().splitlines() or [first_line(o)])[-1][:100] or "no output")

    return verdict


def api(source: str) -> str:
    """Python source that reports an expected exception as `ERROR Type: message` (exit 3)."""
    body = textwrap.indent(textwrap.dedent(source).strip(), "    ")
    return (
        "import sys, warnings\nwarnings.simplefilter('always')\nimport numpy as np\nimport jax, jax.numpy as jnp\n"
        "import bikejax\ntry:\n" + body + "\n"
        "except (ValueError, TypeError, RuntimeError, OSError) as e:\n"
        "    print(f'ERROR {type(e).__name__}: {e}'.splitlines()[0], file=sys.stderr); sys.exit(3)\n"
    )


def api_error(*words: str) -> Callable[[Outcome], str]:
    return clear_error(*words, rc=3)


def api_error_or(pattern: str, good: str, *words: str) -> Callable[[Outcome], str]:
    """ok for a clear error naming `words`, or for a correct result (`pattern` printed)."""

    def verdict(o: Outcome) -> str:
        if o.rc == 3:
            return api_error(*words)(o)
        return printed(pattern, good)(o)

    return verdict


def no_nan_csv(name: str) -> Callable[[Outcome], str]:
    def verdict(o: Outcome) -> str:
        if bad := generic(o):
            return bad
        if o.rc == 2:
            return clear_error("--speeds")(o)
        path = o.workdir / name
        if o.rc == 0 and path.exists() and "nan" in path.read_text().lower():
            return "BAD: exit 0 with NaN in the CSV"
        return "ok: finite output" if o.rc == 0 else f"BAD: exit {o.rc}"

    return verdict


def bounded(limit_mb: float) -> Callable[[Outcome], str]:
    def verdict(o: Outcome) -> str:
        if bad := generic(o):
            return bad
        if o.rc not in (0, 2):
            return f"BAD: exit {o.rc}"
        if o.peak_mb > limit_mb:
            return f"BAD: peak {o.peak_mb:.0f} MB > {limit_mb:.0f} MB"
        return f"ok: peak {o.peak_mb:.0f} MB" + (", clear error" if o.rc == 2 else "")

    return verdict


STARTUP = {"seconds": 0.0}  # of `import bikejax` in a fresh process, measured by `main`


def early_error(*words: str, margin: float = 5.0) -> Callable[[Outcome], str]:
    """ok for a clear error within `margin` seconds of what importing bikejax takes."""

    def verdict(o: Outcome) -> str:
        v = clear_error(*words)(o)
        if v.startswith("ok") and o.seconds > STARTUP["seconds"] + margin:
            return f"BAD: error only after {o.seconds:.0f} s"
        return v + (f" after {o.seconds:.1f} s" if v.startswith("ok") else "")

    return verdict


def fallen_run(o: Outcome) -> str:
    if bad := generic(o):
        return bad
    match = re.search(r"(\d+) saved steps to t = ([\d.e+-]+) s", o.out)
    if not match:
        return "ok: no misleading step count" if "fallen" in o.out else "BAD: " + first_line(o)
    steps, t = int(match.group(1)), float(match.group(2))
    if abs(steps * 0.01 - t) > 0.011:  # --save-every 10 at dt = 1 ms
        return f"BAD: {steps} saved steps to t = {t:g} s"
    return "ok: consistent"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def write(name: str, text: str | bytes) -> Callable[[Path], None]:
    def setup(workdir: Path) -> None:
        path = workdir / name
        path.write_bytes(text if isinstance(text, bytes) else text.encode())

    return setup


YAML = "parameterization: benchmark\nvalues:\n" + "".join(
    f"  {k}: {v}\n"
    for k, v in dict(
        w=1.02, c=0.08, lam=0.3141592653589793, g=9.81, rR=0.3, mR=2.0, IRxx=0.0603, IRyy=0.12, xB=0.3, zB=-0.9,
        mB=85.0, IBxx=9.2, IByy=11.0, IBzz=2.8, IBxz=2.4, xH=0.9, zH=-0.7, mH=4.0, IHxx=0.05892, IHyy=0.06,
        IHzz=0.00708, IHxz=-0.00756, rF=0.35, mF=3.0, IFxx=0.1405, IFyy=0.28,
    ).items()
)  # fmt: skip
TXT = "".join(line.strip().replace(":", " =") + "\n" for line in YAML.splitlines()[2:])
LOAD_C = api("b = bikejax.load(sys.argv[1] if len(sys.argv) > 1 else 'bike.yaml'); print('c =', float(b.c))")


def load_probe(name: str, text: str | bytes) -> Probe:
    """Valid YAML must be read as PyYAML reads it (c = 0.08): an error is no answer here."""
    return Probe(5, name, LOAD_C, printed(r"c = 0\.08\b", "read as PyYAML does"), 60, setup=write("bike.yaml", text))


SIM = (
    "r = bikejax.simulate(bikejax.benchmark(), 5.0, 0.1, solver=bikejax.RK4(dt=1e-3), {}); "
    "print('status', bikejax.RESULTS(int(r.status)).name)"
)
BATCH = """
b = bikejax.benchmark(); leaves, tree = jax.tree.flatten(b)
i = b.names().index('IBxx'); leaves = [np.array([x, -x if k == i else x]) for k, x in enumerate(leaves)]
weave, capsize = bikejax.critical_speeds(jax.tree.unflatten(tree, leaves))
print('bad member', float(weave[1]), float(capsize[1]), 'honest' if np.isnan(weave[1]) and np.isnan(capsize[1]) else '')
"""
FLOAT32 = """
b = bikejax.benchmark(); b32 = jax.tree.map(lambda x: np.float32(x), b)
with warnings.catch_warnings(record=True) as caught:
    w32 = float(bikejax.critical_speeds(b32).weave)
w64 = float(bikejax.critical_speeds(b).weave)
said = [str(w.message) for w in caught if 'float32' in str(w.message)]
print(f'relative error {abs(w32 / w64 - 1):.2g};', 'warned: ' + said[0][:60] if said else 'silent')
"""
X64_OFF = "jax.config.update('jax_enable_x64', False)\n"
BACKWARD = """
import csv
from bikejax._cli import main
assert main(['stability', '--speeds=-10:-1:4', '--csv', 'back.csv']) == 0
rows = [list(map(float, r)) for r in list(csv.reader(open('back.csv').read().splitlines()))[1:]]
back = np.array([[complex(r[1 + 2 * j], r[2 + 2 * j]) for j in range(4)] for r in rows])
forward = np.asarray(bikejax.eigenvalues(bikejax.benchmark(), -np.array([r[0] for r in rows])))
ok = all(np.allclose(np.sort_complex(back[i, :2]), np.sort_complex(-forward[i, :2])) for i in range(len(rows)))
print('weave columns hold the time-reversed weave' if ok else f'weave columns at -10 m/s: {back[0, :2]}')
"""
INFLUENCE_ONE_VALID = """
r = bikejax.influence_index(bikejax.benchmark(), ['lam'], kappa=[1.0, 6.0, 10.0])  # lam < pi/2 only at 1
print('valid', r.valid.tolist(), 'index', float(r.index[0]), r.rows()[0].get('reason', ''))
"""
DISTRIBUTED = """
import jax._src.xla_bridge as xb
assert not xb.backends_are_initialized(), 'backend started at import'
jax.distributed.initialize(coordinator_address='127.0.0.1:{port}', num_processes=1, process_id=0)
print('distributed initialize ok, devices', len(jax.devices()))
"""
LONG_RUN = """
import resource
run = bikejax.simulate(bikejax.benchmark(), 5.0, 600.0, roll_rate=0.5, solver=bikejax.RK4(dt=1e-3))
result = sum(np.asarray(x).nbytes for x in jax.tree.leaves(run)) / 2**20
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(f'peak {peak:.0f} MB for a {result:.0f} MB result:', 'within 2x + 600 MB' if peak < 2 * result + 600 else 'over')
"""
OPT_NAN = """
r = bikejax.optimize(bikejax.benchmark(), lambda b: jnp.nan * b.c, ['c'], steps=5)
print('status', r.status, 'value', r.value)
"""


def probes() -> list[Probe]:
    port = free_port()
    return [
        Probe(1, "simulate --t-final 1e7", ["simulate", "--t-final", "1e7"], clear_error("--t-final"), 180),
        Probe(
            2,
            "x64 off: critical_speeds",
            api(X64_OFF + "print(bikejax.critical_speeds(bikejax.benchmark()))"),
            api_error("jax_enable_x64"),
        ),
        Probe(2, "x64 off: simulate", api(X64_OFF + SIM.format("roll_rate=0.5")), api_error("jax_enable_x64")),
        Probe(2, "float32 inputs, x64 on", api(FLOAT32), api_error_or("warned", "warned", "float32")),
        Probe(
            3,
            "influence_index kappa=[-1, 0, 1]",
            api("bikejax.influence_index(bikejax.to_multibody(bikejax.benchmark()), ['R_f'], kappa=[-1, 0, 1])"),
            api_error("kappa"),
        ),
        Probe(3, "influence --kappa=-1:1:5", ["influence", "--kappa=-1:1:5"], clear_error("--kappa")),
        Probe(3, "influence index of one valid variant", api(INFLUENCE_ONE_VALID), printed(r"index nan", "NaN")),
        Probe(
            4,
            "stability --speeds 0:1e200:3 --csv",
            ["stability", "--speeds", "0:1e200:3", "--csv", "o.csv"],
            no_nan_csv("o.csv"),
        ),
        Probe(
            4,
            "stability --speeds=-10:-1:4 (labels)",
            api(BACKWARD),
            api_error_or("time-reversed", "time-reversed weave", "--speeds"),
        ),
        load_probe("YAML notes: block inside values:", YAML + "  notes:\n    c: 0.5\n"),
        load_probe("YAML --- document start", "---\n" + YAML),
        load_probe("YAML quoted keys", YAML.replace("  c: 0.08", "  'c': 0.08")),
        load_probe(
            "YAML flow mapping", "values: {" + ", ".join(line.strip() for line in YAML.splitlines()[2:]) + "}\n"
        ),
        load_probe("YAML {value: ..., std: ...}", YAML.replace("c: 0.08", "c: {value: 0.08, std: 0.01}")),
        load_probe("YAML UTF-8 BOM", b"\xef\xbb\xbf" + YAML.encode()),
        Probe(
            6,
            "replace(mB=[-85., 85.])",
            api("bikejax.critical_speeds(bikejax.benchmark().replace(mB=[-85., 85.]))"),
            api_error("mB"),
        ),
        Probe(
            6,
            'replace(c="0.08")',
            api("bikejax.critical_speeds(bikejax.benchmark().replace(c='0.08'))"),
            api_error("c"),
        ),
        Probe(
            6,
            "replace(w=True)",
            api("print(bikejax.critical_speeds(bikejax.benchmark().replace(w=True)))"),
            api_error("w"),
        ),
        Probe(
            6,
            "replace(c=0.08+1j)",
            api("print(bikejax.critical_speeds(bikejax.benchmark().replace(c=0.08+1j)))"),
            api_error("c"),
        ),
        Probe(7, "stability --speeds 0:10:10000000", ["stability", "--speeds", "0:10:10000000"], bounded(400), 300),
        Probe(7, "stability --speeds 0:10:100000000", ["stability", "--speeds", "0:10:100000000"], bounded(400), 300),
        Probe(
            7,
            "simulate 600 s at dt = 1 ms (peak memory)",
            api(LONG_RUN),
            printed("within", "within 2x"),
            400,
            slow=True,
        ),
        Probe(
            8,
            "import, then jax.distributed.initialize",
            api(DISTRIBUTED.format(port=port)),
            printed("initialize ok", "initializes"),
        ),
        Probe(9, 'torque returning "1"', api(SIM.format("roll_torque=lambda t, x: '1'")), api_error("torque")),
        Probe(
            9,
            "torque returning NaN",
            api(SIM.format("roll_torque=lambda t, x: jnp.nan")),
            api_error_or("status (?!projection_failed)", "not projection_failed", "torque"),
        ),
        Probe(
            9, "torque returning a vector", api(SIM.format("roll_torque=lambda t, x: jnp.ones(3)")), api_error("torque")
        ),
        Probe(
            10,
            "optimize --learning-rate nan",
            [
                "optimize",
                "--objective",
                "band-width",
                "--free",
                "c",
                "--learning-rate",
                "nan",
                "--steps",
                "5",
                "--output",
                "opt.txt",
            ],
            clear_error("--learning-rate"),
        ),
        Probe(10, "optimize, objective returns NaN", api(OPT_NAN), api_error("nan")),
        Probe(
            10,
            "empty sweep",
            api("bikejax.sweep(bikejax.to_multibody(bikejax.benchmark()), 'R_f', [])"),
            lambda o: "BAD: says chunk_size" if "chunk_size" in o.err else api_error("R_f")(o),
        ),
        Probe(10, "directory as --bike", ["stability", "--bike", "."], clear_error("--bike", "director")),
        Probe(
            10,
            "UTF-8 BOM .txt as --bike",
            ["stability", "--bike", "bom.txt"],
            lambda o: "ok: read" if o.rc == 0 else clear_error("bom.txt", "BOM")(o),
            setup=write("bom.txt", "\ufeff" + TXT),
        ),
        Probe(
            10,
            "binary file as --bike",
            ["stability", "--bike", "bin.txt"],
            clear_error("bin.txt"),
            setup=write("bin.txt", bytes(range(256)) * 4),
        ),
        Probe(10, "influence --plot /proc/x.png", ["influence", "--plot", "/proc/x.png"], early_error("--plot"), 300),
        Probe(
            10,
            "influence --json adir",
            ["influence", "--json", "adir"],
            early_error("--json"),
            300,
            setup=lambda w: (w / "adir").mkdir(),
        ),
        Probe(10, "influence --plot out.xyz", ["influence", "--plot", "out.xyz"], early_error("--plot", ".xyz"), 300),
        Probe(10, "stability --csv /proc/x.csv", ["stability", "--csv", "/proc/x.csv"], early_error("--csv")),
        Probe(
            10,
            "optimize --output /proc/x.txt",
            ["optimize", "--objective", "band-width", "--free", "c", "--steps", "3", "--output", "/proc/x.txt"],
            early_error("--output"),
        ),
        Probe(10, "simulate --plot /proc/x.png", ["simulate", "--plot", "/proc/x.png"], early_error("--plot")),
        Probe(10, "fallen run: saved steps", ["simulate", "--speed", "1", "--roll", "0.2"], fallen_run),
        Probe(
            10,
            "parameter given twice in a file",
            ["stability", "--bike", "twice.txt"],
            lambda o: (
                clear_error("c")(o)
                if o.rc
                else ("ok: warned" if "twice" in o.err or " c " in o.err else "BAD: silent, last value taken")
            ),
            setup=write("twice.txt", TXT + "c = 0.5\n"),
        ),
        Probe(10, "batch rebuilt with one bad member (IBxx < 0)", api(BATCH), api_error_or("honest", "NaN, NaN")),
    ]


def wait(process: subprocess.Popen, deadline: float) -> tuple[int, object]:
    """(exit code, resource usage) of `process`; -999 once past `deadline` (then killed)."""
    while True:
        pid, status, usage = os.wait4(process.pid, os.WNOHANG)
        if pid:
            return os.waitstatus_to_exitcode(status), usage
        if time.perf_counter() > deadline:
            os.killpg(process.pid, signal.SIGKILL)
            return -999, os.wait4(process.pid, 0)[2]
        time.sleep(0.05)


def run(probe: Probe, env: dict[str, str]) -> Outcome:
    with tempfile.TemporaryDirectory(prefix="probe12-") as tmp:
        workdir = Path(tmp)
        if probe.setup:
            probe.setup(workdir)
        argv = [*CLI, *probe.argv] if isinstance(probe.argv, list) else [sys.executable, "-c", probe.argv]
        with open(workdir / ".out", "w+") as out, open(workdir / ".err", "w+") as err:
            start = time.perf_counter()
            process = subprocess.Popen(argv, cwd=workdir, env=env, stdout=out, stderr=err, start_new_session=True)
            deadline, rc, usage = start + probe.timeout, None, None
            try:
                rc, usage = wait(process, deadline)
            finally:
                if rc is None:  # interrupted: leave no probe running
                    os.killpg(process.pid, signal.SIGKILL)
            process.returncode = rc
            seconds = time.perf_counter() - start
            out.seek(0)
            err.seek(0)
            outcome = Outcome(rc, out.read(), err.read(), seconds, usage.ru_maxrss / 1024 if usage else 0.0, workdir)
            outcome.verdict = probe.verdict(outcome)  # type: ignore[attr-defined]
        return outcome


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pythonpath", help="a checkout of bikejax to probe (default: the current one)")
    parser.add_argument("--only", help="comma-separated item numbers, e.g. 3,4")
    parser.add_argument("--skip-slow", action="store_true", help="leave out the 600 s simulate")
    args = parser.parse_args()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))  # run the cleanup that kills a running probe
    root = Path(args.pythonpath or Path(__file__).resolve().parents[1]).resolve()
    env = dict(os.environ, PYTHONPATH=str(root), JAX_PLATFORMS="cpu")
    items = {int(x) for x in args.only.split(",")} if args.only else None
    STARTUP["seconds"] = run(Probe(0, "import", "import bikejax", generic), env).seconds
    print(f"probes of issue 12 on {root} (import bikejax: {STARTUP['seconds']:.1f} s)\n")
    print("| # | probe | exit | first line of stderr (else stdout) | verdict |")
    print("|---|---|---|---|---|")
    for probe in probes():
        if (items and probe.item not in items) or (probe.slow and args.skip_slow):
            continue
        o = run(probe, env)
        line = first_line(o).replace("|", "\\|")
        print(f"| {probe.item} | {probe.name} | {o.rc} | `{line}` | {o.verdict} ({o.seconds:.1f} s) |", flush=True)


if __name__ == "__main__":
    main()
