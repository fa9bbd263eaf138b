"""A `Posterior` as an `arviz.InferenceData` (arviz, in the bayes extra)."""

import jax.numpy as jnp
import numpy as np

from .._inference import sample as _sample


def _arviz():
    try:
        import arviz
    except ImportError:
        raise ImportError("to_arviz needs arviz (the bayes extra): pip install 'jaxpen[bayes]'") from None
    return arviz


# the sampler's record per draw, under ArviZ's names (a record read from an older
# posterior.json may lack the tree depth and the energy)
_STATS = {"divergent": "diverging", "acceptance": "acceptance_rate", "steps": "n_steps", "tree_depth": "tree_depth",
          "energy": "energy"}


def to_arviz(post, target, static):
    """`Posterior.to_arviz` of post, whose likelihood reads the `Target` target with
    the static arguments static."""
    az = _arviz()
    fit = post.fit
    shape = (post.chains, post.draws)
    z = jnp.asarray(post.internal.reshape(-1, post.internal.shape[-1]))
    loglik = np.asarray(_sample.pointwise_log_likelihood(z, target, **static)).reshape(*shape, -1)
    data = fit.problem.data
    ln_y = np.where(np.asarray(data.is_ratio), np.asarray(data.log_meas) - np.asarray(data.log_ref),
                    np.asarray(data.log_meas))
    info = post.info
    stats = {name: np.asarray(info[key]) for key, name in _STATS.items() if key in info}
    stats["diverging"] = stats["diverging"].astype(bool)
    stats["step_size"] = np.broadcast_to(np.asarray(info["step_size"], float)[:, None], shape)
    ds = fit.data
    return az.from_dict(
        posterior={n: post.samples[n] for n in post.names},
        sample_stats=stats,
        log_likelihood={"ln_y": loglik},
        observed_data={"ln_y": ln_y},
        constant_data={**{k: ds.columns[k] for k in ("d", "rho", "rho_g", "phi", "h", "omega")},
                       "group": np.asarray(ds.group, str)},
        coords={"drop": [ds.row_label(i) for i in range(ds.n)]},
        dims={k: ["drop"] for k in ("ln_y", "d", "rho", "rho_g", "phi", "h", "omega", "group")},
        attrs={"inference_library": "blackjax", "creation_library": "jaxpen", "spin_law": fit.spin_law,
               "objective": fit.objective, "source": str(ds.path),
               "ln_y": "ln of the measured depth delta [m] (of the depth ratio for a ratio row); the "
                       "likelihood is Gaussian in ln_y with standard deviation noise / weight"},
    )
