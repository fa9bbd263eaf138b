"""The fit's objective: a data set prepared for a spin law, the parameter maps,
and one compiled kernel giving the weighted residuals and their Jacobian.

Two objectives (the README derives why the first is the exact likelihood):

    "depths" (default): one residual per drop, r = [log d_pred - log d_meas] / s,
        s = sigma / delta (1 without a sigma column). The omega = 0 depths and the
        ratios delta/delta0 are an invertible linear map of the log depths, so a
        generalised least-squares fit of every delta0 and delta/delta0 with the
        covariance a shared reference induces is this fit.
    "ratios" (the paper's framing): a spinning drop with an omega = 0 reference in
        its configuration enters as r = [log(d_pred / d0_pred) - log(d_meas / d0_meas)] / s,
        the ratios treated as independent (s combines the drop's and the
        reference's relative errors in quadrature); other drops as above.

d0 is the omega = 0 depth of the same configuration (d, rho, rho_g, phi, h,
group): the model's for d0_pred, the geometric mean of the measured omega = 0 rows
for d0_meas. loss = sum r^2.

Parameters are fitted as unconstrained theta (see `_inference.params.Layout`).
"""

import math
from dataclasses import dataclass
from functools import lru_cache, partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._data.drops import Dataset, configuration_keys
from .._physics.scaling import spin_ratio
from .._physics.spin import SPIN_LAWS, SpinLaw, get_spin_law
from .._runtime import cache as _cache
from .._runtime.batching import SMALL, bucket, is_traced, pad, run_parallel, threads
from .._si.api import penetration
from .params import Layout, to_natural

OBJECTIVES: tuple[str, ...] = ("depths", "ratios")
"""The objectives a fit takes (`jaxpen.fit`'s ``objective=``): "depths" (the
default; one log-depth residual per drop, the exact likelihood of every delta0
and delta/delta0 point) and "ratios" (spinning drops as delta/delta0 ratios to
the omega = 0 drops of their configuration, treated as independent: the
paper's framing). Any other value raises ValueError."""


class FitData(NamedTuple):
    """Arrays of one data set, shaped for the residuals (N drops).

    x: drop inputs (N,). group: (N,) group index. ref: (N,) index of an omega = 0
    drop of the same configuration (a ratio row's model reference; the row itself
    elsewhere). log_meas, log_ref: (N,) log measured depth and log measured
    reference depth (0 where none). is_ratio: (N,) bool, rows that enter as ratios
    (none for the "depths" objective). weight: (N,) 1/s.
    lo, hi: bounds of the spin parameters. law: () index of the spin law among
    the laws that share one compiled kernel (see `_shared_layout`; 0 otherwise).
    """

    x: dict
    group: jnp.ndarray
    ref: jnp.ndarray
    log_meas: jnp.ndarray
    log_ref: jnp.ndarray
    is_ratio: jnp.ndarray
    weight: jnp.ndarray
    lo: jnp.ndarray
    hi: jnp.ndarray
    law: jnp.ndarray = 0


@dataclass
class Problem:
    """A data set prepared for a spin law and an objective: the arrays the kernel
    reads, the parameter layout, and the reference structure (whatever the
    objective), all of linear size in the number of drops N.

    ds: the `Dataset`; law: the `SpinLaw`; layout: the `Layout` of the parameters;
    objective: "depths" or "ratios"; data: the kernel's `FitData`; nu (N,):
    |omega| d / v_i; rel (N,): relative measurement error sigma / delta (1
    without sigma); has_ref (N,): a spinning drop with omega = 0 rows in its
    configuration (its references); is_ref (N,): an omega = 0 row that is a
    reference; log_ref (N,): log of the geometric mean of a row's references'
    depths (0 where none).
    """

    ds: Dataset
    law: object
    layout: Layout
    objective: str
    data: FitData
    nu: np.ndarray
    rel: np.ndarray
    has_ref: np.ndarray
    is_ref: np.ndarray
    log_ref: np.ndarray
    ref_key: np.ndarray  # (N,) configuration id of a row's references (-1 where none)

    @property
    def weighted(self):
        return self.ds.columns["sigma"] is not None

    def still_heights(self, group):
        """Number of distinct omega = 0 drop heights of a group: with fewer than two,
        its Kv and Kz0 are not separable from those drops."""
        c = self.ds.columns
        return int(np.unique(c["h"][(self.ds.group == group) & (c["omega"] == 0)]).size)

    def ref_mean(self, values):
        """Per row, the mean of `values` (..., N) over its references (0 where none)."""
        return _ref_mean(self.ref_key, self.is_ref, self.has_ref, values)

    @property
    def log_ratio_sigma(self):
        """(N,) standard deviation of log(delta / delta0) from the stated relative
        errors: the drop's and its reference's (a mean of logs), in quadrature."""
        return _log_ratio_sigma(self.ref_key, self.is_ref, self.has_ref, self.rel)


