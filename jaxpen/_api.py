"""Public SI-unit predictions: broadcasting, batching over devices, input checks."""

import os
from concurrent.futures import ThreadPoolExecutor
from functools import cache, partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from . import _cache
from ._exact import exact_depth_tilde
from ._scaling import length_scale, scale
from ._solve import Tolerances, ode_decay_depth_tilde, ode_depth_tilde
from ._spin import get_spin_law, kz_of_nu
from ._xla import elemental

CHUNK = 1024  # drops per vmapped while loop: bounds memory; larger chunks measured slower (cache)

_positive = lambda v: ~(v > 0) | ~jnp.isfinite(v)

# (input, message, test that fails); a bad input is replaced by the benign value
# below before anything is computed from it, so no NaN reaches a gradient.
_INPUT_CHECKS = (
    ("d", "d (sphere diameter, m) must be finite and > 0", _positive),
    ("rho", "rho (sphere density, kg/m^3) must be finite and > 0", _positive),
    ("rho_g", "rho_g (grain density, kg/m^3) must be finite and > 0", _positive),
    ("phi", "phi (packing fraction) must be in (0, 1)", lambda v: ~((v > 0) & (v < 1))),
    ("h", "h (drop height, m) must be finite and >= 0", lambda v: ~(v >= 0) | ~jnp.isfinite(v)),
    ("omega", "omega (spin, rad/s) must be finite, and 0 when h = 0 (nu = omega d / v_i is undefined)", None),
    ("g", "g (gravity, m/s^2) must be finite and > 0", _positive),
    ("Kv", "Kv must be finite and > 0", _positive),
    ("Kz0", "Kz0 must be finite and > 0", _positive),
    ("tau", "tau (dimensionless torque stress of the spin decay) must be finite and >= 0",
     lambda v: ~(v >= 0) | ~jnp.isfinite(v)),
)
NO_STOP = "the spin law needs |chi(nu)| < 1 (linear law: C |nu| < 1), else Kz(nu) <= 0 and the sphere never stops"
NO_EVENT = "no stop (v = 0) found within the solver's step budget max_steps; raise max_steps or loosen rtol/atol"
MESSAGES = tuple(m for _, m, _ in _INPUT_CHECKS) + (NO_STOP, NO_EVENT)
_CODE = {m: i + 1 for i, m in enumerate(MESSAGES)}  # status value of each message
_BENIGN = dict(d=0.02, rho=8000.0, rho_g=2500.0, phi=0.6, h=0.1, omega=0.0, g=9.81, Kv=0.4, Kz0=7.0, tau=0.0)


class Penetration(NamedTuple):
    """Result of `penetration` (arrays of the broadcast input shape).

    depth: final depth delta [m]; depth_tilde: delta / L [1]; t_stop: time from
    impact to rest [s]; nu: omega d / v_i [1]; Kz: Kz(nu) [1]; L: length scale [m];
    status: 0 where valid, else 1 + the index of the failed check in
    `jaxpen.MESSAGES` (only returned by `penetration(..., check=False)`).
    """

    depth: jnp.ndarray
    depth_tilde: jnp.ndarray
    t_stop: jnp.ndarray
    nu: jnp.ndarray
    Kz: jnp.ndarray
    L: jnp.ndarray
    status: jnp.ndarray


def _input_status(x, law):
    """Status of the inputs of drops x (arrays of one shape, tau only when the spin
    decays), before any solve: 0, or the code of the first failed input check or of
    a law without stopping point. Also returns the inputs with bad values replaced
    by benign ones (so no NaN reaches a gradient), their scaling and Kz(nu)."""
    status = jnp.zeros(jnp.shape(x["d"]), jnp.int32)
    for key, message, fails in reversed(_INPUT_CHECKS):
        if key not in x:
            continue
        bad = fails(x[key]) if fails else ~jnp.isfinite(x["omega"]) | ((x["h"] == 0) & (x["omega"] != 0))
        status = jnp.where(bad, _CODE[message], status)
    bad_inputs = status > 0
    xs = {k: jnp.where(bad_inputs, _BENIGN[k], x[k]) for k in _BENIGN if k in x}
    s = scale(xs["d"], xs["rho"], xs["rho_g"], xs["phi"], xs["h"], xs["omega"], xs["g"])
    Kz = kz_of_nu(xs["Kz0"], s.nu, law, {k: x[k] for k in law.params})
    return jnp.where(~(Kz > 0) & ~bad_inputs, _CODE[NO_STOP], status), xs, s, Kz


