"""Animations of a run and of a linear mode, in the field's conventions (Meijaard 2007 axes:
x forward, y right, z down, drawn with the ground below).

* `animation_frames(run, bike)`: the drawn geometry at each frame time (NumPy), no drawing;
* `animate(run, bike)`: a matplotlib `FuncAnimation` of a `Trajectory` (nonlinear or linear):
  the wheels as translucent discs in their planes with a spoke that turns with the wheel, the
  frames as a stick figure through the steer axis (rear axle, head point, steer axis, fork to
  the front axle, handlebar), the mass centres, the contact points and their paths, and a
  ground grid fixed to the road, so it streams past when the view follows the bicycle;
* `mode_run(bike, speed, mode)`: a linear eigenmode (weave, capsize, castor) as the motion it
  is, a `Trajectory` to animate;
* `save_animation(animation, path)`: GIF (Pillow) or MP4 (ffmpeg).

Real time by default: `slow_motion=2` plays each second of the run over two seconds.
"""

from __future__ import annotations

import functools
import math
import shutil
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._core.checks import positive_integer, real_scalar
from .._core.results import RESULTS
from .._linear.stability import MODES, eigenvalues, linear_model
from .._multibody import bicycle as bicycle
from .._multibody import bodies as mbd
from .._multibody import reduced as reduced
from .._parameters.benchmark import Benchmark
from .._parameters.multibody import Multibody, as_benchmark, as_multibody
from .._simulate.integrate import Trajectory

__all__ = ["Frames", "animate", "animation_frames", "mode_run", "save_animation"]

_CALLER = "animate"
_EX, _EY, _EZ = np.eye(3)
_MEIJAARD = np.array([1.0, -1.0, -1.0])  # (X, Y left, Z up) -> (x, y right, z down)
_CHUNK = 64  # frames per compiled geometry call
_RIM = np.linspace(0.0, 2.0 * np.pi, 49)


class Frames(NamedTuple):
    """The geometry drawn at each frame, in Meijaard's axes [m] (x forward, y right, z down).

    `t` (n,) [s]: run time of each frame. Points (n, 3): `rear_centre`, `front_centre` (the
    axles), `rear_contact`, `front_contact`, `head` (where the steer axis meets the rear
    frame), `crown` (the foot of the fork offset on the steer axis), `bar` (the top of the
    steer axis), `rear_mass`, `front_mass` (mass centres of the rear and front frames).
    Unit vectors (n, 3): `rear_axle`, `front_axle` (wheel axles), `rear_spoke`, `front_spoke`
    (a radius fixed in each wheel), `steer_axis` (down the steer axis), `bar_axis` (across
    the handlebar). `radii` (2,): rear and front wheel radii.
    """

    t: np.ndarray
    rear_centre: np.ndarray
    front_centre: np.ndarray
    rear_contact: np.ndarray
    front_contact: np.ndarray
    head: np.ndarray
    crown: np.ndarray
    bar: np.ndarray
    rear_mass: np.ndarray
    front_mass: np.ndarray
    rear_axle: np.ndarray
    front_axle: np.ndarray
    rear_spoke: np.ndarray
    front_spoke: np.ndarray
    steer_axis: np.ndarray
    bar_axis: np.ndarray
    radii: np.ndarray


