"""Nonlinear runs: the adaptive integrator against fixed-step RK4, a Python loop, diffrax and
SciPy, on the same equations of motion, in the same process.

    python benchmarks/simulate.py [--quick] [--json FILE] [--batch N] [--figure PNG]

Figures (after compilation; compile times are printed too), for a 5 s benchmark run at
v = 5 m/s from a roll rate of 0.5 rad/s, driven, 501 samples:

* ours: DOP853 at rtol 1e-8 (the default; Tsit5 too in full mode) against RK4 at dt = 1 ms (the baseline), errors
  of the final roll and steer against a tight reference (our DOP853 at rtol 1e-13; with
  --quick RK4 at 1 ms);
* a batch of N runs (1024; --quick 32) against a Python loop of single runs;
* 10 000 runs by `simulate_batch` (full mode only);
* diffrax `Tsit5` and `Dopri8` (full mode only) under its `PIDController` and SciPy
  `DOP853` (the jitted right-hand side called from Python) on the same vector field,
  without projection;
* full mode only: the scalar form of the right-hand side against its array form (plain
  RK4 steps; both instances of the one source in `reduced`), and the compile time of a
  reverse-mode gradient of one right-hand side call (its tangents come from the array form);
* with --figure (full mode default docs/accuracy_cost.png): error against seconds for
  every method over a range of tolerances and steps.
"""

from __future__ import annotations

import time

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
from _timing import best_time, compile_time, parser, report
from scipy.integrate import solve_ivp

import bikejax
from bikejax import to_multibody
from bikejax._core import runge_kutta, tableaus
from bikejax._multibody import reduced
from bikejax._simulate import field

SPEED, T_FINAL, RATE = 5.0, 5.0, 0.5


def _field(mb):
    rig = reduced.rig(mb)
    spin = jnp.asarray(SPEED / float(mb.R_r))
    drive = field.Drive(rig, spin, jnp.zeros(2), "driven", "constant", "constant")
    y0 = field.initial_state(rig, 0.0, 0.0, RATE, 0.0, spin, "driven")
    return field.vector_field(drive), y0


def diffrax_runner(mb, solver):
    """A jitted diffrax solve of the same vector field (no projection), rtol traced."""
    rhs, y0 = _field(mb)
    term = diffrax.ODETerm(lambda t, y, args: rhs(t, y))

    @jax.jit
    def solve(rtol):
        controller = diffrax.PIDController(rtol=rtol, atol=rtol * 1e-2)
        saveat = diffrax.SaveAt(ts=jnp.linspace(0.0, T_FINAL, 501))
        sol = diffrax.diffeqsolve(
            term, solver, 0.0, T_FINAL, 1e-2, y0, stepsize_controller=controller, saveat=saveat, max_steps=200_000
        )
        return sol.ys[-1, [reduced.LEAN, reduced.STEER]], sol.stats["num_steps"]

    return solve


def scipy_dop853(mb, rtol):
    """(seconds, final (roll, steer), rhs calls) of SciPy DOP853 on the jitted vector field."""
    rhs, y0 = _field(mb)
    f = jax.jit(lambda y: rhs(0.0, y))
    jax.block_until_ready(f(y0))
    start = time.perf_counter()
    sol = solve_ivp(
        lambda _, y: np.asarray(f(y)), (0, T_FINAL), np.asarray(y0), method="DOP853", rtol=rtol, atol=rtol * 1e-2
    )
    return time.perf_counter() - start, sol.y[[reduced.LEAN, reduced.STEER], -1], sol.nfev


def rk4_forms(mb, steps, dt):
    """Seconds for `steps` plain RK4 steps (no projection, no output) with the right-hand
    side in `reduced`'s scalar form and in its array form: the reason for the former."""
    rig = reduced.rig(mb)
    spin = SPEED / float(mb.R_r)
    forms = (
        lambda t, y: reduced.derivative(rig, tuple(y[i] for i in range(10)), spin, (0.0, 0.0), "driven"),
        lambda t, y: reduced.derivative_arrays(rig, y, spin, jnp.zeros(2), "driven"),
    )
    _, y0 = _field(mb)
    times = []
    for rhs in forms:

        def step(y, _, rhs=rhs):
            k = runge_kutta.rk_stages(rhs, tableaus.RK4, 0.0, y, dt)
            return runge_kutta.step_end(tableaus.RK4, y, dt, k), None

        run = jax.jit(lambda y0, step=step: jax.lax.scan(step, y0, None, length=steps)[0])
        compile_time(lambda run=run: run(y0))
        times.append(best_time(lambda run=run: run(y0), repeats=3))
    return times


