"""Design objectives and the optimizer: gradients against central finite differences,
objectives against independent formulas, optima against brute-force grids."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bikejax
from bikejax import Multibody, to_benchmark, to_multibody
from bikejax._cli import main

NAMES = bikejax.Benchmark.names()


@functools.cache
def compiled(f):
    """(jit(jacrev(f)), jit(vmap(f))), compiled once per function."""
    return jax.jit(jax.jacrev(f)), jax.jit(jax.vmap(f))


def finite_difference(f, bike, names=NAMES, rel_step=1e-6):
    """Central differences of f(bike) (a scalar or array) in each parameter, one batched call."""
    base = {n: float(getattr(bike, n)) for n in bike.names()}
    steps = {n: rel_step * max(abs(base[n]), 1e-2) for n in names}
    columns = {n: np.full(2 * len(names), base[n]) for n in bike.names()}
    for k, n in enumerate(names):
        columns[n][2 * k] += steps[n]
        columns[n][2 * k + 1] -= steps[n]
    batch = jax.tree.unflatten(jax.tree.structure(bike), [jnp.asarray(columns[n]) for n in bike.names()])
    values = np.asarray(compiled(f)[1](batch))
    return np.array([(values[2 * k] - values[2 * k + 1]) / (2 * steps[n]) for k, n in enumerate(names)])


def gradient(f, bike, names=NAMES):
    g = compiled(f)[0](bike)
    return np.array([np.asarray(getattr(g, n)) for n in names])


def assert_gradient_matches(f, bike, rtol, names=NAMES):
    exact, fd = gradient(f, bike, names), finite_difference(f, bike, names)
    assert np.all(np.isfinite(exact))
    np.testing.assert_allclose(exact, fd, rtol=rtol, atol=rtol * np.max(np.abs(exact)))


def weave_and_capsize(bike):
    return jnp.stack(bikejax.critical_speeds(bike))


def real_parts(bike):
    """Re(lambda) at 1, 4 and 7 m/s, columns weave, capsize, castor."""
    return jnp.real(bikejax.eigenvalues(bike, jnp.array([1.0, 4.0, 7.0]))[:, jnp.array([0, 2, 3])]).ravel()


@pytest.fixture(scope="module")
def bikes():
    return {"benchmark": bikejax.benchmark(), "riderless": bikejax.riderless()}


@pytest.mark.parametrize("name", ["benchmark", "riderless"])
@pytest.mark.slow
def test_critical_speed_gradients_match_finite_differences(bikes, name):
    assert_gradient_matches(weave_and_capsize, bikes[name], 1e-6)


@pytest.mark.parametrize("name", ["benchmark", "riderless"])
@pytest.mark.slow
def test_eigenvalue_real_part_gradients_match_finite_differences(bikes, name):
    assert_gradient_matches(real_parts, bikes[name], 1e-6)


def edge_trail(bike):
    """Bisection on the trail for the edge where the benchmark's stable band closes."""
    lo, hi = -0.02, 0.0  # no band at lo, a band at hi
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        weave = float(bikejax.critical_speeds(bike.replace(c=mid)).weave)
        lo, hi = (lo, mid) if np.isfinite(weave) else (mid, hi)
    return hi


@pytest.mark.slow
def test_band_width_near_and_across_the_edge(bikes):
    bike = bikes["benchmark"]
    c_edge = edge_trail(bike)
    inside, outside = bike.replace(c=c_edge + 2e-4), bike.replace(c=c_edge - 2e-4)
    weave, capsize = (float(x) for x in bikejax.critical_speeds(inside))
    assert 0 < bikejax.band_width(inside) < 0.01
    assert float(bikejax.band_width(inside)) == pytest.approx(capsize - weave, rel=1e-14)
    assert np.isnan(float(bikejax.critical_speeds(outside).weave))  # no band: critical_speeds says NaN
    margin = float(bikejax.stability_margin(outside))
    assert float(bikejax.band_width(outside)) == -margin and 0 < margin < 0.1  # defined, small, continuous
    for near in (inside, outside):
        assert_gradient_matches(bikejax.band_width, near, 1e-6)


