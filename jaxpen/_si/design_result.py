"""What the inverse designs return: the `Design` result, the table of its status
codes (`MESSAGES`, published as `jaxpen.model.DESIGN_MESSAGES`) and the text of
the ValueError a concrete design raises (`describe`)."""

from typing import NamedTuple

import jax

from .._data.checks import POSITIVE, at_index, how_many, requirement, value_at
from .._data.plausible import fmt_h, fmt_len


class Design(NamedTuple):
    """Result of `jaxpen.design_height` and `jaxpen.design_spin`, whatever their
    ``check``: every array field has the broadcast shape of the design's arguments.

    A pytree of arrays (a NamedTuple, as `Penetration`): it passes through
    `jax.jit` and `jax.vmap`, and ``jax.grad(lambda t: design_height(t, ...).value)``
    differentiates the design. `value` and `nu` are differentiable in every
    argument (the implicit function theorem at the root, forward and reverse
    mode); `reach_lo`, `reach_hi`, `lo_at` and `hi_at` come from the search's grid
    and have no derivative: NaN under differentiation. `n_roots` and `status` are
    integers, without derivative.

    Attributes:
        value: the designed drop height h [m] (`design_height`) or spin omega
            [rad/s] (`design_spin`); NaN where status > 0.
        nu: spin ratio omega d / v_i of the designed drop, v_i = sqrt(2 g h)
            (dimensionless); NaN where status > 0.
        reach_lo: the shallowest depth [m] the search found over the unknown, for
            the drop's other arguments; NaN where an input is invalid or no drop
            of the search stops.
        reach_hi: the deepest depth [m] the search found (for bounded spin laws
            the depth as omega -> infinity, to rounding); NaN as reach_lo.
        lo_at: where reach_lo lies: the height [m] or the spin [rad/s].
        hi_at: where reach_hi lies: the height [m] or the spin [rad/s].
        n_roots: how many values of the unknown give the target (integer): 1 where
            the depth is monotone in it; 2 or more where it is not (value is then
            the smallest or the largest, as the design's ``root`` says); 0 where
            status > 0.
        status: 0 where designed, else 1 + the index of the reason in
            `jaxpen.model.DESIGN_MESSAGES` (integer): an invalid input, a target
            out of the reachable range [reach_lo, reach_hi], no drop of the search
            that stops, or a root find that did not converge.
        warnings: designs far outside the model's validity, and with
            ``check=False`` reachable ranges that run far beyond it (a tuple of
            str, also given through `warnings.warn`; empty under
            jit/vmap/grad, where nothing is judged).
    """

    value: jax.Array
    nu: jax.Array
    reach_lo: jax.Array
    reach_hi: jax.Array
    lo_at: jax.Array
    hi_at: jax.Array
    n_roots: jax.Array
    status: jax.Array
    warnings: tuple = ()


# The checked inputs, in the order of their status codes, and where a design
# allows other values than `penetration` does: a spin design needs a drop (h > 0)
# and a law through which spin acts (C > 0).
CHECKED = ("target", "d", "rho", "rho_g", "phi", "g", "Kv", "Kz0", "tau", "omega", "h", "C", "chi_max")
RULES = {"h": (POSITIVE, " for design_spin"), "C": (None, " (> 0 for design_spin)")}

PARAM_FINITE = "spin-law parameters must be finite"
# Unreachable targets and failures; their texts are completed with numbers for
# concrete inputs (`describe`).
H_SHALLOW_REST = ("target is shallower than the depth of the sphere laid on the surface (h = 0, omega = 0); "
                  "no drop height reaches it")
H_SHALLOW_SPIN = "target is shallower than any drop height reaches at this spin (the minimum over h of the depth)"
H_DEEP = ("target is deeper than any drop height up to h = 100 m reaches (larger heights are outside the "
          "model's validity)")
H_SPIN_TOO_LARGE = ("omega is too large for the linear spin law: C nu < 1 needs h > (C omega d)^2 / (2 g), "
                    "which is above h = 100 m")
