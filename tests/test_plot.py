"""Every public plot function, drawn once on a tiny case: the data it plotted and its labels.

The plots' own computations (eigenvalues, handling, turns) are tested where they are
defined; where one compiles for long, the plot module's copy of it is replaced by known
data, so that what is checked here is the drawing.
"""

from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest

import bikejax
import bikejax.plot.handling as plot_handling
import bikejax.plot.turns as plot_turns

BIKE = bikejax.benchmark()


@pytest.fixture(autouse=True)
def close_figures():
    yield
    plt.close("all")


def ydata(line):
    return np.asarray(line.get_ydata(), dtype=float)


def test_plot_functions_are_all_tested():
    tested = {name.removeprefix("test_") for name in globals() if name.startswith("test_")}
    functions = {name for name in bikejax.plot.__all__ if callable(getattr(bikejax.plot, name))}
    elsewhere = {
        "recovery_map",  # drawn and checked in tests/studies/test_recovery.py
        # drawn and checked in tests/experiment/test_animate.py
        "Frames", "animate", "animation_frames", "mode_run", "save_animation",
    }  # fmt: skip
    assert functions - tested == elsewhere


def test_stability_map():
    speeds = np.linspace(0.0, 10.0, 11)
    _, ax = bikejax.plot.stability_map(BIKE, speeds, compare=bikejax.riderless(), labels=("rider", "riderless"))
    eigs = np.asarray(bikejax.eigenvalues(BIKE, speeds))
    np.testing.assert_array_equal(ax.lines[0].get_xdata(), speeds)
    np.testing.assert_array_equal(ydata(ax.lines[0]), eigs[:, 0].real)  # weave, real part
    np.testing.assert_array_equal(ydata(ax.lines[2]), np.abs(eigs[:, 0].imag))  # its frequency, dashed
    weave, capsize = (float(x) for x in bikejax.critical_speeds(BIKE))
    (span,) = [p for p in ax.patches if p.get_label() == "self-stable"]
    assert span.get_x() == pytest.approx(weave) and span.get_x() + span.get_width() == pytest.approx(capsize)
    legend = {t.get_text() for t in ax.get_legend().get_texts()}
    assert {"weave (rider)", "weave (riderless)", "capsize (rider)", "castor (riderless)", "self-stable"} <= legend
    assert ax.get_xlabel() == "speed $v$ [m/s]" and ax.get_ylabel().startswith("eigenvalue [1/s]")


def test_bicycle_side_view():
    bikes = {"benchmark": BIKE, "riderless": bikejax.riderless()}
    _, axes = bikejax.plot.bicycle_side_view(bikes)
    assert len(axes) == 2
    for ax, (label, bike) in zip(axes, bikes.items()):
        wheels = sorted((p.center, p.radius) for p in ax.patches)
        assert wheels == [((0.0, float(bike.rR)), float(bike.rR)), ((float(bike.w), float(bike.rF)), float(bike.rF))]
        assert ax.get_title().startswith(f"{label}\nw {float(bike.w):.3f} m, c {float(bike.c):.3f} m")
        assert ax.get_xlabel() == "x [m]"
    assert axes[0].get_ylabel() == "height [m]"


def influence_result():
    return SimpleNamespace(
        names=("R_f", "m_2"), kappa=np.array([0.5, 1.0, 1.5]), index=np.array([0.25, 0.75]),
        weave=np.array([[4.0, 4.3, 4.6], [5.0, 5.1, 5.2]]), capsize=np.array([[6.0, 6.1, 6.2], [7.0, 7.5, 8.0]]),
    )  # fmt: skip


def test_influence_bars():
    _, ax = bikejax.plot.influence_bars(influence_result(), published={"R_f": 0.3, "m_2": 0.6})
    heights = [p.get_height() for p in ax.patches]
    assert heights[:2] == [0.25, 0.75] and heights[2:] == [0.3, 0.6]  # ours, then the published
    assert [t.get_text() for t in ax.get_xticklabels()] == ["$R_f$", "$m_2$"]
    assert ax.get_ylabel() == "stability influence index $s_e$"


