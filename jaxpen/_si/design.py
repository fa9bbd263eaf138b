"""Inverse design: the drop height, or the spin, that gives a target depth.

Both designs solve ``penetration_depth(...) = target`` for one unknown with the same
ODE depth as `jaxpen.penetration_depth` (method="ode"), so predicting the designed
drop gives the target back (to ~1e-11 relative; 1e-9 is guaranteed by the stopping
rule). Each drop runs, as a pure function of scalars:

1. a grid of depths over the whole admissible range of the unknown, in a variable
   that makes the depth smooth and the range finite (see `design_height` and
   `design_spin`), with no derivatives (`lax.stop_gradient`). It uses the
   closed-form depth (Lambert W0), which matches the ODE to ~1e-11, and the ODE only
   with spin decay (tau). It finds the reachable range, brackets the root, and
   detects a depth that is not monotone;
2. where the grid has an interior minimum, zoom passes onto it, so that targets
   just above the true minimum (in a dip between grid points) are still found;
3. `optimistix.root_find` with `optimistix.Bisection` on that bracket, with the
   default ``adjoint=optimistix.ImplicitAdjoint()``: derivatives of the design with
   respect to the target and every model argument come from the implicit function
   theorem at the root (one forward-sensitivity solve of the ODE), not from
   differentiating the bisection loop.

Batches are broadcast numpy-style, vmapped, and jitted once per shape, like
`penetration`. Unreachable targets raise `ValueError` (concrete inputs) stating
the reachable range in mm, or a runtime error naming the check and the drop under
jit/vmap/grad (`_runtime.batching.guard`); with ``check=False`` the `Design` result carries
a ``status`` instead. Designs far outside the model's validity warn (see
`design_height`), and a `Design` keeps the warnings.
"""

import warnings
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .._data.checks import BENIGN, POSITIVE, at_index, finish, how_many, invalid, requirement, value_at
from .._data.plausible import fmt_h, fmt_len, validity
from .._physics.exact import exact_depth_tilde
from .._physics.precision import check_x64
from .._physics.scaling import impact_speed, length_scale, spin_ratio
from .._physics.solve import Tolerances
from .._physics.spin import SpinLaw, builtin_name, kz_of_nu, law_taking
from .._runtime import batching as _runtime
from .._runtime import cache as _cache
from .._runtime.batching import bucket, is_traced, map_chunked, no_derivative, pad, traced_batch
from .design_search import (
    FSCALE,
    H_FLOOR,
    N_GRID_HEIGHT,
    N_GRID_SPIN,
    bisect,
    drop,
    grid_drop,
    height_map,
    search,
    spin_map,
)

# The checked inputs, in the order of their status codes, and where a design
# allows other values than `penetration` does: a spin design needs a drop (h > 0)
# and a law through which spin acts (C > 0).
_CHECKED = ("target", "d", "rho", "rho_g", "phi", "g", "Kv", "Kz0", "tau", "omega", "h", "C", "chi_max")
_RULES = {"h": (POSITIVE, " for design_spin"), "C": (None, " (> 0 for design_spin)")}

_PARAM_FINITE = "spin-law parameters must be finite"
# Unreachable targets and failures; their texts are completed with numbers for
# concrete inputs (`_describe`).
H_SHALLOW_REST = ("target is shallower than the depth of the sphere laid on the surface (h = 0, omega = 0); "
                  "no drop height reaches it")
H_SHALLOW_SPIN = "target is shallower than any drop height reaches at this spin (the minimum over h of the depth)"
H_DEEP = ("target is deeper than any drop height up to h = 100 m reaches (larger heights are outside the "
          "model's validity)")
H_SPIN_TOO_LARGE = ("omega is too large for the linear spin law: C nu < 1 needs h > (C omega d)^2 / (2 g), "
                    "which is above h = 100 m")
S_SHALLOW = "spin only deepens: target is shallower than the depth at omega = 0"
S_DEEP_LINEAR = ("target is deeper than the linear spin law allows: the law is invalid beyond nu = 1/C "
                 "(Kz <= 0, the sphere never stops), and is searched up to C nu = 1 - 1e-3")
