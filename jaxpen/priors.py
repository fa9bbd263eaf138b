"""Priors for `JointFit.sample`: a mapping from parameter name to one of these
distributions, on the parameter's natural scale, or with internal=True on the
fit's internal one (log Kv, log Kz0, the logit of a bounded parameter's place in
its range, log tau, log noise). Unnamed parameters keep `default_priors`.

    fit.sample(priors={"Kz0[lab]": jaxpen.priors.lognormal(8.0, 0.5),
                       "chi_max": jaxpen.priors.uniform(0.2, 1.0)})
"""

from ._inference.priors import NOISE, Prior, default_priors, lognormal, loguniform, normal, uniform

__all__ = ["Prior", "uniform", "loguniform", "normal", "lognormal", "default_priors", "NOISE"]
