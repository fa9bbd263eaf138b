"""Prediction under a fit: model depths, their delta-method errors, and whether a
drop lies outside what the fitted data cover.

The extrapolation rule: a drop is extrapolated when, within its group, its
dimensionless total distance H~0 = h~ + delta~0 lies outside the range of the
fitted drops', or its |nu| = |omega| d / v_i exceeds theirs. (H~0 grows with
h~ = h / L at the group's Kv, Kz0, so the H~0 test is made on h~.)
"""

import warnings
from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._data.checks import at_index, finish, how_many
from .._data.drops import Dataset
from .._data.values import DataError
from .._inference.objective import depth_and_jacobian
from .._inference.stats import delta_method
from .._physics.scaling import length_scale, spin_ratio
from .._physics.spin import get_spin_law
from .._runtime.batching import is_traced, no_derivative
from .._si.api import MESSAGES, penetration

if TYPE_CHECKING:  # the annotation only: pandas is optional
    import pandas

INPUTS = ("d", "rho", "rho_g", "phi", "h", "omega", "g")


class Prediction(NamedTuple):
    """Model depths for a batch of drops (arrays of the batch shape).

    Attributes:
        depth: final depth [m].
        stderr: its delta-method standard error [m] from the fit's covariance, NaN
            where the depth depends on a parameter the data do not determine
            (`FitResult.identified` is then False).
        status: 0 where valid, else 1 + the index of the failed check in
            `jaxpen.model.MESSAGES` (integer).
        extrapolated: whether the drop lies outside the fitted data's range in
            (H~0, nu) (see `FitResult.predict`; bool).
        warnings: what the reader must know (a tuple of str, empty under a
            transformation).
    """

    depth: jnp.ndarray
    stderr: jnp.ndarray
    status: jnp.ndarray
    extrapolated: jnp.ndarray
    warnings: tuple = ()

    def to_dataframe(self) -> "pandas.DataFrame":
        """The drops as a `pandas.DataFrame` (pip install 'jaxpen[pandas]').

        Returns:
            One row per drop (the batch flattened, C order), columns ``depth`` [m],
            ``stderr`` [m], ``status`` and ``extrapolated``.
        """
        from .._files.frames import dataframe

        return dataframe({k: np.ravel(np.asarray(getattr(self, k))) for k in self._fields[:4]})


def inputs(result, data):
    """(x: the drop inputs, arrays of one shape; gidx: group index of each drop;
    the Dataset the drops came from, or None). Concrete columns are validated as
    a data file is; traced ones are not (a bad drop raises at run time)."""
    from .._data.csvfile import load_csv

    labels, ds = None, None
    if data is None:
        data = result.data
    if isinstance(data, (str, bytes)) or hasattr(data, "__fspath__"):
        data = load_csv(data, spin_law=result.spin_law, measured=False)
    if isinstance(data, Dataset):
        ds = data
        x = {k: ds.columns[k] for k in INPUTS}
        labels = ds.group if "group" in ds.header else None
    else:
        cols = dict(data.items()) if hasattr(data, "items") else {k: data[k] for k in data.keys()}
        labels = cols.pop("group", None)
        cols.setdefault("g", 9.81)
        missing = [k for k in INPUTS if k not in cols]
        if missing:
            raise DataError(f"<columns>: missing column(s) {', '.join(map(repr, missing))}")
        traced = is_traced(cols)
        arrays = (jnp.broadcast_arrays if traced else np.broadcast_arrays)(*(cols[k] for k in INPUTS))
        shape = arrays[0].shape
        if not traced:  # validate as a data set, then use its float64 arrays
            flat = {k: np.ravel(a) for k, a in zip(INPUTS, arrays)}
            if labels is not None:
                flat["group"] = np.broadcast_to(np.asarray(labels, dtype=str), shape).ravel()
            checked = Dataset.from_columns(flat, measured=False).columns
            arrays = [checked[k].reshape(shape) for k in INPUTS]
        x = dict(zip(INPUTS, arrays))
    shape = np.shape(x["d"])
    groups = result.groups
    if labels is None:
        if len(groups) > 1:
            raise ValueError(f"predict: give a 'group' column; this fit has groups {', '.join(groups)}")
        return x, np.zeros(shape, int), ds
    labels = np.broadcast_to(np.asarray(labels, dtype=str), shape)
    unknown = ~np.isin(labels, groups)
    if unknown.any():
        i = int(np.flatnonzero(unknown.ravel())[0])
        where = f"{ds.path}, {ds.row_label(i)}, column 'group': " if ds is not None else ""
        bad = ", ".join(map(repr, sorted(set(labels[unknown].tolist()))))
        raise ValueError(f"predict: {where}group(s) {bad} are not groups of this fit ({', '.join(groups)})")
    return x, np.searchsorted(groups, labels), ds


def data_range(result):
    """Per group of the fit: (lowest h~, highest h~, highest |nu|) of its drops, (n_groups, 3)."""
    c = result.data.columns
    h_tilde = c["h"] / length_scale(c["d"], c["rho"], c["rho_g"], c["phi"])
    nu = np.abs(spin_ratio(c["omega"], c["d"], c["h"], c["g"]))
    out = []
    for g in result.groups:
        m = result.data.group == g
        out.append((h_tilde[m].min(), h_tilde[m].max(), nu[m].max()))
    return np.array(out)


