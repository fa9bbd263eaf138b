"""The records a fit result is made of: its estimates, its statistics, the
optimiser's account, its per-drop arrays, and (for the paper's stepwise fit) the
per-drop spin coefficients."""

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np


class Param(NamedTuple):
    """One parameter of a fit.

    Attributes:
        name: its name, e.g. "Kv[lab]", "Kz0[lab]", "C".
        value: its value; Kv and Kz0 are dimensionless, a spin parameter is as
            its law defines it (C, chi_max and tau dimensionless).
        stderr: its standard error, None where the parameter was not fitted or
            the data do not determine it.
        vary: False for a parameter not fitted (fixed, or a spin parameter of
            data without spin).
    """

    name: str
    value: float
    stderr: float | None
    vary: bool

    def __repr__(self):
        err = "not fitted" if not self.vary else ("undetermined" if self.stderr is None else f"+- {self.stderr:.3g}")
        return f"<Param {self.name} = {self.value:.6g} {err}>"


@dataclass(frozen=True, eq=False)
class Estimates:
    """The fitted parameters, in the order of the fit's `Layout` (P of them).

    Attributes:
        values: (P,) the natural parameters (Kv, Kz0 and the spin law's,
            dimensionless).
        stderr: (P,) their standard errors, NaN where fixed or undetermined.
        covariance: (P, P) the Gauss-Newton covariance s^2 (J^T J)^-1 of the
            natural parameters, with s^2 the Birge ratio squared,
            max(1, loss / (n - k)), with a sigma column (stated errors are scaled
            up, never down) and loss / (n - k) without one; zero rows and columns
            for fixed parameters, NaN for undetermined ones.
        correlation: (P, P) the correlations of the same.
    """

    values: np.ndarray
    stderr: np.ndarray
    covariance: np.ndarray
    correlation: np.ndarray


@dataclass(frozen=True)
class Statistics:
    """How well the fit describes its data.

    Attributes:
        loss: the sum of squared weighted residuals (chi^2 with a sigma column).
        n_points: the number of residuals.
        n_params: the number of free parameters.
        reduced_chi2: loss / (n - k), meaningful with a sigma column; NaN
            without a residual degree of freedom.
        aic: Akaike's information criterion, from the Gaussian likelihood.
        bic: the Bayesian information criterion, from the same.
        identified: every free parameter is determined by the data (no null
            direction of the Jacobian, more drops than free parameters); where
            not, the fit's warnings name the combination and its stderr are None.
    """

    loss: float
    n_points: int
    n_params: int
    reduced_chi2: float
    aic: float
    bic: float
    identified: bool

    @property
    def residual_scatter(self) -> float:
        """sqrt(loss / (n - k)): without a sigma column, the relative RMS scatter
        of the depths about the fit."""
        return math.sqrt(self.loss / max(self.n_points - self.n_params, 1))


@dataclass(frozen=True)
class Convergence:
    """The optimiser's account.

    Attributes:
        converged: the optimiser converged: its Levenberg-Marquardt step fell
            below tolerance and |grad loss| <= 1e-6 (1 + loss).
        iterations: {stage: count}: L-BFGS and Levenberg-Marquardt steps and
            kernel calls.
        grad_norm: |grad loss| at the end.
    """

    converged: bool
    iterations: dict
    grad_norm: float


@dataclass(frozen=True, eq=False)
class PerDrop:
    """The fit's arrays of one entry per drop (N of them).

    Attributes:
        residuals: (N,) weighted residuals.
        predicted: (N,) predicted depths [m].
        predicted_stderr: (N,) delta-method standard errors of those [m] (NaN
            where the fit has none, as the stepwise fit).
    """

    residuals: np.ndarray
    predicted: np.ndarray
    predicted_stderr: np.ndarray


class ChiPoints(NamedTuple):
    """The stepwise fit's step 2: one spin coefficient per spinning drop.

    Attributes:
        nu: (M,) the drops' spin ratios nu (dimensionless).
        chi: (M,) the chi = C nu each drop's depth gives by a root solve of the ODE.
        group: (M,) the index of each drop's group in the fit's `Layout`.
    """

    nu: np.ndarray
    chi: np.ndarray
    group: np.ndarray


RECORDS = {"estimates": Estimates, "statistics": Statistics, "convergence": Convergence, "per_drop": PerDrop}


def records(flat):
    """The records {field name: record} of a fit, from a mapping holding every field
    of `Estimates`, `Statistics`, `Convergence` and `PerDrop` (more keys ignored)."""
    return {name: rec(**{f.name: flat[f.name] for f in fields(rec)}) for name, rec in RECORDS.items()}


def view(record, name):
    """A read-only attribute of a fit result that reads `name` of its `record`."""
    return property(lambda self: getattr(getattr(self, record), name), doc=f"`{record}.{name}`.")
