"""Compiled batched derivatives equal the derivative taken element by element without jit.

Guards against the fault recorded in docs/xla_notes.md: under `jit(vmap(...))` the
derivative of `jnp.hypot` inside the kinematics once came out wrong on XLA CPU, while the
same derivative evaluated primitive by primitive was right. Every package function that
calls hypot, sqrt, rsqrt, cbrt, arctan2 or a norm (found by parsing the package, so a new
one cannot slip through) is either checked here, through a function that reaches it, in
forward and reverse mode, or listed in EXEMPT with the reason.
"""

import ast
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bikejax
from bikejax import bicycle
from bikejax._core import rotations
from bikejax._multibody import bodies as mbd
from bikejax._multibody import reduced, slip
from bikejax._multibody.pitch import upright_pitch

MB = bikejax.to_multibody(bikejax.benchmark())
RIG = reduced.rig(MB)
Q0, _ = bicycle.reference_state(MB, 0.0)
QDOT5 = bicycle.reference_state(MB, 5.0)[1]
BENCH = bikejax.benchmark()
DESIGN = ("c", "lam", "mB", "xB", "zB", "IFyy")  # benchmark parameters varied below


def _around_zero(d, half_width):
    """Sampler: uniform in +-half_width, the first point exactly zero (the reference
    configuration, where entries of the rotation matrices vanish exactly)."""

    def sample(rng, n):
        x = rng.uniform(-half_width, half_width, (n, d))
        x[0] = 0.0
        return x

    return sample


def _designs(rng, n):
    return np.array([getattr(BENCH, k) for k in DESIGN]) * rng.uniform(0.9, 1.1, (n, len(DESIGN)))


def _benchmark(x):
    return BENCH.replace(**{name: x[k] for k, name in enumerate(DESIGN)})


def _eigenvalues(x):
    roots = bikejax.eigenvalues(_benchmark(x), jnp.array([5.0]))
    return jnp.concatenate([roots.real.ravel(), roots.imag.ravel()])


def _critical_speeds(x):
    return jnp.stack(bikejax.critical_speeds(_benchmark(x)))


def _disc(x):  # the rear wheel at attitude x[:3] (its axle is the body z axis), centre x[3:6]
    wheel = jax.tree.map(lambda a: a[0], bicycle.parts(MB).bodies)
    axle, up = jnp.array([0.0, 0.0, 1.0]), jnp.array([0.0, 0.0, 1.0])
    q = jnp.concatenate([x[3:6], x[:3]])
    contact = mbd.disc_contact_point(x[3:6], mbd.attitude(wheel, x[:3]) @ axle, 0.3, up)
    return jnp.concatenate([contact, mbd.disc_height(wheel, q, axle, 0.3, up)[None]])


LEANING = bikejax.split_rider(
    BENCH, bikejax.LeaningRider(mass=50.0, x=0.3, z=-1.1, Ixx=1.5, Iyy=1.5, Izz=0.6, Ixz=0.3, axis_z=-0.95)
)
Q_LEANING, _ = bicycle.reference_state(LEANING, 0.0)
MOORE = bikejax.benchmark_to_moore2012(BENCH)
GEOMETRY = ("rr", "rf", "d1", "d2", "d3")


def _moore_geometry(x):
    bench = bikejax.moore2012_to_benchmark(
        MOORE.replace(**{n: getattr(MOORE, n) + x[k] for k, n in enumerate(GEOMETRY)})
    )
    return jnp.stack([bench.w, bench.c, bench.lam])


TYRE = bikejax.LinearTyre(cornering=11.46, camber=0.573, aligning=0.021, relaxation=0.175)
SLIP_RIG = RIG._replace(tyres=bikejax.Tyres(TYRE))
SLIP_Y0 = jnp.zeros(16).at[reduced.PITCH].set(upright_pitch(RIG, 0.0, 0.0)[0])  # upright, then the slip states


def _tyre_outputs(x):  # slip and camber angles and normal loads of a driven run at 5 m/s
    y = SLIP_Y0 + x
    return reduced.tyre_outputs(SLIP_RIG, tuple(y[i] for i in range(16)), 5.0 / MB.R_r, (0.0, 0.0), "driven").ravel()