def _points(p: bicycle.Parts, q: jax.Array) -> dict[str, jax.Array]:
    """The drawn points of one configuration q (24), in the multibody's global axes."""
    qs = q.reshape(4, 6)
    up = jnp.asarray(_EZ)
    turn = [mbd.attitude(bicycle.body(p, i), qs[i, 3:]) for i in range(4)]
    _, _, local_j, axis_j = p.joints
    rear_axle, front_axle = turn[0] @ _EZ, turn[3] @ _EZ  # body z: the axles (`bicycle` disc constraints)
    head = qs[2, :3] + turn[2] @ local_j[1]
    axis = turn[2] @ axis_j[1]
    axis = axis * jnp.sign(-axis[2])  # downward
    front_centre = qs[3, :3]
    crown = head + jnp.dot(front_centre - head, axis) * axis
    return dict(
        rear_centre=qs[0, :3], front_centre=front_centre,
        rear_contact=mbd.disc_contact_point(qs[0, :3], rear_axle, p.radii[0], up),
        front_contact=mbd.disc_contact_point(front_centre, front_axle, p.radii[1], up),
        head=head, crown=crown, bar=head - 0.12 * axis, rear_mass=qs[1, :3], front_mass=qs[2, :3],
        rear_axle=rear_axle, front_axle=front_axle, rear_spoke=turn[0] @ _EX, front_spoke=turn[3] @ _EX,
        steer_axis=axis, bar_axis=turn[2] @ _EZ,
    )  # fmt: skip


@functools.partial(jax.jit, static_argnames="from_angles")
def _geometry(bike: Benchmark | Multibody, values: jax.Array, from_angles: bool) -> dict[str, jax.Array]:
    """The drawn points (global axes) and wheel radii of each frame: `values` (n, 24) are the
    coordinates q, or with `from_angles` (n, 6) Meijaard's roll, steer, heading, the rear
    contact (global X, Y left) and the distance rolled, the pitch solved from the front contact."""
    mb = as_multibody(bike)
    p = bicycle.parts(mb)
    if from_angles:
        r = reduced.rig(mb)

        def configuration(roll, steer, heading, x, y, rolled):
            pitch, _ = reduced.solve_pitch(r, roll, steer, jnp.zeros_like(roll), 12)
            angles = [x, y, -heading, roll, steer, pitch, rolled / p.radii[0], rolled / p.radii[1]]
            return reduced.coordinates(r, jnp.stack(angles))

        values = jax.vmap(configuration)(*values.T)
    return jax.vmap(_points, in_axes=(None, 0))(p, values) | {"radii": p.radii}