def test_critical_speed_curves():
    result = influence_result()
    _, axes = bikejax.plot.critical_speed_curves(result, names=("m_2",))
    ax = axes[0, 0]
    np.testing.assert_array_equal(ax.lines[0].get_xdata(), result.kappa)
    np.testing.assert_array_equal(ydata(ax.lines[0]), result.weave[1])
    np.testing.assert_array_equal(ydata(ax.lines[1]), result.capsize[1])
    assert ydata(ax.lines[2]).tolist() == [5.1] and ydata(ax.lines[3]).tolist() == [7.5]  # the base bicycle
    assert ax.get_title() == "$m_2$: $s_e$ = 0.750" and ax.get_ylabel() == "critical speed [m/s]"


def test_trajectory_panels():
    t = np.linspace(0.0, 1.0, 5)
    runs = SimpleNamespace(t=t, roll=np.outer([1.0, 2.0, 3.0], t), steer=-np.outer([1.0, 2.0, 3.0], t))
    _, axes = bikejax.plot.trajectory_panels(runs, (0.3, 0.35, 0.45), "R_f")
    for ax, field in zip(axes, ("roll", "steer")):
        for i, line in enumerate(ax.lines):
            np.testing.assert_array_equal(ydata(line), getattr(runs, field)[i])
        assert ax.get_ylabel() == f"{field} angle [rad]" and ax.get_xlabel() == "time [s]"
    assert [t.get_text() for t in axes[0].get_legend().get_texts()] == [f"$R_f$ = {v} m" for v in (0.3, 0.35, 0.45)]


def run_like(scale, status=0):
    t = np.linspace(0.0, 2.0, 9)
    path = np.stack([t * 5.0, scale * t**2], axis=1)
    return SimpleNamespace(
        t=t, roll=scale * np.sin(t), steer=scale * np.cos(t), status=np.int32(status), event_time=1.5,
        rear_contact=path, front_contact=path + np.array([1.0, 0.0]),
    )  # fmt: skip


def test_roll_steer_history():
    run, linear = run_like(1.0, status=2), run_like(0.5)
    _, (roll, steer) = bikejax.plot.roll_steer_history(run, linear)
    np.testing.assert_array_equal(ydata(roll.lines[0]), run.roll)
    np.testing.assert_array_equal(ydata(roll.lines[1]), linear.roll)
    np.testing.assert_array_equal(ydata(steer.lines[0]), run.steer)
    assert roll.get_ylabel() == r"roll $\phi$ [rad]" and steer.get_xlabel() == "time $t$ [s]"
    assert list(roll.lines[-1].get_xdata()) == [1.5, 1.5]  # a run that stopped: when


def test_ground_track():
    runs = run_like(1.0), run_like(-1.0)
    _, ax = bikejax.plot.ground_track(*runs, labels=("right", "left"))
    rear = [line for line in ax.lines if line.get_label().endswith("rear contact")]
    for line, run in zip(rear, runs):
        np.testing.assert_array_equal(np.stack([line.get_xdata(), line.get_ydata()], 1), run.rear_contact)
    assert [line.get_label() for line in rear] == ["right: rear contact", "left: rear contact"]
    assert ax.get_xlabel() == "X (forward) [m]" and ax.get_ylabel() == "Y (left) [m]"


def test_hqm_curve(monkeypatch):
    omega = np.geomspace(0.1, 100.0, 7)
    quality = SimpleNamespace(hqm=omega / (1 + omega**2) * 10, peak=5.0, peak_frequency=1.0)
    monkeypatch.setattr(plot_handling, "handling_quality", lambda bike, speed, w: quality)
    _, ax = plot_handling.hqm_curve({"benchmark": BIKE}, 4.0, omega, reference=([1.0, 2.0], [4.0, 3.0]))
    np.testing.assert_array_equal(ydata(ax.lines[0]), quality.hqm)
    assert ydata(ax.lines[1]).tolist() == [5.0] and list(ax.lines[1].get_xdata()) == [1.0]  # the peak
    assert ydata(ax.lines[2]).tolist() == [4.0, 3.0]  # the published points
    assert ax.lines[0].get_label() == "benchmark: peak 5" and ax.get_xscale() == ax.get_yscale() == "log"
    assert ax.get_title() == "Handling quality metric at 4 m/s" and ax.get_xlabel() == r"frequency $\omega$ [rad/s]"


