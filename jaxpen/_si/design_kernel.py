"""The kernels of the inverse designs: one drop's design (`height_one`,
`spin_one`) as a pure function of scalars, and the batch program over a flat batch
(`evaluate` for concrete input, `traced` under jit/vmap/grad), vmapped in chunks.

One drop's design runs the search of `design_search` (the grid, its zoom onto an
interior minimum, the bracket), then bisects the bracket with optimistix, whose
implicit adjoint gives the derivatives; where there is nothing to solve (a bad
input, a target out of reach) a benign stand-in problem is solved instead, so that
every lane of a batch runs a well-posed root find and no NaN reaches a gradient.
"""

from functools import partial

import jax
import jax.numpy as jnp

from .._data.checks import BENIGN, POSITIVE, invalid
from .._physics.exact import exact_depth_tilde
from .._physics.scaling import impact_speed, length_scale, spin_ratio
from .._physics.spin import builtin_name, kz_of_nu
from .._runtime import batching as _runtime
from .._runtime.batching import map_chunked, no_derivative, traced_batch
from .design_result import (
    CHECKED,
    CODE,
    H_DEEP,
    H_SHALLOW_REST,
    H_SHALLOW_SPIN,
    H_SPIN_TOO_LARGE,
    NO_VALID,
    NOT_CONVERGED,
    PARAM_FINITE,
    RULES,
    S_DEEP_BOUNDED,
    S_DEEP_LINEAR,
    S_DEEP_OTHER,
    S_SHALLOW,
    TRACED,
    Design,
)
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


def _input_status(x, kind, law):
    """Status of the inputs of one drop (0: fine) and the inputs with bad ones replaced."""
    status = jnp.zeros((), jnp.int32)
    for code, key in reversed(list(enumerate(CHECKED, 1))):
        if key in x:
            valid = POSITIVE if key == "C" and kind == "spin" else RULES.get(key, (None,))[0]
            status = jnp.where(invalid(key, x[key], jnp.isfinite, valid), code, status)
    for key in law.params:
        if key not in ("C", "chi_max"):
            status = jnp.where((status == 0) & ~jnp.isfinite(x[key]), CODE[PARAM_FINITE], status)
    bad = status > 0
    # Parameters of other laws have no benign value: they keep their own (finite) values.
    xs = {k: jnp.where(bad, BENIGN[k], v) if k in BENIGN else jnp.where(jnp.isfinite(v), v, 0.0)
          for k, v in x.items()}
    return status, xs


def _assemble(status, x_ok, br, value, nu, at, x):
    """Assemble a `Design` from the bracket, the root (value, nu) and the statuses;
    at maps the search variable to the unknown. The reachable range and where it
    lies come from the search's grid: their derivatives in the drop's inputs x are
    NaN (`no_derivative`), not the 0 of the grid's stop_gradient. Where an input is
    invalid the grid searched a stand-in drop: no range (NaN)."""
    t = x_ok["target"]
    nan = jnp.nan
    status_ok = status == 0
    v = jnp.where(status_ok, value, nan)
    reach_ok = br["any_ok"] & ((status == 0) | (status > CODE[PARAM_FINITE]))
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


def _guard(a, status, guard, x, kind):
    """a, made to raise at run time (`_runtime.batching.guard`, naming the check and the
    drop's inputs x) where status > 0, if guard. It is put on values the
    derivatives need (the root finder's arguments and its root), so the check
    survives jax.grad under jit, which drops checks on unused primal outputs."""
    if not guard:
        return a
    values = {k: v for k, v in x.items() if k != "largest"}
    return _runtime.guard(status, TRACED, values=values, where=f"design_{kind}: ")(a)


def _unreachable_status(br, shallow, deep):
    """Status for a target the search did not bracket (shallow, deep: codes)."""
    return jnp.where(br["found"], 0,
                     jnp.where(~br["any_ok"], CODE[NO_VALID], jnp.where(br["f_min"] > 0, shallow, deep)))


def height_one(x, law, tol, guard):
    """design_height for one drop (a dict of scalars)."""
    status, xs = _input_status(x, "height", law)
    sg = jax.lax.stop_gradient(xs)
    base, b, s_max, room = height_map(sg, law)
    status = jnp.where((status == 0) & ~room, CODE[H_SPIN_TOO_LARGE], status)

    def h_of(s):
        return base + b * jnp.expm1(s)

    def logratio(s):
        depth, ok = grid_drop(sg, h_of(s), sg["omega"], law, tol)
        return jnp.where(ok, jnp.log(depth / sg["target"]), jnp.nan), ok

    br = search(jax.vmap(logratio), jnp.linspace(0.0, s_max, N_GRID_HEIGHT), sg["largest"] > 0)
    shallow = jnp.where(sg["omega"] == 0, CODE[H_SHALLOW_REST], CODE[H_SHALLOW_SPIN])
    status = jnp.where(status == 0, _unreachable_status(br, shallow, CODE[H_DEEP]), status)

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
    status = jnp.where((status == 0) & ~conv, CODE[NOT_CONVERGED], status)
    s_root = _guard(s_root, status, guard, x, "height")
    h = base_r + b_r * jnp.expm1(s_root)
    nu = spin_ratio(xr["omega"], xr["d"], h, xr["g"])
    return _assemble(status, sg, br, h, nu, h_of, x)


def spin_one(x, law, tol, guard):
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
    status = jnp.where(status == 0, _unreachable_status(br, CODE[S_SHALLOW], CODE[deep]), status)

    # Benign stand-in where there is nothing to solve (see height_one): t = 1.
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
    status = jnp.where((status == 0) & ~conv, CODE[NOT_CONVERGED], status)
    t_root = _guard(t_root, status, guard, x, "spin")
    nu = nu_map(t_root, p_r)
    return _assemble(status, sg, br, nu * scale_r, nu, om_of, x)


def _evaluate_impl(x, kind, law, tol, guard):
    """All drops of a flat batch (dict of 1-D arrays of one length; "largest": 1
    where the largest root is wanted, else 0)."""
    one = height_one if kind == "height" else spin_one
    return map_chunked(partial(one, law=law, tol=tol, guard=guard), x)


# concrete input: `evaluate`; traced input: `traced`, derivatives from the jitted jvp
# (see _runtime.batching.traced_batch)
evaluate, traced = traced_batch(_evaluate_impl, ("kind", "law", "tol", "guard"))