S_DEEP_BOUNDED = ("target is deeper than the spin law allows: as nu -> infinity, chi -> chi_max and "
                  "Kz -> Kz0 (1 - chi_max)")
S_DEEP_OTHER = "target is deeper than the spin law reaches for nu up to 1e6"
NO_VALID = "no drop on the search grid stops (the ODE found no stopping point within its step budget)"
NOT_CONVERGED = "the root find did not converge"
MESSAGES = tuple(requirement(k, *_RULES.get(k, (None, ""))) for k in _CHECKED) + (
    _PARAM_FINITE, H_SHALLOW_REST, H_SHALLOW_SPIN, H_DEEP, H_SPIN_TOO_LARGE,
    S_SHALLOW, S_DEEP_LINEAR, S_DEEP_BOUNDED, S_DEEP_OTHER, NO_VALID, NOT_CONVERGED,
)
_CODE = {m: i + 1 for i, m in enumerate(MESSAGES)}  # status value of each message
_RANGE_CODES = {_CODE[m] for m in (H_SHALLOW_REST, H_SHALLOW_SPIN, H_DEEP, S_SHALLOW, S_DEEP_LINEAR,
                                   S_DEEP_BOUNDED, S_DEEP_OTHER)}


class Design(NamedTuple):
    """Result of `design_height` / `design_spin` with ``check=False`` (arrays of the
    broadcast input shape).

    value: the designed drop height h [m] or spin omega [rad/s] (NaN where status > 0);
    nu: omega d / v_i of the designed drop [1];
    reach_lo, reach_hi: the reachable depth range [m] (for the drop's fixed
        arguments): lowest and highest depth over the search;
    lo_at, hi_at: the height [m] or spin [rad/s] where reach_lo / reach_hi are found;
    n_roots: how many solutions the search found (> 1: the depth is not monotone in
        the unknown; value is the smallest, or the largest with root="largest");
    status: 0 where designed, else 1 + the index of the reason in the
        `DESIGN_MESSAGES` table;
    warnings: designs outside the model's validity, and reachable depths far
        beyond it (a tuple of str, also given through `warnings.warn`; empty
        under a transformation).

    value and nu are differentiable in every input (the implicit function
    theorem at the root); reach_lo, reach_hi, lo_at and hi_at come from the
    search's grid and have no derivative: NaN under differentiation.
    """

    value: jnp.ndarray
    nu: jnp.ndarray
    reach_lo: jnp.ndarray
    reach_hi: jnp.ndarray
    lo_at: jnp.ndarray
    hi_at: jnp.ndarray
    n_roots: jnp.ndarray
    status: jnp.ndarray
    warnings: tuple = ()


# --------------------------------------------------------------------------- kernels


def _input_status(x, kind, law):
    """Status of the inputs of one drop (0: fine) and the inputs with bad ones replaced."""
    status = jnp.zeros((), jnp.int32)
    for code, key in reversed(list(enumerate(_CHECKED, 1))):
        if key in x:
            valid = POSITIVE if key == "C" and kind == "spin" else _RULES.get(key, (None,))[0]
            status = jnp.where(invalid(key, x[key], jnp.isfinite, valid), code, status)
    for key in law.params:
        if key not in ("C", "chi_max"):
            status = jnp.where((status == 0) & ~jnp.isfinite(x[key]), _CODE[_PARAM_FINITE], status)
    bad = status > 0
    # Parameters of other laws have no benign value: they keep their own (finite) values.
    xs = {k: jnp.where(bad, BENIGN[k], v) if k in BENIGN else jnp.where(jnp.isfinite(v), v, 0.0)
          for k, v in x.items()}
    return status, xs


