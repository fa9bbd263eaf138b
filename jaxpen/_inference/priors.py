"""Priors of a posterior: four distributions, on a parameter's natural scale or on
the fit's internal one, and the weakly informative defaults.

A prior is data (a kind code and two numbers), not a function, so that every
choice of priors runs the one compiled sampler.
"""

import math
from collections.abc import Mapping
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

NOISE = "noise"  # the posterior's noise parameter (see `default_priors`)
KINDS = ("uniform", "loguniform", "normal", "lognormal")
_LOG_2PI = math.log(2.0 * math.pi)


@dataclass(frozen=True)
class Prior:
    """A prior density of one parameter.

    Made by `uniform`, `loguniform`, `normal`, `lognormal`. Whatever its support,
    the density is cut to the parameter's valid range (the internal scale never
    leaves it). a and b are in the units of the coordinate the prior is on: the
    fitted parameters and the noise are dimensionless.

    Attributes:
        kind: "uniform" (a, b: the interval), "loguniform" (a, b: the interval,
            a > 0; flat in log x), "normal" (a: mean, b: standard deviation) or
            "lognormal" (a: median > 0, b: standard deviation of log x).
        a: the first number of the distribution (see kind).
        b: the second number of the distribution (see kind).
        internal: the density is of the fit's internal coordinate theta (log Kv,
            log Kz0, the logit of a bounded parameter's position in its range, log
            tau, log noise) rather than of the parameter itself (default False).

    Raises:
        ValueError: when kind is not one of the four, a or b is not finite, a >= b
            (uniform, loguniform), a <= 0 (loguniform, lognormal) or b <= 0
            (normal, lognormal).
    """

    kind: str
    a: float
    b: float
    internal: bool = False

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"prior kind must be one of {KINDS}, got {self.kind!r}")
        a, b = float(self.a), float(self.b)
        if not (math.isfinite(a) and math.isfinite(b)):
            raise ValueError(f"{self}: its numbers must be finite")
        if self.kind in ("uniform", "loguniform") and not a < b:
            raise ValueError(f"{self}: needs a < b")
        if self.kind == "loguniform" and a <= 0:
            raise ValueError(f"{self}: needs 0 < a")
        if self.kind in ("normal", "lognormal") and b <= 0:
            raise ValueError(f"{self}: needs a positive spread b")
        if self.kind == "lognormal" and a <= 0:
            raise ValueError(f"{self}: needs a positive median a")

    def __str__(self):
        scale = ", internal" if self.internal else ""
        return f"{self.kind}({self.a:g}, {self.b:g}{scale})"

    @property
    def support(self):
        """(lo, hi): where the density is positive."""
        if self.kind in ("uniform", "loguniform"):
            return float(self.a), float(self.b)
        return (0.0 if self.kind == "lognormal" else -math.inf), math.inf

    def sample(self, rng, size=None):
        """Draws (numpy) of the coordinate the prior is on.

        Args:
            rng (numpy.random.Generator): the random number generator.
            size (int | tuple[int, ...] | None): the shape of the draws, as numpy's;
                None (default) for one draw.

        Returns:
            draws (float | numpy.ndarray): of shape `size`.
        """
        a, b = float(self.a), float(self.b)
        if self.kind == "uniform":
            return rng.uniform(a, b, size)
        if self.kind == "loguniform":
            return np.exp(rng.uniform(math.log(a), math.log(b), size))
        if self.kind == "normal":
            return rng.normal(a, b, size)
        return a * np.exp(b * rng.normal(size=size))

    def to_dict(self):
        """The prior as posterior.json keeps it.

        Returns:
            d (dict): {"kind": str, "a": float, "b": float, "internal": bool}.
        """
        return {"kind": self.kind, "a": float(self.a), "b": float(self.b), "internal": bool(self.internal)}

    @classmethod
    def from_dict(cls, d: Mapping) -> "Prior":
        """The prior a `to_dict` mapping describes.

        Args:
            d (Mapping): {"kind", "a", "b"} and, optionally, "internal" (default
                False), as `to_dict` writes them; a and b in the units of the
                coordinate the prior is on (dimensionless for the fitted parameters
                and the noise).

        Returns:
            prior (Prior): the prior of those numbers.

        Raises:
            KeyError: when d lacks "kind", "a" or "b".
            ValueError: when the numbers do not make a prior (see `Prior`), or a or
                b is not a number.
        """
        return cls(d["kind"], float(d["a"]), float(d["b"]), bool(d.get("internal", False)))


def uniform(lo, hi, *, internal=False):
    """Flat on (lo, hi).

    Args:
        lo (float): lower end of the interval (the parameter's unit; dimensionless
            for the fitted parameters and the noise).
        hi (float): upper end of the interval, > lo.
        internal (bool): if True, the density is of the fit's internal coordinate (see
            `Prior`) rather than of the parameter itself (default False).

    Returns:
        prior (Prior): the prior ("uniform", lo, hi).

    Raises:
        ValueError: when lo or hi is not finite, or lo >= hi.
    """
    return Prior("uniform", lo, hi, internal)


def loguniform(lo, hi, *, internal=False):
    """Flat in log x on (lo, hi): a scale-free prior on a positive parameter.

    Args:
        lo (float): lower end of the interval, > 0; otherwise as for `uniform`.
        hi (float): upper end of the interval, > lo.
        internal (bool): as for `uniform`.

    Returns:
        prior (Prior): the prior ("loguniform", lo, hi).

    Raises:
        ValueError: when lo or hi is not finite, lo <= 0, or lo >= hi.
    """
    return Prior("loguniform", lo, hi, internal)


