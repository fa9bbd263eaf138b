"""jaxpen: penetration depth of (spinning) spheres into granular beds.

Model: Carvalho, Bertho, Franklin, Seguin, "Penetration of a spinning sphere
impacting a granular medium" (arXiv 2405.05394), Eqs. 1-3 and 8. SI units
throughout; float64 is switched on at import, and every entry point checks
that it is still on when called (`PrecisionError`). The dimensionless solvers, the
scaling and the message tables are one level down, in `jaxpen.model`.
"""

import importlib.metadata as _metadata

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from . import dem, model, priors  # noqa: E402
from ._data.csvfile import load_csv  # noqa: E402
from ._data.drops import Dataset  # noqa: E402
from ._data.example import EXAMPLE_FIXED, load_example  # noqa: E402
from ._data.lammps import read_lammps_dump  # noqa: E402
from ._data.trajectories import Trajectories, load_trajectories  # noqa: E402
from ._data.values import DataError  # noqa: E402
from ._data.yade import read_yade_txt  # noqa: E402
from ._fit.fitting import fit, fit_stepwise  # noqa: E402
from ._fit.force_law import ForceLaw  # noqa: E402
from ._fit.posterior import Posterior  # noqa: E402
from ._fit.predict import Prediction  # noqa: E402
from ._fit.records import Param  # noqa: E402
from ._fit.result import FitResult, JointFit, StepwiseFit  # noqa: E402
from ._physics.precision import PrecisionError  # noqa: E402
from ._physics.spin import SPIN_LAWS, SpinLaw  # noqa: E402
from ._si.api import Penetration, penetration, penetration_depth  # noqa: E402
from ._si.design import Design, design_height, design_spin  # noqa: E402
from ._si.trajectory import Trajectory, trajectory  # noqa: E402
from ._studies.compare import Comparison, compare  # noqa: E402
from ._studies.criteria import AOptimal, COptimal, DOptimal, TOptimal  # noqa: E402
from ._studies.limits import Limits  # noqa: E402
from ._studies.plan import plan, predicted_stderr  # noqa: E402
from ._studies.plan_result import Plan  # noqa: E402

try:
    __version__ = _metadata.version(__name__)
except _metadata.PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"

__all__ = [
    "__version__", "model", "priors", "dem",
    "penetration", "penetration_depth", "Penetration", "trajectory", "Trajectory",
    "fit", "fit_stepwise", "FitResult", "JointFit", "StepwiseFit", "Param", "ForceLaw", "Prediction", "Posterior",
    "compare", "Comparison", "plan", "Plan", "Limits", "predicted_stderr",
    "DOptimal", "AOptimal", "COptimal", "TOptimal",
    "design_height", "design_spin", "Design",
    "load_csv", "load_example", "load_trajectories", "Trajectories", "read_lammps_dump", "read_yade_txt",
    "EXAMPLE_FIXED", "Dataset",
    "DataError",
    "PrecisionError",
    "SPIN_LAWS", "SpinLaw",
]