def _assemble(status, x_ok, br, value, nu, at, x):
    """Assemble a `Design` from the bracket, the root (value, nu) and the statuses;
    at maps the search variable to the unknown. The reachable range and where it
    lies come from the search's grid: their derivatives in the drop's inputs x are
    NaN (`no_derivative`), not the 0 of the grid's stop_gradient."""
    t = x_ok["target"]
    nan = jnp.nan
    status_ok = status == 0
    v = jnp.where(status_ok, value, nan)
    reach_ok = br["any_ok"]
    return Design(
        value=v,
        nu=jnp.where(status_ok, nu, nan),
        reach_lo=no_derivative(jnp.where(reach_ok, t * jnp.exp(br["f_min"]), nan), x),
        reach_hi=no_derivative(jnp.where(reach_ok, t * jnp.exp(br["f_max"]), nan), x),
        lo_at=no_derivative(jnp.where(reach_ok, at(br["s_min"]), nan), x),
        hi_at=no_derivative(jnp.where(reach_ok, at(br["s_max"]), nan), x),
        n_roots=jnp.where(status_ok, br["n_roots"], 0),
        status=status,
    )


_TRACED = tuple(m + (" (call with concrete inputs, outside jit/vmap/grad, to see the reachable range)"
                     if _CODE[m] in _RANGE_CODES else "") for m in MESSAGES)


def _guard(a, status, guard, x, kind):
    """a, made to raise at run time (`_runtime.batching.guard`, naming the check and the
    drop's inputs x) where status > 0, if guard. It is put on values the
    derivatives need (the root finder's arguments and its root), so the check
    survives jax.grad under jit, which drops checks on unused primal outputs."""
    if not guard:
        return a
    values = {k: v for k, v in x.items() if k != "largest"}
    return _runtime.guard(status, _TRACED, values=values, where=f"design_{kind}: ")(a)


def _unreachable_status(br, shallow, deep):
    """Status for a target the search did not bracket (shallow, deep: codes)."""
    return jnp.where(br["found"], 0,
                     jnp.where(~br["any_ok"], _CODE[NO_VALID], jnp.where(br["f_min"] > 0, shallow, deep)))


def _height_one(x, law, tol, guard):
    """design_height for one drop (a dict of scalars)."""
    status, xs = _input_status(x, "height", law)
    sg = jax.lax.stop_gradient(xs)
    base, b, s_max, room = height_map(sg, law)
    status = jnp.where((status == 0) & ~room, _CODE[H_SPIN_TOO_LARGE], status)

    def h_of(s):
        return base + b * jnp.expm1(s)

    def logratio(s):
        depth, ok = grid_drop(sg, h_of(s), sg["omega"], law, tol)
        return jnp.where(ok, jnp.log(depth / sg["target"]), jnp.nan), ok

    br = search(jax.vmap(logratio), jnp.linspace(0.0, s_max, N_GRID_HEIGHT), sg["largest"] > 0)
    shallow = jnp.where(sg["omega"] == 0, _CODE[H_SHALLOW_REST], _CODE[H_SHALLOW_SPIN])
    status = jnp.where(status == 0, _unreachable_status(br, shallow, _CODE[H_DEEP]), status)

    # Where there is nothing to solve, solve a benign problem instead (omega = 0,
    # target = its exact depth at h = 0.1 m, bracket around it), so that every lane
    # of a batch runs a well-posed root find and no NaN reaches a gradient.
    good = status == 0
    bx = {k: (BENIGN[k] if k in BENIGN else v) for k, v in xs.items()}
    bx["omega"] = 0.0
    L_b = length_scale(bx["d"], bx["rho"], bx["rho_g"], bx["phi"])
    h_b = BENIGN["h"]
    bx["target"] = L_b * exact_depth_tilde(2.0 * h_b / L_b, bx["Kv"], bx["Kz0"])
    b_b = H_FLOOR * L_b
    s_b = jnp.log1p(h_b / b_b)
    xr = {k: jnp.where(good, v, bx[k]) for k, v in xs.items()}
    base_r, b_r = jnp.where(good, base, 0.0), jnp.where(good, b, b_b)
    lo, hi = jnp.where(good, br["lo"], s_b - 0.5), jnp.where(good, br["hi"], s_b + 0.5)
    # The residual is oriented to be <= 0 at lo (Bisection with flip=False); the
    # benign problem's depth grows with h.
    sign = jnp.where(good, br["sign"], 1.0)

    def residual(s, a):
        xa, base_a, b_a, sign_a = a
        depth, _ = drop(xa, base_a + b_a * jnp.expm1(s), xa["omega"], law, tol)
        return sign_a * FSCALE * jnp.log(depth / xa["target"])

    s_root, conv = bisect(residual, lo, hi, (xr, base_r, b_r, _guard(sign, status, guard, x, "height")))
    status = jnp.where((status == 0) & ~conv, _CODE[NOT_CONVERGED], status)
    s_root = _guard(s_root, status, guard, x, "height")
    h = base_r + b_r * jnp.expm1(s_root)
    nu = spin_ratio(xr["omega"], xr["d"], h, xr["g"])
    return _assemble(status, sg, br, h, nu, h_of, x)


