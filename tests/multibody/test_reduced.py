"""The equations of motion in partitioned coordinates, written once (`_multibody/reduced.py`).

Independent truth: NumPy for the vector ops of both backends, each instantiation against
the other, and the operation count of the reverse pass (the reason for the array form).
The accelerations against the absolute-coordinate reference and the JVP against
differences are in tests/simulate/test_integrate.py.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bikejax
from bikejax._core import array_ops, tuple_ops
from bikejax._multibody import reduced

RIG = reduced.rig(bikejax.to_multibody(bikejax.benchmark()))
SPIN = 5.0 / 0.3


def test_both_backends_compute_every_op_as_numpy():
    rng = np.random.default_rng(0)
    a, b, m, n = rng.normal(size=3), rng.normal(size=3), rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    s, angle, axis = rng.normal(), rng.normal(), a / np.linalg.norm(a)
    c, d = np.cos(angle), np.sin(angle)
    skew = np.cross(axis, np.eye(3)).T
    cases = {  # op -> (its use, NumPy's value)
        "add": (lambda o: o.add(o.vec(a), o.vec(b), o.vec(a)), 2 * a + b),
        "sub": (lambda o: o.sub(o.vec(a), o.vec(b)), a - b),
        "scale": (lambda o: o.scale(s, o.vec(a)), s * a),
        "dot": (lambda o: o.dot(o.vec(a), o.vec(b)), a @ b),
        "cross": (lambda o: o.cross(o.vec(a), o.vec(b)), np.cross(a, b)),
        "column": (lambda o: o.column(o.mat(m), 1), m[:, 1]),
        "transpose": (lambda o: o.transpose(o.mat(m)), m.T),
        "matvec": (lambda o: o.matvec(o.mat(m), o.vec(a)), m @ a),
        "matmul": (lambda o: o.matmul(o.mat(m), o.mat(n)), m @ n),
        "congruence": (lambda o: o.congruence(o.mat(m), o.mat(n)), m @ n @ m.T),
        "rot_x": (lambda o: o.rot_x(angle), [[1, 0, 0], [0, c, -d], [0, d, c]]),
        "rot_y": (lambda o: o.rot_y(angle), [[c, 0, d], [0, 1, 0], [-d, 0, c]]),
        "rot_z": (lambda o: o.rot_z(angle), [[c, -d, 0], [d, c, 0], [0, 0, 1]]),
        "axis_rotation": (
            lambda o: o.axis_rotation(o.vec(axis), angle),
            c * np.eye(3) + d * skew + (1 - c) * np.outer(axis, axis),
        ),
        "weighted_sum": (lambda o: o.weighted_sum((s, 0.0, 1.0), [o.vec(a), o.vec(b), o.ZERO]), s * a),
        "combine": (
            lambda o: o.combine((s, 2.0), [o.collect([o.vec(a), o.vec(b)]), o.collect([o.vec(b), o.EZ])]),
            np.stack([s * a + 2 * b, s * b + [0, 0, 2]]),
        ),
        "each, total, scalars, mats": (
            lambda o: o.total(
                o.each(
                    lambda k, j, v: k * o.dot(v, o.matvec(j, v)),
                    o.scalars(b[:2]),
                    o.mats(np.stack([m, n])),
                    o.collect([o.vec(a), o.vec(a)]),
                )
            ),
            b[0] * a @ m @ a + b[1] * a @ n @ a,
        ),
        "solve": (lambda o: o.solve(tuple(tuple(row) for row in m), tuple(a)), np.linalg.solve(m, a)),
    }
    for name, (use, expected) in cases.items():
        for ops in (tuple_ops, array_ops):
            value = np.array(use(ops), dtype=float)
            np.testing.assert_allclose(value, expected, rtol=1e-13, atol=1e-15, err_msg=f"{name}, {ops.__name__}")


@pytest.mark.parametrize("mode", ["driven", "coast"])
@pytest.mark.slow
def test_tuple_and_array_forms_of_the_one_source_agree(mode):
    """On random states: derivative, rates and the front height in both forms to 1e-13;
    Kane's mass matrix and forces (`mass_matrix_and_forces`) give the derivative's rates."""
    n = reduced.state_size(mode)
    rng = np.random.default_rng(3)
    ys = rng.normal(size=(4, n)) * np.array([1, 1, 2, 0.3, 0.4, 0, 3, 3, 1, 1, 5][:n])
    spins = SPIN + rng.normal(size=4)
    tau = jnp.array([0.3, -0.2])

    @jax.jit
    @jax.vmap
    def forms(y, spin):
        y = y.at[reduced.PITCH].set(reduced.solve_pitch(RIG, y[reduced.LEAN], y[reduced.STEER], 0.0, 12)[0])
        heights = [
            f(RIG, y[reduced.LEAN], y[reduced.STEER], y[reduced.PITCH] + 0.01)
            for f in (reduced.front_height, lambda *a: reduced._front_height(array_ops, *a))
        ]
        mass, forces = reduced.mass_matrix_and_forces(RIG, y, spin, mode)
        return (
            (
                reduced.derivative(RIG, tuple(y), spin, (tau[0], tau[1]), mode),
                reduced.derivative_arrays(RIG, y, spin, tau, mode),
            ),
            (reduced.rates(RIG, tuple(y), spin, mode), reduced._rates_arrays(RIG, y, spin, mode)),
            tuple(heights),
            (jnp.linalg.solve(mass, forces.at[:2].add(tau)), reduced.derivative_arrays(RIG, y, spin, tau, mode)[8:]),
        )

    for name, (fast, array) in zip(("derivative", "rates", "front height", "Kane"), forms(ys, spins)):
        scale = np.max(np.abs(array))
        assert np.max(np.abs(np.asarray(fast) - np.asarray(array))) < 1e-13 * scale, name


@pytest.mark.slow
def test_reverse_pass_is_that_of_the_array_form():
    """XLA compiles the reverse pass of the tuple form pathologically slowly, so the
    derivative's custom JVP is the array form's: its transposed linearization has 2233
    operations (a deterministic stand-in for compile time); without the custom JVP, that
    of the tuple form has 6797."""
    y = jnp.zeros(10).at[reduced.LEAN_RATE].set(0.5)
    state = lambda x: tuple(x[i] for i in range(10))  # noqa: E731
    linear = jax.linearize(lambda x: reduced.derivative(RIG, state(x), SPIN, (0.0, 0.0), "driven"), y)[1]
    size = len(jax.make_jaxpr(jax.linear_transpose(linear, y))(jnp.ones(10)).jaxpr.eqns)
    assert size < 2500, size
