"""The model one level below the fitting API: the scaling of Eq. 2, the
dimensionless solvers, the closed form, the spin-law helpers, the parameter
layout, the status-message tables, the less common result types, and the
sampler's pieces for simulation studies and samplers of one's own.

Everything here is in the dimensionless variables of the paper (z~ = z / L,
t~ = t / T) unless a docstring says SI; `jaxpen.penetration` is the SI front end.
"""

from ._data.bed import ConfinementWarning
from ._data.drops import UnitWarning
from ._data.example import example_path
from ._fit.bootstrap import Bootstrap
from ._fit.posterior import PosteriorPrediction, sample_fits
from ._fit.posterior_density import LogPosterior, log_posterior
from ._fit.records import ChiPoints, Convergence, Estimates, PerDrop, Statistics
from ._inference.diagnostics import ess, ess_tail, rhat
from ._inference.objective import OBJECTIVES
from ._inference.params import Layout
from ._physics.depth_laws import ode_immersed_depth_tilde, ode_janssen_depth_tilde
from ._physics.exact import exact_depth_tilde, lambertw0
from ._physics.scaling import Scaled, impact_speed, length_scale, scale, spin_ratio
from ._physics.solve import (
    Tolerances,
    ode_decay_depth_tilde,
    ode_depth_tilde,
    ode_steps_tilde,
    ode_trajectory_tilde,
)
from ._physics.spin import get_spin_law, kz_of_nu
from ._runtime.batching import map_replicas
from ._si.api import MESSAGES
from ._si.design_result import MESSAGES as DESIGN_MESSAGES
from ._si.trajectory import TRAJECTORY_MESSAGES

__all__ = [
    "MESSAGES", "DESIGN_MESSAGES", "TRAJECTORY_MESSAGES", "OBJECTIVES",
    "Scaled", "scale", "length_scale", "impact_speed", "spin_ratio",
    "exact_depth_tilde", "lambertw0",
    "Tolerances", "ode_depth_tilde", "ode_decay_depth_tilde", "ode_janssen_depth_tilde", "ode_immersed_depth_tilde",
    "ode_steps_tilde",
    "ode_trajectory_tilde",
    "get_spin_law", "kz_of_nu", "Layout", "Estimates", "Statistics", "Convergence", "PerDrop", "ChiPoints",
    "Bootstrap", "UnitWarning", "ConfinementWarning", "example_path",
    "map_replicas", "sample_fits", "log_posterior", "LogPosterior", "PosteriorPrediction", "rhat", "ess",
    "ess_tail",
]
