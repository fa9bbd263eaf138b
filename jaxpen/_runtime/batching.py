"""The process runtime below the public API: compute threads, concrete batches in
padded blocks, traced batches and their layout over devices, run-time guards
that name the failed check.

It knows nothing of the physics: a caller says which program a block runs, how a
batch is ordered and what a status code means.
"""

from __future__ import annotations

import atexit
import contextvars
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from functools import cache, partial
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

CHUNK = 1024  # entries per vmapped while loop: bounds memory (larger chunks ran slower)
SMALL = 64  # padded length of a concrete batch of at most this many entries


def is_traced(tree):
    """Whether any leaf of the pytree `tree` (an array, a dict of them) is traced
    (under jit, vmap or a derivative)."""
    return any(isinstance(a, jax.core.Tracer) for a in jax.tree.leaves(tree))


def bucket(n):
    """Padded batch length: 8, 16, ..., CHUNK, then multiples of CHUNK, so that
    concrete calls of similar sizes share one compiled program (a compile costs
    seconds, a few padded entries microseconds)."""
    if n > CHUNK:
        return -(-n // CHUNK) * CHUNK
    return max(8, 1 << (n - 1).bit_length())


def pad(x, size):
    """The numpy arrays of the pytree x (one leading length n <= size) padded along
    their first axis to size with copies of their first entry."""
    return jax.tree.map(lambda v: np.concatenate([v, np.repeat(v[:1], size - v.shape[0], axis=0)]), x)


def map_chunked(fn, x):
    """fn mapped over the leading axis of the pytree x: one vmap, or a scan over
    vmapped chunks of CHUNK entries. A batch of one chunk is a plain vmap, not a
    scan of length 1: under jvp a scan traces its body's primal too (the solver
    once more), and compiles slower."""
    n = jax.tree.leaves(x)[0].shape[0]
    return jax.vmap(fn)(x) if n <= CHUNK else jax.lax.map(fn, x, batch_size=CHUNK)


def across_devices(fn, x):
    """fn(x) for a flat batch x (dict of 1-D arrays of one length), split over every
    device when there are several: padded to a multiple of the device count with
    copies of the first entry and laid out as (device, entry), so that GSPMD gives
    each device its own row."""
    devices = jax.local_devices()  # this process's: a multi-controller run splits the work by process
    if len(devices) == 1:
        return fn(x)
    n = next(iter(x.values())).shape[0]
    k = -(-n // len(devices))
    sharding = NamedSharding(Mesh(np.array(devices), ("entries",)), PartitionSpec("entries"))
    x = {
        key: jax.lax.with_sharding_constraint(
            jnp.concatenate([v, jnp.broadcast_to(v[:1], (k * len(devices) - n,))]).reshape(len(devices), k), sharding
        )
        for key, v in x.items()
    }
    out = jax.vmap(fn)(x)
    return jax.tree.map(lambda a: a.reshape(-1)[:n], out)


def traced_batch(impl, static_names):
    """(jit of impl, traced(x, **static)) for impl(x, **static) on a dict x of arrays.

    traced is the jitted impl, with its derivatives from the jitted jvp of impl. A
    jit between jax.grad and a custom_jvp inside impl would trace impl twice, once
    for a primal that is then dropped; here a derivative's program traces it once,
    and eager use still runs compiled programs. impl must not wrap its work in a
    scan either (`map_chunked`)."""
    jitted = jax.jit(impl, static_argnames=static_names)
    jvp = jax.jit(lambda x, dx, **st: jax.jvp(partial(impl, **st), (x,), (dx,)), static_argnames=static_names)

    @partial(jax.custom_jvp, nondiff_argnums=(1,))
    def run(x, static):
        return jitted(x, **dict(static))

    @run.defjvp
    def run_jvp(static, primals, tangents):
        return jvp(primals[0], tangents[0], **dict(static))

    return jitted, lambda x, **static: run(x, tuple(sorted(static.items())))


def run_blocks(flat, run, key, sort_key=None):
    """run over every entry of a concrete batch, on two compiled sizes only.

    flat: dict of numpy 1-D arrays of one length n. A batch of at most SMALL
    entries is padded (with copies of its first entry) to SMALL; a larger one runs
    as CHUNK-entry blocks, the last one padded: a new batch size compiles nothing
    new, and the padding costs at most one block. run(block) -> sequence of
    arrays, each with one row per entry of the block; it calls one compiled
    program, named by the hashable key (`run_parallel`). The blocks run on the
    compute threads, and go to the devices in turn where there are several.
    sort_key: optional flat -> (n,) array; where the batch is more than one block,
    its entries run in that order (blocks of alike entries) and come back in
    theirs. Returns run's outputs over the whole batch, as numpy arrays of length n."""
    n = next(iter(flat.values())).shape[0]
    size = SMALL if n <= SMALL else CHUNK
    order = None
    if sort_key is not None and n > size:
        order = np.argsort(sort_key(flat), kind="stable")
        flat = {k: v[order] for k, v in flat.items()}
    devices = jax.local_devices()  # this process's: a multi-controller run splits the work by process

    def block(j):
        piece = pad({k: v[j * size:(j + 1) * size] for k, v in flat.items()}, size)
        if len(devices) > 1:
            piece = jax.device_put(piece, devices[j % len(devices)])
        return [np.asarray(a) for a in run(piece)]  # waits for the block, in its thread

    parts = run_parallel(block, range(-(-n // size)), (size, len(devices), key))
    out = [np.concatenate(a)[:n] for a in zip(*parts, strict=True)]
    if order is not None:
        for a in out:
            a[order] = a.copy()
    return out


_warm = set()  # keys of the programs run_parallel has called once


def run_parallel(fn, items, key):
    """[fn(item) for item in items] on the compute threads (`threads`); fn calls one
    compiled program, named by the hashable `key`. Its first call runs alone: two
    threads would each trace and compile it.

    Each item runs in its own copy of the caller's context: context variables (the
    active export cache, `_runtime.cache.use`) do not reach a pool's threads by
    themselves, and one Context cannot be entered by two threads at once."""
    items = list(items)
    out = []
    if key not in _warm and items:
        out.append(fn(items.pop(0)))
        _warm.add(key)
    if len(items) <= 1:
        return out + [fn(i) for i in items]
    futures = [_pool().submit(contextvars.copy_context().run, fn, item) for item in items]
    return out + [f.result() for f in futures]


@cache
def threads():
    """Compute threads: one per core on CPU, where XLA runs one program on one core
    and calls from several threads run at the same time; one elsewhere (a GPU runs
    calls in turn, and one thread's asynchronous dispatch already keeps it busy)."""
    if jax.local_devices()[0].platform != "cpu":
        return 1
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


@cache
def _pool():
    pool = ThreadPoolExecutor(threads(), "jaxpen")
    atexit.register(pool.shutdown)  # owned by this module: its threads end with the process
    return pool


def guard(status, messages, values=None, where=""):
    """A function a -> a that raises ValueError at run time, under jit, vmap and
    derivatives, for the first entry of `status` (an int array, any shape) with a
    nonzero code, when there is one: messages[code - 1] first, then the entry's
    values (`values`: name -> array broadcastable to status's shape, e.g. the
    drop's inputs), its index and how many entries fail, e.g. "penetration: h (drop
    height, m) must be finite and >= 0: d=0.02, h=-1". where: a prefix naming the
    function. Derivatives pass through a unchanged.

    The runtime wraps the error, and no callback can change how: the exception
    (jax.errors.JaxRuntimeError, or a ValueError from jaxlib's fast dispatch path)
    has a text that begins "INTERNAL: CpuCallback error calling callback", then
    the callback's traceback, and ends with "ValueError: " and this message: the
    last line of the printed error. jax logs the same traceback ("jax.pure_callback
    failed") first. Concrete inputs never come here: the callers raise the
    message as a plain ValueError."""
    from equinox.internal import unvmap_any  # only once a check is traced: `import jaxpen` stays without it

    names = tuple(values or ())
    vals = tuple(jnp.asarray(values[k]) for k in names)
    status = jnp.asarray(status)
    pred = unvmap_any(jnp.any(status > 0))  # over an enclosing vmap's lanes too: the cond stays a cond
    meta = (tuple(messages), names, where)
    return lambda a: _checked(meta, a, status, pred, *vals)


def _first_failure(a, status, *values, messages, names, where):
    """The callback of `guard` (on the host, numpy arrays; under vmap with the lanes
    leading): raises for the first bad entry of status; returns a where none is."""
    s = np.asarray(status)
    bad = np.flatnonzero(s.reshape(-1) > 0)
    if bad.size == 0:
        return a
    i = int(bad[0])
    shown = ", ".join(f"{k}={float(np.broadcast_to(v, s.shape).flat[i]):.6g}" for k, v in zip(names, values))
    at = f" (entry {i} of {s.size} checked; {bad.size} fail)" if s.size > 1 else ""
    raise ValueError(f"{where}{messages[int(s.reshape(-1)[i]) - 1]}{': ' + shown if shown else ''}{at}")


@partial(jax.custom_jvp, nondiff_argnums=(0,))
def _checked(meta, a, status, pred, *values):
    messages, names, where = meta
    struct = jax.ShapeDtypeStruct(jnp.shape(a), jnp.result_type(a))
    callback = partial(_first_failure, messages=messages, names=names, where=where)

    def fail():  # a pure callback whose result is a: the check runs before a is used
        return jax.pure_callback(callback, struct, a, status, *values, vmap_method="broadcast_all")

    return jax.lax.cond(pred, fail, lambda: a)


@_checked.defjvp
def _checked_jvp(meta, primals, tangents):
    return _checked(meta, *primals), tangents[0]


def no_derivative(value, anchor):
    """value, whose derivative with respect to whatever the pytree `anchor` depends
    on is NaN: for a result that has none, NaN says so where a number (a 0 from a
    stop_gradient) would be wrong."""
    return _no_derivative(value, sum(jnp.sum(a) for a in jax.tree.leaves(anchor)))


@jax.custom_jvp
def _no_derivative(value, anchor):
    return value


@_no_derivative.defjvp
def _no_derivative_jvp(primals, tangents):
    # linear in the anchor's tangent, so that reverse mode transposes it into NaN too
    return primals[0], jnp.full_like(primals[0], jnp.nan) * tangents[1]


def map_replicas(fn: Callable[[int], ArrayLike], n: int) -> np.ndarray:
    """fn(i) for i in range(n), gathered as an (n, m) array.

    The replicas are split over the processes of a multi-controller JAX run
    (`jax.distributed.initialize`): process p computes the i with i % P == p and
    every process returns the whole array, gathered in order. One process (no
    distributed run) computes them all. A replica must depend on i only (seed it
    by i), so that any number of processes gives what one gives.

    Args:
        fn (Callable[[int], ArrayLike]): replica i -> a float array of one shape
            (m,) for every i, in any unit.
        n (int): the number of replicas.

    Returns:
        replicas (numpy.ndarray): (n, m) float array, row i fn(i), on every
            process.
    """
    P, p = jax.process_count(), jax.process_index()
    mine = list(range(p, n, P))
    out = [np.asarray(fn(i), float) for i in mine]
    if P == 1:
        return np.array(out)
    from jax.experimental import multihost_utils

    per = -(-n // P)  # every process sends as many rows (the last ones padding)
    width = multihost_utils.broadcast_one_to_all(np.array(out[0].size if out else 0))
    local = np.full((per, int(width)), np.nan)
    local[:len(out)] = np.reshape(out, (len(out), int(width))) if out else local[:0]
    gathered = np.asarray(multihost_utils.process_allgather(local))  # (P, per, m): row k of process q is i = q + k P
    return np.array([gathered[i % P, i // P] for i in range(n)])
