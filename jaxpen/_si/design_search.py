"""The search machinery of the inverse designs (`_si.design`): the depth on a grid of
the search variable, the bracket of a root, its bisection, and the maps from the
search variable to the unknown. Pure functions of scalars (one drop), vmapped by
`_si.design_kernel`."""

import math

import jax
import jax.numpy as jnp

from .._physics.exact import exact_depth_tilde
from .._physics.scaling import length_scale, spin_ratio
from .._physics.spin import builtin_name, kz_of_nu
from .api import one_drop

H_MAX = 100.0  # [m] top of the height search: beyond it the model is not valid (see design_height)
# The linear law is searched up to C nu = 1 - NU_MARGIN (it is invalid at C nu >= 1).
# The depth there is ~ L / (Kz0 NU_MARGIN), 140 L (metres) for the paper's Kz0: far
# beyond any bed. Closer to 1 the ODE needs ever more steps (~1600 at 1 - 1e-4 and
# ~40000 at 1 - 1e-6 for Kv = 0.39; the default budget is 4096), and the depths reach kilometres.
NU_MARGIN = 1e-3
N_GRID_HEIGHT = 64  # grid points of the height search (log-spaced)
N_GRID_SPIN = 32  # grid points of the spin search (the depth is monotone in spin for the shipped laws)
H_FLOOR = 1e-10  # lowest searched h / L where h = 0 is not allowed (spin with a bounded law)
_ZOOM_PASSES = 3  # refinements of an interior minimum: 31^3 = 3e4 narrower, its depth to ~1e-10
# Bisection stops when the bracket in the search variable is below _XTOL and
# |log(depth / target)| < _XTOL / FSCALE = 1e-9. The bracket rule drives it (the
# depth error at that point is ~1e-11); the depth rule is the guarantee. The ODE's
# depth moves in jumps of ~1e-11 where the step sequence changes, so asking the
# depth for 1e-11 could stall the bisection: hence the scaled residual.
_XTOL = 1e-11
FSCALE = 1e-2
_MAX_BISECTIONS = 256

# Spin search: the variable t = -log(1 - chi / chi_sup) runs over
# [0, t_max]; nu(t) below. chi_sup = 1 for the linear law (valid while C nu < 1),
# chi_max for the bounded ones. t_max puts chi at chi_sup to rounding (bounded laws)
# or at C nu = 1 - NU_MARGIN (linear).
_SPIN_MAPS = {
    "linear": (lambda t, p: -jnp.expm1(-t) / p["C"], -math.log(NU_MARGIN)),
    "saturating": (lambda t, p: p["chi_max"] * t / p["C"], 40.0),  # exp(-40) = 4e-18
    "rational": (lambda t, p: p["chi_max"] * jnp.expm1(t) / p["C"], 36.0),  # exp(-36) = 2e-16
}
_SPIN_MAP_OTHER = (lambda t, p: jnp.expm1(t), math.log1p(1e6))  # other laws: nu in [0, 1e6]

def grid_drop(x, h, omega, law, tol):
    """(depth [m], ok) for the search grid. Without spin decay Kz(nu) is constant
    along the trajectory, and the closed form (Lambert W0, docs/physics.md) agrees with
    the ODE to ~1e-11: it brackets the root as well, costs no ODE solve (whose step
    count grows as ~1/sqrt(Kz) near C nu = 1 and would set the pace of a whole
    vmapped batch), and keeps the compiled program to one ODE solver (the
    bisection's). With spin decay (tau) there is no closed form: the ODE is used."""
    if "tau" in x:
        return drop(x, h, omega, law, tol)
    L = length_scale(x["d"], x["rho"], x["rho_g"], x["phi"])
    Kz = kz_of_nu(x["Kz0"], spin_ratio(omega, x["d"], h, x["g"]), law, {k: x[k] for k in law.params})
    ok = (Kz > 0) & ((h > 0) | (omega == 0))
    Kz = jnp.where(ok, Kz, 1.0)
    r = 2.0 * x["Kv"] / Kz
    # exp(-(1 + r)) underflows for r > ~700 and jaxpen's exact form turns NaN; there
    # W0(xi) = O(r e^-r) and delta~ = 1/Kz + 1/(2 Kv) to rounding.
    dt = jnp.where(r > 600.0, 1.0 / Kz + 0.5 / x["Kv"], exact_depth_tilde(2.0 * h / L, x["Kv"], Kz))
    depth = L * dt
    return depth, ok & jnp.isfinite(depth) & (depth > 0)


def drop(x, h, omega, law, tol):
    """(depth [m], ok) of one drop through the kernel `penetration` maps over a batch,
    so the design sees exactly the depth penetration_depth(method="ode") reports."""
    y = {k: v for k, v in x.items() if k not in ("target",)}
    y["h"], y["omega"] = h, omega
    out = one_drop(y, law, "ode", tol)
    return out.depth, (out.status == 0) & jnp.isfinite(out.depth)


