"""The package's architecture, parsed from its source: layers import only downward, no
module imports the package itself, no private name crosses a module boundary; the public
namespace is pinned; importing starts no JAX backend."""

import ast
import pathlib
import subprocess
import sys

import pytest

import bikejax

PACKAGE = pathlib.Path(bikejax.__file__).resolve().parent

# Layer of each top-level area, lowest first. A module may import its own area and lower
# layers only (areas of one rank are independent of each other).
LAYERS = {
    "_core": 0,
    "pappalardo2021": 0,
    "_parameters": 1,
    "_linear": 2,
    "_multibody": 3,
    "_simulate": 4,
    "_turns": 4,
    "_handling": 4,
    "_control": 5,
    "_studies": 5,
    "plot": 6,
    "turns": 6,
    "handling": 6,
    "control": 6,
    "_cli": 7,
    "__init__": 8,
}


def module_name(path: pathlib.Path) -> str:
    parts = ["bikejax", *path.relative_to(PACKAGE).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def area(name: str) -> str:
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def imports(name: str) -> list[tuple[str, list[str], int]]:
    """(absolute module, imported names, line) of every import in module `name`."""
    path = MODULES[name]
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            found.append((target, [a.name for a in node.names], node.lineno))
        elif isinstance(node, ast.Import):
            found.extend((a.name, [], node.lineno) for a in node.names)
    return found


def internal_targets(name: str) -> list[tuple[str, str, int]]:
    """(imported bikejax module, name or '', line), submodule imports resolved."""
    out = []
    for target, names, line in imports(name):
        if target != "bikejax" and not target.startswith("bikejax."):
            continue
        if not names:
            out.append((target, "", line))
        for n in names:
            sub = f"{target}.{n}"
            out.append((sub, "", line) if sub in MODULES else (target, n, line))
    return out


@pytest.mark.parametrize("name", [n for n in MODULES if n != "bikejax"])
def test_imports_go_down_the_layers_and_never_through_the_package(name):
    own = area(name)
    for target, imported, line in internal_targets(name):
        where = f"{MODULES[name].relative_to(PACKAGE.parent)}:{line}"
        assert target != "bikejax", f"{where} imports the package itself ({imported})"
        assert not imported.startswith("_"), f"{where} imports the private name {imported} from {target}"
        other = area(target)
        assert other == own or LAYERS[other] < LAYERS[own], f"{where}: {own} (layer {LAYERS[own]}) imports {target}"


@pytest.mark.parametrize("name", list(MODULES))
def test_no_private_attribute_of_another_module(name):
    aliases = {}
    for target, imported, _ in internal_targets(name):
        if not imported:
            aliases[target.rpartition(".")[2]] = target
    for node in ast.walk(ast.parse(MODULES[name].read_text())):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.attr.startswith("_"):
            if not node.attr.startswith("__"):
                assert node.value.id not in aliases, f"{name}:{node.lineno} uses {node.value.id}.{node.attr}"


def test_every_area_has_a_layer():
    assert {area(n) for n in MODULES} <= set(LAYERS)


PUBLIC = {
    "Benchmark", "CONSTRAINTS", "CriticalSpeeds", "Elasticities", "History", "InfluenceIndex",
    "InvalidParameterError", "LinearModel", "LinearizedDAE", "MODES", "Multibody", "OBJECTIVES", "Objective",
    "OptimizeResult", "RESULTS", "Sweep", "Trajectory", "band_width", "batch_sharding", "benchmark", "bicycle",
    "canonical", "characteristic_polynomial", "critical_speeds", "eigenvalues", "elasticities", "grid",
    "influence_index", "linear_model", "linearize", "linearized_dae", "load", "multibody_geometry",
    "named_objective", "optimize", "pappalardo2021", "peak_roll", "physical_range", "plot", "riderless",
    "roll_steer_gain", "save", "simulate", "simulate_linear", "simulate_sweep", "stability_margin", "state_matrix",
    "sweep", "to_benchmark", "to_multibody", "weave_damping", "weave_speed", "weave_speed_error", "write_csv",
    "write_json",
    # handling under a rider model (Moore et al. 2016)
    "HandlingQuality", "LEVELS", "RiderGains", "closed_loop_matrix", "handling_bounds", "handling_level",
    "handling_quality", "peak_hqm", "rider_gains", "worst_peak_hqm",
    # the basin of recovery
    "Recovery", "recovered", "recovery_boundary",
    # the integrators: user events, batched runs, the throw=True error
    "Event", "EventState", "SimulationError", "simulate_batch",
    # the solvers of simulate
    "DOP853", "RK4", "Tsit5",
    # steady turns
    "SteadyTurn", "TurnCurve", "TurnRegion", "hands_free_turns", "steady_turn", "steady_turn_at_speed",
    "turn_eigenvalues", "turn_region", "BoundaryCurve", "TurnComponent", "TurnMap", "overall_largest_roll",
    # the Kooijman 2008 experiment, fitting to measurements, the measured bicycles
    "KOOIJMAN2008", "Fit", "Kooijman2008", "MeasuredSpeeds", "fit", "kooijman2008", "measured_bicycles",
    "measured_speeds", "with_rider",
    # float64 at the entry points; the public modules of the domains
    "Float32InputWarning", "Float64Error", "handling", "turns",
    # the persistent compilation cache
    "enable_compilation_cache",
    # a bicycle composed of parts, and the linear model of any composition
    "Bicycle", "LinearSystem", "SLOTS", "linear_system", "state_space",
    # the leaning rider and Moore's (2012) parameter sets
    "LeaningRider", "Moore2012", "MooreRiderLean2012", "benchmark_to_moore2012", "load_bicycle",
    "moore2012_to_benchmark", "rider_lean_from_bicycle", "rider_lean_to_bicycle", "rigid_rider", "split_rider",
    # control: controllers as parts, LQR, controllability
    "control", "GAIN_NAMES", "INPUTS", "LQR", "SENSORS", "BalanceAssist", "Controllability", "LQRResult",
    "RiderController", "SmoothStep", "StateFeedback", "closed_loop_cost", "controllability", "lqr", "observability",
    # tyres: the laws, the measured Schwalbe T03, the slipping-tyre part
    "LinearTyre", "MagicFormula89", "SCHWALBE_T03_PRESSURES", "SLIP_STATES", "Tyres", "TyreOutputs", "schwalbe_t03",
    # toroidal crowns
    "OBD_CROWNS", "ToroidalWheels", "toroidal_benchmark",
    # the rider's passive arms; a part's parameters by name; where the stable range closes
    "LITERATURE_ARMS", "PassiveArms", "closing_value", "mode_labels", "parameter_names",
}  # fmt: skip


def test_public_namespace_is_pinned():
    assert set(bikejax.__all__) == PUBLIC
    assert all(hasattr(bikejax, n) for n in bikejax.__all__)


@pytest.mark.parametrize("module", [bikejax.turns, bikejax.handling, bikejax.control, bikejax.plot])
def test_domain_modules_export_what_the_flat_namespace_has(module):
    assert module.__all__ and all(hasattr(module, n) for n in module.__all__)
    flat = [n for n in module.__all__ if hasattr(bikejax, n)]
    assert all(getattr(module, n) is getattr(bikejax, n) for n in flat)
    if module is not bikejax.plot:  # the plots are only in bikejax.plot
        assert flat == list(module.__all__)


@pytest.mark.parametrize("name", ["TABLE7", "TABLE7_CLASSES", "FIGURE_STUDIES", "KAPPA", "classify"])
def test_moved_names_still_work_with_a_warning(name):
    with pytest.warns(DeprecationWarning, match=f"bikejax.pappalardo2021.{name}"):
        value = getattr(bikejax, name)
    assert value is getattr(bikejax.pappalardo2021, name)
    with pytest.warns(DeprecationWarning, match="spearmanr"):
        assert bikejax.spearman([1, 2, 3], [1, 3, 2]) == pytest.approx(0.5)


def test_import_starts_no_backend_and_enables_float64():
    code = (
        "import bikejax, jax; from jax._src import xla_bridge as xb; "
        "assert not xb.backends_are_initialized(), 'backend started at import'; "
        "assert jax.config.jax_enable_x64"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