def _spin_one(x, law, tol, guard):
    """design_spin for one drop (a dict of scalars)."""
    status, xs = _input_status(x, "spin", law)
    sg = jax.lax.stop_gradient(xs)
    nu_map, t_max = spin_map(law)

    def sp(xx):
        return {k: xx[k] for k in law.params}

    def om_of(t):  # omega(t) = nu(t) v_i / d, from stop-gradient inputs: a fixed change of variable
        return nu_map(t, sp(sg)) * impact_speed(sg["h"], sg["g"]) / sg["d"]

    def logratio(t):
        depth, ok = grid_drop(sg, sg["h"], om_of(t), law, tol)
        return jnp.where(ok, jnp.log(depth / sg["target"]), jnp.nan), ok

    br = search(jax.vmap(logratio), jnp.linspace(0.0, t_max, N_GRID_SPIN), sg["largest"] > 0)
    deep = {"linear": S_DEEP_LINEAR, "saturating": S_DEEP_BOUNDED, "rational": S_DEEP_BOUNDED}.get(
        builtin_name(law), S_DEEP_OTHER)
    status = jnp.where(status == 0, _unreachable_status(br, _CODE[S_SHALLOW], _CODE[deep]), status)

    # Benign stand-in where there is nothing to solve (see _height_one): t = 1.
    good = status == 0
    bx = {k: (BENIGN[k] if k in BENIGN else v) for k, v in xs.items()}
    t_b = 1.0
    nu_b = nu_map(t_b, sp(bx))
    L_b = length_scale(bx["d"], bx["rho"], bx["rho_g"], bx["phi"])
    bx["target"] = L_b * exact_depth_tilde(2.0 * bx["h"] / L_b, bx["Kv"], kz_of_nu(bx["Kz0"], nu_b, law, sp(bx)))
    xr = {k: jnp.where(good, v, bx[k]) for k, v in xs.items()}
    xr_sg = jax.lax.stop_gradient(xr)
    scale_r = impact_speed(xr_sg["h"], xr_sg["g"]) / xr_sg["d"]  # omega = nu * scale
    p_r = sp(xr_sg)
    lo, hi = jnp.where(good, br["lo"], t_b - 0.5), jnp.where(good, br["hi"], t_b + 0.5)
    sign = jnp.where(good, br["sign"], 1.0)  # the benign depth grows with spin

    def residual(t, a):
        xa, p_a, scale_a, sign_a = a
        depth, _ = drop(xa, xa["h"], nu_map(t, p_a) * scale_a, law, tol)
        return sign_a * FSCALE * jnp.log(depth / xa["target"])

    t_root, conv = bisect(residual, lo, hi, (xr, p_r, scale_r, _guard(sign, status, guard, x, "spin")))
    status = jnp.where((status == 0) & ~conv, _CODE[NOT_CONVERGED], status)
    t_root = _guard(t_root, status, guard, x, "spin")
    nu = nu_map(t_root, p_r)
    return _assemble(status, sg, br, nu * scale_r, nu, om_of, x)