def _ref_sum(ref_key, is_ref, has_ref, values):
    """Per row, the sum of `values` (..., N) over its references, and the number of
    references (N,); 0 where a row has none. ref_key, is_ref, has_ref: the
    reference structure (see `Problem`)."""
    values = np.asarray(values, float)
    K = int(ref_key.max()) + 1 or 1  # at least one (empty) set when no row has references
    sums = np.zeros((K,) + values.shape[:-1])
    np.add.at(sums, ref_key[is_ref], np.moveaxis(values[..., is_ref], -1, 0))
    count = np.bincount(ref_key[is_ref], minlength=K)
    take = np.where(has_ref, ref_key, 0)
    return np.where(has_ref, np.moveaxis(sums[take], 0, -1), 0.0), np.where(has_ref, count[take], 0)


def _ref_mean(ref_key, is_ref, has_ref, values):
    """`Problem.ref_mean` of the reference structure."""
    total, count = _ref_sum(ref_key, is_ref, has_ref, values)
    return np.where(has_ref, total / np.maximum(count, 1), 0.0)


def _log_ratio_sigma(ref_key, is_ref, has_ref, rel):
    """`Problem.log_ratio_sigma` of the reference structure and the relative errors."""
    total, count = _ref_sum(ref_key, is_ref, has_ref, rel**2)
    return np.sqrt(rel**2 + total / np.maximum(count, 1) ** 2)


def _drops(ds):
    """(sorted group labels, spinning (N,), |nu| (N,)) of a Dataset."""
    c = ds.columns
    return sorted(set(ds.group.tolist())), c["omega"] != 0, np.abs(spin_ratio(c["omega"], c["d"], c["h"], c["g"]))


def _layout(law, decay, groups, spins, nu):
    return Layout.for_law(groups, law, decay, float(nu.max()) if spins.any() else 1.0, spin_free=spins.any())


def layout_for(ds, spin_law, decay=False):
    """The parameter `Layout` of a fit of a spin law to a Dataset (without
    preparing the rest of its `Problem`)."""
    return _layout(get_spin_law(spin_law), decay, *_drops(ds))


def prepare(ds, spin_law="linear", decay=False, objective="depths"):
    """Build the `Problem` for a `Dataset`, a spin law, whether the spin decays
    (then the dimensionless torque stress tau >= 0 is fitted too) and an objective."""
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    law = get_spin_law(spin_law)
    c = ds.columns
    drops = _drops(ds)
    groups, spins, nu = drops
    gidx = np.searchsorted(groups, ds.group)
    layout = _layout(law, decay, *drops)

    weighted = c["sigma"] is not None
    rel = c["sigma"] / c["delta"] if weighted else np.ones(ds.n)
    log_meas = np.log(c["delta"])
    keys = configuration_keys(ds)
    # a configuration's omega = 0 rows are the references of its spinning rows
    with_still = np.zeros(int(keys.max()) + 1, bool)
    with_still[keys[~spins]] = True
    with_spin = np.zeros_like(with_still)
    with_spin[keys[spins]] = True
    has_ref = spins & with_still[keys]
    is_ref = ~spins & with_spin[keys]
    ref_key = np.where(has_ref | is_ref, keys, -1)
    first = np.full(with_still.size, ds.n)  # the first reference row of each configuration:
    np.minimum.at(first, keys[is_ref], np.flatnonzero(is_ref))  # the model's delta0 is the same for all of them
    ref_index = np.where(has_ref, first[keys], np.arange(ds.n))
    log_ref = _ref_mean(ref_key, is_ref, has_ref, log_meas)
    is_ratio = has_ref if objective == "ratios" else np.zeros(ds.n, bool)
    # device_put, not jnp.asarray: on numpy input that compiles a copy for each new shape
    x = {k: jax.device_put(c[k]) for k in ("d", "rho", "rho_g", "phi", "h", "omega", "g")}
    s = np.where(is_ratio, _log_ratio_sigma(ref_key, is_ref, has_ref, rel), rel) if weighted else np.ones(ds.n)
    data = FitData(x, *jax.device_put((gidx, ref_index, log_meas, np.where(is_ratio, log_ref, 0.0), is_ratio, 1.0 / s,
                                       layout.lo, layout.hi)))
    return Problem(ds, law, layout, objective, data, nu, rel, has_ref, is_ref, log_ref, ref_key)


