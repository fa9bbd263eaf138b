"""The criteria of `jaxpen.plan`: what "the drops that teach the most" means.

Parameters are counted relatively (d log p), so every criterion is free of units.
F is the information matrix of the parameters (existing data plus the planned
drops), a drop x adding u u^T with u = d log delta(x) / d log p / s:

    DOptimal()                 maximise log det F (the volume of the joint
                               confidence region);
    AOptimal()                 minimise trace F^-1 (the sum of the squared relative
                               errors);
    COptimal(parameter, keep)  minimise that parameter's variance while every
                               other parameter's stderr stays within `keep` times
                               its stderr under the D-optimal plan of the same size;
    TOptimal(against)          maximise the noise-weighted squared difference
                               between the law's log depths and the best fit of the
                               law `against` to them (T-optimality, Atkinson &
                               Fedorov 1975). That sum is the expected
                               likelihood-ratio statistic, so the expected AIC
                               difference is about it minus 2 x (the difference in
                               parameter counts).

Each criterion holds only the arguments it uses, checks them when made, and chooses
the drops from an `_Information` (`_choose`): D, A and C by the greedy-then-exchange
search of `fisher.select` with a score of their own (`_score`, lower is better), T
by sequential discrimination (`fisher.discriminate`).
"""

import math
import numbers
from dataclasses import dataclass, field, replace

import numpy as np

from .._inference.params import Layout
from .._physics.spin import get_spin_law
from .fisher import covariance, discriminate, select


@dataclass(frozen=True)
class _Information:
    """What a criterion chooses from: F0 (P, P) the existing data's information and
    U (M, P) the candidates' rows (relative units), n drops to choose, `planned`
    the P parameter names; for discrimination also `truth` {name: value} of every
    parameter, `fixed` {name: value} of those held fixed, `decay`, `cols` (the
    existing rows then the candidates), their `log_depth`, `n_old` existing rows
    with log-depth sd `sd_old`, and the noise of a new drop."""

    F0: np.ndarray
    U: np.ndarray
    n: int
    planned: tuple
    truth: dict = field(default_factory=dict)
    fixed: dict = field(default_factory=dict)
    decay: bool = False
    cols: dict | None = None
    log_depth: np.ndarray | None = None
    n_old: int = 0
    sd_old: np.ndarray | None = None
    noise: float = math.nan


class _Criterion:
    """What every criterion does: say itself (`_label` for a legend, `_describe`
    for `Plan.report`), fit itself to the plan's parameters and law (`_resolve`:
    the criterion to use, or ValueError) and choose the drops (`_choose`: indices
    into the candidates and the discrimination statistic, NaN but for T). An
    information criterion gives its `_score(diag, logq)` of each candidate (lower
    is better), from the updated diag (F + u u^T)^-1 (M, P) and the log det gain
    (M,)."""

    _label = ""
    _words = ""

    def _describe(self, spin_law):
        return self._words

    def _resolve(self, planned, group, law):
        return self

    def _choose(self, info):
        return select(self._score, info.F0, info.U, info.n), math.nan


@dataclass(frozen=True)
class DOptimal(_Criterion):
    """D-optimal drops: maximise log det F, the information matrix of the parameters
    in relative units (d log p), so the joint confidence region is smallest. The
    default criterion of `jaxpen.plan`."""

    _label = "D"
    _words = "D-optimal (max log det F)"

    @staticmethod
    def _score(diag, logq):
        return -logq


@dataclass(frozen=True)
class AOptimal(_Criterion):
    """A-optimal drops: minimise trace F^-1, the sum of the parameters' squared
    relative standard errors (F in relative units, d log p)."""

    _label = "A"
    _words = "A-optimal (min sum of squared relative errors)"

    @staticmethod
    def _score(diag, logq):
        return diag.sum(axis=1)