def _evaluate_impl(x, kind, law, tol, guard):
    """All drops of a flat batch (dict of 1-D arrays of one length; "largest": 1
    where the largest root is wanted, else 0)."""
    one = _height_one if kind == "height" else _spin_one
    return map_chunked(partial(one, law=law, tol=tol, guard=guard), x)


# traced input: derivatives from the jitted jvp (see _runtime.traced_batch)
_evaluate, _traced = traced_batch(_evaluate_impl, ("kind", "law", "tol", "guard"))


# --------------------------------------------------------------------------- public API


def _describe(kind, code, i, s, r, named):
    """The ValueError text of the first bad drop of a concrete result r (flat index
    i of its status s), with the reachable range where the target is out of it."""
    msg = MESSAGES[code - 1]

    def get(a):
        return value_at(a, i, s.shape)

    if code in _RANGE_CODES:
        def unit(v):
            return f"h = {fmt_h(v)}" if kind == "height" else f"omega = {v:.6g} rad/s"

        lo, hi = get(r.reach_lo), get(r.reach_hi)
        # Bounded laws approach their deepest depth as omega -> infinity without reaching it.
        hi_at = "the limit omega -> infinity" if code == _CODE[S_DEEP_BOUNDED] else f"at {unit(get(r.hi_at))}"
        msg += (f": target {fmt_len(get(named['target']))}; reachable range {fmt_len(lo)} "
                f"(at {unit(get(r.lo_at))}) to {fmt_len(hi)} ({hi_at})")
        if kind == "height" and get(named["omega"]) != 0:
            msg += f" for omega = {get(named['omega']):.6g} rad/s"
    vals = ", ".join(f"{k}={get(v):.6g}" for k, v in named.items())
    return f"design_{kind}: {msg}{at_index(s, i)} ({vals}){how_many(s, 'cannot be designed')}"


def _run(kind, fixed, named, *, spin_law, tau, root, rtol, atol, max_steps, check, spin_params):
    law = law_taking(spin_law, spin_params)
    if root not in ("smallest", "largest"):
        raise ValueError(f"root must be 'smallest' or 'largest', got {root!r}")
    named = dict(named, **fixed, **spin_params)
    if tau is not None:
        named["tau"] = tau
    # Traced (under jit/vmap/grad): no ValueError can be raised, so the checks run
    # inside (`_runtime.batching.guard`), and no padding (an outer vmap would multiply it). Concrete:
    # numpy, so that no eager jax op compiles a program of its own.
    traced = any(is_traced(v) for v in named.values())
    xp = jnp if traced else np
    arrays = xp.broadcast_arrays(*(xp.asarray(v, dtype=float) for v in named.values()))
    shape = arrays[0].shape
    flat = {k: a.reshape(-1) for k, a in zip(named, arrays, strict=True)}
    n = flat["target"].shape[0]
    if n == 0:
        raise ValueError(f"design_{kind}: empty batch")
    if not traced:
        flat = pad(flat, bucket(n))  # copies of the first drop
    flat["largest"] = xp.full(flat["target"].shape, float(root == "largest"))
    static = dict(kind=kind, law=law, tol=Tolerances(float(rtol), float(atol), int(max_steps)),
                  guard=check and traced)
    if traced:
        r = jax.tree.map(lambda a: a[:n].reshape(shape), _traced(flat, **static))
    else:
        r = _cache.call("design", _evaluate, static, (flat,), lambda leaves: Design(*leaves))
        r = jax.tree.map(lambda a: jax.device_put(np.asarray(a)[:n].reshape(shape)), r)
    if not check:
        return r if traced else _warned(r._replace(warnings=validity(kind, r, named)))
    # traced: guarded inside the kernel already, on the values its derivatives need
    r = finish(r, _TRACED, lambda code, i, s: _describe(kind, code, i, s, r, named))
    return r.value if traced else _warned(r._replace(warnings=validity(kind, r, named, reach=False))).value