# ---- residuals --------------------------------------------------------------------

def _model(Kv, Kz0, spin, x, group, law, decay, method="ode", law_index=0):
    """`penetration` (unchecked) of drops x with per-group Kv[n_groups], Kz0[n_groups] and the
    shared spin parameters spin[P] (the law's, then tau when the spin decays);
    law_index: the data of a shared-kernel law (see `_shared_layout`)."""
    kw = {p: spin[i] for i, p in enumerate(law.params) if p != "law"}
    if "law" in law.params:
        kw["law"] = law_index
    if decay:
        kw["tau"] = spin[-1]
    return penetration(x["d"], x["rho"], x["rho_g"], x["phi"], x["h"], x["omega"], g=x["g"],
                       Kv=Kv[group], Kz0=Kz0[group], spin_law=law, method=method, check=False, **kw)


def _residuals_natural(Kv, Kz0, spin, data, law, decay, method="ode"):
    """Weighted residuals (N,), solver status (N,) and model depths [m] (N,)."""
    out = _model(Kv, Kz0, spin, data.x, data.group, law, decay, method, law_index=data.law)
    lp = jnp.log(out.depth)
    r = jnp.where(data.is_ratio, lp - lp[data.ref] - (data.log_meas - data.log_ref), lp - data.log_meas)
    return r * data.weight, out.status, out.depth


@partial(jax.jit, static_argnames=("law", "n_groups", "decay", "method"))
def _kernel(theta, data, rows, law, n_groups, decay, method="ode"):
    """Weighted residuals r (N,), their Jacobian d r / d theta (N, P) by forward mode
    through the ODE solve, d log(depth) / d theta (N, P) for prediction errors, the
    model depths [m] (N,) and the solver status (N,). Every stage of a fit calls
    this compiled function; with method "exact" (the closed form, constant spin)
    the fit's search does."""

    def res(t):
        Kv, Kz0, spin = to_natural(t, n_groups, data.lo, data.hi)
        r, status, depth = _residuals_natural(Kv, Kz0, spin, data, law, decay, method)
        logd = jnp.log(depth)
        r = r * jnp.sqrt(rows)  # rows: weights of the squared residuals (0 leaves a drop out)
        return (r, logd), (r, status, depth)  # aux: primal values, no second trace

    (J, J_logd), (r, status, depth) = jax.jacfwd(res, has_aux=True)(theta)
    return r, J, J_logd, depth, status


SHARED_PARAMS = ("C", "chi_max")  # laws with parameters among these share one kernel


@lru_cache
def _switch_law(laws):
    """One `SpinLaw` standing for every law of the tuple `laws`: its parameter "law"
    (data, not a static argument) picks the law by index, so fits with any of them
    compile one kernel. Each law's chi reads only its own parameters."""

    def chi(nu, p):
        return jax.lax.switch(jnp.asarray(p["law"]).astype(jnp.int32), [law.chi for law in laws], nu, p)

    name = "|".join(law.name for law in laws)
    key = None if None in (law.cache_key for law in laws) else "law:" + name  # a user's law is never cached
    return SpinLaw(name, SHARED_PARAMS + ("law",), chi, None, key)


def _shared_laws():
    return tuple(law for law in SPIN_LAWS.values() if set(law.params) <= set(SHARED_PARAMS))


