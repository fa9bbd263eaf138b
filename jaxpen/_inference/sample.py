"""NUTS on a fit's own likelihood: the log posterior density and its compiled,
vmapped sampler (blackjax, an optional dependency: the `bayes` extra).

The sampled coordinates z are the fit's internal theta of the free parameters
(`_inference.params.Layout`), then log noise. The likelihood is the fit's: the weighted
residuals r (`_inference.objective`, the fit's objective and weights) are Gaussian with
standard deviation noise, a free parameter, as the fit's covariance scales by
s^2 = loss / (n - k):

    log p(z) = -sum r^2 / (2 noise^2) - n log noise + log prior(natural(z)) + log |d natural / d z|

The gradient of r comes from forward mode (a Jacobian of a few columns, through
the closed form or the ODE): `_residuals` is a custom JVP whose tangent is
J @ t, linear in t, so reverse mode (jax.grad, as NUTS needs) transposes it
without differentiating the solver backwards. Where the model is invalid (no
stopping point, a failed solve) the density is -inf, never an error: warm-up
wanders far.
"""

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .objective import FitData, _residuals_natural
from .params import THETA_MAX, to_natural
from .priors import log_density as prior_log_density


def blackjax():
    """The blackjax module, or ImportError saying how to install it."""
    try:
        import blackjax as bj
    except ImportError:
        raise ImportError("a posterior needs blackjax (the bayes extra): pip install 'jaxpen[bayes]'") from None
    return bj


class Target(NamedTuple):
    """What the log density reads (arrays; a leading batch axis under `run`).

    data: the fit's `FitData` (N drops). base: (P,) theta of the fit (the fixed
    parameters' entries are used). free: (F,) positions of the free parameters in
    theta. kind, a, b (K,), internal (K,) bool: the priors of the F free
    parameters and the noise (K = F + 1), as `_inference.priors.as_arrays` gives them.
    """

    data: FitData
    base: jnp.ndarray
    free: jnp.ndarray
    kind: jnp.ndarray
    a: jnp.ndarray
    b: jnp.ndarray
    internal: jnp.ndarray


def _plain(theta, data, law, n_groups, decay, method):
    Kv, Kz0, spin = to_natural(theta, n_groups, data.lo, data.hi)
    return _residuals_natural(Kv, Kz0, spin, data, law, decay, method)[0]


@partial(jax.custom_jvp, nondiff_argnums=(2, 3, 4, 5))
def _residuals(theta, data, law, n_groups, decay, method):
    """Weighted residuals (N,) at theta (P,); its derivative is in theta only."""
    return _plain(theta, data, law, n_groups, decay, method)


@_residuals.defjvp
def _residuals_jvp(law, n_groups, decay, method, primals, tangents):
    theta, data = primals
    f = lambda t: (_plain(t, data, law, n_groups, decay, method),) * 2
    J, r = jax.jacfwd(f, has_aux=True)(theta)
    return r, J @ tangents[0]


def _log_jacobian(theta, n_groups, lo, hi):
    """(P,) log |d natural / d theta| of the map `to_natural`."""
    t = theta[2 * n_groups:]
    finite = jnp.isfinite(hi)
    width = jnp.where(finite, hi - lo, 1.0)
    shared = jnp.where(finite, jnp.log(width) - jax.nn.softplus(-t) - jax.nn.softplus(t), t)
    return jnp.concatenate([theta[:2 * n_groups], shared])


def log_density(z, target, law, n_groups, decay, method):
    """The log posterior density (up to a constant) at z (K,): -inf where the
    model is invalid or a prior is zero."""
    theta = target.base.at[target.free].set(z[:-1])
    log_noise = z[-1]
    r = _residuals(theta, target.data, law, n_groups, decay, method)
    loglik = -0.5 * jnp.sum(r**2) * jnp.exp(-2.0 * log_noise) - r.shape[0] * log_noise
    Kv, Kz0, spin = to_natural(theta, n_groups, target.data.lo, target.data.hi)
    natural = jnp.concatenate([Kv, Kz0, spin])[target.free]
    log_jac = _log_jacobian(theta, n_groups, target.data.lo, target.data.hi)[target.free]
    x = jnp.where(target.internal, z, jnp.append(natural, jnp.exp(log_noise)))
    jac = jnp.where(target.internal, 0.0, jnp.append(log_jac, log_noise))
    lp = loglik + jnp.sum(prior_log_density(x, target.kind, target.a, target.b) + jac)
    bounded = jnp.all(jnp.abs(z[:-1]) < THETA_MAX)  # the internal scale's edge: no data determine a value there
    return jnp.where(jnp.isfinite(lp) & bounded, lp, -jnp.inf)


