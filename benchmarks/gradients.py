"""Cost of gradients of the critical speeds and speed of the optimizer.

    python benchmarks/gradients.py [--quick] [--json FILE]
    python benchmarks/gradients.py --region      # only the largest-stable-roll step (about 10 min)

Derivatives of the (weave, capsize) speeds w.r.t. the 46 Multibody parameters (all but g,
through the exact `to_benchmark`), relative to one forward evaluation of the same shape:

- one bicycle: the 2 x 46 Jacobian by reverse mode (`jax.jacrev`), by forward mode
  (`jax.jacfwd`) and by central finite differences (92 forward evaluations, batched);
- a batch of bicycles (a `Multibody` whose fields are arrays): the gradient of the band
  width v_c - v_w w.r.t. every field (one reverse pass), and the per-bicycle Jacobians by
  both modes (`jax.vmap`).

The kernel counts (XLA fusions in the compiled programs) show where the reverse pass's
cost comes from: the forward fuses into a handful of kernels, its transpose into over a
hundred, each a pass over the batch. Then `optimize` steps per second. All after compilation.

`--region`: where the time of an `optimize` step on the objective "largest-stable-roll"
goes. Its step (the region, its implicit tangent and the optimizer update in one program)
is compiled once per process and reused by every step; the domain check of a candidate
is that step's value (a separate forward program, compiled once more, was the old way:
its cost is the region's own compile, measured first).
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
from _timing import compile_time, parser, report, wall_times

import bikejax
from bikejax import Multibody, to_benchmark, to_multibody

NAMES = tuple(n for n in Multibody.names() if n != "g")
REPEATS = 30
SINGLE_REPEATS = 300


def kernels(function, *args) -> int:
    """Number of XLA fusions (kernels) in the compiled program of `function`."""
    text = jax.jit(function).lower(*args).compile().as_text()
    return text[text.index("ENTRY") :].count(" fusion(")


def timed(figures, label, function, *args, repeats: int = REPEATS) -> tuple[float, float]:
    """Compile `function`, record its compile time, return its best and median run times [s]."""
    compiled = jax.jit(function)
    figures[f"{label}_compile_s"] = compile_time(lambda: compiled(*args))
    times = wall_times(lambda: compiled(*args), repeats)
    return times[0], times[len(times) // 2]


def region_step(figures: dict[str, float | int | str]) -> None:
    """Compile and run times of the largest-stable-roll objective and of its optimizer step."""
    bike = bikejax.benchmark()
    objective, maximize = bikejax.named_objective("largest-stable-roll")
    forward_compile = compile_time(lambda: bikejax.turn_region(bike).largest_roll)
    figures["region_forward_compile_s"] = forward_compile
    figures["region_forward_s"] = wall_times(lambda: bikejax.turn_region(bike).largest_roll, 3)[0]
    step = lambda steps: bikejax.optimize(bike, objective, ["c"], steps=steps, maximize=maximize)  # noqa: E731
    step_compile = compile_time(lambda: step(0).value)
    figures["optimize_step_compile_s"] = step_compile
    start = time.perf_counter()
    result = step(3)
    figures["optimize_s_per_step"] = (time.perf_counter() - start) / max(result.steps, 1)
    figures["optimize_compile_over_forward_compile"] = step_compile / forward_compile
    figures["one_program_over_two"] = step_compile / (step_compile + forward_compile)


def main() -> None:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--region", action="store_true", help="only the largest-stable-roll optimizer step")
    args = p.parse_args()
    if args.region:
        figures: dict[str, float | int | str] = {"device": jax.devices()[0].platform}
        region_step(figures)
        report(figures, args.json)
        return
    n_batch, n_steps = (1000, 50) if args.quick else (10_000, 300)
    mb = to_multibody(bikejax.benchmark())
    x0 = jnp.array([float(getattr(mb, n)) for n in NAMES])
    figures = {"device": jax.devices()[0].platform, "parameters": len(NAMES)}

    def speeds(x):  # (weave, capsize) [m/s] from the 46 multibody parameters
        return jnp.stack(bikejax.critical_speeds(to_benchmark(mb.replace(**dict(zip(NAMES, x))))))

    h = 1e-6 * jnp.maximum(jnp.abs(x0), 1e-2)
    steps = jnp.concatenate([jnp.diag(h), -jnp.diag(h)])
    differences = lambda x: jax.vmap(speeds)(x + steps)  # noqa: E731
    # one bicycle takes microseconds, where the wall time scatters: best and median of many calls
    best, median = timed(figures, "single_forward", speeds, x0, repeats=SINGLE_REPEATS)
    figures["single_forward_s"], figures["single_forward_median_s"] = best, median
    for label, derivative in (("jacrev", jax.jacrev(speeds)), ("jacfwd", jax.jacfwd(speeds)), ("fd", differences)):
        t_best, t_median = timed(figures, f"single_{label}", derivative, x0, repeats=SINGLE_REPEATS)
        figures[f"single_{label}_over_forward"] = t_best / best
        figures[f"single_{label}_over_forward_median"] = t_median / median
    fd = jax.jit(differences)(x0)
    figures["jacrev_vs_fd_max_abs_diff"] = float(
        jnp.max(jnp.abs(jax.jacrev(speeds)(x0) - (fd[: len(NAMES)] - fd[len(NAMES) :]).T / (2 * h)))
    )

    batch = jax.tree.map(lambda v: jnp.full((n_batch,), float(v)), mb)

    def band_widths(bike):  # v_c - v_w [m/s] of each bicycle
        weave, capsize = bikejax.critical_speeds(to_benchmark(bike))
        return capsize - weave

    # the gradient of the sum is each bicycle's gradient (the bicycles are independent);
    # the forward baseline is the per-bicycle array (XLA runs the fused sum several times slower)
    total = lambda bike: jnp.sum(band_widths(bike))  # noqa: E731
    t_band, _ = timed(figures, "batch_band_width", band_widths, batch)
    figures["batch_band_width_s_per_bicycle"] = t_band / n_batch
    t_grad, _ = timed(figures, "batch_band_width_gradient", jax.grad(total), batch)
    figures["batch_band_width_gradient_s_per_bicycle"] = t_grad / n_batch
    figures["batch_band_width_gradient_over_forward"] = t_grad / t_band
    figures["batch_band_width_kernels"] = kernels(band_widths, batch)
    figures["batch_band_width_gradient_kernels"] = kernels(jax.grad(total), batch)
    x = jnp.broadcast_to(x0, (n_batch, len(NAMES)))
    t_speeds, _ = timed(figures, "batch_forward", jax.vmap(speeds), x)
    for label, jacobian in (("jacrev", jax.jacrev(speeds)), ("jacfwd", jax.jacfwd(speeds))):
        figures[f"batch_{label}_over_forward"] = timed(figures, f"batch_{label}", jax.vmap(jacobian), x)[0] / t_speeds

    bike = bikejax.benchmark()
    bounds = {"c": (0.02, 0.15), "IFyy": (0.1, 0.3)}
    run = lambda s: bikejax.optimize(bike, bikejax.band_width, ["c", "IFyy"], bounds=bounds, steps=s, maximize=True)  # noqa: E731
    start = time.perf_counter()
    run(n_steps)
    figures["optimize_call_with_compile_s"] = time.perf_counter() - start
    start = time.perf_counter()
    result = run(n_steps)  # the same call again: compiled programs are cached
    figures["optimize_steps_per_s"] = n_steps / (time.perf_counter() - start)
    figures["optimize_band_width_m_per_s"] = result.value
    report(figures, args.json)


if __name__ == "__main__":
    main()
