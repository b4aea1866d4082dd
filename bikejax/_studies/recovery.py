"""The basin of recovery: for every speed, the largest kick from which the nonlinear
bicycle returns to upright straight running.

The nonlinear counterpart of the stability map (Pappalardo et al. 2021, Section 3.3): the
linear self-stable band (weave speed < v < capsize speed) says that *small* perturbations
die out; the boundary here says how large one may be. Each speed's boundary is found by
batched k-section (bisection with `members` trial kicks per round): every round is one
`simulate_batch` over all speeds x members (chunked and sharded as every batch), compiled
once per (mode, chunk shape, t_final, dt) and reused across rounds and calls, with speeds
and kicks traced. The method and the criterion are in docs/recovery.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, Sharding
from jaxtyping import Array, ArrayLike

from .._core.checks import Mode, check_mode, fixed_steps, positive_integer, real_scalar
from .._core.precision import require_float64
from .._core.results import RESULTS
from .._core.trajectory import Trajectory
from .._linear.stability import eigenvalues
from .._parameters.benchmark import Benchmark
from .._parameters.multibody import Multibody, as_benchmark, as_multibody
from .._simulate.batch import simulate_batch
from .._simulate.solvers import RK4

__all__ = ["MAX_MEMBERS", "ROLL_RATE_KICK", "Recovery", "recovered", "recovery_boundary", "shortest_run"]

ROLL_RATE_KICK = (0.0, 0.0, 1.0, 0.0)  # (roll, steer, roll_rate, steer_rate) per unit kick
MAX_MEMBERS = 64  # trial kicks per speed and round (more narrow the bracket little faster, at a linear cost)
_SAMPLE_SPACING = 0.05  # [s] at most, between the samples the criterion reads
_CALLER = "recovery_boundary"


class Recovery(NamedTuple):
    """The basin of recovery at each speed (arrays of shape (n,), one entry per speed).

    A kick of magnitude k starts the run from `k * direction` (roll [rad], steer [rad],
    roll rate [rad/s], steer rate [rad/s]; Meijaard's signs). Fields: `speed` [m/s];
    `lower`, `upper` the final bracket: `lower` recovered (0 when no tested kick did),
    `upper` did not (inf when `kick_max` recovered); `boundary` the bracket's midpoint, or
    `lower` when `upper` is inf; `none_recover` (bool) `kick_min` did not recover: the
    later rounds then refine the bracket [0, kick_min] towards 0; `all_recover` (bool)
    `kick_max` recovered (the boundary is only known to exceed it); `direction` (4,).
    """

    speed: np.ndarray
    boundary: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    none_recover: np.ndarray
    all_recover: np.ndarray
    direction: np.ndarray

    def rows(self) -> list[dict[str, Any]]:
        """One dict per speed (for `write_csv` / `write_json`)."""
        names = ("speed", "boundary", "lower", "upper", "none_recover", "all_recover")
        columns = [np.asarray(getattr(self, name)) for name in names]
        return [
            {name: (bool(x) if column.dtype == bool else float(x)) for name, column, x in zip(names, columns, row)}
            for row in zip(*columns)
        ]


def recovered(run: Trajectory, *, decay: ArrayLike = 0.95) -> Array:
    """Whether a run returned to upright straight running (bool; batched runs element-wise).

    With the amplitude A(t) = max(|roll|, |steer|) of the samples, T = `run.t[-1]`, A_1
    its peak over t in [T/2, 3T/4) and A_2 over [3T/4, T]: recovered when the run neither
    fell nor failed (`run.status` ok) and A_2 <= `decay` * A_1 (still dying out at its
    end). Make T / 4 longer than half the weave period (0.9 s at most in the benchmark's
    self-stable band) and the samples dense (`recovery_boundary` keeps them <= 0.05 s
    apart). docs/recovery.md explains the choice.
    """
    amplitude = jnp.maximum(jnp.abs(run.roll), jnp.abs(run.steer))
    t_final = run.t[..., -1:]
    early = (run.t >= 0.5 * t_final) & (run.t < 0.75 * t_final)
    late = run.t >= 0.75 * t_final
    a1 = jnp.max(jnp.where(early, amplitude, -jnp.inf), axis=-1)
    a2 = jnp.max(jnp.where(late, amplitude, -jnp.inf), axis=-1)
    return (run.status == RESULTS.ok) & (a2 <= decay * a1)


def shortest_run(bike: Multibody | Benchmark, speeds: ArrayLike) -> tuple[float, float]:
    """(the shortest `t_final` [s] that `recovered` can judge at every speed, the speed [m/s]
    that sets it): a quarter of the run must be longer than half the weave period pi / w
    (w the weave's frequency in the linear model, `eigenvalues`), so that each window holds
    a peak, unless the weave grows faster (e-folding time 1 / sigma shorter than that
    half period: the growth then shows within a quarter). docs/recovery.md."""
    speeds = np.atleast_1d(np.asarray(speeds, dtype=float))
    weave = np.asarray(eigenvalues(as_benchmark(bike), speeds))[..., 0]
    half_period = np.where(np.abs(weave.imag) > 0, np.pi / np.where(weave.imag != 0, np.abs(weave.imag), 1.0), np.inf)
    growth = np.where(weave.real > 0, 1.0 / np.where(weave.real > 0, weave.real, 1.0), np.inf)
    needed = 4.0 * np.minimum(half_period, growth)
    needed = np.where(np.isfinite(needed), needed, 0.0)
    worst = int(np.argmax(needed))
    return float(needed[worst]), float(speeds[worst])


def _recovered_batch(
    mb: Multibody, speeds: np.ndarray, kicks: np.ndarray, direction: np.ndarray, *, fall_angle: float, decay: float,
    mode: Mode, t_final: float, dt: float, save_every: int, chunk_size: int | None, sharding: Sharding | Mesh | None,
) -> np.ndarray:  # fmt: skip
    """Recovered flags (bool, shape of `speeds`) of the runs from `kicks * direction`: the
    one place that runs a batch, by `simulate_batch`. Fixed-step RK4: the adaptive
    integrator was measured slower for these batches (docs/recovery.md); `recovered` reads
    the samples by their times, so either fits."""
    names = ("roll", "steer", "roll_rate", "steer_rate")
    start = {name: kicks.reshape(-1) * direction[i] for i, name in enumerate(names)}
    run = simulate_batch(
        mb, speeds.reshape(-1), t_final, solver=RK4(dt=dt, save_every=save_every), mode=mode, fall_angle=fall_angle,
        diagnostics=False, chunk_size=chunk_size, sharding=sharding, **start,
    )  # fmt: skip
    return np.asarray(recovered(run, decay=decay)).reshape(speeds.shape)


def _save_every(t_final: float, dt: float) -> int:
    """The largest step count between samples that divides t_final / dt and keeps them at
    most `_SAMPLE_SPACING` apart (the unused Trajectory fields are dead code under jit)."""
    n = round(t_final / dt)
    limit = max(1, math.floor(_SAMPLE_SPACING / dt + 1e-9))
    return max(k for k in range(1, min(n, limit) + 1) if n % k == 0)


def _members(lower: np.ndarray, upper: np.ndarray, m: int) -> np.ndarray:
    """(n, m) trial kicks strictly inside each bracket, evenly spaced; the lower end
    (kick_max) repeated where the upper end is still inf (nothing left to search)."""
    fractions = np.arange(1, m + 1) / (m + 1)
    span = np.where(np.isfinite(upper), upper - lower, 0.0)
    return lower[:, None] + span[:, None] * fractions[None, :]


def _narrow(lower, upper, kicks, recovered) -> tuple[np.ndarray, np.ndarray]:
    """The bracket below the first trial kick that did not recover (members ascending)."""
    n, m = kicks.shape
    failed = ~recovered
    first = np.where(failed.any(axis=1), failed.argmax(axis=1), m)  # m: all recovered
    rows = np.arange(n)
    new_upper = np.where(first < m, kicks[rows, np.minimum(first, m - 1)], upper)
    new_lower = np.where(first > 0, kicks[rows, np.maximum(first - 1, 0)], lower)
    return new_lower, new_upper


def _check(speeds, direction, kick_range, rounds, members, t_final, dt, fall_angle, decay, mode) -> None:
    c = _CALLER
    check_mode(c, mode)
    if speeds.ndim != 1 or speeds.size == 0 or not np.all(np.isfinite(speeds)) or np.any(speeds < 0):
        raise ValueError(f"{c}: speeds must be a non-empty 1-D array of finite speeds >= 0 m/s, got {speeds!r}")
    if direction.shape != (4,) or not np.all(np.isfinite(direction)) or not np.any(direction):
        raise ValueError(f"{c}: direction must be 4 finite numbers (roll, steer, roll_rate, steer_rate), not all 0, "
                         f"got {direction!r}")  # fmt: skip
    kick_min, kick_max = kick_range
    if not (math.isfinite(kick_min) and math.isfinite(kick_max) and 0 < kick_min < kick_max):
        raise ValueError(
            f"{c}: kick_range must be (kick_min, kick_max) with 0 < kick_min < kick_max, got {kick_range!r}"
        )
    positive_integer(c, "rounds", rounds)
    if positive_integer(c, "members", members, maximum=MAX_MEMBERS) < 2:
        raise ValueError(f"{c}: members must be at least 2, got {members!r}")
    real_scalar(c, "t_final", t_final, positive=True)
    real_scalar(c, "dt", dt, positive=True)
    if not 0 < fall_angle < math.pi / 2:
        raise ValueError(f"{c}: fall_angle must be in (0, pi/2), got {fall_angle!r}")
    if not 0 < decay <= 1:
        raise ValueError(f"{c}: decay must be in (0, 1], got {decay!r}")


def recovery_boundary(
    bike: Multibody | Benchmark,
    speeds: ArrayLike,
    *,
    direction: ArrayLike | tuple[float, ...] = ROLL_RATE_KICK,
    kick_range: tuple[float, float] = (0.01, 5.0),
    rounds: int = 8,
    members: int = 3,
    mode: Mode = "driven",
    t_final: float = 10.0,
    dt: float = 0.01,
    fall_angle: float = math.pi / 3,
    decay: float = 0.95,
    progress: Callable[[int, int], None] | None = None,
    chunk_size: int | None = 1024,
    sharding: Sharding | Mesh | None = None,
) -> Recovery:
    """The largest kick at each speed from which the nonlinear bicycle recovers.

    **Arguments:**

    - `bike`: one `Multibody` or `Benchmark` (converted by `to_multibody`).
    - `speeds` [m/s]: 1-D; each run starts upright and straight at that speed.
    - `direction`: (roll [rad], steer [rad], roll_rate [rad/s], steer_rate [rad/s]) per
      unit kick; default a pure roll-rate kick, so kicks are in rad/s.
    - `kick_range`: (kick_min, kick_max), the first round's grid of `members` kicks.
    - `rounds`: rounds of k-section (the first is the grid); each later round tries
      `members` kicks evenly inside every bracket, narrowing it (members + 1)-fold.
    - `mode`: "driven" or "coast" (as `simulate`).
    - `t_final`, `dt` [s]: each run, fixed-step RK4 (`simulate`); `t_final / dt` whole,
      and a quarter of the run longer than half the weave period at every speed, unless
      the weave grows faster (`shortest_run`; a shorter run is refused: its verdict would
      read a fraction of a swing).
    - `fall_angle` [rad]: a run whose |roll| passes it has fallen.
    - `decay`: a run recovers when it neither fell nor failed (`RESULTS.ok`) and its peak
      max(|roll|, |steer|) over the last quarter of the run is at most `decay` times the
      peak over the quarter before (`recovered`).
    - `progress`: called as `progress(done, rounds)` after each round.
    - `chunk_size`, `sharding`: as `simulate_batch` (each round is one).

    **Returns:** a `Recovery`. The bracket keeps the last recovered kick below the first
    one that did not (if recovery is not monotone in the kick, the lowest transition
    seen); more rounds only narrow it, nested. Costs `len(speeds) * members * rounds`
    runs in `rounds` batches of one compiled program. `members` is at most `MAX_MEMBERS`.
    """
    require_float64(_CALLER)
    speeds = np.asarray(speeds, dtype=float)
    direction = np.asarray(direction, dtype=float)
    kick_range = (float(kick_range[0]), float(kick_range[1]))
    _check(speeds, direction, kick_range, rounds, members, t_final, dt, float(fall_angle), float(decay), mode)
    mb = as_multibody(bike)
    if any(np.ndim(leaf) for leaf in jax.tree.leaves(mb)):
        raise ValueError(f"{_CALLER}: bike must be one bicycle (no batched parameters)")
    t_final, dt = float(t_final), float(dt)
    needed, at = shortest_run(mb, speeds)
    if not t_final > needed:
        raise ValueError(
            f"{_CALLER}: t_final must be > {needed:.3g} s (a quarter of the run longer than half the weave period, or "
            f"than its e-folding time where it grows faster, at {at:g} m/s: docs/recovery.md), got {t_final!r}"
        )
    fixed_steps(_CALLER, t_final, dt, 1, 10**9)
    options: dict[str, Any] = dict(
        fall_angle=float(fall_angle), decay=float(decay), mode=mode, t_final=t_final, dt=dt,
        save_every=_save_every(t_final, dt), chunk_size=chunk_size, sharding=sharding,
    )  # fmt: skip
    n = speeds.size
    grid_speeds = np.repeat(speeds[:, None], members, axis=1)
    kicks = np.broadcast_to(np.linspace(*kick_range, members), (n, members))
    lower, upper = np.zeros(n), np.full(n, np.inf)  # a zero kick stays upright
    for k in range(rounds):
        if k:
            kicks = _members(lower, upper, members)
        recovered = _recovered_batch(mb, grid_speeds, np.asarray(kicks), direction, **options)
        if k == 0:
            none_recover, all_recover = ~recovered[:, 0], np.asarray(recovered.all(axis=1))
        lower, upper = _narrow(lower, upper, kicks, recovered)
        if progress is not None:
            progress(k + 1, rounds)
    boundary = np.where(np.isfinite(upper), 0.5 * (lower + upper), lower)
    return Recovery(
        speed=speeds, boundary=boundary, lower=lower, upper=upper, none_recover=none_recover,
        all_recover=all_recover, direction=direction,
    )  # fmt: skip
