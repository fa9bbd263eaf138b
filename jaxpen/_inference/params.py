"""The fit's parameters: one layout that every stage asks for the names, the
groups, the positions in theta, the bounds, what is fixed, and the internal scale.

A fit has Kv and Kz0 per group (bed), then the shared parameters: the spin law's
(``C``, ``chi_max``), then ``tau`` with spin decay. They are named ``Kv[group]``,
``Kz0[group]`` and by their own names, in that order.

theta, the optimiser's vector, holds log Kv, log Kz0, and each shared parameter
mapped from its open interval (lo, hi) onto the real line (the logit of
(x - lo) / (hi - lo) on a finite interval, log(x - lo) on a half line), so that
every iterate is a valid model: no clipping, no NaN.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

if TYPE_CHECKING:
    from jax.typing import ArrayLike

    from .._physics.spin import SpinLaw

PER_GROUP = ("Kv", "Kz0")
THETA_MAX = 40.0  # |theta| bound: parameters within e^-40..e^40 (or that close to a bound)
INSIDE = 8.0  # |theta| a refit starts a shared parameter within: 3e-4 of a finite range from its bound


@dataclass(frozen=True, eq=False)
class Layout:
    """Where each parameter of a fit sits, and what it may be.

    Kv and Kz0 lie in (0, inf), dimensionless; a shared parameter in its open
    interval (lo, hi). `to_internal` and `to_natural` map between the natural
    values and theta, the optimiser's unbounded vector.

    Attributes:
        groups: the group labels, sorted.
        law: the spin law's name.
        shared: the shared parameters' names (the law's, then "tau" with spin decay).
        lo: (S,) the lower end of each shared parameter's open interval.
        hi: (S,) the upper end of the same (may be inf).
        fixed: {name: value} held constant.
        spin_free: False when no drop spins, so that the shared parameters are
            not fitted.
    """

    groups: tuple
    law: str
    shared: tuple
    lo: np.ndarray
    hi: np.ndarray
    fixed: dict = field(default_factory=dict)
    spin_free: bool = True

    @classmethod
    def for_law(cls, groups: Sequence[str], law: SpinLaw, decay: bool, nu_max: float, *,
                spin_free: bool = True) -> Layout:
        """The layout of a fit of a spin law to drops of some groups.

        Args:
            groups: the group labels, sorted.
            law: the `SpinLaw`.
            decay: whether tau (spin decay) is a parameter.
            nu_max: the drops' largest |nu| (the linear law's bound on C is 1 / nu_max).
            spin_free: as the attribute.

        Returns:
            The `Layout`, with nothing fixed.
        """
        bounds = law.bounds(nu_max)
        if decay:
            bounds = {**bounds, "tau": (0.0, math.inf)}
        shared = tuple(law.params) + (("tau",) if decay else ())
        lo = np.array([bounds[p][0] for p in shared], float)
        hi = np.array([bounds[p][1] for p in shared], float)
        return cls(tuple(groups), law.name, shared, lo, hi, spin_free=bool(spin_free))

    # ---- names and positions --------------------------------------------------

    @staticmethod
    def name(base: str, group: str | None = None) -> str:
        """The name of a parameter.

        Args:
            base: "Kv", "Kz0" or a shared parameter's name.
            group: the group of a per-group parameter.

        Returns:
            ``Kv[group]``, ``Kz0[group]``, or the shared parameter's name.
        """
        return f"{base}[{group}]" if base in PER_GROUP else base

    @staticmethod
    def parse(name: str) -> tuple[str, str | None]:
        """The inverse of `name`.

        Args:
            name: a parameter's name, e.g. "Kv[lab]" or "C".

        Returns:
            (base, group), group None for a shared parameter.
        """
        base, sep, rest = name.partition("[")
        return (base, rest[:-1]) if sep and rest.endswith("]") and base in PER_GROUP else (name, None)

    @cached_property
    def names(self):
        return tuple(self.name(b, g) for b in PER_GROUP for g in self.groups) + self.shared

    @property
    def n_groups(self):
        return len(self.groups)

    @property
    def size(self):
        return len(self.names)

    @property
    def decay(self):
        return "tau" in self.shared

    @cached_property
    def _index(self):
        return {n: i for i, n in enumerate(self.names)}

    def index(self, name: str) -> int:
        """The position of a parameter in theta and in every per-parameter array.

        Args:
            name: the parameter's name.

        Returns:
            Its index.

        Raises:
            ValueError: for a name that is not a parameter, listing the parameters.
        """
        try:
            return self._index[name]
        except KeyError:
            raise ValueError(f"unknown parameter {name!r}; the parameters are {list(self.names)}") from None

    @property
    def per_group(self):
        """(P,) bool: Kv and Kz0 (the per-group parameters)."""
        return np.arange(self.size) < 2 * self.n_groups

    @property
    def free(self):
        """(P,) bool: the fitted parameters (not fixed; the shared ones only when
        a drop spins)."""
        return np.array([n not in self.fixed and (self.spin_free or i < 2 * self.n_groups)
                         for i, n in enumerate(self.names)])

    def split(self, v: ArrayLike) -> tuple:
        """A per-parameter vector in its three parts.

        Args:
            v: (P,) values in layout order, numpy or jax.

        Returns:
            (Kv (n_groups,), Kz0 (n_groups,), shared (S,)).
        """
        n_groups = self.n_groups
        return v[:n_groups], v[n_groups:2 * n_groups], v[2 * n_groups:]

    def pick_group(self, group: str | None, who: str) -> str:
        """A group of this layout.

        Args:
            group: a label, or None for the only group.
            who: the caller, named in errors.

        Returns:
            `group`, or the only group when it is None.

        Raises:
            ValueError: when it is None with several groups, or not a group of the layout.
        """
        if group is None:
            if self.n_groups > 1:
                raise ValueError(f"{who}: the fit has groups {list(self.groups)}; say which bed with group=")
            return self.groups[0]
        if group not in self.groups:
            raise ValueError(f"{who}: group {group!r} is not in the fit (groups {list(self.groups)})")
        return group

    def group_values(self, values: ArrayLike, group: str) -> tuple[float, float]:
        """One group's drag coefficients.

        Args:
            values: (P,) natural values in layout order.
            group: the group's label.

        Returns:
            (Kv, Kz0) of the group.
        """
        i = self.groups.index(group)
        return float(values[i]), float(values[self.n_groups + i])

    def ranges(self):
        """{name: (lo, hi)}: the open interval each parameter must lie in."""
        out = {n: (0.0, math.inf) for n in self.names[:2 * self.n_groups]}
        out.update(zip(self.shared, zip(map(float, self.lo), map(float, self.hi))))
        return out

    # ---- fixed and starting values ----------------------------------------------

    def with_fixed(self, fixed: Mapping[str, float] | None) -> Layout:
        """This layout with some parameters held constant.

        Args:
            fixed: {name: value}; a fixed value must be a valid model, inside the
                parameter's open range.

        Returns:
            The new `Layout`.

        Raises:
            ValueError: naming the parameter and its range, for an unknown name or
                a value outside its open range.
        """
        fixed = {str(k): float(v) for k, v in (fixed or {}).items()}
        self._check("fix", fixed, strict=True)
        return replace(self, fixed=fixed)

    def _check(self, kind, given, strict):
        allowed = self.ranges()
        for name, v in given.items():
            if name not in allowed:
                raise ValueError(f"{kind}: unknown parameter {name!r}; the parameters are {list(self.names)}")
            lo, hi = allowed[name]
            if not (lo < v < hi if strict else lo <= v <= hi):
                raise ValueError(f"{kind}: {name} = {v:g} is outside its allowed range ({lo:g}, {hi:g})"
                                 + (" (the linear law needs C nu < 1 for every drop)"
                                    if name == "C" and self.law == "linear" else ""))

    def default_start(self):
        """Generic starting values (P,), far from typical answers: Kv = 1, Kz0 = 10
        in every group, shared parameters in the middle of their range (or 0.1
        above the bound on a half line)."""
        finite = np.isfinite(self.hi)
        mid = np.where(finite, 0.5 * (self.lo + np.where(finite, self.hi, 0.0)), self.lo + 0.1)
        return np.concatenate([np.ones(self.n_groups), np.full(self.n_groups, 10.0), mid])

    def start(self, start: Mapping[str, float] | None = None) -> np.ndarray:
        """The optimiser's starting point.

        Args:
            start: {name: value} starting values (a start on a bound is moved just
                inside it); the fixed values and `default_start` give the rest.

        Returns:
            theta0 (P,).

        Raises:
            ValueError: for an unknown name or a value outside the closed range.
        """
        start = {str(k): float(v) for k, v in (start or {}).items()}
        self._check("start", start, strict=False)
        values = dict(zip(self.names, self.default_start()))
        values.update(start)
        values.update(self.fixed)
        return self.to_internal([values[n] for n in self.names])

    # ---- the internal scale -------------------------------------------------------

    def to_internal(self, values: ArrayLike) -> np.ndarray:
        """The internal (optimiser's) coordinates of natural values.

        Args:
            values: (P,) natural values in layout order.

        Returns:
            theta (P,), clipped to |theta| <= THETA_MAX (40).
        """
        Kv, Kz0, s = (np.asarray(a, float) for a in self.split(np.asarray(values, float)))
        finite = np.isfinite(self.hi)
        frac = np.clip((s - self.lo) / np.where(finite, self.hi - self.lo, 1.0), 0.0, 1.0)  # at a bound: +-inf
        with np.errstate(divide="ignore"):
            t = np.where(finite, np.log(frac) - np.log1p(-frac), np.log(np.maximum(s - self.lo, 1e-300)))
        return np.clip(np.concatenate([np.log(Kv), np.log(Kz0), t]), -THETA_MAX, THETA_MAX)

    def clamp(self, theta: ArrayLike, keep: int | None = None) -> np.ndarray:
        """theta with the shared parameters moved off their bounds.

        At a bound the map onto theta is flat, so a refit that starts there cannot
        leave it.

        Args:
            theta: (P,) internal coordinates.
            keep: the index of a parameter left where it is.

        Returns:
            theta with every shared parameter but `keep` inside |theta| <= INSIDE
            (8; 1.5 INSIDE below on a half line).
        """
        theta = np.array(theta, float)
        t = theta[2 * self.n_groups:]
        low = np.where(np.isfinite(self.hi), -INSIDE, -1.5 * INSIDE)
        kept = theta[keep] if keep is not None else None
        theta[2 * self.n_groups:] = np.clip(t, low, INSIDE)
        if keep is not None:
            theta[keep] = kept
        return theta

    def to_natural(self, theta: ArrayLike, slope: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """The natural values of internal coordinates (numpy: eager jax ops would each compile).

        Args:
            theta: (..., P) internal coordinates.
            slope: also return d natural / d theta (the map is elementwise).

        Returns:
            values (..., P), and with `slope` (values, slope), each (..., P).
        """
        theta = np.asarray(theta, float)
        G2 = 2 * self.n_groups
        finite = np.isfinite(self.hi)
        t = theta[..., G2:]
        sig = 0.5 * (1.0 + np.tanh(0.5 * t))  # the logistic function, without overflow
        width = np.where(finite, self.hi - self.lo, 1.0)
        per_group = np.exp(theta[..., :G2])
        values = np.concatenate([per_group, np.where(finite, self.lo + width * sig, self.lo + np.exp(t))], axis=-1)
        if not slope:
            return values
        return values, np.concatenate([per_group, np.where(finite, width * sig * (1.0 - sig), np.exp(t))], axis=-1)


def to_natural(theta, n_groups, lo, hi):
    """theta -> (Kv (n_groups,), Kz0 (n_groups,), shared (S,)) inside a compiled kernel, where the
    bounds lo, hi (S,) are data; `Layout.to_natural` is the same map in numpy."""
    Kv = jnp.exp(theta[:n_groups])
    Kz0 = jnp.exp(theta[n_groups:2 * n_groups])
    t = theta[2 * n_groups:]
    finite = jnp.isfinite(hi)
    return Kv, Kz0, jnp.where(finite, lo + jnp.where(finite, hi - lo, 1.0) * jax.nn.sigmoid(t), lo + jnp.exp(t))