def _warned(r):
    """r, its warnings given through `warnings.warn` too (at the caller of the design)."""
    for w in r.warnings:
        warnings.warn(w, UserWarning, stacklevel=4)
    return r


def design_height(
    target: ArrayLike, d: ArrayLike, rho: ArrayLike, rho_g: ArrayLike, phi: ArrayLike, omega: ArrayLike, *,
    Kv: ArrayLike, Kz0: ArrayLike, g: ArrayLike = 9.81, spin_law: str | SpinLaw = "linear",
    tau: ArrayLike | None = None, root: str = "largest", rtol: float = 1e-12, atol: float = 1e-12,
    max_steps: int = 4096, check: bool = True, **spin_params: ArrayLike,
) -> jax.Array | Design:
    """Drop height h [m] whose predicted depth (`penetration_depth`, method="ode")
    equals `target`, for a sphere spinning at `omega`.

    Every array argument broadcasts numpy-style (one compile per batch size, padded
    to 8, 16, 32, ... drops), and the
    result is differentiable (jax.grad / jax.jacfwd / jax.vmap / jax.jit) in every
    argument by the implicit function theorem at the root.

    Args:
        target: the wanted depth delta [m], > 0.
        d: sphere diameter [m].
        rho: sphere density [kg/m^3].
        rho_g: grain density [kg/m^3].
        phi: packing fraction [1].
        omega: spin [rad/s] (0 allowed).
        Kv: as in `penetration`, and so are Kz0, g, spin_law, tau, the spin-law
            parameters (``C``, ``chi_max``), rtol, atol and max_steps; the defaults
            match `penetration_depth`'s, so predicting the designed drop with them
            returns the target (to 1e-9 relative or better).
        root: "largest" (default: the ordinary drop, on the branch that continues
            the omega = 0 one) or "smallest": which height to return where several
            give the target.
        check: True raises on targets out of reach (below); False returns a `Design`
            with ``status`` (and the reachable range) instead.

    The search. Heights run from the lowest admissible one to 100 m:
    - omega = 0: from h = 0, the sphere laid on the surface. The depth grows with h,
      so the reachable range is [depth at h = 0, depth at h = 100 m].
    - omega != 0: nu = omega d / sqrt(2 g h) grows without bound as h -> 0. With
      the linear law (chi = C nu, valid only for C nu < 1) the search starts at the
      height where C nu = 1 - 1e-3 (just above h* = (C omega d)^2 / (2 g)), where
      the depth is ~ 140 L (metres): it diverges at h*. With the bounded laws it
      starts at h = 1e-10 L (chi ~ chi_max there).
    - Above 100 m the model is out of its validity: the fall is no longer drag-free
      (a 25 mm steel sphere has a terminal speed of ~70 m/s in air, against
      sqrt(2 g h) = 44 m/s at 100 m), and impacts far above the ~6.5 m/s of the
      paper's experiments are not described by its drag law.
    The depth is evaluated on 64 points log-spaced in that range (in the distance to
    the singular height for the linear law). With spin it need not be monotone in h:
    from the singular end it falls while spin dominates, has a minimum, then rises
    with the impact energy, so a target above that minimum is reached at two
    heights. The last (largest-h) sign change on the grid is bisected, or the first
    with root="smallest"; an interior minimum is refined by zoom passes, so that
    targets in a dip between grid points are found too. `Design.n_roots`
    counts the heights found. (The smallest root is often a drop of microns, where
    spin does all the work; the largest is the "ordinary" drop.)

    Validity. A design is a prediction only where the model holds. It warns
    (`warnings.warn`, and `Design.warnings`) for a designed drop far outside the
    drops the model was made for, "far" meaning beyond twice the top of the
    published range: a depth over 20 d (impact experiments into dry grains stop
    within ~10 d; deeper stops are known only in beds whose friction stops growing
    with depth, unlike the model's depth-linear one), an impact speed sqrt(2 g h) over 13 m/s
    (the drag law was calibrated at 0.2 to 6.5 m/s), or |nu| over 30 (the largest
    published spinning drop: nu = 14.2). With check=False it also warns when the
    reachable range's top lies beyond 20 d: it is the model's depth there, not a
    depth any bed is known to give. Under jit/vmap/grad nothing is judged.

    Raises:
        ValueError: (concrete inputs) naming the reachable range in mm when the
            target is shallower than the depth at h = 0 (omega = 0) or than the
            minimum over h (omega != 0), deeper than the depth at 100 m and at the
            low end, or when the inputs are invalid. Under jit/vmap/grad a runtime
            error instead, whose last line states the check and the drop's inputs.
    Returns:
        h [m] (array of the broadcast shape), or a `Design` with check=False.
    """
    check_x64("jaxpen.design_height")
    return _run("height", dict(omega=omega), dict(target=target, d=d, rho=rho, rho_g=rho_g, phi=phi, g=g,
                                                   Kv=Kv, Kz0=Kz0),
                spin_law=spin_law, tau=tau, root=root, rtol=rtol, atol=atol, max_steps=max_steps, check=check,
                spin_params=spin_params)


