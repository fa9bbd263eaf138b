"""The fitting library's verbs: `fit` (the joint fit) and `fit_stepwise` (the
paper's procedure), and the data they take."""

import os
from collections.abc import Mapping

import numpy as np

from .._data.csvfile import load_csv
from .._data.drops import Dataset
from .._inference.objective import prepare
from .._inference.optimize import minimize
from .._inference.params import Layout
from .._inference.stats import statistics
from .._physics.precision import check_x64
from .records import records
from .result import JointFit, StepwiseFit
from .stepwise import stepwise

DataLike = Dataset | str | os.PathLike | Mapping  # what fit, compare and predict take as data


def as_dataset(data: DataLike, *, spin_law: str = "linear", measured: bool = True) -> Dataset:
    """A `Dataset` from a Dataset, a CSV path, or a mapping of column -> array-like."""
    if isinstance(data, Dataset):
        return data
    if isinstance(data, (str, os.PathLike)):
        return load_csv(data, spin_law=spin_law, measured=measured)
    if isinstance(data, Mapping) or hasattr(data, "keys"):
        return Dataset.from_columns(data, measured=measured)
    raise TypeError(f"data must be a Dataset, a CSV path or a mapping of columns, got {type(data).__name__}")


def fit_problem(problem, *, start=None, fix=None, rows=None, lbfgs=True, search="auto", progress=False):
    """Fit every free parameter of `problem` at once; returns a `JointFit`.
    rows: optional weights (N,) of the squared residuals (0/1 for cross-validation).
    Its `warnings` begin with those of the data (`Dataset.warnings`)."""
    layout = problem.layout.with_fixed(fix)
    theta0, free = layout.start(start), layout.free
    rows = np.ones(problem.ds.n) if rows is None else np.asarray(rows, float)
    _check_determined(problem, layout, int(np.sum(rows > 0)))
    theta, its, gnorm, ok, ev = minimize(problem, theta0, rows, free, lbfgs=lbfgs, search=search, progress=progress)
    st = statistics(problem, ev, theta)
    notes = st.pop("warnings")
    if layout.fixed:
        notes.insert(0, "fixed (not fitted): " + ", ".join(f"{k} = {v:g}" for k, v in layout.fixed.items()))
    if not layout.spin_free:
        notes.insert(0, "no drop spins: the spin law's parameters are not fitted")
    notes[:0] = problem.ds.warnings  # the data's own (implausible values), first
    res = JointFit(objective=problem.objective, layout=layout, data=problem.ds, warnings=tuple(notes),
                   **records(dict(st, values=layout.to_natural(theta), converged=ok, iterations=its, grad_norm=gnorm)))
    res._caches["problem"] = problem  # the data the fit ran on, prepared
    return res
def _check_determined(problem, layout, n):
    """Refuse a fit with fewer drops than free parameters, saying which to fix."""
    free = layout.free
    k = int(free.sum())
    if n >= k:
        return
    # Kv of the groups with the fewest omega = 0 heights first, then the spin law's
    order = ([Layout.name("Kv", g) for g in sorted(layout.groups, key=problem.still_heights)] + list(layout.shared)
             + [Layout.name("Kz0", g) for g in layout.groups])
    suggest = [nm for nm in order if free[layout.index(nm)]][:k - n]
    raise ValueError(f"{n} drop(s) for {k} free parameters ({', '.join(nm for nm, f in zip(layout.names, free) if f)})"
                     f": the fit is underdetermined. Fix {k - n} of them, e.g. "
                     + " ".join(f"--fix '{nm}=VALUE'" for nm in suggest)
                     + " (fix={" + ", ".join(f"'{nm}': VALUE" for nm in suggest) + "} in Python)")