@pytest.mark.slow
def test_band_width_is_defined_without_crossings(bikes):
    no_weave = bikes["benchmark"].replace(c=-0.02)
    assert np.isnan(float(bikejax.critical_speeds(no_weave).weave))
    assert np.isfinite(float(bikejax.band_width(no_weave))) and bikejax.band_width(no_weave) < 0
    assert np.all(np.isfinite(gradient(bikejax.band_width, no_weave)))
    # a margin is what LAPACK says on a fine speed grid
    speeds = np.linspace(0, 10, 20001)
    lapack = np.linalg.eigvals(np.asarray(bikejax.state_matrix(no_weave, speeds))).real.max(-1).min()
    assert float(bikejax.stability_margin(no_weave)) == pytest.approx(lapack, abs=1e-4)


def damping_and_gain(bike):
    return jnp.stack([bikejax.weave_damping(bike, 5.0), bikejax.roll_steer_gain(bike, 5.0, 3.0)])


@pytest.mark.slow
def test_weave_damping_and_roll_gain_against_the_state_space(bikes):
    bike, speed = bikes["benchmark"], 5.0
    A = np.asarray(bikejax.state_matrix(bike, speed))
    eigs = np.linalg.eigvals(A)
    assert float(bikejax.weave_damping(bike, speed)) == pytest.approx(-eigs[np.abs(eigs.imag) > 0].real.max(), 1e-12)
    M = np.asarray(bikejax.canonical(bike)[0])
    B = np.concatenate([np.zeros(2), np.linalg.solve(M, [0.0, 1.0])])  # steer torque input
    for omega in (0.0, 3.0):
        H = np.linalg.solve(1j * omega * np.eye(4) - A, B)[0]  # roll output
        assert float(bikejax.roll_steer_gain(bike, speed, omega)) == pytest.approx(abs(H), rel=1e-12)
    assert_gradient_matches(damping_and_gain, bike, 1e-6)


