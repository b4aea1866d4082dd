"""The drawn geometry of the animation, its frame count, the linear mode runs, and one GIF."""

import math

import numpy as np
import pytest

import bikejax
from bikejax.plot import animate, animation_frames, mode_run, save_animation


@pytest.fixture(scope="module")
def bike():
    return bikejax.benchmark()


@pytest.fixture(scope="module")
def weave(bike):
    return mode_run(bike, 3.0, "weave", amplitude=0.1, samples=61)


def test_upright_bicycle_stands_on_its_wheels(bike):
    run = mode_run(bike, 5.0, "weave", amplitude=1e-12, duration=1.0, samples=5)
    f = animation_frames(run, bike, fps=2)
    rR, rF = float(bike.rR), float(bike.rF)
    np.testing.assert_allclose(f.rear_centre[0], [0.0, 0.0, -rR], atol=1e-9)
    np.testing.assert_allclose(f.front_centre[0], [float(bike.w), 0.0, -rF], atol=1e-9)
    np.testing.assert_allclose(f.rear_contact[0], [0.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(f.front_contact[0], [float(bike.w), 0.0, 0.0], atol=1e-9)
    # the steer axis leans back by lam and passes the trail c behind the front contact
    np.testing.assert_allclose(f.steer_axis[0], [math.sin(bike.lam), 0.0, math.cos(bike.lam)], atol=1e-9)
    axis_at_ground = f.head[0] + (-f.head[0, 2] / f.steer_axis[0, 2]) * f.steer_axis[0]
    assert axis_at_ground[0] == pytest.approx(float(bike.w + bike.c), abs=1e-9)
    np.testing.assert_allclose(f.front_mass[0][[0, 2]], [float(bike.xH), float(bike.zH)], atol=1e-9)


def test_frame_count_and_times_follow_duration_frame_rate_and_slow_motion(weave, bike):
    duration = float(weave.t[-1])
    f = animation_frames(weave, bike, fps=10, slow_motion=2.0)
    assert len(f.t) == math.floor(duration * 20 + 1e-9) + 1
    np.testing.assert_allclose(np.diff(f.t), 0.05)


def test_contacts_stay_on_the_ground_and_wheels_keep_their_radii_while_leaning(weave, bike):
    f = animation_frames(weave, bike, fps=10)
    assert np.ptp(f.rear_contact[:, 1]) > 0.01  # it weaves
    np.testing.assert_allclose(f.rear_contact[:, 2], 0.0, atol=1e-9)
    np.testing.assert_allclose(f.front_contact[:, 2], 0.0, atol=1e-9)
    for centre, contact, axle, r in (
        (f.rear_centre, f.rear_contact, f.rear_axle, bike.rR),
        (f.front_centre, f.front_contact, f.front_axle, bike.rF),
    ):
        np.testing.assert_allclose(np.linalg.norm(centre - contact, axis=1), float(r), rtol=1e-9)
        np.testing.assert_allclose(np.sum((centre - contact) * axle, axis=1), 0.0, atol=1e-9)  # in the wheel plane
    # drawn from the mode's roll: the rear frame leans by it
    lean = np.arcsin(np.clip(f.rear_axle[:, 2], -1, 1))
    np.testing.assert_allclose(np.abs(lean), np.abs(np.interp(f.t, weave.t, weave.roll)), atol=1e-9)


def test_mode_run_solves_the_linear_equations(bike):
    weave = mode_run(bike, 3.0, "weave", amplitude=0.1, samples=4001)
    M, C1, K0, K2, g = (np.asarray(m) for m in bikejax.linear_model(bike))
    v = 3.0
    t, q = np.asarray(weave.t), np.stack([weave.roll, weave.steer], -1)
    dt = t[1] - t[0]
    qd = np.gradient(q, dt, axis=0, edge_order=2)
    np.testing.assert_allclose(qd[2:-2], np.stack([weave.roll_rate, weave.steer_rate], -1)[2:-2], atol=1e-5)
    qdd = np.gradient(np.stack([weave.roll_rate, weave.steer_rate], -1), dt, axis=0, edge_order=2)
    residual = qdd @ M.T + v * qd @ C1.T + q @ (g * K0 + v * v * K2).T
    assert np.max(np.abs(residual[2:-2])) < 1e-4 * np.max(np.abs(q @ (g * K0).T))
    assert np.max(np.maximum(np.abs(weave.roll), np.abs(weave.steer))) == pytest.approx(0.1)
    # yaw rate (v delta + c delta') cos(lam) / w (Meijaard 2007)
    yaw_rate = (v * np.asarray(weave.steer) + float(bike.c) * np.asarray(weave.steer_rate)) * math.cos(bike.lam)
    np.testing.assert_allclose(np.gradient(weave.heading, dt)[2:-2], (yaw_rate / float(bike.w))[2:-2], atol=1e-5)


def test_animation_has_one_frame_per_frame_time_and_plays_in_jupyter(bike):
    run = mode_run(bike, 6.0, "capsize", amplitude=0.1, duration=0.5, samples=11)
    anim = animate(run, bike, fps=4, follow=False)
    html = anim.to_jshtml()
    assert html.count("data:image/png;base64") == len(animation_frames(run, bike, fps=4).t) == 3


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda b, r: animation_frames(r, b, fps=0), "fps must be > 0"),
        (lambda b, r: animation_frames(r, b, slow_motion=math.nan), "slow_motion must be finite"),
        (lambda b, r: animation_frames("run", b), "run must be a Trajectory"),
        (lambda b, r: animation_frames(r, "bike"), "bike must be a Benchmark or Multibody"),
        (lambda b, r: mode_run(b, 3.0, "wobble"), "mode must be one of"),
        (lambda b, r: mode_run(b, -3.0), "speed must be > 0"),
    ],
)
def test_bad_arguments_are_named(bike, weave, call, match):
    with pytest.raises((ValueError, TypeError), match=match):
        call(bike, weave)


@pytest.mark.slow
def test_gif_of_a_nonlinear_run(tmp_path, bike):
    from PIL import Image

    run = bikejax.simulate(bike, 4.6, 1.0, roll_rate=0.5, saveat=51)
    anim = animate(run, bike, fps=10)
    with pytest.raises(ValueError, match="must end in .gif or .mp4"):
        save_animation(anim, tmp_path / "run.avi")
    with Image.open(save_animation(anim, tmp_path / "run.gif")) as gif:
        assert gif.n_frames == 11
