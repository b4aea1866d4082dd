"""A candidate form of the equations of motion: straight-line code generated with sympy, measured.

    python benchmarks/straight_line.py [--quick] [--json FILE] [--symmetric] [--jvp-timeout S]

Derives the reduced equations of `_multibody/reduced.py` symbolically (the same
coordinates, kinematics and Kane's equations: per angle rate the partial velocities of the
four mass centres and of the front wheel's contact point, the dependent rates by Cramer's
rule, the accelerations at zero independent accelerations from the derivatives of the
partial velocities along the rates), eliminates common subexpressions, writes a plain
`jax.numpy` module to a temporary directory and imports it. Then, in this process, against
`reduced.derivative` (coasting, the benchmark bicycle, the Rig traced):

* the largest relative difference of the two right-hand sides on random states;
* the operation counts (jaxpr equations) of the right-hand side and of its JVP;
* compile times of the right-hand side single and (full mode) batched (`jit(vmap)`, 1024
  states), and the time per evaluation;
* full mode: the compile time of the batched forward-mode Jacobian (`jit(vmap(jacfwd))`),
  each form in a subprocess under a time limit (`--jvp-timeout`, 300 s), so that a compile
  that does not finish is reported as such.

`--symmetric` makes the lateral entries of the Rig structural zeros (a bicycle symmetric
about its plane), for a smaller graph. `docs/equations_of_motion.md` gives the figures and
the conclusion. Needs sympy (the test extra).
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ANGLES = ("yaw", "lean", "steer", "pitch", "rear_spin", "front_spin")
POSE_ANGLES = ANGLES[:4]  # the points and axes depend on these; the spins turn the wheels' inertia only
DEPENDENT = (0, 3, 5)  # yaw, pitch, front spin among the six angle rates
INDEPENDENT = (1, 2, 4)  # lean, steer, rear spin


def _symbols(sp: Any, symmetric: bool) -> dict[str, Any]:
    """The Rig's entries as symbols, named as the generated code reads them; `symmetric`:
    the lateral entries (y offsets, products of inertia with y) are structural zeros."""
    lateral = lambda name: sp.Integer(0) if symmetric else sp.Symbol(name)  # noqa: E731
    s: dict[str, Any] = {"R_r": sp.Symbol("R_r"), "R_f": sp.Symbol("R_f"), "g": sp.Symbol("g")}
    s["mass"] = [sp.Symbol(f"m_{i}") for i in range(4)]
    s["inertia"] = [
        sp.Matrix(
            3, 3, lambda a, b, i=i: (lateral if (a == 1) != (b == 1) else sp.Symbol)(f"J_{i}_{min(a, b)}{max(a, b)}")
        )
        for i in range(4)
    ]
    for name in ("steer_axis", "rear_axle_to_g2", "g2_to_head", "head_to_g3", "g3_to_front_axle"):
        s[name] = sp.Matrix([(lateral if k == 1 else sp.Symbol)(f"{name}_{k}") for k in range(3)])
    return s


def _rotation(sp: Any, axis: int, angle: Any) -> Any:
    c, s = sp.cos(angle), sp.sin(angle)
    if axis == 0:
        return sp.Matrix([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == 1:
        return sp.Matrix([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return sp.Matrix([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _axis_rotation(sp: Any, axis: Any, angle: Any) -> Any:
    """Rodrigues' rotation by `angle` about the unit vector `axis`."""
    c, s = sp.cos(angle), sp.sin(angle)
    skew = sp.Matrix([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return c * sp.eye(3) + s * skew + (1 - c) * axis * axis.T


def _wheel_contact(sp: Any, centre: Any, axle: Any, radius: Any) -> Any:
    """The lowest point of a knife-edge wheel of this radius, centre and axle direction."""
    lift = sp.Matrix([0, 0, 1]) - axle[2] * axle
    return centre - radius / sp.sqrt(lift.dot(lift)) * lift


class _Model:
    """The bodies and the front contact of the bicycle, as sympy expressions of the angles."""

    def __init__(self, sp: Any, s: dict[str, Any], q: dict[str, Any]) -> None:
        leaned = _rotation(sp, 0, q["lean"])  # at zero yaw
        rear = leaned * _rotation(sp, 1, q["pitch"])
        front = rear * _axis_rotation(sp, s["steer_axis"], q["steer"])
        rear_centre = s["R_r"] * leaned[:, 2]  # the lift of a disc on the ground
        g2 = rear_centre + rear * s["rear_axle_to_g2"]
        head = g2 + rear * s["g2_to_head"]
        g3 = head + front * s["head_to_g3"]
        front_centre = g3 + front * s["g3_to_front_axle"]
        self.front_frame = front
        self.centres = [rear_centre, g2, g3, front_centre]
        self.attitudes = [
            rear * _rotation(sp, 1, q["rear_spin"]),
            rear,
            front,
            front * _rotation(sp, 1, q["front_spin"]),
        ]
        self.contact = _wheel_contact(sp, front_centre, front[:, 1], s["R_f"])
        zero = sp.zeros(3, 1)
        ez = sp.Matrix([0, 0, 1])
        rear_axle, steer_axis, front_axle = leaned[:, 1], rear * s["steer_axis"], front[:, 1]
        points = [*self.centres, self.contact]

        def turn(axis: Any, pivot: Any, moving: tuple[int, ...]) -> tuple[list[Any], list[Any]]:
            """Point velocities and body angular velocities per unit rate of a rotation about
            `axis` through `pivot` of the points (4 centres, the contact) flagged 1."""
            velocities = [axis.cross(p - pivot) if flag else zero for p, flag in zip(points, moving)]
            return velocities, [axis if flag else zero for flag in moving[:4]]

        rolling = rear_axle.cross(rear_centre)  # the rear wheel rolling: the other bodies translate
        self.partials = [  # per angle rate: (velocities of the 4 centres and the contact, 4 angular velocities)
            turn(ez, zero, (1, 1, 1, 1, 1)),
            turn(sp.Matrix([1, 0, 0]), zero, (1, 1, 1, 1, 1)),
            turn(steer_axis, head, (0, 0, 1, 1, 1)),
            turn(rear_axle, zero, (1, 1, 1, 1, 1)),
            ([rolling] * 5, [rear_axle, zero, zero, zero]),
            turn(front_axle, front_centre, (0, 0, 0, 1, 1)),
        ]


def _derivative_along(sp: Any, expr: Any, q: dict[str, Any], rates: list[Any]) -> Any:
    """d expr / dt of a vector that turns with the heading, the pose angles moving at
    `rates` (the six angle rates), at zero yaw: the yaw rate turns it about the vertical."""
    out = rates[0] * sp.Matrix([0, 0, 1]).cross(expr)
    return sum((sp.diff(expr, q[name]) * rates[i] for i, name in enumerate(POSE_ANGLES) if i), out)


def _cramer(sp: Any, columns: list[Any], b: Any) -> list[Any]:
    """x with sum_i x_i columns_i = b (a 3x3 system, Cramer's rule), with the symbol
    `inverse_det` for 1 / det [columns] (`_inverse_det`)."""
    c0, c1, c2 = columns
    rows = [c1.cross(c2), c2.cross(c0), c0.cross(c1)]
    return [row.dot(b) * sp.Symbol("inverse_det") for row in rows]


def _inverse_det(sp: Any, columns: list[Any]) -> Any:
    c0, c1, c2 = columns
    return 1 / c0.dot(c1.cross(c2))


Stage = tuple[str, list[str], list[tuple[str, Any]]]


def stages(sp: Any, symmetric: bool) -> list[Stage]:
    """(function name, its arguments, its outputs as (name, expression)) for each stage:
    expressions in the Rig's symbols, the arguments and the earlier outputs of the stage."""
    s = _symbols(sp, symmetric)
    q = {name: sp.Symbol(name) for name in ANGLES}
    model = _Model(sp, s, q)
    pose = [(f"centre_{b}_{k}", model.centres[b][k]) for b in range(4) for k in range(3)]
    pose += [(f"front_frame_{i}{j}", model.front_frame[i, j]) for i in range(3) for j in range(3)]

    # the dependent rates from the independent ones (rear spin: the coasting rate or the drive's)
    rate = [sp.Symbol(f"{name}_rate") for name in ANGLES]
    contact = [model.partials[i][0][4] for i in range(6)]
    dependent_columns = [contact[i] for i in DEPENDENT]
    given = sum((rate[i] * contact[i] for i in INDEPENDENT), sp.zeros(3, 1))
    rates_out = [("inverse_det", _inverse_det(sp, dependent_columns))]
    rates_out += [(f"{ANGLES[i]}_rate", x) for i, x in zip(DEPENDENT, _cramer(sp, dependent_columns, -given))]

    # Kane's equations; null-space columns: the angle rates per unit independent rate
    def weights(independent: int | None, dependent: list[Any]) -> list[Any]:
        w: list[Any] = [0] * 6
        if independent is not None:
            w[independent] = 1
        for d, x in zip(DEPENDENT, dependent):
            w[d] = x
        return w

    columns = [weights(i, _cramer(sp, dependent_columns, -contact[i])) for i in INDEPENDENT]
    velocity = lambda b, w: sum((w[i] * model.partials[i][0][b] for i in range(6) if w[i] != 0), sp.zeros(3, 1))  # noqa: E731
    angular = lambda b, w: sum((w[i] * model.partials[i][1][b] for i in range(6) if w[i] != 0), sp.zeros(3, 1))  # noqa: E731
    # accelerations at zero independent accelerations: sum_i d(partial_i)/dt rate_i + partial_d rate_d'
    bias = lambda p: sum((_derivative_along(sp, p[i], q, rate) * rate[i] for i in range(6)), sp.zeros(3, 1))  # noqa: E731
    dependent_acc = _cramer(sp, dependent_columns, -bias(contact))
    acc = weights(None, [sp.Symbol(f"{ANGLES[d]}_acceleration") for d in DEPENDENT])
    kane: list[tuple[str, Any]] = list(rates_out)
    kane += [(f"{ANGLES[d]}_acceleration", x) for d, x in zip(DEPENDENT, dependent_acc)]
    mass_matrix: list[list[Any]] = [[0] * 3 for _ in range(3)]
    force: list[Any] = [0] * 3
    for b in range(4):
        m, attitude = s["mass"][b], model.attitudes[b]
        inertia = attitude * s["inertia"][b] * attitude.T
        omega = angular(b, rate)
        acceleration = bias([p[0][b] for p in model.partials]) + velocity(b, acc)
        alpha = bias([p[1][b] for p in model.partials]) + angular(b, acc)
        applied = m * (sp.Matrix([0, 0, -s["g"]]) - acceleration)
        inertial = -(inertia * alpha + omega.cross(inertia * omega))
        for k, wk in enumerate(columns):
            vk, ok = velocity(b, wk), angular(b, wk)
            force[k] += vk.dot(applied) + ok.dot(inertial)
            for j, wj in enumerate(columns[: k + 1]):
                mass_matrix[k][j] += m * vk.dot(velocity(b, wj)) + ok.dot(inertia * angular(b, wj))
    kane += [(f"mass_{k}{j}", mass_matrix[k][j]) for k in range(3) for j in range(k + 1)]
    kane += [(f"force_{k}", force[k]) for k in range(3)]
    pose_args = ["lean", "steer", "pitch"]
    rate_args = [*pose_args, "lean_rate", "steer_rate", "rear_spin_rate"]
    kane_args = [*pose_args, "rear_spin", "front_spin", "lean_rate", "steer_rate", "rear_spin_rate"]
    return [
        ("front_height", pose_args, [("height", model.contact[2])]),
        ("pose", pose_args, pose),
        ("dependent_rates", rate_args, rates_out),
        ("kane", kane_args, kane),
    ]


def _parameter(name: str) -> str:
    """The generated code's read of a Rig entry named by `_symbols`."""
    if name.startswith("m_"):
        return f"r.mass[{name[2:]}]"
    if name.startswith("J_"):
        body, pair = name[2:].split("_")
        return f"r.inertia[{body}, {pair[0]}, {pair[1]}]"
    scalars = {"R_r": "r.radii[0]", "R_f": "r.radii[1]", "g": "r.g"}
    if name in scalars:
        return scalars[name]
    field, k = name.rsplit("_", 1)
    return f"r.{field}[{k}]"


def _emit(sp: Any, stage: Stage) -> str:
    """One generated function: the stage after common-subexpression elimination, its
    assignments in an order where each follows those it uses."""
    from sympy.printing.numpy import JaxPrinter

    name, args, outputs = stage
    printer = JaxPrinter({"fully_qualified_modules": True})
    replacements, reduced = sp.cse([e for _, e in outputs], symbols=sp.numbered_symbols("x"))
    assignments = dict(replacements)
    for (out, _), expr in zip(outputs, reduced):
        assignments[sp.Symbol(out)] = expr
    known = {sp.Symbol(a) for a in args}
    free = set().union(*(e.free_symbols for e in assignments.values())) - set(assignments) - known
    lines = [f"    {p.name} = {_parameter(p.name)}" for p in sorted(free, key=lambda p: p.name)]
    emitted: set[Any] = set()
    order: list[Any] = []
    for target in assignments:  # depth first, without recursion: the chains are long
        stack = [(target, False)]
        while stack:
            node, ready = stack.pop()
            if node in emitted:
                continue
            if ready:
                emitted.add(node)
                order.append(node)
                continue
            stack.append((node, True))
            stack.extend((d, False) for d in sorted(assignments[node].free_symbols, key=str) if d in assignments)
    for node in order:
        code = printer.doprint(assignments[node]).replace("jax.numpy.", "jnp.")
        lines.append(f"    {node.name} = {code}")
    result = ", ".join(f'"{out}": {out}' for out, _ in outputs)
    signature = ", ".join(["r", *args])
    return f"def {name}({signature}):\n" + "\n".join(lines) + f"\n    return {{{result}}}\n"


HEADER = '''"""Generated by benchmarks/straight_line.py (sympy {version}).

Straight-line code after common-subexpression elimination: {names}.
"""

# ruff: noqa
# mypy: ignore-errors
# fmt: off

import jax.numpy as jnp
'''


def generate(symmetric: bool) -> str:
    """The text of the generated module."""
    import sympy as sp

    all_stages = stages(sp, symmetric)
    names = ", ".join(f"`{name}`" for name, _, _ in all_stages)
    body = "\n\n".join(_emit(sp, stage) for stage in all_stages)
    return HEADER.format(version=sp.__version__, names=names) + "\n\n" + body


def load(symmetric: bool) -> Any:
    """The generated module, written to a temporary directory and imported."""
    path = Path(tempfile.mkdtemp()) / "generated_eom.py"
    path.write_text(generate(symmetric))
    spec = importlib.util.spec_from_file_location("generated_eom", path)
    module = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module


def _cramer3(a, b):
    """x with a x = b, 3x3 rows of scalars (Cramer's rule)."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    adj = (
        (a11 * a22 - a12 * a21, a02 * a21 - a01 * a22, a01 * a12 - a02 * a11),
        (a12 * a20 - a10 * a22, a00 * a22 - a02 * a20, a02 * a10 - a00 * a12),
        (a10 * a21 - a11 * a20, a01 * a20 - a00 * a21, a00 * a11 - a01 * a10),
    )
    inverse = 1.0 / (a00 * adj[0][0] + a01 * adj[1][0] + a02 * adj[2][0])
    return tuple((row[0] * b[0] + row[1] * b[1] + row[2] * b[2]) * inverse for row in adj)


def generated_rhs(module: Any):
    """y' of the coasting equations (a (11,) state) from the generated Kane's equations."""
    import jax.numpy as jnp

    def rhs(r, y):
        out = module.kane(r, *(y[i] for i in range(3, 11)))
        mass = [[out[f"mass_{max(k, j)}{min(k, j)}"] for j in range(3)] for k in range(3)]
        mass[1][1] = mass[1][1] + r.steer_inertia
        accelerations = _cramer3(mass, tuple(out[f"force_{k}"] for k in range(3)))
        rates = (out["yaw_rate"], y[8], y[9], out["pitch_rate"], y[10], out["front_spin_rate"])
        speed = r.radii[0] * (rates[3] + rates[4])
        values = (speed * jnp.cos(y[2]), speed * jnp.sin(y[2]), *rates, *accelerations)
        return jnp.stack(jnp.broadcast_arrays(*values))

    return rhs


def _setup(symmetric: bool, form: str):
    import jax
    import jax.numpy as jnp
    import numpy as np

    import bikejax
    from bikejax._multibody import reduced

    r = reduced.rig(bikejax.to_multibody(bikejax.benchmark()))
    y = np.random.default_rng(0).normal(size=(1024, 11)) * 0.3
    y[:, 10] += 15.0
    current = lambda r, y: reduced.derivative(r, tuple(y[i] for i in range(11)), y[10], (0.0, 0.0), "coast")  # noqa: E731
    rhs = generated_rhs(load(symmetric)) if form == "generated" else current
    return jax, jnp, r, jnp.asarray(y), rhs, current


def jacobian_compile(symmetric: bool, form: str) -> float:
    """Seconds to trace, compile and run `jit(vmap(jacfwd))` of one form on 256 states."""
    jax, _, r, y, rhs, _ = _setup(symmetric, form)
    from _timing import compile_time

    return compile_time(lambda: jax.jit(jax.vmap(jax.jacfwd(rhs, 1), (None, 0)))(r, y[:256]))


def operations(jaxpr: Any) -> int:
    """Equations of a jaxpr, those of the jaxprs inside its equations (custom rules, calls) counted in."""
    total = 0
    for eqn in jaxpr.eqns:
        inner = [v for v in eqn.params.values() if hasattr(v, "eqns") or hasattr(v, "jaxpr")]
        total += sum(operations(getattr(v, "jaxpr", v)) for v in inner) if inner else 1
    return total


def main() -> None:
    from _timing import best_time, compile_time, parser, report

    p = parser(__doc__.splitlines()[0])
    p.add_argument("--symmetric", action="store_true", help="lateral Rig entries as structural zeros")
    p.add_argument("--jvp-timeout", type=float, default=300.0, help="limit [s] of each Jacobian compile")
    p.add_argument("--jacobian-of", choices=("generated", "current"), help="internal: one Jacobian compile")
    args = p.parse_args()
    if args.jacobian_of:  # the subprocess of one Jacobian compile
        print(jacobian_compile(args.symmetric, args.jacobian_of))
        return
    start = time.perf_counter()
    jax, jnp, r, y, generated, current = _setup(args.symmetric, "generated")
    figures: dict[str, object] = {"symmetric": args.symmetric, "generate and import [s]": time.perf_counter() - start}
    for name, rhs in (("generated", generated), ("current", current)):
        figures[f"{name}: rhs operations"] = operations(jax.make_jaxpr(rhs)(r, y[0]).jaxpr)
        jvp = lambda r, y, rhs=rhs: jax.jvp(lambda y: rhs(r, y), (y,), (y,))[1]  # noqa: E731
        figures[f"{name}: JVP operations"] = operations(jax.make_jaxpr(jvp)(r, y[0]).jaxpr)
        single = jax.jit(rhs)
        figures[f"{name}: compile rhs single [s]"] = compile_time(lambda single=single: single(r, y[0]))
        figures[f"{name}: rhs single [us]"] = 1e6 * best_time(lambda single=single: single(r, y[0]), 20)
        if not args.quick:
            batched = jax.jit(jax.vmap(rhs, (None, 0)))
            figures[f"{name}: compile rhs batched [s]"] = compile_time(lambda batched=batched: batched(r, y))
            figures[f"{name}: rhs batch 1024 [us per state]"] = 1e6 * best_time(lambda b=batched: b(r, y), 5) / 1024
    a = jnp.stack([jax.jit(generated)(r, state) for state in y[:8]])
    b = jnp.stack([jax.jit(current)(r, state) for state in y[:8]])
    figures["largest relative difference generated - current"] = float(jnp.max(jnp.abs(a - b)) / jnp.max(jnp.abs(b)))
    if not args.quick:
        for form in ("generated", "current"):
            command = [sys.executable, __file__, "--jacobian-of", form] + ["--symmetric"] * args.symmetric
            try:
                done = subprocess.run(command, capture_output=True, text=True, timeout=args.jvp_timeout, check=True)
                figures[f"{form}: compile Jacobian batched [s]"] = float(done.stdout.split()[-1])
            except subprocess.TimeoutExpired:
                figures[f"{form}: compile Jacobian batched [s]"] = f"did not finish in {args.jvp_timeout:.0f} s"
    report(figures, args.json)


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).parent))
    main()
