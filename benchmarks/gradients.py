"""Cost of gradients of the critical speeds and speed of the optimizer.

    python benchmarks/gradients.py [--quick] [--json FILE]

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


def main() -> None:
    args = parser(__doc__.splitlines()[0]).parse_args()
    n_batch, n_steps = (1000, 50) if args.quick else (10_000, 300)
    mb = to_multibody(bikejax.benchmark())
    x0 = jnp.array([float(getattr(mb, n)) for n in NAMES])
    figures: dict[str, float | int | str] = {"device": jax.devices()[0].platform, "parameters": len(NAMES)}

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
