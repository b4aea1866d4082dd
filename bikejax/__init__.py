"""bikejax: dynamics of the Whipple-Carvallo bicycle in JAX.

Importing bikejax enables 64-bit floats in JAX (`jax_enable_x64`): every computation
here is float64, and so is any JAX code you run after `import bikejax` (`docs/conventions.md`).
Importing starts no JAX backend and allocates nothing on a device.

Data flows one way: parameters (`Benchmark`, `Multibody`) -> models (`canonical`, the
multibody `bicycle` and its `linearize`) -> analysis (`eigenvalues`, `critical_speeds`,
`simulate`, `sweep`, `influence_index`, `optimize`) -> `plot` and the `bikejax` command.
The domains also have their own public modules: `bikejax.turns`, `bikejax.handling`,
`bikejax.control` and `bikejax.plot`.
The published data of Pappalardo et al. 2021 are in `bikejax.pappalardo2021`.
"""

import importlib.metadata

import jax

jax.config.update("jax_enable_x64", True)

from . import control as control  # noqa: E402
from . import handling as handling  # noqa: E402
from . import pappalardo2021 as pappalardo2021  # noqa: E402
from . import plot as plot  # noqa: E402
from . import turns as turns  # noqa: E402
from ._core.batching import batch_sharding as batch_sharding  # noqa: E402
from ._core.cache import cache_setting as _cache_setting  # noqa: E402
from ._core.cache import enable_compilation_cache as enable_compilation_cache  # noqa: E402
from ._core.deprecations import Deprecation as _Deprecation  # noqa: E402
from ._core.deprecations import warn_deprecated as _warn_deprecated  # noqa: E402
from ._core.precision import Float32InputWarning as Float32InputWarning  # noqa: E402
from ._core.precision import Float64Error as Float64Error  # noqa: E402
from ._core.results import RESULTS as RESULTS  # noqa: E402
from ._core.trajectory import Trajectory as Trajectory  # noqa: E402
from ._core.trajectory import TyreOutputs as TyreOutputs  # noqa: E402
from ._handling.quality import LEVELS as LEVELS  # noqa: E402
from ._handling.quality import HandlingQuality as HandlingQuality  # noqa: E402
from ._handling.quality import handling_bounds as handling_bounds  # noqa: E402
from ._handling.quality import handling_level as handling_level  # noqa: E402
from ._handling.quality import handling_quality as handling_quality  # noqa: E402
from ._handling.quality import peak_hqm as peak_hqm  # noqa: E402
from ._handling.quality import worst_peak_hqm as worst_peak_hqm  # noqa: E402
from ._handling.rider import RiderGains as RiderGains  # noqa: E402
from ._handling.rider import closed_loop_matrix as closed_loop_matrix  # noqa: E402
from ._handling.rider import rider_gains as rider_gains  # noqa: E402
from ._linear.canonical import canonical as canonical  # noqa: E402
from ._linear.general import closing_value as closing_value  # noqa: E402
from ._linear.simulate import simulate_linear as simulate_linear  # noqa: E402
from ._linear.stability import MODES as MODES  # noqa: E402
from ._linear.stability import CriticalSpeeds as CriticalSpeeds  # noqa: E402
from ._linear.stability import LinearModel as LinearModel  # noqa: E402
from ._linear.stability import characteristic_polynomial as characteristic_polynomial  # noqa: E402
from ._linear.stability import critical_speeds as critical_speeds  # noqa: E402
from ._linear.stability import eigenvalues as eigenvalues  # noqa: E402
from ._linear.stability import linear_model as linear_model  # noqa: E402
from ._linear.stability import mode_labels as mode_labels  # noqa: E402
from ._linear.stability import state_matrix as state_matrix  # noqa: E402
from ._linear.system import LinearSystem as LinearSystem  # noqa: E402
from ._linear.system import linear_system as linear_system  # noqa: E402
from ._linear.system import state_space as state_space  # noqa: E402
from ._multibody import bicycle as bicycle  # noqa: E402  (the multibody model functions)
from ._multibody.linearize import LinearizedDAE as LinearizedDAE  # noqa: E402
from ._multibody.linearize import linearize as linearize  # noqa: E402
from ._multibody.linearize import linearized_dae as linearized_dae  # noqa: E402
from ._multibody.slip import STATES as SLIP_STATES  # noqa: E402
from ._multibody.slip import Tyres as Tyres  # noqa: E402
from ._parameters.arms import LITERATURE_ARMS as LITERATURE_ARMS  # noqa: E402
from ._parameters.arms import PassiveArms as PassiveArms  # noqa: E402
from ._parameters.benchmark import Benchmark as Benchmark  # noqa: E402
from ._parameters.benchmark import benchmark as benchmark  # noqa: E402
from ._parameters.benchmark import riderless as riderless  # noqa: E402
from ._parameters.composed import SLOTS as SLOTS  # noqa: E402
from ._parameters.composed import Bicycle as Bicycle  # noqa: E402
from ._parameters.composed import parameter_names as parameter_names  # noqa: E402
from ._parameters.io import load as load  # noqa: E402
from ._parameters.io import load_bicycle as load_bicycle  # noqa: E402
from ._parameters.io import save as save  # noqa: E402
from ._parameters.kooijman2008 import KOOIJMAN2008 as KOOIJMAN2008  # noqa: E402
from ._parameters.kooijman2008 import Kooijman2008 as Kooijman2008  # noqa: E402
from ._parameters.kooijman2008 import kooijman2008 as kooijman2008  # noqa: E402
from ._parameters.leaning_rider import LeaningRider as LeaningRider  # noqa: E402
from ._parameters.leaning_rider import rigid_rider as rigid_rider  # noqa: E402
from ._parameters.leaning_rider import split_rider as split_rider  # noqa: E402
from ._parameters.moore2012 import Moore2012 as Moore2012  # noqa: E402
from ._parameters.moore2012 import MooreRiderLean2012 as MooreRiderLean2012  # noqa: E402
from ._parameters.moore2012 import benchmark_to_moore2012 as benchmark_to_moore2012  # noqa: E402
from ._parameters.moore2012 import moore2012_to_benchmark as moore2012_to_benchmark  # noqa: E402
from ._parameters.moore2012 import rider_lean_from_bicycle as rider_lean_from_bicycle  # noqa: E402
from ._parameters.moore2012 import rider_lean_to_bicycle as rider_lean_to_bicycle  # noqa: E402
from ._parameters.multibody import Multibody as Multibody  # noqa: E402
from ._parameters.multibody import multibody_geometry as multibody_geometry  # noqa: E402
from ._parameters.multibody import to_benchmark as to_benchmark  # noqa: E402
from ._parameters.multibody import to_multibody as to_multibody  # noqa: E402
from ._parameters.parameter_set import InvalidParameterError as InvalidParameterError  # noqa: E402
from ._parameters.tyres import SCHWALBE_T03_PRESSURES as SCHWALBE_T03_PRESSURES  # noqa: E402
from ._parameters.tyres import LinearTyre as LinearTyre  # noqa: E402
from ._parameters.tyres import MagicFormula89 as MagicFormula89  # noqa: E402
from ._parameters.tyres import schwalbe_t03 as schwalbe_t03  # noqa: E402
from ._parameters.wheels import OBD_CROWNS as OBD_CROWNS  # noqa: E402
from ._parameters.wheels import ToroidalWheels as ToroidalWheels  # noqa: E402
from ._parameters.wheels import toroidal_benchmark as toroidal_benchmark  # noqa: E402
from ._simulate.arguments import SimulationError as SimulationError  # noqa: E402
from ._simulate.batch import simulate_batch as simulate_batch  # noqa: E402
from ._simulate.events import Event as Event  # noqa: E402
from ._simulate.events import EventState as EventState  # noqa: E402
from ._simulate.integrate import simulate as simulate  # noqa: E402
from ._simulate.solvers import DOP853 as DOP853  # noqa: E402
from ._simulate.solvers import RK4 as RK4  # noqa: E402
from ._simulate.solvers import Tsit5 as Tsit5  # noqa: E402
from ._studies.figures import simulate_sweep as simulate_sweep  # noqa: E402
from ._studies.fit import Fit as Fit  # noqa: E402
from ._studies.fit import fit as fit  # noqa: E402
from ._studies.influence import Elasticities as Elasticities  # noqa: E402
from ._studies.influence import InfluenceIndex as InfluenceIndex  # noqa: E402
from ._studies.influence import elasticities as elasticities  # noqa: E402
from ._studies.influence import influence_index as influence_index  # noqa: E402
from ._studies.measured import MeasuredSpeeds as MeasuredSpeeds  # noqa: E402
from ._studies.measured import measured_bicycles as measured_bicycles  # noqa: E402
from ._studies.measured import measured_speeds as measured_speeds  # noqa: E402
from ._studies.measured import with_rider as with_rider  # noqa: E402
from ._studies.objectives import OBJECTIVES as OBJECTIVES  # noqa: E402
from ._studies.objectives import Objective as Objective  # noqa: E402
from ._studies.objectives import band_width as band_width  # noqa: E402
from ._studies.objectives import named_objective as named_objective  # noqa: E402
from ._studies.objectives import peak_roll as peak_roll  # noqa: E402
from ._studies.objectives import roll_steer_gain as roll_steer_gain  # noqa: E402
from ._studies.objectives import stability_margin as stability_margin  # noqa: E402
from ._studies.objectives import weave_damping as weave_damping  # noqa: E402
from ._studies.objectives import weave_speed as weave_speed  # noqa: E402
from ._studies.objectives import weave_speed_error as weave_speed_error  # noqa: E402
from ._studies.optimize import CONSTRAINTS as CONSTRAINTS  # noqa: E402
from ._studies.optimize import History as History  # noqa: E402
from ._studies.optimize import OptimizeResult as OptimizeResult  # noqa: E402
from ._studies.optimize import optimize as optimize  # noqa: E402
from ._studies.optimize import physical_range as physical_range  # noqa: E402
from ._studies.recovery import Recovery as Recovery  # noqa: E402
from ._studies.recovery import recovered as recovered  # noqa: E402
from ._studies.recovery import recovery_boundary as recovery_boundary  # noqa: E402
from ._studies.sweep import Sweep as Sweep  # noqa: E402
from ._studies.sweep import sweep as sweep  # noqa: E402
from ._studies.tables import write_csv as write_csv  # noqa: E402
from ._studies.tables import write_json as write_json  # noqa: E402
from ._studies.variants import grid as grid  # noqa: E402
from ._turns.eigen import turn_eigenvalues as turn_eigenvalues  # noqa: E402
from ._turns.region import BoundaryCurve as BoundaryCurve  # noqa: E402
from ._turns.region import TurnComponent as TurnComponent  # noqa: E402
from ._turns.region import TurnCurve as TurnCurve  # noqa: E402
from ._turns.region import TurnMap as TurnMap  # noqa: E402
from ._turns.region import TurnRegion as TurnRegion  # noqa: E402
from ._turns.region import overall_largest_roll as overall_largest_roll  # noqa: E402
from ._turns.region import turn_region as turn_region  # noqa: E402
from ._turns.steady import SteadyTurn as SteadyTurn  # noqa: E402
from ._turns.steady import hands_free_turns as hands_free_turns  # noqa: E402
from ._turns.steady import steady_turn as steady_turn  # noqa: E402
from ._turns.steady import steady_turn_at_speed as steady_turn_at_speed  # noqa: E402
from .control import GAIN_NAMES as GAIN_NAMES  # noqa: E402
from .control import INPUTS as INPUTS  # noqa: E402
from .control import LQR as LQR  # noqa: E402
from .control import SENSORS as SENSORS  # noqa: E402
from .control import BalanceAssist as BalanceAssist  # noqa: E402
from .control import Controllability as Controllability  # noqa: E402
from .control import LQRResult as LQRResult  # noqa: E402
from .control import RiderController as RiderController  # noqa: E402
from .control import SmoothStep as SmoothStep  # noqa: E402
from .control import StateFeedback as StateFeedback  # noqa: E402
from .control import closed_loop_cost as closed_loop_cost  # noqa: E402
from .control import controllability as controllability  # noqa: E402
from .control import lqr as lqr  # noqa: E402
from .control import observability as observability  # noqa: E402