def _frame_times(run: Trajectory, fps: float, slow_motion: float) -> np.ndarray:
    t = np.asarray(run.t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(
            f"{_CALLER}: run must be one unbatched trajectory of at least 2 samples, got t of shape {t.shape}"
        )
    duration = float(t[-1] - t[0])
    count = math.floor(duration * slow_motion * fps + 1e-9) + 1
    return t[0] + np.arange(count) / (fps * slow_motion)


def animation_frames(
    run: Trajectory, bike: Benchmark | Multibody, *, fps: float = 25.0, slow_motion: float = 1.0
) -> Frames:
    """The geometry of each frame of `animate` (arguments as there), without drawing.

    Frame k shows run time t0 + k / (fps * slow_motion), so a run of duration T gives
    floor(T * fps * slow_motion) + 1 frames; the samples are interpolated linearly. A
    nonlinear run with diagnostics is drawn from its 24 coordinates; any other (the linear
    model's, `diagnostics=False`, `mode_run`) from roll, steer, heading and the rear contact,
    the pitch solved from the front contact and the wheels turned by the distance rolled.
    """
    fps = float(real_scalar(_CALLER, "fps", fps, positive=True))
    slow_motion = float(real_scalar(_CALLER, "slow_motion", slow_motion, positive=True))
    if not isinstance(run, Trajectory):
        raise TypeError(f"{_CALLER}: run must be a Trajectory, got {type(run).__name__}")
    if not isinstance(bike, (Benchmark, Multibody)):
        raise TypeError(f"{_CALLER}: bike must be a Benchmark or Multibody, got {type(bike).__name__}")
    t = np.asarray(run.t, dtype=float)
    times = _frame_times(run, fps, slow_motion)

    def at_frames(values: Any) -> np.ndarray:
        values = np.asarray(values, dtype=float)
        return np.stack([np.interp(times, t, column) for column in values.reshape(t.size, -1).T], -1)

    if run.q is not None and np.shape(run.q)[-1] == 24:
        values, from_angles = at_frames(run.q), False
    else:
        contact = np.asarray(run.rear_contact, dtype=float)
        rolled = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(contact, axis=0), axis=1))])
        values = at_frames(np.stack([run.roll, run.steer, run.heading, contact[:, 0], contact[:, 1], rolled], -1))
        from_angles = True
    # chunks of one size, the last padded by repeating the final frame: one compile for any duration
    pad = -len(times) % _CHUNK
    values = np.concatenate([values, np.repeat(values[-1:], pad, axis=0)])
    chunks = [_geometry(bike, jnp.asarray(c), from_angles) for c in np.split(values, len(values) // _CHUNK)]
    radii = np.asarray(chunks[0].pop("radii"))
    drawn = {k: np.concatenate([np.asarray(c[k]) for c in chunks])[: len(times)] for k in chunks[0]}
    return Frames(t=times, radii=radii, **{k: v * _MEIJAARD for k, v in drawn.items()})


# --------------------------------------------------------------------------- drawing


def _disc(centre: np.ndarray, axle: np.ndarray, radius: float) -> np.ndarray:
    """(49, 3) rim points of a disc of `radius` about `axle` through `centre`."""
    a = np.cross(axle, _EZ)
    a = a / np.linalg.norm(a) if np.linalg.norm(a) > 1e-9 else _EX
    b = np.cross(axle, a)
    return centre + radius * (np.cos(_RIM)[:, None] * a + np.sin(_RIM)[:, None] * b)


def _road(centre: np.ndarray, span: np.ndarray, spacing: float) -> np.ndarray:
    """Ground lines at multiples of `spacing` across the view box, as one polyline."""
    lo, hi = centre[:2] - span[:2] / 2, centre[:2] + span[:2] / 2
    lines = []
    for axis in (0, 1):
        for value in np.arange(math.ceil(lo[axis] / spacing), math.floor(hi[axis] / spacing) + 1) * spacing:
            ends = np.zeros((3, 3))
            ends[:2, axis] = value
            ends[:2, 1 - axis] = lo[1 - axis], hi[1 - axis]
            ends[2] = np.nan
            lines.append(ends)
    return np.concatenate(lines) if lines else np.zeros((0, 3))


def _inside(path: np.ndarray, centre: np.ndarray, span: np.ndarray) -> np.ndarray:
    """The path with the points outside the view box's ground rectangle masked (NaN)."""
    outside = np.any(np.abs(path[:, :2] - centre[:2]) > span[:2] / 2, axis=1)
    return np.where(outside[:, None], np.nan, path)


def _stick(f: Frames, k: int) -> np.ndarray:
    """The frames' stick figure at frame k, as one polyline (NaN rows break it)."""
    gap = np.full(3, np.nan)
    bar = f.bar[k], 0.22 * f.bar_axis[k]
    return np.stack([
        f.rear_centre[k], f.head[k], f.rear_mass[k], f.rear_centre[k], gap,
        f.bar[k], f.crown[k], f.front_centre[k], gap, bar[0] - bar[1], bar[0] + bar[1],
    ])  # fmt: skip


def animate(
    run: Trajectory,
    bike: Benchmark | Multibody,
    *,
    fps: float = 25.0,
    slow_motion: float = 1.0,
    follow: bool = True,
    window: float = 3.0,
    grid: float = 0.5,
    elevation: float = 18.0,
    azimuth: float = -60.0,
    title: str | None = None,
    figsize: tuple[float, float] = (6.4, 4.8),
    dpi: int = 80,
) -> Any:
    """A matplotlib `FuncAnimation` of a run (module docstring).

    - `run`: an unbatched `Trajectory` of `simulate`, `simulate_linear` or `mode_run`;
      `bike`: the bicycle it ran.
    - `fps` [1/s] frames per second of the animation; `slow_motion`: how many seconds it
      plays each second of the run (1: real time).
    - `follow`: the view moves with the bicycle (a `window` [m] wide box around the rear
      contact) over the road's `grid` [m] lines; False: one view of the whole path.
    - `elevation`, `azimuth` [deg]: the camera (matplotlib's `view_init`, of the drawn axes:
      x forward, y right, z down, z drawn upwards); `title`, `figsize`, `dpi`.

    Show it in Jupyter with `IPython.display.HTML(animation.to_jshtml())`; write it with
    `save_animation`.
    """
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    f = animation_frames(run, bike, fps=fps, slow_motion=slow_motion)
    window = float(real_scalar(_CALLER, "window", window, positive=True))
    grid = float(real_scalar(_CALLER, "grid", grid, positive=True))
    rR, rF = (float(r) for r in f.radii)
    fig = plt.figure(figsize=figsize, dpi=positive_integer(_CALLER, "dpi", dpi))
    ax = fig.add_subplot(projection="3d", computed_zorder=False)
    ax.view_init(elev=elevation, azim=azimuth)
    path = np.concatenate([f.rear_contact, f.front_contact])
    height = 2.2 * max(rR, rF) + 0.3
    if follow:
        span = np.array([window, window, height])
    else:
        span = np.maximum(np.ptp(path, axis=0) + 2.0 * max(rR, rF) + 0.5, [window, window, height])
        span[2] = height
    centre0 = np.array([*(path.min(0) + path.max(0))[:2] / 2, 0.0])

    def limits(centre: np.ndarray) -> None:
        ax.set_xlim(centre[0] - span[0] / 2, centre[0] + span[0] / 2)
        ax.set_ylim(centre[1] + span[1] / 2, centre[1] - span[1] / 2)  # y (right) drawn leftwards: z up
        ax.set_zlim(0.05, -span[2] + 0.05)  # z down, drawn upwards

    ax.set_box_aspect(tuple(span), zoom=1.15)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_pane_color((1.0, 1.0, 1.0, 0.0))
    ax.grid(False)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.text2D(0.02, 0.02, "x forward, y right, z down", transform=ax.transAxes, fontsize=7, color="0.4")
    if title:
        ax.set_title(title)
    road = ax.plot([], [], [], color="0.75", lw=0.6, zorder=0)[0]  # grid lines fixed to the ground
    rear_path = ax.plot([], [], [], color="tab:blue", lw=1.2, zorder=1, label="rear contact")[0]
    front_path = ax.plot([], [], [], color="tab:red", lw=1.2, zorder=1, label="front contact")[0]
    wheels = [
        Poly3DCollection([_disc(f.rear_centre[0], f.rear_axle[0], rR)], facecolor="tab:blue", edgecolor="k",
                         alpha=0.25, lw=0.8, zorder=2),
        Poly3DCollection([_disc(f.front_centre[0], f.front_axle[0], rF)], facecolor="tab:red", edgecolor="k",
                         alpha=0.25, lw=0.8, zorder=2),
    ]  # fmt: skip
    for wheel in wheels:
        ax.add_collection3d(wheel)
    spokes = [ax.plot([], [], [], color="k", lw=1.0, zorder=3)[0] for _ in range(2)]
    stick = ax.plot([], [], [], color="k", lw=2.2, zorder=4, solid_capstyle="round")[0]
    masses = ax.plot([], [], [], "o", color="tab:orange", ms=5, zorder=5, label="mass centres")[0]
    contacts = ax.plot([], [], [], "o", color="k", ms=3, zorder=5)[0]
    clock = ax.text2D(0.02, 0.95, "", transform=ax.transAxes, fontsize=9)
    ax.legend(loc="upper right", fontsize=7)

    def draw(k: int) -> list[Any]:
        for wheel, centre, axle, radius in (
            (wheels[0], f.rear_centre[k], f.rear_axle[k], rR),
            (wheels[1], f.front_centre[k], f.front_axle[k], rF),
        ):
            wheel.set_verts([_disc(centre, axle, radius)])
        for spoke, centre, radius_vector, radius in (
            (spokes[0], f.rear_centre[k], f.rear_spoke[k], rR),
            (spokes[1], f.front_centre[k], f.front_spoke[k], rF),
        ):
            ends = np.stack([centre, centre + radius * radius_vector])
            spoke.set_data_3d(*ends.T)
        stick.set_data_3d(*_stick(f, k).T)
        masses.set_data_3d(*np.stack([f.rear_mass[k], f.front_mass[k]]).T)
        contacts.set_data_3d(*np.stack([f.rear_contact[k], f.front_contact[k]]).T)
        clock.set_text(f"t = {f.t[k]:.2f} s")
        centre = np.array([f.rear_contact[k, 0] + 0.5, f.rear_contact[k, 1], 0.0]) if follow else centre0
        limits(centre)
        road.set_data_3d(*_road(centre, span, grid).T)
        rear_path.set_data_3d(*_inside(f.rear_contact[: k + 1], centre, span).T)
        front_path.set_data_3d(*_inside(f.front_contact[: k + 1], centre, span).T)
        return [road, *wheels, *spokes, stick, masses, contacts, rear_path, front_path, clock]

    draw(0)
    animation = FuncAnimation(fig, draw, frames=len(f.t), interval=1000.0 / fps, blit=False)
    plt.close(fig)  # shown by to_jshtml or written by save_animation, not by a figure window
    return animation


def _canvas_gif_writer(rate: float) -> Any:
    """A Pillow GIF writer that grabs each frame from the figure's drawn canvas (about twice
    as fast as matplotlib's `PillowWriter`, which renders every frame again through
    `savefig`); opaque frames only, as `animate` draws them."""
    from matplotlib.animation import PillowWriter
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image

    class CanvasGifWriter(PillowWriter):
        def setup(self, fig: Any, outfile: Any, dpi: Any = None) -> None:
            super().setup(fig, outfile, dpi=fig.dpi)
            self.canvas = FigureCanvasAgg(fig)  # the figure is closed (off screen): draw it by Agg
            self.images: list[Any] = []

        def grab_frame(self, **savefig_kwargs: Any) -> None:
            self.canvas.draw()
            self.images.append(Image.fromarray(np.asarray(self.canvas.buffer_rgba())).convert("RGB"))

        def finish(self) -> None:
            duration = int(1000 / self.fps)
            self.images[0].save(self.outfile, save_all=True, append_images=self.images[1:], duration=duration, loop=0)

    return CanvasGifWriter(fps=rate)  # type: ignore[arg-type]  # stubs say int; any rate works


def save_animation(animation: Any, path: str | Path, *, fps: float | None = None) -> Path:
    """Write `animation` to `path`: `.gif` by Pillow, `.mp4` by ffmpeg (ValueError if absent).
    `fps` defaults to the animation's own frame rate. Returns the path."""
    from matplotlib.animation import FFMpegWriter

    path = Path(path)
    rate = (
        1000.0 / animation.event_source.interval
        if fps is None
        else float(real_scalar("save_animation", "fps", fps, positive=True))
    )
    suffix = path.suffix.lower()
    if suffix == ".gif":
        writer: Any = _canvas_gif_writer(rate)
    elif suffix == ".mp4":
        if shutil.which("ffmpeg") is None:
            raise ValueError("save_animation: writing .mp4 needs ffmpeg on the PATH; write a .gif instead")
        writer = FFMpegWriter(fps=rate)  # type: ignore[arg-type]
    else:
        raise ValueError(f"save_animation: path must end in .gif or .mp4, got {path.name!r}")
    animation.save(path, writer=writer)
    return path


# --------------------------------------------------------------------------- linear modes


def mode_run(
    bike: Benchmark | Multibody,
    speed: float,
    mode: str = "weave",
    *,
    amplitude: float = math.radians(5.0),
    periods: float = 3.0,
    duration: float | None = None,
    samples: int = 301,
) -> Trajectory:
    """A linear eigenmode at `speed` [m/s] as the motion it is: a `Trajectory` for `animate`.

    The state is Re(a v e^(lambda t)) for the mode's eigenvalue lambda and eigenvector v of
    the linear model (`eigenvalues`, columns by `MODES`), scaled so that the larger of |roll|
    and |steer| peaks at `amplitude` [rad] over the run; the heading integrates Meijaard's
    yaw rate (v delta + c delta') cos(lam) / w and the rear contact moves at `speed` along it,
    both in closed form. The run lasts `duration` [s], or `periods` periods of an oscillatory
    mode (4 time constants 1/|Re lambda| of a real one). `samples` evenly spaced samples.
    """
    caller = "mode_run"
    if mode not in MODES:
        raise ValueError(f"{caller}: mode must be one of {tuple(dict.fromkeys(MODES))}, got {mode!r}")
    v = float(real_scalar(caller, "speed", speed, positive=True))
    amplitude = float(real_scalar(caller, "amplitude", amplitude, positive=True))
    n = positive_integer(caller, "samples", samples)
    bench = as_benchmark(bike)
    lam = complex(np.asarray(eigenvalues(bench, np.array([v])))[0, MODES.index(mode)])
    M, C1, K0, K2, g = (np.asarray(m, dtype=float) for m in linear_model(bench))
    matrix = M * lam**2 + v * C1 * lam + g * K0 + v * v * K2
    row = matrix[0] if np.abs(matrix[0]).max() >= np.abs(matrix[1]).max() else matrix[1]
    shape = np.array([row[1], -row[0]], dtype=complex)  # (roll, steer) with matrix @ shape = 0
    if duration is None:
        periods = float(real_scalar(caller, "periods", periods, positive=True))
        duration = periods * 2 * np.pi / abs(lam.imag) if abs(lam.imag) > 1e-9 else 4.0 / max(abs(lam.real), 1e-3)
    duration = float(real_scalar(caller, "duration", duration, positive=True))
    t = np.linspace(0.0, duration, n)
    growth = np.exp(lam * t)
    angles = shape[:, None] * growth  # (2, n) complex
    shape = shape * amplitude / np.abs(angles.real).max()
    angles, rates = shape[:, None] * growth, lam * shape[:, None] * growth
    w, c, tilt = (float(np.asarray(getattr(bench, n_))) for n_ in ("w", "c", "lam"))
    yaw_gain = (v + c * lam) * math.cos(tilt) / w * shape[1]  # yaw rate = Re(yaw_gain e^(lambda t))
    heading = (yaw_gain / lam * growth).real  # the mode's own heading and lateral motion (no drift)
    lateral = (v * yaw_gain / lam**2 * growth).real  # y (right): the integral of v heading
    rear = np.stack([v * t, -lateral], -1)  # global X, Y left
    front = rear + w * np.stack([np.cos(heading), -np.sin(heading)], -1)
    return Trajectory(
        t=jnp.asarray(t), q=None, qdot=None, roll=jnp.asarray(angles[0].real), steer=jnp.asarray(angles[1].real),
        roll_rate=jnp.asarray(rates[0].real), steer_rate=jnp.asarray(rates[1].real), speed=jnp.full(n, v),
        heading=jnp.asarray(heading), rear_contact=jnp.asarray(rear), front_contact=jnp.asarray(front),
        constraint_residual=None, energy=None, status=jnp.asarray(RESULTS.ok, jnp.int32),
        event_time=jnp.asarray(jnp.nan), event_index=jnp.asarray(-1, jnp.int32), steps=jnp.asarray(0, jnp.int32),
        rejected=jnp.asarray(0, jnp.int32),
    )  # fmt: skip