def _one_drop(x, law, method, tol):
    """One drop: x holds scalars (tau only when the spin decays)."""
    p = {k: x[k] for k in law.params}
    raw = scale(x["d"], x["rho"], x["rho_g"], x["phi"], x["h"], x["omega"], x["g"])
    status, xs, s, Kz = _input_status(x, law)
    # Benign values again where the law has no stopping point.
    ok_in = status == 0
    Kz_s, nu_s = jnp.where(ok_in, Kz, 1.0), jnp.where(ok_in, jnp.abs(s.nu), 0.0)
    u0 = 2.0 * s.h_tilde
    if method == "exact":
        if "tau" in x:
            raise ValueError("method='exact' has no closed form with spin decay (tau); use method='ode'")
        dt = exact_depth_tilde(u0, xs["Kv"], Kz_s)
        ts = jnp.full_like(dt, jnp.nan)  # the closed form gives no stop time
    elif method == "ode":
        if "tau" in x:
            # d nu / dt~ = -tau / v~_i (see decay_model); nu = 0 whenever v~_i = 0.
            # sqrt of a safe argument: d sqrt/dh is infinite at h = 0, and reverse mode
            # would multiply that by the zero cotangent of the unused branch (NaN)
            moving = s.h_tilde > 0
            rate = jnp.where(moving, xs["tau"] / jnp.sqrt(2.0 * jnp.where(moving, s.h_tilde, 1.0)), 0.0)
            Kz0_s = jnp.where(ok_in, xs["Kz0"], 1.0)
            dt, ts, ok = ode_decay_depth_tilde(u0, xs["Kv"], Kz0_s, nu_s, rate, law, p, tol=tol)
        else:
            dt, ts, ok = ode_depth_tilde(u0, xs["Kv"], Kz_s, tol=tol)
        status = jnp.where((status == 0) & ~ok, _CODE[NO_EVENT], status)
    else:
        raise ValueError(f"method must be 'ode' or 'exact', got {method!r}")
    nan = lambda a: jnp.where(status > 0, jnp.nan, a)
    return Penetration(nan(s.L * dt), nan(dt), nan(ts * s.T), raw.nu, Kz, s.L, status)


def _local(x, law, method, tol):
    """All drops of a flat batch on one device, in vmapped chunks of CHUNK drops."""
    n = next(iter(x.values())).shape[0]
    one = partial(_one_drop, law=law, method=method, tol=tol)
    # A batch of one chunk is a plain vmap, not a scan of length 1: under jvp a scan
    # traces its body's primal too (the solver once more), and compiles slower.
    return jax.vmap(one)(x) if n <= CHUNK else jax.lax.map(one, x, batch_size=CHUNK)


@cache
def block_program():
    """(jitted program, compiler_options) of the concrete blocks: with the
    elemental emitters it compiles 20 % faster and runs 20-30 % faster (measured,
    benchmarks/bench_emitters.py; see _xla)."""
    options = elemental()
    return jax.jit(_local, static_argnames=("law", "method", "tol"), compiler_options=options), options


