"""`bikejax simulate`: a nonlinear run beside the linear model from the same perturbation."""

from __future__ import annotations

import argparse
import csv
from typing import Any

import numpy as np

from .._parameters.benchmark import Benchmark
from .._parameters.composed import base_of
from .arguments import (
    CommandError,
    add_arms_argument,
    add_bike_argument,
    add_tyre_argument,
    add_wheels_argument,
    integer_in,
    model_from_arguments,
)
from .experiment import add_animate_argument, check_animation, write_animation
from .output import add_outputs, save_plot, write_output

__all__ = ["CONTROLLERS", "add_parser", "run"]

CONTROLLERS = ("none", "lqr", "rider", "assist")


def add_parser(commands: Any) -> None:
    parser = commands.add_parser(
        "simulate",
        help="nonlinear multibody run from a perturbed straight run, beside the linear model",
        description="Integrate the nonlinear multibody bicycle (RK4 with projection onto the constraints) from "
        "upright straight running at --speed with the given perturbation, and the linear benchmark model from "
        "the same perturbation (Pappalardo et al. 2021, Section 3.3, Figures 5-8).",
    )
    add_bike_argument(parser)
    add_arms_argument(parser)
    add_wheels_argument(parser)
    add_tyre_argument(parser)
    parser.add_argument("--speed", type=float, default=5.0, help="forward speed in m/s (default: 5)")
    parser.add_argument("--t-final", type=float, default=5.0, help="duration in s (default: 5)")
    parser.add_argument("--dt", type=float, default=1e-3, help="time step in s (default: 0.001)")
    parser.add_argument("--roll", type=float, default=0.0, help="initial roll angle in rad (default: 0)")
    parser.add_argument("--steer", type=float, default=0.0, help="initial steer angle in rad (default: 0)")
    parser.add_argument("--roll-rate", type=float, default=0.0, help="initial roll rate in rad/s (default: 0)")
    parser.add_argument("--steer-rate", type=float, default=0.0, help="initial steer rate in rad/s (default: 0)")
    parser.add_argument("--roll-torque", type=float, default=0.0, help="constant roll torque in N m (default: 0)")
    parser.add_argument("--steer-torque", type=float, default=0.0, help="constant steer torque in N m (default: 0)")
    parser.add_argument(
        "--mode", choices=("driven", "coast"), default="driven",
        help="driven: rear-wheel spin rate held; coast: free (default: driven)",
    )  # fmt: skip
    parser.add_argument(
        "--controller", choices=CONTROLLERS, default="none",
        help="a controller in the loop (docs/control.md): lqr (steer-torque LQR, Q and R identities), rider (the "
        "rider model with the published gains at --speed), assist (balance assist, gain 8 N m s below 5 m/s); "
        "the linear model is then not run (default: none)",
    )  # fmt: skip
    parser.add_argument("--save-every", type=int, default=10, help="keep every N-th step (default: 10)")
    add_outputs(parser, plot="roll, steer and the ground track", csv="the saved samples")
    add_animate_argument(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> None:
    from .._core.results import RESULTS
    from .._linear.simulate import simulate_linear
    from .._simulate.integrate import simulate
    from .._simulate.solvers import DEFAULT_MAX_STEPS, RK4

    bike = model_from_arguments(args)
    integer_in("--save-every", args.save_every)
    if args.animate:
        check_animation(args.animate, fps=args.fps, slow_motion=args.slow_motion)
    if args.dt > 0 and args.t_final / args.dt > DEFAULT_MAX_STEPS:  # else simulate names the bad --dt
        raise CommandError(
            f"--t-final must take at most {DEFAULT_MAX_STEPS} steps of --dt, got {args.t_final:g} s at --dt "
            f"{args.dt:g} s: {args.t_final / args.dt:.4g} steps, more than {DEFAULT_MAX_STEPS}; shorten --t-final "
            "or take a larger --dt"
        )
    common: dict[str, Any] = dict(
        roll=args.roll, steer=args.steer, roll_rate=args.roll_rate, steer_rate=args.steer_rate
    )
    torques: dict[str, Any] = dict(roll_torque=args.roll_torque or None, steer_torque=args.steer_torque or None)
    solver = RK4(dt=args.dt, save_every=args.save_every)
    if args.tyre is not None and args.controller != "none":
        raise CommandError(f"--tyre does not combine with --controller yet, got --controller {args.controller}")
    model = _closed_loop(bike, args.controller)
    run = simulate(model, args.speed, args.t_final, solver=solver, mode=args.mode, **common, **torques)
    linear = (  # the linear model of the bare bicycle (without arms or a controller)
        simulate_linear(bike, args.speed, args.t_final, args.dt, save_every=args.save_every, **common, **torques)
        if isinstance(bike, Benchmark) and args.controller == "none"
        else None
    )
    status = RESULTS(int(run.status))
    t, roll, steer = (np.asarray(x) for x in (run.t, run.roll, run.steer))
    arms = "" if args.arms is None else f", arms {args.arms} (N m/rad, N m s/rad, kg m^2)"
    controller = "" if args.controller == "none" else f", controller {args.controller}"
    print(f"bicycle             {args.bike}{arms}{controller}")
    if args.wheels is not None:
        print(f"wheels              {args.wheels} (toroidal crown radii t_R, t_F in m; no linear run beside)")
    if run.tyres is not None:
        print(f"tyres               {args.tyre} (lateral slip; the linear model is not run)")
    if status is RESULTS.ok:
        print(f"mode                {args.mode}, v = {args.speed:g} m/s, {len(t) - 1} saved steps to t = {t[-1]:g} s")
        print(f"status              {status.name}")
    else:
        stop = float(run.event_time)
        print(
            f"mode                {args.mode}, v = {args.speed:g} m/s, stopped at t = {stop:.4g} of {args.t_final:g} s"
        )
        print(f"status              {status.name} at t = {stop:.4g} s: {status.message}")

    def beside(name: str) -> str:
        return "" if linear is None else f" (linear {np.max(np.abs(np.asarray(getattr(linear, name)))):.6g})"

    print(f"max |roll|          {np.max(np.abs(roll)):.6g} rad" + beside("roll"))
    print(f"max |steer|         {np.max(np.abs(steer)):.6g} rad" + beside("steer"))
    print(f"final roll, steer   {roll[-1]:.6g}, {steer[-1]:.6g} rad; heading {float(run.heading[-1]):.6g} rad")
    print(f"final speed         {float(run.speed[-1]):.9g} m/s")
    print(f"max residual        {float(np.max(np.asarray(run.constraint_residual))):.3g}")
    energy = np.asarray(run.energy)
    print(f"energy drift        {float(np.max(np.abs(energy - energy[0])) / abs(energy[0])):.3g} (relative)")
    if run.tyres is not None:
        slip, load = np.asarray(run.tyres.slip_angle), np.asarray(run.tyres.normal_load)
        print(
            f"max |slip angle|    {np.max(np.abs(slip[:, 0])):.6g}, {np.max(np.abs(slip[:, 1])):.6g} rad (rear, front)"
        )
        print(
            f"normal loads        {np.min(load[:, 0]):.6g} to {np.max(load[:, 0]):.6g} N rear, "
            f"{np.min(load[:, 1]):.6g} to {np.max(load[:, 1]):.6g} N front"
        )
    if args.csv:
        names = ["t", "roll", "steer", "roll_rate", "steer_rate", "speed", "heading"]
        columns = [np.asarray(getattr(run, n)) for n in names]
        rear, front = np.asarray(run.rear_contact), np.asarray(run.front_contact)
        extra = {"rear_x": rear[:, 0], "rear_y": rear[:, 1], "front_x": front[:, 0], "front_y": front[:, 1]}
        extra |= {"constraint_residual": np.asarray(run.constraint_residual), "energy": energy}
        if run.tyres is not None:
            for name, values in run.tyres._asdict().items():
                extra |= {f"{wheel}_{name}": np.asarray(values)[:, i] for i, wheel in enumerate(("rear", "front"))}
        if linear is not None:
            extra |= {"linear_roll": np.asarray(linear.roll), "linear_steer": np.asarray(linear.steer)}

        def write_csv(path):
            with open(path, "w", newline="") as handle:
                writer = csv.writer(handle)
                writer.writerow(names + list(extra))
                for row in zip(*columns, *extra.values()):
                    writer.writerow([repr(float(x)) for x in row])

        write_output(args, "csv", write_csv)
    if args.plot:
        save_plot(args, lambda: _plot(run, linear, args))
    if args.animate:
        write_animation(run, base_of(bike), args.animate, fps=args.fps, slow_motion=args.slow_motion)


def _plot(run: Any, linear: Any | None, args: argparse.Namespace) -> Any:
    import matplotlib.pyplot as plt

    from ..plot.simulate import ground_track, roll_steer_history

    fig = plt.figure(figsize=(11.0, 5.5), layout="constrained")
    grid = fig.add_gridspec(2, 2, width_ratios=(1.6, 1.0))
    axes = (fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[1, 0]))
    axes[1].sharex(axes[0])
    roll_steer_history(run, linear, axes=axes, title=f"{args.bike}, v = {args.speed:g} m/s, {args.mode}")
    runs, labels = ((run,), ("nonlinear",)) if linear is None else ((run, linear), ("nonlinear", "linear"))
    ground_track(*runs, labels=labels, ax=fig.add_subplot(grid[:, 1]), title="ground track")
    return fig


def _closed_loop(bike: Any, controller: str) -> Any:
    """The bicycle with the named controller in its loop (the bare bicycle for "none")."""
    from .._control.controllers import LQR, BalanceAssist, RiderController
    from .._parameters.composed import Bicycle

    if controller == "none":
        return bike
    law = {"lqr": LQR, "rider": RiderController, "assist": BalanceAssist}[controller]()
    return bike.replace(controller=law) if isinstance(bike, Bicycle) else Bicycle(bike, controller=law)
