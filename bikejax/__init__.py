"""bikejax: dynamics of the Whipple-Carvallo bicycle in JAX.

Importing bikejax enables 64-bit floats in JAX (`jax_enable_x64`): every computation
here is float64, and so is any JAX code you run after `import bikejax`.
"""

import importlib.metadata

import jax

jax.config.update("jax_enable_x64", True)

from . import plot as plot  # noqa: E402
from ._benchmark import Benchmark as Benchmark  # noqa: E402
from ._benchmark import benchmark as benchmark  # noqa: E402
from ._benchmark import riderless as riderless  # noqa: E402
from ._io import load as load  # noqa: E402
from ._io import save as save  # noqa: E402
from ._linear import canonical as canonical  # noqa: E402
from ._parameter_set import InvalidParameterError as InvalidParameterError  # noqa: E402
from ._stability import MODES as MODES  # noqa: E402
from ._stability import CriticalSpeeds as CriticalSpeeds  # noqa: E402
from ._stability import LinearModel as LinearModel  # noqa: E402
from ._stability import characteristic_polynomial as characteristic_polynomial  # noqa: E402
from ._stability import critical_speeds as critical_speeds  # noqa: E402
from ._stability import eigenvalues as eigenvalues  # noqa: E402
from ._stability import linear_model as linear_model  # noqa: E402
from ._stability import state_matrix as state_matrix  # noqa: E402

try:
    __version__ = importlib.metadata.version("bikejax")
except importlib.metadata.PackageNotFoundError:  # running from a source tree
    __version__ = "0.0.0"
