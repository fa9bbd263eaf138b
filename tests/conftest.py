import atexit
import csv
import os
import shutil
import tempfile

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from jaxpen._runtime.xla import with_fast_compile

# The suite compiles some 650 programs: XLA's faster-compiling CPU emitters, as the
# command line uses them (jaxpen/_runtime/xla.py), take about 40 % off their XLA time. Set
# before JAX starts its backend; subprocesses inherit it.
os.environ["XLA_FLAGS"] = with_fast_compile(os.environ.get("XLA_FLAGS", ""))

import jaxpen  # noqa: E402

# The command line's caches (tests call jaxpen._cli.main.main) go to a folder of this
# session, not the user's; its export cache is off except where a test turns it on
# (tests/test_cache.py, tests/test_install.py): exporting kernels that the library
# tests compile anyway would compile each of them twice.
os.environ["JAXPEN_CACHE"] = tempfile.mkdtemp(prefix="jaxpen-tests-")
atexit.register(shutil.rmtree, os.environ["JAXPEN_CACHE"], ignore_errors=True)
os.environ["JAXPEN_EXPORT_CACHE"] = "0"

# ---- hypothesis: a fixed seed in the fast tier, fresh examples in the slow one
# `python -m pytest -m slow` runs every property test (tests/test_properties.py), the
# fast tier's too, randomized and with EXPLORE times the examples: each slow-tier run
# tries inputs no earlier run tried. The fast tier keeps its derandomized examples.
EXPLORE = 3


def pytest_configure(config):
    if config.option.markexpr.strip() == "slow":
        os.environ["JAXPEN_HYPOTHESIS_EXPLORE"] = str(EXPLORE)  # read by tests/test_properties.py at import


@pytest.hookimpl(tryfirst=True)  # before pytest's -m selection
def pytest_collection_modifyitems(config, items):
    if os.environ.get("JAXPEN_HYPOTHESIS_EXPLORE"):
        from hypothesis import is_hypothesis_test

        for item in items:
            if is_hypothesis_test(getattr(item, "obj", None)):
                item.add_marker(pytest.mark.slow)


# ---- pytest-xdist: tests that compile the same programs run on the same worker
# Most of the suite's time is XLA compiles, and a worker compiles every program its
# tests need: tests spread test by test over the workers (xdist's "load") compile
# most programs once per worker. These families of test files share their programs
# (the shared fits and their kernels and predictions; the solves, their derivatives
# and the designs built on them), and each runs on one worker; the heaviest start
# first and the rest go to whichever worker is free. A file not named here is a
# family of its own. Only xdist's default distribution is replaced: an explicit
# --dist keeps its own.
FAMILIES = {
    "fits": ("test_fit", "test_cli", "test_predict", "test_plan", "test_scripts", "test_contract", "test_profile",
             "test_statistics_contract", "test_plausibility", "test_outdir", "test_cache", "test_fit_file",
             "test_data", "test_docs"),
    "solves": ("test_solve", "test_api", "test_exact", "test_properties", "test_scale", "test_architecture"),
    "designs": ("test_design", "test_warnings_contract", "test_spin_laws", "test_calibration"),
}
_FAMILY = {f"{name}.py": family for family, names in FAMILIES.items() for name in names}


def pytest_xdist_make_scheduler(config, log):
    if config.getvalue("dist") != "load":
        return None
    from xdist.scheduler import LoadScopeScheduling

    class Families(LoadScopeScheduling):
        def _split_scope(self, nodeid):
            path = nodeid.split("::", 1)[0]
            return _FAMILY.get(path.rsplit("/", 1)[-1], path)

        def _assign_work_unit(self, node):
            # the families in the order above, then the other files in the order collected
            order = list(FAMILIES)
            first = min(self.workqueue, key=lambda s: order.index(s) if s in order else len(order))
            self.workqueue.move_to_end(first, last=False)
            super()._assign_work_unit(node)

    return Families(config, log)