def test_peak_hqm_curve(monkeypatch):
    speeds = np.array([2.0, 4.0, 6.0])
    monkeypatch.setattr(plot_handling, "peak_hqm", lambda bike, v: np.array([9.0, np.inf, 3.0]))
    _, ax = plot_handling.peak_hqm_curve(BIKE, speeds)
    np.testing.assert_array_equal(ydata(ax.lines[0]), [9.0, np.nan, 3.0])  # a gap: no admissible gains
    assert ax.get_xlabel() == "speed $v$ [m/s]" and ax.get_ylabel() == "peak |HQM| [-]"


def turns_on(speeds, rolls):
    """Known turns on the grid: lateral acceleration v roll [g], torque v - 2 v roll [N m] (linear
    in the plotted speed and lateral acceleration, so its contours are exact)."""
    v, roll = np.meshgrid(speeds, rolls, indexing="ij")
    return SimpleNamespace(steer_torque=v - 2 * v * roll, lateral_acceleration=v * roll)


def test_turn_torque_map(monkeypatch):
    monkeypatch.setattr(plot_turns, "steady_turn_at_speed", lambda bike, v, roll: turns_on(v[:, 0], roll[0]))
    fig, ax = plot_turns.turn_torque_map(BIKE, np.linspace(2.0, 4.0, 3), np.linspace(0.0, 0.8, 5))
    hands_free = ax.collections[-1]  # the zero-torque contour: lateral acceleration v / 2
    (segment,) = hands_free.get_paths()[0].to_polygons(closed_only=False)
    assert len(segment) >= 2 and np.ptp(segment[:, 0]) == pytest.approx(2.0)  # across the speeds
    np.testing.assert_allclose(segment[:, 1], segment[:, 0] / 2, rtol=1e-12)
    assert ax.get_xlabel() == "speed of the rear contact [m/s]" and ax.get_ylabel() == "lateral acceleration [g]"
    assert fig.axes[1].get_ylabel().startswith("steer torque [N m]")


def test_turn_eigenvalue_curves(monkeypatch):
    speeds, rolls = np.array([2.0, 4.0, 6.0]), (0.0, 0.1)
    values = np.zeros((3, 2, 4), complex)
    values[..., 0] = -speeds[:, None] + 10j * np.array(rolls)[None, :]
    monkeypatch.setattr(plot_turns, "steady_turn_at_speed", lambda bike, v, roll: "turns")
    monkeypatch.setattr(plot_turns, "turn_eigenvalues", lambda bike, turns, mode: values)
    _, ax = plot_turns.turn_eigenvalue_curves(BIKE, rolls, speeds)
    np.testing.assert_array_equal(ax.lines[0].get_xdata(), speeds)
    np.testing.assert_array_equal(ydata(ax.lines[0]), -speeds)  # roll 0: real part of the first eigenvalue
    np.testing.assert_array_equal(ydata(ax.lines[9]), [1.0, 1.0, 1.0])  # roll 0.1: |imaginary part|, dashed
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["roll 0 deg", "roll 6 deg"]
    assert ax.get_title() == "steady turns, coast" and ax.get_ylabel().startswith("eigenvalue [1/s]")


def test_turn_region_map(monkeypatch):
    """One component of each branch, known boundaries: each drawn on its branch's panel, by
    kind, shaded, with its tip and largest roll in degrees."""
    from bikejax import BoundaryCurve, TurnComponent

    def component(branch, shift):
        zero = np.zeros(3)
        hopf = BoundaryCurve("hopf", np.array([4.3, 4.0, 3.8]) + shift, np.array([0.0, 0.2, 0.4]), zero, zero, 0)
        fold = BoundaryCurve("fold", np.array([3.8, 5.0, 6.0]) + shift, np.array([0.4, 0.3, 0.0]), zero, zero, 0)
        tips = np.array([[3.8 + shift, 0.4]])
        return TurnComponent(branch, (hopf, fold), 0.4, 3.8 + shift, tips, True, False, 0.1, "tip")

    region = SimpleNamespace(components=(component("normal", 0.0), component("reversed", 1.0)), map=None)
    monkeypatch.setattr(plot_turns, "turn_region", lambda bike, mode: region)
    _, axes = plot_turns.turn_region_map(BIKE, ["benchmark"])
    for ax, shift in zip(axes.ravel(), (0.0, 1.0)):
        hopf, fold, tip = ax.lines[:3]
        np.testing.assert_array_equal(hopf.get_xdata(), np.array([4.3, 4.0, 3.8]) + shift)
        np.testing.assert_allclose(ydata(hopf), np.degrees([0.0, 0.2, 0.4]))  # degrees on the axis
        assert hopf.get_linestyle() == "-" and fold.get_linestyle() == "--"
        assert list(tip.get_xdata()) == [3.8 + shift] and ydata(tip) == pytest.approx([np.degrees(0.4)])
        (shaded,) = ax.patches  # the component is filled
        assert shaded.get_xy()[:, 0].max() == pytest.approx(6.0 + shift)
        assert ax.get_xlabel() == "speed of the rear contact [m/s]"
    assert axes.ravel()[0].get_ylabel() == "roll [deg]"


