"""jaxpen: penetration depth of (spinning) spheres into granular beds.

Model: Carvalho, Bertho, Franklin, Seguin, "Penetration of a spinning sphere
impacting a granular medium" (arXiv 2405.05394), Eqs. 1-3 and 8. SI units
throughout; float64 is switched on at import.
"""

import jax

jax.config.update("jax_enable_x64", True)

from ._api import MESSAGES, Penetration, penetration, penetration_depth  # noqa: E402
from ._design import MESSAGES as DESIGN_MESSAGES  # noqa: E402
from ._design import Design, design_height, design_spin  # noqa: E402
from ._exact import exact_depth_tilde, lambertw0  # noqa: E402
from ._scaling import Scaled, impact_speed, length_scale, scale  # noqa: E402
from ._solve import Tolerances, ode_decay_depth_tilde, ode_depth_tilde, ode_trajectory_tilde  # noqa: E402
from ._spin import SPIN_LAWS, SpinLaw, get_spin_law, kz_of_nu  # noqa: E402
from ._data import EXAMPLE_FIXED, DataError, Dataset, UnitWarning, example_path, load_csv, load_example  # noqa: E402
from ._bootstrap import Bootstrap  # noqa: E402
from ._compare import Comparison, compare  # noqa: E402
from ._objective import OBJECTIVES  # noqa: E402
from ._result import FitResult, Param, Prediction, fit, fit_stepwise  # noqa: E402
from ._plan import Plan, plan, predicted_stderr  # noqa: E402

__all__ = [
    "MESSAGES", "Penetration", "penetration", "penetration_depth",
    "DESIGN_MESSAGES", "Design", "design_height", "design_spin",
    "exact_depth_tilde", "lambertw0", "Scaled", "impact_speed", "length_scale", "scale",
    "Tolerances", "ode_decay_depth_tilde", "ode_depth_tilde", "ode_trajectory_tilde",
    "SPIN_LAWS", "SpinLaw", "get_spin_law", "kz_of_nu",
    "DataError", "Dataset", "UnitWarning", "EXAMPLE_FIXED", "example_path", "load_csv", "load_example",
    "fit", "fit_stepwise", "FitResult", "Param", "Prediction", "Bootstrap", "OBJECTIVES",
    "compare", "Comparison", "plan", "Plan", "predicted_stderr",
]