@dataclass(frozen=True)
class COptimal(_Criterion):
    """C-optimal drops for one parameter: minimise its variance, every other
    parameter's standard error staying within `keep` times its value under the
    D-optimal plan of the same size (which is where the search starts).

    Args:
        parameter: the parameter's name as the fit names it, e.g. "C" or
            "Kz0[experiment]"; "Kv" and "Kz0" alone name those of the group
            planned for.
        keep: the factor [1] (>= 1; `math.inf` for no constraint) allowed on
            every other parameter's D-optimal standard error.

    Raises:
        TypeError: `parameter` is not a str.
        ValueError: `parameter` is empty, or `keep` is not >= 1.
    """

    parameter: str
    keep: float = 2.0

    def __post_init__(self):
        if not isinstance(self.parameter, str):
            raise TypeError(f"COptimal: parameter must be a parameter name (str), got {self.parameter!r}")
        if not self.parameter:
            raise ValueError("COptimal: parameter is empty; name one, e.g. 'C'")
        if isinstance(self.keep, bool) or not isinstance(self.keep, numbers.Real):
            raise ValueError(f"COptimal: keep = {self.keep!r} must be a number >= 1")
        if not self.keep >= 1:
            raise ValueError(f"COptimal: keep = {self.keep!r} must be >= 1")

    @property
    def _label(self):
        return self.parameter

    def _describe(self, spin_law):
        return f"min variance of {self.parameter} (others within {self.keep}x D-optimal)"

    def _resolve(self, planned, group, law):
        name = Layout.name(self.parameter, group) if self.parameter in ("Kv", "Kz0") else self.parameter
        if name not in planned:
            raise ValueError(f"plan: criterion COptimal({self.parameter!r}) names no parameter planned for; "
                             f"choose one of {list(planned)}")
        return replace(self, parameter=name)

    def _choose(self, info):
        d_opt = select(DOptimal._score, info.F0, info.U, info.n)
        var_d = np.diag(covariance(info.F0 + info.U[d_opt].T @ info.U[d_opt]))
        limit = np.where(np.isfinite(var_d), self.keep**2 * var_d, np.inf)
        k = list(info.planned).index(self.parameter)
        limit[k] = np.inf

        def score(diag, logq):  # lower is better: the parameter's variance, inf where another exceeds its limit
            return np.where(np.any(diag > limit, axis=1), np.inf, diag[:, k])

        return select(score, info.F0, info.U, info.n, start=d_opt), math.nan


@dataclass(frozen=True)
class TOptimal(_Criterion):
    """T-optimal drops (Atkinson & Fedorov 1975): tell the spin law planned for from
    a rival law. Maximise the noise-weighted squared difference between the planned
    law's log depths and the best fit of the rival law to them, which is the
    expected likelihood-ratio statistic (`Plan.discrimination`); the expected AIC
    difference is about it minus 2 x (the difference in parameter counts).

    Args:
        against: the rival spin law, a name of `jaxpen.SPIN_LAWS` (e.g.
            "saturating") or a `SpinLaw`; it must differ from the law planned for.

    Raises:
        ValueError: `against` is not a known spin law.
    """

    against: str

    def __post_init__(self):
        get_spin_law(self.against)  # a known law, or ValueError

    @property
    def _rival(self):
        """The rival law's name."""
        return get_spin_law(self.against).name

    _label = "discriminate"

    def _describe(self, spin_law):
        return f"discriminate {spin_law} from {self._rival}"

    def _resolve(self, planned, group, law):
        if self._rival == law.name:
            raise ValueError(f"plan: TOptimal against = {self._rival!r} is the law planned for; "
                             "name a different law")
        return self

    def _choose(self, info):
        var = np.concatenate([info.sd_old**2 if info.n_old else np.zeros(0),
                              np.full(info.U.shape[0], info.noise**2)])
        return discriminate(info.truth, info.fixed, self._rival, info.decay, info.cols, info.log_depth, var,
                            info.n_old, info.n)


CRITERIA = (DOptimal, AOptimal, COptimal, TOptimal)


def check_criterion(criterion):
    """The criterion itself; TypeError naming the criteria for anything else."""
    if not isinstance(criterion, CRITERIA):
        raise TypeError(f"plan: criterion must be DOptimal(), AOptimal(), COptimal(parameter) or "
                        f"TOptimal(against), got {criterion!r}")
    return criterion