@partial(jax.jit, static_argnames=("law", "n_groups", "decay", "method", "warmup", "draws", "target_accept"))
def run(keys, z0, z_fit, scale, target, *, law, n_groups, decay, method, warmup, draws, target_accept):
    """NUTS with Stan's window adaptation (a dense mass matrix; the step size tuned
    to a mean acceptance rate `target_accept`) for B fits of C chains each: keys
    (B, C, key), z0 (B, C, K) starts, z_fit (B, K) the fits (a chain whose start
    has no density starts there), scale (B, K) the fits' standard errors on the
    internal scale, target: a `Target` with leading axis B. Returns (positions
    (B, C, draws, K), then per draw (B, C, draws) the integration steps, whether
    it diverged, the acceptance rate, the tree depth and the Hamiltonian's energy
    (in the standard units u), then the step size (B, C))."""
    bj = blackjax()

    def one_fit(keys, z0, z_fit, scale, target):
        # in standard units u = (z - z_fit) / scale: the warm-up's first window, with
        # the identity mass matrix, then meets the fit's scales (log Kz0 may be known
        # to 0.5 %, a logit to 1), not trees of ~1000 steps
        ld = lambda u: log_density(z_fit + scale * u, target, law, n_groups, decay, method)
        adapt = bj.window_adaptation(bj.nuts, ld, is_mass_matrix_diagonal=False, target_acceptance_rate=target_accept)

        def chain(key, z):
            u = (z - z_fit) / scale
            u = jnp.where(jnp.isfinite(ld(u)), u, 0.0)
            k_warm, k_draw = jax.random.split(key)
            (state, params), _ = adapt.run(k_warm, u, num_steps=warmup)
            step = bj.nuts(ld, **params).step

            def body(st, k):
                st, info = step(k, st)
                return st, (z_fit + scale * st.position, info.num_integration_steps, info.is_divergent,
                            info.acceptance_rate, info.num_trajectory_expansions, info.energy)

            _, out = jax.lax.scan(body, state, jax.random.split(k_draw, draws))
            return out + (params["step_size"],)

        return jax.vmap(chain)(keys, z0)

    return jax.vmap(one_fit)(keys, z0, z_fit, scale, target)


def stack(targets):
    """One `Target` with a leading axis from a list of them."""
    return jax.tree.map(lambda *a: jnp.stack([jnp.asarray(x) for x in a]), *targets)


def starts(rng, z_fit, sd, chains):
    """(chains, K) starting points: the fit plus 2 sd of Gaussian jitter (sd (K,), the
    fit's standard errors on the internal scale), over-dispersed for R-hat."""
    return z_fit + 2.0 * sd * rng.standard_normal((chains, z_fit.size))


def as_numpy(out):
    return tuple(np.asarray(a) for a in out)


@partial(jax.jit, static_argnames=("law", "n_groups", "decay", "method"))
def pointwise_log_likelihood(z, target, *, law, n_groups, decay, method):
    """(D, N) log density of each row's measured value at each of D draws z (D, K):
    of ln y, y the measured depth [m] (or depth ratio), Gaussian about the model's
    with standard deviation noise / weight, as `log_density`'s likelihood has it
    (its sum over the rows is that likelihood plus sum(ln weight) - N ln(2 pi) / 2).
    The draws run in batches of 64: the memory is that of 64 solves of N drops."""

    def one(zi):
        theta = target.base.at[target.free].set(zi[:-1])
        r = _plain(theta, target.data, law, n_groups, decay, method)
        return (-0.5 * (r * jnp.exp(-zi[-1])) ** 2 - zi[-1] + jnp.log(target.data.weight)
                - 0.5 * jnp.log(2.0 * jnp.pi))

    return jax.lax.map(one, z, batch_size=64)