if _cache_setting(default=False) is not None:  # BIKEJAX_COMPILATION_CACHE=1 or a directory: opt in
    enable_compilation_cache()

_SINCE, _REMOVED_IN = "2026-12-17, 0.2.0", "0.3.0"
_MOVED = {
    name: _Deprecation(f"bikejax.{name}", f"use bikejax.pappalardo2021.{name}", _SINCE, _REMOVED_IN)
    for name in ("FIGURE_STUDIES", "KAPPA", "TABLE7", "TABLE7_CLASSES", "classify")
}
_SPEARMAN = _Deprecation("bikejax.spearman", "use scipy.stats.spearmanr", _SINCE, _REMOVED_IN)


def __getattr__(name: str):
    """The names that moved to `bikejax.pappalardo2021`, and `spearman`, still work until
    0.3.0, with a `DeprecationWarning`."""
    if name in _MOVED:
        _warn_deprecated(_MOVED[name])
        return getattr(pappalardo2021, name)
    if name == "spearman":
        _warn_deprecated(_SPEARMAN)
        from ._studies.influence import rank_correlation

        return rank_correlation
    raise AttributeError(f"module 'bikejax' has no attribute {name!r}")


__all__ = [
    "CONSTRAINTS",
    "DOP853",
    "KOOIJMAN2008",
    "LEVELS",
    "LITERATURE_ARMS",
    "MODES",
    "OBD_CROWNS",
    "OBJECTIVES",
    "RESULTS",
    "RK4",
    "SCHWALBE_T03_PRESSURES",
    "SLIP_STATES",
    "SLOTS",
    "Benchmark",
    "Bicycle",
    "BoundaryCurve",
    "CriticalSpeeds",
    "Elasticities",
    "Event",
    "EventState",
    "Fit",
    "Float32InputWarning",
    "Float64Error",
    "HandlingQuality",
    "History",
    "InfluenceIndex",
    "InvalidParameterError",
    "Kooijman2008",
    "LeaningRider",
    "LinearModel",
    "LinearSystem",
    "LinearTyre",
    "LinearizedDAE",
    "MagicFormula89",
    "MeasuredSpeeds",
    "Moore2012",
    "MooreRiderLean2012",
    "Multibody",
    "Objective",
    "OptimizeResult",
    "PassiveArms",
    "Recovery",
    "RiderGains",
    "SimulationError",
    "SteadyTurn",
    "Sweep",
    "ToroidalWheels",
    "Trajectory",
    "Tsit5",
    "TurnComponent",
    "TurnCurve",
    "TurnMap",
    "TurnRegion",
    "TyreOutputs",
    "Tyres",
    "band_width",
    "batch_sharding",
    "benchmark",
    "benchmark_to_moore2012",
    "bicycle",
    "canonical",
    "characteristic_polynomial",
    "closed_loop_matrix",
    "closing_value",
    "critical_speeds",
    "eigenvalues",
    "elasticities",
    "enable_compilation_cache",
    "fit",
    "grid",
    "handling",
    "handling_bounds",
    "handling_level",
    "handling_quality",
    "hands_free_turns",
    "influence_index",
    "kooijman2008",
    "linear_model",
    "linear_system",
    "linearize",
    "linearized_dae",
    "load",
    "load_bicycle",
    "measured_bicycles",
    "measured_speeds",
    "mode_labels",
    "moore2012_to_benchmark",
    "multibody_geometry",
    "named_objective",
    "optimize",
    "overall_largest_roll",
    "pappalardo2021",
    "parameter_names",
    "peak_hqm",
    "peak_roll",
    "physical_range",
    "plot",
    "recovered",
    "recovery_boundary",
    "rider_gains",
    "rider_lean_from_bicycle",
    "rider_lean_to_bicycle",
    "riderless",
    "rigid_rider",
    "roll_steer_gain",
    "save",
    "schwalbe_t03",
    "simulate",
    "simulate_batch",
    "simulate_linear",
    "simulate_sweep",
    "split_rider",
    "stability_margin",
    "state_matrix",
    "state_space",
    "steady_turn",
    "steady_turn_at_speed",
    "sweep",
    "to_benchmark",
    "to_multibody",
    "toroidal_benchmark",
    "turn_eigenvalues",
    "turn_region",
    "turns",
    "weave_damping",
    "weave_speed",
    "weave_speed_error",
    "with_rider",
    "worst_peak_hqm",
    "write_csv",
    "write_json",
]
__all__ += ["control", *control.__all__]  # controllers, LQR, controllability (bikejax.control)

try:
    __version__ = importlib.metadata.version("bikejax")
except importlib.metadata.PackageNotFoundError:  # running from a source tree
    __version__ = "0.0.0"