def linear_run(bike, speed=5.0, push=0.5, t_final=2.0, dt=0.01):
    """Roll angle after a lateral push (initial roll rate [rad/s]): RK4 in lax.scan on the
    linear model, a stand-in for the nonlinear integrator with the same differentiability."""
    A = bikejax.state_matrix(bike, speed)

    def rk4(x, _):
        k1 = A @ x
        k2 = A @ (x + 0.5 * dt * k1)
        k3 = A @ (x + 0.5 * dt * k2)
        k4 = A @ (x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x, x[0]

    return jax.lax.scan(rk4, jnp.array([0.0, 0.0, push, 0.0]), None, length=round(t_final / dt))[1]


@pytest.mark.slow
def test_peak_roll_gradient_through_an_integrator(bikes):
    objective = functools.partial(bikejax.peak_roll, simulate=linear_run)
    assert 0.05 < float(objective(bikes["benchmark"])) < 0.5
    assert_gradient_matches(objective, bikes["benchmark"], 1e-4, names=("c", "lam", "mB", "xB", "zB", "IFyy"))


@pytest.mark.slow
def test_peak_roll_gradient_through_simulate(bikes):
    mb = to_multibody(bikes["benchmark"])

    def run(m):
        return bikejax.simulate(m, 4.0, 1.0, roll_rate=0.5, solver=bikejax.RK4(dt=0.01)).roll

    names = ("H_f", "m_2", "I_zz4")
    exact = jax.grad(lambda x: bikejax.peak_roll(mb.replace(**dict(zip(names, x))), run))(
        jnp.array([float(getattr(mb, n)) for n in names])
    )
    for k, n in enumerate(names):
        h = 1e-6 * abs(float(getattr(mb, n)))
        up, down = (float(bikejax.peak_roll(mb.replace(**{n: getattr(mb, n) + s}), run)) for s in (h, -h))
        assert float(exact[k]) == pytest.approx((up - down) / (2 * h), rel=1e-4)


def grid_best(objective, bike, names, bounds, n=41):
    """Brute force: the best objective on an n x n grid over the box, and the resolution
    (largest change of the objective between neighbouring grid points)."""
    axes = [np.linspace(*bounds[k], n) for k in names]
    mesh = np.meshgrid(*axes, indexing="ij")
    values = {k: np.full(mesh[0].size, float(getattr(bike, k))) for k in bike.names()}
    values |= {k: m.ravel() for k, m in zip(names, mesh)}
    batch = jax.tree.unflatten(jax.tree.structure(bike), [jnp.asarray(values[k]) for k in bike.names()])
    grid = np.asarray(jax.jit(jax.vmap(objective))(batch)).reshape(mesh[0].shape)
    resolution = max(np.max(np.abs(np.diff(grid, axis=a))) for a in range(len(names)))
    return grid.max(), resolution


@pytest.mark.parametrize(
    ("objective", "free", "bounds"),
    [
        (bikejax.band_width, ("c", "IFyy"), {"c": (0.02, 0.10), "IFyy": (0.2, 0.3)}),
        (lambda b: bikejax.weave_damping(b, 5.0), ("c", "xH"), {"c": (0.02, 0.15), "xH": (0.8, 1.0)}),
    ],
    ids=["band-width", "weave-damping"],
)
@pytest.mark.slow
def test_optimize_improves_stays_valid_and_beats_a_grid(bikes, objective, free, bounds):
    bike = bikes["benchmark"].replace(IFxx=0.16)  # room for IFyy up to 0.32 (triangle inequality)
    result = bikejax.optimize(bike, objective, free, bounds=bounds, steps=250, maximize=True)
    start, best = float(objective(bike)), result.value
    assert best > start + 0.1 and result.status in (bikejax.RESULTS.converged, bikejax.RESULTS.max_steps)
    assert result.history.objective[0] == pytest.approx(start) and result.history.objective[-1] == best
    for k in free:
        path = result.history.parameters[k]
        assert np.all((path > bounds[k][0]) & (path < bounds[k][1]))
    result.bike.validate()
    grid, resolution = grid_best(objective, bike, free, bounds)
    assert grid <= best + resolution


@pytest.mark.slow
def test_optimize_target_weave_speed_and_active_triangle_inequality(bikes):
    # self-stable from 3 m/s: the riderless bicycle's IFyy = 2 IFxx, so IFyy cannot grow
    bike = bikes["riderless"]
    result = bikejax.optimize(bike, bikejax.weave_speed_error, ["c", "lam", "IFyy"], steps=300)
    assert float(bikejax.critical_speeds(result.bike).weave) == pytest.approx(3.0, abs=1e-3)
    assert np.all(result.history.parameters["IFyy"] <= 2 * bike.IFxx + 1e-12)
    assert result.status is not bikejax.RESULTS.stalled


@pytest.mark.slow
def test_total_mass_constraint_and_no_recompilation(bikes):
    calls = []

    def objective(b):
        calls.append(1)  # runs only while tracing
        return bikejax.weave_speed_error(b)

    masses = ("mR", "mB", "mH", "mF")
    for bike, steps in ((bikes["riderless"], 3), (bikes["riderless"], 40), (bikes["benchmark"], 5)):
        result = bikejax.optimize(bike, objective, ["mF", "xH"], constraints=("total_mass",), steps=steps)
        assert sum(float(getattr(result.bike, m)) for m in masses) == pytest.approx(
            sum(float(getattr(bike, m)) for m in masses), rel=1e-14
        )
        assert result.bike.mB != bike.mB
    # traced once: one value_and_grad per point (its value is the domain check of a candidate),
    # the compiled program reused across calls, step counts and bicycles
    assert len(calls) == 1


@pytest.mark.slow
def test_multibody_trail_via_fork_offset_mirrors_the_benchmark(bikes):
    bike = bikes["benchmark"]
    mb = to_multibody(bike)
    sin, cos = np.sin(bike.lam), np.cos(bike.lam)
    c_bounds = (0.02, 0.15)
    h_bounds = tuple(sorted(bike.rF * sin - c * cos for c in c_bounds))  # H_f = rF sin(lam) - c cos(lam)
    by_c = bikejax.optimize(bike, bikejax.band_width, ["c"], bounds={"c": c_bounds}, steps=60, maximize=True)
    by_h = bikejax.optimize(mb, bikejax.band_width, ["H_f"], bounds={"H_f": h_bounds}, steps=60, maximize=True)
    assert isinstance(by_h.bike, Multibody)
    trail = (bike.rF * sin - by_h.history.parameters["H_f"]) / cos
    np.testing.assert_allclose(trail, by_c.history.parameters["c"], rtol=1e-9)
    np.testing.assert_allclose(by_h.history.objective, by_c.history.objective, rtol=1e-9)
    assert float(to_benchmark(by_h.bike).c) == pytest.approx(float(by_c.bike.c), rel=1e-9)


@pytest.mark.slow
def test_multibody_wheel_radius_keeps_the_geometry_and_matches_linearize(bikes):
    mb = to_multibody(bikes["benchmark"])
    result = bikejax.optimize(mb, bikejax.band_width, ["R_f", "m_4"], steps=20, maximize=True)
    opt = result.bike
    assert float(opt.z_G4) == float(opt.R_f) != float(mb.R_f) and result.value > float(bikejax.band_width(mb))
    for ours, exact in zip(bikejax.canonical(to_benchmark(opt)), bikejax.linearize(opt)):
        np.testing.assert_allclose(np.asarray(ours), np.asarray(exact), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"free": ["nosuch"]}, "unknown free parameter 'nosuch'"),
        ({"free": []}, "non-empty"),
        ({"free": ["c"], "bounds": {"c": (0.2, 0.1)}}, "bounds for c need lo < hi"),
        ({"free": ["mF"], "bounds": {"mF": (-1.0, 5.0)}}, "mF reach outside its physical range"),
        ({"free": ["lam"], "bounds": {"lam": (0.1, 2.0)}}, "lam reach outside"),
        ({"free": ["c"], "bounds": {"c": (0.1, 0.2)}}, "initial c = 0.08 is not inside"),
        ({"free": ["c"], "bounds": {"w": (1.0, 2.0)}}, "bounds given for w, which are not free"),
        ({"free": ["c"], "constraints": ("wheel",)}, "unknown constraint"),
        ({"free": ["mB"], "constraints": ("total_mass",)}, "mB takes up mass changes"),
    ],
)
def test_invalid_input_is_named(bikes, kwargs, message):
    with pytest.raises(ValueError, match=message):
        bikejax.optimize(bikes["benchmark"], bikejax.band_width, **kwargs)


def test_multibody_axle_positions_cannot_be_free(bikes):
    with pytest.raises(ValueError, match="z_G4 puts a wheel mass centre at its axle"):
        bikejax.optimize(to_multibody(bikes["benchmark"]), bikejax.band_width, ["z_G4"])


@pytest.mark.slow
def test_cli_optimize_prints_the_path_and_writes_a_file(tmp_path, capsys):
    out = tmp_path / "OptBenchmark.txt"
    argv = ["optimize", "--objective", "band-width", "--free", "c,IFyy", "--bounds", "c=0.02:0.15"]
    assert main([*argv, "--steps", "30", "--output", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "step" in printed and "status" in printed and f"wrote {out}" in printed
    optimized = bikejax.load(out)
    assert float(bikejax.band_width(optimized)) > float(bikejax.band_width(bikejax.benchmark())) + 0.3
    for bad, message in [
        (["--objective", "band-width", "--free", "c", "--bounds", "c=0.2"], "--bounds must be name=lo:hi"),
        (["--objective", "band-width", "--free", "q"], "unknown free parameter 'q'"),
    ]:
        assert main(["optimize", *bad, "--output", str(out)]) == 2
        assert message in capsys.readouterr().err
