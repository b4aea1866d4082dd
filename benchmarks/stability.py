"""Throughput of eigenvalues and critical speeds against the NumPy way users do it today.

    python benchmarks/stability.py [--quick] [--json FILE]

Baselines, run in the same process: a Python loop over `np.linalg.eigvals` of the 4x4
state matrix (one call per speed, as BicycleParameters' `calc_eigen` does), batched
LAPACK `np.linalg.eigvals` on a stack, and a bisection on the eigenvalues' real parts
for the critical speeds. Figures are after compilation; compile times are printed too.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from _timing import best_time, compile_time, parser, report

import bikejax


def random_batch(n: int, seed: int = 0) -> bikejax.Benchmark:
    """n benchmark bicycles, each parameter scaled by a factor in [0.95, 1.05] (one factor
    for all inertia entries of a body, so the tensors stay physical)."""
    rng = np.random.default_rng(seed)
    factors = {k: rng.uniform(0.95, 1.05, n) for k in ("IR", "IB", "IH", "IF")}
    values = {
        k: v * (factors[k[:2]] if k[:2] in factors else rng.uniform(0.95, 1.05, n))
        for k, v in bikejax.benchmark().to_dict().items()
    }
    return bikejax.Benchmark(**values)


def numpy_state_matrix(M, C1, K0, K2, g, v):
    Minv = np.linalg.inv(M)
    return np.block([[np.zeros((2, 2)), np.eye(2)], [-Minv @ (g * K0 + v * v * K2), -v * Minv @ C1]])


def bisect_speed(M, C1, K0, K2, g, column_test, lo, hi, tol=1e-12):
    """Bisection on a sign change of `column_test(eigenvalues)` between lo and hi."""
    f_lo = column_test(np.linalg.eigvals(numpy_state_matrix(M, C1, K0, K2, g, lo)))
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        f_mid = column_test(np.linalg.eigvals(numpy_state_matrix(M, C1, K0, K2, g, mid)))
        if (f_mid > 0) == (f_lo > 0):
            lo, f_lo = mid, f_mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def numpy_critical_speeds(bike: bikejax.Benchmark) -> tuple[float, float]:
    """Grid scan then bisection, as users write it: weave where the largest real part of a
    complex pair changes sign, capsize where the largest real eigenvalue does."""
    M, C1, K0, K2 = (np.asarray(x) for x in bikejax.canonical(bike))
    g = float(bike.g)

    def weave(e):
        pair = e[np.abs(e.imag) > 1e-12]
        return pair.real.max() if pair.size else 1.0

    def capsize(e):
        return e[np.abs(e.imag) <= 1e-12].real.max()

    grid = np.linspace(0.5, 10.0, 96)
    w = [weave(np.linalg.eigvals(numpy_state_matrix(M, C1, K0, K2, g, v))) for v in grid]
    i = int(np.argmax(np.array(w) < 0))
    v_w = bisect_speed(M, C1, K0, K2, g, weave, grid[i - 1], grid[i])
    c = [capsize(np.linalg.eigvals(numpy_state_matrix(M, C1, K0, K2, g, v))) for v in grid]
    j = int(np.argmax((np.array(c) > 0) & (grid > v_w)))
    v_c = bisect_speed(M, C1, K0, K2, g, capsize, grid[j - 1], grid[j])
    return v_w, v_c


def main() -> None:
    args = parser(__doc__.splitlines()[0]).parse_args()
    n_bikes, n_speeds = (200, 200) if args.quick else (2000, 1000)
    n_loop = 300 if args.quick else 3000
    n_critical = 10_000 if args.quick else 100_000
    n_bisect = 3 if args.quick else 20

    bikes = random_batch(n_bikes)
    model = bikejax.linear_model(bikes)
    speeds = jnp.linspace(0.0, 10.0, n_speeds)
    figures: dict[str, float | int | str] = {"device": jax.devices()[0].platform, "pairs": n_bikes * n_speeds}
    figures["eigenvalues_compile_s"] = compile_time(lambda: bikejax.eigenvalues(model, speeds))
    t = best_time(lambda: bikejax.eigenvalues(model, speeds))
    figures["eigenvalues_pairs_per_s"] = n_bikes * n_speeds / t

    # accuracy of what was timed, against LAPACK
    ours = np.asarray(bikejax.eigenvalues(model, speeds))[:20]
    lapack = np.linalg.eigvals(np.asarray(bikejax.state_matrix(jax.tree.map(lambda x: x[:20, None], model), speeds)))
    distance = np.min(np.abs(ours[..., :, None] - lapack[..., None, :]), axis=-1)
    figures["eigenvalues_max_rel_error_vs_lapack"] = float(
        np.max(distance / np.maximum(1, np.abs(lapack).max(-1, keepdims=True)))
    )

    # baseline 1: a Python loop of np.linalg.eigvals, one speed at a time
    M, C1, K0, K2 = (np.asarray(x)[0] for x in model[:4])
    loop_speeds = np.linspace(0.0, 10.0, n_loop)
    t_loop = best_time(lambda: [np.linalg.eigvals(numpy_state_matrix(M, C1, K0, K2, 9.81, v)) for v in loop_speeds], 1)
    figures["numpy_loop_pairs_per_s"] = n_loop / t_loop
    figures["speedup_vs_numpy_loop"] = figures["eigenvalues_pairs_per_s"] / figures["numpy_loop_pairs_per_s"]
    # baseline 2: batched LAPACK on a stack of state matrices
    stack = np.asarray(bikejax.state_matrix(jax.tree.map(lambda x: x[:50, None], model), speeds))
    t_lapack = best_time(lambda: np.linalg.eigvals(stack), 2)
    figures["numpy_batched_lapack_pairs_per_s"] = stack.shape[0] * stack.shape[1] / t_lapack
    figures["speedup_vs_batched_lapack"] = (
        figures["eigenvalues_pairs_per_s"] / figures["numpy_batched_lapack_pairs_per_s"]
    )

    # critical speeds
    many = random_batch(n_critical, seed=1)
    many_model = bikejax.linear_model(many)
    figures["critical_speeds_compile_s"] = compile_time(lambda: bikejax.critical_speeds(many_model))
    t = best_time(lambda: bikejax.critical_speeds(many_model))
    figures["critical_speeds_bikes_per_s"] = n_critical / t
    singles = [jax.tree.map(lambda x, i=i: float(x[i]), many) for i in range(n_bisect)]
    t_bisect = best_time(lambda: [numpy_critical_speeds(b) for b in singles], 1)
    figures["bisection_bikes_per_s"] = n_bisect / t_bisect
    figures["speedup_vs_bisection"] = figures["critical_speeds_bikes_per_s"] / figures["bisection_bikes_per_s"]
    exact = np.array([[float(x) for x in bikejax.critical_speeds(b)] for b in singles])
    bisected = np.array([numpy_critical_speeds(b) for b in singles])
    figures["critical_speeds_max_abs_diff_vs_bisection"] = float(np.nanmax(np.abs(exact - bisected)))
    report(figures, args.json)


if __name__ == "__main__":
    main()