# The tests that start other interpreters (each compiles everything again: 10-15 s)
# are in the slow tier; a `Job` runs such a command once for the tests that check it.
class Job:
    """fn(*args, **kwargs), run at the first `result()` and kept, for the tests
    that check one subprocess's outcome."""

    def __init__(self, fn, *args, **kwargs):
        self._call, self._done = (fn, args, kwargs), None

    def result(self):
        if self._done is None:
            fn, args, kwargs = self._call
            self._done = (fn(*args, **kwargs),)
        return self._done[0]


def job_dir(name):
    """A new folder for a `Job`'s command, removed at exit."""
    path = tempfile.mkdtemp(prefix=f"jaxpen-{name}-")
    atexit.register(shutil.rmtree, path, ignore_errors=True)
    return path


def central_differences(f, x, rel=1e-4):
    """Central differences of f at the point x (a tuple of floats), the 2 x len(x)
    shifted points evaluated in one batch: f takes arrays, one per argument, and
    solves each drop on its own."""
    steps = rel * np.abs(x)
    shifted = np.array(x) + np.concatenate([np.diag(steps), -np.diag(steps)])  # + then - each argument
    depth = np.asarray(f(*shifted.T))
    return (depth[:len(x)] - depth[len(x):]) / (2 * steps)


# A reference bed and sphere; tests set h and omega to reach chosen h~ and nu.
D, RHO, RHO_G, PHI, G = 0.02, 8000.0, 2500.0, 0.6, 9.81
L_REF = np.pi * RHO * D / (6 * RHO_G * PHI)


def si_from_tilde(h_tilde, nu):
    """SI (h, omega) of the reference sphere for dimensionless h~ and nu."""
    h = np.asarray(h_tilde, float) * L_REF
    v_i = np.sqrt(2 * G * h)
    return h, np.asarray(nu, float) * v_i / D


def scipy_depth_tilde(u0, Kv, Kz, rtol=1e-12, atol=1e-14):
    """Independent oracle: scipy's DOP853 with a terminal event on v = 0."""

    def rhs(t, y):
        return [y[1], 1.0 - Kv * y[1] ** 2 - Kz * y[0]]

    def stop(t, y):
        return y[1]

    stop.terminal, stop.direction = True, -1
    # Start a hair after t = 0 when v(0) = 0 so the event is not hit at once:
    # first-order Taylor step z = t^2/2, v = t.
    t0 = 0.0 if u0 > 0 else 1e-9
    y0 = [0.0, np.sqrt(u0)] if u0 > 0 else [t0**2 / 2, t0]
    sol = solve_ivp(rhs, (t0, 100.0), y0, method="DOP853", rtol=rtol, atol=atol, events=stop)
    assert sol.status == 1, sol.message
    return sol.y_events[0][0, 0], sol.t_events[0][0]


@pytest.fixture(scope="session")
def kw():
    return dict(Kv=0.39, Kz0=7.2, C=0.08)


# ---- a two-group fitting design (test_fit, test_scripts share its compiled kernels)
TRUTH = {"A": (0.39, 7.2), "B": (0.68, 26.84)}
C_TRUE = 0.06
FAR = {"A": (2.5, 1.5), "B": (0.1, 90.0)}  # starting values far from the truth
BEDS = {"A": (0.025, 8160.0, 2500.0, 0.6, [0.005, 0.02, 0.08, 0.3, 1.0], [(0.02, [3.0, 6.0, 9.0]),
                                                                         (0.3, [4.0, 8.0, 10.0])]),
        "B": (0.015, 7865.0, 2600.0, 0.554, [0.005, 0.01, 0.05, 0.2, 0.6], [(0.01, [50.0, 100.0, 200.0, 300.0])])}


