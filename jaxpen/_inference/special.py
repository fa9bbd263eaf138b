"""The few distribution functions the statistics need, in plain Python floats:
the chi^2 distribution and survival functions, the F(1, m) survival function, and
the chi^2(1) and F(1, m) quantiles. (SciPy is
not a dependency; these are the textbook series and continued fractions, tested
against SciPy.)"""

import math
from statistics import NormalDist

_EPS = 1e-15
_MAX_TERMS = 10_000


def _gammainc_lower_series(a, x):
    """P(a, x) by its power series (converges fast for x < a + 1)."""
    term = total = 1.0 / a
    for k in range(1, _MAX_TERMS):
        term *= x / (a + k)
        total += term
        if abs(term) < _EPS * abs(total):
            break
    return total * math.exp(-x + a * math.log(x) - math.lgamma(a))


def _gammainc_upper_fraction(a, x):
    """Q(a, x) by Lentz's continued fraction (converges fast for x > a + 1)."""
    tiny = 1e-300
    b = x + 1.0 - a
    c, d = 1.0 / tiny, 1.0 / b
    h = d
    for i in range(1, _MAX_TERMS):
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        d = tiny if abs(d) < tiny else d
        c = b + an / c
        c = tiny if abs(c) < tiny else c
        d = 1.0 / d
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < _EPS:
            break
    return h * math.exp(-x + a * math.log(x) - math.lgamma(a))


def chi2_sf(x, k):
    """P(X > x) for X ~ chi^2 with k degrees of freedom (the p-value of a chi^2)."""
    if x <= 0:
        return 1.0
    a, y = 0.5 * k, 0.5 * x
    return 1.0 - _gammainc_lower_series(a, y) if y < a + 1.0 else _gammainc_upper_fraction(a, y)


def chi2_cdf(x, k):
    """P(X <= x) for X ~ chi^2 with k degrees of freedom (the lower tail: small for
    a fit too good for its stated errors), without the cancellation of 1 - chi2_sf."""
    if x <= 0:
        return 0.0
    a, y = 0.5 * k, 0.5 * x
    return _gammainc_lower_series(a, y) if y < a + 1.0 else 1.0 - _gammainc_upper_fraction(a, y)


def chi2_1_ppf(level):
    """The `level` quantile of chi^2 with one degree of freedom: z^2 at (1 + level) / 2."""
    return NormalDist().inv_cdf(0.5 * (1.0 + level)) ** 2


def _t_sf(t, m):
    """P(T > t) for t >= 0, T ~ Student's t with m degrees of freedom: half the
    regularized incomplete beta I_{m / (m + t^2)}(m / 2, 1 / 2)."""
    return 0.5 * _betainc(0.5 * m, 0.5, m / (m + t * t))


def _betainc(a, b, x):
    """The regularized incomplete beta function I_x(a, b), by its continued fraction."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    front = math.exp(math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x))
    if x > (a + 1.0) / (a + b + 2.0):  # the fraction converges on the other side
        return 1.0 - front * _betacf(b, a, 1.0 - x) / b
    return front * _betacf(a, b, x) / a


def _betacf(a, b, x):
    tiny = 1e-300
    c, d = 1.0, 1.0 - (a + b) * x / (a + 1.0)
    d = 1.0 / (tiny if abs(d) < tiny else d)
    h = d
    for m in range(1, _MAX_TERMS):
        for num in (m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m)),
                    -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1))):
            d = 1.0 + num * d
            d = 1.0 / (tiny if abs(d) < tiny else d)
            c = 1.0 + num / c
            c = tiny if abs(c) < tiny else c
            h *= d * c
        if abs(d * c - 1.0) < _EPS:
            break
    return h


def f_1_sf(x, m):
    """P(F > x) for F ~ F(1, m): the two-sided tail of Student's t_m at sqrt(x)."""
    return 1.0 if x <= 0 else 2.0 * _t_sf(math.sqrt(x), m)


def f_1_ppf(level, m):
    """The `level` quantile of F(1, m): t^2 at the two-sided t_m quantile."""
    target = 0.5 * (1.0 - level)
    lo, hi = 0.0, 1.0
    while _t_sf(hi, m) > target:
        hi *= 2.0
    for _ in range(200):  # bisection to rounding: P(T > t) falls monotonically in t
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _t_sf(mid, m) > target else (lo, mid)
        if hi - lo <= 1e-15 * hi:
            break
    return (0.5 * (lo + hi)) ** 2
