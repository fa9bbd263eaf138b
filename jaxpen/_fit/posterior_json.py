"""posterior.json: the layout of a `Posterior` as a document, and its reading back."""

import numpy as np

from .._files.io import check_header, json_safe, read_document, read_json
from .._inference.priors import Prior, resolve

FORMAT = "jaxpen-posterior"
VERSION = 1


def to_dict(post):
    """posterior.json's layout of the `Posterior` post (see `Posterior.to_dict`)."""
    info = {k: np.asarray(v).tolist() for k, v in post.info.items()}
    return json_safe({
        "format": FORMAT, "version": VERSION, "names": list(post.names),
        "priors": {n: p.to_dict() for n, p in post.priors.items()},
        "internal": post.internal.tolist(), "samples": {n: v.tolist() for n, v in post.samples.items()},
        "rhat": post.rhat, "ess": post.ess, "ess_tail": post.ess_tail, "info": info,
        "warnings": list(post.warnings),
        "fit": post.fit.to_dict(),
    })


def from_json(cls, path):
    """The `cls` (`Posterior`) the posterior.json at path holds (see `Posterior.from_json`)."""
    d = read_json(path, "posterior.json")
    try:
        check_header(d, FORMAT, VERSION)
        fit = read_document(d["fit"], path)
        priors = {n: Prior.from_dict(p) for n, p in d["priors"].items()}
        names = tuple(d["names"])
        if names != tuple(resolve(fit.layout, fit.weighted, priors)):
            raise ValueError(f"its parameters {list(names)} are not those its fit samples")
        internal = np.array(d["internal"], float)
        if internal.ndim != 3 or internal.shape[-1] != len(names):
            raise ValueError(f"its draws have shape {internal.shape}, not (chains, draws, {len(names)})")
        info = {k: (np.array(v) if isinstance(v, list) else v) for k, v in d["info"].items()}
        return cls(fit, names, internal, priors, info)
    except (ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{path}: not a complete jaxpen posterior.json ({type(e).__name__}: {e})") from None