# name: (function of a flat vector, the functions it reaches, sampler (rng, n) -> (n, d))
CASES = {
    "rotation_angles": (
        lambda x: mbd.rotation_angles(rotations.rotation(x)),
        {"rotation_angles"},
        _around_zero(3, 1.2),
    ),
    "coordinates": (
        lambda x: reduced.coordinates(RIG, x),
        {"coordinates", "_pose"},
        _around_zero(8, 0.6),
    ),
    "front_height_arrays": (  # the array backend of the one source
        lambda x: reduced.front_height_arrays(RIG, x[0], x[1], x[2]),
        {"_pose", "_front_height"},
        _around_zero(3, 0.6),
    ),
    "roll_steer": (
        lambda x: bicycle.roll_steer(MB, Q0 + x),
        {"roll_steer"},
        _around_zero(24, 0.3),
    ),
    "lean_angle": (lambda x: bicycle.lean_angle(Q_LEANING + x), {"lean_angle"}, _around_zero(30, 0.3)),
    "steer_axis_tilt": (_moore_geometry, {"steer_axis_tilt"}, _around_zero(5, 0.02)),
    "disc": (_disc, {"disc_height", "disc_contact_point"}, _around_zero(6, 0.8)),
    "wheel_kinematics": (
        lambda x: slip.wheel_kinematics(bicycle.parts(MB), Q0 + x, QDOT5).ravel(),
        {"wheel_kinematics"},
        _around_zero(24, 0.3),
    ),
    "tyre_outputs": (_tyre_outputs, {"_tyre_laws", "_front_lateral"}, _around_zero(16, 0.3)),
    "eigenvalues": (
        _eigenvalues,
        {"_quartic_mode_roots", "_largest_cubic_root", "_safe_sqrt"},
        _designs,
    ),
    "critical_speeds": (
        _critical_speeds,
        {"_safe_sqrt_nan", "_safe_sqrt"},
        _designs,
    ),
}
EXEMPT = {
    "_step": "the optimizer's gradient norm for its stopping test; never differentiated",
    "error_norm": "the adaptive integrator's step-size control (moved to _core with the RK code); never differentiated",
    "_closes": "a validity rule of Moore's geometry (a boolean); never differentiated",
    "_exact_range_one": "the sqrt of a_0's roots in v^2 only seeds the Newton polish, under stop_gradient (_polish)",
}
SUSPECT = {"hypot", "sqrt", "rsqrt", "cbrt", "arctan2", "norm"}


def _users_of_suspect_functions() -> set[str]:
    """Names of the functions (outermost def) of the model layers (`_core`, `_parameters`,
    `_linear`, `_multibody`, where the miscompile was seen) that call a SUSPECT function."""
    names = set()
    package = pathlib.Path(bikejax.__file__).parent
    for path in (
        p for area in ("_core", "_parameters", "_linear", "_multibody") for p in (package / area).rglob("*.py")
    ):
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.FunctionDef | ast.ClassDef):
                calls = [c for c in ast.walk(node) if isinstance(c, ast.Call) and isinstance(c.func, ast.Attribute)]
                if any(c.func.attr in SUSPECT for c in calls):
                    names.add(node.name)
    return names


def test_every_user_of_hypot_like_functions_is_checked():
    covered = set().union(*(reached for _, reached, _ in CASES.values())) | set(EXEMPT)
    assert _users_of_suspect_functions() <= covered


@pytest.mark.parametrize("name", list(CASES))
@pytest.mark.slow
def test_jit_vmap_derivatives_equal_unjitted_single_derivatives(name):
    f, _, sample = CASES[name]
    x = sample(np.random.default_rng(7), 4)
    for mode in (jax.jacfwd, jax.jacrev):
        batched = np.asarray(jax.jit(jax.vmap(mode(f)))(jnp.asarray(x)))
        single = np.stack([np.asarray(jax.jit(mode(f))(jnp.asarray(row))) for row in x[:2]])  # unbatched
        scale = np.max(np.abs(single))
        np.testing.assert_allclose(batched[:2], single, rtol=0, atol=1e-10 * scale, err_msg=f"{name} {mode.__name__}")
        assert np.all(np.isfinite(batched)), name