def test_closed_loop_eigenvalues():
    K = np.array([[0.0, 0.0, 0.0, 0.0], [20.0, 2.0, 5.0, 0.5]])
    model = bikejax.Bicycle(BIKE, controller=bikejax.StateFeedback(K))
    speeds = np.linspace(1.0, 6.0, 6)
    _, ax = bikejax.plot.closed_loop_eigenvalues(model, speeds)
    eig = np.sort_complex(np.linalg.eigvals(np.asarray(bikejax.state_space(model, speeds)[0])))
    np.testing.assert_allclose(ydata(ax.lines[0]), eig[:, 0].real, rtol=1e-12)
    assert ax.get_xlabel() == "speed v [m/s]"


def test_controllability_map():
    _, ax = bikejax.plot.controllability_map(BIKE, np.linspace(0.0, 3.0, 31))
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert len(legend) == 2 and legend[0].startswith("0.02508 m/s") and "unstable" in legend[0]
    assert legend[1].startswith("1.411 m/s") and "(stable)" in legend[1]


def test_rider_manoeuvre(monkeypatch):
    """The nonlinear run's samples as they come, and the linear loop's response to the command
    (a ramp between samples, for which the first-order hold is exact) against solve_ivp."""
    import jax.numpy as jnp
    import scipy.integrate

    import bikejax.plot.control as plot_control

    times = np.linspace(0.0, 8.0, 201)
    zeros = np.zeros_like(times)
    run = SimpleNamespace(
        t=times, roll=0.01 * np.sin(times), steer=zeros, roll_rate=zeros, steer_rate=zeros, heading=zeros,
        rear_contact=np.zeros((201, 2)), controller_state=np.stack([np.cos(times), zeros], 1), message="ok",
    )  # fmt: skip
    monkeypatch.setattr(plot_control, "simulate", lambda *args, **kwargs: run)

    def lane(t):
        return 0.5 * jnp.clip(t - 1.0, 0.0, 2.0)  # kinks at samples 25 and 75

    _, axes = bikejax.plot.rider_manoeuvre(BIKE, 5.0, lane=lane)
    rider = bikejax.RiderController(bikejax.rider_gains(BIKE, 5.0), reference=lane)
    A = np.asarray(bikejax.state_space(bikejax.Bicycle(BIKE, controller=rider), 5.0)[0])
    b = np.asarray(rider.command_input(BIKE, 5.0))
    truth = scipy.integrate.solve_ivp(
        lambda t, x: A @ x + b * float(lane(t)), (0.0, 8.0), np.zeros(8), "DOP853", times, rtol=1e-12, atol=1e-14
    ).y.T
    np.testing.assert_allclose(ydata(axes[0].lines[1]), truth[:, 7], atol=1e-8)  # lateral position, linear
    np.testing.assert_allclose(ydata(axes[1].lines[1]), np.degrees(truth[:, 0]), atol=1e-6)
    np.testing.assert_allclose(ydata(axes[1].lines[0]), np.degrees(run.roll))  # the nonlinear run's roll
    np.testing.assert_allclose(ydata(axes[2].lines[0]), np.cos(times))  # its steer torque
    assert axes[0].get_ylabel() == "lateral position of the front contact [m]" and axes[0].get_title().endswith("(ok)")