def reverse_compile(mb):
    """Seconds to trace, compile and run the gradient of one right-hand side call with
    respect to the bicycle and the state (reverse mode, through the array-form JVP)."""
    spin = SPEED / float(mb.R_r)

    def loss(bike, y):
        y = tuple(y[i] for i in range(10))
        return jnp.sum(reduced.derivative(reduced.rig(bike), y, spin, (0.1, 0.2), "driven") ** 2)

    y0 = field.initial_state(reduced.rig(mb), 0.0, 0.0, RATE, 0.0, spin, "driven")
    gradient = jax.jit(jax.grad(loss, argnums=(0, 1)))
    return compile_time(lambda: gradient(mb, y0))


def final_angles(run) -> np.ndarray:
    return np.array([float(run.roll[-1]), float(run.steer[-1])])


def main() -> None:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, default=None, help="batch size (default 1024, --quick 32)")
    p.add_argument("--figure", default=None, help="accuracy-against-cost figure (full mode: docs/accuracy_cost.png)")
    args = p.parse_args()
    batch = args.batch or (32 if args.quick else 1024)
    figure = args.figure or (None if args.quick else "../docs/accuracy_cost.png")
    mb = to_multibody(bikejax.benchmark())
    figures: dict[str, object] = {"batch": batch}

    def adaptive(rtol=1e-8, rate=RATE, method="dop853"):
        solver = {"dop853": bikejax.DOP853, "tsit5": bikejax.Tsit5}[method](rtol=rtol, atol=rtol * 1e-2)
        return bikejax.simulate(mb, SPEED, T_FINAL, roll_rate=rate, solver=solver)

    def rk4(dt=1e-3):
        solver = bikejax.RK4(dt=dt, save_every=round(0.01 / dt))
        return bikejax.simulate(mb, SPEED, T_FINAL, roll_rate=RATE, solver=solver, diagnostics=False)

    figures["compile: adaptive single [s]"] = compile_time(adaptive)
    figures["compile: rk4 single [s]"] = compile_time(rk4)
    if args.quick:  # RK4 at 1 ms (error about 2e-13 rad here) as the reference: one compile less
        reference = final_angles(rk4())
    else:
        figures["compile: adaptive tsit5 single [s]"] = compile_time(lambda: adaptive(method="tsit5"))
        reference = final_angles(adaptive(1e-13))

    run = adaptive()
    figures["adaptive rtol 1e-8: steps (rejected)"] = f"{int(run.steps)} ({int(run.rejected)})"
    figures["adaptive rtol 1e-8: run [s]"] = best_time(adaptive, repeats=5)
    figures["adaptive rtol 1e-8: error [rad]"] = float(np.max(np.abs(final_angles(run) - reference)))
    figures["rk4 dt=1ms (baseline): run [s]"] = best_time(rk4, repeats=3)
    if not args.quick:
        figures["rk4 dt=1ms: error [rad]"] = float(np.max(np.abs(final_angles(rk4()) - reference)))
    figures["ratio adaptive vs rk4 (target >= 5)"] = (
        figures["rk4 dt=1ms (baseline): run [s]"] / figures["adaptive rtol 1e-8: run [s]"]
    )
    if not args.quick:  # the fifth-order pair at the same tolerance (compiled above)
        tsit5 = lambda: adaptive(method="tsit5")  # noqa: E731
        figures["adaptive tsit5 rtol 1e-8: run [s]"] = best_time(tsit5, repeats=5)
        figures["adaptive tsit5 rtol 1e-8: error [rad]"] = float(np.max(np.abs(final_angles(tsit5()) - reference)))
        figures["ratio adaptive tsit5 vs rk4"] = (
            figures["rk4 dt=1ms (baseline): run [s]"] / figures["adaptive tsit5 rtol 1e-8: run [s]"]
        )
    figures["adaptive rtol 1e-10: error [rad]"] = float(np.max(np.abs(final_angles(adaptive(1e-10)) - reference)))

    rates = jnp.linspace(0.05, 0.5, batch)
    batched = jax.jit(jax.vmap(lambda r: adaptive(rate=r)))
    figures["compile: adaptive batch [s]"] = compile_time(lambda: batched(rates))
    figures["batch: run [s]"] = best_time(lambda: batched(rates), repeats=1 if batch > 100 else 3)
    loop_runs = 8 if args.quick else 32
    start = time.perf_counter()
    for r in np.asarray(rates[:loop_runs]):
        jax.block_until_ready(adaptive(rate=float(r)))
    figures["python loop of single runs (extrapolated) [s]"] = (time.perf_counter() - start) / loop_runs * batch
    figures["ratio batch vs python loop (target >= 10)"] = (
        figures["python loop of single runs (extrapolated) [s]"] / figures["batch: run [s]"]
    )

    if not args.quick:
        n = 10_000
        many = dict(roll_rate=np.linspace(0.05, 0.5, n), saveat=101, chunk_size=2048)
        bikejax.simulate_batch(mb, SPEED, T_FINAL, **(many | dict(roll_rate=many["roll_rate"][:2048])))  # compile
        start = time.perf_counter()
        out = bikejax.simulate_batch(mb, SPEED, T_FINAL, **many)
        figures["10000 runs by simulate_batch [s] (target <= 60)"] = time.perf_counter() - start
        figures["10000 runs: all ok"] = bool(np.all(out.status == 0))

    for name, solver in (("diffrax Tsit5", diffrax.Tsit5()), ("diffrax Dopri8", diffrax.Dopri8())):
        if args.quick and name.endswith("Dopri8"):
            continue
        solve = diffrax_runner(mb, solver)
        figures[f"compile: {name} [s]"] = compile_time(lambda solve=solve: solve(1e-8))
        angles, steps = solve(1e-8)
        figures[f"{name} rtol 1e-8: steps"] = int(steps)
        figures[f"{name} rtol 1e-8: run [s]"] = best_time(lambda solve=solve: solve(1e-8), repeats=5)
        figures[f"{name} rtol 1e-8: error [rad]"] = float(np.max(np.abs(np.asarray(angles) - reference)))
    seconds, angles, calls = scipy_dop853(mb, 1e-8)
    figures["scipy DOP853 rtol 1e-8: run [s]"] = seconds
    figures["scipy DOP853 rtol 1e-8: rhs calls"] = int(calls)
    figures["scipy DOP853 rtol 1e-8: error [rad]"] = float(np.max(np.abs(angles - reference)))

    if not args.quick:  # three more compiles: full mode only (--quick stays under a minute)
        scalar_s, array_s = rk4_forms(mb, round(T_FINAL / 1e-3), 1e-3)
        figures["rk4 steps, scalar-form rhs [s]"] = scalar_s
        figures["rk4 steps, array-form rhs (baseline) [s]"] = array_s
        figures["ratio scalar vs array form"] = array_s / scalar_s
        figures["reverse-mode gradient of one rhs call: compile [s]"] = reverse_compile(mb)

    if figure:
        accuracy_cost(mb, reference, adaptive, rk4, figure, figures)
    report(figures, args.json)


