"""The inputs' checks, from one table, and one way to finish a checked result.

`QUANTITIES` says, for every input that `penetration`, the designs and the CSV
reader check, what it is (with its SI unit), the values it may take, and a benign
value that a kernel puts in place of a bad one before anything is computed from
it (so that no NaN reaches a gradient). Each user words its own messages from it
(`requirement`, `Interval.text`).

`finish` raises a ValueError for a concrete result with a bad entry, and makes a
traced one raise at run time instead.

numpy only at import: the CSV reader uses the table without importing jax.
"""

import math
from typing import NamedTuple

import numpy as np


class Interval(NamedTuple):
    """The values lo < v < hi (<= where closed); lo, hi may be infinite."""

    lo: float = -math.inf
    hi: float = math.inf
    lo_closed: bool = False
    hi_closed: bool = False

    def holds(self, v):
        """Elementwise whether v lies in the interval (never for NaN): v a float, a
        numpy or a jax array; True for the whole real line."""
        ok = True
        if self.lo > -math.inf:
            ok = (v >= self.lo) if self.lo_closed else (v > self.lo)
        if self.hi < math.inf:
            ok = ok & ((v <= self.hi) if self.hi_closed else (v < self.hi))
        return ok

    def bounded(self):
        return math.isfinite(self.lo) and math.isfinite(self.hi)

    def text(self):
        """"> 0", ">= 0", "in (0, 1)", ...; "" for the whole real line."""
        if self.bounded():
            return f"in {'[' if self.lo_closed else '('}{self.lo:g}, {self.hi:g}{']' if self.hi_closed else ')'}"
        if math.isfinite(self.lo):
            return f"{'>=' if self.lo_closed else '>'} {self.lo:g}"
        if math.isfinite(self.hi):
            return f"{'<=' if self.hi_closed else '<'} {self.hi:g}"
        return ""


POSITIVE = Interval(0.0)
NONNEGATIVE = Interval(0.0, lo_closed=True)
UNIT = Interval(0.0, 1.0)
ANY = Interval()


class Quantity(NamedTuple):
    """what: what it is, with its SI unit ("" for a dimensionless coefficient whose
    name says it); valid: the values it may take (and finite); benign: a valid
    value for a kernel to compute with in place of a bad one (None: not an input
    of a kernel)."""

    what: str
    valid: Interval
    benign: float | None


QUANTITIES = {
    "target": Quantity("depth, m", POSITIVE, 0.05),
    "d": Quantity("sphere diameter, m", POSITIVE, 0.02),
    "rho": Quantity("sphere density, kg/m^3", POSITIVE, 8000.0),
    "rho_g": Quantity("grain density, kg/m^3", POSITIVE, 2500.0),
    "phi": Quantity("packing fraction", UNIT, 0.6),
    "h": Quantity("drop height, m", NONNEGATIVE, 0.1),
    "omega": Quantity("spin, rad/s", ANY, 0.0),
    "g": Quantity("gravity, m/s^2", POSITIVE, 9.81),
    "Kv": Quantity("", POSITIVE, 0.4),
    "Kz0": Quantity("", POSITIVE, 7.0),
    "tau": Quantity("dimensionless torque stress of the spin decay", NONNEGATIVE, 0.0),
    "lam": Quantity("saturation length of a Janssen-like friction, m", POSITIVE, 1.0),
    "C": Quantity("spin law slope", NONNEGATIVE, 0.08),
    # chi_max = 1 is a valid law: chi < 1 at every finite nu, so Kz(nu) > 0 (and a fit's
    # logistic parameter reaches 1.0 in float64 well inside its range)
    "chi_max": Quantity("saturation of the spin law", Interval(0.0, 1.0, hi_closed=True), 0.7),
    "delta": Quantity("measured final depth, m", POSITIVE, None),
    "sigma": Quantity("depth uncertainty, m", POSITIVE, None),
    "bed_depth": Quantity("depth of the bed, its floor below the free surface, m", POSITIVE, None),
    "container_d": Quantity("inner diameter of the container, m", POSITIVE, None),
    # a trajectory's frames: the time on the camera's clock (any sign) and the depth
    # below the free surface, positive downward; `load_trajectories` refuses z < 0
    # with its own message
    "t": Quantity("time after the contact, s", ANY, 0.0),
    "z": Quantity("depth below the free surface, positive downward, m", ANY, None),
    "sigma_z": Quantity("depth uncertainty of a frame, m", POSITIVE, None),
}
BENIGN = {k: q.benign for k, q in QUANTITIES.items() if q.benign is not None}


def requirement(name, valid=None, note=""):
    """The message of a bad `name`, e.g. "d (sphere diameter, m) must be finite and
    > 0"; valid: the values this user allows, where they differ from the table's;
    note: appended."""
    q = QUANTITIES[name]
    valid = q.valid if valid is None else valid
    head = f"{name} ({q.what})" if q.what else name
    rule = valid.text()
    must = rule if valid.bounded() else "finite" + (f" and {rule}" if rule else "")
    return f"{head} must be {must}{note}"


def invalid(name, v, isfinite, valid=None):
    """Elementwise whether v is not a valid `name` (not finite, or outside its
    interval); isfinite: numpy's or jax.numpy's."""
    valid = QUANTITIES[name].valid if valid is None else valid
    return ~(isfinite(v) & valid.holds(v))


# ---- reporting a bad entry of a concrete batch -------------------------------------


def at_index(status, i):
    """" at index (j, k)" naming flat index i of the array status; "" for a scalar."""
    return f" at index {tuple(int(j) for j in np.unravel_index(i, status.shape))}" if status.ndim else ""


def value_at(v, i, shape):
    """The float at flat index i of the argument v, broadcast to shape (the batch's)."""
    return float(np.broadcast_to(np.asarray(v), shape).flat[i]) if np.ndim(v) else float(v)


def how_many(status, what, items="drops"):
    """" (k of n drops <what>)" for a batch of several drops (or other `items`); "" for one."""
    return f" ({int((status > 0).sum())} of {status.size} {items} {what})" if status.size > 1 else ""


def finish(out, messages, describe, guarded=()):
    """A checked result `out` for its caller: a NamedTuple with a `status` field
    (0 where fine, else 1 + the index of the reason in `messages`).

    Traced status (under jit/vmap/grad): out with its fields named in `guarded`
    made to raise at run time (`_runtime.batching.guard`) with the message of the first bad entry;
    nothing raises while tracing. Concrete status: ValueError(describe(code, i,
    status)) for the first bad entry, i its flat index and status a numpy array,
    when there is one; else out, unchanged."""
    from .._runtime.batching import guard, is_traced  # jax: not needed by the CSV reader's use of this module

    status = out.status
    if is_traced(status):
        if not guarded:
            return out
        g = guard(status, messages)
        return out._replace(**{name: g(getattr(out, name)) for name in guarded})
    s = np.asarray(status)
    flat = np.ravel(s)
    if flat.any():
        i = int(np.argmax(flat > 0))
        raise ValueError(describe(int(flat[i]), i, s))
    return out