def _evaluate_impl(x, law, method, tol, check=False):
    """All drops of a flat batch (dict of 1-D arrays of one length), split over
    every device when there are several (for traced input; see `_bucketed`).
    check: guard the inputs (see penetration)."""
    if check:
        # Guard the inputs too: under jit(grad) only values the backward pass needs
        # survive, and the solver needs these (a guard on the depth alone is
        # dropped there, and a bad drop's gradient would silently be 0). Here, not
        # in penetration: eager jax.grad ran its checks op by op (57 small compiles).
        guard = runtime_guard(_input_status(x, law)[0])
        x = {k: guard(v) for k, v in x.items()}
    local = partial(_local, law=law, method=method, tol=tol)
    devices = jax.devices()
    if len(devices) == 1:
        return local(x)
    # Pad to a multiple of the device count with copies of the first drop and lay
    # the batch out as (device, drop): GSPMD gives each device its own row.
    n = next(iter(x.values())).shape[0]
    k = -(-n // len(devices))
    sharding = NamedSharding(Mesh(np.array(devices), ("drops",)), PartitionSpec("drops"))
    x = {
        key: jax.lax.with_sharding_constraint(
            jnp.concatenate([v, jnp.broadcast_to(v[:1], (k * len(devices) - n,))]).reshape(len(devices), k), sharding
        )
        for key, v in x.items()
    }
    out = jax.vmap(local)(x)
    return jax.tree.map(lambda a: a.reshape(-1)[:n], out)


def traced_batch(impl, static_names):
    """(jit of impl, traced(x, **static)) for impl(x, **static) on a dict x of arrays.

    traced is the jitted impl, with its derivatives from the jitted jvp of impl. A
    jit between jax.grad and the depth's own custom_jvp would trace the solver
    twice, once for a primal that is then dropped (a grad program of `penetration`
    with spin decay: trace 2.65 -> 1.16 s, compile 2.77 -> 2.29 s, measured); here
    a derivative's program traces the solve once, and eager use still runs
    compiled programs. impl must not wrap its solves in a scan either (_local)."""
    jitted = jax.jit(impl, static_argnames=static_names)
    jvp = jax.jit(lambda x, dx, **st: jax.jvp(partial(impl, **st), (x,), (dx,)), static_argnames=static_names)

    @partial(jax.custom_jvp, nondiff_argnums=(1,))
    def run(x, static):
        return jitted(x, **dict(static))

    @run.defjvp
    def run_jvp(static, primals, tangents):
        return jvp(primals[0], tangents[0], **dict(static))

    return jitted, lambda x, **static: run(x, tuple(sorted(static.items())))


_evaluate, _traced = traced_batch(_evaluate_impl, ("law", "method", "tol", "check"))


SMALL = 64  # padded length of a concrete batch of at most this many drops


def bucket(n):
    """Padded batch length: 8, 16, ..., CHUNK, then multiples of CHUNK, so that
    concrete calls of similar sizes share one compiled program (a compile costs
    seconds, a few padded drops microseconds)."""
    if n > CHUNK:
        return -(-n // CHUNK) * CHUNK
    return max(8, 1 << (n - 1).bit_length())


def pad(x, size):
    """The numpy arrays of the pytree x (one leading length n <= size) padded along
    their first axis to size with copies of their first entry."""
    return jax.tree.map(lambda v: np.concatenate([v, np.repeat(v[:1], size - v.shape[0], axis=0)]), x)


def _bucketed(flat, law, method, tol):
    """All drops of a concrete batch (numpy arrays) on two compiled sizes only: a
    batch of at most SMALL drops is padded (with copies of its first drop) to SMALL,
    a larger one runs as CHUNK-drop calls (the last one padded). A new batch size
    then compiles nothing new; the padding costs at most one block (~10 ms).
    On CPU the blocks run on a thread per core: XLA runs one program on one core,
    and calls from several threads run at the same time (measured: 8192 drops
    15.5 -> 7.6 us/drop on 2 cores), where calls dispatched from one thread, or
    one program sharded over forced host devices, ran one after the other. With
    several devices the blocks go to them in turn."""
    n = flat["d"].shape[0]
    size = SMALL if n <= SMALL else CHUNK
    order = None
    if method == "ode" and n > size:
        # The lanes of a block step in lockstep until its slowest drop stops, and a
        # drop's step count follows its h~ (10,000 random drops: 38-66 steps, a
        # block's mean/max 0.69, 0.97 sorted by h~): blocks of similar h~ waste
        # less (8.0 -> 6.9 us/drop, median of 10). Each drop's numbers are its own.
        h_tilde = flat["h"] / length_scale(flat["d"], flat["rho"], flat["rho_g"], flat["phi"])  # numpy in, numpy out
        order = np.argsort(h_tilde, kind="stable")
        flat = {k: v[order] for k, v in flat.items()}
    devices = jax.devices()
    static = dict(law=law, method=method, tol=tol)
    program, options = block_program()

    def block(j):
        piece = pad({k: v[j * size:(j + 1) * size] for k, v in flat.items()}, size)
        if len(devices) > 1:
            piece = jax.device_put(piece, devices[j % len(devices)])
        out = _cache.call("penetration", program, static, (piece,), lambda leaves: Penetration(*leaves),
                          options=options)
        return [np.asarray(a) for a in out]  # waits for the block, in its thread

    parts = run_parallel(block, range(-(-n // size)), (size, len(devices), law, method, tol))
    out = [np.concatenate(a)[:n] for a in zip(*parts)]
    if order is not None:
        for a in out:
            a[order] = a.copy()
    return Penetration(*out)  # numpy: see penetration


_warm = set()  # keys of the programs run_parallel has called once


def run_parallel(fn, items, key):
    """[fn(item) for item in items] on the compute threads (`_pool`); fn calls
    one compiled program, named by the hashable `key`. Its first call runs alone:
    two threads would each trace and compile it."""
    items = list(items)
    out = []
    if key not in _warm and items:
        out.append(fn(items.pop(0)))
        _warm.add(key)
    return out + (list(_pool().map(fn, items)) if len(items) > 1 else [fn(i) for i in items])


@cache
def threads():
    """Compute threads: one per core on CPU; one elsewhere (a GPU runs calls in
    turn, and one thread's asynchronous dispatch already keeps it busy)."""
    if jax.devices()[0].platform != "cpu":
        return 1
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


@cache
def _pool():
    return ThreadPoolExecutor(threads(), "jaxpen")


def _is_traced(a):
    return isinstance(a, jax.core.Tracer)


def runtime_guard(status):
    """A function a -> a that raises at run time (equinox.branched_error_if) with the
    message of the first nonzero code in `status` (any shape) when there is one."""
    import equinox as eqx  # when a check is traced: `import jaxpen` is 0.26 s lighter without it

    bad = jnp.ravel(status) > 0
    first = jnp.ravel(status)[jnp.argmax(bad)]
    return lambda a: eqx.branched_error_if(a, jnp.any(bad), jnp.maximum(first - 1, 0), MESSAGES)


def _raise_or_flag(out, where):
    """Raise ValueError for concrete bad inputs; under a transformation, make the
    values raise at run time through equinox.error_if (never a silent NaN)."""
    status = out.status
    if _is_traced(status):
        guard = runtime_guard(status)
        return out._replace(depth=guard(out.depth), depth_tilde=guard(out.depth_tilde), t_stop=guard(out.t_stop))
    s = np.asarray(status)
    if s.any():
        idx = np.argwhere(s > 0)[0]
        code = int(s[tuple(idx)])
        loc = f" at index {tuple(int(i) for i in idx)}" if s.ndim else ""
        # values under jax.grad are tracers although the status is concrete: name those only
        vals = ", ".join(f"{k}={float(np.asarray(v)[tuple(idx)] if np.ndim(v) else v):.6g}" if not _is_traced(v)
                         else f"{k}=(traced)" for k, v in where.items())
        raise ValueError(
            f"{MESSAGES[code - 1]}{loc}: {vals}"
            + (f" ({int((s > 0).sum())} of {s.size} drops are invalid)" if s.size > 1 else "")
        )
    return out


def penetration(
    d, rho, rho_g, phi, h, omega, *, Kv, Kz0, g=9.81, spin_law="linear", tau=None, method="ode",
    rtol=1e-10, atol=1e-10, max_steps=4096, check=True, **spin_params,
):
    """Final depth and related quantities of spheres dropped into a granular bed.

    Every array argument broadcasts numpy-style; one call handles a batch, jitted
    and compiled once per shape, split across all JAX devices when there are several.

    Args:
        d: sphere diameter [m], > 0.
        rho: sphere density [kg/m^3], > 0.
        rho_g: grain (material) density [kg/m^3], > 0.
        phi: packing fraction [1], in (0, 1).
        h: drop height above the free surface [m], >= 0 (impact speed sqrt(2 g h)).
        omega: spin relative to the bed [rad/s]; must be 0 where h = 0.
        Kv, Kz0: dimensionless drag coefficients of Eq. 3 / Eq. 8, > 0.
        g: gravity [m/s^2].
        spin_law: name of the law chi(nu) (see `jaxpen.SPIN_LAWS`); its parameters
            are keyword arguments (linear: ``C``, chi = C nu; saturating and
            rational: ``C`` and ``chi_max``).
        tau: None (default) for the paper's constant spin; else the dimensionless
            torque stress >= 0 of spin decay: the spin falls
            at the constant rate d omega/dt = -tau g / d until it stops, and Kz
            follows nu(t) = omega(t) d / v_i (only with method="ode").
        method: "ode" (diffrax solve with a stopping event) or "exact" (Lambert-W
            closed form, valid because Kz(nu) is constant along a trajectory).
        rtol, atol, max_steps: ODE step-controller tolerances and step budget.
        check: if True (default) bad input raises ValueError (concrete inputs) or an
            equinox runtime error (under jit/vmap/grad); if False nothing raises and
            `status` flags bad drops, whose values are NaN.
    Returns:
        `Penetration` with fields of the broadcast shape.
    """
    law = get_spin_law(spin_law)
    missing = [k for k in law.params if k not in spin_params]
    extra = [k for k in spin_params if k not in law.params]
    if missing or extra:
        raise TypeError(f"spin law {law.name!r} takes parameters {law.params}; missing {missing}, unexpected {extra}")
    named = dict(d=d, rho=rho, rho_g=rho_g, phi=phi, h=h, omega=omega, g=g, Kv=Kv, Kz0=Kz0, **spin_params)
    if tau is not None:
        named["tau"] = tau
    tol = Tolerances(float(rtol), float(atol), int(max_steps))
    traced = any(_is_traced(v) for v in named.values())
    xp = jnp if traced else np  # concrete inputs: numpy, so that no shape compiles an eager op
    arrays = xp.broadcast_arrays(*(xp.asarray(v, dtype=float) for v in named.values()))
    shape = arrays[0].shape
    flat = {k: a.reshape(-1) for k, a in zip(named, arrays)}
    if flat["d"].shape[0] == 0:
        raise ValueError("penetration: empty batch")
    if traced:
        out = _traced(flat, law=law, method=method, tol=tol, check=check)
        out = jax.tree.map(lambda a: a.reshape(shape), out)
    else:  # reshaped in numpy and device_put: an eager reshape or jnp.asarray compiles once per new shape
        out = jax.tree.map(lambda a: jax.device_put(a.reshape(shape)), _bucketed(flat, law, method, tol))
    return _raise_or_flag(out, named) if check else out


def penetration_depth(d, rho, rho_g, phi, h, omega, *, Kv, Kz0, g=9.81, method="ode", **kwargs):
    """Final penetration depth delta [m]; see `penetration` for the arguments.

    The linear law's ``C`` (chi = C nu) is a keyword argument, like every spin-law
    parameter. Differentiable with jax.grad / jax.jacfwd in every argument.
    """
    return penetration(d, rho, rho_g, phi, h, omega, Kv=Kv, Kz0=Kz0, g=g, method=method, **kwargs).depth