def normal(mean, sd, *, internal=False):
    """Gaussian of mean `mean` and standard deviation `sd`.

    Args:
        mean (float): the mean (the parameter's unit; dimensionless for the fitted
            parameters and the noise).
        sd (float): the standard deviation, > 0 (the same unit).
        internal (bool): if True, the density is of the fit's internal coordinate (see
            `Prior`) rather than of the parameter itself (default False).

    Returns:
        prior (Prior): the prior ("normal", mean, sd).

    Raises:
        ValueError: when mean or sd is not finite, or sd <= 0.
    """
    return Prior("normal", mean, sd, internal)


def lognormal(median, sd_log, *, internal=False):
    """log x Gaussian, of median `median` and standard deviation `sd_log` of log x.

    Args:
        median (float): the median, > 0 (the parameter's unit; dimensionless for the
            fitted parameters and the noise).
        sd_log (float): the standard deviation of log x, > 0 (dimensionless).
        internal (bool): if True, the density is of the fit's internal coordinate (see
            `Prior`) rather than of the parameter itself (default False).

    Returns:
        prior (Prior): the prior ("lognormal", median, sd_log).

    Raises:
        ValueError: when median or sd_log is not finite, median <= 0, or
            sd_log <= 0.
    """
    return Prior("lognormal", median, sd_log, internal)


def default_priors(layout, weighted):
    """{name: Prior} for every free parameter of `layout` and the noise.

    Kv, Kz0: lognormal(1, 3), positive and spanning e^-6..e^6 at two sd. A spin
    parameter on a finite range (C of the linear law, where C nu_max < 1;
    chi_max in (0, 1)): flat on it. On a half line (C of the bounded laws, tau):
    lognormal(0.1, 3) and lognormal(1, 3). The noise, the standard deviation of a
    residual (dimensionless: in units of the stated errors with a sigma column,
    else the relative scatter of the depths): loguniform(1e-3, 1e3) and
    loguniform(1e-6, 1), flat in log (scale-free) over every plausible value.

    Args:
        layout (Layout): the fit's parameter layout (`FitResult.layout`): the
            parameters' names, their valid ranges and which are free.
        weighted (bool): whether the data have a sigma column (`FitResult.weighted`); it
            picks the noise's prior.

    Returns:
        priors (dict[str, Prior]): the free parameters in layout order, then "noise".
    """
    out = {}
    for name, (lo, hi), free in zip(layout.names, layout.ranges().values(), layout.free):
        if not free:
            continue
        base = layout.parse(name)[0]
        if base in ("Kv", "Kz0"):
            out[name] = lognormal(1.0, 3.0)
        elif math.isfinite(hi):
            out[name] = uniform(lo, hi)
        else:
            out[name] = lognormal(0.1 if base == "C" else 1.0, 3.0)
    out[NOISE] = loguniform(1e-3, 1e3) if weighted else loguniform(1e-6, 1.0)
    return out


def resolve(layout, weighted, priors):
    """The priors of every sampled parameter: the defaults, updated by `priors`
    ({name: Prior}). ValueError naming the parameter for an unknown or fixed
    name, a value that is not a `Prior`, or a support that misses the
    parameter's valid range."""
    out = default_priors(layout, weighted)
    ranges = {**layout.ranges(), NOISE: (0.0, math.inf)}
    for name, prior in (priors or {}).items():
        if name in layout.fixed:
            raise ValueError(f"priors: {name} is fixed (= {layout.fixed[name]:g}) and stays fixed; drop its prior "
                             "or refit without fixing it")
        if name not in out:
            raise ValueError(f"priors: unknown or unfitted parameter {name!r}; the sampled parameters are "
                             f"{list(out)}")
        if not isinstance(prior, Prior):
            raise ValueError(f"priors: {name} must be a jaxpen.priors distribution (uniform, loguniform, normal, "
                             f"lognormal), got {type(prior).__name__}")
        lo, hi = ranges[name]
        plo, phi = prior.support
        if not prior.internal and (phi <= lo or plo >= hi):
            raise ValueError(f"priors: {name} ~ {prior} puts no weight on its valid range ({lo:g}, {hi:g})")
        out[name] = prior
    return out


def as_arrays(priors):
    """(kind (K,) int, a (K,), b (K,), internal (K,) bool) of priors in order."""
    p = list(priors)
    return (np.array([KINDS.index(q.kind) for q in p]), np.array([q.a for q in p], float),
            np.array([q.b for q in p], float), np.array([q.internal for q in p]))


def log_density(x, kind, a, b):
    """Elementwise log density (K,) at x (K,) of the priors (kind, a, b) (jax)."""
    inside = (x > a) & (x < b)
    xp = jnp.where(x > 0, x, 1.0)  # the log branches at x <= 0 are not taken; keep their gradients finite
    logx = jnp.log(xp)
    bp = jnp.where(b > a, b, a + 1.0)
    ap = jnp.where(a > 0, a, 1.0)
    uniform_ = jnp.where(inside, -jnp.log(bp - a), -jnp.inf)
    loguni = jnp.where(inside & (x > 0), -logx - jnp.log(jnp.log(jnp.where(a > 0, bp / ap, 2.0))), -jnp.inf)
    sd = jnp.where(b > 0, b, 1.0)
    norm = -0.5 * ((x - a) / sd) ** 2 - jnp.log(sd) - 0.5 * _LOG_2PI
    lognorm = jnp.where(x > 0, -0.5 * ((logx - jnp.log(ap)) / sd) ** 2 - jnp.log(sd) - logx - 0.5 * _LOG_2PI,
                        -jnp.inf)
    return jnp.select([kind == 0, kind == 1, kind == 2], [uniform_, loguni, norm], lognorm)