def fit(data: DataLike, *, spin_law: str = "linear", decay: bool = False, fix: Mapping[str, float] | None = None,
        start: Mapping[str, float] | None = None, objective: str = "depths", search: str = "auto",
        progress: bool = False) -> JointFit:
    """Fit Kv, Kz0 and the spin law jointly to every drop of a data set.

    Kv and Kz0 are fitted once per group (a bed, a sphere family), the spin law's
    parameters once for all groups. The optimiser is optax's L-BFGS, then a
    Levenberg-Marquardt polish, on the forward-mode Jacobian through the ODE
    solve; the standard errors are Gauss-Newton's, scaled by the Birge ratio
    (up, never down) with a sigma column.

    Args:
        data: a `Dataset`, a CSV path, or a mapping of columns (see
            `Dataset.from_columns`): d [m], rho [kg/m^3], rho_g [kg/m^3], phi,
            h [m], omega [rad/s], delta [m], optionally sigma [m] and group.
        spin_law: "linear" (chi = C nu, the paper's), "saturating" or "rational".
        decay: also fit the dimensionless torque stress tau of spin decay.
        fix: {name: value} held constant, e.g. {"Kv[dem]": 0.68}.
        start: {name: value} starting values (default: Kv = 1, Kz0 = 10, spin
            parameters mid-range), e.g. {"C": 0.05}.
        objective: "depths" (default; one log-depth residual per drop: the exact
            likelihood of every delta0 and delta/delta0 point) or "ratios"
            (spinning drops as delta/delta0 ratios treated as independent: the
            paper's framing).
        search: the model the L-BFGS search runs on: "auto" (default: the closed
            form where the spin is constant, else the ODE), "exact" (the closed
            form, the ODE's model to ~1e-11: cheaper per call, one more program
            to compile) or "ode" (pays in a process that fits once). The polish
            and every statistic are the ODE's whatever the search, but where the
            explicit solve is stiff or long (a group's Kv > 30 or Kz0 < 0.3, as
            in a Kv that runs away), which run on the closed form.
        progress: print the optimiser's progress.

    Returns:
        A `JointFit`, whose `warnings` begin with those of the data.

    Raises:
        DataError: for a data file or column out of range, naming file, row and column.
        ValueError: for an unknown spin law, objective or search, a fixed name
            that is not a parameter, or fewer drops than free parameters (saying
            which to fix).
        PrecisionError: where float64 has been switched off.
    """
    check_x64("jaxpen.fit")
    ds = as_dataset(data, spin_law=spin_law)
    return fit_problem(prepare(ds, spin_law, decay, objective), start=start, fix=fix, search=search, progress=progress)


def fit_stepwise(data: DataLike, *, fix: Mapping[str, float] | None = None, objective: str = "depths",
                 search: str = "auto") -> StepwiseFit:
    """The paper's stepwise procedure, for the linear spin law.

    Step 1 fits Kv, Kz0 per group on the omega = 0 drops; step 2 finds chi for
    each spinning drop by a root solve of the ODE; step 3 takes C as the slope of
    chi = C nu through the origin. Its loss is evaluated on `objective`, so it
    compares with `fit`'s.

    Args:
        data: as for `fit`.
        fix: {name: value} held constant.
        objective: as for `fit`.
        search: as for `fit`, for step 1.

    Returns:
        A `StepwiseFit` (its C stderr is that of the slope regression, as in the
        paper), whose `warnings` begin with those of the data.

    Raises:
        DataError: as for `fit`.
        ValueError: for data without spinning drops that have omega = 0 drops in
            their configuration.
        PrecisionError: where float64 has been switched off.
    """
    check_x64("jaxpen.fit_stepwise")
    ds = as_dataset(data)
    problem = prepare(ds, "linear", False, objective)
    layout = problem.layout.with_fixed(fix)
    st = stepwise(problem, layout, search=search)
    res = StepwiseFit(objective=objective, layout=layout, data=ds, chi=st["chi"], **records(st),
                      warnings=tuple(ds.warnings) + tuple(st["warnings"]), excluded=tuple(st["excluded"]))
    res._caches["problem"] = problem  # the data the fit ran on, prepared
    return res

