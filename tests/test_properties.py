"""Property-based tests (hypothesis) of the public entry points.

1. `penetration` / `penetration_depth` on drops drawn from the valid domain, for
   every shipped spin law, with and without spin decay: finite positive depths,
   finite gradients, agreement with the closed form, monotone in h and |omega|.
2. Bad input: a ValueError naming the argument (eager), an exception naming the
   problem under `jax.jit` and `jax.vmap`, and with `check=False` a status exactly
   where the input is bad and NaN only there.
3. `load_csv` on randomly mutated files: a clean `DataError` naming the file (and
   the line and column), or a `Dataset` with every row and no silent change;
   `fit` on valid mutations.
4. `Dataset.from_columns` and `fit` on mutated columns.

Some tests carry explicit cases of their own (`@example`, a test of one input),
whose comment says what they guard.

In the fast tier the "jaxpen-properties" profile below fixes the seed
(derandomize): the same examples every run. The slow tier (`python -m pytest -m
slow`) runs every test of this file randomized, with 3 times its examples
(`examples`), so that each run explores inputs no earlier one tried. No deadline
(the first example of a test includes JAX compiles), no example database. Run time
is mostly JAX compiles: see "The compiled programs". The example counts keep the
fast tier's share within its budget; a comment at each test gives its count.
"""

import functools
import math
import os
import re
import warnings
from statistics import NormalDist

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, event, example, given, settings
from hypothesis import strategies as st

import jaxpen

# The slow tier (`python -m pytest -m slow`, tests/conftest.py) sets the variable: every
# test then draws fresh examples, this many times its count, and a failure prints the
# `@reproduce_failure` that replays it.
EXPLORE = int(os.environ.get("JAXPEN_HYPOTHESIS_EXPLORE", "0"))
settings.register_profile(
    "jaxpen-properties",
    derandomize=not EXPLORE,  # the fast tier: a fixed seed, the same examples every run
    deadline=None,  # the first example of a test may include JAX compiles
    database=None,  # nothing read from or written to .hypothesis/
    max_examples=10,  # the default; each test sets its own (`examples`)
    print_blob=bool(EXPLORE),
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.load_profile("jaxpen-properties")


def examples(n):
    """A test's example count: n in the fast tier, EXPLORE x n in the slow one."""
    return n * max(EXPLORE, 1)

N = 12  # drops in every batch, rows of the data set: one compile per program
G = 9.81
SHIPPED = ("linear", "saturating", "rational")
PARAMS = {law: jaxpen.SPIN_LAWS[law].params for law in SHIPPED}
H_SPIN = 1e-6  # smallest height [m] given a spin: d depth/dh ~ nu / h at fixed omega
MSG = {m.split(" ")[0]: m for m in jaxpen.model.MESSAGES if " must be " in m}  # argument -> its message
NO_STOP = next(m for m in jaxpen.model.MESSAGES if "never stops" in m)
CODE = {m: i + 1 for i, m in enumerate(jaxpen.model.MESSAGES)}  # message -> status value


def test_shipped_laws_are_registered():
    assert set(SHIPPED) <= set(jaxpen.SPIN_LAWS)
    assert PARAMS == {"linear": ("C",), "saturating": ("C", "chi_max"), "rational": ("C", "chi_max")}
    assert set(MSG) == {"d", "rho", "rho_g", "phi", "h", "omega", "g", "Kv", "Kz0", "tau", "C", "chi_max", "lam"}


# ---------------------------------------------------------------------------------
# Drops from the valid domain
# ---------------------------------------------------------------------------------

def real(lo, hi, **kw):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False, **kw)


TAU = st.one_of(st.just(0.0), real(0.0, 2.0))
HEIGHT = st.one_of(st.just(0.0), real(0.0, 1.0))


def chi_cap(law, x):
    """Largest |chi| drawn: 0.9, and below 0.99 chi_max for the bounded laws."""
    return 0.9 if law == "linear" else min(0.9, 0.99 * x["chi_max"])


def nu_for_chi(law, chi, x):
    """Inverse of the shipped laws: the nu >= 0 with chi(nu) = chi."""
    C = x["C"]
    if law == "linear":
        return chi / C
    cm = x["chi_max"]
    if law == "saturating":
        return -cm / C * math.log1p(-chi / cm)
    return chi / (C * (1.0 - chi / cm))  # rational


def omega_for(law, x, h, chi, sign):
    """The spin [rad/s] that gives |chi(nu)| = chi for a drop from height h > 0."""
    return sign * nu_for_chi(law, chi, x) * math.sqrt(2 * G * h) / x["d"]


@st.composite
def bed(draw, law, decay):
    """Sphere, bed, drag coefficients, the law's parameters (and tau) of a drop."""
    x = {"d": draw(real(0.005, 0.1)), "rho": draw(real(1000.0, 20000.0)), "rho_g": draw(real(1000.0, 3000.0)),
         "phi": draw(real(0.5, 0.65)), "Kv": draw(real(0.1, 2.0)), "Kz0": draw(real(1.0, 50.0)),
         "C": draw(real(1e-3, 1.0))}
    if law != "linear":
        x["chi_max"] = draw(real(0.01, 0.99))
    if decay:
        x["tau"] = draw(TAU)
    return x


@st.composite
def drop(draw, law, decay):
    """One valid drop: h in [0, 1] m; a spin (|chi(nu)| < 0.9) only from h >= H_SPIN."""
    x = draw(bed(law, decay))
    x["h"] = h = draw(HEIGHT)
    x["omega"] = 0.0
    if h >= H_SPIN:
        chi = draw(real(0.0, 1.0, exclude_max=True)) * chi_cap(law, x)
        x["omega"] = omega_for(law, x, h, chi, draw(st.sampled_from([1.0, -1.0])))
    return x


def stack(drops):
    return {k: np.array([x[k] for x in drops], dtype=float) for k in drops[0]}


def drops(law, decay):
    """A batch of N independent valid drops (dict of (N,) arrays)."""
    return st.lists(drop(law, decay), min_size=N, max_size=N).map(stack)


@st.composite
def height_series(draw, law, decay):
    """N drops of one sphere and bed without spin, from strictly increasing heights."""
    x = draw(bed(law, decay))
    h0 = draw(st.one_of(st.just(0.0), real(0.0, 0.1)))
    steps = draw(st.lists(real(1e-4, 0.08), min_size=N - 1, max_size=N - 1))
    out = {k: np.full(N, v) for k, v in x.items()}
    out["h"] = h0 + np.concatenate([[0.0], np.cumsum(steps)])
    out["omega"] = np.zeros(N)
    return out


@st.composite
def spin_series(draw, law, decay):
    """N drops of one sphere and bed from one height h > 0, with |chi(nu)| strictly
    increasing from 0 (so |omega| increasing; the sense of rotation drawn)."""
    x = draw(bed(law, decay))
    h = draw(real(H_SPIN, 1.0))
    steps = draw(st.lists(real(0.2, 1.0), min_size=N - 1, max_size=N - 1))
    s = np.concatenate([[0.0], np.cumsum(steps)])
    chi = s / s[-1] * draw(real(0.1, 1.0, exclude_max=True)) * chi_cap(law, x)
    signs = draw(st.lists(st.sampled_from([1.0, -1.0]), min_size=N, max_size=N))
    out = {k: np.full(N, v) for k, v in x.items()}
    out["h"] = np.full(N, h)
    out["omega"] = np.array([omega_for(law, x, h, c, sg) for c, sg in zip(chi, signs)])
    return out