def design_spin(target: ArrayLike, d: ArrayLike, rho: ArrayLike, rho_g: ArrayLike, phi: ArrayLike, h: ArrayLike,
                *, Kv: ArrayLike, Kz0: ArrayLike, g: ArrayLike = 9.81, spin_law: str | SpinLaw = "linear",
                tau: ArrayLike | None = None, root: str = "smallest", rtol: float = 1e-12, atol: float = 1e-12,
                max_steps: int = 4096, check: bool = True, **spin_params: ArrayLike) -> jax.Array | Design:
    """Spin omega >= 0 [rad/s] whose predicted depth (`penetration_depth`,
    method="ode") at drop height `h` > 0 [m] equals `target` [m].

    Arguments as `design_height`, with the drop height h [m] given instead of omega.
    Broadcasts, jits, vmaps and differentiates the same way.

    The search variable maps onto the law's whole valid range of nu = omega d / v_i:
    t = -log(1 - chi / chi_sup) from 0 (no spin) to t_max:
    - linear (chi = C nu, valid only for C nu < 1, so chi_sup = 1): C nu = 1 - e^-t,
      up to C nu = 1 - 1e-3 (the depth diverges at nu = 1/C, beyond which the law is
      invalid; closer to it the depths are tens of metres and more, and the ODE
      needs ever more steps);
    - saturating: nu = chi_max t / C, up to t = 40 (chi = chi_max to rounding);
    - rational: nu = (chi_max / C) (e^t - 1), up to t = 36 (chi = chi_max (1 - 2e-16));
    - any other registered law: nu = e^t - 1 up to nu = 1e6.
    The depth is evaluated on 32 points of t, the root bracketed (the smallest spin,
    or the largest with root="largest", should the depth not be monotone) and
    bisected. Designs far outside the model's validity warn as in `design_height`
    (the linear law's reachable range runs to C nu = 1 - 1e-3, metres deep).

    Raises:
        ValueError: (concrete inputs) naming the reachable range in mm: "spin only
            deepens" for a target shallower than the depth at omega = 0; deeper than
            the law allows (saturating laws: the depth at nu -> infinity, where Kz =
            Kz0 (1 - chi_max); linear law: the depth at C nu = 1 - 1e-3, the law
            being invalid beyond nu = 1/C); or invalid inputs (C must be > 0: without
            it spin does nothing). Under jit/vmap/grad a runtime error instead (as
            design_height).
    Returns:
        omega [rad/s] (array of the broadcast shape), or a `Design` with check=False.
    """
    check_x64("jaxpen.design_spin")
    return _run("spin", dict(h=h), dict(target=target, d=d, rho=rho, rho_g=rho_g, phi=phi, g=g, Kv=Kv, Kz0=Kz0),
                spin_law=spin_law, tau=tau, root=root, rtol=rtol, atol=atol, max_steps=max_steps, check=check,
                spin_params=spin_params)