def shared_law(law, params):
    """(switch law, its parameters) standing for `law` with `params` (a dict), so
    that every law whose parameters are among SHARED_PARAMS runs one compiled
    program (an absent parameter at mid-range of (0, 1), where it has no effect);
    (law, params) unchanged for another law."""
    laws = _shared_laws()
    if law not in laws:
        return law, params
    return _switch_law(laws), {**dict.fromkeys(SHARED_PARAMS, 0.5), **params, "law": laws.index(law)}


def _shared_layout(problem):
    """(law, data, positions) of the kernel that `problem` shares with the other
    laws whose parameters are among SHARED_PARAMS: the spin parameters padded to
    that layout (as in `shared_law`), and where each of the problem's parameters
    sits in it. None for another law."""
    laws = _shared_laws()
    if problem.law not in laws:
        return None
    layout = problem.layout
    names = list(SHARED_PARAMS) + (["tau"] if layout.decay else [])
    at = [names.index(n) for n in layout.shared]  # the problem's shared parameters in the kernel's layout
    pos = np.concatenate([np.arange(2 * layout.n_groups), 2 * layout.n_groups + np.asarray(at, int)])
    lo, hi = np.zeros(len(names)), np.ones(len(names))
    lo[at], hi[at] = layout.lo, layout.hi
    data = problem.data._replace(lo=jax.device_put(lo), hi=jax.device_put(hi),
                                 law=jax.device_put(np.int64(laws.index(problem.law))))
    return _switch_law(laws), data, pos


FIT_SMALL = 32  # a data set of fewer drops is fitted padded to this many: small fits share one kernel
_PER_DROP = ("x", "group", "ref", "log_meas", "log_ref", "is_ratio", "weight")  # FitData's (N,) fields


