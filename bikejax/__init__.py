"""bikejax: dynamics of the Whipple-Carvallo bicycle in JAX.

Importing bikejax enables 64-bit floats in JAX (`jax_enable_x64`): every computation
here is float64, and so is any JAX code you run after `import bikejax`.

Data flows one way: parameters (`Benchmark`, `Multibody`) -> models (`canonical`, the
multibody `bicycle` and its `linearize`) -> analysis (`eigenvalues`, `critical_speeds`,
`simulate`, `sweep`, `influence_index`, handling under a rider model (`rider_gains`,
`handling_quality`, `peak_hqm`), `optimize`) -> `plot` and the `bikejax` command.
"""

import importlib.metadata

import jax

jax.config.update("jax_enable_x64", True)

from . import _bicycle as bicycle  # noqa: E402, F401  (the multibody model functions, `bikejax.bicycle`)
from . import plot as plot  # noqa: E402
from ._benchmark import Benchmark as Benchmark  # noqa: E402
from ._benchmark import benchmark as benchmark  # noqa: E402
from ._benchmark import riderless as riderless  # noqa: E402
from ._design import CONSTRAINTS as CONSTRAINTS  # noqa: E402
from ._design import OBJECTIVES as OBJECTIVES  # noqa: E402
from ._design import History as History  # noqa: E402
from ._design import Objective as Objective  # noqa: E402
from ._design import OptimizeResult as OptimizeResult  # noqa: E402
from ._design import band_width as band_width  # noqa: E402
from ._design import named_objective as named_objective  # noqa: E402
from ._design import optimize as optimize  # noqa: E402
from ._design import peak_roll as peak_roll  # noqa: E402
from ._design import physical_range as physical_range  # noqa: E402
from ._design import roll_steer_gain as roll_steer_gain  # noqa: E402
from ._design import stability_margin as stability_margin  # noqa: E402
from ._design import weave_damping as weave_damping  # noqa: E402
from ._design import weave_speed as weave_speed  # noqa: E402
from ._design import weave_speed_error as weave_speed_error  # noqa: E402
from ._handling import LEVELS as LEVELS  # noqa: E402
from ._handling import HandlingQuality as HandlingQuality  # noqa: E402
from ._handling import handling_bounds as handling_bounds  # noqa: E402
from ._handling import handling_level as handling_level  # noqa: E402
from ._handling import handling_quality as handling_quality  # noqa: E402
from ._handling import peak_hqm as peak_hqm  # noqa: E402
from ._handling import worst_peak_hqm as worst_peak_hqm  # noqa: E402
from ._integrate import RESULTS as RESULTS  # noqa: E402
from ._integrate import Trajectory as Trajectory  # noqa: E402
from ._integrate import simulate as simulate  # noqa: E402
from ._integrate import simulate_linear as simulate_linear  # noqa: E402
from ._io import load as load  # noqa: E402
from ._io import save as save  # noqa: E402
from ._linear import canonical as canonical  # noqa: E402
from ._linearize import LinearizedDAE as LinearizedDAE  # noqa: E402
from ._linearize import linearize as linearize  # noqa: E402
from ._linearize import linearized_dae as linearized_dae  # noqa: E402
from ._multibody_parameters import Multibody as Multibody  # noqa: E402
from ._multibody_parameters import multibody_geometry as multibody_geometry  # noqa: E402
from ._multibody_parameters import to_benchmark as to_benchmark  # noqa: E402
from ._multibody_parameters import to_multibody as to_multibody  # noqa: E402
from ._parameter_set import InvalidParameterError as InvalidParameterError  # noqa: E402
from ._rider import RiderGains as RiderGains  # noqa: E402
from ._rider import closed_loop_matrix as closed_loop_matrix  # noqa: E402
from ._rider import rider_gains as rider_gains  # noqa: E402
from ._stability import MODES as MODES  # noqa: E402
from ._stability import CriticalSpeeds as CriticalSpeeds  # noqa: E402
from ._stability import LinearModel as LinearModel  # noqa: E402
from ._stability import characteristic_polynomial as characteristic_polynomial  # noqa: E402
from ._stability import critical_speeds as critical_speeds  # noqa: E402
from ._stability import eigenvalues as eigenvalues  # noqa: E402
from ._stability import linear_model as linear_model  # noqa: E402
from ._stability import state_matrix as state_matrix  # noqa: E402
from ._sweep import FIGURE_STUDIES as FIGURE_STUDIES  # noqa: E402
from ._sweep import KAPPA as KAPPA  # noqa: E402
from ._sweep import TABLE7 as TABLE7  # noqa: E402
from ._sweep import TABLE7_CLASSES as TABLE7_CLASSES  # noqa: E402
from ._sweep import Elasticities as Elasticities  # noqa: E402
from ._sweep import InfluenceIndex as InfluenceIndex  # noqa: E402
from ._sweep import Sweep as Sweep  # noqa: E402
from ._sweep import batch_sharding as batch_sharding  # noqa: E402
from ._sweep import classify as classify  # noqa: E402
from ._sweep import elasticities as elasticities  # noqa: E402
from ._sweep import grid as grid  # noqa: E402
from ._sweep import influence_index as influence_index  # noqa: E402
from ._sweep import simulate_sweep as simulate_sweep  # noqa: E402
from ._sweep import spearman as spearman  # noqa: E402
from ._sweep import sweep as sweep  # noqa: E402
from ._sweep import write_csv as write_csv  # noqa: E402
from ._sweep import write_json as write_json  # noqa: E402

try:
    __version__ = importlib.metadata.version("bikejax")
except importlib.metadata.PackageNotFoundError:  # running from a source tree
    __version__ = "0.0.0"