def search(evaluate, grid, largest):
    """Bracket a root of f = log(depth / target) over a grid of the search variable.

    evaluate: points (n,) -> (f, ok) of shape (n,), ok False where the drop has no
    valid depth. One pass evaluates the grid; where it shows an interior minimum,
    a few more passes zoom onto the minimum (n points in the two
    grid intervals around the current best each time, 31x narrower per pass), so a
    target in a dip between grid points is still found. All passes are one
    vmapped evaluation inside one while loop, so the ODE solver is compiled once.

    largest: a boolean (data, so that both choices run one compiled program).
    Returns dict: lo, hi (bracket of the smallest root, or with largest of the
    largest), sign (+1 when f(lo) <= 0 <= f(hi), else -1), found, n_roots
    (solutions seen), any_ok, the lowest depth found (s_min, f_min: the refined
    minimum) and the highest (s_max, f_max, on the grid: the depth is highest at
    an end of the range)."""
    n = grid.shape[0]
    frac = jnp.arange(n) / (n - 1)

    def body(st):
        p, f_c, ok_c, kc, a, c, s_best, f_best, need = st
        pts = jnp.where(p == 0, grid, a + (c - a) * frac)
        f, ok = evaluate(pts)
        fv = jnp.where(ok, f, jnp.inf)
        k = jnp.argmin(fv)
        km, kp = jnp.maximum(k - 1, 0), jnp.minimum(k + 1, n - 1)
        first = p == 0
        interior = (k > 0) & (k < n - 1) & ok[km] & ok[kp]
        need = jnp.where(first, interior & jnp.any(ok), need)
        better = first | (fv[k] < f_best)
        return (p + 1, jnp.where(first, f, f_c), jnp.where(first, ok, ok_c), jnp.where(first, k, kc),
                pts[km], pts[kp], jnp.where(better, pts[k], s_best), jnp.where(better, fv[k], f_best), need)

    init = (0, jnp.zeros(n), jnp.zeros(n, bool), 0, grid[0], grid[-1], grid[0], jnp.inf, jnp.zeros((), bool))
    st = jax.lax.while_loop(lambda st: (st[0] == 0) | (st[-1] & (st[0] <= _ZOOM_PASSES)), body, init)
    _, f, ok, kc, _, _, s_best, f_best, need = st
    neg = f <= 0
    pair = ok[:-1] & ok[1:] & (neg[:-1] != neg[1:])
    n_pairs = jnp.sum(pair)
    j = jnp.where(largest, n - 2 - jnp.argmax(pair[::-1]), jnp.argmax(pair))
    # No sign change on the grid, but the refined minimum dips below the target:
    # two roots, either side of it.
    dip = need & (n_pairs == 0) & (f_best <= 0)
    s_l, s_r = grid[jnp.maximum(kc - 1, 0)], grid[jnp.minimum(kc + 1, n - 1)]
    lo = jnp.where(n_pairs > 0, grid[j], jnp.where(largest, s_best, s_l))
    hi = jnp.where(n_pairs > 0, grid[j + 1], jnp.where(largest, s_r, s_best))
    sign = jnp.where(n_pairs > 0, jnp.where(f[j] <= 0, 1.0, -1.0), jnp.where(largest, 1.0, -1.0))
    f_hi = jnp.where(ok, f, -jnp.inf)
    k_max = jnp.argmax(f_hi)
    return dict(lo=lo, hi=hi, sign=sign, found=(n_pairs > 0) | dip, n_roots=n_pairs + 2 * dip,
                any_ok=jnp.any(ok), s_min=s_best, f_min=f_best, s_max=grid[k_max], f_max=f_hi[k_max])


def bisect(fn, lo, hi, args):
    """Root of fn(y, args) in [lo, hi] (fn(lo) <= 0 <= fn(hi) arranged by the caller),
    differentiable in args by the implicit function theorem."""
    import optimistix as optx  # when traced only, as diffrax (_solve)

    solver = optx.Bisection(rtol=0.0, atol=_XTOL, flip=False)
    sol = optx.root_find(fn, solver, 0.5 * (lo + hi), args, options=dict(lower=lo, upper=hi),
                         max_steps=_MAX_BISECTIONS, throw=False)
    return sol.value, sol.result == optx.RESULTS.successful


def height_map(x, law):
    """Search variable s in [0, s_max] of the height: h(s) = base + b expm1(s).

    - omega = 0: base = 0, b = 1e-10 L: h = 0 (the sphere laid on the surface) is
      the first point, log-spaced above 1e-10 L.
    - linear law with spin: C nu < 1 needs h > h* = (C omega d)^2 / (2 g); base is
      the height of C nu = 1 - 1e-3 (NU_MARGIN) and b = base - h*, so h - h* = b e^s:
      the grid is log-spaced in the distance to the singular height, where the
      depth ~ 1/(h - h*).
    - other laws with spin: h = 0 is excluded (nu = inf); base = b = 1e-10 L.
    All from stop-gradient inputs: the map is a fixed change of variable."""
    L = length_scale(x["d"], x["rho"], x["rho_g"], x["phi"])
    floor = H_FLOOR * L
    w = jnp.abs(x["omega"])
    if builtin_name(law) == "linear":
        h_star = (x["C"] * w * x["d"]) ** 2 / (2.0 * x["g"])
        singular = h_star > 0
        gap = jnp.maximum(h_star * ((1.0 - NU_MARGIN) ** -2 - 1.0), 1e-250)
    else:
        h_star, singular, gap = 0.0, jnp.zeros((), bool), floor
    base = jnp.where(w == 0, 0.0, jnp.where(singular, h_star + gap, floor))
    b = jnp.where(w == 0, floor, jnp.where(singular, gap, floor))
    s_max = jnp.log1p(jnp.maximum(H_MAX - base, 0.0) / b)
    return base, b, s_max, base < H_MAX


def spin_map(law):
    """(nu(t, params), t_max) of the spin search for a `SpinLaw`."""
    return _SPIN_MAPS.get(builtin_name(law), _SPIN_MAP_OTHER)