def _parts(ref, k):
    """Parts of the drops for k compute threads: ([sorted rows of each], padded
    size). Each part holds its ratio rows' reference drops (`ref`), the parts are
    of about equal size, at most one per FIT_SMALL drops, and all are padded to
    one size of at least FIT_SMALL: one compiled program, its parts run at once on
    the threads (the timings are on the Performance page)."""
    n = ref.size
    k = max(1, min(k, n // FIT_SMALL))
    bins = [[] for _ in range(k)]
    roots, sizes = np.unique(ref, return_counts=True)  # a reference row refers to itself
    for root in roots[np.argsort(-sizes, kind="stable")]:
        min(bins, key=len).extend(np.flatnonzero(ref == root))
    parts = [np.sort(np.asarray(b, int)) for b in bins if b]
    return parts, max(FIT_SMALL, max(p.size for p in parts))


# Where the explicit ODE solve costs twice its cost at the paper's coefficients
# (Kv ~ 0.4, Kz0 ~ 7) or more, measured over the shipped drops: a large Kv makes
# it stiff (a drag length d1 ~ 1/Kv), a small Kz0 makes the path long.
KV_COSTLY = 30.0
KZ0_COSTLY = 0.3


def _costly(theta, n_groups):
    """Whether any group's Kv or Kz0 in the internal theta is where the ODE is costly."""
    return bool(np.any(theta[:n_groups] > math.log(KV_COSTLY))
                or np.any(theta[n_groups:2 * n_groups] < math.log(KZ0_COSTLY)))


class Evaluator:
    """Host-side view of `_kernel` for one (problem, rows, free) triple: loss,
    gradient and Jacobian restricted to the free parameters, cached per theta.
    Laws that differ only in chi(nu) share one compiled kernel (`_shared_layout`):
    `jaxpen.compare` then compiles two (without and with spin decay), not six.
    The drops run in parts on the compute threads (`_parts`); method "exact" is
    the closed form (constant spin), for searches. With method "ode" and constant
    spin, a theta where the explicit solve is stiff or long (`_costly`) runs the
    closed form, the same model to ~1e-11: a search that wanders there (a Kv that
    runs away, a profile walked to a bound) costs what it costs near the optimum."""

    def __init__(self, problem, rows, free, method="ode"):
        shared = _shared_layout(problem)
        layout = problem.layout
        law, data, self._pos = shared if shared else (problem.law, problem.data, np.arange(layout.size))
        self._size = 2 * layout.n_groups + len(data.lo)
        self.rows = np.asarray(rows, float)
        self.static = dict(law=law, n_groups=layout.n_groups, decay=layout.decay)
        if method != "ode":
            self.static["method"] = method
        parts, size = _parts(np.asarray(data.ref), threads())
        host = jax.tree.map(np.asarray, {f: getattr(data, f) for f in _PER_DROP})  # one copy for every part
        self._parts = [self._part(data, host, idx, size) for idx in parts]
        self._order = np.argsort(np.concatenate(parts))  # rows of the parts, in order -> rows
        self._program = ("fit kernel", size, *self.static.values())  # run_parallel's key
        self._closed = None  # (static, program) of the closed form, for a costly theta
        if method == "ode" and not layout.decay:
            closed = dict(self.static, method="exact")
            self._closed = closed, ("fit kernel", size, *closed.values())
        self._n_groups = layout.n_groups
        self.free = np.asarray(free)
        self.calls = 0
        self._key = None

    def _part(self, data, host, idx, size):
        """(rows idx, the kernel's data and row weights) of a part of the drops,
        padded to `size` drops with rows of weight 0 (the same loss and Jacobian);
        host: data's per-drop fields as numpy arrays."""
        part = jax.tree.map(lambda v: v[idx], host)
        part["ref"] = np.searchsorted(idx, part["ref"])  # a part holds each of its rows' reference
        part, rows = pad((part, self.rows[idx]), size)
        rows[idx.size:] = 0.0
        return idx, (data._replace(**jax.device_put(part)), jax.device_put(rows))

    def __call__(self, theta):
        key = np.asarray(theta).tobytes()
        if key != self._key:
            self.calls += 1
            full = np.zeros(self._size)
            full[self._pos] = theta
            static, program = self.static, self._program
            if self._closed is not None and _costly(full, self._n_groups):
                static, program = self._closed
            full = jax.device_put(full)

            def run(part):
                out = _cache.call("fit kernel", _kernel, static, (full,) + part[1], tuple)
                return [np.asarray(a)[:part[0].size] for a in out]

            outs = run_parallel(run, self._parts, program)
            r, J, J_logd, self.depth, self.status = (np.concatenate(a)[self._order] for a in zip(*outs))
            cols = self._pos[self.free]
            self._key, self.r, self.J, self.J_logd = key, r, J[:, cols], J_logd[:, cols]
        return self

    def loss(self, theta):
        r = self(theta).r
        return float(r @ r) if np.all(np.isfinite(r)) else np.inf

    def grad(self, theta):
        e = self(theta)
        return 2.0 * e.J.T @ e.r


def depth_and_jacobian(values, x, gidx, law, decay, n_groups, method="ode"):
    """Model depths [m] (shape), their Jacobian in the natural parameters (shape +
    (P,)) and the solver status (shape) for drops x (dict of arrays broadcasting to
    the shape of gidx) in groups gidx.
    method: "ode", or "exact" (the closed form, the same model to ~1e-11, for
    pictures and searches; not with spin decay). A concrete batch is padded to a
    `bucket` size of at least SMALL, so that batches of similar sizes share one
    compiled program."""
    static = dict(law=law, decay=decay, n_groups=n_groups, method=method)
    if is_traced((values, x, gidx)):
        return _depth_and_jacobian(values, x, gidx, **static)
    shape = np.shape(gidx)
    n = int(np.prod(shape))
    # at least SMALL drops, as penetration's concrete batches: padding a few drops
    # costs ~35 us each, a compile for each small size ~2 s
    flat = {k: np.broadcast_to(np.asarray(v, float), shape).ravel() for k, v in x.items()}
    padded = pad({**flat, "group": np.ravel(gidx)}, max(SMALL, bucket(n)))
    gi = padded.pop("group")
    args = (jax.device_put(np.asarray(values, float)), padded, gi)
    out = _cache.call("depth and jacobian", _depth_and_jacobian, static, args, tuple)
    return tuple(np.asarray(a)[:n].reshape(shape + np.shape(a)[1:]) for a in out)


@partial(jax.jit, static_argnames=("law", "decay", "n_groups", "method"))
def _depth_and_jacobian(values, x, gidx, law, decay, n_groups, method):
    def depth(v):
        out = _model(v[:n_groups], v[n_groups:2 * n_groups], v[2 * n_groups:], x, gidx, law, decay, method)
        return out.depth, (out.depth, out.status)

    J, (d, status) = jax.jacfwd(depth, has_aux=True)(values)
    return d, J, status
