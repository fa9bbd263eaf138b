"""The package as a user gets it: a wheel built from the repository, installed into
a fresh venv, imported from a directory outside the clone.

No network: pip runs with --no-index, --no-deps and --no-build-isolation, so the
build uses this environment's setuptools (>= 70.1, from the `test` extra) and the
installed package uses this environment's dependencies. One wheel build, one venv
and two fits, which the module's tests share (a `conftest.Job`); slow tier.
"""

import csv
import json
import os
import site
import subprocess
import sys
import sysconfig
import zipfile
from importlib.metadata import PackageNotFoundError, version
from importlib.util import find_spec
from pathlib import Path
from shutil import copytree, ignore_patterns

import pytest
from conftest import Job, job_dir

REPO = Path(__file__).resolve().parent.parent
CSV = REPO / "data" / "spinning_sphere_reconstructed.csv"
OFFLINE = ["--no-index", "--no-deps", "--no-build-isolation", "--disable-pip-version-check", "-q"]


def run(cmd, cwd=None, **env_extra):
    """Run cmd (a list) with PYTHONPATH unset, so nothing points at the clone, and
    env_extra added to the environment; the completed process (text output). A
    failure fails the test with its output."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | env_extra
    p = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True)
    if p.returncode != 0:
        pytest.fail(f"{' '.join(map(str, cmd))} exited {p.returncode}\n{p.stdout}\n{p.stderr}")
    return p


def can_build_wheels():
    """setuptools builds wheels itself from 70.1 on; before, it needs `wheel`."""
    try:
        major, minor = (int(p) for p in version("setuptools").split(".")[:2])
    except (PackageNotFoundError, ValueError):
        return False
    return (major, minor) >= (70, 1) or find_spec("wheel") is not None


def _install_and_fit(tmp):
    """Build a wheel from a copy of the repository's working tree, install it into a
    fresh venv whose dependencies are this environment's, and run the installed
    package from a folder outside the clone: load the example, then `jaxpen fit`
    twice around a corrupted export-cache entry. Returns what the tests check."""
    if not can_build_wheels():
        pytest.fail("building a wheel needs setuptools >= 70.1 here: pip install -e '.[test]'")
    tmp = Path(tmp)
    # A copy: building in place writes build/ and *.egg-info into the clone, and a
    # stale build/ can put files into the wheel that the tree no longer has.
    # symlinks=True so the build, not the copy, is what follows the link to data/.
    src = copytree(REPO, tmp / "src", symlinks=True, ignore=ignore_patterns(
        ".git", ".venv", "build", "dist", "*.egg-info", "__pycache__", ".pytest_cache"))
    run([sys.executable, "-m", "pip", "wheel", *OFFLINE, "-w", tmp, src])
    (whl,) = tmp.glob("jaxpen-*.whl")
    venv = tmp / "venv"
    run([sys.executable, "-m", "venv", "--without-pip", venv])
    python = venv / "bin" / "python"
    run([sys.executable, "-m", "pip", "--python", python, "install", *OFFLINE, whl])
    purelib = sysconfig.get_path("purelib", vars={"base": str(venv), "platbase": str(venv)})
    # Plain path lines, not site.addsitedir: that would also run this environment's
    # .pth files, among them the editable install's finder, which would then
    # import the clone's jaxpen instead of the wheel's.
    Path(purelib, "dependencies.pth").write_text("".join(p + "\n" for p in site.getsitepackages()))
    work = tmp / "work"  # outside the clone, so that it is not on the path
    work.mkdir()
    code = "import jaxpen; ds = jaxpen.load_example(); print(jaxpen.__file__, jaxpen.model.example_path(), ds.n)"
    example = run([python, "-c", code], cwd=work).stdout.split()
    cmd = [venv / "bin" / "jaxpen", "fit", "--out", "out", "--no-figures"]
    env = {"JAXPEN_CACHE": str(work / "cache"), "JAXPEN_EXPORT_CACHE": "1"}
    first = run(cmd, cwd=work, **env).stdout
    # the traced kernels (the fit's ODE kernel, the stepwise chi search, L-BFGS's
    # init and update for the joint and the stepwise fit: the command searches on
    # the ODE, with no closed-form kernel) were kept, exported and compiled;
    # corrupted entries are traced and compiled again, with the same numbers
    corrupted = {}
    for entry in sorted((work / "cache" / "export").glob("*.*")):
        raw = entry.read_bytes()
        corrupted[entry] = raw[: len(raw) // 3] + b"\x00" * 64 + raw[len(raw) // 3 + 64:]
        entry.write_bytes(corrupted[entry])
    run(cmd + ["--out", "again"], cwd=work, **env)
    return dict(wheel=whl, venv=venv, example=example, work=work, stdout=first, corrupted=corrupted)


_INSTALLED = Job(lambda: _install_and_fit(job_dir("install")))


def data_rows(path):
    """Number of data rows of a CSV file (blank lines skipped, as load_csv does)."""
    with open(path, newline="", encoding="utf-8-sig") as f:
        return sum(1 for fields in csv.reader(f) if any(s.strip() for s in fields)) - 1


@pytest.mark.slow
def test_wheel_contains_the_data():
    with zipfile.ZipFile(_INSTALLED.result()["wheel"]) as z:
        assert z.read("jaxpen/spinning_sphere_reconstructed.csv") == CSV.read_bytes()


@pytest.mark.slow
def test_installed_package_loads_the_example():
    r = _INSTALLED.result()
    module, data, n = r["example"]
    venv = r["venv"].resolve()
    assert Path(module).resolve().is_relative_to(venv)  # the wheel's jaxpen, not the clone's
    assert Path(data).resolve().is_relative_to(venv)
    assert int(n) == data_rows(CSV)


@pytest.mark.slow
def test_installed_command_fits_the_shipped_data_from_any_directory():
    r = _INSTALLED.result()
    work = r["work"]
    assert "Joint fit" in r["stdout"] and "converged = True" in r["stdout"]
    assert data_rows(work / "out" / "predictions.csv") == data_rows(CSV)
    first = json.loads((work / "out" / "fit.json").read_text())
    again = json.loads((work / "again" / "fit.json").read_text())
    assert again["values"] == first["values"] and again["stderr"] == first["stderr"]
    assert sorted(entry.suffix for entry in r["corrupted"]) == [".jaxexport"] * 6 + [".xla"] * 6
    assert all(entry.read_bytes() != bad for entry, bad in r["corrupted"].items())  # rewritten