def extrapolated(result, x, gidx):
    """(batch shape) bool: drops outside the fitted data's range (module docstring)."""
    xp = jnp if is_traced(x) else np
    lo, hi, nu_max = (xp.asarray(a)[gidx] for a in data_range(result).T)
    h_tilde = x["h"] / length_scale(x["d"], x["rho"], x["rho_g"], x["phi"])
    nu = xp.abs(spin_ratio(x["omega"], x["d"], x["h"], x["g"]))
    return (h_tilde < lo) | (h_tilde > hi) | (nu > nu_max)


def spin_values(result):
    """({name: value} of the spin law's parameters, tau or None): the fit's shared
    parameters as `penetration` takes them."""
    spin = {n: result.value(n) for n in result.layout.shared}
    return spin, spin.pop("tau", None)


def model(result, d, rho, rho_g, phi, h, omega, g=9.81, group=None):
    """The depth [m] of drops at the fitted values (see `FitResult.model`)."""
    Kv, Kz0 = result.layout.group_values(result.values, result.layout.pick_group(group, "model"))
    spin, tau = spin_values(result)
    return penetration(d, rho, rho_g, phi, h, omega, g=g, Kv=Kv, Kz0=Kz0, spin_law=result.spin_law, tau=tau,
                       **spin).depth


def _describe(code, i, status, ds):
    """The ValueError text for the first drop that cannot be predicted."""
    where = ds.row_label(i) if ds is not None else at_index(status, i).strip() or "the drop"
    return f"predict: {where}: {MESSAGES[code - 1]}{how_many(status, 'cannot be predicted')}"


def predict(result, data=None):
    """`FitResult.predict`."""
    x, gidx, ds = inputs(result, data)
    law, layout = get_spin_law(result.spin_law), result.layout  # not result.problem: no need to prepare the fit's data
    shape = np.shape(gidx)
    if is_traced(x):
        Kv, Kz0, _ = layout.split(jnp.asarray(result.values))
        spin, tau = spin_values(result)
        out = penetration(x["d"], x["rho"], x["rho_g"], x["phi"], x["h"], x["omega"], g=x["g"], Kv=Kv[gidx],
                          Kz0=Kz0[gidx], spin_law=law, tau=tau, check=False, **spin)
        values, cov, g = jnp.asarray(result.values), jnp.asarray(result.covariance), jnp.asarray(gidx)
        # the ODE's stderr on inputs without derivatives: its sensitivities cannot be
        # differentiated again by the solver
        fixed = jax.lax.stop_gradient(x)
        stderr = delta_method(depth_and_jacobian(values, fixed, g, law, layout.decay, layout.n_groups)[1], cov)
        if layout.decay:  # no closed form: the stderr has no derivative
            stderr = no_derivative(stderr, x)
        else:  # the ODE's value, differentiated through the closed form (its model to ~1e-11)
            exact = delta_method(depth_and_jacobian(values, x, g, law, False, layout.n_groups, "exact")[1], cov)
            stderr = stderr + (exact - jax.lax.stop_gradient(exact))
        pred = Prediction(out.depth, stderr, out.status,
                          extrapolated(result, x, gidx))
        return finish(pred, MESSAGES, lambda code, i, s: _describe(code, i, s, ds), ("depth", "stderr"))
    # flat and padded to a bucket size (depth_and_jacobian): a new shape compiles nothing new
    depth, J, status = depth_and_jacobian(result.values, {k: np.ravel(v) for k, v in x.items()}, np.ravel(gidx),
                                          law, layout.decay, layout.n_groups)
    stderr = delta_method(J, np.asarray(result.covariance))
    s = status.reshape(shape)
    finish(Prediction(None, None, s, None), MESSAGES, lambda code, i, st: _describe(code, i, st, ds))
    ext = extrapolated(result, x, gidx)
    notes = ()
    if ext.any():
        notes = (f"{int(ext.sum())} of {ext.size} drops lie outside the fitted data's range in (H~0, nu) "
                 "(Prediction.extrapolated): the model is extrapolated there, and its stderr does not say "
                 "whether the model still holds",)
        warnings.warn(notes[0], UserWarning, stacklevel=3)
    floor = None if ds is None else ds.columns.get("bed_depth")
    if floor is not None and (past := np.ravel(depth) >= floor).any():
        i = int(np.argmax(past))
        notes += (f"{ds.path}, {ds.row_label(i)}: the model's depth {np.ravel(depth)[i]:.4g} m reaches the bed's floor "
                  f"(bed_depth {floor[i]:g} m), as {int(past.sum())} of {past.size} drops do: the sphere would stop "
                  "on the bottom, which the model of an unbounded bed does not describe",)
        warnings.warn(notes[-1], UserWarning, stacklevel=3)
    return Prediction(depth.reshape(shape), stderr.reshape(shape), s, ext, notes)
