"""`bikejax handling`: the rider model's gains, the peak handling quality metric and its level."""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np

from .arguments import add_bike_argument, bike_from_argument, finite
from .output import add_outputs, save_plot, write_output

__all__ = ["add_parser", "run"]

SPEED_RANGE = (0.5, 15.0)  # [m/s] riding speeds: beyond, the crossover rules give gains without meaning


def add_parser(commands: Any) -> None:
    parser = commands.add_parser(
        "handling",
        help="rider model gains, peak handling quality metric and handling level",
        description="The gains of the compensatory rider model (Hess, Moore and Hubbard 2012; pole placement "
        "and crossover rules of Moore, Hubbard and Hess 2016) at a speed, the peak of the handling quality "
        "metric over frequency and its level (1 below 5, 2 to 8, 3 above), and the closed loop's stability.",
    )
    add_bike_argument(parser)
    parser.add_argument(
        "--speed", type=float, default=5.0,
        help=f"forward speed in m/s, {SPEED_RANGE[0]:g} to {SPEED_RANGE[1]:g} (default: 5)",
    )  # fmt: skip
    add_outputs(parser, plot="the HQM against frequency", json="the gains, peak, eigenvalues and HQM curve")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> None:
    from .._handling.quality import handling_quality

    bike = bike_from_argument(args.bike)
    finite("--speed", args.speed, within=SPEED_RANGE, unit="m/s")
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
        write_output(args, "json", lambda path: path.write_text(json.dumps(payload, indent=1)))
    if args.plot:
        from ..plot.handling import hqm_curve

        save_plot(args, lambda: hqm_curve({args.bike: bike}, args.speed)[0])
