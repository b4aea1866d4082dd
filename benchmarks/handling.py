"""Speed of the rider model's gains and peak handling quality metric, their gradient and the
handling optimizer, against the published method in the same process.

    python benchmarks/handling.py [--quick] [--json FILE]

- `peak_hqm` of a batch of designs (trail, wheelbase, steer axis tilt, front wheel radius
  perturbed around the benchmark) at 5 m/s: designs per second, gains and continuous peak;
- the gradient of the peaks w.r.t. every parameter of the batch relative to one evaluation;
- `optimize` with the "handling" objective from the benchmark at 5 m/s: steps per second, the
  design reached, and the objective and gradient evaluations it took;
- baseline, per design: SciPy `fsolve` of the two pole placements from the benchmark's 5 m/s
  gains (as the published code starts every solve), the crossover gains, and the HQM on the
  published grid linspace(0.01, 40, 100) (NumPy).
"""

from __future__ import annotations

import math
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax
from _timing import best_time, compile_time, parser, report
from scipy.optimize import fsolve

import bikejax

FREE = ("c", "w", "lam", "rF")
WN, ZN = 30.0, 0.707


def _polys(bike, v):
    M, C1, K0, K2 = (np.asarray(m) for m in bikejax.canonical(bike))
    K = float(bike.g) * K0 + v * v * K2
    entry = lambda i, j: np.array([M[i, j], v * C1[i, j], K[i, j]])  # noqa: E731  (descending powers)
    d = np.polysub(np.polymul(entry(0, 0), entry(1, 1)), np.polymul(entry(0, 1), entry(1, 0)))
    return d, entry(0, 0), entry(0, 1)


def published_method(bike, v=5.0, guess=(46.55, 13.95, -0.0522, 14.18)) -> float:
    """Peak HQM on the published grid with fsolve gains (the baseline; descending polynomials)."""
    d, a11, a12 = _polys(bike, v)
    nm = np.array([1.0, 2 * ZN * WN, WN * WN])
    Dd, Nd = np.polymul(d, nm), WN * WN * a11
    roll = WN * WN * np.polymul(-a12, [1.0, 0.0])

    def pole(z, wz):
        return wz * complex(-z, math.sqrt(1 - z * z))

    def delta_loop(x):
        r = np.polyval(Dd, pole(0.1289, x[1])) + x[0] * np.polyval(Nd, pole(0.1289, x[1]))
        return [r.real, r.imag]

    kd, _ = fsolve(delta_loop, guess[:2], xtol=1e-12)
    Pd = np.polyadd(Dd, kd * Nd)

    def phidot_loop(x):
        r = np.polyval(Pd, pole(0.0855, x[1])) + x[0] * kd * np.polyval(roll, pole(0.0855, x[1]))
        return [r.real, r.imag]

    kp, _ = fsolve(phidot_loop, guess[2:], xtol=1e-12)
    Pp = np.polyadd(Pd, kd * kp * roll)
    inner = kd * kp * WN * WN * -a12
    k_phi = 1 / abs(np.polyval(inner, 2j) / np.polyval(Pp, 2j))
    P = np.polyadd(Pp, k_phi * inner)
    s = 1j * np.linspace(0.01, 40, 100)
    U = np.polyadd(a11, -kp * np.polymul(a12, [1.0, 0.0]))
    hqm = np.abs(400 / (s * s + 40 * s + 400) * kd * WN * WN * np.polyval(U, s) / np.polyval(P, s))
    return float(hqm.max())


def main() -> None:
    args = parser(__doc__.splitlines()[0]).parse_args()
    n_batch, n_baseline, n_steps = (32, 10, 20) if args.quick else (1024, 200, 300)
    bike = bikejax.benchmark()
    rng = np.random.default_rng(0)
    x0 = np.array([float(getattr(bike, n)) for n in FREE])
    scale = np.array([0.02, 0.05, 0.05, 0.03])
    x = x0 + scale * rng.standard_normal((n_batch, 4))
    batch = bike.replace(**{n: jnp.asarray(x[:, i]) for i, n in enumerate(FREE)})
    figures: dict[str, float | int | str] = {"device": jax.devices()[0].platform, "batch": n_batch}

    figures["peak_compile_s"] = compile_time(lambda: bikejax.peak_hqm(batch, 5.0))
    t_batch = best_time(lambda: bikejax.peak_hqm(batch, 5.0))
    figures["peak_designs_per_s"] = n_batch / t_batch
    peaks = np.asarray(bikejax.peak_hqm(batch, 5.0))
    figures["batch_admissible_fraction"] = float(np.mean(np.isfinite(peaks)))

    # the gradient of every design's peak w.r.t. all its parameters (one reverse pass; the designs
    # are independent), per design relative to the batched evaluation
    gradient = jax.jit(jax.grad(lambda b: jnp.sum(bikejax.peak_hqm(b, 5.0))))
    figures["gradient_compile_s"] = compile_time(lambda: gradient(batch))
    figures["gradient_over_evaluation"] = best_time(lambda: gradient(batch)) / t_batch

    start = time.perf_counter()
    for row in x[:n_baseline]:
        published_method(bike.replace(**dict(zip(FREE, row))))
    t_base = (time.perf_counter() - start) / n_baseline
    figures["baseline_fsolve_grid_designs_per_s"] = 1 / t_base
    figures["speedup_batched_vs_baseline"] = (n_batch / t_batch) * t_base
    figures["baseline_benchmark_peak_grid"] = published_method(bike)

    # the optimizer: one value-and-gradient evaluation per point (its value is the domain check)
    objective, _ = bikejax.named_objective("handling", speed=5.0)
    optimizer = optax.adam(0.05)
    run = lambda s: bikejax.optimize(  # noqa: E731
        bike, objective, FREE, bounds=bikejax.handling_bounds(bike), steps=s, optimizer=optimizer
    )
    start = time.perf_counter()
    run(2)
    figures["optimize_compile_s"] = time.perf_counter() - start
    start = time.perf_counter()
    result = run(n_steps)
    figures["optimize_steps_per_s"] = result.steps / (time.perf_counter() - start)
    figures["optimize_steps"] = result.steps
    figures["optimize_status"] = result.status
    figures["optimize_value_and_gradient_evaluations"] = len(result.history.objective)
    figures["optimized_peak_hqm_5ms"] = result.value
    for name in FREE:
        figures[f"optimized_{name}"] = float(getattr(result.bike, name))
    gains = bikejax.rider_gains(result.bike, 5.0)
    figures["optimized_k_delta"] = float(gains.k_delta)
    figures["optimized_k_phidot"] = float(gains.k_phidot)
    figures["optimized_stable"] = bool(bikejax.handling_quality(result.bike, 5.0).stable)
    report(figures, args.json)


if __name__ == "__main__":
    main()