S_SHALLOW = "spin only deepens: target is shallower than the depth at omega = 0"
S_DEEP_LINEAR = ("target is deeper than the linear spin law allows: the law is invalid beyond nu = 1/C "
                 "(Kz <= 0, the sphere never stops), and is searched up to C nu = 1 - 1e-3")
S_DEEP_BOUNDED = ("target is deeper than the spin law allows: as nu -> infinity, chi -> chi_max and "
                  "Kz -> Kz0 (1 - chi_max)")
S_DEEP_OTHER = "target is deeper than the spin law reaches for nu up to 1e6"
NO_VALID = "no drop on the search grid stops (the ODE found no stopping point within its step budget)"
NOT_CONVERGED = "the root find did not converge"
MESSAGES: tuple[str, ...] = tuple(requirement(k, *RULES.get(k, (None, ""))) for k in CHECKED) + (
    PARAM_FINITE, H_SHALLOW_REST, H_SHALLOW_SPIN, H_DEEP, H_SPIN_TOO_LARGE,
    S_SHALLOW, S_DEEP_LINEAR, S_DEEP_BOUNDED, S_DEEP_OTHER, NO_VALID, NOT_CONVERGED,
)
"""The reasons a design of `jaxpen.design_height` or `jaxpen.design_spin` fails,
by status code (`jaxpen.model.DESIGN_MESSAGES`): `Design.status` s > 0 means
``DESIGN_MESSAGES[s - 1]``.

First one requirement per checked input, in the order target, d, rho, rho_g,
phi, g, Kv, Kz0, tau, omega, h, C, chi_max (a spin design needs h > 0 and
C > 0), then non-finite spin-law parameters, the targets out of reach of a
height design (shallower than any height reaches, deeper than h = 100 m
reaches, or an omega too large for the linear law) and of a spin design
(shallower than at omega = 0, deeper than the spin law allows), no drop of the
search grid that stops, and a root find that did not converge. These texts begin the ValueError a design raises with
``check=True`` and concrete inputs, which adds the reachable range [m] and
the values of the first bad design."""
CODE = {m: i + 1 for i, m in enumerate(MESSAGES)}  # status value of each message
RANGE_CODES = {CODE[m] for m in (H_SHALLOW_REST, H_SHALLOW_SPIN, H_DEEP, S_SHALLOW, S_DEEP_LINEAR,
                                 S_DEEP_BOUNDED, S_DEEP_OTHER)}
# The messages of a runtime error under jit/vmap/grad, where no range is at hand.
TRACED = tuple(m + (" (call with concrete inputs, outside jit/vmap/grad, to see the reachable range)"
                    if CODE[m] in RANGE_CODES else "") for m in MESSAGES)


def describe(kind, code, i, s, r, named):
    """The ValueError text of the first bad drop of a concrete `Design` r (flat index
    i of its status s; kind "height" or "spin"; named: the design's arguments by
    name), with the reachable range where the target is out of it."""
    msg = MESSAGES[code - 1]

    def get(a):
        return value_at(a, i, s.shape)

    if code in RANGE_CODES:
        def unit(v):
            return f"h = {fmt_h(v)}" if kind == "height" else f"omega = {v:.6g} rad/s"

        lo, hi = get(r.reach_lo), get(r.reach_hi)
        # Bounded laws approach their deepest depth as omega -> infinity without reaching it.
        hi_at = "the limit omega -> infinity" if code == CODE[S_DEEP_BOUNDED] else f"at {unit(get(r.hi_at))}"
        msg += (f": target {fmt_len(get(named['target']))}; reachable range {fmt_len(lo)} "
                f"(at {unit(get(r.lo_at))}) to {fmt_len(hi)} ({hi_at})")
        if kind == "height" and get(named["omega"]) != 0:
            msg += f" for omega = {get(named['omega']):.6g} rad/s"
    vals = ", ".join(f"{k}={get(v):.6g}" for k, v in named.items())
    return f"design_{kind}: {msg}{at_index(s, i)} ({vals}){how_many(s, 'cannot be designed')}"