# ---------------------------------------------------------------------------------
# The compiled programs
# ---------------------------------------------------------------------------------
# JAX compiles a program once per shape and static argument, and here every program
# takes batches of N drops, so each compiles once. Compiled one after the other they
# would take about a minute on two cores (the gradient programs with spin decay
# 8-10 s each). So the first test that needs one builds them all (`_compiled`):
# this thread traces and lowers each and two threads run XLA's compiler on them,
# while this thread compiles jaxpen's own programs (concrete `penetration`, `fit`)
# by running them once. Only XLA compiles run concurrently; all tracing is here.

INPUTS = ("d", "rho", "rho_g", "phi", "h", "omega", "g", "Kv", "Kz0")
REST = ("d", "rho", "rho_g", "phi", "omega", "g")


def keys(law, decay=False):
    return INPUTS + PARAMS[law] + (("tau",) if decay else ())


def wrt(law, decay):
    """The arguments the gradient programs differentiate in."""
    return ("h", "Kv", "Kz0") + PARAMS[law] + (("tau",) if decay else ())


def penetration(x, law="linear", **kw):
    """`jaxpen.penetration` of a batch {argument: (N,) values} (g 9.81 if absent)."""
    return jaxpen.penetration(
        x["d"], x["rho"], x["rho_g"], x["phi"], x["h"], x["omega"], Kv=x["Kv"], Kz0=x["Kz0"],
        g=x.get("g", G), spin_law=law, **{p: x[p] for p in PARAMS[law]}, **kw)


def _gradients(law, decay):
    """jax.jit of jax.value_and_grad of the summed depths of a batch; the drops are
    independent, so the gradient of the sum holds each drop's own derivatives."""

    def total(diff, rest):
        depth = penetration({**rest, **diff}, law, tau=diff.get("tau")).depth
        return jnp.sum(depth), depth

    return jax.jit(jax.value_and_grad(total, has_aux=True)), (wrt(law, decay), REST)


def _per_drop(x):
    return jaxpen.penetration_depth(x["d"], x["rho"], x["rho_g"], x["phi"], x["h"], x["omega"],
                                    Kv=x["Kv"], Kz0=x["Kz0"], g=x["g"], C=x["C"], method="exact")


@functools.cache
def _programs():
    """name -> (jitted function, the keys of each of its dict arguments)."""
    out = {("grad", law, decay): _gradients(law, decay) for decay in (False, True) for law in SHIPPED}
    out.update({("exact", law): (jax.jit(lambda x, law=law: penetration(x, law, method="exact").depth),
                                 (keys(law),)) for law in SHIPPED})
    # The checks under jit and vmap (their traced branch) do not depend on the
    # method, so these two use the closed form, whose compile is the cheap one; the
    # ODE under jax.jit is checked through ("grad", "linear", False).
    out["jit"] = jax.jit(lambda x: penetration(x, method="exact").depth), (keys("linear"),)
    # jax.vmap under jax.jit: an eager jax.vmap whose equinox error raises can leave
    # JAX's runtime token failed, which JAX then reports at interpreter exit.
    out["vmap"] = jax.jit(jax.vmap(_per_drop)), (keys("linear"),)
    out["jit grad exact"] = (jax.jit(jax.grad(lambda diff, x: jnp.sum(
        penetration({**x, **diff}, method="exact").depth))), (("Kv",), keys("linear")))
    return out


def _spec(names):
    return {k: jax.ShapeDtypeStruct((N,), jnp.float64) for k in names}


@functools.cache
def _compiled(name):
    """A program of `_programs`, compiled at its first use (the fast tier uses few)."""
    fn, args = _programs()[name]
    return fn.lower(*map(_spec, args)).compile(), args


def run(name, *batches):
    """Run a compiled program on batches (dicts of (N,) values; g 9.81 if absent)."""
    fn, args = _compiled(name)
    return fn(*({k: jnp.asarray(b.get(k, np.full(N, G)), float) for k in ks} for b, ks in zip(batches, args)))


def depth_and_grads(law, decay, batch):
    """Depths (N,) and {argument: d depth / d argument (N,)} under jax.jit(jax.grad)."""
    (_, depth), grads = run(("grad", law, decay), batch, batch)
    return np.asarray(depth), {k: np.asarray(v) for k, v in grads.items()}


# ---------------------------------------------------------------------------------
# 1. Valid drops
# ---------------------------------------------------------------------------------

# 8 examples per (law, decay): each runs four batches of N drops.
@pytest.mark.slow  # 8 examples of 6 law/decay cases, each compiling its batch's solves
@pytest.mark.parametrize("decay", [False, True], ids=["constant-spin", "decay"])
@pytest.mark.parametrize("law", SHIPPED)
@settings(max_examples=examples(8))
@given(data=st.data())
def test_valid_drops(law, decay, data):
    batch = data.draw(drops(law, decay), label="batch")
    depth, grad = depth_and_grads(law, decay, batch)
    assert np.all(np.isfinite(depth)) and np.all(depth > 0), depth
    for k in wrt(law, decay)[1:]:
        assert np.all(np.isfinite(grad[k])), (k, grad[k])
    # d depth / dh: finite where h > 0, and at h = 0 the analytic limit (README)
    assert np.all(np.isfinite(grad["h"])), grad["h"]
    # Signs: more drag, shallower; a larger spin parameter raises |chi| (lowers
    # Kz), deeper; a faster spin decay, shallower. The last two vanish without
    # spin, where the sensitivities' noise decides the sign: they are compared as
    # elasticities (p d depth/dp against the depth).
    assert np.all(grad["Kv"] < 0) and np.all(grad["Kz0"] < 0), (grad["Kv"], grad["Kz0"])
    tol = 1e-6 * depth
    for p in PARAMS[law]:
        assert np.all(grad[p] * batch[p] >= -tol), (p, grad[p])
    if decay:
        assert np.all(grad["tau"] * batch["tau"] <= tol), grad["tau"]
    else:
        exact = np.asarray(run(("exact", law), batch))
        np.testing.assert_allclose(depth, exact, rtol=1e-8, atol=0)

    series = data.draw(height_series(law, decay), label="heights")
    depth_h, _ = depth_and_grads(law, decay, series)
    assert np.all(np.diff(depth_h) > 0), depth_h  # at omega = 0, deeper from higher

    # Spin only lowers Kz: deeper with |omega|. With a decaying spin the effect can
    # fall below the solver's accuracy (a fast decay at a small v_i), so there the
    # depth must only never fall by more than that.
    series = data.draw(spin_series(law, decay), label="spins")
    depth_w, _ = depth_and_grads(law, decay, series)
    if not decay or series["tau"][0] == 0:
        assert np.all(np.diff(depth_w) > 0), depth_w
    else:
        assert np.all(np.diff(depth_w) >= -1e-9 * depth_w[1:]), depth_w