def accuracy_cost(mb, reference, adaptive, rk4, path, figures) -> None:
    """Error of the final (roll, steer) against seconds per run, for each method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    error = lambda angles: max(float(np.max(np.abs(np.asarray(angles) - reference))), 1e-16)  # noqa: E731
    curves: dict[str, list[tuple[float, float]]] = {}
    tolerances = [1e-4, 1e-6, 1e-8, 1e-10, 1e-12]
    for method in ("tsit5", "dop853"):
        curves[f"bikejax {method} (projected)"] = [
            (
                best_time(lambda tol=tol, m=method: adaptive(tol, method=m)),
                error(final_angles(adaptive(tol, method=method))),
            )
            for tol in tolerances
        ]
    curves["bikejax RK4 fixed step"] = []
    for dt in (1e-2, 5e-3, 2e-3, 1e-3):
        compile_time(lambda dt=dt: rk4(dt))
        curves["bikejax RK4 fixed step"].append((best_time(lambda dt=dt: rk4(dt)), error(final_angles(rk4(dt)))))
    for name, solver in (("diffrax Tsit5", diffrax.Tsit5()), ("diffrax Dopri8", diffrax.Dopri8())):
        solve = diffrax_runner(mb, solver)
        compile_time(lambda solve=solve: solve(1e-8))
        curves[name] = [(best_time(lambda tol=tol, f=solve: f(tol)), error(solve(tol)[0])) for tol in tolerances]
    curves["SciPy DOP853 (Python loop)"] = [
        (lambda s: (s[0], error(s[1])))(scipy_dop853(mb, tol)) for tol in tolerances[:-1]
    ]
    fig, ax = plt.subplots(figsize=(7.0, 5.0), layout="constrained")
    for (name, points), marker in zip(curves.items(), "osD^vx"):
        seconds, errors = zip(*points)
        ax.loglog(seconds, errors, "-" + marker, label=name, mfc="none")
    ax.set_xlabel("seconds per 5 s run (after compilation, 2-core CPU)")
    ax.set_ylabel("error of final roll and steer [rad]")
    ax.set_title("Accuracy against cost: benchmark bicycle, v = 5 m/s, roll rate 0.5 rad/s")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.savefig(path, dpi=120)
    figures["figure"] = path
    for name, points in curves.items():
        figures[f"curve {name}"] = "; ".join(f"{s:.3g} s {e:.1e}" for s, e in points)


if __name__ == "__main__":
    main()
