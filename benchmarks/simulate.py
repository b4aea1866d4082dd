"""Nonlinear runs: one 5 s run at dt = 1 ms and a vmapped batch, against in-process baselines.

    python benchmarks/simulate.py [--quick] [--json FILE] [--batch N]

Baselines, run in the same process: SciPy `solve_ivp` (RK45, rtol 1e-8) on the closed-form
linear model (NumPy right-hand side), SciPy `solve_ivp` (RK45, rtol 1e-8) on the same
nonlinear equations in minimal form (the jitted right-hand side called from Python, the way
users drive JAX models from SciPy), a Python loop of single `simulate` calls for the
batch, and plain RK4 steps with the array form of the right-hand side against its scalar
form (both instances of the one source in `reduced`). Figures are after compilation;
compile times are printed too, among them that of a reverse-mode gradient of one
right-hand side call (its tangents come from the array form).
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np
from _timing import best_time, compile_time, parser, report
from scipy.integrate import solve_ivp

import bikejax
from bikejax import to_multibody
from bikejax._multibody import reduced
from bikejax._simulate import integrate


def linear_baseline(bike, speed, t_final):
    M, C1, K0, K2 = (np.asarray(x) for x in bikejax.canonical(bike))
    minv = np.linalg.inv(M)
    stiffness = float(bike.g) * K0 + speed**2 * K2

    def f(_, x):
        return np.concatenate([x[2:], -minv @ (speed * C1 @ x[2:] + stiffness @ x[:2])])

    return solve_ivp(f, (0, t_final), [0, 0, 0.5, 0], rtol=1e-8, atol=1e-10)


def nonlinear_baseline(mb, speed, t_final):
    rig = reduced.rig(mb)
    spin = speed / float(mb.R_r)
    rhs = jax.jit(lambda y: reduced.derivative(rig, tuple(y), spin, (0.0, 0.0), "driven"))
    y0 = np.asarray(jnp.stack(integrate._initial_state(rig, 0.0, 0.0, 0.5, 0.0, spin, "driven")))
    jax.block_until_ready(rhs(y0))
    return solve_ivp(lambda _, y: np.asarray(rhs(y)), (0, t_final), y0, rtol=1e-8, atol=1e-10)


def rk4_forms(mb, speed, steps, dt):
    """Seconds for `steps` plain RK4 steps (no projection, no output) with the right-hand
    side in the tuple (scalar) form of `reduced` and in its array form: the reason for the former."""
    rig = reduced.rig(mb)
    spin = speed / float(mb.R_r)
    forms = (
        lambda y: reduced.derivative(rig, tuple(y[i] for i in range(10)), spin, (0.0, 0.0), "driven"),
        lambda y: reduced._derivative_arrays(rig, y, spin, jnp.zeros(2), "driven"),
    )
    times = []
    for rhs in forms:

        def step(y, _, rhs=rhs):
            def stage(carry, cw):
                k, total = carry
                k = rhs(y + cw[0] * dt * k)
                return (k, total + cw[1] * k), None

            (_, total), _ = jax.lax.scan(stage, (jnp.zeros(10), jnp.zeros(10)), jnp.asarray(integrate._RK4))
            return y + dt * total, None

        run = jax.jit(lambda y0, step=step: jax.lax.scan(step, y0, None, length=steps)[0])
        y0 = jnp.stack(integrate._initial_state(rig, 0.0, 0.0, 0.5, 0.0, spin, "driven"))
        compile_time(lambda run=run, y0=y0: run(y0))
        times.append(best_time(lambda run=run, y0=y0: run(y0), repeats=3))
    return times


def reverse_compile(mb, speed):
    """Seconds to trace, compile and run the gradient of one right-hand side call with
    respect to the bicycle and the state (reverse mode, through the array-form JVP)."""
    spin = speed / float(mb.R_r)

    def loss(bike, y):
        y = tuple(y[i] for i in range(10))
        return jnp.sum(reduced.derivative(reduced.rig(bike), y, spin, (0.1, 0.2), "driven") ** 2)

    y0 = jnp.stack(integrate._initial_state(reduced.rig(mb), 0.0, 0.0, 0.5, 0.0, spin, "driven"))
    gradient = jax.jit(jax.grad(loss, argnums=(0, 1)))
    return compile_time(lambda: gradient(mb, y0))


def main() -> None:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, default=None, help="batch size (default 1024, --quick 32)")
    args = p.parse_args()
    batch = args.batch or (32 if args.quick else 1024)
    loop_runs = 4 if args.quick else 8
    bench = bikejax.benchmark()
    mb = to_multibody(bench)
    speed, t_final, dt = 5.0, 5.0, 1e-3

    def single(rate=0.5):
        return bikejax.simulate(mb, speed, t_final, dt, roll_rate=rate, save_every=10)

    figures: dict[str, object] = {"steps per run": round(t_final / dt), "batch": batch}
    figures["single: compile [s]"] = compile_time(single)
    figures["single: run [s]"] = best_time(single, repeats=3)
    figures["single: us per step"] = figures["single: run [s]"] / round(t_final / dt) * 1e6

    def every_step():
        return bikejax.simulate(mb, speed, t_final, dt, roll_rate=0.5)  # the default save_every=1

    figures["single, every step saved: compile [s]"] = compile_time(every_step)
    figures["single, every step saved: run [s]"] = best_time(every_step, repeats=3)

    start = time.perf_counter()
    lin = linear_baseline(bench, speed, t_final)
    figures["baseline scipy linear model [s]"] = time.perf_counter() - start
    figures["baseline scipy linear model: rhs calls"] = int(lin.nfev)
    start = time.perf_counter()
    non = nonlinear_baseline(mb, speed, t_final)
    figures["baseline scipy nonlinear (jitted rhs) [s]"] = time.perf_counter() - start
    figures["baseline scipy nonlinear: rhs calls"] = int(non.nfev)
    figures["ratio single vs scipy nonlinear"] = (
        figures["baseline scipy nonlinear (jitted rhs) [s]"] / figures["single: run [s]"]
    )
    figures["ratio single vs scipy linear"] = figures["baseline scipy linear model [s]"] / figures["single: run [s]"]

    scalar_s, array_s = rk4_forms(mb, speed, round(t_final / dt), dt)
    figures["rk4 steps, scalar-form rhs [s]"] = scalar_s
    figures["rk4 steps, array-form rhs (baseline) [s]"] = array_s
    figures["ratio scalar vs array form"] = array_s / scalar_s
    figures["reverse-mode gradient of one rhs call: compile [s]"] = reverse_compile(mb, speed)

    rates = jnp.linspace(0.05, 0.5, batch)
    batched = jax.jit(jax.vmap(lambda r: bikejax.simulate(mb, speed, t_final, dt, roll_rate=r, save_every=10)))
    figures["batch: compile [s]"] = compile_time(lambda: batched(rates))
    figures["batch: run [s]"] = best_time(lambda: batched(rates), repeats=1)
    figures["batch: s per run"] = figures["batch: run [s]"] / batch
    start = time.perf_counter()
    for r in np.asarray(rates[:loop_runs]):
        jax.block_until_ready(single(float(r)))
    loop = (time.perf_counter() - start) / loop_runs * batch
    figures["python loop of single runs (extrapolated) [s]"] = loop
    figures["ratio batch vs python loop"] = loop / figures["batch: run [s]"]
    check = jax.tree.map(lambda x: x[-1], batched(rates))
    figures["batch max constraint residual"] = float(jnp.max(check.constraint_residual))
    report(figures, args.json)


if __name__ == "__main__":
    main()
