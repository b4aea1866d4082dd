"""Cost of the leaning rider's linear model against the plain bicycle's, in the same run.

    python benchmarks/leaning_rider.py [--quick] [--json FILE]

`state_space` at one speed of a batch of bicycles (the lower rear frame's mass varied by up
to 30 %), `jax.jit(jax.vmap(...))`: the rigid-rider bicycle (2 coordinates) against the same
bicycle with its upper body on the lean joint (3 coordinates, `LeaningRider`), compile time
and throughput after compilation, and the state matrices' eigenvalues (`jnp.linalg.eigvals`,
4x4 against 6x6). Ratios are leaning / rigid; a machine under load scales both alike. Then
the batch of lean stiffnesses alone, which leaves M the same for every member: under `vmap`
that path of `state_space`'s solves is much slower (about 20 000 against 460 000 bicycles/s
for a varied mass on a loaded 2-core machine), a batching cost of `jnp.linalg.solve` with an
unbatched matrix.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from _timing import best_time, compile_time, parser, report

import bikejax

UPPER = bikejax.LeaningRider(mass=50.0, x=0.3, z=-1.1, Ixx=1.5, Iyy=1.5, Izz=0.6, Ixz=0.3, axis_z=-0.95)


def measure(figures: dict, label: str, model, batch: jax.Array) -> None:
    """Compile time and throughput [bicycles/s] of the batched state matrices and their eigenvalues."""
    n = batch.shape[0]
    matrices = jax.jit(jax.vmap(model))
    eigen = jax.jit(jax.vmap(lambda x: jnp.linalg.eigvals(model(x))))
    figures[f"{label}_state_space_compile_s"] = compile_time(lambda: matrices(batch))
    figures[f"{label}_state_space_per_s"] = n / best_time(lambda: matrices(batch))
    figures[f"{label}_eigvals_compile_s"] = compile_time(lambda: eigen(batch))
    figures[f"{label}_eigvals_per_s"] = n / best_time(lambda: eigen(batch))


def main() -> None:
    args = parser(__doc__.splitlines()[0]).parse_args()
    n = 1_000 if args.quick else 100_000
    factor = jnp.asarray(np.linspace(1.0, 1.3, n))
    leaning = bikejax.split_rider(bikejax.benchmark(), UPPER)
    lower = leaning.base.mB

    def heavier(f):
        return leaning.replace(base=leaning.base.replace(mB=lower * f))

    def rigid_model(f):  # the same mass change, the upper body lumped into the rear frame
        return bikejax.state_space(bikejax.rigid_rider(heavier(f)), 5.0)[0]

    def leaning_model(f):
        return bikejax.state_space(heavier(f), 5.0)[0]

    def stiffness_model(f):
        return bikejax.state_space(leaning.replace(rider=leaning.rider.replace(stiffness=300.0 * (f - 1.0))), 5.0)[0]

    figures: dict[str, float | int | str] = {"machine": "2-core shared CPU, loaded", "batch": n}
    measure(figures, "rigid", rigid_model, factor)
    measure(figures, "leaning", leaning_model, factor)
    measure(figures, "stiffness_only", stiffness_model, factor)
    for what in ("state_space", "eigvals"):
        figures[f"{what}_compile_ratio"] = figures[f"leaning_{what}_compile_s"] / figures[f"rigid_{what}_compile_s"]
        figures[f"{what}_throughput_ratio"] = figures[f"leaning_{what}_per_s"] / figures[f"rigid_{what}_per_s"]
    report(figures, args.json)


if __name__ == "__main__":
    main()
