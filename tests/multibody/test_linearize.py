"""Exact linearization of the multibody bicycle against the closed-form benchmark model."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import reference
from hypothesis import given, settings
from hypothesis import strategies as st

import bikejax
from bikejax import bicycle
from bikejax._multibody import linearize as _linearize

batched_linearize = jax.jit(jax.vmap(bikejax.linearize))


def _relative(a, b) -> float:
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def _to_multibody(bike):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # measured inertias break the triangle inequality
        return bikejax.to_multibody(bike)


@pytest.mark.slow
def test_benchmark_equals_meijaard_and_canonical():
    ref = reference("meijaard2007")
    bike = bikejax.benchmark()
    ours = bikejax.linearize(bikejax.to_multibody(bike))
    for name, matrix, closed in zip(("M", "C1", "K0", "K2"), ours, bikejax.canonical(bike)):
        assert _relative(matrix, ref[name]) < 1e-13, name
        assert _relative(matrix, closed) < 1e-11, name


@pytest.mark.slow
def test_measured_bicycles_equal_canonical(measured_bikes):
    """Every measured bicycle and the riderless one, linearized in one vmapped call (the
    measured files are scalars: load gives 0-d arrays, so single calls share one compile)."""
    names = list(measured_bikes)
    batch = jax.tree.map(lambda *x: jnp.stack([jnp.asarray(v, jnp.float64) for v in x]), *measured_bikes.values())
    ours = batched_linearize(_to_multibody(batch))
    closed = bikejax.canonical(batch)
    for i, name in enumerate(names):
        for label, a, b in zip(("M", "C1", "K0", "K2"), ours, closed):
            assert _relative(a[i], b[i]) < 1e-11, (name, label)
    # the batched call equals single calls, and single calls do not recompile
    before = None
    for i, bike in list(enumerate(measured_bikes.values()))[:3]:
        single = bikejax.linearize(_to_multibody(bike))
        before = before or bikejax.linearize._cache_size()
        for a, b in zip(ours, single):
            np.testing.assert_allclose(a[i], b, rtol=1e-14, atol=1e-14)
    assert bikejax.linearize._cache_size() == before


@pytest.mark.slow
def test_batched_linearize_calls_no_lapack(measured_bikes):
    """jaxlib 0.10.2's batched LAPACK calls deadlock XLA's CPU thread pool when as many run at
    once as it has threads (docs/xla_notes.md): the batched linearization must have none."""
    batch = jax.tree.map(lambda *x: jnp.stack([jnp.asarray(v, jnp.float64) for v in x]), *measured_bikes.values())
    assert "lapack" not in batched_linearize.lower(_to_multibody(batch)).as_text()


@st.composite
def bicycles(draw):
    """Random valid benchmark bicycles around the benchmark one."""
    f = lambda lo, hi: draw(st.floats(lo, hi, allow_nan=False))  # noqa: E731
    rR, rF, iR, iF = f(0.2, 0.45), f(0.2, 0.45), f(0.03, 0.1), f(0.03, 0.1)
    moments = lambda: (f(0.5, 2.0), f(0.5, 2.0))  # noqa: E731
    (bxx, bzz), (hxx, hzz) = moments(), moments()
    return bikejax.Benchmark(
        w=f(0.8, 1.4), c=f(-0.05, 0.2), lam=f(0.05, 0.6), g=9.81, rR=rR, mR=f(1, 5),
        IRxx=iR, IRyy=iR * f(1.2, 2.0), xB=f(0.1, 0.6), zB=f(-1.2, -0.5), mB=f(10, 100),
        IBxx=bxx, IByy=bxx + bzz, IBzz=bzz, IBxz=f(-0.4, 0.4) * min(bxx, bzz),
        xH=f(0.8, 1.0), zH=f(-0.9, -0.6), mH=f(1, 6), IHxx=0.05 * hxx, IHyy=0.05 * (hxx + hzz),
        IHzz=0.05 * hzz, IHxz=0.02 * f(-1, 1) * min(hxx, hzz), rF=rF, mF=f(1, 5),
        IFxx=iF, IFyy=iF * f(1.2, 2.0),
    )  # fmt: skip


@settings(max_examples=30, deadline=None)
@given(bicycles(), st.floats(-0.3, 0.3))
def test_random_bicycles_equal_canonical(bike, beta_offset):
    ours = bikejax.linearize(bikejax.to_multibody(bike, beta=bike.lam + beta_offset))
    for label, a, b in zip(("M", "C1", "K0", "K2"), ours, bikejax.canonical(bike)):
        assert _relative(a, b) < 1e-11, label


@pytest.mark.slow
def test_speed_dependence_is_exactly_polynomial():
    """The reduction at single (v, g) equals M, v C1, g K0 + v^2 K2 (an independent check of
    the separation, which uses (1, 0) and (0, 1))."""
    mb = bikejax.to_multibody(bikejax.riderless())
    m, c1, k0, k2 = bikejax.linearize(mb)[:4]
    reduce = jax.jit(lambda mb, v, g: _linearize._reduced(bicycle.parts(mb), mb, _linearize._static(
        bicycle.parts(mb), mb, bicycle.reference_state(mb, 0.0)[0]), v, g))  # fmt: skip
    for v, g in ((0.5, 9.81), (3.0, 1.62), (7.0, 0.0), (12.0, 20.0)):
        mv, cv, kv = reduce(mb, v, g)
        np.testing.assert_allclose(mv, m, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(cv, v * c1, rtol=1e-12, atol=1e-12 * v)
        np.testing.assert_allclose(kv, g * k0 + v**2 * k2, rtol=1e-12, atol=1e-12 * (g + v**2))


@pytest.mark.slow
def test_full_linearized_dae_reduces_to_the_same_matrices():
    """The 24-coordinate DAE, reduced here with NumPy, gives the same (roll, steer) model,
    and its ignorable coordinates (X, Y, heading, front wheel angle) do not couple back."""
    mb = bikejax.to_multibody(bikejax.benchmark())
    v = 4.5
    dae = jax.tree.map(np.asarray, bikejax.linearized_dae(mb, v))
    a, ap = dae.constraint_jacobian, dae.rate_jacobian
    rho_q = np.asarray(jax.jacfwd(lambda x: bicycle.roll_steer(mb, x))(dae.q))
    b = np.vstack([a, rho_q])
    basis = np.linalg.solve(b, np.vstack([np.zeros((22, 2)), np.eye(2)]))
    w = -np.linalg.solve(b, np.vstack([ap, np.zeros((2, 24))]))  # rho' = 0: roll, steer do not drift
    operator = dae.mass @ w @ w + dae.damping @ w + dae.stiffness
    m, c1, k0, k2 = (np.asarray(x) for x in bikejax.linearize(mb)[:4])
    np.testing.assert_allclose(basis.T @ dae.mass @ basis, m, rtol=1e-12)
    np.testing.assert_allclose(basis.T @ (dae.mass @ w + dae.damping) @ basis, v * c1, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(basis.T @ operator @ basis, 9.81 * k0 + v**2 * k2, rtol=1e-11, atol=1e-10)
    # ignorable directions: holonomic tangent vectors with no roll or steer
    _, s, vt = np.linalg.svd(np.vstack([a[:18], rho_q]))
    ignorable = vt[np.sum(s > 1e-10) :].T
    assert ignorable.shape[1] == 4
    assert np.max(np.abs(basis.T @ operator @ ignorable)) < 1e-10 * np.max(np.abs(operator))
    # the nominal multipliers balance the applied forces (a steady motion exists)
    forces = np.asarray(bicycle.applied_forces(mb, dae.q, dae.qdot))
    np.testing.assert_allclose(a.T @ dae.multipliers, forces, atol=1e-11)
    np.testing.assert_allclose(ap[:18], 0.0, atol=1e-14)  # constraints invariant along the motion


def test_eigenvalues_match_meijaard_table_2():
    ref = reference("meijaard2007")
    m, c1, k0, k2 = (np.asarray(x) for x in bikejax.linearize(bikejax.to_multibody(bikejax.benchmark()))[:4])
    for row in ref["eigenvalues"][1:]:
        v = row["v"]
        a = np.block(
            [[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(m, 9.81 * k0 + v**2 * k2), -np.linalg.solve(m, v * c1)]]
        )
        eig = np.linalg.eigvals(a)
        real = np.sort(eig[np.abs(eig.imag) < 1e-9].real)
        weave = eig[eig.imag > 1e-9][0]
        assert real[0] == pytest.approx(row["castering"], abs=1e-12)
        assert real[1] == pytest.approx(row["capsize"], abs=1e-12)
        assert (weave.real, weave.imag) == pytest.approx(tuple(row["weave"]), abs=1e-12)