def columns(groups, noise=0.0, seed=0):
    """Drops of the test design (omega = 0 heights, then spun configurations) as
    columns, with depths from the model at the truth and lognormal noise."""
    rows = []
    for g in groups:
        d, rho, rho_g, phi, hs, spins = BEDS[g]
        rows += [(g, d, rho, rho_g, phi, h, 0.0) for h in hs]
        rows += [(g, d, rho, rho_g, phi, h, w) for h, ws in spins for w in ws]
    g, d, rho, rho_g, phi, h, w = (np.array(c) for c in zip(*rows))
    Kv = np.array([TRUTH[x][0] for x in g])
    Kz0 = np.array([TRUTH[x][1] for x in g])
    delta = np.asarray(jaxpen.penetration_depth(d, rho, rho_g, phi, h, w, Kv=Kv, Kz0=Kz0, C=C_TRUE))
    cols = dict(group=g, d=d, rho=rho, rho_g=rho_g, phi=phi, h=h, omega=w, delta=delta)
    if noise:
        cols["delta"] = delta * np.exp(noise * np.random.default_rng(seed).standard_normal(delta.shape))
        cols["sigma"] = noise * cols["delta"]
    return cols


def write_csv(path, cols):
    names = list(cols) + ["note"]
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(names)
        for i in range(len(cols["d"])):
            w.writerow([v[i] if isinstance(v[i], str) else repr(float(v[i])) for v in cols.values()] + [f"row{i}"])
    return path



@pytest.fixture(scope="session")
def noisy_csv(tmp_path_factory):
    """The two-group design with 1 % lognormal noise (seed 3), as a CSV."""
    return write_csv(tmp_path_factory.mktemp("d") / "noisy.csv", columns(["A", "B"], noise=0.01, seed=3))


def far_start(groups):
    cols = columns(groups)
    nu_max = np.max(cols["omega"] * cols["d"] / np.sqrt(2 * 9.81 * cols["h"]))
    out = {f"Kv[{g}]": FAR[g][0] for g in groups} | {f"Kz0[{g}]": FAR[g][1] for g in groups}
    return out | {"C": 0.9 / nu_max}  # 0.9 of C's bound


@pytest.fixture(scope="session")
def noisy_fit(noisy_csv):
    """The joint fit of `noisy_csv` from far starting values (shared by test_fit and test_plan)."""
    return jaxpen.fit(noisy_csv, start=far_start(["A", "B"]))


# ---- the posterior of noisy_fit (test_posterior, test_cli share its compiled sampler:
# the same drops, chains, draws and warm-up steps)
SAMPLE = dict(chains=4, draws=500, warmup=500)


@pytest.fixture(scope="session")
def noisy_posterior(noisy_fit):
    return noisy_fit.sample(**SAMPLE, seed=0)


@pytest.fixture
def progress_bars(monkeypatch):
    """[(description, count, total)] of each progress bar closed during the test
    (jaxpen's bars are tqdm.auto's, drawn after a second's work: here at once)."""
    from tqdm.std import tqdm

    from jaxpen._runtime import progress

    seen = []

    class Counted(tqdm):
        def close(self):
            if not self.disable:  # tqdm disables a bar it has closed
                seen.append((self.desc.rstrip(": "), self.n, self.total))
            super().close()

    monkeypatch.setattr("tqdm.auto.tqdm", Counted)
    monkeypatch.setattr(progress, "DELAY", 0.0)
    return seen


def html_rows(html):
    """The rows of the first table of an HTML block (`_repr_html_`), each a list of
    its cells' text (the header row first), and the block's text outside tables."""
    from html.parser import HTMLParser

    class Rows(HTMLParser):
        def __init__(self):
            super().__init__()
            self.rows, self.cell, self.tables, self.text = [], None, 0, []

        def handle_starttag(self, tag, attrs):
            if tag == "table":
                self.tables += 1
            elif tag == "tr" and self.tables == 1:
                self.rows.append([])
            elif tag in ("td", "th") and self.tables == 1:
                self.cell = ""

        def handle_endtag(self, tag):
            if tag in ("td", "th") and self.cell is not None:
                self.rows[-1].append(self.cell)
                self.cell = None

        def handle_data(self, data):
            if self.cell is not None:
                self.cell += data
            else:
                self.text.append(data)

    parser = Rows()
    parser.feed(html)
    return parser.rows, "".join(parser.text)
