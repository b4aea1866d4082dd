"""Time to write the GIF of a 5 s run (real time, 25 frames per second: 126 frames).

    python benchmarks/animate.py [--quick] [--json FILE]

Timed: `bikejax.plot.animate` plus `save_animation` to a GIF, first in a fresh process (with
the compile of the frame geometry) and again (compiled); the simulation is timed apart.
Baseline, in the same run: matplotlib's own `PillowWriter` writing a GIF of as many frames of
a static 3-D axes of the same size (what any 3-D animation written the standard way pays;
`save_animation` grabs the drawn canvas instead of rendering each frame again by `savefig`).
The ratio is the animation's time over that baseline. `--quick`: a 1 s run (26 frames).
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from _timing import parser, report
from matplotlib.animation import FuncAnimation, PillowWriter

import bikejax


def gif_seconds(write) -> float:
    start = time.perf_counter()
    write()
    return time.perf_counter() - start


def main() -> None:
    args = parser(__doc__.splitlines()[0]).parse_args()
    duration, fps = (1.0, 25.0) if args.quick else (5.0, 25.0)
    bike = bikejax.benchmark()
    start = time.perf_counter()
    run = bikejax.simulate(bike, 4.6, duration, roll_rate=0.5, saveat=int(duration * 100) + 1)
    simulate_s = time.perf_counter() - start
    frames = int(duration * fps) + 1
    folder = Path(tempfile.mkdtemp())

    def ours(name: str) -> None:
        bikejax.plot.save_animation(bikejax.plot.animate(run, bike, fps=fps), folder / name)

    def floor() -> None:
        fig = plt.figure(figsize=(6.4, 4.8), dpi=80)
        ax = fig.add_subplot(projection="3d")
        ax.plot([0, 1], [0, 1], [0, 1])
        FuncAnimation(fig, lambda k: [], frames=frames, interval=1000 / fps).save(
            folder / "floor.gif", writer=PillowWriter(fps=fps)
        )
        plt.close(fig)

    first = gif_seconds(lambda: ours("first.gif"))
    again = gif_seconds(lambda: ours("again.gif"))
    baseline = gif_seconds(floor)
    report(
        {
            "machine": f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} (shared)",
            "run duration [s]": duration,
            "frames": frames,
            "simulate (with compile) [s]": simulate_s,
            "animate + GIF, first call [s]": first,
            "animate + GIF, compiled [s]": again,
            "floor: static 3-D GIF [s]": baseline,
            "compiled / floor": again / baseline,
            "GIF size [kB]": (folder / "again.gif").stat().st_size / 1e3,
        },
        args.json,
    )


if __name__ == "__main__":
    main()