# 3 examples (the decay program is compiled for test_valid_drops already): the
# h-gradient at rest with spin decay is finite, not NaN.
@pytest.mark.slow  # the spin-decay ODE's sensitivities compile for 20 s
@settings(max_examples=examples(3))
@given(batch=drops("linear", True), tiny=st.lists(real(5e-324, 2e-308), min_size=N // 2, max_size=N // 2))
def test_h_gradient_at_rest_with_decay(batch, tiny):
    batch["h"] = np.ravel(np.column_stack([np.zeros(N // 2), tiny]))  # h = 0, subnormal h
    batch["omega"] = np.zeros(N)
    _, grad = depth_and_grads("linear", True, batch)
    assert np.all(np.isfinite(grad["h"])), grad["h"]


# For 0 < h << 1 um, d depth/dh is its limit at rest (below u0 = 2 h~ = 1e-8), not off
# by ~3e-12 / sqrt(h / m) (3 % at h = 1e-20 m) as the ODE's own derivative would be.
@pytest.mark.slow  # its gradient program compiles for 18 s; tests/test_exact.py checks the limit at rest
@settings(max_examples=examples(3), phases=[Phase.explicit, Phase.generate])
@given(batch=drops("linear", False), tiny=st.lists(real(1e-300, 1e-15), min_size=N // 2, max_size=N // 2))
def test_h_gradient_is_continuous_at_rest(batch, tiny):
    # Drops 2k and 2k + 1: one sphere and bed without spin, from h = 0 and from a
    # tiny h > 0. d depth/dh changes by a relative ~h / L there (L >= 1 mm here).
    pairs = {k: np.repeat(v[::2], 2) for k, v in batch.items()}
    pairs["omega"] = np.zeros(N)
    pairs["h"] = np.ravel(np.column_stack([np.zeros(N // 2), tiny]))
    _, grad = depth_and_grads("linear", False, pairs)
    np.testing.assert_allclose(grad["h"][1::2], grad["h"][::2], rtol=1e-6)


# With spin decay and a spin, every derivative of the depth is finite for
# 0 < tau < ~1e-154 too, as the depth is (a tiny rate that underflows its square).
@pytest.mark.slow  # a gradient program of its own; tests/test_api.py and tests/test_solve.py check the same paths
@settings(max_examples=examples(3), phases=[Phase.explicit, Phase.generate])
@given(series=spin_series("linear", True), tiny=st.lists(real(1e-300, 1e-160), min_size=N, max_size=N))
def test_gradients_with_tiny_tau(series, tiny):
    series["tau"] = np.array(tiny)
    depth, grad = depth_and_grads("linear", True, series)
    assert np.all(np.isfinite(depth))
    for k in wrt("linear", True):
        assert np.all(np.isfinite(grad[k])), (k, grad[k])


def _near_smallest_normal():
    x = {"d": 0.0625, "rho": 1000.0, "rho_g": 1000.0, "phi": 0.5, "Kv": 1.0, "Kz0": 1.0, "C": 0.5, "tau": 1.0}
    return {k: np.full(N, v) for k, v in x.items()}


# With spin decay, d depth/dh is finite for nu = omega d / v_i just above the
# smallest normal double (about 2.2e-308 to 1e-307), e.g. d = 0.0625, rho = rho_g =
# 1000, phi = 0.5, h = 1, Kv = Kz0 = 1, C = 0.5, tau = 1, nu = 4e-308.
@pytest.mark.slow  # a gradient program of its own; tests/test_api.py and tests/test_solve.py check the same paths
@settings(max_examples=examples(3), phases=[Phase.explicit, Phase.generate])
@example(x=_near_smallest_normal())
@given(x=st.builds(lambda b: {k: np.full(N, v) for k, v in b.items()}, bed("linear", True)))
def test_h_gradient_with_nu_near_smallest_normal(x):
    x["h"] = np.full(N, 1.0)
    x["tau"] = np.maximum(x["tau"], 0.1)
    x["omega"] = np.geomspace(2.5e-308, 2e-307, N) * np.sqrt(2 * G * x["h"]) / x["d"]  # nu across the window
    depth, grad = depth_and_grads("linear", True, x)
    assert np.all(np.isfinite(depth))
    assert np.all(np.isfinite(grad["h"])), grad["h"]


# ---------------------------------------------------------------------------------
# 2. Bad input
# ---------------------------------------------------------------------------------

NONFINITE = st.sampled_from([math.nan, math.inf, -math.inf])
NOT_POSITIVE = st.one_of(NONFINITE, st.floats(max_value=0.0, allow_nan=False))
NEGATIVE = st.one_of(NONFINITE, st.floats(max_value=-math.ulp(0.0), allow_nan=False))
BAD_PHI = st.one_of(NONFINITE, st.floats(max_value=0.0, allow_nan=False), st.floats(min_value=1.0, allow_nan=False))
BAD_ARGS = ("d", "rho", "rho_g", "phi", "h", "omega", "g", "Kv", "Kz0", "C")


@st.composite
def bad_drop(draw, x):
    """(updates that make drop x invalid in one argument, the message it must give)."""
    arg = draw(st.sampled_from(BAD_ARGS))
    if arg == "phi":
        return {"phi": draw(BAD_PHI)}, MSG["phi"]
    if arg == "h":
        return {"h": draw(NEGATIVE)}, MSG["h"]
    if arg == "omega":  # not finite, or a spin with h = 0
        if draw(st.booleans()):
            return {"omega": draw(NONFINITE)}, MSG["omega"]
        w = draw(st.floats(allow_nan=False, allow_infinity=False).filter(lambda w: w != 0))
        return {"h": 0.0, "omega": w}, MSG["omega"]
    if arg == "C":  # linear law: C not finite or negative (never read as |C|), or C |nu| >= 1
        if draw(st.booleans()):
            return {"C": draw(NONFINITE)}, MSG["C"]
        h, C = draw(real(1e-3, 1.0)), draw(real(1e-3, 1.0)) * draw(st.sampled_from([1.0, -1.0]))
        s = draw(real(1.0 + 1e-6, 1e3))  # C |nu| = s
        w = draw(st.sampled_from([1.0, -1.0])) * s / abs(C) * math.sqrt(2 * G * h) / x["d"]
        return {"h": h, "C": C, "omega": w}, NO_STOP if C > 0 else MSG["C"]
    return {arg: draw(NOT_POSITIVE)}, MSG[arg]


@st.composite
def bad_batch(draw):
    """(valid batch, the same with 1 to 3 bad drops, {index: message})."""
    good = draw(drops("linear", False))
    good["g"] = np.full(N, G)
    idx = draw(st.lists(st.integers(0, N - 1), min_size=1, max_size=3, unique=True))
    bad, expect = {k: v.copy() for k, v in good.items()}, {}
    for i in idx:
        updates, message = draw(bad_drop({k: v[i] for k, v in good.items()}))
        for k, v in updates.items():
            bad[k][i] = v
        expect[i] = message
    return good, bad, expect


# 15 examples: each raises under jit twice (about 30 s in all): slow tier.
@pytest.mark.slow
@settings(max_examples=examples(15))
@given(case=bad_batch())
def test_bad_input(case):
    good, bad, expect = case
    first = min(expect)
    # eager: ValueError naming the argument, the first bad drop and the count
    with pytest.raises(ValueError) as e:
        penetration(bad)
    msg = str(e.value)
    assert msg.startswith(expect[first]) and f"at index ({first},)" in msg, msg
    assert f"({len(expect)} of {N} drops are invalid)" in msg, msg
    # check=False: a status exactly at the bad drops, NaN exactly there, and the
    # good drops as in the batch without the bad ones
    out = penetration(bad, check=False)
    status = np.asarray(out.status)
    want = np.zeros(N, int)
    for i, m in expect.items():
        want[i] = CODE[m]
    np.testing.assert_array_equal(status, want)
    for name in ("depth", "depth_tilde", "t_stop"):
        a = np.asarray(getattr(out, name))
        np.testing.assert_array_equal(np.isnan(a), status != 0, err_msg=name)
        assert np.all(np.isfinite(a[status == 0])), (name, a)
    ok = status == 0
    np.testing.assert_allclose(np.asarray(out.depth)[ok], np.asarray(penetration(good).depth)[ok], rtol=1e-12)
    # under jax.jit (closed form), and under jax.jit of jax.grad (ODE): an equinox
    # runtime error naming the problem (of the first bad drop)
    for name in ("jit", ("grad", "linear", False)):
        with pytest.raises(Exception) as e:
            jax.block_until_ready(run(name, bad, bad))
        assert expect[first] in str(e.value), (name, str(e.value)[-2000:])
    # under jax.vmap (one scalar drop per lane; closed form)
    with pytest.raises(Exception) as e:
        jax.block_until_ready(run("vmap", bad))
    assert any(m in str(e.value) for m in expect.values()), str(e.value)[-2000:]


# 5 examples: the decay program is compiled for test_valid_drops already.
@pytest.mark.slow  # the spin-decay ODE's gradient program, of its own in the fast tier
@settings(max_examples=examples(5))
@given(batch=drops("linear", True), i=st.integers(0, N - 1), tau=NEGATIVE)
def test_bad_tau_raises_under_jit(batch, i, tau):
    batch["tau"][i] = tau
    with pytest.raises(Exception) as e:
        jax.block_until_ready(depth_and_grads("linear", True, batch))
    assert MSG["tau"] in str(e.value), str(e.value)[-2000:]


# 3 examples: under jax.jit(jax.grad) a bad drop raises, its gradient never a
# silent 0.
@pytest.mark.slow  # a gradient program of its own; tests/test_api.py and tests/test_solve.py check the same paths
@settings(max_examples=examples(3))
@given(case=bad_batch())
def test_bad_input_under_jit_of_grad(case):
    _, bad, expect = case
    # method="exact": the checks are those of the ODE, and its compile is cheap
    with pytest.raises(Exception) as e:
        jax.block_until_ready(run("jit grad exact", bad, bad))
    assert expect[min(expect)] in str(e.value), str(e.value)[-2000:]


# 2 examples: an eager jax.grad compiles jaxpen's programs for it; a bad drop raises
# its check's message (not a TracerArrayConversionError).
@pytest.mark.slow  # a gradient program of its own; tests/test_api.py and tests/test_solve.py check the same paths
@settings(max_examples=examples(2))
@given(case=bad_batch())
def test_bad_input_under_eager_grad(case):
    _, bad, expect = case
    # method="exact": the checks are those of the ODE, and its compile is cheap
    f = lambda Kv: jnp.sum(penetration({**bad, "Kv": Kv}, method="exact").depth)
    with pytest.raises(Exception) as e:
        jax.block_until_ready(jax.grad(f)(jnp.asarray(bad["Kv"])))
    assert expect[min(expect)] in str(e.value), f"{type(e.value).__name__}: {e.value}"[:2000]


# ---------------------------------------------------------------------------------
# 3. CSV files, mutated
# ---------------------------------------------------------------------------------

HEADER = ("group", "d", "rho", "rho_g", "phi", "h", "omega", "delta", "sigma", "note")
REQUIRED = ("d", "rho", "rho_g", "phi", "h", "omega", "delta")
NUMERIC = REQUIRED + ("sigma", "g")
KNOWN = set(NUMERIC) | {"group"}
RULES = {"d": lambda x: x > 0, "rho": lambda x: x > 0, "rho_g": lambda x: x > 0, "phi": lambda x: 0 < x < 1,
         "h": lambda x: x >= 0, "omega": lambda x: True, "delta": lambda x: x > 0, "sigma": lambda x: x > 0,
         "g": lambda x: x > 0}


def _nu(c):
    with np.errstate(all="ignore"):
        return np.where(c["h"] > 0, np.abs(c["omega"]) * c["d"] / np.sqrt(2 * c["g"] * c["h"]), 0.0)


# The plausible SI ranges (docs: jaxpen._data.plausible.PLAUSIBLE), written out: (column a
# warning names, columns the quantity reads, quantity, lo, hi).
PLAUSIBLE = [
    ("d", ("d",), lambda c: c["d"], 2e-4, 0.5),
    ("rho", ("rho",), lambda c: c["rho"], 50, 25e3),
    ("rho_g", ("rho_g",), lambda c: c["rho_g"], 50, 25e3),
    ("phi", ("phi",), lambda c: c["phi"], 0.3, 0.74),
    ("h", ("h",), lambda c: c["h"], 0, 10),
    ("delta", ("delta",), lambda c: c["delta"], 1e-5, 1),
    ("delta", ("delta", "d"), lambda c: c["delta"] / c["d"], 0.01, 20),
    ("sigma", ("sigma", "delta"), lambda c: c["sigma"] / c["delta"], 1e-4, 1),
    ("omega", ("omega", "d"), lambda c: np.abs(c["omega"]) * c["d"] / 2, 0, 30),
    ("omega", ("omega", "d", "h", "g"), _nu, 0, 30),
]


def implausible_columns(cols):
    """The columns a unit warning must name: those with a quantity outside its range,
    judged in this order; a quantity that reads an earlier such column is not judged."""
    warned = set()
    for col in ("d", "rho", "rho_g", "phi", "h", "delta", "sigma", "omega"):
        for c, uses, f, lo, hi in PLAUSIBLE:
            if c != col or any(cols.get(u) is None for u in uses) or (set(uses) - {col}) & warned:
                continue
            with np.errstate(all="ignore"):
                q = f(cols)
            if np.any((q < lo) | (q > hi)):
                warned.add(col)
    return warned

# Two groups: a lab bed (heights, then spins at two heights) and a DEM-like bed
# (heights, then spins at one height). The first drop is laid on the bed (h = 0).
BEDS = {"lab": (0.025, 8160.0, 2500.0, 0.6, 0.39, 7.2, [(0.0, 0.0), (0.02, 0.0), (0.3, 0.0), (0.02, 12.0),
                                                       (0.02, 25.0), (0.3, 40.0)]),
        "dem run": (0.015, 7865.0, 2600.0, 0.554, 0.68, 26.84, [(0.005, 0.0), (0.01, 0.0), (0.05, 0.0),
                                                              (0.01, 100.0), (0.01, 200.0), (0.01, 300.0)])}


@functools.cache
def base():
    """The valid data set: {column: values} (floats; text for group and note)."""
    rows = [(g, d, rho, rho_g, phi, h, w, Kv, Kz0) for g, (d, rho, rho_g, phi, Kv, Kz0, hw) in BEDS.items()
            for h, w in hw]
    g, d, rho, rho_g, phi, h, w, Kv, Kz0 = (np.array(c) for c in zip(*rows))
    assert len(g) == N
    delta = np.asarray(jaxpen.penetration_depth(d, rho, rho_g, phi, h, w, Kv=Kv, Kz0=Kz0, C=0.05, method="exact"))
    delta = delta * np.exp(0.01 * np.random.default_rng(2).standard_normal(N))  # 1 % noise, seeded
    sigma = 0.01 * delta
    note = [f"run{i}" for i in range(N)]
    return dict(group=list(g), d=d, rho=rho, rho_g=rho_g, phi=phi, h=h, omega=w, delta=delta, sigma=sigma, note=note)


def base_text(col, i):
    v = base()[col][i]
    return v if isinstance(v, str) else repr(float(v))


class Table:
    """A CSV being mutated: header cells and rows of cells. Each cell is
    [text, key]: key (row, column) of the base value it still holds (its text may be
    padded or quoted), or None once its value was changed."""

    def __init__(self):
        self.header = [[c, c] for c in HEADER]
        self.rows = [[[base_text(c, i), (i, c)] for c in HEADER] for i in range(N)]
        self.blank_lines = {}  # position among the data rows -> text of a blank line


# Text that is not CSV structure (no comma, quote, CR or LF) and encodes as UTF-8.
FIELD_TEXT = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters=',"\r\n'), max_size=8)
NUMBER_TEXT = st.one_of(
    st.floats().map(repr),  # any float, nan and inf included
    st.floats(max_value=-math.ulp(0.0), allow_nan=False).map(repr),  # negative
    st.sampled_from(["1e300", "1.7976931348623157e308", "1e309", "-1e309", "9" * 400, "inf", "-inf", "Infinity",
                     "nan", "NaN", "-nan", "0", "-0", "0.0", "1e-320", "+5", "1_000", "0x10", "1", "1e", "--1",
                     ".", "e5", "5e", "١٢"]),
    st.integers(-10**6, 10**6).map(str),
)
SPACE = st.text(st.sampled_from(" \t"), min_size=1, max_size=3)


@st.composite
def cell_value(draw, old):
    """New text for a cell: blank, NaN, garbage, a number (negative, huge, any), or
    the old one padded with spaces or quoted (the value unchanged)."""
    kind = draw(st.sampled_from(["blank", "nan", "garbage", "number", "number", "pad", "quote", "pad"]))
    if kind == "blank":
        return draw(st.sampled_from(["", " ", "\t"])), False
    if kind == "nan":
        return draw(st.sampled_from(["nan", "NaN", "NAN", "-nan", " nan "])), False
    if kind == "garbage":
        return draw(FIELD_TEXT), False
    if kind == "number":
        return draw(NUMBER_TEXT), False
    if kind == "pad":
        return draw(SPACE) + old + draw(SPACE), True
    return '"' + old + '"', True


EDITS = ["cell"] * 6 + ["swap columns", "blank line"] * 2 + ["delete column", "duplicate column", "header cell",
                                                             "delete row"]


@st.composite
def mutate_table(draw, max_edits=3):
    """1 to max_edits edits of the base table: delete, duplicate or swap a column;
    change a cell (data or header); delete a row; insert a blank line."""
    t = Table()
    for _ in range(draw(st.integers(1, max_edits))):
        kind = draw(st.sampled_from(EDITS))
        ncol = len(t.header)
        if kind == "delete column" and ncol > 1:
            k = draw(st.integers(0, ncol - 1))
            del t.header[k]
            for r in t.rows:
                del r[k]
        elif kind == "duplicate column":
            k, j = draw(st.integers(0, ncol - 1)), draw(st.integers(0, ncol))
            t.header.insert(j, list(t.header[k]))
            for r in t.rows:
                r.insert(j, list(r[k]))
        elif kind == "swap columns":
            i, j = draw(st.integers(0, ncol - 1)), draw(st.integers(0, ncol - 1))
            t.header[i], t.header[j] = t.header[j], t.header[i]
            for r in t.rows:
                r[i], r[j] = r[j], r[i]
        elif kind == "cell" and t.rows:
            r, k = draw(st.integers(0, len(t.rows) - 1)), draw(st.integers(0, ncol - 1))
            cell = t.rows[r][k]
            text, same = draw(cell_value(cell[0]))
            t.rows[r][k] = [text, cell[1] if same else None]
        elif kind == "header cell":
            k = draw(st.integers(0, ncol - 1))
            text, same = draw(cell_value(t.header[k][0]))
            t.header[k] = [text, t.header[k][1] if same else None]
        elif kind == "delete row" and len(t.rows) > 1:
            del t.rows[draw(st.integers(0, len(t.rows) - 1))]
        elif kind == "blank line":
            t.blank_lines[draw(st.integers(0, len(t.rows)))] = draw(st.sampled_from(["", " ", "\t ", "  "]))
    return t


class File:
    """A serialised table: data (bytes), and for each line number (header = 1) the
    cells it holds, or None for a blank line; `touched`: lines that a byte-level edit
    changed (their cells hold no base value)."""

    def __init__(self, data, lines, touched=(), cut=None):
        self.data, self.lines, self.touched, self.cut = data, lines, set(touched), cut

    def is_touched(self, n):
        return n in self.touched or (self.cut is not None and n >= self.cut)

    def __repr__(self):
        return f"File({self.data!r}, touched={sorted(self.touched)}, cut={self.cut})"


TERMINATORS = st.sampled_from(["\n", "\r\n", "\r", "mixed"])


@st.composite
def serialise(draw, t, styles=TERMINATORS, boms=st.booleans()):
    """The table as CSV text, with a line-end style, optional trailing line end and
    UTF-8 byte-order mark."""
    lines = [t.header]
    for i, row in enumerate(t.rows):
        if i in t.blank_lines:
            lines.append(t.blank_lines[i])
        lines.append(row)
    if len(t.rows) in t.blank_lines:
        lines.append(t.blank_lines[len(t.rows)])
    style = draw(styles)
    ends = [draw(st.sampled_from(["\n", "\r\n", "\r"])) if style == "mixed" else style for _ in lines]
    if not draw(st.booleans()):
        ends[-1] = ""  # no line end after the last line
    texts = [ln if isinstance(ln, str) else ",".join(c[0] for c in ln) for ln in lines]
    for i in range(len(lines) - 1):
        if ends[i] == "\r" and texts[i + 1] == "" and ends[i + 1].startswith("\n"):
            ends[i] = "\r\n"  # CR, then an empty line's LF, would read as one CRLF
    text = "".join(a + b for a, b in zip(texts, ends))
    bom = "\ufeff" if draw(boms) else ""
    numbered = {n + 1: (None if isinstance(ln, str) else ln) for n, ln in enumerate(lines)}
    return text, bom, numbered


def line_of(text, i):
    """Line number (header = 1) of character i of text."""
    return len(re.findall(r"\r\n|\r|\n", text[:i])) + 1


def insertion_point(draw, text):
    i = draw(st.integers(0, len(text)))
    if 0 < i < len(text) and text[i - 1] == "\r" and text[i] == "\n":
        i -= 1  # not between the CR and LF of one line end
    return i


@st.composite
def byte_edit(draw, text, bom, kind):
    """Serialised bytes after a byte-level edit, the line it changed and the first
    line a truncation cut (None if none)."""
    if kind == "none":
        return (bom + text).encode(), set(), None
    if kind == "truncate":
        data = (bom + text).encode()
        p = draw(st.integers(0, len(data)))
        kept = data[:p].decode("utf-8", errors="ignore")
        return data[:p], set(), line_of(kept, len(kept)) if p < len(data) else None
    i = insertion_point(draw, text)
    if kind == "quote":
        ins = '"'
    elif kind == "bom":
        ins = "\ufeff"
    else:  # not UTF-8
        bad = draw(st.sampled_from([b"\xff", b"\xfe", b"\x80", b"\xc3", b"\xe9", b"\xed\xa0\x80", b"\xc0\xaf"]))
        return bom.encode() + text[:i].encode() + bad + text[i:].encode(), {line_of(text, i)}, None
    return (bom + text[:i] + ins + text[i:]).encode(), {line_of(text, i)}, None


@st.composite
def csv_file(draw, byte_kinds=("none", "none", "none", "truncate", "bom", "quote", "not utf-8")):
    t = draw(mutate_table())
    text, bom, numbered = draw(serialise(t))
    data, touched, cut = draw(byte_edit(text, bom, draw(st.sampled_from(byte_kinds))))
    return File(data, numbered, touched, cut)


# ---- an independent reading of the format (README, "Data format"; load_csv)

class Unpredictable(Exception):
    """A file this simple reader does not model: not UTF-8, or a field that opens a
    quote it does not close at its end (csv then reads on across commas and lines)."""


def fields_of(line):
    out = []
    for f in line.split(","):
        if f.startswith('"'):
            if len(f) >= 2 and f.endswith('"') and '"' not in f[1:-1]:
                f = f[1:-1]
            else:
                raise Unpredictable("quote")
        out.append(f)  # a quote inside an unquoted field is a character
    return out


def number_problem(col, text):
    s = text.strip()
    try:
        x = float(s)
    except ValueError:
        return True, None
    return not (math.isfinite(x) and RULES[col](x)), x


def expected(data):
    """What load_csv must do with these bytes: ("error", where) with where a list of
    (message fragment) of which the message must hold one, or ("ok", rows) with
    rows [(line, {column: text})]. Raises Unpredictable."""
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise Unpredictable("decode") from None
    if text == "":
        return "error", ["empty file"]
    lines = re.split(r"\r\n|\r|\n", text)
    if lines[-1] == "":
        lines.pop()  # the text ends with a line end
    rows = [(n + 1, fields_of(ln)) for n, ln in enumerate(lines)]
    _, header = rows[0]
    if not any(s.strip() for s in header):
        return "error", ["line 1: empty header row"]
    names = [s.strip() for s in header]
    for i, name in enumerate(names):
        if name == "":
            return "error", [f"line 1: column {i + 1} has no name"]
        if name in names[:i]:
            return "error", [f"line 1, column {name!r}: duplicate column name"]
    missing = [c for c in REQUIRED if c not in names]
    if missing:
        return "error", ["line 1: missing required column(s) " + ", ".join(map(repr, missing))]
    data_rows = [(n, f) for n, f in rows[1:] if any(s.strip() for s in f)]
    if not data_rows:
        return "error", ["header but no data rows"]
    counts = [f"line {n}: {len(f)} fields, the header has {len(names)}" for n, f in data_rows if len(f) != len(names)]
    if counts:
        return "error", counts
    problems, out = [], []
    for n, f in data_rows:
        cells = dict(zip(names, f))
        parsed = {}
        for c in names:
            if c in NUMERIC:
                bad, parsed[c] = number_problem(c, cells[c])
                if bad:
                    problems.append(f"line {n}, column {c!r}")
        if parsed.get("h") == 0 and parsed.get("omega") not in (None, 0) and RULES["h"](parsed["h"]) \
                and math.isfinite(parsed["omega"]):
            problems.append(f"line {n}, column 'omega'")
        if "group" in cells and cells["group"].strip() == "":
            problems.append(f"line {n}, column 'group'")
        out.append((n, cells))
    if problems:
        return "error", problems
    return "ok", (names, out)


def load(path):
    """load_csv's outcome: a Dataset or a DataError, and the warnings it gave."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            return jaxpen.load_csv(path), caught
        except jaxpen.DataError as e:
            return e, caught
        # any other exception fails the test with its traceback


def check_dataset(ds, names, rows, f, caught):
    """The Dataset holds every row of the file, each value as written."""
    assert ds.header == names
    assert ds.n == len(rows) and list(ds.lines) == [n for n, _ in rows]
    for c in NUMERIC:
        if c in names:
            want = np.array([float(cells[c].strip()) for _, cells in rows])
            np.testing.assert_array_equal(ds.columns[c], want, err_msg=c)
    assert (ds.columns["sigma"] is None) == ("sigma" not in names)
    if "g" not in names:
        np.testing.assert_array_equal(ds.columns["g"], np.full(ds.n, G))
    labels = [cells["group"].strip() for _, cells in rows] if "group" in names else ["all"] * ds.n
    assert list(ds.group) == labels
    assert ds.extra == {c: [cells[c] for _, cells in rows] for c in names if c not in KNOWN}
    # no silent change: every base value still in the file is the base value
    _check_untouched(ds, f)
    # a unit warning for each column (and only those) with values outside the plausible SI ranges
    messages = [str(w.message) for w in caught]
    warned = [re.search(r"column '([^']*)'", m).group(1) for m in messages]
    assert all(issubclass(w.category, jaxpen.model.UnitWarning) for w in caught), messages
    looks = implausible_columns(ds.columns)
    assert sorted(warned) == sorted(looks), (warned, looks)  # one warning per column
    assert list(ds.warnings) == messages  # kept on the data set, as warned


def _check_untouched(ds, f):
    if f.is_touched(1):
        return
    cols = [key for _, key in f.lines[1]]  # the base column each header cell still names (None: renamed)
    for i, n in enumerate(int(n) for n in ds.lines):
        if f.is_touched(n) or f.lines.get(n) is None:
            continue
        for col, (_, key) in zip(cols, f.lines[n]):
            if col is None or key is None or key[1] != col:
                continue
            row, c = key
            if c in NUMERIC:
                assert ds.columns[c][i] == base()[c][row], (n, c)
            elif c == "group":
                assert ds.group[i] == base()[c][row], (n, c)


def nonblank_rows(data):
    """The data lines (after the header) with anything but commas and spaces."""
    text = data.decode("utf-8-sig")
    return [ln for ln in re.split(r"\r\n|\r|\n", text)[1:] if ln.replace(",", "").strip()]


@pytest.fixture(scope="module")
def csv_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("mutated")


def outcome_of(f, path):
    path.write_bytes(f.data)
    return load(str(path))


def _csv_module_columns(text):
    """The oracle: Python's csv module on text (as load_csv's general path reads
    it, before it skips blank rows), as (header, columns)."""
    import csv
    import io

    rows = list(csv.reader(io.StringIO(text, newline="")))
    return rows[0], [list(c) for c in zip(*rows[1:])]


_SPECIAL = list('1.e-, \t\n\r"a\xa0\x1c\x00')  # what CSV rules and str.strip treat apart


@st.composite
def csv_like_text(draw):
    """Rows of fields from `_SPECIAL` joined by commas and LF or CRLF (a trailing
    line end or not), or free text from the same alphabet."""
    width = draw(st.integers(1, 4))
    field = st.one_of(st.text(st.sampled_from(list("1.e-a")), min_size=1, max_size=3),
                      st.text(st.sampled_from(_SPECIAL), max_size=3))
    rows = draw(st.lists(st.lists(field, min_size=width, max_size=width), min_size=1, max_size=4))
    end = draw(st.sampled_from(["\n", "\r\n"]))
    text = end.join(",".join(r) for r in rows) + draw(st.sampled_from(["", end]))
    return text if draw(st.booleans()) or draw(st.booleans()) else draw(st.text(st.sampled_from(_SPECIAL), max_size=40))


# 400 examples: no JAX here; the explicit ones: blank rows (whitespace to str.strip:
# ASCII, \x1c, NBSP; load_csv reads such a file again by the csv path, which skips
# them), a quoted field, a lone CR.
@settings(max_examples=examples(400))
@example(text="d,h\n1,2\n ,\t\n")
@example(text="d,h\n1,2\n\xa0,\x1c\n3,4")
@example(text='d,h\n"1",2\n')
@example(text="d,h\r1,2\r")
@example(text="1,1\n1,1\x1c")
@given(text=csv_like_text())
def test_plain_splitting_reads_what_the_csv_module_reads(text):
    from jaxpen._data.csvfile import plain

    view = plain(text)
    event("split plainly" if view is not None else "left to the csv module")
    if view is not None:  # where it reads a text, it reads the csv module's fields, and float's numbers
        head, columns = _csv_module_columns(text)
        assert (view.head, [view.column(j) for j in range(len(head))]) == (head, columns), repr(text)
        assert view.columns() == columns, repr(text)
        numbers = view.numbers(list(range(len(head))))
        if numbers is not None:  # the numbers load_csv reads: float of each field, stripped (numpy strips the same)
            assert numbers.tolist() == [[float(x.strip()) for x in row] for row in zip(*columns)], repr(text)


# 300 examples: no JAX here, 1 to 2 ms each.
@settings(max_examples=examples(300))
@given(f=csv_file())
def test_mutated_csv(csv_dir, f):
    path = csv_dir / "mutated.csv"
    got, caught = outcome_of(f, path)
    try:
        kind, what = expected(f.data)
    except Unpredictable as e:
        # not UTF-8, or a quote this reader does not model (test_stray_quote and
        # test_non_utf8_names_line check the line named): a DataError naming the
        # file and a line, or a Dataset with every row and no base value changed
        event(f"unpredictable: {e}")
        if isinstance(got, jaxpen.DataError):
            assert str(got).startswith(str(path)) and re.search(r", line \d+", str(got)), str(got)
        else:
            assert got.n == len(nonblank_rows(f.data)), (got.n, len(nonblank_rows(f.data)))
            _check_untouched(got, f)
        return
    event(kind)
    if kind == "error":
        assert isinstance(got, jaxpen.DataError), f"accepted a bad file; expected one of {what}"
        msg = str(got)
        assert msg.startswith(str(path)), msg
        assert any(w in msg for w in what), (msg, what)
    else:
        assert isinstance(got, jaxpen.Dataset), f"{got} (expected a valid data set)"
        names, rows = what
        check_dataset(got, names, rows, f, caught)


@st.composite
def quote_file(draw):
    """The base file with a stray quote opening one field."""
    t = Table()
    text, bom, numbered = draw(serialise(t))
    starts = [0] + [m.end() for m in re.finditer(r",|\r\n|\r|\n", text)]
    i = draw(st.sampled_from(starts[:-1] if text.endswith(("\n", "\r")) else starts))
    return File((bom + text[:i] + '"' + text[i:]).encode(), numbered, {line_of(text, i)})


def _plain(quote_at_line, field):
    """The base file, LF line ends, a quote opening the given field of a line."""
    t = Table()
    numbered = dict(enumerate([t.header] + t.rows, start=1))
    lines = [",".join(c[0] for c in cells) for cells in numbered.values()]
    cells = lines[quote_at_line - 1].split(",")
    cells[field] = '"' + cells[field]
    lines[quote_at_line - 1] = ",".join(cells)
    return File(("\n".join(lines) + "\n").encode(), numbered, {quote_at_line})


# 40 examples: no JAX. A stray quote is refused naming its line, or, where the CSV
# rules allow it, every row is read (the explicit examples: a quote in line 2's note
# field, and in the header's last name).
@settings(max_examples=examples(40))
@example(f=_plain(2, len(HEADER) - 1))  # line 2's note field opens a quote
@example(f=_plain(1, len(HEADER) - 1))  # so does the header's last name
@given(f=quote_file())
def test_stray_quote(csv_dir, f):
    path = csv_dir / "quote.csv"
    got, _ = outcome_of(f, path)
    (line,) = f.touched
    if isinstance(got, jaxpen.DataError):
        assert str(path) in str(got) and f"line {line}" in str(got), str(got)
    else:
        rows = nonblank_rows(f.data)
        assert got.n == len(rows), f"{got.n} rows read, the file has {len(rows)}"
        _check_untouched(got, f)


@st.composite
def non_utf8_file(draw, styles, boms):
    t = draw(mutate_table(max_edits=1))
    text, bom, numbered = draw(serialise(t, styles, boms))
    data, touched, _ = draw(byte_edit(text, bom, "not utf-8"))
    return File(data, numbered, touched)


def _latin1_note(end="\n", bom=""):
    """The base file with a Latin-1 'é' in line 5's note."""
    lines = [",".join(HEADER)] + [",".join(base_text(c, i) for c in HEADER) for i in range(N)]
    lines[4] = lines[4].replace("run3", "r\xe9sum\xe9")
    return File(bom.encode() + (end.join(lines) + end).encode("latin-1"), {}, {5})


def check_non_utf8(csv_dir, f):
    """A DataError naming the line, the byte and its place in the line (from 1,
    counting the file's bytes; a byte-order mark is bytes of line 1)."""
    path = csv_dir / "latin.csv"
    got, _ = outcome_of(f, path)
    try:
        f.data.decode("utf-8")
    except UnicodeDecodeError as e:
        start = e.start
    head = f.data[:start].decode("utf-8")
    ends = list(re.finditer(r"\r\n|\r|\n", head))
    line_start = len(head[:ends[-1].end()].encode()) if ends else 0
    assert {len(ends) + 1} == f.touched
    assert isinstance(got, jaxpen.DataError)
    where = f"{path}, line {len(ends) + 1}: byte {f.data[start]:#04x} (byte {start - line_start + 1} of the line)"
    assert str(got).startswith(where), (str(got), where)


# 20 examples: no JAX. The message names the line and the byte's position within
# it (not within the decoder's 8 kB chunk).
@settings(max_examples=examples(20))
@example(f=_latin1_note())
@given(f=non_utf8_file(st.sampled_from(["\n", "\r\n"]), st.just(False)))
def test_non_utf8_names_line(csv_dir, f):
    check_non_utf8(csv_dir, f)


# CR line ends and a byte-order mark: the line and byte are counted as the reader counts them
@settings(max_examples=examples(5), phases=[Phase.explicit, Phase.generate])
@example(f=_latin1_note("\r"))
@example(f=_latin1_note("\n", "\ufeff"))
@given(f=st.one_of(non_utf8_file(st.just("\r"), st.booleans()), non_utf8_file(TERMINATORS, st.just(True))))
def test_non_utf8_names_line_with_cr_or_bom(csv_dir, f):
    check_non_utf8(csv_dir, f)


# ---- fitting valid mutations

@st.composite
def benign_table(draw):
    """Edits that keep every row and value: swap columns, pad or quote cells and
    header names, blank lines, drop or rewrite the note column; optionally one
    depth changed to another valid value."""
    t = Table()
    changed = False
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["swap", "pad", "quote", "blank line", "note", "drop note", "delta"]))
        ncol = len(t.header)
        if kind == "swap":
            i, j = draw(st.integers(0, ncol - 1)), draw(st.integers(0, ncol - 1))
            t.header[i], t.header[j] = t.header[j], t.header[i]
            for r in t.rows:
                r[i], r[j] = r[j], r[i]
        elif kind in ("pad", "quote"):
            r, k = draw(st.integers(-1, N - 1)), draw(st.integers(0, ncol - 1))
            line = t.header if r < 0 else t.rows[r]
            text = line[k][0]
            if '"' not in text:
                line[k][0] = (draw(SPACE) + text + draw(SPACE)) if kind == "pad" else f'"{text}"'
        elif kind == "blank line":
            t.blank_lines[draw(st.integers(0, N))] = ""
        elif kind in ("note", "drop note"):
            k = [key for _, key in t.header].index("note") if "note" in [key for _, key in t.header] else None
            if k is None:
                continue
            if kind == "drop note":
                del t.header[k]
                for r in t.rows:
                    del r[k]
            else:
                r = draw(st.integers(0, N - 1))
                t.rows[r][k] = [draw(FIELD_TEXT), None]
        elif kind == "delta":
            k = [key for _, key in t.header].index("delta")
            r = draw(st.integers(0, N - 1))
            t.rows[r][k] = [repr(float(base()["delta"][r] * draw(real(0.8, 1.25)))), None]
            changed = True
    return t, changed


@functools.cache
def _base_fit():
    return jaxpen.fit(jaxpen.Dataset.from_columns(base()))


# 4 examples (the fit compiles once, ~10 s, then ~0.5 s a fit): slow tier, where fits
# of mutated columns are a second check of load_csv's tests above
@pytest.mark.slow
@settings(max_examples=examples(4))
@given(tc=benign_table(), data=st.data())
def test_fit_valid_mutated_csv(csv_dir, tc, data):
    t, changed = tc
    text, bom, numbered = data.draw(serialise(t))
    path = csv_dir / "fit.csv"
    path.write_bytes((bom + text).encode())
    with warnings.catch_warnings():
        warnings.simplefilter("error", jaxpen.model.UnitWarning)  # valid SI data: no unit warning
        res = jaxpen.fit(str(path))
    assert res.data.n == N and np.shape(res.predicted) == (N,) and np.all(np.isfinite(res.predicted))
    assert res.names == _base_fit().names
    if not changed:  # the same data, read from a differently written file: the same fit
        np.testing.assert_allclose(res.values, _base_fit().values, rtol=1e-9)
        np.testing.assert_allclose(res.predicted, _base_fit().predicted, rtol=1e-9)


def test_base_fit_converges():
    res = _base_fit()
    assert res.converged, res
    truth = {"Kv[lab]": 0.39, "Kz0[lab]": 7.2, "Kv[dem run]": 0.68, "Kz0[dem run]": 26.84, "C": 0.05}
    # each within z standard errors of the truth, z such that all five miss with chance 1e-3
    # (the errors are calibrated: benchmarks/calibration.py)
    z = NormalDist().inv_cdf(1 - 1e-3 / (2 * len(truth)))
    for name, value in truth.items():
        p = res.params[name]
        assert p.stderr is not None and abs(p.value - value) <= z * p.stderr, (name, p)


# ---------------------------------------------------------------------------------
# 4. Columns in memory
# ---------------------------------------------------------------------------------

def base_columns():
    """The base data set as columns of mixed kinds (lists, tuples, arrays, ints,
    numpy scalars), as from_columns documents."""
    b = base()
    return {"group": list(b["group"]), "d": np.array(b["d"]), "rho": [float(x) for x in b["rho"]],
            "rho_g": np.asarray(b["rho_g"]).astype(np.int64), "phi": [np.float64(x) for x in b["phi"]],
            "h": tuple(float(x) for x in b["h"]), "omega": np.array(b["omega"]), "delta": list(b["delta"]),
            "sigma": np.array(b["sigma"]), "note": list(b["note"])}


@st.composite
def represented(draw, keep):
    """The base columns (rows `keep`), each in a representation from_columns
    documents as valid: list, tuple, float or int array, numpy scalars, numbers as
    text (padded or not)."""
    b = base()
    cols = {}
    for c in HEADER:
        v = [b[c][i] for i in keep]
        if c in ("group", "note"):
            cols[c] = draw(st.sampled_from([list, tuple, np.array]))(v)
            continue
        form = draw(st.sampled_from(["list", "tuple", "array", "scalars", "text", "padded text"]))
        v = [float(x) for x in v]
        if form == "list":
            cols[c] = v
        elif form == "tuple":
            cols[c] = tuple(v)
        elif form == "array":
            cols[c] = np.array(v)
        elif form == "scalars":
            cols[c] = [np.float64(x) if x != int(x) else np.int64(int(x)) for x in v]
        elif form == "text":
            cols[c] = [repr(x) for x in v]
        else:
            cols[c] = [" " + repr(x) + "\t" for x in v]
    return cols


@st.composite
def reshaped_columns(draw):
    """The base columns in drawn representations, a subset of the rows kept in order."""
    keep = sorted(draw(st.sets(st.integers(0, N - 1), min_size=1)))
    return keep, draw(represented(keep))


BAD_TYPE = st.sampled_from([None, "", "  ", "abc", "1.2.3", True, False, np.True_, 1 + 2j, [1.0], b"0.1",
                            math.nan, math.inf, -math.inf, np.float64(np.nan), "nan", "-inf", "1e309", 10**400])


@st.composite
def bad_column_value(draw):
    """(column, index, bad value, the column the message must name)."""
    b = base()
    col = draw(st.sampled_from(["d", "rho", "rho_g", "phi", "h", "omega", "delta", "sigma", "group", "spin at rest"]))
    i = draw(st.integers(0, N - 1))
    if col == "group":
        v = draw(st.one_of(st.sampled_from(["", " ", "\t"]), st.integers(), st.floats(), st.none(), st.just(b"lab")))
        return "group", i, v, "group"
    if col == "spin at rest":  # h = 0 with omega != 0: the message names omega
        if b["h"][i] == 0:  # the drop laid on the bed, given a spin
            w = draw(st.floats(allow_nan=False, allow_infinity=False).filter(lambda w: w != 0))
            return "omega", i, draw(st.sampled_from([w, repr(w)])), "omega"
        if b["omega"][i] != 0:  # a spinning drop, from h = 0
            return "h", i, draw(st.sampled_from([0.0, -0.0, 0, "0", " 0.0 ", np.float64(0)])), "omega"
        col = "h"  # a drop without spin may have h = 0: a bad h instead
    if col == "omega":
        return col, i, draw(BAD_TYPE.filter(lambda v: not _finite_number(v))), col
    rule = RULES[col]
    out_of_range = st.floats(allow_nan=False).filter(lambda x: not rule(x))
    v = draw(st.one_of(BAD_TYPE.filter(lambda v: not _valid_number(col, v)), out_of_range,
                       out_of_range.map(repr), st.integers(-10**6, 0).filter(lambda x: not rule(x))))
    return col, i, v, col


def _finite_number(v):
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, str, np.floating)):
        return False
    try:
        return math.isfinite(float(v.strip() if isinstance(v, str) else v))
    except (ValueError, OverflowError):
        return False


def _valid_number(col, v):
    return _finite_number(v) and RULES[col](float(v.strip() if isinstance(v, str) else v))


# 100 examples: no JAX (fit refuses before it compiles anything).
@settings(max_examples=examples(100))
@given(case=bad_column_value(), cols=st.one_of(st.builds(base_columns), represented(range(N))))
def test_from_columns_refuses_bad_value(case, cols):
    col, i, value, named = case
    values = list(cols[col])
    values[i] = value
    cols[col] = values
    with pytest.raises(jaxpen.DataError) as e:
        jaxpen.Dataset.from_columns(cols)
    msg = str(e.value)
    assert msg.startswith(f"<columns>, index {i}, column '{named}': "), msg
    with pytest.raises(jaxpen.DataError) as e:
        jaxpen.fit(cols)
    assert str(e.value) == msg


# 60 examples: no JAX.
@settings(max_examples=examples(60))
@given(case=reshaped_columns())
def test_from_columns_keeps_every_row(case):
    keep, cols = case
    with warnings.catch_warnings():
        warnings.simplefilter("error", jaxpen.model.UnitWarning)
        ds = jaxpen.Dataset.from_columns(cols)
    b = base()
    assert ds.n == len(keep) and list(ds.lines) == list(range(len(keep)))
    for c in NUMERIC[:-1]:
        np.testing.assert_array_equal(ds.columns[c], np.asarray(b[c])[keep], err_msg=c)
    assert list(ds.group) == [b["group"][i] for i in keep]
    assert ds.extra == {"note": [b["note"][i] for i in keep]}


# 40 examples: no JAX.
@settings(max_examples=examples(40))
@given(col=st.sampled_from(HEADER), kind=st.sampled_from(["shorter", "longer", "missing", "2-d", "scalar"]))
def test_from_columns_refuses_bad_shape(col, kind):
    cols = base_columns()
    if kind == "shorter":
        cols[col] = list(cols[col])[:-1]
        named, where = (HEADER[1], f"index {N - 1}") if col == HEADER[0] else (col, f"index {N - 1}")
    elif kind == "longer":
        cols[col] = list(cols[col]) + [list(cols[col])[0]]
        named, where = (HEADER[1], f"index {N}") if col == HEADER[0] else (col, f"index {N}")
    elif kind == "missing":
        del cols[col]
        named, where = None, None
    elif kind == "2-d":
        cols[col] = np.asarray(cols[col]).reshape(N, 1)
        named, where = col, None
    else:
        cols[col] = list(cols[col])[0]
        named, where = col, None
    if kind == "missing" and col not in REQUIRED:
        assert jaxpen.Dataset.from_columns(cols).n == N  # optional columns may be left out
        return
    with pytest.raises(jaxpen.DataError) as e:
        jaxpen.Dataset.from_columns(cols)
    msg = str(e.value)
    assert msg.startswith("<columns>"), msg
    if kind == "missing":
        assert f"missing required column(s) '{col}'" in msg, msg
    elif where:
        assert f"{where}, column '{named}'" in msg, msg
    else:
        assert f"column '{named}'" in msg, msg
    with pytest.raises(jaxpen.DataError) as e:
        jaxpen.fit(cols)
    assert str(e.value) == msg
