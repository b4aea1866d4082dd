"""Cost of gradients of the critical speeds and speed of the optimizer.

    python benchmarks/gradients.py [--quick] [--json FILE]

Gradient of (weave, capsize) speeds w.r.t. the 46 Multibody parameters (all but g, through
the exact `to_benchmark`) and the 26 Benchmark parameters, by reverse mode, relative to one
forward evaluation and to central finite differences (2 n forward evaluations, batched),
for one bicycle and a batch; then `optimize` steps per second. All after compilation.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
from _timing import best_time, compile_time, parser, report

import bikejax
from bikejax._multibody_parameters import Multibody, to_benchmark, to_multibody

NAMES = tuple(n for n in Multibody.names() if n != "g")


def main() -> None:
    args = parser(__doc__.splitlines()[0]).parse_args()
    n_batch, n_steps = (1000, 50) if args.quick else (10_000, 300)
    mb = to_multibody(bikejax.benchmark())
    x0 = jnp.array([float(getattr(mb, n)) for n in NAMES])

    def speeds(x):  # (weave, capsize) [m/s] from the 46 multibody parameters
        return jnp.stack(bikejax.critical_speeds(to_benchmark(mb.replace(**dict(zip(NAMES, x))))))

    figures: dict[str, float | int | str] = {"device": jax.devices()[0].platform, "parameters": len(NAMES)}
    forward, reverse = jax.jit(speeds), jax.jit(jax.jacrev(speeds))
    h = 1e-6 * jnp.maximum(jnp.abs(x0), 1e-2)
    steps = jnp.concatenate([jnp.diag(h), -jnp.diag(h)])
    fd = jax.jit(lambda x: jax.vmap(speeds)(x + steps))
    for label, n in (("single", 1), ("batch", n_batch)):
        x = jnp.broadcast_to(x0, (n, len(NAMES)))
        f, g = jax.jit(jax.vmap(forward)), jax.jit(jax.vmap(reverse))
        d = jax.jit(jax.vmap(fd))
        figures[f"{label}_gradient_compile_s"] = compile_time(lambda g=g, x=x: g(x))
        compile_time(lambda f=f, x=x: f(x))
        compile_time(lambda d=d, x=x: d(x))
        t_f, t_g, t_d = (best_time(lambda fn=fn, x=x: fn(x), 20) for fn in (f, g, d))
        figures[f"{label}_forward_s"] = t_f / n
        figures[f"{label}_gradient_s"] = t_g / n
        figures[f"{label}_gradient_over_forward"] = t_g / t_f
        figures[f"{label}_fd_gradient_over_forward"] = t_d / t_f
    # the gradient of one scalar objective, the band width v_c - v_w, for a whole batch:
    # one reverse pass through the batched computation (the bicycles are independent)
    x = jnp.broadcast_to(x0, (n_batch, len(NAMES)))
    band = jax.jit(lambda x: jax.vmap(speeds)(x) @ jnp.array([-1.0, 1.0]))
    band_grad = jax.jit(jax.grad(lambda x: jnp.sum(band(x))))
    compile_time(lambda: band(x))
    figures["batch_band_width_gradient_compile_s"] = compile_time(lambda: band_grad(x))
    figures["batch_band_width_gradient_over_forward"] = best_time(lambda: band_grad(x), 20) / best_time(
        lambda: band(x), 20
    )
    figures["gradient_vs_fd_max_abs_diff"] = float(
        jnp.max(jnp.abs(reverse(x0) - (lambda v: (v[: len(NAMES)] - v[len(NAMES) :]).T / (2 * h))(fd(x0))))
    )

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
