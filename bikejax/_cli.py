"""The `bikejax` command line.

    bikejax stability --bike benchmark --plot map.png --json eigenvalues.json

Every subcommand prints its main figures and writes files on request. Errors are one
line on standard error, `bikejax: error: ...`, with exit status 2.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import jax
import numpy as np

from ._core.precision import Float64Error, require_float64
from ._linear.stability import critical_speeds, eigenvalues
from ._parameters.benchmark import Benchmark, benchmark, riderless
from ._parameters.io import load

BUILTIN_BIKES: dict[str, Callable[[], Benchmark]] = {"benchmark": benchmark, "riderless": riderless}


class CommandError(Exception):
    """A user error reported as one line with exit status 2."""


def bike_from_argument(text: str) -> Benchmark:
    """A built-in bicycle by name, or a BicycleParameters file by path."""
    if text in BUILTIN_BIKES:
        return BUILTIN_BIKES[text]()
    path = Path(text)
    if not path.exists():
        raise CommandError(f"--bike: {text!r} is neither {' nor '.join(BUILTIN_BIKES)} nor an existing file")
    try:
        return load(path, strict=False)
    except (OSError, ValueError) as error:
        raise CommandError(f"--bike: {error}") from error


MAX_SPEED = 1e6  # [m/s] the closed-form roots are checked against numpy's eig to 1e-11 up to here
MAX_SPEEDS = 10_000_000  # --speeds count: with --csv, streamed chunk by chunk
MAX_HELD_SPEEDS = 100_000  # with --json or --plot, where every eigenvalue is held in memory
MAX_RECOVERY_SPEEDS = 10_000  # --speeds count of `recovery`: speeds x --members runs per bisection round
SPEED_CHUNK = 65_536  # speeds per compiled eigenvalue call (one shape, bounded memory)
MAX_KAPPA = 10_001  # --kappa count: 28 parameters x count variants, built in memory


class Grid(NamedTuple):
    """An evenly spaced grid `np.linspace(start, stop, count)`, made a chunk at a time."""

    start: float
    stop: float
    count: int

    def values(self, begin: int = 0, end: int | None = None) -> np.ndarray:
        """`np.linspace(start, stop, count)[begin:end]`, bit for bit, without the rest."""
        end = self.count if end is None else min(end, self.count)
        step = (self.stop - self.start) / (self.count - 1)
        values = np.arange(begin, end) * step + self.start
        if end == self.count and end > begin:
            values[-1] = self.stop
        return values

    def chunks(self, size: int) -> Iterator[np.ndarray]:
        for begin in range(0, self.count, size):
            yield self.values(begin, begin + size)


def parse_grid(text: str, option: str, example: str, *, max_count: int) -> Grid:
    """'start:stop:count' -> a `Grid` of at least 2 and at most `max_count` finite values."""
    try:
        start, stop, count_text = text.split(":")
        start, stop, count = float(start), float(stop), float(count_text)
        if not count.is_integer():
            raise ValueError
        count = int(count)
    except (ValueError, OverflowError):
        raise CommandError(f"{option}: expected start:stop:count such as {example}, got {text!r}") from None
    if not (np.isfinite(start) and np.isfinite(stop)):
        raise CommandError(f"{option}: start and stop must be finite, got {text!r}")
    if count < 2:
        raise CommandError(f"{option}: need a count of at least 2, got {text!r}")
    if count > max_count:
        raise CommandError(f"{option}: at most {max_count} values, got a count of {count}")
    return Grid(start, stop, count)


def speed_grid(text: str) -> Grid:
    """--speeds 'start:stop:count' [m/s]; |v| <= MAX_SPEED, negative speeds ride backwards."""
    grid = parse_grid(text, "--speeds", "0:10:201", max_count=MAX_SPEEDS)
    if max(abs(grid.start), abs(grid.stop)) > MAX_SPEED:
        raise CommandError(
            f"--speeds: speeds must lie within +-{MAX_SPEED:g} m/s (float64 loses the eigenvalues beyond), got {text!r}"
        )
    return grid


def kappa_grid(text: str) -> np.ndarray:
    """--kappa 'start:stop:count': scale factors, finite and > 0."""
    grid = parse_grid(text, "--kappa", "0.5:1.5:101", max_count=MAX_KAPPA)
    if min(grid.start, grid.stop) <= 0:
        raise CommandError(f"--kappa: scale factors must be > 0 (kappa multiplies each parameter), got {text!r}")
    return grid.values()


def positive_integer(option: str, value: int) -> int:
    if value < 1:
        raise CommandError(f"{option}: must be a positive integer, got {value}")
    return value


def finite(option: str, value: float, *, positive: bool = False) -> float:
    if not np.isfinite(value) or (positive and value <= 0):
        raise CommandError(f"{option}: must be a finite {'positive ' if positive else ''}number, got {value}")
    return value


MODE_COLUMNS = ["weave_1", "weave_2", "capsize", "castor"]  # the columns of `MODES`, weave numbered


def grid_eigenvalues(bike: Benchmark, grid: Grid) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """(speeds, eigenvalues) chunk by chunk: one compiled shape, memory bounded by SPEED_CHUNK."""
    size = min(grid.count, SPEED_CHUNK)
    for speeds in grid.chunks(size):
        padded = np.pad(speeds, (0, size - speeds.size), mode="edge")
        eigs = np.asarray(eigenvalues(bike, padded))[: speeds.size]
        if not np.all(np.isfinite(eigs)):
            bad = speeds[~np.all(np.isfinite(eigs), axis=1)]
            raise CommandError(f"--speeds: the eigenvalues are not finite at v = {bad[0]:g} m/s")
        yield speeds, eigs


def _stability(args: argparse.Namespace) -> None:
    bike = bike_from_argument(args.bike)
    grid = speed_grid(args.speeds)
    if (args.json or args.plot) and grid.count > MAX_HELD_SPEEDS:
        raise CommandError(
            f"--speeds: {grid.count} speeds are too many for --json or --plot (held in memory); "
            f"use at most {MAX_HELD_SPEEDS}, or --csv, which streams"
        )
    args.size = f"eigenvalues at {grid.count} speeds (--speeds)"
    weave, capsize = (float(x) for x in critical_speeds(bike))
    print(f"bicycle        {args.bike}")
    print(
        f"weave speed    {weave:.12g} m/s"
        if np.isfinite(weave)
        else "weave speed    none (the weave never turns stable)"
    )
    if np.isfinite(capsize):
        print(f"capsize speed  {capsize:.12g} m/s")
    else:
        print("capsize speed  none (capsize never turns unstable above the weave speed)")
    if np.isfinite(weave) and np.isfinite(capsize):
        print(f"self-stable    {weave:.4f} < v < {capsize:.4f} m/s")
    columns = MODE_COLUMNS
    if args.json:
        parts = list(grid_eigenvalues(bike, grid))
        speeds, eigs = np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
        payload = {
            "bike": args.bike,
            "parameters": {k: float(v) for k, v in bike.to_dict().items()},
            "critical_speeds": {"weave": _json_number(weave), "capsize": _json_number(capsize)},
            "modes": columns,
            "speeds": speeds.tolist(),
            "eigenvalues": {
                c: {"real": eigs[:, i].real.tolist(), "imag": eigs[:, i].imag.tolist()} for i, c in enumerate(columns)
            },
        }
        Path(args.json).write_text(json.dumps(payload, indent=1))
        print(f"wrote {args.json}")
    if args.csv:
        try:
            with open(args.csv, "w", newline="") as handle:
                writer = csv.writer(handle)
                writer.writerow(["speed"] + [f"{c}_{part}" for c in columns for part in ("real", "imag")])
                for speeds, eigs in grid_eigenvalues(bike, grid):
                    table = np.empty((speeds.size, 9))
                    table[:, 0], table[:, 1::2], table[:, 2::2] = speeds, eigs.real, eigs.imag
                    writer.writerows([repr(x) for x in row] for row in table.tolist())
        except BaseException:
            Path(args.csv).unlink(missing_ok=True)  # no partial file
            raise
        print(f"wrote {args.csv}")
    if args.plot:
        save_plot(lambda: _stability_plot(bike, grid.values(), args.bike), args.plot)


def _json_number(x: float) -> float | None:
    return x if np.isfinite(x) else None


def _stability_plot(bike: Benchmark, speeds: np.ndarray, name: str) -> Any:
    from .plot import stability_map

    fig, _ = stability_map(bike, speeds, title=f"Stability map: {name}")
    return fig


def save_plot(make_figure: Callable[[], Any], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = make_figure()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    print(f"wrote {path}")


def _optimize(args: argparse.Namespace) -> None:
    import optax

    from ._handling.quality import handling_bounds
    from ._parameters.io import save
    from ._studies.design import named_objective, optimize

    bike = bike_from_argument(args.bike)
    finite("--learning-rate", args.learning_rate, positive=True)
    for option in ("--speed", "--frequency", "--target"):
        finite(option, getattr(args, option[2:]))
    if args.steps < 0 or args.every < 0:
        raise CommandError(f"--steps, --every: must be >= 0, got {args.steps}, {args.every}")
    free = [name.strip() for name in args.free.split(",") if name.strip()]
    bounds: dict[str, tuple[float, float]] = {}
    for item in filter(None, (text.strip() for text in ",".join(args.bounds).split(","))):
        name, sep, interval = item.partition("=")
        lo, colon, hi = interval.partition(":")
        try:
            if not (sep and colon) or np.isnan(float(lo)) or np.isnan(float(hi)):
                raise ValueError
            bounds[name.strip()] = (float(lo), float(hi))
        except ValueError:
            raise CommandError(f"--bounds: expected name=lo:hi such as c=0.02:0.15, got {item!r}") from None
    objective, maximize = named_objective(
        args.objective, speed=args.speed, frequency=args.frequency, target=args.target
    )
    if args.sense:
        maximize = args.sense == "max"
    if args.objective.startswith("handling"):  # the published bounds where none are given
        bounds = handling_bounds(bike, tuple(free)) | bounds
    result = optimize(
        bike, objective, free, bounds=bounds, constraints=args.constraint, steps=args.steps,
        optimizer=optax.adam(args.learning_rate), maximize=maximize,
    )  # fmt: skip
    history = result.history
    print(f"bicycle    {args.bike}")
    print(f"objective  {args.objective} ({'maximize' if maximize else 'minimize'})")
    print(f"{'step':>6}  {'objective':>14}  " + "  ".join(f"{name:>12}" for name in free))
    every = args.every or max(1, result.steps // 10)
    shown = sorted({*range(0, result.steps + 1, every), result.steps})
    for k in shown:
        row = "  ".join(f"{history.parameters[name][k]:12.6g}" for name in free)
        print(f"{k:6d}  {history.objective[k]:14.8g}  {row}")
    print(f"status     {result.status} after {result.steps} steps, gradient norm {result.grad_norm:.3g}")
    if result.status == "non_finite":
        raise CommandError(
            f"--objective {args.objective}: turned {result.value} at step {result.steps}; {args.output} not written"
        )
    for label, b in (("before", bike), ("after", result.bike)):
        weave, capsize = (float(x) for x in critical_speeds(b))
        print(f"{label:<6}     weave {weave:.6g} m/s, capsize {capsize:.6g} m/s")
    save(result.bike, args.output, description=f"bikejax optimize --objective {args.objective} --free {args.free}")
    print(f"wrote {args.output}")


def _influence(args: argparse.Namespace) -> None:
    from ._parameters.multibody import to_multibody
    from ._studies.influence import elasticities, influence_index, rank_correlation
    from ._studies.tables import write_csv, write_json
    from .pappalardo2021 import TABLE7, TABLE7_CLASSES

    kappa = kappa_grid(args.kappa)
    positive_integer("--chunk", args.chunk)
    mb = to_multibody(bike_from_argument(args.bike))
    n_variants = len(TABLE7) * kappa.size
    args.size = f"{n_variants} variants (--kappa count {kappa.size}) in chunks of {args.chunk} (--chunk)"
    from tqdm import tqdm

    bar = tqdm(total=n_variants, unit="variant", file=sys.stderr)

    def progress(done: int, total: int) -> None:
        bar.update(done - bar.n)

    with bar:
        result = influence_index(mb, kappa=kappa, chunk_size=args.chunk, progress=progress)
    local = elasticities(mb)
    print(f"bicycle  {args.bike}   kappa {kappa[0]:g} ... {kappa[-1]:g} ({kappa.size} values)")
    print(f"{'parameter':<10} {'s_e':>7} {'class':<7} {'paper':>7} {'paper class':<10} {'elasticity':>11}")
    for row in result.rows():
        e = local.elasticity[local.names.index(row["name"])]
        print(
            f"{row['name']:<10} {row['index']:7.4f} {row['class']:<7} {row['paper_index']:7.4f} "
            f"{row['paper_class']:<10} {e:11.4f}"
        )
    for row in result.rows():
        if row["reason"]:
            print(f"{row['name']:<10} index NaN: {row['reason']}")
    ours = [n for _, n in sorted(zip(-result.index, result.names))[:6]]
    paper = sorted(TABLE7, key=lambda n: -TABLE7[n])[:6]
    print(f"top 6    {' '.join(ours)} (paper: {' '.join(paper)}; {len(set(ours) & set(paper))} shared)")
    agree = sum(c == TABLE7_CLASSES[n] for n, c in zip(result.names, result.classes))
    rho = rank_correlation(result.index, [TABLE7[n] for n in result.names])
    print(f"Spearman rank correlation with Pappalardo et al.'s Table 7: {rho:.3f}; classes agree for {agree}/28")
    if args.json:
        write_json(result, args.json)
        print(f"wrote {args.json}")
    if args.csv:
        write_csv(result, args.csv)
        print(f"wrote {args.csv}")
    if args.plot:
        from .plot import influence_bars

        save_plot(lambda: influence_bars(result)[0], args.plot)


def _simulate(args: argparse.Namespace) -> None:
    """`bikejax simulate`: a nonlinear run beside the linear model from the same perturbation."""
    from ._core.results import RESULTS
    from ._linear.simulate import simulate_linear
    from ._simulate.integrate import simulate
    from ._simulate.solvers import DEFAULT_MAX_STEPS, RK4

    bike = bike_from_argument(args.bike)
    positive_integer("--save-every", args.save_every)
    if args.dt > 0 and args.t_final / args.dt > DEFAULT_MAX_STEPS:  # else simulate names the bad --dt
        raise CommandError(
            f"--t-final: {args.t_final:g} s at --dt {args.dt:g} s is {args.t_final / args.dt:.4g} steps, more than "
            f"{DEFAULT_MAX_STEPS}; shorten --t-final or take a larger --dt"
        )
    common = dict(roll=args.roll, steer=args.steer, roll_rate=args.roll_rate, steer_rate=args.steer_rate)
    torques = dict(roll_torque=args.roll_torque or None, steer_torque=args.steer_torque or None)
    solver = RK4(dt=args.dt, save_every=args.save_every)
    run = simulate(bike, args.speed, args.t_final, solver=solver, mode=args.mode, **common, **torques)
    linear = simulate_linear(bike, args.speed, args.t_final, args.dt, save_every=args.save_every, **common, **torques)
    status = RESULTS(int(run.status))
    t, roll, steer = (np.asarray(x) for x in (run.t, run.roll, run.steer))
    print(f"bicycle             {args.bike}")
    if status == RESULTS.ok:
        print(f"mode                {args.mode}, v = {args.speed:g} m/s, {len(t) - 1} saved steps to t = {t[-1]:g} s")
        print(f"status              {status.name}")
    else:
        stop = float(run.event_time)
        print(
            f"mode                {args.mode}, v = {args.speed:g} m/s, stopped at t = {stop:.4g} of {args.t_final:g} s"
        )
        print(f"status              {status.name} at t = {stop:.4g} s: {status.message}")
    print(f"max |roll|          {np.max(np.abs(roll)):.6g} rad (linear {np.max(np.abs(np.asarray(linear.roll))):.6g})")
    print(
        f"max |steer|         {np.max(np.abs(steer)):.6g} rad (linear {np.max(np.abs(np.asarray(linear.steer))):.6g})"
    )
    print(f"final roll, steer   {roll[-1]:.6g}, {steer[-1]:.6g} rad; heading {float(run.heading[-1]):.6g} rad")
    print(f"final speed         {float(run.speed[-1]):.9g} m/s")
    print(f"max residual        {float(np.max(np.asarray(run.constraint_residual))):.3g}")
    energy = np.asarray(run.energy)
    print(f"energy drift        {float(np.max(np.abs(energy - energy[0])) / abs(energy[0])):.3g} (relative)")
    if args.csv:
        names = ["t", "roll", "steer", "roll_rate", "steer_rate", "speed", "heading"]
        columns = [np.asarray(getattr(run, n)) for n in names]
        rear, front = np.asarray(run.rear_contact), np.asarray(run.front_contact)
        extra = {"rear_x": rear[:, 0], "rear_y": rear[:, 1], "front_x": front[:, 0], "front_y": front[:, 1]}
        extra |= {"constraint_residual": np.asarray(run.constraint_residual), "energy": energy}
        extra |= {"linear_roll": np.asarray(linear.roll), "linear_steer": np.asarray(linear.steer)}
        with open(args.csv, "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(names + list(extra))
            for row in zip(*columns, *extra.values()):
                writer.writerow([repr(float(x)) for x in row])
        print(f"wrote {args.csv}")
    if args.plot:
        save_plot(lambda: _simulate_plot(run, linear, args), args.plot)


def _simulate_plot(run: Any, linear: Any, args: argparse.Namespace) -> Any:
    import matplotlib.pyplot as plt

    from .plot.simulate import ground_track, roll_steer_history

    fig = plt.figure(figsize=(11.0, 5.5), layout="constrained")
    grid = fig.add_gridspec(2, 2, width_ratios=(1.6, 1.0))
    axes = (fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[1, 0]))
    axes[1].sharex(axes[0])
    roll_steer_history(run, linear, axes=axes, title=f"{args.bike}, v = {args.speed:g} m/s, {args.mode}")
    ground_track(run, linear, labels=("nonlinear", "linear"), ax=fig.add_subplot(grid[:, 1]), title="ground track")
    return fig


def _recovery(args: argparse.Namespace) -> None:
    """`bikejax recovery`: the largest roll-rate kick that recovers, per speed."""
    from tqdm import tqdm

    from ._studies.recovery import recovery_boundary
    from ._studies.tables import write_csv, write_json

    bike = bike_from_argument(args.bike)
    speeds = speed_grid(args.speeds)
    if speeds.count > MAX_RECOVERY_SPEEDS:
        raise CommandError(
            f"--speeds: at most {MAX_RECOVERY_SPEEDS} speeds for recovery (each a batch of nonlinear runs), "
            f"got {speeds.count}"
        )
    with tqdm(total=args.rounds, desc="bisection rounds", unit="round", file=sys.stderr) as bar:
        result = recovery_boundary(
            bike, speeds.values(), kick_range=(args.kick_min, args.kick_max), rounds=args.rounds,
            members=args.members, mode=args.mode, t_final=args.t_final, dt=args.dt,
            progress=lambda done, _: bar.update(done - bar.n),
        )  # fmt: skip
    print(f"bicycle  {args.bike}   mode {args.mode}   roll-rate kicks {args.kick_min:g} ... {args.kick_max:g} rad/s")
    print(f"{'speed':>7} {'boundary':>10} {'lower':>10} {'upper':>10}  note")
    for row in result.rows():
        note = "largest kick recovered" if row["all_recover"] else ""
        note = "smallest kick did not recover" if row["none_recover"] else note
        print(f"{row['speed']:7.3f} {row['boundary']:10.4g} {row['lower']:10.4g} {row['upper']:10.4g}  {note}")
    for path, write in ((args.json, write_json), (args.csv, write_csv)):
        if path:
            write(result, path)
            print(f"wrote {path}")
    if args.plot:
        from .plot.recovery import recovery_map

        title = f"Basin of recovery: {args.bike}, {args.mode}"
        save_plot(lambda: recovery_map(bike, result, title=title)[0], args.plot)


def _turns(args: argparse.Namespace) -> None:
    """`bikejax turns`: the region of stable steady turns at constant steer torque."""
    from ._turns.region import region_summary, turn_region

    bike = bike_from_argument(args.bike)
    roll = None
    if args.roll is not None:
        finite("--roll", args.roll)
        if abs(args.roll) >= 90:
            raise CommandError(f"--roll: must lie within +-90 degrees, got {args.roll:g}")
        roll = np.radians(args.roll)
    summary, rows = region_summary(turn_region(bike, args.mode), roll)
    print(f"bicycle  {args.bike} ({args.mode})")
    for key, value in summary.items():
        print(f"{key:<24} {value:.6g}")
    if args.json:
        payload = {"bike": args.bike, "mode": args.mode, **{k: _json_number(v) for k, v in summary.items()}}
        Path(args.json).write_text(json.dumps(payload | {"curves": rows}, indent=1))
        print(f"wrote {args.json}")
    if args.csv:
        with open(args.csv, "w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        print(f"wrote {args.csv}")
    if args.plot:
        from .plot.turns import turn_region_map

        save_plot(lambda: turn_region_map(bike, [args.bike], mode=args.mode)[0], args.plot)


def _add_bike_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bike", default="benchmark", help="benchmark, riderless or PATH (default: benchmark)")


def _handling(args: argparse.Namespace) -> None:
    from ._handling.quality import handling_quality

    bike = bike_from_argument(args.bike)
    quality = handling_quality(bike, args.speed)
    g = quality.gains
    print(f"bicycle          {args.bike}")
    print(f"speed            {args.speed:g} m/s")
    print(
        f"inner gains      k_delta {float(g.k_delta):.10g} N m/rad, k_phidot {float(g.k_phidot):.10g} s "
        f"(poles placed at {float(g.w_delta):.6g}, {float(g.w_phidot):.6g} rad/s)"
    )
    print(f"outer gains      k_phi {float(g.k_phi):.6g} 1/s, k_psi {float(g.k_psi):.6g}, k_y {float(g.k_y):.6g} rad/m")
    print(f"admissible sets  {int(g.count)} (the least peak is chosen)")
    print(f"peak HQM         {float(quality.peak):.6g} at {float(quality.peak_frequency):.6g} rad/s")
    print(f"handling level   {int(quality.level)}")
    largest = float(np.max(np.real(np.asarray(quality.eigenvalues))))
    print(f"closed loop      {'stable' if bool(quality.stable) else 'UNSTABLE'}, largest real part {largest:.4g} 1/s")
    if args.json:
        eig = np.asarray(quality.eigenvalues)
        payload = {
            "bike": args.bike,
            "speed": args.speed,
            "gains": {name: float(getattr(g, name)) for name in ("k_delta", "k_phidot", "k_phi", "k_psi", "k_y")},
            "pole_frequencies": {"w_delta": float(g.w_delta), "w_phidot": float(g.w_phidot)},
            "peak_hqm": float(quality.peak),
            "peak_frequency": float(quality.peak_frequency),
            "level": int(quality.level),
            "stable": bool(quality.stable),
            "eigenvalues": {"real": eig.real.tolist(), "imag": eig.imag.tolist()},
            "omega": np.asarray(quality.omega).tolist(),
            "hqm": np.asarray(quality.hqm).tolist(),
        }
        Path(args.json).write_text(json.dumps(payload, indent=1))
        print(f"wrote {args.json}")
    if args.plot:
        from .plot.handling import hqm_curve

        save_plot(lambda: hqm_curve({args.bike: bike}, args.speed)[0], args.plot)


def _add_handling_parser(commands) -> None:
    """Add the `handling` subcommand to the subparsers `commands`."""
    parser = commands.add_parser(
        "handling",
        help="rider model gains, peak handling quality metric and handling level",
        description="The gains of the compensatory rider model (Hess, Moore and Hubbard 2012; pole placement "
        "and crossover rules of Moore, Hubbard and Hess 2016) at a speed, the peak of the handling quality "
        "metric over frequency and its level (1 below 5, 2 to 8, 3 above), and the closed loop's stability.",
    )
    _add_bike_argument(parser)
    parser.add_argument("--speed", type=float, default=5.0, help="forward speed in m/s (default: 5)")
    parser.add_argument("--plot", metavar="FILE", help="write the HQM against frequency (PNG, PDF, SVG)")
    parser.add_argument("--json", metavar="FILE", help="write gains, peak, eigenvalues and the HQM curve as JSON")
    parser.set_defaults(run=_handling)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bikejax",
        description="Dynamics of the Whipple-Carvallo bicycle: linear stability, critical speeds, plots.",
        epilog="Bicycles: 'benchmark' (Meijaard et al. 2007), 'riderless' (Kooijman et al. 2008), or the path "
        "of a BicycleParameters <Name>Benchmark.txt or YAML parameter set. Units SI, angles in rad.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    stability = commands.add_parser(
        "stability",
        help="eigenvalues against speed, weave and capsize speeds, stability map",
        description="Print the weave and capsize speeds of a bicycle (exact roots of the characteristic "
        "polynomial) and write its eigenvalues against speed, columns by mode (weave, weave, capsize, castor).",
    )
    _add_bike_argument(stability)
    stability.add_argument(
        "--speeds",
        default="0:10:201",
        help="speed grid start:stop:count in m/s (default: 0:10:201); negative speeds ride backwards: "
        "--speeds=-10:0:101",
    )
    stability.add_argument("--plot", metavar="FILE", help="write the stability map (PNG, PDF, SVG by extension)")
    output = stability.add_mutually_exclusive_group()
    output.add_argument("--json", metavar="FILE", help="write critical speeds and eigenvalues as JSON")
    output.add_argument("--csv", metavar="FILE", help="write eigenvalues as CSV, one row per speed")
    stability.set_defaults(run=_stability)
    from ._studies.design import CONSTRAINTS, OBJECTIVES

    optimize = commands.add_parser(
        "optimize",
        help="gradient-based design: optimize chosen parameters for an objective",
        description="Optimize the free parameters of a bicycle for an objective with optax (Adam on a bounded "
        "reparameterization; every iterate a valid bicycle), print the path and write the optimized bicycle "
        "as a BicycleParameters file. Objectives: " + "; ".join(f"{name}: {text}" for name, text in OBJECTIVES.items()),
    )
    _add_bike_argument(optimize)
    optimize.add_argument("--objective", required=True, choices=list(OBJECTIVES), help="what to optimize")
    optimize.add_argument("--free", required=True, help="comma-separated parameter names, e.g. c,IFyy")
    optimize.add_argument(
        "--bounds", action="append", default=[], metavar="NAME=LO:HI[,...]", help="bounds, e.g. c=0.02:0.15"
    )
    optimize.add_argument(
        "--constraint", action="append", default=[], choices=list(CONSTRAINTS), help="hold a quantity fixed"
    )
    optimize.add_argument("--steps", type=int, default=200, help="optimizer steps (default: 200)")
    optimize.add_argument("--learning-rate", type=float, default=0.05, help="Adam learning rate (default: 0.05)")
    optimize.add_argument(
        "--speed", type=float, default=5.0, help="m/s, for weave-damping, roll-gain, handling (default: 5)"
    )
    optimize.add_argument("--frequency", type=float, default=0.0, help="rad/s, for roll-gain (default: 0, static)")
    optimize.add_argument("--target", type=float, default=3.0, help="m/s, for weave-speed (default: 3)")
    optimize.add_argument("--sense", choices=("min", "max"), help="override the objective's default sense")
    optimize.add_argument("--every", type=int, default=0, help="print every N-th step (default: about 10 rows)")
    optimize.add_argument(
        "--output", default="OptimizedBenchmark.txt", metavar="FILE", help="where to write the optimized bicycle"
    )
    optimize.set_defaults(run=_optimize)
    influence = commands.add_parser(
        "influence",
        help="stability influence index of 28 parameters (Pappalardo et al. 2021, Table 7)",
        description="Scale each of Pappalardo et al.'s 28 multibody parameters by every kappa, compute the weave and "
        "capsize speeds of all variants in batched calls, and print the stability influence index "
        "s_e = 1 - min(v_c - v_w) / max(v_c - v_w) beside Pappalardo et al.'s Table 7, with local elasticities.",
    )
    _add_bike_argument(influence)
    influence.add_argument(
        "--kappa", default="0.5:1.5:101", help="scale factors start:stop:count (default: 0.5:1.5:101)"
    )
    influence.add_argument("--chunk", type=int, default=1024, help="variants per batched call (default: 1024)")
    influence.add_argument("--plot", metavar="FILE", help="write the influence bar chart (PNG, PDF, SVG)")
    influence.add_argument("--json", metavar="FILE", help="write the indices and critical-speed curves as JSON")
    influence.add_argument("--csv", metavar="FILE", help="write the indices as CSV, one row per parameter")
    influence.set_defaults(run=_influence)
    simulate = commands.add_parser(
        "simulate",
        help="nonlinear multibody run from a perturbed straight run, beside the linear model",
        description="Integrate the nonlinear multibody bicycle (RK4 with projection onto the constraints) from "
        "upright straight running at --speed with the given perturbation, and the linear benchmark model from "
        "the same perturbation (Pappalardo et al. 2021, Section 3.3, Figures 5-8).",
    )
    _add_bike_argument(simulate)
    simulate.add_argument("--speed", type=float, default=5.0, help="forward speed in m/s (default: 5)")
    simulate.add_argument("--t-final", type=float, default=5.0, help="duration in s (default: 5)")
    simulate.add_argument("--dt", type=float, default=1e-3, help="time step in s (default: 0.001)")
    simulate.add_argument("--roll", type=float, default=0.0, help="initial roll angle in rad (default: 0)")
    simulate.add_argument("--steer", type=float, default=0.0, help="initial steer angle in rad (default: 0)")
    simulate.add_argument("--roll-rate", type=float, default=0.0, help="initial roll rate in rad/s (default: 0)")
    simulate.add_argument("--steer-rate", type=float, default=0.0, help="initial steer rate in rad/s (default: 0)")
    simulate.add_argument("--roll-torque", type=float, default=0.0, help="constant roll torque in N m (default: 0)")
    simulate.add_argument("--steer-torque", type=float, default=0.0, help="constant steer torque in N m (default: 0)")
    simulate.add_argument(
        "--mode", choices=("driven", "coast"), default="driven",
        help="driven: rear-wheel spin rate held; coast: free (default: driven)",
    )  # fmt: skip
    simulate.add_argument("--save-every", type=int, default=10, help="keep every N-th step (default: 10)")
    simulate.add_argument("--plot", metavar="FILE", help="write roll, steer and the ground track (PNG, PDF, SVG)")
    simulate.add_argument("--csv", metavar="FILE", help="write the saved samples as CSV")
    simulate.set_defaults(run=_simulate)
    recovery = commands.add_parser(
        "recovery",
        help="the largest roll-rate kick from which the nonlinear bicycle recovers, per speed",
        description="Find, at every speed, the largest initial roll rate from which the nonlinear multibody "
        "bicycle returns to upright straight running (batched bisection; see docs/recovery.md).",
    )
    _add_bike_argument(recovery)
    recovery.add_argument("--speeds", default="1:10:19", help="speed grid start:stop:count in m/s (default: 1:10:19)")
    recovery.add_argument("--mode", choices=("driven", "coast"), default="driven", help="(default: driven)")
    recovery.add_argument("--kick-min", type=float, default=0.01, help="smallest kick in rad/s (default: 0.01)")
    recovery.add_argument("--kick-max", type=float, default=5.0, help="largest kick in rad/s (default: 5)")
    recovery.add_argument("--rounds", type=int, default=6, help="bisection rounds (default: 6)")
    recovery.add_argument("--members", type=int, default=3, help="trial kicks per speed and round (default: 3)")
    recovery.add_argument("--t-final", type=float, default=10.0, help="duration of each run in s (default: 10)")
    recovery.add_argument("--dt", type=float, default=0.01, help="time step in s (default: 0.01)")
    recovery.add_argument("--plot", metavar="FILE", help="write the boundary beside the stable band (PNG, PDF, SVG)")
    output = recovery.add_mutually_exclusive_group()
    output.add_argument("--json", metavar="FILE", help="write the boundary and brackets as JSON")
    output.add_argument("--csv", metavar="FILE", help="write the boundary and brackets as CSV, one row per speed")
    recovery.set_defaults(run=_recovery)
    _add_handling_parser(commands)
    turns = commands.add_parser(
        "turns",
        help="the region of stable steady turns: weave Hopf and capsize fold curves, Bogdanov-Takens tip",
        description="Trace the region of stable steady turns at constant steer torque of the nonlinear bicycle "
        "(weave Hopf and capsize fold curves by continuation from the upright weave and capsize speeds to their "
        "Bogdanov-Takens point), print its key numbers and write the curves.",
    )
    _add_bike_argument(turns)
    turns.add_argument("--mode", choices=("coast", "driven"), default="coast", help="rear wheel free or driven")
    turns.add_argument("--roll", type=float, metavar="DEG", help="also print the stable speeds at this roll [deg]")
    turns.add_argument("--plot", metavar="FILE", help="write the region (PNG, PDF, SVG by extension)")
    turns_output = turns.add_mutually_exclusive_group()
    turns_output.add_argument("--json", metavar="FILE", help="write the curves, the tip and the largest roll as JSON")
    turns_output.add_argument("--csv", metavar="FILE", help="write the curves as CSV, one row per point")
    turns.set_defaults(run=_turns)
    return parser


OUTPUTS = {"plot": "--plot", "json": "--json", "csv": "--csv", "output": "--output"}  # attribute -> option


def check_output(text: str, option: str, *, formats: Sequence[str] | None = None) -> None:
    """Raise CommandError unless `text` names a file that can be written (in one of `formats`,
    by extension): before any computation. Creates nothing that was not there."""
    path = Path(text)
    if formats is not None and path.suffix.lower().lstrip(".") not in formats:
        raise CommandError(
            f"{option}: unsupported format {path.suffix or '(no extension)'!r} of {text!r}; use one of "
            + ", ".join(f".{f}" for f in formats)
        )
    if path.is_dir():
        raise CommandError(f"{option}: {text!r} is a directory, give a file name")
    existed = path.exists()
    try:
        with open(path, "a"):
            pass
    except OSError as error:
        raise CommandError(f"{option}: cannot write {text!r}: {error.strerror or error}") from None
    if not existed:
        path.unlink(missing_ok=True)


def plot_formats() -> list[str]:
    from matplotlib.backend_bases import FigureCanvasBase

    return sorted(FigureCanvasBase.get_supported_filetypes())


def check_outputs(args: argparse.Namespace) -> None:
    """Every output file option of the parsed command, checked before it runs."""
    for attribute, option in OUTPUTS.items():
        text = getattr(args, attribute, None)
        if text:
            check_output(text, option, formats=plot_formats() if attribute == "plot" else None)


def out_of_memory(error: BaseException) -> bool:
    return isinstance(error, MemoryError) or (
        isinstance(error, jax.errors.JaxRuntimeError) and "RESOURCE_EXHAUSTED" in str(error)
    )


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        require_float64("bikejax command")
        check_outputs(args)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            args.run(args)
        for warning in caught:
            print(f"bikejax: warning: {warning.message}", file=sys.stderr)
    except (CommandError, ValueError, OSError, Float64Error) as error:
        print(f"bikejax: error: {error}", file=sys.stderr)
        return 2
    except Exception as error:
        if not out_of_memory(error):
            raise
        size = getattr(args, "size", None)
        print(f"bikejax: error: out of memory{' computing ' + size if size else ''}; ask for less", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
